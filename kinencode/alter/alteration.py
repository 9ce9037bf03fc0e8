"""One altered movement, by any method: the :class:`Alteration` record, and the movement as a trial for the writers
(:func:`altered_trial`; :func:`original_trial` is the unaltered control). The methods that make one are in
:mod:`kinencode.alter.methods`, called by :func:`kinencode.alter.registry.alter`.

Success is ``score(ε̂(v_a)) > 0.5`` (:data:`kinencode.model.decision.SUCCESS_THRESHOLD`; score = ε̂ for e_des = 1,
1 − ε̂ for e_des = 0). For the online methods ε̂ is taken on v_a cut to the reference's length, as the reference
implementation does; for the offline methods on the whole blend, the signal problem (8) judged. Final position:
``‖p_h(H−1) − p_a(H−1)‖ ≤ δ_pos`` with H = max(len v_r, len v_h) and positions integrated from the person's start.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

import numpy as np

from kinencode import signals
from kinencode.alter.online import eps_so_far
from kinencode.model import decision
from kinencode.model.decision import SUCCESS_THRESHOLD
from kinencode.trials import Trial, TrialSet

if TYPE_CHECKING:
    from kinencode.model.encoder import Encoder

__all__ = ["DELTA_POS", "Alteration", "altered_trial", "altered_trial_set", "original_trial"]

DELTA_POS = 0.020
"""δ_pos [m]: the terminal condition's radius (20 mm)."""


@dataclasses.dataclass(frozen=True)
class Alteration:
    """One altered movement: the signals on a common horizon H (velocities [m/s], positions [m], (H, 3)) and the
    figures the paper scores."""

    trial: Trial
    method: str
    e_des: int
    velocity: np.ndarray
    position: np.ndarray
    human_velocity: np.ndarray
    human_position: np.ndarray
    reference_velocity: np.ndarray
    reference_position: np.ndarray
    reference_id: str
    c: np.ndarray
    """c(t), (H,): 1 before T0 for the online methods, constant for the offline ones."""
    alpha: np.ndarray
    """α(t) of eq. (16), (H, 3); zeros without a corrector."""
    eps: float
    """ε̂ of the altered movement (NaN when altered without an encoder)."""
    eps_original: float
    """ε̂ of the person's movement (NaN when altered without an encoder)."""
    final_distance: float
    """‖p_h(H−1) − p_a(H−1)‖ [m]."""
    t0: int = 0
    """First altered sample (T0 for the online methods, 0 for the offline ones)."""
    reference_index: int = -1
    """Column of v_r in the w̃ table (its index in D_e)."""
    nearest: np.ndarray | None = None
    """Online methods: the nearest D_¬e row after each sample, (H,)."""

    @classmethod
    def from_velocities(cls, trial: Trial, *, method: str, e_des: int, velocity: np.ndarray,
                        reference_velocity: np.ndarray, reference_id: str, reference_index: int,
                        c: float | np.ndarray, eps: float, eps_original: float, alpha: np.ndarray | None = None,
                        t0: int = 0, nearest: np.ndarray | None = None, horizon: int | None = None) -> Alteration:
        """The alteration of ``trial`` whose altered velocities are ``velocity`` (v_a, [m/s]) against the reference
        v_r: v_a, the person's v_h and v_r zero-padded (or cut) to H, positions [m] integrated from the person's start,
        the final distance ‖p_h(H−1) − p_a(H−1)‖ [m].

        Args:
            horizon: H; default the longest of v_a, v_h and v_r.
            c: c(t) (H,), or one weight for every sample.
            alpha: α(t) (H, 3); default zeros (no corrector).
            eps: ε̂ of the altered movement (the caller chooses on what; NaN without an encoder).
            eps_original: ε̂ of the person's movement.
        """
        h = horizon if horizon is not None else max(len(velocity), trial.n_samples, len(reference_velocity))
        v_a, v_h, v_r = (signals.pad(x, h) for x in (velocity, trial.velocity, reference_velocity))
        p0 = trial.position[0]
        p_a, p_h, p_r = (signals.integrate(x, p0, trial.dt) for x in (v_a, v_h, v_r))
        c_t = np.full(h, float(c)) if np.ndim(c) == 0 else np.asarray(c, np.float64)
        alpha_t = np.zeros((h, 3)) if alpha is None else np.asarray(alpha, np.float64)
        return cls(trial, method, e_des, v_a, p_a, v_h, p_h, v_r, p_r, reference_id, c_t, alpha_t, float(eps),
                   float(eps_original), float(np.linalg.norm(p_h[-1] - p_a[-1])), t0=t0,
                   reference_index=int(reference_index), nearest=nearest)

    @property
    def score(self) -> float:
        """How strongly ε̂ says e_des for the altered movement."""
        return float(decision.score(self.eps, self.e_des))

    @property
    def success(self) -> bool:
        """ε̂ says e_des: score > 0.5."""
        return self.score > SUCCESS_THRESHOLD

    @property
    def ends_on_object(self) -> bool:
        """The terminal condition of problem (15): the altered movement ends within δ_pos of the person's."""
        return self.final_distance <= DELTA_POS

    @property
    def mean_c(self) -> float:
        """Mean c over the altered samples (from T0 on for the online methods)."""
        return float(np.mean(self.c[self.t0:])) if len(self.c) > self.t0 else 1.0

    @property
    def distance_to_human(self) -> float:
        """dist(v_h, v_a) [m/s, L2 over the signal]."""
        return float(signals.dist(self.human_velocity, self.velocity))


