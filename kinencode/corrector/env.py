"""The corrector's environment (Sec. IV): the online scheme with eq. (16) as B episodes, and the shaped reward.

Reward shaping after De Lellis et al., "Guaranteeing control requirements via reward shaping in reinforcement
learning", IEEE TCST 2024: r_in and r_exit make a run that satisfies the terminal condition earn at least σ.
"""

from __future__ import annotations

import numpy as np

from kinencode import signals
from kinencode.alter.online import correction, squared_distances, time_major
from kinencode.corrector.config import CorrectorConfig
from kinencode.errors import InputError
from kinencode.model.blending import WTable, blend

__all__ = ["ALPHAS", "N_STATE", "CorrectionEnv", "episode_constants", "episode_humans", "reward", "semi_mdp_step",
           "settling_time", "shaping_constants", "state"]

ALPHAS = np.array([[(a >> i) & 1 for i in range(3)] for a in range(8)], dtype=np.float64)
"""The 8 actions: row a is α ∈ {0,1}³ with α_i = bit i of a (x, y, z)."""

N_STATE = 13
"""[p_h, p_a, v_h, v_a] (12 values) plus k_s."""


def shaping_constants(sigma: float, gamma: float, k_s: float, k_out: int, r_max: float = 0.0,
                      r_G_max: float = 0.0) -> tuple[float, float]:
    """r_in and r_exit of the shaped reward, so that a run outside for k_s steps then inside for ever earns σ.

    ``r_in = σ(1−γ)/γ^{k_s} − r_max(1−γ^{k_s})/γ^{k_s} − r_G_max`` and
    ``r_exit = σ·γ^{−k_out} + r_max/(1−γ) − (r_G_max + r_in)(γ^{−k_out} − 1)/(1−γ)``: leaving the region costs more
    than anything earned inside within k_out steps. k_s and k_out in samples.
    """
    g_ks = gamma ** k_s
    r_in = sigma * (1 - gamma) / g_ks - r_max * (1 - g_ks) / g_ks - r_G_max
    g_out = gamma ** (-k_out)
    r_exit = sigma * g_out + r_max / (1 - gamma) - (r_G_max + r_in) * (g_out - 1) / (1 - gamma)
    return float(r_in), float(r_exit)


def settling_time(not_encoding: np.ndarray, encoding: np.ndarray, factor: float = 1.1) -> float:
    """k_s [samples] = max(factor × longest training trial, length of v_r); v_r is a training trial, so its max."""
    longest = max(int(np.max(signals.signal_length(not_encoding))), int(np.max(signals.signal_length(encoding))))
    return max(factor * longest, float(np.max(signals.signal_length(encoding))))


