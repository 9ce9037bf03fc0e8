"""The smooth streaming alterer: the online scheme of Sec. III-C without steps a person never makes.

The paper's scheme (:class:`kinencode.online.OnlineAlterer`) switches c from 1 to c_0 at T0 and from c_i to
c_{i+1} at every T_i in one sample, and eq. (16) switches the correction on and off the same way: each switch is a
step in acceleration (docs/method.md §5c: the acceleration jump at a switching instant fails 56 of 64 trials). Here
the same decisions are taken at the same instants from the same samples, but nothing the output depends on jumps:

* **c ramps.** At T_i the new target c_i (w̃ of the nearest D_¬e trial, exactly as the paper's scheme reads it)
  is reached along a minimum-jerk ramp ``s(τ) = 10τ³ − 15τ⁴ + 6τ⁵`` over the ΔT samples that follow; the ramp
  ends before the next decision, so c(t) is continuous with zero first and second derivative at each T_i.
* **The pass-through blends in.** Before T0 the output is the human's (c = 1); at T0 the ramp starts from c = 1, so
  v_a leaves v_h with the velocity and the acceleration continuous.
* **Recordings come to rest.** A recording starts and ends at a speed threshold, not at rest (docs/method.md §5): the
  blend of a movement that has ended with one that goes on would step by the ended one's last speed, inside the
  altered movement. So where the reference ends, its last sample is brought to 0 along the ramp over the ΔT
  samples after it (:data:`REST`, :func:`come_to_rest`), and when the person's stream gives a zero sample after a moving one, the
  blend takes their last moving sample brought to rest the same way (the person's own p_h is untouched).
* **A graded, rate-limited correction that aims at the end.** Eq. (16)'s ``k_u·α⊙(p_h − p_a)`` pulls the
  altered hand back to the person's *now*, which undoes the encoding during the movement and, once both recordings
  have ended, leaves a slow creep that lengthens the movement (its duration and normalised jerk leave the human
  range). Here the correction steers towards the person's predicted *end* and is spread over the rest of the
  movement in proportion to its speed (:func:`aim_correction`):
  ``v_u = g·ê·‖v_b‖ / max(L_b, L_MIN)``, with v_b = c·v_h + (1−c)·v_r the blend, ê = (p_h − p_a) + (1−c)·(D_η − D_r)
  the error predicted at the end less :data:`AIM_RADIUS` (D the displacement still to come of the nearest D_¬e trial η — the person's
  predicted future, the same trial whose row of w̃ gives c — and of v_r), and L_b = c·L_η + (1−c)·L_r the path still
  to come. With g = 1 and a right prediction the error closes exactly as the movement ends, and the correction is
  part of the main speed peak, not a second one; it stops when the movement does. A corrector chooses a target gain
  level g_i at every T_i; g ramps to it along the same minimum-jerk ramp, so the correction engages and lets go
  without a step, at a rate bounded by 1.875·|Δg|/ΔT per sample.

Causal (output t depends on inputs up to t: a decision at T_i uses samples [0, T_i) and moves c and g only from
T_i on, where the ramp starts at its old value) and O(N) per sample like the paper's scheme.
:class:`kinencode.corrector.SmoothCorrectionEnv` replays exactly this arithmetic, batched.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Protocol

import numpy as np

from kinencode import signals
from kinencode.blending import WTable, blend
from kinencode.online import OnlineAlterer, OnlineConfig, per_array

if TYPE_CHECKING:
    from kinencode.encoder import Encoder

AIM_RADIUS = 0.010
"""[m]: the correction aims at the edge of a ball this wide around the predicted end, not its centre: only what
exceeds it is corrected (the terminal condition asks for δ_pos = 20 mm; the other 10 mm are left for the
prediction's error). The smaller the correction, the more of the encoding survives it (on the training trials of the
embedded study, constant g = 0.5: encodes 0.44 → 0.50 at 0 → 8 mm, 0.53 at 12 mm)."""
L_MIN = 0.02
"""[m]: the remaining path below which the aim correction no longer speeds up (it would divide by ~0 at the end)."""

REST = 6
"""Samples over which an ended recording is brought to rest. On the embedded study's training trials (seed-0 bundle,
e_des = 1, the smooth stream without correction) 3, 6, 10 and 20 leave 0.768, 0.845, 0.807 and 0.757 of the
movements plausible: shorter rests jerk, longer ones lengthen the movement (the normalised jerk grows with
duration⁵)."""

__all__ = ["AIM_RADIUS", "L_MIN", "REST", "GainCorrector", "aim_correction", "remaining", "SmoothAlterer", "come_to_rest",
           "min_jerk", "ramp", "rested_references", "resting"]


def min_jerk(tau: np.ndarray | float) -> np.ndarray | float:
    """The minimum-jerk ramp s(τ) = 10τ³ − 15τ⁴ + 6τ⁵ on τ ∈ [0, 1] (clipped outside): 0 → 1, flat at both ends."""
    if isinstance(tau, float):  # the stream's scalar path: plain floats, no array overhead per sample
        s = min(max(tau, 0.0), 1.0)
    else:
        s = np.clip(tau, 0.0, 1.0)
    return s * s * s * (10.0 + s * (-15.0 + 6.0 * s))


def ramp(start: np.ndarray | float, target: np.ndarray | float, k: np.ndarray | int, length: int) -> np.ndarray | float:
    """The value k samples after a ramp from ``start`` to ``target`` over ``length`` samples began (k = 0: start)."""
    tau = k / length if isinstance(k, int) else np.asarray(k, np.float64) / length
    return start + (target - start) * min_jerk(tau)


def resting(last: np.ndarray, k: np.ndarray | int, length: int) -> np.ndarray:
    """A velocity ``last`` (..., 3) [m/s] brought to rest: its value k ≥ 1 samples on, along the ramp of ``length``."""
    if isinstance(k, int):
        return last * (1.0 - min_jerk(k / length))
    return last * (1.0 - min_jerk(np.asarray(k, np.float64) / length))[..., None]


def come_to_rest(velocity: np.ndarray, length: int, horizon: int) -> np.ndarray:
    """A recorded velocity (T, 3) [m/s] whose last moving sample is brought to rest over ``length`` samples after
    it; zero-padded (or cut) to ``max(horizon, its length + length)`` samples."""
    v = np.asarray(velocity, np.float64)
    n = int(signals.signal_length(v))
    out = np.zeros((max(horizon, n + length), 3))
    out[:n] = v[:n]
    if n:
        out[n: n + length] = resting(v[n - 1], np.arange(1, length + 1), length)
    return out


def remaining(velocities: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """What is still to come from each sample t on (t included), for signals (..., T, 3) [m/s]: the displacement
    D(t) = Σ_{s≥t} v(s)·dt (..., T, 3) [m] and the path L(t) = Σ_{s≥t} ‖v(s)‖·dt (..., T) [m]."""
    v = np.asarray(velocities, np.float64)
    d = np.flip(np.cumsum(np.flip(v, axis=-2), axis=-2), axis=-2) * dt
    path = np.flip(np.cumsum(np.flip(np.linalg.norm(v, axis=-1), axis=-1), axis=-1), axis=-1) * dt
    return d, path


def aim_correction(error: np.ndarray, c: np.ndarray | float, d_eta: np.ndarray, d_ref: np.ndarray,
                   l_eta: np.ndarray | float, l_ref: np.ndarray | float, v_blend: np.ndarray,
                   gain: np.ndarray | float) -> np.ndarray:
    """The smooth scheme's correction v_u [m/s] (module docstring), (3,) or batched (B, 3).

    ``error`` = p_h − p_a [m]; ``d_eta``, ``d_ref`` the displacements [m] and ``l_eta``, ``l_ref`` the paths [m]
    still to come of η and v_r; ``v_blend`` the blend's velocity [m/s] at this sample; ``gain`` g.
    """
    if isinstance(c, float):  # one stream: (3,) vectors and floats
        predicted = error + (1.0 - c) * (d_eta - d_ref)
        norm = math.sqrt(float(predicted @ predicted))
        path = max(c * l_eta + (1.0 - c) * l_ref, L_MIN)
        # Aim at the edge of the AIM_RADIUS ball: correct only the excess.
        shrink = max(0.0, 1.0 - AIM_RADIUS / max(norm, 1e-12))
        return (gain * math.sqrt(float(v_blend @ v_blend)) / path * shrink) * predicted
    c = np.asarray(c, np.float64)
    predicted = error + (1.0 - c)[..., None] * (d_eta - d_ref)
    norm = np.sqrt(np.sum(predicted * predicted, axis=-1))
    path = np.maximum(c * l_eta + (1.0 - c) * l_ref, L_MIN)
    shrink = np.maximum(0.0, 1.0 - AIM_RADIUS / np.maximum(norm, 1e-12))
    speed = np.sqrt(np.sum(v_blend * v_blend, axis=-1))
    return (np.asarray(gain, np.float64) * speed / path * shrink)[..., None] * predicted


def _remaining_of(velocities: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """:func:`remaining` of a training set, computed once per array (every alterer of a bundle shares its D_¬e)."""
    return per_array(velocities, lambda: remaining(velocities, dt), "remaining", float(dt))


def rested_references(encoding: np.ndarray, dt: float, horizon: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every reference of D_e (N, H, 3) brought to rest (:func:`come_to_rest`, zero-padded to one length) with its
    :func:`remaining` displacement and path: (rested (N, H', 3), D (N, H', 3), L (N, H')). Computed once per array,
    so that choosing the reference at T0 is a lookup, not a pass over the signal (it fell on 1 % of the samples and set
    the stream's p99); trailing zeros change none of the values."""
    def compute() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        rest = [come_to_rest(v, REST, horizon) for v in np.asarray(encoding, np.float64)]
        rested = np.zeros((len(rest), max(len(r) for r in rest), 3))
        for i, r in enumerate(rest):
            rested[i, : len(r)] = r
        return (rested, *remaining(rested, dt))

    return per_array(encoding, compute, "rested", float(dt), int(horizon))


