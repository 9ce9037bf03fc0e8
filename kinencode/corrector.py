"""The terminal-condition corrector (Sec. IV): environment, shaped reward, DQN, training and policy.

The online alterer (:mod:`kinencode.online`) encodes the information but its endpoint drifts from the person's:
eq. (16) adds ``v_u = k_u·α⊙(p_h − p_a)`` with α ∈ {0,1}³ chosen by a policy every ΔT samples, so that the
terminal condition of problem (15), ``‖p_h − p_a‖ ≤ δ_pos`` once the person has stopped, holds. This module trains
that policy with DQN and reads top to bottom like a single-file RL algorithm:

1. **Environment** (:class:`CorrectionEnv`): a batch of episodes stepped together. An episode replays one training
   trial of D_¬e through exactly the online scheme of :class:`kinencode.online.OnlineAlterer` (pass-through before
   T0, reference chosen at T0, nearest D_¬e trial, c from the w̃ table every ΔT samples, eq. (16) applied as the
   alterer applies it); a test checks that both give the same v_a for the same α sequence. The state is
   ξ = [p_h, p_a, v_h, v_a] plus k_s (13 values), shown to the network in the equivalent coordinates
   [p_h / 0.1 m, (p_h − p_a) / 20 mm, v_h / 1 m/s, (v_h − v_a) / 1 m/s, k_s / k_out] (positions relative to the
   trial's start, the last velocities), so every input is of order one and the error the goal region is about is
   an input of its own. 8 discrete actions: all α ∈ {0,1}³ (:data:`ALPHAS`, action a has bit i = α_i).
   A new action every ΔT samples, held in between; one transition per decision (the reference: every sample).
2. **Reward** (:func:`reward`): ``−k_r‖p_a − p_h‖ − k_α‖α‖∞ + r^c``, r^c = r_in inside the goal region
   (``‖p_h − p_a‖ ≤ δ_pos`` and ``‖v_h‖ ≤ δ_vel``), r_exit on the step that leaves it, 0 otherwise; r_in and r_exit
   from the closed forms of :func:`shaping_constants`. An episode ends (terminally) on leaving the goal region, or
   is cut at t = k_out − 2; returns are discounted from T0.
3. **DQN** (:func:`train_corrector`): a 2 × 128 ReLU Q-network, Adam, replay buffer, MSE on semi-MDP targets,
   a target network, ε-greedy per episode; the 100-episode moving average of the discounted return against σ.
4. **Policy** (:class:`Policy`): the greedy network as a pure NumPy forward pass, implementing the online
   :class:`kinencode.online.Corrector` protocol; saved to / loaded from ``.npz``.

Deviations from the reference implementation, each measured on the default study (seeds 0–2, table below):

* ``n_envs`` episodes run at once, collected with the current network, then learned from: ``gradient_steps``
  gradient steps per decision step of the batch, after which the target network is copied — once per batch of ``n_envs`` episodes, not after every
  single episode. Each episode still has its own ε = max(ε_floor, 0.995^episode).
* **Semi-MDP transitions** (:meth:`CorrectionEnv.step_decision`): the action is held for ΔT samples, so one
  transition is stored per decision instant, not per sample: (ξ at the decision, a, R = Σ_{k<m} γ^k r over the m
  held samples, ξ at the next decision, γ^m, terminated if the episode left the goal region in between). Q-learning
  on the intermediate samples (as the reference does) would max over actions the agent cannot take until the next
  decision, an ill-posed target; with ~19 decisions per episode values also propagate in few target copies. The
  last decision before the time limit holds for 8 samples (γ^8). ``gradient_steps`` gradient steps per decision step
  of the batch.
* **Model selection on training trials** (``select_every``, ``select_by``): every ``select_every`` = 16 episodes
  (and at the end) the greedy policy runs once, without exploration, on every D_¬e training trial; the weights with
  the best fraction of trials satisfying the terminal condition as ``evaluate`` judges it (‖p_h − p_a‖ ≤ δ_pos at
  H − 1 and never left the goal region; ``select_by="constraint"``, the default; ties by the mean discounted return)
  are the trained policy. The validation trials are never seen. The greedy policy's quality fluctuates from one
  evaluation to the next (constraint rate 0.62–0.85, return 1.0e4–1.36e4 on seed 0) and does not improve steadily,
  so the last weights are a lottery ticket. ``select_by="return"`` (the paper's objective) picked weaker policies on
  seed 1 (validation 0.625 / 0.537); ``"joint"`` (terminal condition and ε̂ success, problem (15)'s two
  requirements) favours encoding (seed 0: 0.613 / 0.625, seed 1: 0.637 / 0.662).
* ``stop_at_sigma`` is off by default: the moving average reaches σ by episode ~99 whatever the policy (random α
  already earns more than σ), so stopping there would only shorten the model selection's search.
* The network learns ``reward_scale``·r (1e-3 by default) so that its targets are of order 1–100 instead of
  1e4–1e5; scaling every reward by one positive constant leaves the greedy policy unchanged. Returns and the
  curve against σ are reported in the unscaled reward.
* The cut at t = k_out − 2 is a time limit, not a terminal state: its target bootstraps (the state holds no time).

Measured on the default study (validation trials that do not encode, n = 80; final ≤ 20 mm / success ε̂ > 0.5 /
clipped ε̂ > 0.9 / mean final distance; online without corrector: 0.175 / 0.838 / 0.550 / 36.9 mm):

=========================================  ==========================  ==========================  ==========================
online_corrector                           seed 0                      seed 1                      seed 2
=========================================  ==========================  ==========================  ==========================
per-sample n-step DQN (previous)           0.65 / 0.46                 0.46–0.68 / 0.41–0.53 (seeds 1–3)
semi-MDP, select by return every 48        0.812 / 0.550 / 0.500 / 14.0  0.625 / 0.537 / 0.512 / 17.2  0.938 / 0.512 / 0.475 / 11.7
semi-MDP, select by constraint every 16    0.850 / 0.575 / 0.512 / 13.2  0.750 / 0.550 / 0.487 / 15.1  0.938 / 0.512 / 0.475 / 11.7
  + Huber loss                             0.887 / 0.487 / 0.412 / 12.9
  + Huber, lr 3e-4                                                     0.875 / 0.400 / 0.362 / 13.6
  + double DQN                                                         0.762 / 0.588 / 0.487 / 15.1
  + 8 gradient steps per decision step     0.800 / 0.338 / 0.287 / 14.1  0.762 / 0.500 / 0.463 / 15.8
=========================================  ==========================  ==========================  ==========================

Training: 1100 episodes in 40–60 s on 2 shared cores (about 20 s of it the model selection); the moving average
reaches σ at episode 99–230. The default is the "select by constraint every 16" row.

What the shaped reward asks for, measured on the default study (``python`` diagnostics, not a test): correcting on
every axis all the time earns a mean discounted return of ≈ 12 800, more than "correct only once the person slows
below 0.5 m/s" (≈ 10 400), because entering the goal region with an error near δ_pos risks being dragged out by the
reference's tail (r_exit ≈ −2.7e5), and a corrected sample costs only k_α = 10 against r_in ≈ 530. So the reward's
optimum corrects during the movement too, which costs encoding success; the learned policies sit between the two.
"""

