"""DQN for the corrector, top to bottom: Q-network, replay buffer, greedy evaluation, the training loop.

Semi-MDP transitions (one per decision instant, the action held ΔT samples), a target network copied after each
batch of ``n_envs`` episodes, ε-greedy per episode, and model selection of the greedy policy on the selection
trials (the bundle's select split; the training trials when none are given).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import torch
from torch import nn
from tqdm.auto import tqdm

from kinencode import signals
from kinencode.corrector.config import CorrectorConfig
from kinencode.corrector.env import ALPHAS, N_STATE, CorrectionEnv
from kinencode.corrector.policy import Policy, SmoothPolicy
from kinencode.corrector.smooth_env import GAINS, SmoothCorrectionEnv
from kinencode.model import decision
from kinencode.model.blending import WTable
from kinencode.model.decision import SUCCESS_THRESHOLD
from kinencode.model.encoder import Encoder
from kinencode.model.plausibility import HumanRanges

__all__ = ["QNetwork", "TrainingHistory", "policy_of", "train_corrector"]


class QNetwork(nn.Module):
    """Q(ξ, ·): 13 scaled state values -> 8 action values through two hidden ReLU layers.

    With ``dueling`` the output layer is split into a value V(ξ) and advantages A(ξ, a), Q = V + A − mean_a A
    (Wang et al. 2016): the argmax then depends on A alone, whose small differences (a corrected sample costs 10
    against values of order 1e4) are not drowned by the error in V. The head is still linear in the last hidden
    layer, so :meth:`output_layer` folds it into one Linear of 8 outputs.
    """

    def __init__(self, hidden: int = 128, *, dueling: bool = True, n_state: int = N_STATE,
                 n_actions: int = len(ALPHAS)) -> None:
        super().__init__()
        self.dueling = dueling
        self.network = nn.Sequential(nn.Linear(n_state, hidden), nn.ReLU(), nn.Linear(hidden, hidden), nn.ReLU())
        self.head = nn.Linear(hidden, 1 + n_actions if dueling else n_actions)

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

    def __init__(self, size: int, n_state: int = N_STATE) -> None:
        self.size, self.n, self.pos = size, 0, 0
        self.obs = np.zeros((size, n_state), np.float32)
        self.next_obs = np.zeros((size, n_state), np.float32)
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
        return tuple(torch.from_numpy(a[idx])
                     for a in (self.obs, self.action, self.reward, self.next_obs, self.discount,
                                                         self.done))


def policy_of(net: QNetwork, *, k_s: float, config: CorrectorConfig, kind: type[Policy] = Policy) -> Policy:
        """The policy (``kind``: Policy or SmoothPolicy) of a trained Q-network."""
        linears = [m for m in net.network if isinstance(m, nn.Linear)]
        weights = [(m.weight.detach().double().numpy().copy(), m.bias.detach().double().numpy().copy())
                   for m in linears]
        weights.append(net.output_layer())
        return kind(weights, k_s=k_s, position_scale=config.position_scale, error_scale=config.error_scale,
                   velocity_scale=config.velocity_scale,
                   k_out=config.k_out)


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
    """The model-selection runs: greedy policy on every trial of the selection (``selected_on``; episode, return,
    constraint_rate, final_distance [m])."""
    selected_episode: int | None = None
    """Episodes run when the kept weights were taken (None: the last weights, no selection)."""
    select_by: str = "return"
    """The model-selection criterion (see ``CorrectorConfig.select_by``)."""
    seconds_to_target: float | None = None
    """Smooth corrector: wall time [s] until the kept policy first met ``usable_target`` on the selection's trials."""
    usable_target: float | None = None
    """The usable rate on the selection's trials that ``seconds_to_target`` waits for."""
    selected_index: int | None = None
    """Which of ``evaluations`` the kept weights are (several candidates can share an episode count)."""
    selected_on: str = "training"
    """Which trials the snapshots were chosen on: "select" (the select split's) or "training"."""

    def summary(self) -> dict[str, Any]:
        """JSON-ready facts of the run (for the bundle's manifest)."""
        avg = self.moving_average
        if self.selected_index is not None:
            chosen = self.evaluations[self.selected_index]
        else:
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
            "selected_on": self.selected_on,
            "selected_return": None if chosen is None else float(chosen["return"]),
            "selected_constraint_rate": None if chosen is None else float(chosen["constraint_rate"]),
            "selected_usable_rate": None if chosen is None else chosen.get("usable_rate"),
            "selected_success_rate": None if chosen is None else chosen.get("success_rate"),
            "selected_plausible_rate": None if chosen is None else chosen.get("plausible_rate"),
            "selected_constant_gain": None if chosen is None else chosen.get("constant_gain"),
            "usable_target": self.usable_target,
            "seconds_to_target": None if self.seconds_to_target is None else round(float(self.seconds_to_target), 3),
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


