"""The smooth corrector's problem: problem (15) plus what an observer sees, as batched episodes of the smooth scheme.

Episodes replay D_¬e training trials through the arithmetic of :class:`kinencode.alter.smooth.SmoothAlterer`. The
state is :data:`N_SMOOTH_STATE` values (:func:`smooth_state`), the actions the gain levels :data:`GAINS`, the reward
the shaped reward of :func:`kinencode.corrector.env.reward` plus gain, jerk and switching penalties and, where the
endpoint is judged, ε̂ and the plausibility checks (:func:`plausible_episodes`).

State, actions and reward in full: docs/corrector.md, "The episodes, state, actions and reward".
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from kinencode import signals
from kinencode.alter.online import squared_distances, time_major
from kinencode.alter.smooth import aim_correction, min_jerk, ramp, remaining, rest_plan, rested_references, resting
from kinencode.corrector.config import CorrectorConfig
from kinencode.corrector.env import episode_constants, episode_humans, reward, semi_mdp_step, state
from kinencode.model import decision
from kinencode.model.blending import WTable, blend
from kinencode.model.plausibility import CHECKS, HumanRanges, figures

if TYPE_CHECKING:
    from kinencode.model.encoder import Encoder

__all__ = ["GAINS", "N_SMOOTH_STATE", "SmoothCorrectionEnv", "plausible_episodes", "smooth_state"]

GAINS = np.array([0.0, 0.25, 0.5, 0.75, 1.0, 1.5])
"""The graded actions: target gain levels g of :func:`kinencode.alter.smooth.aim_correction` (1: close the predicted
error exactly as the movement ends)."""

N_SMOOTH_STATE = 21


def smooth_state(t: np.ndarray | int, p_h: np.ndarray, p_a: np.ndarray, v_h: np.ndarray, v_a: np.ndarray,
                 c: np.ndarray | float, gain: np.ndarray | float, ref_len: np.ndarray | int, predicted: np.ndarray,
                 k_s: float, *, config: CorrectorConfig) -> np.ndarray:
    """The smooth corrector's state (..., 21) from positions [m] relative to the start, the last velocities [m/s]
    and the error predicted at the end [m]."""
    base = state(p_h, p_a, v_h, v_a, k_s, position_scale=config.position_scale, error_scale=config.error_scale,
                 velocity_scale=config.velocity_scale, k_out=config.k_out)
    shape = p_h.shape[:-1]
    t = np.broadcast_to(np.asarray(t, np.float64), shape)
    extra = np.stack([np.linalg.norm(v_h, axis=-1) / config.velocity_scale, t / k_s,
                      np.broadcast_to(np.asarray(c, np.float64), shape),
                      np.broadcast_to(np.asarray(gain, np.float64), shape),
                      np.maximum(1.0 - t / np.maximum(np.asarray(ref_len, np.float64), 1.0), 0.0)], axis=-1)
    return np.concatenate([base, extra, predicted / config.error_scale], axis=-1)


def plausible_episodes(v_a: np.ndarray, horizon: np.ndarray, ranges: HumanRanges, dt: float) -> np.ndarray:
    """Whether each episode's v_a (B, T, 3) [m/s], cut to its horizon (B,), passes every check of
    :func:`kinencode.model.plausibility.check`: the same figures, the jumps at every sample, as ``evaluate`` judges."""
    t = np.arange(v_a.shape[1])
    v = np.where(t[None, :, None] < horizon[:, None, None], v_a, 0.0)
    lens = np.maximum(np.asarray(signals.signal_length(v), np.int64), 1)
    f = figures(v, lens, dt=dt)
    ok = f["n_peaks"] == 1
    for name in CHECKS[1:]:
        lo, hi = ranges.range(name)
        ok &= (f[name] >= lo) & (f[name] <= hi)
    return ok


class SmoothCorrectionEnv:
    """B episodes of the smooth scheme with a graded correction, stepped together one sample at a time.

    Args:
        table: w̃ for the wanted e_des.
        not_encoding: D_¬e velocities (N_ne, H, 3) [m/s], the table's rows (the episodes' trials).
        encoding: D_e velocities (N_e, H, 3) [m/s], the table's columns.
        dt: sampling time [s].
        encoder: ε̂, for the end-of-movement encoding reward (None: that term is 0).
        config: reward, horizon and online settings.
        leave_one_out: an episode's own trial is never its nearest D_¬e trial η (training: the stream then sees its
            trial as it would a new person's, whose future η only predicts; without it η is the trial itself from
            T0 on and the predicted end is exact). The episode is then the alterer run on D_¬e without that trial.
        ranges: the human ranges of the plausibility reward (None: that term is 0).
        humans: the episodes' human streams (N, H, 3) [m/s], when they are not the table's rows (the select split's
            D_¬e trials, on which the snapshots are chosen; never among η's candidates, so ``leave_one_out`` has
            nothing to leave out); default: ``not_encoding``.
    """

    n_state = N_SMOOTH_STATE
    n_actions = len(GAINS)

    def __init__(self, table: WTable, not_encoding: np.ndarray, encoding: np.ndarray, *, dt: float,
                 encoder: Encoder | None = None, config: CorrectorConfig = CorrectorConfig(),
                 leave_one_out: bool = False, ranges: HumanRanges | None = None,
                 humans: np.ndarray | None = None) -> None:
        self.table, self.config, self.dt, self.encoder, self.ranges = table, config, dt, encoder, ranges
        self.leave_one_out = leave_one_out and humans is None
        self.e_des = table.e_des
        self._ne = np.asarray(not_encoding, np.float64)
        self._en = np.asarray(encoding, np.float64)
        self.horizon = self._ne.shape[1]
        self._humans = self._ne if humans is None else episode_humans(humans, self.horizon)
        self._humans_len = np.asarray(signals.signal_length(self._humans), np.int64)
        self._en_len = np.asarray(signals.signal_length(self._en), np.int64)
        # Exactly what SmoothAlterer reads for its one reference: the references brought to rest, what is to come.
        self._en_rest, self._d_ref, self._l_ref = rested_references(self._en, dt, self.horizon)
        self._d_ne, self._l_ne = remaining(self._ne, dt)
        self.k_s, self.r_in, self.r_exit, self.t_end = episode_constants(self._ne, self._en, config)
        self._ne_by_t, self._en_by_t = time_major(self._ne), time_major(self._en)

    @property
    def deciding(self) -> bool:
        """Whether the current sample is a decision instant T0 + iΔT."""
        return self.t >= self.config.online.t0 and (self.t - self.config.online.t0) % self.config.online.delta_t == 0

    def reset(self, trials: np.ndarray) -> np.ndarray:
        """Start one episode per human index (B,); run the pass-through up to T0; return the state at T0 (B, 18)."""
        trials = np.asarray(trials, dtype=np.int64)
        b = len(trials)
        length = max(self.horizon, self.t_end) + 1
        self.v_h_all = np.zeros((b, length, 3))
        self.v_h_all[:, : self.horizon] = self._humans[trials]
        self.v_a_all = np.zeros((b, length, 3))
        self.trials = trials
        self.t = 0
        self.c_from = np.ones(b)
        self.c_to = np.ones(b)
        self.g_from = np.zeros(b)
        self.g_to = np.zeros(b)
        self.gain = np.zeros(b)
        self.ramp_start = 0
        self.reference = np.zeros(b, dtype=np.int64)
        self.nearest = np.zeros(b, dtype=np.int64)
        self.nearest_now = np.zeros(b, dtype=np.int64)
        self.eta_from = np.zeros(b, dtype=np.int64)
        self.eta_to = np.zeros(b, dtype=np.int64)
        self._cum_ne = np.zeros((b, len(self._ne)))
        if self.leave_one_out:
            # The episode's own trial is not among its candidates for η: a new person's movement never is.
            self._cum_ne[np.arange(b), trials] = np.inf
        self._cum_en = np.zeros((b, len(self._en)))
        self.p_h = np.zeros((b, 3))
        self.p_a = np.zeros((b, 3))
        self.v_h = np.zeros((b, 3))
        self.v_a = np.zeros((b, 3))
        self._moving = np.zeros((b, 3))
        self._before = np.zeros((b, 3))
        self._rest_slope = np.zeros((b, 3))
        self._rest_length = np.ones(b, np.int64)
        self._since_moving = np.zeros(b, np.int64)
        self.inside = np.zeros(b, dtype=bool)
        self.alive = np.ones(b, dtype=bool)
        self.scores = np.full(b, np.nan)
        self.plausible = np.zeros(b, bool)
        self.final_distance = np.full(b, np.nan)
        while self.t < self.config.online.t0:
            self._advance()
        return self.state()

    @property
    def final_time(self) -> np.ndarray:
        """t at which each episode's endpoint is judged, H − 1 with H = max(len v_h, len v_r) (as ``evaluate``)."""
        h = np.maximum(self._humans_len[self.trials], self._en_len[self.reference])
        return np.minimum(h - 1, self.t_end)

    def state(self) -> np.ndarray:
        """The state of every episode (B, 18)."""
        d_eta, d_ref, _, _ = self._future(self.t, 1.0)
        predicted = (self.p_h - self.p_a) + (1.0 - self.c_to)[:, None] * (d_eta - d_ref)
        return smooth_state(self.t, self.p_h, self.p_a, self.v_h, self.v_a, self.c_to, self.g_from,
                            self._en_len[self.reference], predicted, self.k_s, config=self.config)

    def _future(self, t: int, s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(D_η, D_r, L_η, L_r) at sample t for every episode, η blended as in ``SmoothAlterer._future``."""
        b = len(self.trials)
        if t < self._d_ne.shape[1]:
            d_eta = (1.0 - s) * self._d_ne[self.eta_from, t] + s * self._d_ne[self.eta_to, t]
            l_eta = (1.0 - s) * self._l_ne[self.eta_from, t] + s * self._l_ne[self.eta_to, t]
        else:
            d_eta, l_eta = np.zeros((b, 3)), np.zeros(b)
        if t < self._d_ref.shape[1]:
            d_ref, l_ref = self._d_ref[self.reference, t], self._l_ref[self.reference, t]
        else:
            d_ref, l_ref = np.zeros((b, 3)), np.zeros(b)
        return d_eta, d_ref, l_eta, l_ref

    def _advance(self) -> None:
        """One sample of the smooth scheme for every episode (SmoothAlterer.push, vectorised)."""
        on = self.config.online
        t = self.t
        k = t - self.ramp_start
        c = ramp(self.c_from, self.c_to, k, on.delta_t)
        self.gain = ramp(self.g_from, self.g_to, k, on.delta_t)
        v_h = self.v_h_all[:, t]
        v_r = self._en_rest[self.reference, t] if t < self._en_rest.shape[1] else np.zeros_like(v_h)
        moving = np.any(v_h != 0, axis=1) | (t == 0)
        self._since_moving = np.where(moving, 0, self._since_moving + 1)
        self._before = np.where(moving[:, None], self._moving, self._before)
        self._moving = np.where(moving[:, None], v_h, self._moving)
        stopped = self._since_moving == 1
        if stopped.any():
            slope, length = rest_plan(self._moving[stopped], self._before[stopped], self.dt)
            self._rest_slope[stopped], self._rest_length[stopped] = slope, length
        v_blend = np.where(moving[:, None], v_h,
                           resting(self._moving, self._rest_slope, self._since_moving, self._rest_length))
        v_a = blend(v_blend, v_r, c[:, None])
        if t >= on.t0:
            v_a = v_a + aim_correction(self.p_h - self.p_a, c, *self._future(t, float(min_jerk(k / on.delta_t))), v_a,
                                       self.gain)
        if t < self.horizon:
            matched = v_h if on.match == "human" else v_a
            self._cum_ne += squared_distances(self._ne_by_t[t], matched)
            if t < on.t0:
                self._cum_en += squared_distances(self._en_by_t[t], v_h)
        self.nearest_now = np.argmin(self._cum_ne, axis=1)
        self.p_h = self.p_h + self.dt * v_h
        self.p_a = self.p_a + self.dt * v_a
        self.v_h, self.v_a = v_h, v_a
        self.v_a_all[:, t] = v_a
        self.t = t + 1
        if self.t == on.t0:
            self.reference = np.argmin(self._cum_en, axis=1)
        if self.deciding:
            # SmoothAlterer._decide: the last ramp has ended; c heads for the table's new value, g holds until the
            # action of this instant (step) sets its target.
            k = self.t - self.ramp_start
            self.c_from = ramp(self.c_from, self.c_to, k, on.delta_t)
            self.g_from = ramp(self.g_from, self.g_to, k, on.delta_t)
            self.g_to = self.g_from.copy()
            self.nearest = self.nearest_now
            self.eta_from = self.nearest if self.t == on.t0 else self.eta_to
            self.eta_to = self.nearest
            self.c_to = self.table.c(self.nearest, self.reference).astype(np.float64)
            self.ramp_start = self.t

    def _encoding_reward(self, judged: np.ndarray) -> np.ndarray:
        """What an observer and ε̂ make of the movement, for the episodes whose endpoint is judged now (0 for the
        others, (B,)): k_eps·(2·score − 1) + k_plausible·(±1 as every plausibility check passes or not)."""
        out = np.zeros(len(judged))
        if not judged.any():
            return out
        idx = np.flatnonzero(judged)
        if self.encoder is not None:
            ref_len = np.maximum(self._en_len[self.reference[idx]], 1)
            v = self.v_a_all[idx]
            v = np.where(np.arange(v.shape[1])[None, :, None] < ref_len[:, None, None], v, 0.0)
            self.scores[idx] = decision.score(np.atleast_1d(self.encoder.predict(v)), self.e_des)
            out[idx] = self.config.k_eps * (2.0 * self.scores[idx] - 1.0)
        if self.ranges is not None:
            self.plausible[idx] = plausible_episodes(self.v_a_all[idx], self.final_time[idx] + 1, self.ranges, self.dt)
            out[idx] += self.config.k_plausible * (2.0 * self.plausible[idx] - 1.0)
        return out

    def step(self, action: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
        """Advance one sample; at a decision instant ``action`` (B,) picks the new gain level. (state, r, terminated,
        truncated) as :meth:`CorrectionEnv.step`."""
        cfg = self.config
        switch = np.zeros(len(self.alive))
        if self.deciding and action is not None:
            self.g_to = GAINS[np.asarray(action)]
            switch = np.abs(self.g_to - self.g_from)
        prev = self.v_a_all[:, self.t - 1].copy()
        prev2 = self.v_a_all[:, self.t - 2].copy()
        self._advance()
        t = self.t - 1  # the sample just produced
        jerk = np.sum(((self.v_a - 2 * prev + prev2) / self.dt**2) ** 2, axis=-1) * self.dt
        r, inside, left = reward(self.p_h - self.p_a, np.zeros((len(self.alive), 1)), self.v_h, self.inside,
                                 config=cfg, r_in=self.r_in, r_exit=self.r_exit)
        r = r - cfg.k_gain * self.gain - cfg.k_jerk * jerk - cfg.k_switch * switch
        judged = t == self.final_time
        self.final_distance[judged] = np.linalg.norm(self.p_h - self.p_a, axis=1)[judged]
        r = r + self._encoding_reward(judged & self.alive)
        terminated = left | ~self.alive
        r = np.where(self.alive, r, 0.0)
        self.inside = inside
        self.alive = self.alive & ~left
        return self.state(), r, terminated, self.t >= self.t_end

    def step_decision(self, action: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, bool]:
        """Hold a gain level (B,) from this decision instant to the next one: one semi-MDP step, as
        :meth:`CorrectionEnv.step_decision`."""
        return semi_mdp_step(self, action, then=None)  # None: the level ramps on, no new target