from __future__ import annotations

import csv
import dataclasses
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch
from torch import nn
from tqdm.auto import tqdm

from kinencode import blending, signals
from kinencode.blending import WTable
from kinencode.online import OnlineConfig
from kinencode.errors import InputError

if TYPE_CHECKING:
    from kinencode.bundle import Bundle

__all__ = [
    "ALPHAS",
    "CorrectionEnv",
    "CorrectorConfig",
    "Policy",
    "TrainingHistory",
    "bench_corrector",
    "reward",
    "save_training_curve",
    "settling_time",
    "shaping_constants",
    "train_corrector",
]

ALPHAS = np.array([[(a >> i) & 1 for i in range(3)] for a in range(8)], dtype=np.float64)
"""The 8 actions: row a is α ∈ {0,1}³ with α_i = bit i of a (x, y, z)."""

N_STATE = 13
"""[p_h, p_a, v_h, v_a] (12 values) plus k_s."""


# ----------------------------------------------------------------------------------------------------------------------
# Settings


@dataclasses.dataclass(frozen=True)
class CorrectorConfig:
    """Settings of the corrector's environment, reward and DQN training (PAPER_NOTES §2–3)."""

    online: OnlineConfig = OnlineConfig()
    """T0, ΔT, matching and k_u [1/s] of the online scheme the episodes replay (the alterer's defaults)."""
    delta_pos: float = 0.020
    """δ_pos [m]: the goal region's radius on ‖p_h − p_a‖ (20 mm)."""
    delta_vel: float = 0.040
    """δ_vel [m/s]: the goal region needs ‖v_h‖ ≤ δ_vel, i.e. the person has stopped. 0.040 m/s is the study's
    offset threshold (a recording ends when the speed falls below about 40 mm/s, then v_h is 0-padded), so the
    region becomes reachable at the end of the person's movement."""
    k_r: float = 10.0
    """Weight of the position error [1/m] (0.01 per mm)."""
    k_alpha: float = 10.0
    """Weight of ‖α‖∞, the cost of correcting at all on a sample."""
    sigma: float = 1e4
    """σ: the discounted return a policy satisfying the terminal condition reaches."""
    k_out: int = 200
    """k_out [samples]: the episode's horizon; episodes are cut at t = k_out − 2."""
    r_max: float = 0.0
    """Upper bound of the base reward outside the goal region (0: it is a sum of penalties)."""
    r_g_max: float = 0.0
    """Upper bound of the base reward inside the goal region."""
    settling_factor: float = 1.1
    """k_s = max(settling_factor × longest training trial, length of v_r) [samples]."""
    episodes: int = 1100
    """E: episodes at most."""
    stop_at_sigma: bool = False
    """Stop early once the moving average has stayed ≥ σ for ``sigma_patience`` consecutive episodes (checked after
    each batch of ``n_envs`` episodes). On the default study even the exploring policy averages more than σ —
    correcting on some axis most of the time, which random α does, already satisfies the terminal condition — so
    the first 100-episode average (episode 99) is often ≥ σ and the early stop comes at about episode 200."""
    sigma_patience: int = 100
    """Episodes the moving average must stay ≥ σ before an early stop."""
    average_window: int = 100
    """Episodes in the moving average of the return (defined once that many episodes have run)."""
    n_envs: int = 16
    """Episodes stepped together (vectorised); the target network is copied after each such batch."""
    hidden: int = 128
    """Units of each of the two hidden ReLU layers."""
    lr: float = 1e-3
    """Adam learning rate."""
    gamma: float = 0.99
    """γ: discount per sample."""
    buffer_size: int = 100_000
    """Transitions the replay buffer holds (the oldest are overwritten)."""
    batch_size: int = 1024
    """Transitions per gradient step."""
    learning_starts: int = 1024
    """Transitions in the buffer before the first gradient step."""
    gradient_steps: int = 4
    """Gradient steps per vectorised decision step (each such step stores up to ``n_envs`` transitions)."""
    loss: str = "mse"
    """"mse" (the reference) or "huber" (smooth L1 with ``huber_delta``, in scaled reward units)."""
    huber_delta: float = 1.0
    """Where the Huber loss turns from quadratic to linear (scaled units)."""
    grad_clip: float = 0.0
    """Clip the gradient's global norm to this (0: no clipping)."""
    select_every: int = 16
    """Every this many episodes (and at the end) the greedy policy is run on every training trial and the weights
    are kept if they are the best so far by ``select_by``; 0 returns the last weights."""
    select_by: str = "constraint"
    """"return": the best mean discounted return of the greedy policy (ties: the constraint rate);
    "constraint": the best fraction of training trials satisfying the terminal condition (ties: the return);
    "joint": the best fraction satisfying it and scored as encoding by ε̂ (ties: the return)."""
    dueling: bool = True
    """Dueling head (V + A − mean A) instead of a plain 8-output layer; see :class:`QNetwork`."""
    double_q: bool = False
    """Double DQN targets: the online network picks the next action, the target network values it."""
    epsilon_start: float = 1.0
    """ε of the first episode."""
    epsilon_decay: float = 0.995
    """ε is multiplied by this once per episode."""
    epsilon_floor: float = 0.001
    """ε never falls below this."""
    reward_scale: float = 1e-3
    """The network learns reward_scale × r (a positive scale leaves the greedy policy unchanged)."""
    position_scale: float = 0.1
    """The human's position [m] is divided by this in the state."""
    error_scale: float = 0.020
    """The position error p_h − p_a [m] is divided by this in the state (δ_pos: the region's edge at 1)."""
    velocity_scale: float = 1.0
    """Velocities [m/s] are divided by this in the state."""
    seed: int = 0
    """Seed of the initial weights, the trial draws, exploration and the replay sampling."""

    def epsilon(self, episode: np.ndarray | int) -> np.ndarray | float:
        """ε of an episode (0-based): ε_start·decay^episode, floored."""
        return np.maximum(self.epsilon_floor, self.epsilon_start * self.epsilon_decay ** np.asarray(episode, np.float64))


