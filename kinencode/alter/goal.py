"""The smooth stream when the goal is known: choose the reference and its pace at T0 so that the blend ends there.

In every live use the object stands where it stood before (docs/goal.md), so the person's endpoint G [m, lab frame]
is known before the reach, up to their scatter about it. With G known, the stream (the smooth scheme of
:mod:`kinencode.alter.smooth`: c ramped to each table value, the pass-through blended in at T0, ended recordings
brought to rest) changes in two places:

* **Reference and rate at T0.** Each reference of D_e is precomputed retimed at every rate of :data:`RATES` (played
  ρ times as long, as :func:`kinencode.alter.retime.retime` does; ε̂ reads the profile over the movement's own
  duration, so retiming keeps ε̂ and scales the reach) and brought to rest. At T0 the person's remaining
  displacement is G − p_h(T0); of the (reference, rate) pairs whose retimed displacement still to come lies within
  ``tolerance`` of it, the one nearest to the person's first T0 samples by eq. (3) is kept (none within: the one
  whose displacement is nearest). Both parts of the blend then end at G, so any c ends there too.
* **A late aim correction.** c changes every ΔT, so the blend ends at G only up to Σ(c(t) − c̄)(v_h − v_r). The aim
  correction of :func:`kinencode.alter.smooth.aim_correction` closes the rest, with the predicted end error taken
  from the goal instead of the nearest D_¬e trial: ê = E − p_a − c·R_h − (1 − c)·D_r, with R_h = G − p_h the person's
  remaining displacement and E = G while the person moves; once they have stopped, E = p_h (their end, now known)
  and R_h the rest of their last sample's ramp to rest. Its gain ramps from 0 to ``late_gain`` at the first decision
  instant after ``late_from`` of the retimed reference's length (or once the person has stopped).

Causal: the output at t depends on the samples up to t and on G; the choice at T0 uses samples [0, T0).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from kinencode import signals
from kinencode.alter.online import OnlineConfig, per_array
from kinencode.alter.retime import retime
from kinencode.alter.smooth import AIM_RADIUS, L_MIN, come_to_rest, ramp, remaining, rest_plan, resting
from kinencode.errors import InputError
from kinencode.model.blending import WTable
from kinencode.model.plausibility import CHECKS, HumanRanges, figures

__all__ = ["RATES", "GoalAlterer", "GoalConfig", "retimed_references"]

RATES = np.round(np.arange(0.80, 1.2501, 0.025), 3)
"""Rates ρ at which each reference is prepared (the duration factor's bounds of ``offline_retimed``)."""


@dataclasses.dataclass(frozen=True)
class GoalConfig:
    """Settings of the goal-directed stream (module docstring)."""

    tolerance: float = 0.020
    """[m]: how far from the person's remaining displacement a retimed reference's may end and still be chosen by
    its nearness to the person's start (eq. (3)); 0 picks by the end alone."""
    late_from: float = 0.3
    """Fraction of the retimed reference's length after which the correction engages."""
    late_gain: float = 0.5
    """The gain g the correction ramps to (1 closes the predicted error exactly as the movement ends)."""
    c_scale: float = 1.0
    """The table's c is scaled by this at every decision (below 1: less of the person, more of the reference)."""
    first_ramp: int = 1
    """The ramp from the pass-through (c = 1) at T0 lasts this many ΔT (the decisions in between are skipped)."""
    c: float | None = None
    """A fixed c target at every decision instead of the table's (0: the retimed reference alone, the baseline)."""


def retimed_references(encoding: np.ndarray, dt: float, horizon: int) -> tuple[np.ndarray, ...]:
    """Every reference of D_e (N, H, 3) retimed at every rate of :data:`RATES` and brought to rest, zero-padded to
    one length H': (velocities (N, K, H', 3) [m/s], the displacement still to come (N, K, H', 3) [m], the path still
    to come (N, K, H') [m], lengths (N, K) [samples, rest included]). Computed once per array."""
    def compute() -> tuple[np.ndarray, ...]:
        out = [[come_to_rest(retime(v, float(rate)), horizon, dt) for rate in RATES]
               for v in np.asarray(encoding, np.float64)]
        h = max(len(r) for row in out for r in row)
        v = np.zeros((len(out), len(RATES), h, 3))
        for i, row in enumerate(out):
            for k, r in enumerate(row):
                v[i, k, : len(r)] = r
        d, path = remaining(v, dt)
        return v, d, path, np.asarray(signals.signal_length(v), np.int64)

    return per_array(encoding, compute, "retimed", float(dt), int(horizon))


def plausible_references(encoding: np.ndarray, dt: float, horizon: int, ranges: HumanRanges) -> np.ndarray:
    """Whether each retimed reference of :func:`retimed_references`, alone, passes every plausibility check against
    ``ranges`` (jumps at every sample): (N, K) bool. Computed once per array and ranges."""
    def compute() -> np.ndarray:
        v, _, _, lengths = retimed_references(encoding, dt, horizon)
        n, k = lengths.shape
        f = figures(v.reshape(n * k, *v.shape[2:]), lengths.reshape(-1), dt=dt)
        ok = f["n_peaks"] == 1
        for name in CHECKS[1:]:
            lo, hi = ranges.range(name)
            ok &= (f[name] >= lo) & (f[name] <= hi)
        return ok.reshape(n, k)

    return per_array(encoding, compute, "plausible-retimed", float(dt), int(horizon), ranges)


class GoalAlterer:
    """The goal-directed smooth stream (module docstring); one instance per movement.

    Args:
        table: w̃ for the wanted e_des.
        not_encoding: D_¬e velocities (N_ne, H, 3) [m/s], the table's rows.
        encoding: D_e velocities (N_e, H, 3) [m/s], the table's columns.
        dt: sampling time [s].
        goal: the person's expected endpoint G (3,) [m], in the frame of ``p_start``.
        p_start: the person's start position (3,) [m].
        config: T0, ΔT (``match`` and ``k_u`` are not used).
        goal_config: the reference choice and the late correction.
        exclude: a D_¬e row never taken as the nearest (a training trial run through its own table).
        ranges: human ranges (the training trials'): only retimed references that pass every check alone are
            chosen while any is near enough (None: every reference may be).
    """

    def __init__(self, table: WTable, not_encoding: np.ndarray, encoding: np.ndarray, *, dt: float,
                 goal: np.ndarray, p_start: np.ndarray, config: OnlineConfig = OnlineConfig(),
                 goal_config: GoalConfig = GoalConfig(), exclude: int | None = None,
                 ranges: HumanRanges | None = None) -> None:
        if config.t0 < 1 or config.delta_t < 1:
            raise InputError(f"T0 and ΔT must be at least one sample, got T0={config.t0}, ΔT={config.delta_t}")
        goal = np.asarray(goal, np.float64).reshape(-1)
        if goal.shape != (3,) or not np.all(np.isfinite(goal)):
            raise InputError(f"the goal must be three finite coordinates [m], got {goal.tolist()}")
        self.table, self.config, self.goal_config, self.dt = table, config, goal_config, dt
        self.goal = goal
        self._ne = np.asarray(not_encoding, np.float64)
        self.horizon = self._ne.shape[1]
        self._rv, self._rd, self._rl, self._rlen = retimed_references(encoding, dt, self.horizon)
        self._allowed = (np.ones(self._rlen.shape, bool) if ranges is None
                         else plausible_references(encoding, dt, self.horizon, ranges))
        self._ne_by_t = per_array(self._ne, lambda: np.ascontiguousarray(np.swapaxes(self._ne, 0, 1)), "time-major")
        self._cum_ne = np.zeros(len(self._ne))
        if exclude is not None:
            self._cum_ne[exclude] = np.inf
        self._cum_ref = np.zeros(self._rv.shape[:2])
        self.p_start = np.asarray(p_start, np.float64).reshape(3)
        self.p_h, self.p_a = self.p_start.copy(), self.p_start.copy()
        self.t = 0
        self.c_from = self.c_to = 1.0
        self.g_from = self.g_to = 0.0
        self.ramp_start = 0
        self._ramp_len = config.delta_t
        self.reference: int | None = None
        self.rate_index: int | None = None
        self.late_at = 0
        self.nearest = -1
        self._moving = np.zeros(3)
        self._before = np.zeros(3)
        self._rest: tuple[np.ndarray, int] = (np.zeros(3), 1)
        self._since = 0
        self._v_a: list[np.ndarray] = []
        self.c_history: list[float] = []
        self.gain_history: list[float] = []

    @property
    def rate(self) -> float | None:
        """ρ of the chosen reference (None before T0)."""
        return None if self.rate_index is None else float(RATES[self.rate_index])

    @property
    def reference_length(self) -> int:
        """The chosen reference's length at its rate, rest included [samples] (0 before T0)."""
        return 0 if self.reference is None else int(self._rlen[self.reference, self.rate_index])

    def push(self, v_h: np.ndarray) -> np.ndarray:
        """Take the human velocity sample at t [m/s]; return the altered one [m/s] and advance t."""
        v_h = np.asarray(v_h, np.float64).reshape(3)
        t = self.t
        k = t - self.ramp_start
        c = ramp(self.c_from, self.c_to, k, self._ramp_len)
        gain = ramp(self.g_from, self.g_to, k, self._ramp_len)
        if t == 0 or np.any(v_h != 0.0):
            self._before, self._moving, self._since = self._moving, v_h, 0
            v_person = v_h
        else:
            self._since += 1
            if self._since == 1:
                slope, length = rest_plan(self._moving, self._before, self.dt)
                self._rest = (slope, int(length))
            v_person = resting(self._moving, self._rest[0], self._since, self._rest[1])
        j, r = self.reference, self.rate_index
        inside = j is not None and t < self._rv.shape[2]
        v_r = self._rv[j, r, t] if inside else np.zeros(3)
        v_a = c * v_person + (1.0 - c) * v_r
        if j is not None and gain > 0.0:
            v_a = v_a + self._correction(t, c, gain, v_a, inside)
        if t < self.horizon:
            d = self._ne_by_t[t] - v_h
            self._cum_ne += np.einsum("ij,ij->i", d, d)
        if t < self.config.t0 and t < self._rv.shape[2]:
            d = self._rv[:, :, t] - v_h
            self._cum_ref += np.einsum("ijk,ijk->ij", d, d)
        self.nearest = int(np.argmin(self._cum_ne))
        self.p_h = self.p_h + self.dt * v_h
        self.p_a = self.p_a + self.dt * v_a
        self.t = t + 1
        self.c_history.append(float(c))
        self.gain_history.append(float(gain))
        self._v_a.append(v_a)
        self._decide()
        return v_a

    def _correction(self, t: int, c: float, gain: float, v_a: np.ndarray, inside: bool) -> np.ndarray:
        """The late aim correction v_u [m/s] at sample t (module docstring)."""
        j, r = self.reference, self.rate_index
        d_r = self._rd[j, r, t] if inside else np.zeros(3)
        l_r = float(self._rl[j, r, t]) if inside else 0.0
        if self._since == 0:
            end, r_h = self.goal, self.goal - self.p_h
            l_h = math.sqrt(float(r_h @ r_h))
        else:
            slope, length = self._rest
            left = resting(self._moving, slope, np.arange(self._since, length + 1), length).sum(axis=0)
            end, r_h = self.p_h, left * self.dt
            l_h = math.sqrt(float(r_h @ r_h))
        predicted = end - self.p_a - c * r_h - (1.0 - c) * d_r
        norm = math.sqrt(float(predicted @ predicted))
        shrink = max(0.0, 1.0 - AIM_RADIUS / max(norm, 1e-12))
        path = max(c * l_h + (1.0 - c) * l_r, L_MIN)
        return (gain * math.sqrt(float(v_a @ v_a)) / path * shrink) * predicted

    def _decide(self) -> None:
        """After sample t − 1: at T0 the reference and its rate; at every T_i the targets of c and g."""
        t, t0, dT = self.t, self.config.t0, self.config.delta_t
        gc = self.goal_config
        if t == t0:
            miss = np.linalg.norm(self._rd[:, :, t0] - (self.goal - self.p_h), axis=-1)  # (N_e, K) [m]
            near = np.where((miss <= gc.tolerance) & self._allowed, self._cum_ref, np.inf)
            pick = near if np.isfinite(near).any() else np.where(self._allowed, miss, np.inf)
            if not np.isfinite(pick).any():
                pick = miss
            self.reference, self.rate_index = (int(i) for i in np.unravel_index(np.argmin(pick), pick.shape))
            self.late_at = int(math.ceil(gc.late_from * self.reference_length))
        if t < t0 or (t - t0) % dT or t0 < t < t0 + gc.first_ramp * dT:
            return
        k = t - self.ramp_start
        self.c_from = ramp(self.c_from, self.c_to, k, self._ramp_len)
        self.g_from = ramp(self.g_from, self.g_to, k, self._ramp_len)
        self._ramp_len = gc.first_ramp * dT if t == t0 else dT
        self.c_to = (gc.c_scale * float(self.table.c(self.nearest, self.reference)) if gc.c is None
                     else float(gc.c))
        late = t >= self.late_at or self._since > 0
        self.g_to = gc.late_gain if late else 0.0
        self.ramp_start = t

    def finish(self, human_length: int) -> np.ndarray:
        """Emit the rest after the person stopped: up to the longer of their movement and the retimed reference."""
        end = max(human_length, self.reference_length, self.t)
        return np.array([self.push(np.zeros(3)) for _ in range(self.t, end)]).reshape(-1, 3)

    @property
    def velocity(self) -> np.ndarray:
        """The altered velocities so far (t, 3) [m/s]."""
        return np.array(self._v_a).reshape(-1, 3)
