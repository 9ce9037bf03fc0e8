"""The signal maths of the paper, stated as properties."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from kinencode import signals

finite = st.floats(-2.0, 2.0, allow_nan=False, allow_infinity=False, width=64)


def signal(min_t=2, max_t=40):
    return st.integers(min_t, max_t).flatmap(lambda t: arrays(np.float64, (t, 3), elements=finite))


@given(signal(), arrays(np.float64, 3, elements=finite), st.sampled_from([0.01, 0.004, 0.1]))
def test_integration_inverts_differentiation(p, p0, dt):
    """Eq. (1) both ways: integrating the velocities of a path from its first point gives the path back."""
    p = p + p0
    back = signals.integrate(signals.differentiate(p, dt), p[0], dt)
    np.testing.assert_allclose(back, p, atol=1e-9)


@given(signal(), st.sampled_from([0.01, 0.1]))
def test_differentiation_inverts_integration(v, dt):
    """Differentiating the integrated positions returns every velocity sample that has a successor."""
    p = signals.integrate(v, np.zeros(3), dt)
    np.testing.assert_allclose(signals.differentiate(p, dt)[:-1], v[:-1], atol=1e-9)


@given(signal(), signal(), st.floats(0.0, 1.0))
def test_lemma_1_blend_distance(vh, vr, c):
    """Lemma 1: dist(v_h, c v_h + (1-c) v_r) = |1-c| dist(v_h, v_r)."""
    t = min(len(vh), len(vr))
    vh, vr = vh[:t], vr[:t]
    va = c * vh + (1 - c) * vr
    assert signals.dist(vh, va) == pytest.approx(abs(1 - c) * signals.dist(vh, vr), rel=1e-9, abs=1e-9)


@given(st.integers(1, 12), st.integers(2, 15), st.integers(0, 2**31 - 1))
def test_projection_is_the_true_argmin(n, t, seed):
    """Eq. (3): proj returns the candidate nearest in dist, and every distance."""
    rng = np.random.default_rng(seed)
    cands = rng.normal(size=(n, t, 3))
    x = rng.normal(size=(t, 3))
    i, d = signals.proj(x, cands)
    brute = [np.sqrt(np.sum((c - x) ** 2)) for c in cands]
    np.testing.assert_allclose(d, brute)
    assert d[i] == min(brute)


@given(st.integers(2, 10), st.integers(3, 20), st.integers(0, 2**31 - 1), st.data())
def test_expansion_inverts_restriction(n, t, seed, data):
    """Under Assumption 1 the expansion of a restriction is the signal it came from."""
    rng = np.random.default_rng(seed)
    cands = rng.normal(size=(n, t, 3))
    k = data.draw(st.integers(0, n - 1))
    tau = data.draw(st.integers(1, t))
    assert signals.expand(signals.restrict(cands[k], tau), cands) == k


def test_expansion_names_the_signals_that_break_assumption_1():
    cands = np.zeros((3, 5, 3))
    cands[0, 3:] = 1.0
    cands[2] = 7.0
    with pytest.raises(signals.AssumptionError, match="a, b"):
        signals.expand(cands[0, :2], cands, ids=["a", "b", "c"])
    with pytest.raises(signals.AssumptionError, match="a, b"):
        signals.check_assumption_1(cands, 2, ids=["a", "b", "c"])
    signals.check_assumption_1(cands, 4, ids=["a", "b", "c"])


@given(st.integers(4, 30), st.sampled_from(["cubic", "linear"]), st.integers(0, 2**31 - 1))
def test_resampling_a_signal_of_n_points_returns_it(n, kind, seed):
    v = np.random.default_rng(seed).normal(size=(n, 3))
    np.testing.assert_allclose(signals.resample(v, n, kind=kind), v, atol=1e-12)


def test_resampling_uses_the_movements_own_duration():
    """Zero padding does not change the resampled signal: it covers the unpadded samples only."""
    t = np.linspace(0, 1, 57)
    v = np.stack([np.sin(np.pi * t), t * (1 - t), np.cos(t)], 1)
    padded = np.vstack([v, np.zeros((40, 3))])
    np.testing.assert_allclose(signals.resample(padded, 20), signals.resample(v, 20))
    q = np.linspace(0, 1, 20)
    np.testing.assert_allclose(signals.resample(v, 20)[:, 0], np.sin(np.pi * q), atol=1e-4)
    batch = signals.resample(np.stack([padded, np.vstack([v[:30], np.zeros((67, 3))])]), 20)
    np.testing.assert_allclose(batch[1], signals.resample(v[:30], 20))


@given(signal(4, 30), signal(4, 30), st.floats(0, 1))
def test_resampling_is_linear(a, b, c):
    """The classifier's input is linear in the signal at a fixed duration (the blending shortcut relies on it)."""
    t = min(len(a), len(b))
    a, b = a[:t], b[:t]
    lhs = signals.resample(c * a + (1 - c) * b, 20, lengths=t)
    rhs = c * signals.resample(a, 20, lengths=t) + (1 - c) * signals.resample(b, 20, lengths=t)
    np.testing.assert_allclose(lhs, rhs, atol=1e-9)


def test_terminal_instant_and_length():
    v = np.zeros((10, 3))
    v[2:6, 1] = 1.0
    v[7, 1] = 0.05
    assert signals.terminal_instant(v, 0.1) == 6
    assert signals.terminal_instant(v, 0.01) == 8
    assert signals.signal_length(v) == 8
    np.testing.assert_array_equal(signals.signal_length(np.stack([v, np.zeros((10, 3))])), [8, 0])


def test_resampling_an_all_zero_or_one_sample_signal():
    np.testing.assert_array_equal(signals.resample(np.zeros((30, 3)), 20), np.zeros((20, 3)))
    one = np.zeros((30, 3))
    one[0] = [1.0, 2.0, 3.0]
    np.testing.assert_array_equal(signals.resample(one, 20), np.tile([1.0, 2.0, 3.0], (20, 1)))
