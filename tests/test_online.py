"""The streaming alterer (Sec. III-C): causality, pass-through before T0, and when c may change."""

import numpy as np
import pytest
from conftest import stream

from kinencode.alter.methods import alter_online
from kinencode.alter.online import OnlineAlterer, OnlineConfig


def test_the_stream_is_causal(toy_sets, toy_study):
    """Feeding a trial cut at t gives exactly the first t outputs of the full trial."""
    trial = toy_study.partition(1)[1][5]
    full, _ = stream(OnlineAlterer, toy_sets, trial.velocity)
    for t in (1, 9, 10, 11, 25, 40, trial.n_samples - 1):
        cut, _ = stream(OnlineAlterer, toy_sets, trial.velocity[:t])
        np.testing.assert_array_equal(cut, full[:t])
    # And an output never depends on a later input: perturb the future, the past stays.
    changed = trial.velocity.copy()
    changed[30:] *= 3.0
    other, _ = stream(OnlineAlterer, toy_sets, changed)
    np.testing.assert_array_equal(other[:30], full[:30])


def test_before_t0_the_output_is_the_input(toy_sets, toy_study):
    trial = toy_study.partition(1)[1][0]
    for t0 in (5, 10, 17):
        out, a = stream(OnlineAlterer, toy_sets, trial.velocity, config=OnlineConfig(t0=t0, delta_t=10))
        np.testing.assert_array_equal(out[:t0], trial.velocity[:t0])
        assert a.c_history[:t0] == [1.0] * t0


def test_c_changes_only_at_t0_plus_multiples_of_delta_t(toy_sets, toy_study):
    for trial in list(toy_study.partition(1)[1])[:6]:
        for t0, dT in ((10, 10), (7, 4)):
            _, a = stream(OnlineAlterer, toy_sets, trial.velocity, config=OnlineConfig(t0=t0, delta_t=dT))
            c = np.array(a.c_history)
            changes = np.flatnonzero(np.diff(c) != 0) + 1
            assert all(t >= t0 and (t - t0) % dT == 0 for t in changes), changes
    # The output after T0 is the blend of eq. (7) with the c in force.
    ne, en, _ = toy_sets
    k = a.reference
    out = np.array(a.velocity)
    t = np.arange(t0, trial.n_samples)
    np.testing.assert_allclose(out[t], c[t, None] * trial.velocity[t] + (1 - c[t, None]) * en[k, t])


def test_the_reference_is_the_nearest_encoding_trial_over_the_first_t0_samples(toy_sets, toy_study):
    ne, en, _ = toy_sets
    trial = toy_study.partition(1)[1][2]
    _, a = stream(OnlineAlterer, toy_sets, trial.velocity)
    d = np.sum((en[:, :10] - trial.velocity[None, :10]) ** 2, axis=(1, 2))
    assert a.reference == int(np.argmin(d))


def test_whole_trial_function_runs_to_the_longer_movement(toy_sets, toy_study):
    ne, en, table = toy_sets
    trial = toy_study.partition(1)[1][1]
    alt = alter_online(trial, table, ne, en)
    ref_len = int(np.max(np.flatnonzero(np.any(en[alt.reference_index] != 0, axis=1)))) + 1
    assert len(alt.velocity) == max(ref_len, trial.n_samples)
    np.testing.assert_allclose(alt.position[0], trial.position[0])
    streamed, _ = stream(OnlineAlterer, toy_sets, trial.velocity)
    np.testing.assert_array_equal(alt.velocity[: trial.n_samples], streamed)


def test_a_trial_shorter_than_t0_is_a_clear_error(toy_sets, toy_study):
    ne, en, table = toy_sets
    short = toy_study[0].replace(velocity=toy_study[0].velocity[:5], position=toy_study[0].position[:5])
    with pytest.raises(ValueError, match=f"trial {short.id}: 5 samples, shorter than T0 = 10"):
        alter_online(short, table, ne, en)


def test_the_stream_and_the_correctors_replay_add_the_same_distances():
    """eq. (3)'s per-sample term, for one sample (the stream) and for a batch (the correctors' environments), is
    np.sum's figure to the bit: the batched replay must pick the same nearest trials as the stream it replays."""
    from kinencode.alter.online import squared_distances

    rng = np.random.default_rng(3)
    for b, n in ((1, 5), (7, 1), (40, 163), (300, 20)):
        pool, x = rng.normal(scale=0.3, size=(n, 3)), rng.normal(scale=0.3, size=(b, 3))
        want = np.sum((pool[None] - x[:, None]) ** 2, axis=2)
        assert np.array_equal(squared_distances(pool, x), want), (b, n)
        assert np.array_equal(squared_distances(pool, x[0]), want[0]), (b, n)