def _constrained_key(ev: dict[str, float], level: float) -> tuple[bool, float, float]:
    """``select_by="constrained"``'s order: the snapshots whose constraint rate reaches ``level`` first, by their
    success rate; the others after them, by their constraint rate; ties by the return."""
    met = ev["constraint_rate"] >= level
    return met, ev.get("success_rate", 0.0) if met else ev["constraint_rate"], ev["return"]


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
        encodes = decision.score(np.asarray(encoder.predict(v)), e_des) > SUCCESS_THRESHOLD
        out["success_rate"] = float(np.mean(encodes))
        out["joint_rate"] = float(np.mean(encodes & ok))
    return out


def _mean_judged(distances: np.ndarray) -> float:
    """The mean of the final distances of the episodes judged so far (NaN where an episode was not: NaN, not a
    warning, when none was)."""
    judged = distances[np.isfinite(distances)]
    return float(judged.mean()) if len(judged) else float("nan")


def _smooth_evaluation(env: SmoothCorrectionEnv, q_network: QNetwork, trials: np.ndarray,
                       ranges: HumanRanges | None) -> dict[str, float]:
    """The greedy smooth policy once on every trial in ``trials``: return, and the rates ``evaluate`` reports.

    ``constraint_rate``: final distance ≤ δ_pos at H − 1 and never left the goal region; ``success_rate``: ε̂ of v_a
    (cut to the reference's length) scores > 0.5; ``plausible_rate``: every plausibility check within ``ranges``
    (the jumps at every sample, as ``evaluate`` judges them); ``usable_rate``: all three at once.
    """
    gamma = env.config.gamma
    obs = env.reset(trials)
    ret = np.zeros(len(trials))
    k = 0
    while True:
        action = None
        if env.deciding:
            with torch.no_grad():
                action = q_network(torch.from_numpy(obs.astype(np.float32))).argmax(dim=1).numpy()
        obs, r, _, truncated = env.step(action)
        ret += gamma ** k * r
        k += 1
        if truncated:
            break
    ok = (env.final_distance <= env.config.delta_pos) & env.alive
    encodes = env.scores > SUCCESS_THRESHOLD
    out = {"return": float(np.mean(ret)), "constraint_rate": float(np.mean(ok)),
           "final_distance": _mean_judged(env.final_distance), "success_rate": float(np.mean(encodes))}
    if ranges is not None:
        plausible = env.plausible
        out["plausible_rate"] = float(np.mean(plausible))
        out["usable_rate"] = float(np.mean(plausible & ok & encodes))
    return out


