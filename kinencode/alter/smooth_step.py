"""The smooth stream's per-sample step, compiled (numba): :meth:`kinencode.alter.smooth.SmoothAlterer.push` in one call.

The arithmetic is :mod:`kinencode.alter.smooth`'s, written out for one stream;
:class:`kinencode.corrector.SmoothCorrectionEnv` replays the same arithmetic batched, and a test checks that both give
the same output. A decision sample also runs the table, the predicted end and the corrector's 21→128→128→6 forward
pass. Why compiled: docs/rationale.md, "smooth_step.py".

The stream's state lives in two arrays the alterer owns, indexed by the constants below: ``f`` (floats) and ``n``
(integers). A corrector that is not the trained policy (any :class:`kinencode.alter.smooth.GainCorrector`) is asked from
Python: the step then stops at the decision with :data:`ASK` and leaves the predicted error in ``f[PRED]``.
"""

from __future__ import annotations

import math

import numpy as np

from kinencode._numba import compiled

__all__ = ["ASK", "BEFORE", "C", "C_FROM", "C_TO", "DECIDED", "ETA_FROM", "ETA_TO", "G_FROM", "G_TO", "GAIN",
           "H0_CURVATURE", "H1_CURVATURE", "MOVING",
           "N_F", "N_N", "NEAREST", "PA", "PH", "PRED", "PSTART", "RAMP_START", "REF_LEN", "REFERENCE", "REST_LEN",
           "SINCE", "SLOPE", "STEP", "T", "step"]

# f: the float state.
C_FROM, C_TO, G_FROM, G_TO, C, GAIN = 0, 1, 2, 3, 4, 5
PH, PA, MOVING, PSTART, PRED = 6, 9, 12, 15, 18  # 3 each: p_h, p_a, the last moving v_h, p_start, ê at a decision
BEFORE, SLOPE, REST_LEN = 21, 24, 27  # the moving v_h before the last, the rest's slope (3 each), its length
N_F = 28
# n: the integer state.
T, RAMP_START, SINCE, ETA_FROM, ETA_TO, NEAREST, REFERENCE, REF_LEN = 0, 1, 2, 3, 4, 5, 6, 7
N_N = 8
# What a step returns.
STEP, DECIDED, ASK = 0, 1, 2
"""A sample with no decision after it; a decision taken (c's target, and the gain's by the policy); a decision whose
gain target the caller's corrector must give (``f[G_TO]``) before the next sample."""

# The quintic rest's curvature bounds (rest_plan), shared with kinencode.alter.smooth.
_H1_AT = (192.0 - math.sqrt(192.0 ** 2 - 4.0 * 180.0 * 36.0)) / 360.0  # where h₁'' = −36τ + 96τ² − 60τ³ peaks
H0_CURVATURE = 10.0 / math.sqrt(3.0)
H1_CURVATURE = -(-36.0 * _H1_AT + 96.0 * _H1_AT ** 2 - 60.0 * _H1_AT ** 3)
"""The largest |h₀''| and |h₁''| on [0, 1] of the quintic rest (:func:`kinencode.alter.smooth.resting`): 5.774 at
τ = 0.211 and 3.940 at τ = 0.243."""


@compiled(inline=True)
def _min_jerk(tau):
    s = min(max(tau, 0.0), 1.0)
    return s * s * s * (10.0 + s * (-15.0 + 6.0 * s))


@compiled(inline=True)
def _ramp(start, target, k, length):
    return start + (target - start) * _min_jerk(k / length)


@compiled(inline=True)
def _rest_plan(f, dt, longest, curvature, stop):
    """:func:`kinencode.alter.smooth.rest_plan` of the last two moving samples, into f[SLOPE:SLOPE + 3], f[REST_LEN]."""
    v2, a2 = 0.0, 0.0
    for x in range(3):
        d = f[MOVING + x] - f[BEFORE + x]
        v2 += f[MOVING + x] * f[MOVING + x]
        a2 += d * d
    a = math.sqrt(a2)
    keep = max(0.0, 1.0 - stop * dt / max(a, 1e-12))
    for x in range(3):
        f[SLOPE + x] = (f[MOVING + x] - f[BEFORE + x]) * keep
    h1a = H1_CURVATURE * (a * keep)
    k = curvature * dt
    shortest = (h1a + math.sqrt(h1a * h1a + 4.0 * k * H0_CURVATURE * math.sqrt(v2))) / (2.0 * k)
    f[REST_LEN] = min(max(math.ceil(shortest - 1e-9), 2.0), longest)


@compiled(inline=True)
def _argmin(x):
    best, at = x[0], 0
    for i in range(1, len(x)):
        if x[i] < best:
            best, at = x[i], i
    return at