# ----------------------------------------------------------------------------------------------------------------------
# Reward shaping (De Lellis et al., IEEE TCST 2024)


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


def _state(p_h: np.ndarray, p_a: np.ndarray, v_h: np.ndarray, v_a: np.ndarray, k_s: float, *, position_scale: float,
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


# ----------------------------------------------------------------------------------------------------------------------
# Environment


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
    """

    def __init__(self, table: WTable, not_encoding: np.ndarray, encoding: np.ndarray, *, dt: float,
                 config: CorrectorConfig = CorrectorConfig()) -> None:
        self.table, self.config, self.dt = table, config, dt
        self._ne = np.asarray(not_encoding, np.float64)
        self._en = np.asarray(encoding, np.float64)
        self.horizon = self._ne.shape[1]
        self.k_s = settling_time(self._ne, self._en, config.settling_factor)
        self.r_in, self.r_exit = shaping_constants(config.sigma, config.gamma, self.k_s, config.k_out, config.r_max,
                                                   config.r_g_max)
        self.t_end = config.k_out - 2
        if self.t_end <= config.online.t0:
            raise InputError(f"k_out = {config.k_out} leaves no step after T0 = {config.online.t0}")

    @property
    def deciding(self) -> bool:
        """Whether the current sample is a decision instant T0 + iΔT (a new action is taken)."""
        return (self.t - self.config.online.t0) % self.config.online.delta_t == 0

    def reset(self, trials: np.ndarray) -> np.ndarray:
        """Start one episode per D_¬e index in ``trials`` (B,); run the pass-through up to T0; return ξ(T0) (B, 13)."""
        trials = np.asarray(trials, dtype=np.int64)
        b = len(trials)
        length = max(self.horizon, self.t_end)
        self.v_h_all = np.zeros((b, length, 3))
        self.v_h_all[:, : self.horizon] = self._ne[trials]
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
        return _state(self.p_h, self.p_a, self.v_h, self.v_a, self.k_s, position_scale=c.position_scale,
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
            c = self.c[:, None]
            v_a = c * v_h + (1.0 - c) * v_r
            v_a = v_a + on.k_u * alpha * (self.p_h - self.p_a)
        if t < self.horizon:
            matched = v_h if on.match == "human" else v_a
            self._cum_ne += np.sum((self._ne[None, :, t] - matched[:, None]) ** 2, axis=2)
            if t < on.t0:
                self._cum_en += np.sum((self._en[None, :, t] - v_h[:, None]) ** 2, axis=2)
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
        if not self.deciding:
            raise RuntimeError(f"step_decision at t = {self.t}, not a decision instant")
        gamma = self.config.gamma
        ret = np.zeros(len(self.alive))
        terminated = ~self.alive
        m = 0
        while True:
            obs, r, term, truncated = self.step(action)
            ret += gamma ** m * r
            terminated = terminated | term
            m += 1
            if truncated or self.deciding:
                break
        return obs, ret, np.full(len(ret), gamma ** m), terminated, truncated

    @property
    def final_time(self) -> np.ndarray:
        """t at which each episode's p is judged, H − 1 with H = max(len v_h, len v_r) (as ``evaluate``), (B,)."""
        h = np.maximum(signals.signal_length(self._ne[self.trials]), signals.signal_length(self._en[self.reference]))
        return np.minimum(np.asarray(h, np.int64) - 1, self.t_end)


# ----------------------------------------------------------------------------------------------------------------------
# Q-network and replay buffer


class QNetwork(nn.Module):
    """Q(ξ, ·): 13 scaled state values -> 8 action values through two hidden ReLU layers.

    With ``dueling`` the output layer is split into a value V(ξ) and advantages A(ξ, a), Q = V + A − mean_a A
    (Wang et al. 2016): the argmax then depends on A alone, whose small differences (a corrected sample costs 10
    against values of order 1e4) are not drowned by the error in V. The head is still linear in the last hidden
    layer, so :meth:`output_layer` folds it into one Linear of 8 outputs.
    """

    def __init__(self, hidden: int = 128, *, dueling: bool = True) -> None:
        super().__init__()
        self.dueling = dueling
        self.network = nn.Sequential(nn.Linear(N_STATE, hidden), nn.ReLU(), nn.Linear(hidden, hidden), nn.ReLU())
        self.head = nn.Linear(hidden, 1 + len(ALPHAS) if dueling else len(ALPHAS))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Action values (..., 8)."""
        out = self.head(self.network(x))
        if not self.dueling:
            return out
        value, advantage = out[..., :1], out[..., 1:]
        return value + advantage - advantage.mean(dim=-1, keepdim=True)

    def output_layer(self) -> tuple[np.ndarray, np.ndarray]:
        """The head as one equivalent Linear (8, hidden) weight and (8,) bias, float64."""
        w = self.head.weight.detach().double().numpy()
        b = self.head.bias.detach().double().numpy()
        if not self.dueling:
            return w.copy(), b.copy()
        return (w[:1] + w[1:] - w[1:].mean(axis=0, keepdims=True),
                b[:1] + b[1:] - b[1:].mean(keepdims=True))


class _ReplayBuffer:
    """A ring buffer of n-step transitions (ξ, a, R, ξ_{+n}, γ^m, terminated), float32 for the network."""

    def __init__(self, size: int) -> None:
        self.size, self.n, self.pos = size, 0, 0
        self.obs = np.zeros((size, N_STATE), np.float32)
        self.next_obs = np.zeros((size, N_STATE), np.float32)
        self.action = np.zeros(size, np.int64)
        self.reward = np.zeros(size, np.float32)
        self.discount = np.zeros(size, np.float32)
        self.done = np.zeros(size, np.float32)

    def add(self, obs: np.ndarray, action: np.ndarray, reward: np.ndarray, next_obs: np.ndarray, discount: np.ndarray,
            done: np.ndarray) -> None:
        idx = (self.pos + np.arange(len(obs))) % self.size
        for name, value in zip(("obs", "action", "reward", "next_obs", "discount", "done"),
                               (obs, action, reward, next_obs, discount, done)):
            getattr(self, name)[idx] = value
        self.pos = int((self.pos + len(obs)) % self.size)
        self.n = min(self.n + len(obs), self.size)

    def sample(self, rng: np.random.Generator, batch: int) -> tuple[torch.Tensor, ...]:
        idx = rng.integers(0, self.n, size=batch)
        return tuple(torch.from_numpy(a[idx]) for a in (self.obs, self.action, self.reward, self.next_obs, self.discount,
                                                         self.done))


# ----------------------------------------------------------------------------------------------------------------------
# Policy


class Policy:
    """The greedy corrector: α = ALPHAS[argmax Q(ξ)], a NumPy forward pass; implements ``online.Corrector``.

    Args:
        weights: [(W1, b1), (W2, b2), (W3, b3)] with W of shape (out, in), as in ``torch.nn.Linear``.
        k_s: the settling time [samples] the policy was trained with (part of its state).
        position_scale: the human's position [m] is divided by this in the state.
        error_scale: the position error p_h − p_a [m] is divided by this.
        velocity_scale: velocities [m/s] are divided by this.
        k_out: the episode horizon [samples]; k_s enters the state as k_s / k_out.
    """

    def __init__(self, weights: list[tuple[np.ndarray, np.ndarray]], *, k_s: float, position_scale: float,
                 error_scale: float, velocity_scale: float, k_out: int) -> None:
        self.weights = [(np.ascontiguousarray(w, np.float64), np.asarray(b, np.float64)) for w, b in weights]
        self.k_s, self.k_out = float(k_s), int(k_out)
        self.position_scale, self.error_scale, self.velocity_scale = float(position_scale), float(error_scale), \
            float(velocity_scale)

    def q_values(self, state: np.ndarray) -> np.ndarray:
        """Q of scaled states (..., 13) -> (..., 8)."""
        h = np.asarray(state, np.float64)
        last = len(self.weights) - 1
        for i, (w, b) in enumerate(self.weights):
            h = h @ w.T + b
            if i < last:
                h = np.maximum(h, 0.0)
        return h

    def act(self, t: int, p_h: np.ndarray, p_a: np.ndarray, v_h: np.ndarray, v_a: np.ndarray) -> np.ndarray:
        """α (3,) for samples t … t+ΔT−1 from positions [m] relative to the start and the last velocities [m/s]."""
        s = _state(np.asarray(p_h, np.float64), np.asarray(p_a, np.float64), np.asarray(v_h, np.float64),
                   np.asarray(v_a, np.float64), self.k_s, position_scale=self.position_scale,
                   error_scale=self.error_scale, velocity_scale=self.velocity_scale, k_out=self.k_out)
        return ALPHAS[int(np.argmax(self.q_values(s)))]

    @classmethod
    def from_network(cls, net: QNetwork, *, k_s: float, config: CorrectorConfig) -> Policy:
        """The policy of a trained Q-network."""
        linears = [m for m in net.network if isinstance(m, nn.Linear)]
        weights = [(m.weight.detach().double().numpy().copy(), m.bias.detach().double().numpy().copy()) for m in linears]
        weights.append(net.output_layer())
        return cls(weights, k_s=k_s, position_scale=config.position_scale, error_scale=config.error_scale,
                   velocity_scale=config.velocity_scale,
                   k_out=config.k_out)

    def save(self, path: str | Path) -> Path:
        """Write the weights and the state's scaling to an ``.npz`` file."""
        path = Path(path)
        arrays = {f"w{i}": w for i, (w, _) in enumerate(self.weights)} | {f"b{i}": b for i, (_, b) in enumerate(self.weights)}
        np.savez_compressed(path, **arrays, k_s=self.k_s, position_scale=self.position_scale,
                            error_scale=self.error_scale, velocity_scale=self.velocity_scale, k_out=self.k_out)
        return path

    @classmethod
    def load(cls, path: str | Path) -> Policy:
        """Read a policy saved by :meth:`save`; a missing key or a wrong shape is a ValueError naming the file."""
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as z:
                d = {k: z[k] for k in z.files}
        except Exception as e:  # noqa: BLE001 - any unreadable file is the same error for the user
            raise InputError(f"{path}: not a readable corrector policy ({e})") from None
        scalars = ("k_s", "position_scale", "error_scale", "velocity_scale", "k_out")
        for key in ("w0", "b0", "w1", "b1", "w2", "b2", *scalars):
            if key not in d:
                raise InputError(f"{path}: corrector policy lacks {key!r} (has {', '.join(sorted(d))})")
        hidden = d["w0"].shape[0] if d["w0"].ndim == 2 else -1
        expected = {"w0": (hidden, N_STATE), "b0": (hidden,), "w1": (hidden, hidden), "b1": (hidden,),
                    "w2": (len(ALPHAS), hidden), "b2": (len(ALPHAS),)}
        for key, shape in expected.items():
            if d[key].shape != shape:
                raise InputError(f"{path}: corrector policy {key} has shape {d[key].shape}, expected {shape}")
        for key in scalars:
            if d[key].shape != ():
                raise InputError(f"{path}: corrector policy {key} should be a scalar, has shape {d[key].shape}")
        return cls([(d[f"w{i}"], d[f"b{i}"]) for i in range(3)], k_s=float(d["k_s"]),
                   position_scale=float(d["position_scale"]), error_scale=float(d["error_scale"]),
                   velocity_scale=float(d["velocity_scale"]),
                   k_out=int(d["k_out"]))


# ----------------------------------------------------------------------------------------------------------------------
# Training


@dataclasses.dataclass
class TrainingHistory:
    """Per-episode record of a training run; returns are discounted from T0 in the unscaled reward."""

    returns: list[float]
    epsilons: list[float]
    sigma: float
    window: int
    episode_reached_sigma: int | None
    """First episode (0-based) at which the moving average reached σ, or None."""
    seconds_to_sigma: float | None
    """Wall time [s] from the start of training to the end of the batch of episodes where σ was first reached."""
    seconds: float
    """Wall time [s] of the whole training."""
    k_s: float
    r_in: float
    r_exit: float
    evaluations: list[dict[str, float]] = dataclasses.field(default_factory=list)
    """The model-selection runs: greedy policy on every training trial (episode, return, constraint_rate,
    final_distance [m])."""
    selected_episode: int | None = None
    """Episodes run when the kept weights were taken (None: the last weights, no selection)."""
    select_by: str = "return"
    """The model-selection criterion (see ``CorrectorConfig.select_by``)."""

    def summary(self) -> dict[str, Any]:
        """JSON-ready facts of the run (for the bundle's manifest)."""
        avg = self.moving_average
        chosen = next((e for e in self.evaluations if e["episode"] == self.selected_episode), None)
        return {
            "episodes_run": len(self.returns),
            "episode_reached_sigma": self.episode_reached_sigma,
            "seconds_to_sigma": None if self.seconds_to_sigma is None else round(float(self.seconds_to_sigma), 3),
            "final_moving_average": float(avg[-1]) if len(avg) and np.isfinite(avg[-1]) else None,
            "sigma": float(self.sigma),
            "k_s": float(self.k_s), "r_in": float(self.r_in), "r_exit": float(self.r_exit),
            "seconds": round(float(self.seconds), 3),
            "select_by": self.select_by,
            "selected_episode": self.selected_episode,
            "selected_training_return": None if chosen is None else float(chosen["return"]),
            "selected_training_constraint_rate": None if chosen is None else float(chosen["constraint_rate"]),
        }

    @property
    def moving_average(self) -> np.ndarray:
        """The ``window``-episode trailing mean of the return, NaN before ``window`` episodes have run."""
        return _moving_average(np.asarray(self.returns), self.window)


def _moving_average(returns: np.ndarray, window: int) -> np.ndarray:
    out = np.full(len(returns), np.nan)
    if len(returns) >= window:
        c = np.concatenate([[0.0], np.cumsum(returns)])
        out[window - 1:] = (c[window:] - c[:-window]) / window
    return out


def _greedy_evaluation(env: CorrectionEnv, q_network: QNetwork, trials: np.ndarray, encoder: Any = None,
                       e_des: int = 1) -> dict[str, float]:
    """Run the greedy policy (no exploration) once on every trial in ``trials``, all at once.

    Returns the mean discounted return from T0 (unscaled), the fraction of episodes that satisfy the terminal
    condition as ``evaluate`` judges it (‖p_h − p_a‖ ≤ δ_pos at t = H − 1, H = max(len v_h, len v_r)) and never left
    the goal region, and the mean of that final distance [m]. With an ``encoder``, also the fraction whose v_a, cut to
    the reference's length as ``evaluate`` cuts it, the classifier scores > 0.5 for e_des (``success_rate``), and the
    fraction meeting both, problem (15)'s two requirements (``joint_rate``).
    """
    gamma = env.config.gamma
    obs = env.reset(trials)
    final_t = env.final_time
    final_dist = np.full(len(trials), np.nan)
    ret = np.zeros(len(trials))
    k = 0
    v_a = [env.v_h_all[:, :env.t]]  # before T0 the output is the human's
    while True:
        if env.deciding:
            with torch.no_grad():
                action = q_network(torch.from_numpy(obs.astype(np.float32))).argmax(dim=1).numpy()
        obs, r, _, truncated = env.step(action)
        v_a.append(env.v_a[:, None])
        ret += gamma ** k * r
        k += 1
        at_final = env.t == final_t
        final_dist[at_final] = np.linalg.norm(env.p_h - env.p_a, axis=1)[at_final]
        if truncated:
            break
    ok = (final_dist <= env.config.delta_pos) & env.alive
    out = {"return": float(np.mean(ret)), "constraint_rate": float(np.mean(ok)),
           "final_distance": float(np.nanmean(final_dist))}
    if encoder is not None:
        v = np.concatenate(v_a, axis=1)
        ref_len = np.maximum(np.asarray(signals.signal_length(env._en[env.reference])), 1)
        v = np.where(np.arange(v.shape[1])[None, :, None] < ref_len[:, None, None], v, 0.0)
        encodes = blending.score(np.asarray(encoder.predict(v)), e_des) > 0.5
        out["success_rate"] = float(np.mean(encodes))
        out["joint_rate"] = float(np.mean(encodes & ok))
    return out


def train_corrector(bundle: Bundle, *, e_des: int = 1, config: CorrectorConfig = CorrectorConfig(),
                    progress: bool = True) -> tuple[Policy, TrainingHistory]:
    """Train the corrector by DQN on the bundle's D_¬e training trials (Sec. IV); returns the greedy policy.

    The policy returned is the one the model selection kept (``select_by``), on training trials only.
    """
    not_encoding, encoding = bundle.sets(e_des)
    env = CorrectionEnv(bundle.tables[e_des], not_encoding, encoding, dt=bundle.dt, config=config)
    eval_env = CorrectionEnv(bundle.tables[e_des], not_encoding, encoding, dt=bundle.dt, config=config)
    all_trials = np.arange(len(not_encoding))
    rng = np.random.default_rng(config.seed)
    with torch.random.fork_rng():
        torch.manual_seed(config.seed)
        q_network = QNetwork(config.hidden, dueling=config.dueling)
    target_network = QNetwork(config.hidden, dueling=config.dueling)
    target_network.load_state_dict(q_network.state_dict())
    optimizer = torch.optim.Adam(q_network.parameters(), lr=config.lr)
    buffer = _ReplayBuffer(config.buffer_size)
    gamma, t0 = config.gamma, config.online.t0

    returns: list[float] = []
    epsilons: list[float] = []
    evaluations: list[dict[str, float]] = []
    best: tuple[tuple[float, float], dict[str, torch.Tensor], int] | None = None
    reached: int | None = None
    seconds_to_sigma: float | None = None
    start = time.perf_counter()
    bar = tqdm(total=config.episodes, desc="corrector (DQN)", unit="episode", disable=not progress)

    def select() -> None:
        nonlocal best
        ev = _greedy_evaluation(eval_env, q_network, all_trials, bundle.encoder if config.select_by == "joint" else None,
                                e_des)
        ev["episode"] = len(returns)
        evaluations.append(ev)
        key = {"return": (ev["return"], ev["constraint_rate"]), "constraint": (ev["constraint_rate"], ev["return"]),
               "joint": (ev.get("joint_rate", 0.0), ev["return"])}[config.select_by]
        if best is None or key > best[0]:
            best = (key, {k: v.clone() for k, v in q_network.state_dict().items()}, len(returns))

    while len(returns) < config.episodes:
        # Collect: n_envs episodes, each with its own ε; one semi-MDP transition per decision instant.
        n = min(config.n_envs, config.episodes - len(returns))
        episode = len(returns) + np.arange(n)
        eps = np.asarray(config.epsilon(episode))
        obs = env.reset(rng.integers(0, len(not_encoding), size=n))
        ret = np.zeros(n)
        k = 0  # samples since T0
        steps = 0
        while True:
            with torch.no_grad():
                greedy = q_network(torch.from_numpy(obs.astype(np.float32))).argmax(dim=1).numpy()
            explore = rng.random(n) < eps
            action = np.where(explore, rng.integers(0, len(ALPHAS), size=n), greedy)
            alive = env.alive.copy()
            t_before = env.t
            next_obs, r, discount, terminated, truncated = env.step_decision(action)
            ret += gamma ** k * r
            k += env.t - t_before
            steps += 1
            buffer.add(obs[alive], action[alive], config.reward_scale * r[alive], next_obs[alive], discount[alive],
                       terminated[alive].astype(np.float64))
            obs = next_obs
            if truncated or not env.alive.any():
                break

        # Learn: gradient_steps per decision step of the batch, then copy the target network.
        if buffer.n >= config.learning_starts:
            for _ in range(config.gradient_steps * steps):
                b_obs, b_act, b_ret, b_next, b_discount, b_done = buffer.sample(rng, config.batch_size)
                with torch.no_grad():
                    if config.double_q:
                        best_a = q_network(b_next).argmax(dim=1, keepdim=True)
                        bootstrap = target_network(b_next).gather(1, best_a).squeeze(1)
                    else:
                        bootstrap = target_network(b_next).max(dim=1).values
                    target = b_ret + b_discount * bootstrap * (1.0 - b_done)
                q = q_network(b_obs).gather(1, b_act[:, None]).squeeze(1)
                if config.loss == "huber":
                    loss = nn.functional.smooth_l1_loss(q, target, beta=config.huber_delta)
                else:
                    loss = nn.functional.mse_loss(q, target)
                optimizer.zero_grad()
                loss.backward()
                if config.grad_clip:
                    nn.utils.clip_grad_norm_(q_network.parameters(), config.grad_clip)
                optimizer.step()
        target_network.load_state_dict(q_network.state_dict())

        before = len(returns)
        returns.extend(ret.tolist())
        epsilons.extend(eps.tolist())
        avg = _moving_average(np.asarray(returns), config.average_window)
        if reached is None and np.any(avg >= config.sigma):
            reached = int(np.argmax(avg >= config.sigma))
            seconds_to_sigma = time.perf_counter() - start
        if config.select_every and (len(returns) // config.select_every > before // config.select_every
                                    or len(returns) >= config.episodes):
            select()
        bar.update(n)
        bar.set_postfix(avg_return=f"{avg[-1]:.0f}" if np.isfinite(avg[-1]) else "-", eps=f"{eps[-1]:.3f}")
        recent = avg[-config.sigma_patience:]
        if config.stop_at_sigma and len(recent) == config.sigma_patience and np.all(recent >= config.sigma):
            if config.select_every and (not evaluations or evaluations[-1]["episode"] != len(returns)):
                select()
            break
    bar.close()
    selected = None
    if best is not None:
        q_network.load_state_dict(best[1])
        selected = best[2]
    history = TrainingHistory(returns, epsilons, config.sigma, config.average_window, reached, seconds_to_sigma,
                              time.perf_counter() - start, env.k_s, env.r_in, env.r_exit, evaluations, selected,
                              config.select_by)
    return Policy.from_network(q_network, k_s=env.k_s, config=config), history


def save_training_curve(history: TrainingHistory, out_dir: str | Path) -> tuple[Path, Path]:
    """Write the per-episode return, its moving average and ε as CSV, and the curve against σ as PNG."""
    from matplotlib.figure import Figure  # not pyplot: no global backend or figure state is touched

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    avg = history.moving_average
    csv_path = out / "corrector_training.csv"
    with csv_path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["episode", "discounted_return", "moving_average", "epsilon"])
        for i, (r, a, e) in enumerate(zip(history.returns, avg, history.epsilons)):
            w.writerow([i, f"{r:.6g}", "" if np.isnan(a) else f"{a:.6g}", f"{e:.6g}"])
    fig = Figure(figsize=(7, 4))
    ax = fig.subplots()
    ax.plot(history.returns, color="0.75", lw=0.6, label="discounted return")
    ax.plot(avg, color="tab:blue", lw=1.6, label=f"moving average ({history.window} episodes)")
    ax.axhline(history.sigma, color="tab:red", ls="--", lw=1.0, label="σ")
    if history.episode_reached_sigma is not None:
        ax.axvline(history.episode_reached_sigma, color="tab:red", ls=":", lw=1.0)
    ax.set_xlabel("episode")
    ax.set_ylabel("discounted return")
    ax.set_ylim(bottom=max(np.min(history.returns), -3 * history.sigma) if history.returns else None,
                top=max(2 * history.sigma, np.nanmax(avg) * 1.1 if np.isfinite(avg).any() else 0))
    ax.legend(loc="lower right")
    fig.tight_layout()
    png_path = out / "corrector_training.png"
    fig.savefig(png_path, dpi=120)
    return csv_path, png_path


