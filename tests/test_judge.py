"""The independent judge of realism: chance on movements drawn like the recorded ones, near 1 on doctored ones."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from kinencode.errors import InputError
from kinencode.model import judge


def _split(study):
    """Two halves with the same mix of classes (the toy study alternates them)."""
    trials = [t.velocity for t in study]
    return [v for k, v in enumerate(trials) if k % 4 < 2], [v for k, v in enumerate(trials) if k % 4 >= 2]


def test_movements_like_the_recorded_ones_are_not_told_apart(toy_study):
    a, b = _split(toy_study)
    assert judge.discriminability(a, b, dt=toy_study.dt) == pytest.approx(0.5, abs=0.2)


def test_a_step_where_a_signal_ends_is_told_apart(toy_study):
    """The step issue 21 found in the offline blends: a velocity that drops by a third at 70 % of the movement."""
    a, b = _split(toy_study)
    stepped = []
    for v in a:
        v = v.copy()
        v[int(0.7 * len(v)):] *= 0.66
        stepped.append(v)
    assert judge.discriminability(stepped, b, dt=toy_study.dt) >= 0.85


def test_its_features_go_beyond_the_encoders_inputs(toy_study):
    f = judge.features([t.velocity for t in toy_study][:3], toy_study.dt)
    assert f.shape == (3, 6 * judge.N_POINTS + 6) and np.all(np.isfinite(f))


def test_repeating_the_folds_steadies_the_figure(toy_study):
    """One cut into folds moves the figure with the shuffle; the mean over REPEATS cuts moves much less."""
    a, b = _split(toy_study)
    once = [judge.discriminability(a, b, dt=toy_study.dt, seed=s, repeats=1) for s in range(8)]
    repeated = [judge.discriminability(a, b, dt=toy_study.dt, seed=s) for s in range(8)]
    assert judge.REPEATS >= 10
    assert np.std(repeated) < 0.6 * np.std(once), (np.std(repeated), np.std(once))


def test_the_judge_refuses_no_repetition(toy_study):
    a, b = _split(toy_study)
    with pytest.raises(InputError, match="repetition"):
        judge.discriminability(a, b, dt=toy_study.dt, repeats=0)


# The identity-balanced judge (issue 32): both sides from the same people, folds grouped by participant.

@pytest.fixture(scope="module")
def embedded_labelled():
    from kinencode.defaults import load_study

    return load_study().labelled()


def _halves(trials):
    return [t for k, t in enumerate(trials) if k % 2 == 0], [t for k, t in enumerate(trials) if k % 2 == 1]


def test_two_halves_of_the_same_peoples_recorded_movements_are_at_chance(embedded_labelled):
    a, b = _halves([t for t in embedded_labelled if t.label == 1])
    out = judge.identity_balanced(judge.Judged.recorded(a), judge.Judged.recorded(b), dt=embedded_labelled.dt,
                                  permutations=20)
    assert out["n_participants"] == 11
    assert 0.45 <= out["discriminability"] <= 0.55, out
    assert 0.45 <= out["chance"] <= 0.55 and out["p"] > 0.05, out


def _plateau(v: np.ndarray, samples: int = 4) -> np.ndarray:
    """The velocity held for ``samples`` extra samples at peak speed (40 ms at 100 Hz)."""
    k = int(np.argmax(np.linalg.norm(v, axis=1)))
    return np.concatenate([v[:k], np.repeat(v[k:k + 1], samples, axis=0), v[k:]])


def test_a_plateau_at_peak_speed_that_no_check_catches_is_told_apart(embedded_labelled):
    from kinencode.model.plausibility import HumanRanges, check
    from kinencode.trials import Trial

    ranges = HumanRanges.from_trials(embedded_labelled)
    a, b = _halves([t for t in embedded_labelled if t.label == 1])
    doctored = [Trial.from_velocity(t.id, t.participant, 1, t.dt, _plateau(t.velocity), p0=t.position[0]) for t in a]
    unseen = [t for t in doctored if all(c.passed for c in check(t, ranges))]
    assert len(unseen) >= 40, "the plateau should mostly pass the plausibility checks"
    out = judge.identity_balanced(judge.Judged.recorded(unseen), judge.Judged.recorded(b), dt=embedded_labelled.dt,
                                  permutations=20)
    assert out["discriminability"] >= 0.75 and out["p"] <= 0.05, out


def test_movements_sharing_a_reference_never_straddle_a_fold():
    who = np.array(["A", "A", "B", "B", "C", "C"])
    keys = [frozenset({"r1"}), frozenset({"A1"}), frozenset({"r1"}), frozenset({"B1"}), frozenset({"r2"}),
            frozenset({"r1"})]
    train, test = judge._fold_plan(who, keys, ["A"])
    assert set(test.tolist()) == {0, 1}
    assert set(train.tolist()) == {3, 4}  # B's and C's copies of r1 are left out of the training


def test_the_encoding_judge_reads_people_it_never_saw(embedded_labelled):
    """Leave one participant out: both readings tell the new person's fear from their neutral reaches (balanced
    accuracy over people, 0.5 = chance; the embedded study's people differ, so no single person is asserted)."""
    people = sorted(set(embedded_labelled.participants.tolist()))
    for centred in (True, False):
        accuracy = []
        for person in people:
            seen = [t for t in embedded_labelled if t.participant != person]
            new = [t for t in embedded_labelled if t.participant == person]
            j = judge.EncodingJudge(seen, dt=embedded_labelled.dt, centred=centred)
            calls = j.calls([t.velocity for t in new], [person] * len(new), 1, neutral_pool=new)
            labels = np.array([t.label for t in new])
            accuracy.append((calls[labels == 1].mean() + 1 - calls[labels == 0].mean()) / 2)
        assert np.mean(accuracy) >= 0.65, (centred, np.round(accuracy, 2))