# Export: an alteration as a trial with its per-sample record, ready for the tidy CSV and C3D writers.


def altered_trial(a: Alteration, encoder: Encoder | None = None) -> tuple[Trial, dict[str, np.ndarray]]:
    """The altered movement as a :class:`Trial` (label unknown) and its per-sample columns c, α and, with an encoder,
    ε̂(t)."""
    meta = dict(a.trial.metadata)
    meta.update(source_trial=a.trial.id, method=a.method, e_des=a.e_des, reference_trial=a.reference_id,
                eps_altered=round(a.eps, 6), eps_original=round(a.eps_original, 6))
    trial = Trial(f"{a.trial.id}_{a.method}", a.trial.participant, None, a.trial.dt, a.position, a.velocity, meta)
    extras = {"c": a.c, "alpha_x": a.alpha[:, 0], "alpha_y": a.alpha[:, 1], "alpha_z": a.alpha[:, 2]}
    if encoder is not None:
        extras["eps"] = eps_so_far(encoder, a.velocity)
    return trial, extras


def altered_trial_set(alterations: list[Alteration],
                      encoder: Encoder | None = None) -> tuple[TrialSet, dict[str, dict[str, np.ndarray]]]:
    """Several altered movements as one set, with their per-sample columns keyed by trial id."""
    pairs = [altered_trial(a, encoder) for a in alterations]
    return TrialSet([t for t, _ in pairs], name="altered"), {t.id: ex for t, ex in pairs}


def original_trial(trial: Trial, encoder: Encoder | None = None) -> tuple[Trial, dict[str, np.ndarray]]:
    """The unaltered movement as an export :class:`Trial` (label unknown, method "original") with c(t) = 1 and, with
    an encoder, ε̂(t): the same columns as :func:`altered_trial` gives, α left out."""
    meta = dict(trial.metadata)
    meta.update(source_trial=trial.id, method="original")
    if encoder is not None:
        meta["eps_original"] = round(float(encoder.predict(trial.velocity)), 6)
    out = Trial(f"{trial.id}_original", trial.participant, None, trial.dt, trial.position, trial.velocity, meta)
    extras = {"c": np.ones(trial.n_samples)}
    if encoder is not None:
        extras["eps"] = eps_so_far(encoder, trial.velocity)
    return out, extras