def reward(error: np.ndarray, alpha: np.ndarray, v_h: np.ndarray, was_inside: np.ndarray, *, config: CorrectorConfig,
           r_in: float, r_exit: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The shaped reward of the step into a state, batched over (B,): returns (r, inside, left).

    ``error`` = p_h − p_a [m] and ``v_h`` [m/s] of the new state, ``alpha`` the α applied, ``was_inside`` whether
    the previous state was in the goal region. ``left`` marks the step that leaves it (the episode's end).
    """
    dist = np.linalg.norm(error, axis=-1)
    inside = (dist <= config.delta_pos) & (np.linalg.norm(v_h, axis=-1) <= config.delta_vel)
    left = np.asarray(was_inside) & ~inside
    r_c = np.where(inside, r_in, np.where(left, r_exit, 0.0))
    return -config.k_r * dist - config.k_alpha * np.max(alpha, axis=-1) + r_c, inside, left


def state(p_h: np.ndarray, p_a: np.ndarray, v_h: np.ndarray, v_a: np.ndarray, k_s: float, *, position_scale: float,
           error_scale: float, velocity_scale: float, k_out: int) -> np.ndarray:
    """ξ in the network's coordinates, each of order one: (..., 3) each -> (..., 13).

    [p_h / position_scale, (p_h − p_a) / error_scale, v_h / velocity_scale, (v_h − v_a) / velocity_scale, k_s / k_out]:
    an invertible linear map of [p_h, p_a, v_h, v_a, k_s], so the same information, but the quantity the terminal
    condition is about, p_h − p_a (tens of mm), is an input of its own with the goal region's edge at 1 instead of a
    small difference of two inputs of order 4.
    """
    k = np.broadcast_to(k_s / k_out, p_h.shape[:-1] + (1,))
    return np.concatenate([p_h / position_scale, (p_h - p_a) / error_scale, v_h / velocity_scale,
                           (v_h - v_a) / velocity_scale, k], axis=-1)


def episode_constants(not_encoding: np.ndarray, encoding: np.ndarray,
                      config: CorrectorConfig) -> tuple[float, float, float, int]:
    """(k_s [samples], r_in, r_exit, the time limit t_end [samples]) of the episodes over these sets."""
    k_s = settling_time(not_encoding, encoding, config.settling_factor)
    r_in, r_exit = shaping_constants(config.sigma, config.gamma, k_s, config.k_out, config.r_max, config.r_g_max)
    t_end = config.k_out - 2
    if t_end <= config.online.t0:
        raise InputError(f"k_out = {config.k_out} leaves no step after T0 = {config.online.t0}")
    return k_s, r_in, r_exit, t_end


def episode_humans(humans: np.ndarray, horizon: int) -> np.ndarray:
    """Human streams (N, H', 3) [m/s] for an environment of ``horizon`` samples: zero-padded to it, or refused when
    they move beyond it."""
    humans = np.asarray(humans, np.float64)
    if humans.ndim != 3 or humans.shape[2] != 3 or not len(humans):
        raise InputError(f"the episodes' human streams must be (N, H, 3) with N > 0, got {humans.shape}")
    if humans.shape[1] > horizon:
        if np.any(humans[:, horizon:]):
            raise InputError(f"a human stream moves after the environment's horizon of {horizon} samples")
        humans = humans[:, :horizon]
    out = np.zeros((len(humans), horizon, 3))
    out[:, : humans.shape[1]] = humans
    return out


def semi_mdp_step(env, action: np.ndarray, *, then: np.ndarray | None):
    """From a decision instant to the next one (or the time limit): ``action`` on the first sample, ``then`` on the
    held ones. Returns (state at the next decision, R = Σ_k γ^k r_k, γ^m with m the samples held, terminated,
    truncated); an episode that ends in between gets R up to its end and terminated = True."""
    if not env.deciding:
        raise RuntimeError(f"step_decision at t = {env.t}, not a decision instant")
    gamma = env.config.gamma
    ret = np.zeros(len(env.alive))
    terminated = ~env.alive
    m = 0
    a = action
    while True:
        obs, r, term, truncated = env.step(a)
        a = then
        ret += gamma ** m * r
        terminated = terminated | term
        m += 1
        if truncated or env.deciding:
            break
    return obs, ret, np.full(len(ret), gamma ** m), terminated, truncated


class CorrectionEnv:
    """B episodes of the online scheme with eq. (16), stepped together one sample at a time.

    Each episode replays one D_¬e training trial as the human stream, exactly as :class:`OnlineAlterer` does (same
    operations in the same order): before T0 the output is the human sample; at T0 the reference is the D_e trial
    nearest over the first T0 samples; at every T0 + iΔT, c = w̃(nearest D_¬e trial over the samples so far, v_r),
    applied from that sample on; after T0, ``v_a = c·v_h + (1−c)·v_r + k_u·α⊙(p_h − p_a)``. Positions start at 0
    (relative to the trial's start).

    Args:
        table: w̃ for the wanted e_des.
        not_encoding: D_¬e velocities (N_ne, H, 3) [m/s], the table's rows in order (the episodes' trials).
        encoding: D_e velocities (N_e, H, 3) [m/s], the table's columns in order.
        dt: sampling time [s].
        config: the reward, horizon and online settings.
        humans: the episodes' human streams (N, H, 3) [m/s], when they are not the table's rows (the select split's
            D_¬e trials, on which the snapshots are chosen); default: ``not_encoding``.
    """

    def __init__(self, table: WTable, not_encoding: np.ndarray, encoding: np.ndarray, *, dt: float,
                 config: CorrectorConfig = CorrectorConfig(), humans: np.ndarray | None = None) -> None:
        self.table, self.config, self.dt = table, config, dt
        self._ne = np.asarray(not_encoding, np.float64)
        self._en = np.asarray(encoding, np.float64)
        self.horizon = self._ne.shape[1]
        self._humans = self._ne if humans is None else episode_humans(humans, self.horizon)
        self.k_s, self.r_in, self.r_exit, self.t_end = episode_constants(self._ne, self._en, config)
        self._ne_by_t, self._en_by_t = time_major(self._ne), time_major(self._en)

    @property
    def deciding(self) -> bool:
        """Whether the current sample is a decision instant T0 + iΔT (a new action is taken)."""
        return (self.t - self.config.online.t0) % self.config.online.delta_t == 0

    def reset(self, trials: np.ndarray) -> np.ndarray:
        """Start one episode per human index in ``trials`` (B,); run the pass-through up to T0; return ξ(T0) (B, 13)."""
        trials = np.asarray(trials, dtype=np.int64)
        b = len(trials)
        length = max(self.horizon, self.t_end)
        self.v_h_all = np.zeros((b, length, 3))
        self.v_h_all[:, : self.horizon] = self._humans[trials]
        self.trials = trials
        self.t = 0
        self.c = np.ones(b)
        self.reference = np.zeros(b, dtype=np.int64)
        self.nearest = np.zeros(b, dtype=np.int64)
        self._cum_ne = np.zeros((b, len(self._ne)))
        self._cum_en = np.zeros((b, len(self._en)))
        self.p_h = np.zeros((b, 3))
        self.p_a = np.zeros((b, 3))
        self.v_h = np.zeros((b, 3))
        self.v_a = np.zeros((b, 3))
        self.inside = np.zeros(b, dtype=bool)
        self.alive = np.ones(b, dtype=bool)
        while self.t < self.config.online.t0:
            self._advance(np.zeros((b, 3)))
        return self.state()

    def state(self) -> np.ndarray:
        """ξ of every episode, scaled (B, 13)."""
        c = self.config
        return state(self.p_h, self.p_a, self.v_h, self.v_a, self.k_s, position_scale=c.position_scale,
                      error_scale=c.error_scale, velocity_scale=c.velocity_scale, k_out=c.k_out)

    def _advance(self, alpha: np.ndarray) -> None:
        """One sample of the online scheme for every episode (OnlineAlterer.push and _decide, vectorised)."""
        on = self.config.online
        t = self.t
        v_h = self.v_h_all[:, t]
        if t < on.t0:
            v_a = v_h.copy()
        else:
            v_r = self._en[self.reference, t] if t < self.horizon else np.zeros_like(v_h)
            v_a = blend(v_h, v_r, self.c) + correction(self.p_h, self.p_a, alpha, on.k_u)
        if t < self.horizon:
            matched = v_h if on.match == "human" else v_a
            self._cum_ne += squared_distances(self._ne_by_t[t], matched)
            if t < on.t0:
                self._cum_en += squared_distances(self._en_by_t[t], v_h)
        self.p_h = self.p_h + self.dt * v_h
        self.p_a = self.p_a + self.dt * v_a
        self.v_h, self.v_a = v_h, v_a
        self.t = t = t + 1
        if t == on.t0:
            self.reference = np.argmin(self._cum_en, axis=1)
        if t >= on.t0 and (t - on.t0) % on.delta_t == 0:
            self.nearest = np.argmin(self._cum_ne, axis=1)
            self.c = self.table.c(self.nearest, self.reference).astype(np.float64)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
        """Apply action indices (B,) for one sample; returns (ξ', r, terminated, truncated).

        The caller holds an action between decision instants (see :attr:`deciding`). Episodes that already ended
        keep stepping but get r = 0 and stay terminated; ``truncated`` is the time limit t = k_out − 2 (all at once).
        """
        alpha = ALPHAS[np.asarray(action)]
        self._advance(alpha)
        r, inside, left = reward(self.p_h - self.p_a, alpha, self.v_h, self.inside, config=self.config, r_in=self.r_in,
                                 r_exit=self.r_exit)
        terminated = left | ~self.alive
        r = np.where(self.alive, r, 0.0)
        self.inside = inside
        self.alive = self.alive & ~left
        return self.state(), r, terminated, self.t >= self.t_end

    def step_decision(self, action: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, bool]:
        """Hold action indices (B,) from this decision instant to the next one (or the time limit): one semi-MDP step.

        Returns (ξ at the next decision, R = Σ_k γ^k r_k over the held samples, the discount γ^m with m the samples
        held, terminated, truncated). An episode that ends in between gets R up to and including its end (r_exit)
        and terminated = True; rewards after its end are 0. Must be called at a decision instant.
        """
        return semi_mdp_step(self, action, then=action)

    @property
    def final_time(self) -> np.ndarray:
        """t at which each episode's p is judged, H − 1 with H = max(len v_h, len v_r) (as ``evaluate``), (B,)."""
        h = np.maximum(signals.signal_length(self._humans[self.trials]),
                       signals.signal_length(self._en[self.reference]))
        return np.minimum(np.asarray(h, np.int64) - 1, self.t_end)
