"""The terminal-condition corrector (Sec. IV): environment, shaped reward, DQN, training and policy.

Eq. (16) adds ``v_u = k_u·α⊙(p_h − p_a)`` with α ∈ {0,1}³ chosen by a policy every ΔT samples, so that the terminal
condition of problem (15), ``‖p_h − p_a‖ ≤ δ_pos`` once the person has stopped, holds. Read top to bottom:

1. **Environment** (:class:`CorrectionEnv`, :mod:`kinencode.corrector.env`): a batch of episodes, each replaying a
   D_¬e training trial through exactly :class:`kinencode.alter.online.OnlineAlterer`'s scheme. State
   [p_h / 0.1 m, (p_h − p_a) / 20 mm, v_h / 1 m/s, (v_h − v_a) / 1 m/s, k_s / k_out] (13 values); 8 actions, all
   α ∈ {0,1}³ (:data:`ALPHAS`); one transition per decision.
2. **Reward** (:func:`reward`): ``−k_r‖p_a − p_h‖ − k_α‖α‖∞ + r^c``, r^c = r_in inside the goal region, r_exit on
   leaving it (:func:`shaping_constants`); an episode ends on leaving it, or is cut at t = k_out − 2.
3. **DQN** (:func:`train_corrector`, :mod:`kinencode.corrector.dqn`): a 2 × 128 ReLU Q-network, Adam, replay buffer,
   semi-MDP targets, a target network, ε-greedy per episode.
4. **Policy** (:class:`Policy`, :mod:`kinencode.corrector.policy`): the greedy network in NumPy, the online
   :class:`kinencode.alter.online.Corrector` protocol, saved as ``.npz``.

The smooth scheme's corrector reuses the loop: :class:`SmoothCorrectionEnv` (:mod:`kinencode.corrector.smooth_env`)
replays :class:`kinencode.alter.smooth.SmoothAlterer`, with 6 graded gain levels as actions;
``train_corrector(..., smooth=True)`` selects by the usable rate on the select split's trials (``select_trials``; the
training trials without them); :class:`SmoothPolicy` is its
policy. Deviations from the reference implementation and the measurements behind each setting: ``docs/corrector.md``.
"""

from kinencode.corrector.config import CorrectorConfig
from kinencode.corrector.dqn import QNetwork, TrainingHistory, train_corrector
from kinencode.corrector.env import ALPHAS, N_STATE, CorrectionEnv, reward, settling_time, shaping_constants, state
from kinencode.corrector.policy import Policy, SmoothPolicy
from kinencode.corrector.smooth_env import GAINS, N_SMOOTH_STATE, SmoothCorrectionEnv, smooth_state

__all__ = ["ALPHAS", "GAINS", "N_SMOOTH_STATE", "N_STATE", "CorrectionEnv", "CorrectorConfig", "Policy", "QNetwork",
           "SmoothCorrectionEnv", "SmoothPolicy", "TrainingHistory", "reward", "settling_time", "shaping_constants",
           "smooth_state", "state", "train_corrector"]
