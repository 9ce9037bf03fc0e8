"""IK benchmarks for ``kinencode bench``: our damped least squares against pink's QP IK on the same reach.

Both solvers track the same lab-frame wrist path to the same tolerance per frame, measured side by side in one run
(repeats interleaved, medians reported), so ``ratio`` (pink's ms over ours) compares equal accuracy.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin

from kinencode import lab
from kinencode.bench.records import Record, record, time_once
from kinencode.robots.ik import SINGULAR_MARGIN, solve_trajectory
from kinencode.robots.registry import Robot, load_robot

__all__ = ["bench_ik", "benchmark_targets", "min_jerk_reach", "pink_solve_trajectory", "run"]

GRASP_OFFSET = np.array([0.0, -0.005, 0.08])
"""Wrist at grasp relative to the cube's centre [m] (lab.py: about 8 cm above and 0.5 cm before it)."""


def min_jerk_reach(cube: str = "blue", *, n_frames: int = 100, lift: float = 0.06) -> np.ndarray:
    """A reach-to-grasp wrist path (n_frames, 3) [m]: minimum-jerk from the start to above a cube, arcing up by
    ``lift``."""
    s = np.linspace(0.0, 1.0, n_frames)
    profile = 10 * s**3 - 15 * s**4 + 6 * s**5
    path = lab.START_POSITION + (lab.CUBE_POSITIONS[cube] + GRASP_OFFSET - lab.START_POSITION) * profile[:, None]
    path[:, 2] += lift * np.sin(np.pi * profile)
    return path


def benchmark_targets(max_trials: int = 4) -> tuple[list[np.ndarray], str]:
    """Wrist paths (T, 3) [m] to benchmark on: trials of the embedded study when present, else synthetic reaches."""
    try:
        import kinencode_assets
        from kinencode import io

        if kinencode_assets.DEFAULT_STUDY.is_file():
            study = io.read(kinencode_assets.DEFAULT_STUDY)
            return ([trial.position for trial in list(study)[:max_trials]],
                    f"study:{kinencode_assets.DEFAULT_STUDY.name}")
    except ImportError:
        pass
    return [min_jerk_reach("blue"), min_jerk_reach("yellow")], "min_jerk_reach(blue, yellow), 100 frames"