def train_corrector(table: WTable, not_encoding: np.ndarray, encoding: np.ndarray, *, dt: float,
                    encoder: Encoder | None = None, config: CorrectorConfig = CorrectorConfig(),
                    progress: bool = True, smooth: bool = False, ranges: HumanRanges | None = None,
                    select_trials: np.ndarray | None = None,
                    on_snapshot: Callable[[Policy, dict[str, float]], None] | None = None
                    ) -> tuple[Policy, TrainingHistory]:
    """Train the corrector by DQN on D_¬e training trials (Sec. IV); returns the greedy policy and the history.

    ``table`` is w̃ for the wanted e_des, ``not_encoding`` and ``encoding`` its rows' and columns' velocities
    (N, H, 3) [m/s]; ``encoder`` is needed by ``select_by="joint"`` and by the smooth corrector. The policy returned
    is the one the model selection kept (``select_by``): on ``select_trials``, the select split's D_¬e velocities
    (N, H, 3) [m/s], when given, else on the training trials (the paper's protocol, which has no select split).

    ``smooth`` trains the graded corrector of the smooth scheme (:class:`SmoothCorrectionEnv`, a
    :class:`SmoothPolicy`) and selects by ``select_by="usable"``: the fraction of the selection's trials that encode,
    end within δ_pos and pass every plausibility check against ``ranges`` (the training trials' human ranges). The
    candidates are the greedy network every ``select_every`` episodes and, first, the constant policies that hold one
    gain level throughout (a network with a zero-weight head), so the kept policy is never worse on the selection's
    trials than the best fixed gain. Each training episode leaves its own trial out of the candidates for η.
    """
    env, eval_env, n_state, n_actions = _environments(table, not_encoding, encoding, dt=dt, encoder=encoder,
                                                      config=config, smooth=smooth, ranges=ranges,
                                                      select_trials=select_trials)
    rng = np.random.default_rng(config.seed)
    q_network, target_network, constants = _networks(config, n_state, n_actions,
                                                     n_actions if smooth and config.select_every else 0)
    target_network.load_state_dict(q_network.state_dict())
    optimizer = torch.optim.Adam(q_network.parameters(), lr=config.lr)
    buffer = _ReplayBuffer(config.buffer_size, n_state)
    returns: list[float] = []
    epsilons: list[float] = []
    reached: int | None = None
    seconds_to_sigma: float | None = None
    start = time.perf_counter()
    selection = _Selection(eval_env, np.arange(len(not_encoding) if select_trials is None else len(select_trials)),
                           config=config, smooth=smooth, encoder=encoder, e_des=table.e_des, ranges=ranges,
                           k_s=env.k_s, on_snapshot=on_snapshot, start=start)
    bar = tqdm(total=config.episodes, desc="corrector (DQN)", unit="episode", disable=not progress)
    # The simplest candidates first: hold one gain level throughout (a network whose head ignores the state).
    for level, constant in enumerate(constants):
        selection.score(_hold_one_gain(constant, level, dueling=config.dueling), 0, float(GAINS[level]))

    while len(returns) < config.episodes:
        n = min(config.n_envs, config.episodes - len(returns))
        eps = np.asarray(config.epsilon(len(returns) + np.arange(n)))
        ret, steps = _collect(env, q_network, buffer, rng, eps, n_trials=len(not_encoding), n_actions=n_actions,
                              config=config)
        _learn(q_network, target_network, optimizer, buffer, rng, config, steps)
        before = len(returns)
        returns.extend(ret.tolist())
        epsilons.extend(eps.tolist())
        avg = _moving_average(np.asarray(returns), config.average_window)
        if reached is None and np.any(avg >= config.sigma):
            reached = int(np.argmax(avg >= config.sigma))
            seconds_to_sigma = time.perf_counter() - start
        if config.select_every and (len(returns) // config.select_every > before // config.select_every
                                    or len(returns) >= config.episodes):
            selection.score(q_network, len(returns))
        bar.update(n)
        bar.set_postfix(avg_return=f"{avg[-1]:.0f}" if np.isfinite(avg[-1]) else "-", eps=f"{eps[-1]:.3f}")
        if config.stop_at_sigma and _held_sigma(avg, config):
            if config.select_every and not selection.last_scored_after(len(returns)):
                selection.score(q_network, len(returns))
            break
    bar.close()
    selected, selected_index = selection.keep_best(q_network)
    history = TrainingHistory(returns, epsilons, config.sigma, config.average_window, reached, seconds_to_sigma,
                              time.perf_counter() - start, env.k_s, env.r_in, env.r_exit, selection.evaluations,
                              selected, selection.select_by, selection.seconds_to_target,
                              config.usable_target if smooth else None, selected_index,
                              "training" if select_trials is None else "select")
    return policy_of(q_network, k_s=env.k_s, config=config, kind=SmoothPolicy if smooth else Policy), history


