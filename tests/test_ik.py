"""Position-only IK: reproduces the wrist path within its reported residual, respects limits, moves smoothly."""

from __future__ import annotations

import csv

import numpy as np
import pytest
from conftest import require
from hypothesis import given, settings
from hypothesis import strategies as st

from kinencode import lab
from kinencode.bench.ik import min_jerk_reach
from kinencode.errors import InputError
from kinencode.robots import ik
from kinencode.robots import registry as robots

NAMES = robots.robot_names()
TOL = 1e-3
MAX_STEP = 0.1
"""Largest joint step between 100 Hz frames on a reach [rad]: 0.1 rad per 10 ms, i.e. under 10 rad/s."""

try:
    import kinencode_assets

    STUDY = kinencode_assets.DEFAULT_STUDY
except ImportError:
    STUDY = None


@pytest.fixture(scope="module")
def study_path():
    """The embedded study's file: skipped when it is not built, a failure under CI=true."""
    require(STUDY is not None and STUDY.is_file(), f"the embedded study ({STUDY or 'kinencode_assets'}) is not built")
    return STUDY


def perturbed_reach(cube: str, seed: int) -> np.ndarray:
    """A min-jerk reach plus a random smooth detour (a few sines, up to ~3 cm) that vanishes at both ends [m]."""
    rng = np.random.default_rng(seed)
    path = min_jerk_reach(cube, n_frames=120)
    s = np.linspace(0.0, 1.0, len(path))[:, None]
    detour = sum(rng.normal(0.0, 0.01, 3) * np.sin(np.pi * k * s) for k in (1, 2, 3))
    return path + detour


def within_limits(robot, q):
    return np.all(q >= robot.lower - 1e-12) and np.all(q <= robot.upper + 1e-12)


@pytest.mark.parametrize("name", NAMES)
def test_fk_of_the_solution_reproduces_the_target_within_the_reported_residual(name):
    robot = robots.load_robot(name)
    targets = min_jerk_reach("yellow")
    result = ik.solve_trajectory(robot, targets)
    reached = robot.fk(result.q)
    assert np.allclose(np.linalg.norm(reached - targets, axis=1), result.residual, atol=1e-12)
    assert np.array_equal(result.reachable, result.residual <= TOL)
    assert result.q.shape == (len(targets), robot.model.nq) and result.joint_names == robot.joint_names


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("cube", list(lab.CUBE_POSITIONS))
def test_a_reach_is_tracked_within_a_millimetre_smoothly_and_within_limits(name, cube):
    robot = robots.load_robot(name)
    for seed, targets in [(None, min_jerk_reach(cube))] + [(s, perturbed_reach(cube, s)) for s in range(3)]:
        result = ik.solve_trajectory(robot, targets)
        assert result.reachable_fraction >= 0.99, f"{name} seed {seed}: {result.reachable_fraction:.3f}"
        assert within_limits(robot, result.q)
        assert result.max_joint_step < MAX_STEP, f"{name} seed {seed}: step {result.max_joint_step:.3f} rad"
        assert result.limit_hits.max() == 0


@pytest.mark.parametrize("name", NAMES)
def test_the_stream_solver_gives_the_trajectorys_postures_frame_by_frame(name):
    """The live path's one-target-at-a-time IK is solve_trajectory's, without its per-call set-up; a target out
    of reach is flagged, and a non-finite one refused."""
    robot = robots.load_robot(name)
    targets = np.concatenate([perturbed_reach("blue", 1), [[5.0, 5.0, 5.0]]])
    whole = ik.solve_trajectory(robot, targets)
    stream = ik.StreamSolver(robot)
    for t, target in enumerate(targets):
        q, residual, reachable = stream.solve(target)
        np.testing.assert_allclose(q, whole.q[t], rtol=0, atol=1e-12)
        assert abs(residual - whole.residual[t]) < 1e-12 and reachable == whole.reachable[t]
    assert not reachable and whole.reachable[:-1].mean() >= 0.99
    with pytest.raises(ik.InputError, match="not finite"):
        stream.solve(np.array([0.1, np.nan, 0.2]))


@pytest.mark.parametrize("name", NAMES)
def test_a_target_out_of_reach_is_flagged_not_raised(name):
    robot = robots.load_robot(name)
    targets = min_jerk_reach("blue", n_frames=30)
    targets[15] = lab.START_POSITION + np.array([0.0, 2.0, 0.0])
    result = ik.solve_trajectory(robot, targets)
    assert not result.reachable[15] and result.residual[15] > 0.5
    assert np.all(np.isfinite(result.q)) and within_limits(robot, result.q)
    assert result.reachable[:15].all(), "frames before the far target are unaffected"


@settings(max_examples=40, deadline=None)
@given(st.sampled_from(NAMES), st.lists(st.tuples(st.floats(-0.6, 0.5), st.floats(-0.5, 0.9), st.floats(-0.3, 0.6)),
                                         min_size=1, max_size=6))
def test_limits_hold_for_random_targets_around_the_workspace(name, points):
    robot = robots.load_robot(name)
    result = ik.solve_trajectory(robot, np.array(points), first_iters=30)
    assert np.all(np.isfinite(result.q)) and within_limits(robot, result.q)
    assert np.allclose(np.linalg.norm(robot.fk(result.q) - np.array(points), axis=1), result.residual)


