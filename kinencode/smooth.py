"""The smooth streaming alterer: the online scheme of Sec. III-C without steps a person never makes.

The paper's scheme (:class:`kinencode.online.OnlineAlterer`) switches c from 1 to c_0 at T0 and from c_i to
c_{i+1} at every T_i in one sample, and eq. (16) switches the correction on and off the same way: each switch is a
step in acceleration (PAPER_NOTES §5c: the acceleration jump at a switching instant fails 56 of 64 trials). Here
the same decisions are taken at the same instants from the same samples, but nothing the output depends on jumps:

* **c ramps.** At T_i the new target c_i (w̃ of the nearest D_¬e trial, exactly as the paper's scheme reads it)
  is reached along a minimum-jerk ramp ``s(τ) = 10τ³ − 15τ⁴ + 6τ⁵`` over the ΔT samples that follow; the ramp
  ends before the next decision, so c(t) is continuous with zero first and second derivative at each T_i.
* **The pass-through blends in.** Before T0 the output is the human's (c = 1); at T0 the ramp starts from c = 1, so
  v_a leaves v_h with the velocity and the acceleration continuous.
* **Recordings come to rest.** A recording starts and ends at a speed threshold, not at rest (PAPER_NOTES §5): the
  blend of a movement that has ended with one that goes on would step by the ended one's last speed, inside the
  altered movement. So where the reference ends, its last sample is brought to 0 along the ramp over the ΔT
  samples after it (:data:`REST`, :func:`come_to_rest`), and when the person's stream gives a zero sample after a moving one, the
  blend takes their last moving sample brought to rest the same way (the person's own p_h is untouched).
* **A graded, rate-limited correction.** ``v_a = c·v_h + (1−c)·v_r + k_u·g(t)·(p_h − p_a)`` (eq. (16) with one
  gain on every axis). A corrector chooses a target gain level g_i ∈ [0, g_max] at every T_i; g ramps to it
  along the same minimum-jerk ramp, so the correction engages and lets go without a step, and its rate is bounded by
  1.875·|Δg|/ΔT per sample. p_h − p_a is itself continuous, so v_u is.

Causal (output t depends on inputs up to t: a decision at T_i uses samples [0, T_i) and moves c and g only from
T_i on, where the ramp starts at its old value) and O(N) per sample like the paper's scheme.
:class:`kinencode.corrector.SmoothCorrectionEnv` replays exactly this arithmetic, batched.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol

import numpy as np

from kinencode import signals
from kinencode.blending import WTable, blend
from kinencode.online import OnlineAlterer, OnlineConfig

if TYPE_CHECKING:
    from kinencode.encoder import Encoder

REST = 6
"""Samples over which an ended recording is brought to rest (6 left fewer trials above the human jerk range than 3,
10 or 20 on the embedded study's online_smooth: 14, 18, 17, 25 of 80; longer rests lengthen the movement, and the
normalised jerk grows with duration⁵)."""

__all__ = ["REST", "GainCorrector", "SmoothAlterer", "come_to_rest", "min_jerk", "ramp", "resting"]


def min_jerk(tau: np.ndarray | float) -> np.ndarray | float:
    """The minimum-jerk ramp s(τ) = 10τ³ − 15τ⁴ + 6τ⁵ on τ ∈ [0, 1] (clipped outside): 0 → 1, flat at both ends."""
    s = np.clip(tau, 0.0, 1.0)
    return s**3 * (10.0 + s * (-15.0 + 6.0 * s))


def ramp(start: np.ndarray | float, target: np.ndarray | float, k: np.ndarray | int, length: int) -> np.ndarray | float:
    """The value k samples after a ramp from ``start`` to ``target`` over ``length`` samples began (k = 0: start)."""
    return start + (target - start) * min_jerk(np.asarray(k, np.float64) / length)


def resting(last: np.ndarray, k: np.ndarray | int, length: int) -> np.ndarray:
    """A velocity ``last`` (..., 3) [m/s] brought to rest: its value k ≥ 1 samples on, along the ramp of ``length``."""
    k = np.asarray(k, np.float64)
    return last * (1.0 - min_jerk(k / length))[..., None]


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


class GainCorrector(Protocol):
    """A smooth corrector: chooses the target gain level of the correction at every decision instant."""

    def act(self, t: int, p_h: np.ndarray, p_a: np.ndarray, v_h: np.ndarray, v_a: np.ndarray, c: float,
            gain: float, reference_length: int) -> float:
        """Target gain g ∈ [0, g_max] for the ramp starting at t, from positions [m] relative to the start, the last
        velocities [m/s], the target c just read, the gain now and the reference's length [samples]."""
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
        self._c_from = self._c_to = 1.0
        self._g_from = self._g_to = 0.0
        self._ramp_start = 0
        self._ref_len = 0
        self._ref: np.ndarray | None = None
        self._moving = np.zeros(3)
        self._since_moving = 0
        self.gain = 0.0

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
        self.c = float(ramp(self._c_from, self._c_to, k, n))
        self.gain = float(ramp(self._g_from, self._g_to, k, n))
        if np.any(v_h != 0) or t == 0:
            self._moving, self._since_moving = v_h, 0
            v_blend = v_h
        else:
            self._since_moving += 1
            v_blend = resting(self._moving, self._since_moving, REST)
        v_a = blend(v_blend, self._ref_sample(t), self.c)
        if self.gain_corrector is not None:
            v_a = v_a + self.config.k_u * self.gain * (self.p_h - self.p_a)
        self.c_history.append(self.c)
        self.alpha_history.append(np.full(3, self.gain))
        self._v_h.append(v_h)
        self._v_a.append(v_a)
        if t < self.horizon:
            matched = v_h if self.config.match == "human" else v_a
            self._cum_ne += np.sum((self._ne[:, t] - matched) ** 2, axis=1)
            if t < self.config.t0:
                self._cum_en += np.sum((self._en[:, t] - v_h) ** 2, axis=1)
        self.nearest = int(np.argmin(self._cum_ne))
        self.nearest_history.append(self.nearest)
        self.p_h = self.p_h + self.dt * v_h
        self.p_a = self.p_a + self.dt * v_a
        self.t = t + 1
        self._decide(v_h, v_a)
        return v_a

    def _decide(self, v_h: np.ndarray, v_a: np.ndarray) -> None:
        """After sample t−1: at t = T_i start the ramps of c (and g) towards their new targets from sample t on."""
        t = self.t
        t0, dT = self.config.t0, self.config.delta_t
        if t == t0:
            self.reference = int(np.argmin(self._cum_en))
            self._ref_len = int(signals.signal_length(self._en[self.reference]))
            self._ref = come_to_rest(self._en[self.reference], REST, self.horizon)
        if t >= t0 and (t - t0) % dT == 0:
            # The ramp begun at the last decision has ended (it lasts ΔT): its target is the value now.
            k = t - self._ramp_start
            self._c_from = float(ramp(self._c_from, self._c_to, k, dT))
            self._g_from = float(ramp(self._g_from, self._g_to, k, dT))
            self._g_to = self._g_from
            self._c_to = float(self.table.c(self.nearest, self.reference))
            if self.gain_corrector is not None:
                self._g_to = float(self.gain_corrector.act(t, self.p_h - self.p_start, self.p_a - self.p_start, v_h,
                                                           v_a, self._c_to, self._g_from, self._ref_len))
            self._ramp_start = t