def _environments(table: WTable, not_encoding: np.ndarray, encoding: np.ndarray, *, dt: float,
                  encoder: Encoder | None, config: CorrectorConfig, smooth: bool, ranges: HumanRanges | None,
                  select_trials: np.ndarray | None
                  ) -> tuple[CorrectionEnv | SmoothCorrectionEnv, CorrectionEnv | SmoothCorrectionEnv, int, int]:
    """:func:`train_corrector`'s environments, of the paper's scheme or (``smooth``) the smooth one: the training
    trials', the selection's (``select_trials`` as the humans when given), and their state and action counts."""
    if smooth:
        env = SmoothCorrectionEnv(table, not_encoding, encoding, dt=dt, encoder=encoder, config=config,
                                  leave_one_out=True, ranges=ranges)
        eval_env = SmoothCorrectionEnv(table, not_encoding, encoding, dt=dt, encoder=encoder, config=config,
                                       leave_one_out=True, ranges=ranges, humans=select_trials)
        return env, eval_env, SmoothCorrectionEnv.n_state, SmoothCorrectionEnv.n_actions
    env = CorrectionEnv(table, not_encoding, encoding, dt=dt, config=config)
    eval_env = CorrectionEnv(table, not_encoding, encoding, dt=dt, config=config, humans=select_trials)
    return env, eval_env, N_STATE, len(ALPHAS)


def _networks(config: CorrectorConfig, n_state: int, n_actions: int,
              n_constants: int) -> tuple[QNetwork, QNetwork, list[QNetwork]]:
    """The Q-network, its target network and ``n_constants`` networks for the constant candidates, in that order;
    their initial weights depend on ``config.seed`` alone, never on what ran before in the process."""
    with torch.random.fork_rng():
        torch.manual_seed(config.seed)
        q_network = QNetwork(config.hidden, dueling=config.dueling, n_state=n_state, n_actions=n_actions)
        target_network = QNetwork(config.hidden, dueling=config.dueling, n_state=n_state, n_actions=n_actions)
        constants = [QNetwork(config.hidden, dueling=config.dueling, n_state=n_state, n_actions=n_actions)
                     for _ in range(n_constants)]
    return q_network, target_network, constants


def _hold_one_gain(net: QNetwork, level: int, *, dueling: bool) -> QNetwork:
    """``net`` made the constant policy of gain level ``level``: a zero-weight head whose bias picks that action
    whatever the state (behind the value output of a ``dueling`` head)."""
    with torch.no_grad():
        net.head.weight.zero_()
        net.head.bias.zero_()
        net.head.bias[level + (1 if dueling else 0)] = 1.0
    return net


def _collect(env: CorrectionEnv | SmoothCorrectionEnv, q_network: QNetwork, buffer: _ReplayBuffer,
             rng: np.random.Generator, eps: np.ndarray, *, n_trials: int, n_actions: int,
             config: CorrectorConfig) -> tuple[np.ndarray, int]:
    """One batch of episodes, one per entry of ``eps`` (its ε), each on a random one of the ``n_trials`` training
    trials: one semi-MDP transition per decision instant into ``buffer``.

    Returns each episode's discounted return from T0 (unscaled) and the number of decision steps the batch took.
    """
    n = len(eps)
    obs = env.reset(rng.integers(0, n_trials, size=n))
    ret = np.zeros(n)
    k = 0  # samples since T0
    steps = 0
    while True:
        with torch.no_grad():
            greedy = q_network(torch.from_numpy(obs.astype(np.float32))).argmax(dim=1).numpy()
        explore = rng.random(n) < eps
        action = np.where(explore, rng.integers(0, n_actions, size=n), greedy)
        alive = env.alive.copy()
        t_before = env.t
        next_obs, r, discount, terminated, truncated = env.step_decision(action)
        ret += config.gamma ** k * r
        k += env.t - t_before
        steps += 1
        buffer.add(obs[alive], action[alive], config.reward_scale * r[alive], next_obs[alive], discount[alive],
                   terminated[alive].astype(np.float64))
        obs = next_obs
        if truncated or not env.alive.any():
            return ret, steps


def _learn(q_network: QNetwork, target_network: QNetwork, optimizer: torch.optim.Optimizer, buffer: _ReplayBuffer,
           rng: np.random.Generator, config: CorrectorConfig, steps: int) -> None:
    """``gradient_steps`` per decision step of the batch just collected (once the buffer holds ``learning_starts``
    transitions), then the target network copied from the Q-network."""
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