# ----------------------------------------------------------------------------------------------------------------------
# Benchmark


def bench_corrector(bundle: Bundle, *, e_des: int = 1, config: CorrectorConfig = CorrectorConfig(),
                    repeats: int = 3, n_trials: int = 20) -> list[dict[str, Any]]:
    """`kinencode bench` records: training time to σ [s], and the policy's added latency per online sample [ms].

    The latency is measured side by side: the same D_¬e trials streamed through the online alterer without and
    with the trained policy, interleaved, ``repeats`` times; the record is the difference of the per-sample medians
    (the policy acts only every ΔT samples, so the detail also gives the median of the decision samples alone and
    of one ``Policy.act`` call).
    """
    policy, history = train_corrector(bundle, e_des=e_des, config=config, progress=False)
    records: list[dict[str, Any]] = [{
        "name": "corrector.train_to_sigma", "value": history.seconds_to_sigma, "unit": "s", "baseline": None,
        "ratio": None, "detail": {"episode": history.episode_reached_sigma, "episodes_run": len(history.returns),
                                  "seconds_total": history.seconds, "n_envs": config.n_envs}}]

    from kinencode.online import OnlineAlterer

    not_encoding, encoding = bundle.sets(e_des)
    trials = not_encoding[: n_trials]
    lengths = signals.signal_length(trials)
    plain: list[float] = []
    with_policy: list[float] = []
    decisions: list[float] = []
    on = config.online
    for _ in range(repeats):
        for v, n in zip(trials, lengths):
            for corrector, sink in ((None, plain), (policy, with_policy)):
                alterer = OnlineAlterer(bundle.tables[e_des], not_encoding, encoding, dt=bundle.dt, config=on,
                                        corrector=corrector)
                for t in range(int(n)):
                    t_start = time.perf_counter()
                    alterer.push(v[t])
                    elapsed = time.perf_counter() - t_start
                    sink.append(elapsed)
                    if corrector is not None and t + 1 >= on.t0 and (t + 1 - on.t0) % on.delta_t == 0:
                        decisions.append(elapsed)
    act_times = []
    z = np.zeros(3)
    for _ in range(2000):
        t_start = time.perf_counter()
        policy.act(0, z, z, z, z)
        act_times.append(time.perf_counter() - t_start)
    ms = 1e3
    base, withp = float(np.median(plain)) * ms, float(np.median(with_policy)) * ms
    added = withp - base
    records.append({
        "name": "corrector.policy_per_sample", "value": added, "unit": "ms", "baseline": "online.per_sample_median",
        "ratio": base / added if added > 0 else None,
        "detail": {"median_without_ms": base, "median_with_ms": withp, "n_samples": len(plain),
                   "decision_sample_median_ms": float(np.median(decisions)) * ms,
                   "act_median_ms": float(np.median(act_times)) * ms, "act_p99_ms": float(np.percentile(act_times, 99)) * ms}})
    return records
