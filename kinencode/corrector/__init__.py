"""The terminal-condition corrector (Sec. IV): environment, shaped reward, DQN, training and policy.

The online alterer (:mod:`kinencode.alter.online`) encodes the information but its endpoint drifts from the person's:
eq. (16) adds ``v_u = k_u·α⊙(p_h − p_a)`` with α ∈ {0,1}³ chosen by a policy every ΔT samples, so that the
terminal condition of problem (15), ``‖p_h − p_a‖ ≤ δ_pos`` once the person has stopped, holds. This module trains
that policy with DQN and reads top to bottom like a single-file RL algorithm:

1. **Environment** (:class:`CorrectionEnv`, :mod:`kinencode.corrector.env`): a batch of episodes stepped together. An episode replays one training
   trial of D_¬e through exactly the online scheme of :class:`kinencode.alter.online.OnlineAlterer` (pass-through before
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
3. **DQN** (:func:`train_corrector`, :mod:`kinencode.corrector.dqn`): a 2 × 128 ReLU Q-network, Adam, replay buffer, MSE on semi-MDP targets,
   a target network, ε-greedy per episode; the 100-episode moving average of the discounted return against σ.
4. **Policy** (:class:`Policy`, :mod:`kinencode.corrector.policy`): the greedy network as a pure NumPy forward pass, implementing the online
   :class:`kinencode.alter.online.Corrector` protocol; saved to / loaded from ``.npz``.

The smooth scheme's corrector (issue 11) reuses the same loop: :class:`SmoothCorrectionEnv`
(:mod:`kinencode.corrector.smooth_env`) replays :class:`kinencode.alter.smooth.SmoothAlterer` exactly; its state adds the
person's speed, the progress, c, the gain, the reference's remaining share and the end error predicted from the
nearest D_¬e trial; its 6 graded actions are target levels of the aim correction's gain, ramped; its reward keeps
the shaped terminal reward above and adds, where the endpoint is judged, ε̂ of the altered movement and whether it
passes every plausibility check, with penalties on the gain, the jerk and switching. ``train_corrector(...,
smooth=True)`` selects among the constant gain levels and the DQN snapshots by the usable rate on the training
trials (each episode's own trial left out of η's candidates) and times when that first meets the target
(``TrainingHistory.seconds_to_target``). :class:`SmoothPolicy` is its NumPy policy.

The deviations from the reference implementation, and the measurements behind each setting, are in
``docs/corrector.md``.
"""

from kinencode.corrector.config import CorrectorConfig
from kinencode.corrector.dqn import QNetwork, TrainingHistory, train_corrector
from kinencode.corrector.env import ALPHAS, N_STATE, CorrectionEnv, reward, settling_time, shaping_constants, state
from kinencode.corrector.policy import Policy, SmoothPolicy
from kinencode.corrector.smooth_env import GAINS, N_SMOOTH_STATE, SmoothCorrectionEnv, smooth_state

__all__ = ["ALPHAS", "GAINS", "N_SMOOTH_STATE", "N_STATE", "CorrectionEnv", "CorrectorConfig", "Policy", "QNetwork",
           "SmoothCorrectionEnv", "SmoothPolicy", "TrainingHistory", "reward", "settling_time", "shaping_constants",
           "smooth_state", "state", "train_corrector"]