@compiled(inline=True)
def _future(f, n, t, s, d_ne, l_ne, d_ref, l_ref, out):
    """(D_η, D_r) into out[0:3], out[3:6]; returns (L_η, L_r): :meth:`SmoothAlterer._future` (zeros past the ends)."""
    a, b, r = n[ETA_FROM], n[ETA_TO], n[REFERENCE]
    l_eta = 0.0
    if t < d_ne.shape[1]:
        for x in range(3):
            out[x] = (1.0 - s) * d_ne[a, t, x] + s * d_ne[b, t, x]
        l_eta = (1.0 - s) * l_ne[a, t] + s * l_ne[b, t]
    else:
        out[0] = out[1] = out[2] = 0.0
    l_r = 0.0
    if t < d_ref.shape[1]:
        for x in range(3):
            out[3 + x] = d_ref[r, t, x]
        l_r = l_ref[r, t]
    else:
        out[3] = out[4] = out[5] = 0.0
    return l_eta, l_r


@compiled
def _greedy_gain(state, w0, b0, w1, b1, w2, b2, gains):
    """GAINS[argmax Q(state)] of the policy's forward pass (weights as (in, out), biases (out,)): ties go to the
    first, as numpy's argmax does."""
    h0 = b0.copy()
    for i in range(len(state)):
        si = state[i]
        for j in range(len(h0)):
            h0[j] += si * w0[i, j]
    h1 = b1.copy()
    for i in range(len(h0)):
        hi = max(h0[i], 0.0)
        for j in range(len(h1)):
            h1[j] += hi * w1[i, j]
    q = b2.copy()
    for i in range(len(h1)):
        hi = max(h1[i], 0.0)
        for j in range(len(q)):
            q[j] += hi * w2[i, j]
    return gains[_argmin(-q)]


@compiled
def _human_part(f, n, v_h, t, dt, rest, curvature, stop):
    """The blend's human part: v_h, or once the person has stopped their last moving sample brought to rest; returns
    the rest's Hermite weights (h₀₀, h₁₀) of f[MOVING] and f[SLOPE] (0, 0 while moving)."""
    if v_h[0] != 0.0 or v_h[1] != 0.0 or v_h[2] != 0.0 or t == 0:
        for x in range(3):
            f[BEFORE + x] = f[MOVING + x]
            f[MOVING + x] = v_h[x]
        n[SINCE] = 0
        return 0.0, 0.0
    n[SINCE] += 1
    if n[SINCE] == 1:
        _rest_plan(f, dt, rest, curvature, stop)
    tau = min(n[SINCE] / f[REST_LEN], 1.0)
    t3 = tau * tau * tau
    return 1.0 + t3 * (-10.0 + tau * (15.0 - 6.0 * tau)), (tau + t3 * (-6.0 + tau * (8.0 - 3.0 * tau))) * f[REST_LEN]


@compiled
def _aim(f, n, t, s, c, gain, v_a, aim_radius, l_min, d_ne, l_ne, d_ref, l_ref, fut):
    """aim_correction for one stream: the gain's share of the predicted end error added to v_a (3,) [m/s]."""
    l_eta, l_r = _future(f, n, t, s, d_ne, l_ne, d_ref, l_ref, fut)
    pred = np.empty(3)
    for x in range(3):
        pred[x] = (f[PH + x] - f[PA + x]) + (1.0 - c) * (fut[x] - fut[3 + x])
    norm = math.sqrt(pred[0] * pred[0] + pred[1] * pred[1] + pred[2] * pred[2])
    path = max(c * l_eta + (1.0 - c) * l_r, l_min)
    shrink = max(0.0, 1.0 - aim_radius / max(norm, 1e-12))
    speed = math.sqrt(v_a[0] * v_a[0] + v_a[1] * v_a[1] + v_a[2] * v_a[2])
    g = gain * speed / path * shrink
    for x in range(3):
        v_a[x] += g * pred[x]


@compiled
def _add_distances(t, t0, m, v_h, ne_by_t, en_by_t, cum_ne, cum_en):
    """Eq. (3)'s dist² over the samples so far: sample t of D_¬e against the matched m, of D_e (before T0) against
    v_h."""
    if t >= ne_by_t.shape[0]:
        return
    rows = ne_by_t[t]
    for i in range(len(cum_ne)):
        d0, d1, d2 = rows[i, 0] - m[0], rows[i, 1] - m[1], rows[i, 2] - m[2]
        cum_ne[i] += d0 * d0 + d1 * d1 + d2 * d2
    if t < t0:
        rows = en_by_t[t]
        for i in range(len(cum_en)):
            d0, d1, d2 = rows[i, 0] - v_h[0], rows[i, 1] - v_h[1], rows[i, 2] - v_h[2]
            cum_en[i] += d0 * d0 + d1 * d1 + d2 * d2


