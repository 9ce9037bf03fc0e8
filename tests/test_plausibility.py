"""Plausibility checks: a real trial of the study passes each one, a doctored copy fails the right one."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from kinencode import signals
from kinencode.alter.registry import alter
from kinencode.model.plausibility import CHECKS, HumanRanges, check, figures, is_plausible, steps
from kinencode.trials import Trial

STUDY = Path(__file__).resolve().parents[1] / "assets" / "study.csv.gz"


@pytest.fixture(scope="module")
def study():
    if STUDY.is_file():
        from kinencode.io import read

        return read(STUDY)
    from kinencode.synth.generator import make_study

    return make_study(0)


@pytest.fixture(scope="module")
def ranges(study):
    return HumanRanges.from_trials(study)


@pytest.fixture(scope="module")
def typical(study, ranges) -> Trial:
    """The real trial closest to the study's median duration and peak speed that passes every check."""
    f = figures(study.velocities(), study.lengths, dt=study.dt)
    z = np.abs(f["duration"] - np.median(f["duration"])) / f["duration"].std() + \
        np.abs(f["peak_speed"] - np.median(f["peak_speed"])) / f["peak_speed"].std()
    for i in np.argsort(z):
        if is_plausible(check(study[int(i)], ranges)):
            return study[int(i)]
    pytest.fail("no real trial passes every check")


def failed(checks) -> set[str]:
    return {c.name for c in checks if not c.passed}


def test_ranges_are_the_studys_1st_to_99th_percentiles(study, ranges):
    f = figures(study.velocities(), study.lengths, dt=study.dt)
    for name in ("peak_speed", "duration", "peak_time", "normalised_jerk"):
        lo, hi = getattr(ranges, name)
        inside = np.mean((f[name] >= lo) & (f[name] <= hi))
        assert lo < hi and 0.96 <= inside <= 1.0, name
    assert ranges.n_trials == len(study)
    assert ranges.single_peaked_fraction >= 0.95
    # Units are SI: a reach peaks around 1 m/s and lasts about a second (docs/method.md §5).
    assert 0.4 < ranges.peak_speed[0] < 1.0 < ranges.peak_speed[1] < 2.5
    assert 0.3 < ranges.duration[0] < 1.0 < ranges.duration[1] < 2.5


def test_most_real_trials_pass_every_check(study, ranges):
    ok = [is_plausible(check(t, ranges)) for t in study]
    assert np.mean(ok) > 0.9


def test_a_typical_real_trial_passes_each_check_with_its_figure_and_range(typical, ranges):
    checks = check(typical, ranges)
    assert [c.name for c in checks] == list(CHECKS)
    for c in checks:
        assert c.passed and c.low <= c.value <= c.high, str(c)


def test_minimum_jerk_reach_has_normalised_jerk_sqrt_360():
    n, dt = 2001, 0.0005
    s = np.linspace(0, 1, n)
    v = (30 * s**2 * (1 - s) ** 2)[:, None] * np.array([0.0, 0.4, 0.0])  # 0.4 m in 1 s
    nj = figures(v[None], np.array([n]), dt=dt)["normalised_jerk"][0]
    assert nj == pytest.approx(np.sqrt(360), rel=0.02)


def test_a_double_peaked_profile_fails_single_peaked(typical, ranges):
    n = typical.n_samples
    peak = int(np.argmax(np.linalg.norm(typical.velocity, axis=1)))
    dip = 1 - 0.6 * np.exp(-0.5 * ((np.arange(n) - peak) / (0.06 * n)) ** 2)
    checks = check(typical.velocity * dip[:, None], ranges)
    assert "single_peaked" in failed(checks)
    assert next(c for c in checks if c.name == "single_peaked").value == 2


def test_a_step_in_velocity_fails_the_jump_checks_wherever_it_is(typical, ranges):
    t0 = 10
    direction = typical.velocity[t0] / np.linalg.norm(typical.velocity[t0])
    stepped = typical.velocity.copy()
    stepped[t0:] += 0.3 * direction * np.exp(-np.arange(typical.n_samples - t0) / 15)[:, None]
    assert not failed(check(typical.velocity, ranges))
    assert {"velocity_jump", "acceleration_jump"} <= failed(check(stepped, ranges))
    assert {s.sample for s in steps(stepped, ranges)} >= {t0}


