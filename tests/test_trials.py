"""The data model: stacking, partitions, splits and contrasts."""

import numpy as np
import pytest

from kinencode import Trial, TrialSet


def _trial(i, n, label, participant="P1", **meta):
    rng = np.random.default_rng(i)
    v = rng.normal(size=(n, 3))
    v[-1] = 0.0
    return Trial.from_velocity(f"t{i}", participant, label, 0.01, v, (0.1, 0.2, 0.3), **meta)


def test_stacking_pads_velocity_with_zeros_and_holds_position():
    s = TrialSet([_trial(0, 5, 1), _trial(1, 8, 0)])
    v, p = s.velocities(), s.positions()
    assert v.shape == p.shape == (2, 8, 3)
    assert np.all(v[0, 5:] == 0)
    np.testing.assert_array_equal(p[0, 5:], np.repeat(p[0, 4:5], 3, axis=0))
    np.testing.assert_allclose(p[0, 0], [0.1, 0.2, 0.3])


def test_partition_by_label_and_the_swap_for_removing():
    s = TrialSet([_trial(0, 5, 1), _trial(1, 5, 0), _trial(2, 5, None), _trial(3, 5, 0)])
    enc, not_enc = s.partition(1)
    assert enc.ids == ["t0"] and not_enc.ids == ["t1", "t3"]
    enc0, not_enc0 = s.partition(0)
    assert enc0.ids == ["t1", "t3"] and not_enc0.ids == ["t0"]


def test_random_split_is_seeded_and_disjoint():
    s = TrialSet([_trial(i, 4, i % 2) for i in range(50)])
    a = s.split_random(0.3, seed=3)
    b = s.split_random(0.3, seed=3)
    assert a[0].ids == b[0].ids
    assert set(a[0].ids).isdisjoint(a[1].ids) and len(a[0]) + len(a[1]) == 50
    assert 5 <= len(a[1]) <= 25


def test_split_by_participant_holds_out_whole_people():
    s = TrialSet([_trial(i, 4, i % 2, participant=f"P{i % 5}") for i in range(40)])
    train, val = s.split_by_participant(0.3, seed=1)
    assert set(train.participants).isdisjoint(set(val.participants))
    assert len(set(val.participants)) == 2


def test_contrasts_select_by_phase_and_condition():
    s = TrialSet([
        _trial(0, 4, 0, phase="baseline", condition=""),
        _trial(1, 4, 1, phase="association", condition="CS+"),
        _trial(2, 4, None, phase="extinction", condition="CS-"),
    ])
    assert s.with_contrast("cs+_vs_baseline").labels.tolist() == [0, 1]
    c = s.with_contrast("cs+_vs_cs-")
    assert c.ids == ["t1", "t2"] and c.labels.tolist() == [1, 0]
    assert s.with_contrast("cs-_vs_baseline").labels.tolist() == [0, 1]


def test_bad_trials_are_named():
    with pytest.raises(ValueError, match="trial bad: .*frame 2"):
        v = np.zeros((4, 3))
        v[2, 0] = np.nan
        Trial.from_velocity("bad", "P", 1, 0.01, v)
    with pytest.raises(ValueError, match="trial e: empty"):
        Trial.from_velocity("e", "P", 1, 0.01, np.zeros((0, 3)))
    with pytest.raises(ValueError, match="appears twice"):
        TrialSet([_trial(0, 4, 1), _trial(0, 4, 1)])


def test_fingerprint_changes_with_the_data():
    a = TrialSet([_trial(0, 5, 1), _trial(1, 5, 0)])
    b = TrialSet([_trial(0, 5, 1), _trial(1, 5, 1)])
    assert a.fingerprint() == TrialSet(list(a)).fingerprint() != b.fingerprint()
