"""The alteration methods' functions, as :mod:`kinencode.alter.registry` names and calls them (its ``Method.run``;
:func:`~kinencode.alter.registry.alter` is the entry point), each returning an
:class:`~kinencode.alter.alteration.Alteration`.

Methods: ``offline_exact`` (problem (8) solved for the trial itself, v_r = proj_{D_e}(v_h)), ``offline_table``
(ŵ of eq. (11)), ``online`` (Sec. III-C) and ``online_corrector`` (Sec. IV), the paper's; ``online_smooth`` and
``online_smooth_corrector`` (:mod:`kinencode.alter.smooth`: the same decisions with c and the correction gain ramped, so
the stream has no step a person never makes); and ``offline_retimed`` (:mod:`kinencode.alter.retime`: problem (8) over the
nearest references, each blend retimed to end where the person ends), each giving altered velocities v_a.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from kinencode import signals
from kinencode.alter import retime
from kinencode.alter.alteration import Alteration
from kinencode.alter.online import Corrector, OnlineAlterer, OnlineConfig
from kinencode.alter.smooth import GainCorrector, SmoothAlterer
from kinencode.errors import InputError
from kinencode.model import blending
from kinencode.model.blending import WTable
from kinencode.model.encoder import Encoder
from kinencode.trials import Trial

if TYPE_CHECKING:
    from kinencode.model.bundle import Bundle

__all__ = ["alter_online", "run_offline_exact", "run_offline_retimed", "run_offline_table", "run_online"]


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


def run_offline_retimed(bundle: Bundle, trial: Trial, *, method: str, e_des: int, c: float | None = None,
                        **_: Any) -> Alteration:
    """``offline_retimed`` as an Alteration on the horizon of the longer of v_a, v_h and v_r (``c`` forces every
    candidate's blend weight)."""
    r = retime.retimed(bundle, trial, e_des, c=c)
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


def run_reference_retimed(bundle: Bundle, trial: Trial, *, method: str, e_des: int, **_: Any) -> Alteration:
    """The trivial baseline: ``offline_retimed``'s search with c = 0, another person's encoding movement whole,
    retimed to end where the person ends. A method that scores no better than it has not shown anything."""
    return run_offline_retimed(bundle, trial, method=method, e_des=e_des, c=0.0)