def test_a_step_at_no_switching_instant_fails_for_every_method(toy_bundle, toy_study):
    """Issue 21: the jumps are judged at every sample of every method's movement, the switching instants only say
    where a step is."""
    from kinencode.alter.registry import METHODS, alter
    from kinencode.model.plausibility import switching_instants

    trial = next(t for t in toy_study if t.label == 0)
    toy_ranges = HumanRanges.from_trials(toy_study)
    base = alter(toy_bundle, trial, "offline_exact")
    for method in METHODS:
        a = base if METHODS[method].corrector else alter(toy_bundle, trial, method)
        a = dataclasses.replace(a, method=method)
        switches = set(switching_instants(a).tolist())
        s = next(k for k in range(a.t0 + 15, len(a.c)) if k not in switches and k + 1 not in switches)
        v = a.velocity.copy()
        v[s:int(signals.signal_length(v))] += 0.5 * v[s] / np.linalg.norm(v[s])
        stepped = dataclasses.replace(a, velocity=v)
        assert {"velocity_jump", "acceleration_jump"} <= failed(check(stepped, toy_ranges)), method
        found = [st for st in steps(stepped, toy_ranges) if st.sample == s]
        assert found and not any(st.at_switch for st in found), method


def test_a_too_slow_movement_fails_duration_and_peak_speed(typical, ranges):
    k = 2.5  # the same path, 2.5 times slower
    n = typical.n_samples
    t = np.linspace(0, n - 1, int(round(k * n)))
    slow = np.stack([np.interp(t, np.arange(n), typical.velocity[:, j]) for j in range(3)], 1) / k
    bad = failed(check(slow, ranges))
    assert {"duration", "peak_speed"} <= bad
    assert "single_peaked" not in bad and "peak_time" not in bad


def test_jerky_noise_fails_normalised_jerk(typical, ranges):
    rng = np.random.default_rng(0)
    noisy = typical.velocity + rng.normal(scale=0.01, size=typical.velocity.shape)
    bad = failed(check(noisy, ranges))
    assert "normalised_jerk" in bad
    assert not {"duration", "peak_speed"} & bad


def test_a_late_peak_fails_peak_time(typical, ranges):
    n = typical.n_samples
    src = (np.linspace(0, 1, n) ** 3) * (n - 1)  # the first part of the movement played slowly: the peak comes late
    late = np.stack([np.interp(src, np.arange(n), typical.velocity[:, j]) for j in range(3)], 1)
    bad = failed(check(late, ranges))
    assert "peak_time" in bad
    assert "duration" not in bad


def test_the_smooth_correctors_training_judges_as_evaluate_does(toy_bundle, toy_study):
    """Issue 21, "no method is exempt": the smooth corrector's reward and snapshot choice judge plausibility with
    :func:`plausible_episodes`, which must agree with :func:`check` movement by movement. The smooth stream's own
    plausible outputs, each also with a brief step at a sample that is no switching instant (nor next to one) and
    that leaves every other check passing: a judge that took the jumps only at the switching instants would pass
    those; both must fail them."""
    from kinencode.corrector.smooth_env import plausible_episodes
    from kinencode.model.plausibility import switching_instants

    toy_ranges = HumanRanges.from_trials(toy_study)
    size = 1.5 * toy_ranges.range("velocity_jump")[1]
    movements = []
    for trial in [t for t in toy_study if t.label == 0]:
        a = alter(toy_bundle, trial, "online_smooth")
        v, n = a.velocity, int(signals.signal_length(a.velocity))
        if failed(check(v, toy_ranges)):
            continue
        near = {k + d for k in switching_instants(a).tolist() for d in (-1, 0, 1)}
        s = next(k for k in range(a.t0 + 15, n - 20) if k not in near)
        stepped = v.copy()
        stepped[s:n] += size * (v[s] / np.linalg.norm(v[s])) * np.exp(-np.arange(n - s) / 5.0)[:, None]
        if failed(check(stepped, toy_ranges)) - {"velocity_jump", "acceleration_jump"}:
            continue  # the step must be all that is wrong with it
        assert {st.sample for st in steps(stepped, toy_ranges) if not st.at_switch} >= {s}
        movements += [v, stepped]
        if len(movements) == 8:
            break
    assert len(movements) == 8, f"only {len(movements) // 2} movements to step"
    horizon = max(len(v) for v in movements)
    batch = np.zeros((len(movements), horizon + 5, 3))
    for i, v in enumerate(movements):
        batch[i, :len(v)] = v
    got = plausible_episodes(batch, np.array([len(v) for v in movements]), toy_ranges, toy_study.dt)
    want = np.array([all(c.passed for c in check(v, toy_ranges)) for v in movements])
    np.testing.assert_array_equal(got, want)
    assert got[0::2].all() and not got[1::2].any(), got