def _held_sigma(avg: np.ndarray, config: CorrectorConfig) -> bool:
    """Whether the moving average ``avg`` has stayed at σ or above for the last ``sigma_patience`` episodes."""
    recent = avg[-config.sigma_patience:]
    return len(recent) == config.sigma_patience and bool(np.all(recent >= config.sigma))


class _Selection:
    """:func:`train_corrector`'s model selection: every candidate network scored greedily on the selection's trials
    (``evaluations``, in order, each also handed to ``on_snapshot`` as a policy) and the best one's weights kept by
    ``select_by`` ("usable" for the smooth corrector)."""

    def __init__(self, env: CorrectionEnv | SmoothCorrectionEnv, trials: np.ndarray, *, config: CorrectorConfig,
                 smooth: bool, encoder: Encoder | None, e_des: int, ranges: HumanRanges | None, k_s: float,
                 on_snapshot: Callable[[Policy, dict[str, float]], None] | None, start: float) -> None:
        self.env, self.trials, self.config, self.smooth = env, trials, config, smooth
        self.encoder, self.e_des, self.ranges, self.k_s = encoder, e_des, ranges, k_s
        self.on_snapshot, self.start = on_snapshot, start
        self.select_by = "usable" if smooth else config.select_by
        self.evaluations: list[dict[str, float]] = []
        self.best: tuple[tuple[float, float], dict[str, torch.Tensor], int, int] | None = None
        self.seconds_to_target: float | None = None
        """Wall time [s] from ``start`` until a kept smooth candidate first met ``config.usable_target``."""

    def score(self, net: QNetwork, episode: int, constant: float | None = None) -> None:
        """Evaluate ``net`` (after ``episode`` training episodes; ``constant``: the gain it holds) and keep its
        weights if it beats every candidate before it."""
        if self.smooth:
            ev = _smooth_evaluation(self.env, net, self.trials, self.ranges)
            if constant is not None:
                ev["constant_gain"] = constant
        else:
            scored = self.config.select_by in ("joint", "constrained")
            ev = _greedy_evaluation(self.env, net, self.trials, self.encoder if scored else None, self.e_des)
        ev["episode"] = episode
        self.evaluations.append(ev)
        if self.on_snapshot is not None:
            kind = SmoothPolicy if self.smooth else Policy
            self.on_snapshot(policy_of(net, k_s=self.k_s, config=self.config, kind=kind), dict(ev))
        key = _selection_key(ev, self.select_by, self.config.constraint_level)
        if self.best is None or key > self.best[0]:
            self.best = (key, {k: v.clone() for k, v in net.state_dict().items()}, episode, len(self.evaluations) - 1)
            target = self.config.usable_target
            if (self.seconds_to_target is None and self.smooth and target is not None
                    and ev.get("usable_rate", 0.0) >= target):
                self.seconds_to_target = time.perf_counter() - self.start

    def last_scored_after(self, episode: int) -> bool:
        """Whether the last candidate scored is the network after ``episode`` training episodes."""
        return bool(self.evaluations) and self.evaluations[-1]["episode"] == episode

    def keep_best(self, net: QNetwork) -> tuple[int | None, int | None]:
        """Load the kept weights into ``net``: (episodes run when they were taken, their index in ``evaluations``),
        or (None, None) and ``net`` unchanged when no candidate was scored."""
        if self.best is None:
            return None, None
        net.load_state_dict(self.best[1])
        return self.best[2], self.best[3]


def _selection_key(ev: dict[str, float], select_by: str, constraint_level: float) -> tuple[Any, ...]:
    """The key a snapshot's evaluation ``ev`` is ranked by under ``select_by`` (the larger, the better)."""
    if select_by == "usable":
        return ev.get("usable_rate", 0.0), ev["success_rate"] + ev["constraint_rate"]
    return {"return": (ev["return"], ev["constraint_rate"]), "constraint": (ev["constraint_rate"], ev["return"]),
            "joint": (ev.get("joint_rate", 0.0), ev["return"]),
            "constrained": _constrained_key(ev, constraint_level)}[select_by]
