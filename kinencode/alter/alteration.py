"""One altered movement, by any method: the :class:`Alteration` record, the methods' functions (``run_*``, named and
called by :mod:`kinencode.alter.registry`, whose :func:`~kinencode.alter.registry.alter` is the entry point), and the
movement as a trial for the writers (:func:`altered_trial`; :func:`original_trial` is the unaltered control).

Methods: ``offline_exact`` (problem (8) solved for the trial itself, v_r = proj_{D_e}(v_h)), ``offline_table``
(ŵ of eq. (11)), ``online`` (Sec. III-C) and ``online_corrector`` (Sec. IV), the paper's; ``online_smooth`` and
``online_smooth_corrector`` (:mod:`kinencode.alter.smooth`: the same decisions with c and the correction gain ramped, so
the stream has no step a person never makes); and ``offline_retimed`` (:mod:`kinencode.alter.retime`: problem (8) over the
nearest references, each blend retimed to end where the person ends), each giving altered velocities v_a.

Success is ``score(ε̂(v_a)) > 0.5`` (:data:`kinencode.model.encoder.SUCCESS_THRESHOLD`; score = ε̂ for e_des = 1,
1 − ε̂ for e_des = 0). For the online methods ε̂ is taken on v_a cut to the reference's length, as the reference
implementation does; for the offline methods on the whole blend, the signal problem (8) judged. Final position:
``‖p_h(H−1) − p_a(H−1)‖ ≤ δ_pos`` with H = max(len v_r, len v_h) and positions integrated from the person's start.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING, Any

import numpy as np

from kinencode import signals

from kinencode.model import blending

from kinencode.alter import retime
from kinencode.model.blending import WTable
from kinencode.model.encoder import SUCCESS_THRESHOLD, Encoder
from kinencode.errors import InputError
from kinencode.alter.online import Corrector, OnlineAlterer, OnlineConfig, eps_so_far
from kinencode.alter.smooth import GainCorrector, SmoothAlterer
from kinencode.trials import Trial, TrialSet

if TYPE_CHECKING:
    from kinencode.model.bundle import Bundle

__all__ = ["DELTA_POS", "Alteration", "alter_online", "altered_trial", "altered_trial_set", "original_trial",
           "run_offline_exact", "run_offline_retimed", "run_offline_table", "run_online"]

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

    @property
    def score(self) -> float:
        """How strongly ε̂ says e_des for the altered movement."""
        return float(blending.score(self.eps, self.e_des))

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


def alter_online(trial: Trial, table: WTable, not_encoding: np.ndarray, encoding: np.ndarray, *,
                 config: OnlineConfig = OnlineConfig(), corrector: Corrector | GainCorrector | None = None,
                 encoder: Encoder | None = None, method: str = "online", smooth: bool = False) -> Alteration:
    """Run the stream (Sec. III-C) over a recorded trial; the whole altered movement with c(t), α(t).

    ``smooth`` runs :class:`kinencode.alter.smooth.SmoothAlterer` (``corrector`` a GainCorrector; α(t) then holds the
    gain g(t) on every axis), otherwise the paper's :class:`OnlineAlterer`; ``method`` names the result. With an
    ``encoder``, ε̂ of v_a (cut to the reference's length) and of the person's movement are filled in.
    """
    if trial.n_samples < config.t0:
        raise InputError(f"trial {trial.id}: {trial.n_samples} samples, shorter than T0 = {config.t0}")
    kind = SmoothAlterer if smooth else OnlineAlterer
    alterer = kind(table, not_encoding, encoding, dt=trial.dt, config=config, corrector=corrector,
                   p_start=trial.position[0])
    for v in trial.velocity:
        alterer.push(v)
    alterer.finish(trial.n_samples)
    h = alterer.t
    v_a = alterer.velocity
    v_h = signals.pad(trial.velocity, h)
    ref = int(alterer.reference)
    v_r = signals.pad(encoding[ref], h)
    p0 = trial.position[0]
    p_a, p_h, p_r = (signals.integrate(x, p0, trial.dt) for x in (v_a, v_h, v_r))
    eps = eps_orig = float("nan")
    if encoder is not None:
        ref_len = int(signals.signal_length(v_r))
        eps = float(encoder.predict(v_a[: max(ref_len, 1)]))
        eps_orig = float(encoder.predict(trial.velocity))
    ref_id = table.encoding_ids[ref] if table.encoding_ids else str(ref)
    return Alteration(trial, method, table.e_des, v_a, p_a, v_h, p_h, v_r, p_r, ref_id, np.array(alterer.c_history),
                      np.array(alterer.alpha_history), eps, eps_orig, float(np.linalg.norm(p_h[-1] - p_a[-1])),
                      config.t0, ref, np.array(alterer.nearest_history))


# The methods' functions, as kinencode.alter.registry calls them (its Method.run); alter() is the entry point.


def run_online(bundle: Bundle, trial: Trial, *, method: str, scheme: str, e_des: int, online: OnlineConfig | None,
               corrector: Corrector | GainCorrector | None, **_: Any) -> Alteration:
    """An online method: the stream of ``scheme`` ("paper" or "smooth") over the recorded trial."""
    ne, en = bundle.sets(e_des)
    return alter_online(trial, bundle.tables[e_des], ne, en, config=online or OnlineConfig(), corrector=corrector,
                        encoder=bundle.encoder, method=method, smooth=scheme == "smooth")


def run_offline_exact(bundle: Bundle, trial: Trial, *, method: str, e_des: int, c: float | None,
                      **_: Any) -> Alteration:
    """``offline_exact``: problem (8) solved for the trial itself (or the blend at a given c)."""
    return _alter_offline(bundle, trial, method, e_des, c, exact=True)


def run_offline_table(bundle: Bundle, trial: Trial, *, method: str, e_des: int, c: float | None,
                      **_: Any) -> Alteration:
    """``offline_table``: c = ŵ of eq. (11) read from the w̃ table (or the blend at a given c)."""
    return _alter_offline(bundle, trial, method, e_des, c, exact=False)


def _alter_offline(bundle: Bundle, trial: Trial, method: str, e_des: int, c: float | None, *,
                   exact: bool) -> Alteration:
    ne, en = bundle.sets(e_des)
    enc = bundle.encoder
    table = bundle.tables[e_des]
    h = max(bundle.horizon, trial.n_samples)
    v_h = signals.pad(trial.velocity, h)
    en_h = np.pad(en, ((0, 0), (0, h - en.shape[1]), (0, 0)))
    j, _ = signals.proj(v_h, en_h)
    v_r = en_h[j]
    if c is None:
        if exact:
            c, _ = blending.best_c_normalised(enc, v_h, v_r, e_des=e_des)
        else:
            ne_h = np.pad(ne, ((0, 0), (0, h - ne.shape[1]), (0, 0)))
            c, _, _ = blending.w_hat(table, ne_h, en_h, v_h)
    # Eq. (7) on the movements' normalised time: both end together (no step where the shorter one runs out).
    horizon = max(trial.n_samples, int(signals.signal_length(v_r)))
    v_a = signals.pad(blending.blend_normalised(v_h, v_r, float(c))[0][0], horizon)
    v_h, v_r = v_h[:horizon], v_r[:horizon]
    p0 = trial.position[0]
    p_a, p_h, p_r = (signals.integrate(x, p0, trial.dt) for x in (v_a, v_h, v_r))
    return Alteration(trial, method, e_des, v_a, p_a, v_h, p_h, v_r, p_r,
                      table.encoding_ids[j] if table.encoding_ids else str(j), np.full(horizon, float(c)),
                      np.zeros((horizon, 3)), float(enc.predict(v_a)), float(enc.predict(trial.velocity)),
                      float(np.linalg.norm(p_h[-1] - p_a[-1])), 0, int(j))


def run_offline_retimed(bundle: Bundle, trial: Trial, *, method: str, e_des: int, **_: Any) -> Alteration:
    """``offline_retimed`` as an Alteration on the horizon of the longer of v_a, v_h and v_r."""
    r = retime.retimed(bundle, trial, e_des)
    _, en = bundle.sets(e_des)
    v_r = en[r.reference_index, : int(signals.signal_length(en[r.reference_index]))]
    h = max(len(r.velocity), trial.n_samples, len(v_r))
    v_a, v_h, v_r = (signals.pad(x, h) for x in (r.velocity, trial.velocity, v_r))
    p0 = trial.position[0]
    p_a, p_h, p_r = (signals.integrate(x, p0, trial.dt) for x in (v_a, v_h, v_r))
    ids = bundle.tables[e_des].encoding_ids
    return Alteration(trial, method, e_des, v_a, p_a, v_h, p_h, v_r, p_r,
                      ids[r.reference_index] if ids else str(r.reference_index), np.full(h, r.c), np.zeros((h, 3)),
                      r.eps, float(bundle.encoder.predict(trial.velocity)), float(np.linalg.norm(p_h[-1] - p_a[-1])),
                      0, r.reference_index)


# Export: an alteration as a trial with its per-sample record, ready for the tidy CSV and C3D writers.


def altered_trial(a: Alteration, encoder: Encoder | None = None) -> tuple[Trial, dict[str, np.ndarray]]:
    """The altered movement as a :class:`Trial` (label unknown) and its per-sample columns c, α and, with an encoder, ε̂(t)."""
    meta = dict(a.trial.metadata)
    meta.update(source_trial=a.trial.id, method=a.method, e_des=a.e_des, reference_trial=a.reference_id,
                eps_altered=round(a.eps, 6), eps_original=round(a.eps_original, 6))
    trial = Trial(f"{a.trial.id}_{a.method}", a.trial.participant, None, a.trial.dt, a.position, a.velocity, meta)
    extras = {"c": a.c, "alpha_x": a.alpha[:, 0], "alpha_y": a.alpha[:, 1], "alpha_z": a.alpha[:, 2]}
    if encoder is not None:
        extras["eps"] = eps_so_far(encoder, a.velocity)
    return trial, extras


def altered_trial_set(alterations: list[Alteration], encoder: Encoder | None = None) -> tuple[TrialSet, dict[str, dict[str, np.ndarray]]]:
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