@compiled
def _policy_state(f, n, t, v_h, v_a, ks_kout, k_s, scale):
    """The policy's scaled state (SmoothPolicy.state): positions relative to the start, as the caller's corrector
    gets them."""
    s = np.empty(21)
    for x in range(3):
        rel_h, rel_a = f[PH + x] - f[PSTART + x], f[PA + x] - f[PSTART + x]
        s[x], s[3 + x] = rel_h, rel_h - rel_a
        s[6 + x], s[9 + x] = v_h[x], v_h[x] - v_a[x]
        s[18 + x] = f[PRED + x]
    s[12] = ks_kout
    s[13] = math.sqrt(v_h[0] * v_h[0] + v_h[1] * v_h[1] + v_h[2] * v_h[2])
    s[14] = t / k_s
    s[15] = f[C_TO]
    s[16] = f[G_FROM]
    s[17] = max(1.0 - t / max(float(n[REF_LEN]), 1.0), 0.0)
    for i in range(21):
        s[i] *= scale[i]
    return s


@compiled
def step(f, n, v_h, v_a, config, ne_by_t, en_by_t, cum_ne, cum_en, rested, d_ref, l_ref, ref_lengths, d_ne, l_ne,
         index, grid, scale, w0, b0, w1, b1, w2, b2, gains):
    """One sample: v_h (3,) [m/s] in, the altered v_a (3,) written; the state ``f``, ``n`` advanced. Returns
    :data:`STEP`, :data:`DECIDED` or :data:`ASK`.

    ``config`` = (t0, ΔT, match by the altered signal (1) or the human's (0), corrector: 0 none, 1 the policy given
    by ``w*``, ``b*``, 2 the caller's; dt, REST, AIM_RADIUS, L_MIN, k_s / k_out, k_s, REST_CURVATURE, REST_STOP) as
    floats. The arrays are those
    of :class:`kinencode.alter.smooth.SmoothAlterer` (time-major D_¬e and D_e, running dist², the rested references with
    their remaining displacement and path and their lengths, D_¬e's remaining displacement and path, the table, the
    policy's state scale, weights and gain levels).
    """
    t0, dT, match_altered, corrector = int(config[0]), int(config[1]), config[2] != 0.0, int(config[3])
    dt, rest, aim_radius, l_min, ks_kout, k_s = config[4], config[5], config[6], config[7], config[8], config[9]
    t = n[T]
    k = t - n[RAMP_START]
    c = _ramp(f[C_FROM], f[C_TO], k, dT)
    gain = _ramp(f[G_FROM], f[G_TO], k, dT)
    f[C], f[GAIN] = c, gain
    h00, h10 = _human_part(f, n, v_h, t, dt, rest, config[10], config[11])
    r = n[REFERENCE]
    has_ref = r >= 0 and t < rested.shape[1]
    for x in range(3):
        v_blend = f[MOVING + x] * h00 + f[SLOPE + x] * h10 if n[SINCE] else v_h[x]
        v_r = rested[r, t, x] if has_ref else 0.0
        v_a[x] = c * v_blend + (1.0 - c) * v_r
    fut = np.empty(6)
    if corrector != 0 and r >= 0:
        _aim(f, n, t, _min_jerk(k / dT), c, gain, v_a, aim_radius, l_min, d_ne, l_ne, d_ref, l_ref, fut)
    _add_distances(t, t0, v_a if match_altered else v_h, v_h, ne_by_t, en_by_t, cum_ne, cum_en)
    n[NEAREST] = _argmin(cum_ne)
    for x in range(3):
        f[PH + x] += dt * v_h[x]
        f[PA + x] += dt * v_a[x]
    t += 1
    n[T] = t
    # After sample t − 1: at t = T_i the ramps of c (and g) start towards their new targets from sample t on.
    if t == t0:
        r = _argmin(cum_en)
        n[REFERENCE] = r
        n[REF_LEN] = ref_lengths[r]
    if t < t0 or (t - t0) % dT != 0:
        return STEP
    k = t - n[RAMP_START]
    f[C_FROM] = _ramp(f[C_FROM], f[C_TO], k, dT)
    f[G_FROM] = _ramp(f[G_FROM], f[G_TO], k, dT)
    f[G_TO] = f[G_FROM]
    near = n[NEAREST]
    f[C_TO] = grid[index[near, r]]
    n[ETA_FROM] = near if t == t0 else n[ETA_TO]
    n[ETA_TO] = near
    n[RAMP_START] = t
    if corrector == 0:
        return DECIDED
    _future(f, n, t, 1.0, d_ne, l_ne, d_ref, l_ref, fut)
    for x in range(3):
        f[PRED + x] = (f[PH + x] - f[PA + x]) + (1.0 - f[C_TO]) * (fut[x] - fut[3 + x])
    if corrector == 2:
        return ASK
    f[G_TO] = _greedy_gain(_policy_state(f, n, t, v_h, v_a, ks_kout, k_s, scale), w0, b0, w1, b1, w2, b2, gains)
    return DECIDED
