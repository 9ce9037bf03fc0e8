"""The alteration methods' functions, as :mod:`kinencode.alter.registry` names and calls them (its ``Method.run``;
:func:`~kinencode.alter.registry.alter` is the entry point), each returning an
:class:`~kinencode.alter.alteration.Alteration`.

Methods: ``offline_exact`` (problem (8) solved for the trial itself, v_r = proj_{D_e}(v_h)), ``offline_table``
(ŵ of eq. (11)), ``online`` (Sec. III-C) and ``online_corrector`` (Sec. IV), the paper's; ``online_smooth`` and
``online_smooth_corrector`` (:mod:`kinencode.alter.smooth`: the same decisions with c and the correction gain ramped,
so the stream has no step a person never makes); and ``offline_retimed`` (:mod:`kinencode.alter.retime`: problem (8)
over the nearest references, each blend retimed to end where the person ends), each giving altered velocities v_a.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from kinencode import signals
from kinencode.alter import retime, shift
from kinencode.alter.alteration import Alteration
from kinencode.alter.online import OnlineAlterer, OnlineConfig
from kinencode.errors import InputError
from kinencode.model import blending
from kinencode.model.blending import WTable
from kinencode.model.encoder import Encoder
from kinencode.trials import Trial

if TYPE_CHECKING:
    from kinencode.model.bundle import Bundle

__all__ = ["alter_online", "run_offline_exact", "run_offline_retimed", "run_offline_table", "run_online",
           "run_person_shift"]


def alter_online(trial: Trial, table: WTable, not_encoding: np.ndarray, encoding: np.ndarray, *,
                 config: OnlineConfig = OnlineConfig(), corrector: Any = None, encoder: Encoder | None = None,
                 method: str = "online", kind: type[OnlineAlterer] = OnlineAlterer) -> Alteration:
    """Run a stream of alterer class ``kind`` (the paper's Sec. III-C by default) over a recorded trial, from sets
    and a table of one's own; the whole altered movement with c(t), α(t). ``method`` names the result; with an
    ``encoder``, ε̂ of v_a (cut to the reference's length) and of the person's movement are filled in. A bundle's
    method is :func:`run_online`'s."""
    _check_t0(trial, config)
    alterer = kind(table, not_encoding, encoding, dt=trial.dt, config=config, corrector=corrector,
                   p_start=trial.position[0])
    return _streamed(trial, alterer, method=method, e_des=table.e_des, encoding=encoding,
                     encoding_ids=table.encoding_ids, encoder=encoder)


def run_online(bundle: Bundle, trial: Trial, *, method: str, e_des: int, online: OnlineConfig | None,
               alterer: type[OnlineAlterer], corrector: Any, **_: Any) -> Alteration:
    """An online method: a fresh streaming alterer of the entry's class, with its corrector (what
    :func:`~kinencode.alter.registry.online_alterer` builds for a live stream), over the recorded trial, then its
    tail."""
    config = online or OnlineConfig()
    _check_t0(trial, config)
    stream = bundle.alterer(e_des, kind=alterer, config=config, corrector=corrector, p_start=trial.position[0])
    return _streamed(trial, stream, method=method, e_des=e_des, encoding=bundle.sets(e_des)[1],
                     encoding_ids=bundle.tables[e_des].encoding_ids, encoder=bundle.encoder)


def _check_t0(trial: Trial, config: OnlineConfig) -> None:
    if trial.n_samples < config.t0:
        raise InputError(f"trial {trial.id}: {trial.n_samples} samples, shorter than T0 = {config.t0}")


def _streamed(trial: Trial, alterer: OnlineAlterer, *, method: str, e_des: int, encoding: np.ndarray,
              encoding_ids: tuple[str, ...], encoder: Encoder | None) -> Alteration:
    """The trial pushed through a fresh ``alterer``, then its tail (to the longer of the reference and the person);
    ε̂ of v_a cut to the reference's length, and of the person's movement (NaN without an encoder)."""
    for v in trial.velocity:
        alterer.push(v)
    alterer.finish(trial.n_samples)
    ref = int(alterer.reference)
    v_r = encoding[ref, : int(signals.signal_length(encoding[ref]))]
    v_a = alterer.velocity
    eps = eps_orig = float("nan")
    if encoder is not None:
        eps = float(encoder.predict(v_a[: max(len(v_r), 1)]))
        eps_orig = float(encoder.predict(trial.velocity))
    return Alteration.from_velocities(trial, method=method, e_des=e_des, velocity=v_a, reference_velocity=v_r,
                                      reference_id=encoding_ids[ref] if encoding_ids else str(ref),
                                      reference_index=ref, c=np.array(alterer.c_history),
                                      alpha=np.array(alterer.alpha_history), eps=eps, eps_original=eps_orig,
                                      t0=alterer.config.t0, nearest=np.array(alterer.nearest_history),
                                      horizon=alterer.t)


def _reference_id(bundle: Bundle, e_des: int, index: int) -> str:
    """The trial id of column ``index`` of the w̃ table for e_des (its index when the table has no ids)."""
    ids = bundle.tables[e_des].encoding_ids
    return ids[index] if ids else str(index)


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
    return Alteration.from_velocities(trial, method=method, e_des=e_des, velocity=v_a, reference_velocity=v_r,
                                      reference_id=_reference_id(bundle, e_des, j), reference_index=int(j),
                                      c=float(c), eps=float(enc.predict(v_a)),
                                      eps_original=float(enc.predict(trial.velocity)), horizon=horizon)


def run_offline_retimed(bundle: Bundle, trial: Trial, *, method: str, e_des: int, c: float | None = None,
                        **_: Any) -> Alteration:
    """``offline_retimed`` as an Alteration on the horizon of the longer of v_a, v_h and v_r (``c`` forces every
    candidate's blend weight)."""
    r = retime.retimed(bundle, trial, e_des, c=c)
    _, en = bundle.sets(e_des)
    v_r = en[r.reference_index, : int(signals.signal_length(en[r.reference_index]))]
    return Alteration.from_velocities(trial, method=method, e_des=e_des, velocity=r.velocity, reference_velocity=v_r,
                                      reference_id=_reference_id(bundle, e_des, r.reference_index),
                                      reference_index=r.reference_index, c=r.c, eps=r.eps,
                                      eps_original=float(bundle.encoder.predict(trial.velocity)))


def run_reference_retimed(bundle: Bundle, trial: Trial, *, method: str, e_des: int, **_: Any) -> Alteration:
    """The trivial baseline: ``offline_retimed``'s search with c = 0, another person's encoding movement whole,
    retimed to end where the person ends. A method that scores no better than it has not shown anything."""
    return run_offline_retimed(bundle, trial, method=method, e_des=e_des, c=0.0)


def run_person_shift(bundle: Bundle, trial: Trial, *, method: str, e_des: int,
                     difference: shift.EncodingShift | None = None, **_: Any) -> Alteration:
    """``person_shift`` (:mod:`kinencode.alter.shift`): the person's movement plus g times the population's
    person-relative encoding difference, its duration and timing moved by the knobs h and a, the endpoint kept
    exactly; the Alteration's c holds g (0: the person's shape as recorded), its reference the person with the whole
    difference (g = h = 1, a = 0); ``difference`` replaces the population's (:func:`kinencode.alter.shift.shifted`)."""
    difference = shift.population_shift(bundle, e_des) if difference is None else difference
    v_a, (gain, _, _), eps = shift.shifted(bundle, trial, e_des, difference=difference)
    v_h = trial.velocity[: int(signals.signal_length(trial.velocity))]
    v_r = shift.shift_velocity(v_h, difference, 1.0)
    return Alteration.from_velocities(trial, method=method, e_des=e_des, velocity=v_a, reference_velocity=v_r,
                                      reference_id=f"{trial.id}+shift", reference_index=-1, c=gain, eps=eps,
                                      eps_original=float(bundle.encoder.predict(trial.velocity)),
                                      horizon=max(len(v_a), len(v_h), len(v_r)) + 1)
