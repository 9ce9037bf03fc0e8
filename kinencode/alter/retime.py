"""Offline and retimed: problem (8) over the nearest references, each blend retimed to end where the person ends;
of those that encode, end on the object and pass for a person's, the one with the largest c is kept.

For one recorded trial v_h (T, 3) [m/s]:

1. **Candidates**: the nearest references of D_e by eq. (3), nearest first (how many: chosen on the bundle's
   select split at training, ``manifest.config.retimed_candidates``; :data:`CANDIDATES` otherwise).
2. **Blend**: c = problem (8) on the normalised-time blend (:func:`kinencode.model.blending.best_c_normalised`).
3. **Retime**: the duration factor s minimising ‖s·D_b − D_h‖ (D the displacements), clipped to
   [:data:`RETIME_MIN`, :data:`RETIME_MAX`]; v_a is the blend resampled (cubic) to round(s·L_b) samples.
4. **Keep** the usable candidate (score > 0.5, final distance ≤ δ_pos, every check within the *training* trials'
   ranges at :data:`SELECTION_PERCENTILES`) with the largest c; else the best by (ends and encodes, encodes, c).

Why retiming works, and what it measured: docs/method.md, "offline_retimed".
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from kinencode import signals
from kinencode._threads import one_blas_thread
from kinencode.model import blending, decision
from kinencode.model.decision import SUCCESS_THRESHOLD
from kinencode.model.plausibility import check

if TYPE_CHECKING:
    from kinencode.model.bundle import Bundle
    from kinencode.trials import Trial

__all__ = ["CANDIDATES", "CANDIDATE_COUNTS", "best_index", "candidate_table", "RETIME_MAX", "RETIME_MIN", "Retimed",
           "duration_factor", "retime", "retimed"]

CANDIDATES = 40
"""References tried per trial when the bundle chose no count (the largest of :data:`CANDIDATE_COUNTS`)."""
CANDIDATE_COUNTS = (10, 20, 40)
"""The counts `kinencode train` chooses from on the select split."""
SELECTION_PERCENTILES = (2.5, 97.5)
"""The human ranges a candidate must fall in, as percentiles of the training trials' figures."""
RETIME_MIN, RETIME_MAX = 0.8, 1.25
"""Bounds of the duration factor s: a movement is played at most 25 % slower or 20 % faster than its blend."""


def retime(velocity: np.ndarray, factor: float) -> np.ndarray:
    """A velocity (T, 3) [m/s] played ``factor`` times as long: resampled (cubic) to round(factor·L) samples over its
    unpadded length L, so that every fraction of the movement keeps its velocity and the displacement scales by
    about ``factor``."""
    v = np.asarray(velocity, np.float64)
    n_in = int(signals.signal_length(v))
    if n_in < 2:
        return v[:n_in].copy()
    n_out = max(2, int(round(factor * n_in)))
    return signals.resample(v[None], n_out, lengths=np.array([n_in]), kind="cubic")[0]


def duration_factor(blend_velocity: np.ndarray, human_velocity: np.ndarray) -> float:
    """The duration factor s ∈ [RETIME_MIN, RETIME_MAX] that brings the blend's displacement nearest the person's
    (least squares over the axes; the displacement of a retimed movement scales with s)."""
    d_b = np.asarray(blend_velocity, np.float64).sum(axis=0)
    d_h = np.asarray(human_velocity, np.float64).sum(axis=0)
    denom = float(d_b @ d_b)
    s = float(d_h @ d_b) / denom if denom > 0 else 1.0
    return float(np.clip(s, RETIME_MIN, RETIME_MAX))


class Retimed:
    """One trial's retimed alteration: the kept candidate's velocity (T, 3) [m/s], its reference's index in D_e, c,
    the duration factor, ε̂, and how many candidates were usable."""

    __slots__ = ("velocity", "reference_index", "c", "factor", "eps", "n_usable", "n_candidates")

    def __init__(self, velocity: np.ndarray, reference_index: int, c: float, factor: float, eps: float,
                 n_usable: int, n_candidates: int) -> None:
        self.velocity, self.reference_index, self.c, self.factor, self.eps = velocity, reference_index, c, factor, eps
        self.n_usable, self.n_candidates = n_usable, n_candidates


def retimed(bundle: Bundle, trial: Trial, e_des: int = 1, *, candidates: int | None = None,
            delta_pos: float = 0.020, c: float | None = None) -> Retimed:
    """The retimed alteration of one trial (module docstring). ``candidates`` defaults to the count the bundle
    chose on its select split (:data:`CANDIDATES` for a bundle without one); ``c`` forces the blend weight of every
    candidate (c = 0: another person's encoding movement whole, retimed, the trivial baseline)."""
    with one_blas_thread:  # many small products: OpenBLAS's threads cost more than they give (30x here)
        flags, kept = candidate_table(bundle, trial, e_des, candidates=candidates, delta_pos=delta_pos, c=c)
    return kept[best_index(flags)]


def best_index(flags: np.ndarray) -> int:
    """The kept candidate among rows (usable, ends, encodes, c) in nearest-first order: usable with the largest c,
    then (ends and encodes), encodes, c; among equals the nearest."""
    keys = [(bool(u), bool(e and n), bool(n), float(c), -k) for k, (u, e, n, c) in enumerate(flags)]
    return max(range(len(keys)), key=keys.__getitem__)


def candidate_table(bundle: Bundle, trial: Trial, e_des: int = 1, *, candidates: int | None = None,
                    delta_pos: float = 0.020, c: float | None = None) -> tuple[np.ndarray, list[Retimed]]:
    """Every candidate of one trial, nearest first: flags (K, 4) = (usable, ends, encodes, c) and the Retimed of each
    (``n_usable`` counts the usable among the first K)."""
    if candidates is None:
        candidates = int(bundle.manifest["config"].get("retimed_candidates", CANDIDATES))
    _, en = bundle.sets(e_des)
    enc = bundle.encoder
    ranges = bundle.training_ranges(SELECTION_PERCENTILES)
    v_h = np.asarray(trial.velocity, np.float64)
    h = max(en.shape[1], len(v_h))
    en_h = np.pad(en, ((0, 0), (0, h - en.shape[1]), (0, 0)))
    order = np.argsort(signals.dist(en_h, signals.pad(v_h, h)[None]), kind="stable")[:candidates]
    d_h = v_h.sum(axis=0) * trial.dt
    flags, out = [], []
    c_all = (blending.best_c_normalised_many(enc, v_h, en_h[order], e_des=e_des)[0] if c is None
             else np.full(len(order), float(c)))
    for j, c_j in zip(order, c_all):
        blends, lengths = blending.blend_normalised(v_h, en_h[j], c_j)
        v_b = blends[0, : int(lengths[0])]
        s = duration_factor(v_b, v_h)
        v_a = retime(v_b, s)
        eps = float(enc.predict(v_a[None])[0])
        encodes = float(decision.score(np.asarray(eps), e_des)) > SUCCESS_THRESHOLD
        ends = float(np.linalg.norm(v_a.sum(axis=0) * trial.dt - d_h)) <= delta_pos
        human = all(ch.passed for ch in check(v_a, ranges, dt=trial.dt))
        flags.append((encodes and ends and human, ends, encodes, float(c_j)))
        out.append(Retimed(v_a, int(j), float(c_j), s, eps, 0, len(order)))
    f = np.array(flags, dtype=np.float64).reshape(-1, 4)
    n_usable = int(f[:, 0].sum())
    for r in out:
        r.n_usable = n_usable
    return f, out