def pink_solve_trajectory(robot: Robot, targets: np.ndarray, *, tol: float = 1e-3, iters: int = 4,
                          first_iters: int = 100, posture_gain: float = 0.05, damping: float = 1e-2, dt: float = 0.01,
                          solver: str = "daqp") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The same problem as :func:`kinencode.robots.ik.solve_trajectory`, solved by pink's QP.

    The same objective: our damped least-squares step ``pull + Jᵀ(JJᵀ + λ²I)⁻¹(e − J·pull)`` is the minimiser of
    ``‖J·dq − e‖² + λ²‖dq − pull‖²`` with ``pull = posture_gain·(q_home − q)``, which is pink's FrameTask (position
    only, cost 1) plus a PostureTask of cost λ and gain ``posture_gain`` (pink weighs each task's error by its
    cost, squared). The same limits: the configuration limits only (no velocity cap; ours clips to the limits). The
    same tolerance and iteration caps, each frame warm-started from the last. Returns postures (T, nq) [rad],
    residuals (T,) [m] and iterations (T,).
    """
    import pink
    from pink.limits import ConfigurationLimit
    from pink.tasks import FrameTask, PostureTask

    configuration = pink.Configuration(robot.model, robot.data, robot.q_home.copy())
    frame_task = FrameTask(robot.spec.ee_frame, position_cost=1.0, orientation_cost=0.0)
    posture_task = PostureTask(cost=damping, gain=posture_gain)
    posture_task.set_target(robot.q_home)
    limits = [ConfigurationLimit(robot.model)]
    base_targets = robot.lab_to_base(targets)
    qs = np.empty((len(targets), robot.model.nq))
    residual = np.empty(len(targets))
    spent = np.zeros(len(targets), dtype=np.int64)
    for t, target in enumerate(base_targets):
        frame_task.set_target(pin.SE3(np.eye(3), target))
        budget = first_iters if t == 0 else iters
        for k in range(budget + 1):
            err = np.linalg.norm(configuration.get_transform_frame_to_world(robot.spec.ee_frame).translation - target)
            if err < tol or k == budget:
                break
            velocity = pink.solve_ik(configuration, [frame_task, posture_task], dt, solver=solver, limits=limits)
            configuration.integrate_inplace(velocity, dt)
        qs[t], residual[t], spent[t] = configuration.q, err, k
    return qs, residual, spent


def _pink_available() -> str | None:
    """Why pink cannot run here, or None when it can."""
    try:
        import pink  # noqa: F401
        import qpsolvers
    except ImportError as err:
        return f"pink not installed ({err})"
    if "daqp" not in qpsolvers.available_solvers:
        return f"QP solver daqp not installed (available: {qpsolvers.available_solvers})"
    return None


def bench_ik(n_repeats: int = 7, *, tol: float = 1e-3) -> list[dict[str, Any]]:
    """Per-frame IK time [ms] of ours (Panda and the avatar) and pink's (Panda), medians over ``n_repeats`` runs. The
    Panda's is the plain damped least squares (``singular_margin=0``), pink's problem exactly; the avatar's the
    default, with the variable damping near singularities."""
    paths, source = benchmark_targets()
    n_frames = sum(len(p) for p in paths)
    panda, avatar = load_robot("panda"), load_robot("avatar")
    pink_missing = _pink_available()

    def ours(robot: Robot) -> list:
        # Against pink, the same problem: no variable damping near singularities (pink's posture task is constant).
        margin = 0.0 if robot is panda else SINGULAR_MARGIN
        return [solve_trajectory(robot, p, tol=tol, singular_margin=margin) for p in paths]

    def pink_all() -> list:
        return [pink_solve_trajectory(panda, p, tol=tol) for p in paths]

    ours(panda), ours(avatar)  # warm-up: first calls pay for imports and allocations
    if pink_missing is None:
        pink_all()
    t_ours, t_avatar, t_pink = [], [], []
    for _ in range(n_repeats):
        t_ours.append(1e3 * time_once(lambda: ours(panda)) / n_frames)
        t_avatar.append(1e3 * time_once(lambda: ours(avatar)) / n_frames)
        if pink_missing is None:
            t_pink.append(1e3 * time_once(pink_all) / n_frames)

    def accuracy(results) -> dict[str, Any]:
        residual = np.concatenate([r.residual for r in results])
        return {"max_residual_mm": float(residual.max() * 1e3), "within_tol": float(np.mean(residual <= tol)),
                "max_joint_step_rad": float(max(r.max_joint_step for r in results)),
                "iterations_per_frame": float(np.mean(np.concatenate([r.iterations for r in results])))}

    common = {"frames": n_frames, "repeats": n_repeats, "targets": source, "tol_mm": tol * 1e3}
    ours_ms = float(np.median(t_ours))
    records = []
    if pink_missing is None:
        pink_ms = float(np.median(t_pink))
        pink_runs = pink_all()
        residual = np.concatenate([r[1] for r in pink_runs])
        pink_iters = np.concatenate([r[2] for r in pink_runs])
        mine = accuracy(ours(panda))
        pink_accuracy = {"max_residual_mm": float(residual.max() * 1e3), "within_tol": float(np.mean(residual <= tol)),
                         "iterations_per_frame": float(np.mean(pink_iters))}
        records.append(record("ik.panda.per_frame", ours_ms, "ms", baseline="ik.pink.per_frame",
                              ratio=pink_ms / ours_ms,
                              **common, **mine, pink=pink_accuracy,
                              same_problem="min |J dq - e|^2 + 0.01^2 |dq - 0.05 (q_home - q)|^2, configuration "
                                           "limits only, same tol and iteration caps (4 per frame, 100 first); "
                                           "ours without its variable damping near singularities"))
        records.append(record("ik.pink.per_frame", pink_ms, "ms", **common, solver="daqp", **pink_accuracy))
    else:
        records.append(record("ik.panda.per_frame", ours_ms, "ms", baseline="ik.pink.per_frame", **common,
                              **accuracy(ours(panda)), baseline_skipped=pink_missing))
    records.append(record("ik.avatar.per_frame", float(np.median(t_avatar)), "ms", **common, **accuracy(ours(avatar))))
    return records


def run(bundle, study, repeats: int, quick: bool) -> list[Record]:
    """The ``ik`` group."""
    return bench_ik(n_repeats=repeats if quick else max(repeats, 3))
