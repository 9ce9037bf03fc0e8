"""offline_retimed (kinencode.alter.retime): retiming keeps ε̂ and scales the reach; the method's stimuli encode, end
on the object and pass for a person's, keep more of the person than the paper's offline optimum, and are chosen without
looking at the trials they are judged on."""

from __future__ import annotations

import numpy as np
import pytest

from kinencode import signals
from kinencode.alter import retime
from kinencode.alter.registry import alter
from kinencode.errors import InputError
from kinencode.model.evaluate import evaluate
from kinencode.model.plausibility import HumanRanges


@pytest.fixture(scope="module")
def embedded():
    from kinencode.defaults import load_bundle, load_study

    return load_bundle(), load_study()


@pytest.mark.parametrize("factor", [retime.RETIME_MIN, retime.RETIME_MAX])
def test_retiming_keeps_eps_and_scales_the_displacement(embedded, factor):
    """The premise: ε̂ reads the profile over the movement's own duration, so a movement played slower or faster
    keeps its ε̂ while its displacement scales with the duration."""
    bundle, _ = embedded
    v = bundle.train_velocities
    lengths = signals.signal_length(v)
    before = bundle.encoder.predict(v)
    moved = [retime.retime(v[i, : lengths[i]], factor) for i in range(len(v))]
    after = np.array([bundle.encoder.predict(m[None])[0] for m in moved])
    assert np.max(np.abs(after - before)) < 5e-4  # the README's claim
    assert all(abs(len(m) - factor * n) <= 1 for m, n in zip(moved, lengths))
    ratio = np.array([np.linalg.norm(m.sum(0)) / np.linalg.norm(v[i, : lengths[i]].sum(0))
                      for i, m in enumerate(moved)])
    assert np.all(np.abs(ratio / factor - 1.0) < 0.02), (ratio.min(), ratio.max())


def test_the_duration_factor_is_the_bounded_least_squares_fit():
    v = np.tile([0.0, 0.5, 0.1], (100, 1))
    assert retime.duration_factor(v, 1.1 * v) == pytest.approx(1.1)
    assert retime.duration_factor(v, 3.0 * v) == retime.RETIME_MAX
    assert retime.duration_factor(v, 0.1 * v) == retime.RETIME_MIN


@pytest.mark.parametrize("e_des", [1, 0])
def test_retimed_stimuli_beat_the_trivial_baseline_and_keep_more_of_the_person(embedded, e_des):
    """On the test split of the embedded study, every sample judged: the retimed blends are usable more often than
    the trivial way to the same rates (another person's encoding movement, retimed, c = 0) and than the paper's
    offline optimum, and keep more of the person (a larger mean c) than that optimum."""
    bundle, study = embedded
    r = evaluate(bundle, study, e_des=e_des, methods=("offline_exact", "offline_retimed"), progress=False)
    retimed, exact = r["methods"]["offline_retimed"], r["methods"]["offline_exact"]
    trivial = r["baseline"]["reference_retimed"]
    assert r["dataset"]["split"] == "test"
    assert retimed["usable_rate"] > max(trivial["usable_rate"], exact["usable_rate"]), (retimed, trivial, exact)
    assert retimed["mean_c"] > exact["mean_c"] >= 0.0
    assert retimed["mean_final_distance_m"] < exact["mean_final_distance_m"]


def test_each_stimulus_is_the_blend_of_its_reference_retimed_within_bounds(embedded):
    bundle, study = embedded
    trial = next(t for t in study if t.label == 0)
    a = alter(bundle, trial, "offline_retimed", e_des=1)
    r = retime.retimed(bundle, trial, 1)
    assert retime.RETIME_MIN <= r.factor <= retime.RETIME_MAX
    assert 1 <= r.n_usable <= r.n_candidates == bundle.manifest["config"]["retimed_candidates"]
    assert np.allclose(a.velocity[: len(r.velocity)], r.velocity) and not a.velocity[len(r.velocity):].any()
    assert a.eps == pytest.approx(bundle.encoder.predict(r.velocity[None])[0])
    # The stimulus is the person blended with one reference at c, retimed: rebuilt here from those two alone.
    _, en = bundle.sets(1)
    v_r = en[a.reference_index, : signals.signal_length(en[a.reference_index])]
    # On normalised time: both resampled to round(c·L_h + (1−c)·L_r) samples, blended, then retimed.
    n = max(2, int(np.rint(r.c * trial.n_samples + (1 - r.c) * len(v_r))))
    v_b = r.c * signals.resample(trial.velocity, n) + (1 - r.c) * signals.resample(v_r, n)
    assert np.allclose(retime.retime(v_b, r.factor), r.velocity)
    assert np.all(a.c == r.c) and a.t0 == 0


def test_candidates_are_judged_against_the_training_trials_only(embedded):
    """The ranges a candidate must pass are those of the bundle's training trials, never of the held-out ones."""
    bundle, study = embedded
    train = study.subset([i for i, t in enumerate(study) if t.id in set(bundle.train_ids)])
    assert len(train) == len(bundle.train_ids)
    ours = bundle.training_ranges(retime.SELECTION_PERCENTILES)
    theirs = HumanRanges.from_trials(train, percentiles=retime.SELECTION_PERCENTILES)
    for name in ("peak_speed", "duration", "peak_time", "normalised_jerk"):
        assert ours.range(name) == pytest.approx(theirs.range(name)), name


def test_a_fixed_c_is_refused(embedded):
    bundle, study = embedded
    with pytest.raises(InputError, match="offline_retimed"):
        alter(bundle, study[0], "offline_retimed", c=0.5)