def test_warm_start_from_q0_and_bad_targets():
    robot = robots.load_robot("panda")
    targets = min_jerk_reach("blue", n_frames=20)
    first = ik.solve_trajectory(robot, targets)
    again = ik.solve_trajectory(robot, targets[-1:], q0=first.q[-1])
    assert again.iterations[0] == 0, "starting at the solution needs no iteration"
    with pytest.raises(ValueError, match=r"\(T, 3\)"):
        ik.solve_trajectory(robot, np.zeros((4, 2)))
    with pytest.raises(ValueError, match="not finite at frame 2"):
        ik.solve_trajectory(robot, np.where(np.arange(4)[:, None] == 2, np.nan, targets[:4]))


def test_solve_trajectories_solves_each_path():
    robot = robots.load_robot("ur5")
    paths = [min_jerk_reach("blue", n_frames=40), min_jerk_reach("yellow", n_frames=60)]
    results = ik.solve_trajectories(robot, paths)
    assert [len(r.q) for r in results] == [40, 60]
    assert all(r.reachable.all() for r in results)


def test_joint_csv_round_trips(tmp_path):
    robot = robots.load_robot("xarm7")
    result = ik.solve_trajectory(robot, min_jerk_reach("blue", n_frames=25))
    (tmp_path / "out").mkdir()
    path = ik.write_joint_csv(result, 0.01, tmp_path / "out" / "joints.csv")
    with path.open(newline="") as f:
        rows = list(csv.reader(f))
    assert rows[0] == ["t", *robot.joint_names]
    table = np.array(rows[1:], dtype=np.float64)
    assert np.allclose(table[:, 0], 0.01 * np.arange(25))
    assert np.array_equal(table[:, 1:], result.q), "joint angles are written losslessly"
    assert list(tmp_path.joinpath("out").iterdir()) == [path], "no temporary file left behind"


def test_an_arm_straightening_at_the_edge_of_its_reach_does_not_snap(study_path):
    """Near a singularity plain damped least squares asks for joint speeds that grow as 1/σ; the variable damping
    (ik.SINGULAR_MARGIN) bounds them. The embedded study's trial P012_T003 reaches up to 5 cm beyond the avatar's arm:
    without the margin its elbow straightens by over 0.1 rad in one 100 Hz frame; with it, by less, and the frames
    the arm can reach are still reached."""
    from kinencode import io

    robot = robots.load_robot("avatar")
    trial = next(t for t in io.read(study_path) if t.id == "P012_T003")
    plain = ik.solve_trajectory(robot, trial.position, singular_margin=0.0)
    damped = ik.solve_trajectory(robot, trial.position)
    assert plain.max_joint_step > 0.15, "the plain solver snaps here (the case this guards against)"
    assert damped.max_joint_step < 0.1
    # The price: at the edge of reach the arm lags the target a little (76 frames within 1 mm without, 73 with).
    assert damped.reachable.sum() >= plain.reachable.sum() - 5
    assert damped.residual[plain.reachable].max() < 0.01, "where the plain solver reaches, the lag stays under 1 cm"
    assert within_limits(robot, damped.q)
    for bad in (-0.01, float("nan"), float("inf")):
        with pytest.raises(InputError, match="singular margin"):
            ik.solve_trajectory(robot, trial.position, singular_margin=bad)


@pytest.mark.parametrize("name", ["panda", "avatar"])
def test_every_trial_of_the_study_is_tracked(name, study_path):
    from kinencode import io

    robot = robots.load_robot(name)
    study = io.read(study_path)
    results = ik.solve_trajectories(robot, [trial.position for trial in study])
    reachable = np.concatenate([r.reachable for r in results])
    assert reachable.mean() >= 0.99, f"{name}: {reachable.mean():.4f} of the study's frames within 1 mm"
    assert all(within_limits(robot, r.q) for r in results)
    assert max(r.max_joint_step for r in results) < 0.1, "joint steps between 100 Hz frames stay small"


@pytest.mark.parametrize("name", ["panda", "avatar"])
def test_every_online_altered_path_of_the_study_is_tracked(name, study_path):
    """The altered wrist paths (with and without the corrector) stay inside the arm's or avatar's reach."""
    from kinencode import io
    from kinencode.alter.registry import alter
    from kinencode.defaults import load_bundle

    robot = robots.load_robot(name)
    bundle, study = load_bundle(None), io.read(study_path)
    from kinencode.alter.registry import available_methods

    methods = [m for m in ("online", "online_corrector", "online_smooth", "online_smooth_corrector")
               if m in available_methods(bundle, 1)]
    results = {m: ik.solve_trajectories(robot, [alter(bundle, t, m).position for t in study if t.label == 0])
               for m in methods}
    for m, rs in results.items():
        reachable = np.concatenate([r.reachable for r in rs])
        assert reachable.mean() >= 0.99, f"{name}, {m}: {reachable.mean():.4f} of the altered frames within 1 mm"
        assert all(within_limits(robot, r.q) for r in rs)
    # Smooth joints wherever the wrist path is smooth: not behind the paper's corrector, whose kinks the
    # plausibility checks reject (the arm follows them with steps up to 0.16 rad).
    for m in (m for m in methods if m != "online_corrector"):
        assert max(r.max_joint_step for r in results[m]) < 0.1, m