def _lengths_of(velocities: np.ndarray) -> np.ndarray:
    """:func:`kinencode.signals.signal_length` of a training set, computed once per array."""
    return per_array(velocities, lambda: np.asarray(signals.signal_length(velocities)), "lengths")


class GainCorrector(Protocol):
    """A smooth corrector: chooses the target gain level of the correction at every decision instant."""

    def act(self, t: int, p_h: np.ndarray, p_a: np.ndarray, v_h: np.ndarray, v_a: np.ndarray, c: float,
            gain: float, reference_length: int, predicted_error: np.ndarray) -> float:
        """Target gain g ∈ [0, g_max] for the ramp starting at t, from positions [m] relative to the start, the last
        velocities [m/s], the target c just read, the gain now, the reference's length [samples] and the error
        predicted at the end [m] (ê of :func:`aim_correction`)."""
        ...


class SmoothAlterer(OnlineAlterer):
    """The smooth online scheme (module docstring); same arguments as :class:`OnlineAlterer`.

    ``corrector`` is a :class:`GainCorrector`; ``alpha_history`` records the gain g(t) on every axis, and
    ``c_history`` the ramped c(t).
    """

    def __init__(self, table: WTable, not_encoding: np.ndarray, encoding: np.ndarray, *, dt: float,
                 config: OnlineConfig = OnlineConfig(), corrector: GainCorrector | None = None,
                 p_start: np.ndarray | None = None, encoder: Encoder | None = None,
                 assumption_checked: bool = False) -> None:
        super().__init__(table, not_encoding, encoding, dt=dt, config=config, corrector=None, p_start=p_start,
                         encoder=encoder, assumption_checked=assumption_checked)
        self.gain_corrector = corrector
        self._rem_ne = _remaining_of(not_encoding, dt) if corrector is not None else None
        self._rem_ref: tuple[np.ndarray, np.ndarray] | None = None
        self._eta_from = self._eta_to = 0
        self._c_from = self._c_to = 1.0
        self._g_from = self._g_to = 0.0
        self._ramp_start = 0
        self._ref_len = 0
        self._ref: np.ndarray | None = None
        self._moving = np.zeros(3)
        self._since_moving = 0
        self.gain = 0.0

    def _future(self, t: int, s: float) -> tuple[np.ndarray, np.ndarray, float, float]:
        """(D_η, D_r, L_η, L_r) at sample t (zeros past the ends). η is the nearest D_¬e trial of the last decision,
        reached from the one before along the ramp (weight ``s`` of the new one): the prediction never jumps."""
        d_ne, l_ne = self._rem_ne
        d_r, l_r = self._rem_ref
        at_ne = t < d_ne.shape[1]
        at_r = t < len(d_r)
        d_eta = (1.0 - s) * d_ne[self._eta_from, t] + s * d_ne[self._eta_to, t] if at_ne else np.zeros(3)
        l_eta = float((1.0 - s) * l_ne[self._eta_from, t] + s * l_ne[self._eta_to, t]) if at_ne else 0.0
        return d_eta, d_r[t] if at_r else np.zeros(3), l_eta, float(l_r[t]) if at_r else 0.0

    def _ref_sample(self, t: int) -> np.ndarray:
        if self._ref is None or t >= len(self._ref):
            return np.zeros(3)
        return self._ref[t]

    def push(self, v_h: np.ndarray) -> np.ndarray:
        """Take the human velocity sample at t [m/s]; return the altered one [m/s] and advance t."""
        v_h = np.asarray(v_h, np.float64).reshape(3)
        t = self.t
        k = t - self._ramp_start
        n = self.config.delta_t
        self.c = ramp(self._c_from, self._c_to, k, n)
        self.gain = ramp(self._g_from, self._g_to, k, n)
        if v_h.any() or t == 0:
            self._moving, self._since_moving = v_h, 0
            v_blend = v_h
        else:
            self._since_moving += 1
            v_blend = resting(self._moving, self._since_moving, REST)
        v_a = blend(v_blend, self._ref_sample(t), self.c)
        if self.gain_corrector is not None and self._rem_ref is not None:
            v_a = v_a + aim_correction(self.p_h - self.p_a, self.c, *self._future(t, min_jerk(k / n)), v_a,
                                       self.gain)
        return self._advance(t, v_h, v_a, self.c, np.full(3, self.gain))

    def _decide(self, v_h: np.ndarray, v_a: np.ndarray) -> None:
        """After sample t−1: at t = T_i start the ramps of c (and g) towards their new targets from sample t on."""
        t = self.t
        t0, dT = self.config.t0, self.config.delta_t
        if t == t0:
            self.reference = int(np.argmin(self._cum_en))
            rested, d_ref, l_ref = rested_references(self._en, self.dt, self.horizon)
            self._ref_len = int(_lengths_of(self._en)[self.reference])
            self._ref = rested[self.reference]
            if self.gain_corrector is not None:
                self._rem_ref = d_ref[self.reference], l_ref[self.reference]
        if t >= t0 and (t - t0) % dT == 0:
            # The ramp begun at the last decision has ended (it lasts ΔT): its target is the value now.
            k = t - self._ramp_start
            self._c_from = float(ramp(self._c_from, self._c_to, k, dT))
            self._g_from = float(ramp(self._g_from, self._g_to, k, dT))
            self._g_to = self._g_from
            self._c_to = float(self.table.c(self.nearest, self.reference))
            self._eta_from = self.nearest if t == t0 else self._eta_to
            self._eta_to = self.nearest
            if self.gain_corrector is not None:
                d_eta, d_ref, _, _ = self._future(t, 1.0)
                predicted = (self.p_h - self.p_a) + (1.0 - self._c_to) * (d_eta - d_ref)
                self._g_to = float(self.gain_corrector.act(t, self.p_h - self.p_start, self.p_a - self.p_start, v_h,
                                                           v_a, self._c_to, self._g_from, self._ref_len, predicted))
            self._ramp_start = t