def test_the_encoding_judge_needs_the_persons_reaches_to_read_against(embedded_labelled):
    j = judge.EncodingJudge(embedded_labelled, dt=embedded_labelled.dt)
    t = embedded_labelled[0]
    with pytest.raises(InputError, match="no reach of participant"):
        j.calls([t.velocity], ["nobody"], 1, neutral_pool=embedded_labelled)


# The report's judges are computed once per report where they used to be recomputed per method (issue 32's cost):
# the shortcuts must give the same floats as the long way.

def test_features_computed_once_give_the_same_verdicts_as_computed_per_call(toy_study):
    half = [t for k, t in enumerate(toy_study) if k % 8 < 4], [t for k, t in enumerate(toy_study) if k % 8 >= 4]
    altered, recorded = (judge.Judged.recorded(h) for h in half)  # the same four people on both sides
    b = recorded.velocities
    plain = judge.identity_balanced(altered, recorded, dt=toy_study.dt, permutations=4)
    featured = judge.identity_balanced(altered.with_features(toy_study.dt), recorded.with_features(toy_study.dt),
                                       dt=toy_study.dt, permutations=4)
    assert featured == plain
    other_dt = recorded.with_features(2 * toy_study.dt)  # rows of another dt are not used
    np.testing.assert_array_equal(other_dt.feature_rows([0, 2], toy_study.dt),
                                  judge.features([b[0], b[2]], toy_study.dt))


def test_the_encoding_judges_trained_once_call_as_judges_trained_per_call(toy_study):
    from kinencode.model.evaluate import EncodingCalls

    learn = toy_study.subset(toy_study.participants != "P0")
    pool = toy_study.subset(toy_study.participants == "P0")
    calls = EncodingCalls(learn, pool)
    velocities, who = [t.velocity for t in pool], pool.participants.tolist()
    for e_des in (1, 0):
        got = calls(velocities, who, e_des)
        for reading in ("centred", "uncentred"):
            fresh = judge.EncodingJudge(learn, dt=learn.dt, centred=reading == "centred")
            np.testing.assert_array_equal(got[reading], fresh.calls(velocities, who, e_des, neutral_pool=pool))


def test_the_vectorised_interval_over_people_is_the_per_resample_one():
    """The bootstrap's statistic from each person's counts gives the floats of the balanced accuracy recomputed on
    every resample's movements (unjudged movements and resamples of one class included)."""
    from scipy.stats import bootstrap

    rng = np.random.default_rng(3)
    who = np.array([f"P{k}" for k in rng.integers(0, 6, 90)])
    y = (rng.random(90) < 0.5).astype(float)
    y[who == "P5"] = 1.0  # a person of one class: some resamples hold one class only
    verdicts = [np.where(rng.random(90) < 0.15, np.nan, (rng.random(90) < 0.6).astype(float)) for _ in range(3)]
    people = np.unique(who)
    ys, vs = np.concatenate([y] * 3), np.concatenate(verdicts)
    rows = {p: np.flatnonzero(np.concatenate([who] * 3) == p) for p in people}

    def per_resample(idx):
        take = np.concatenate([rows[people[int(k)]] for k in idx])
        return judge._balanced(ys[take], vs[take]) if len(set(ys[take].tolist())) == 2 else np.nan

    with warnings.catch_warnings():  # the per-resample means of an empty class warn
        warnings.simplefilter("ignore", RuntimeWarning)
        expected = bootstrap((np.arange(len(people)),), per_resample, vectorized=False, n_resamples=999,
                             method="percentile", random_state=np.random.default_rng(11)).confidence_interval
    assert judge._interval_over_people(y, verdicts, who, 11) == [float(v) for v in expected]
