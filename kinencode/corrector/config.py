"""The corrector's settings: the problem (goal region, reward) and DQN training, in one documented dataclass."""

from __future__ import annotations

import dataclasses

import numpy as np

from kinencode.alter.online import OnlineConfig

__all__ = ["CorrectorConfig"]


@dataclasses.dataclass(frozen=True)
class CorrectorConfig:
    """Settings of the corrector's environment, reward and DQN training (docs/method.md §2–3)."""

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
    k_eps: float = 1e4
    """Smooth corrector: the encoding reward k_eps·(2·score(ε̂(v_a)) − 1) at the sample the endpoint is judged."""
    k_plausible: float = 1e4
    """Smooth corrector: ±k_plausible at the sample the endpoint is judged, as the movement is plausible or not."""
    k_gain: float = 5.0
    """Smooth corrector: cost of the correction gain g per sample (k_alpha's graded counterpart)."""
    k_jerk: float = 0.1
    """Smooth corrector: weight of the squared jerk ‖Δ²v_a/Δt²‖²Δt [m²/s⁵] of each altered sample."""
    k_switch: float = 20.0
    """Smooth corrector: cost of changing the gain level by |Δg| at a decision."""
    usable_target: float | None = 0.8
    """Smooth corrector: the usable rate on the selection trials whose first meeting is timed
    (``seconds_to_target``)."""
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
    """Every this many episodes (and at the end) the greedy policy is run on every selection trial (the select
    split's; the training trials when none are given) and the weights are kept if they are the best so far by
    ``select_by``; 0 returns the last weights."""
    select_by: str = "constraint"
    """"return": the best mean discounted return of the greedy policy (ties: the constraint rate);
    "constraint": the best fraction of selection trials satisfying the terminal condition (ties: the return);
    "joint": the best fraction satisfying it and scored as encoding by ε̂ (ties: the return);
    "constrained": problem (15) as a selection, the best fraction scored as encoding among the snapshots that satisfy
    the terminal condition on at least ``constraint_level`` of the trials (when none does, the best constraint
    rate; ties: the return)."""
    constraint_level: float = 0.85
    """The terminal condition's rate a snapshot must reach to be chosen by its encoding
    (``select_by="constrained"``)."""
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
        return np.maximum(self.epsilon_floor,
                          self.epsilon_start * self.epsilon_decay ** np.asarray(episode, np.float64))
