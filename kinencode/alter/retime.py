"""Offline and retimed: problem (8) over the nearest references, each blend retimed so that it ends where the person
ends, the one closest to the person kept among those that encode, end on the object and pass for a person's.

Why retiming. ε̂ reads a movement's velocity profile over the movement's own duration (its inputs are the three
velocity components resampled to a fixed number of points over the duration, :meth:`kinencode.model.encoder.Encoder.features`).
Played slower or faster, a velocity profile keeps its values at every fraction of the movement, so ε̂ barely moves,
while the displacement (Σ v·dt) scales with the duration. The endpoint and the encoding, which fight each other in
every correction that adds velocity (docs/corrector.md: the pure reference brought within 10 mm of the person's end
by an added correction encodes in 0.48 of the training trials), come apart: the duration fixes the reach's length,
and the choice of reference its direction.

For one recorded trial v_h (the whole movement is known, so this is an offline method, like ``offline_exact``):

1. **Candidates**: the :data:`CANDIDATES` references of D_e nearest to v_h by eq. (3), nearest first.
2. **Blend**: for each, c = problem (8)'s solution (:func:`kinencode.model.blending.best_c`, the paper's rule) and
   v_b = c·v_h + (1−c)·v_r (7), on the longer of the two durations, as ``offline_exact`` does.
3. **Retime**: the duration factor s minimising ‖s·D_b − D_h‖ (D the displacements; least squares over the three
   axes), clipped to [:data:`RETIME_MIN`, :data:`RETIME_MAX`]; v_a is v_b resampled to round(s·L_b) samples with the
   encoder's own cubic resampling. The speeds are kept; only the time axis stretches.
4. **Keep** the candidate that is usable — encodes (score > 0.5), ends within δ_pos of the person's end, and passes
   every plausibility check against the human ranges of the bundle's *training* trials (never the trials it is
   judged on) — with the largest c, the one closest to the person; among equal c the one nearer by eq. (3). When
   none is usable, the best by (ends and encodes, encodes, c).

The trivial way to encode and end on the object is to show someone else's movement retimed (c = 0): the kept c
says how much of the person is left, and `kinencode evaluate` reports ``mean_c`` beside the rates.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from kinencode import signals

from kinencode.model import blending
from kinencode.model.encoder import SUCCESS_THRESHOLD
from kinencode.model.plausibility import check

if TYPE_CHECKING:
    from kinencode.model.bundle import Bundle
    from kinencode.trials import Trial

__all__ = ["CANDIDATES", "RETIME_MAX", "RETIME_MIN", "Retimed", "duration_factor", "retime", "retimed"]

CANDIDATES = 40
"""References tried per trial, nearest by eq. (3) first. On the embedded study's held-out baseline trials (seed-0
bundle, e_des = 1), 20 and 40 candidates leave 0.90 and 0.94 of the trials usable, at mean c 0.49 and 0.54."""
SELECTION_PERCENTILES = (2.5, 97.5)
"""The human ranges a candidate must fall in, as percentiles of the training trials' figures."""
RETIME_MIN, RETIME_MAX = 0.8, 1.25
"""Bounds of the duration factor s: a movement is played at most 25 % slower or 20 % faster than its blend. On the
embedded study the unclipped factor lies within them for most trials; the bounds keep a stimulus's duration and
peak timing where people's are."""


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


def retimed(bundle: Bundle, trial: Trial, e_des: int = 1, *, candidates: int = CANDIDATES,
            delta_pos: float = 0.020) -> Retimed:
    """The retimed alteration of one trial (module docstring)."""
    _, en = bundle.sets(e_des)
    enc = bundle.encoder
    ranges = bundle.training_ranges(SELECTION_PERCENTILES)
    v_h = np.asarray(trial.velocity, np.float64)
    h = max(en.shape[1], len(v_h))
    en_h = np.pad(en, ((0, 0), (0, h - en.shape[1]), (0, 0)))
    order = np.argsort(signals.dist(en_h, signals.pad(v_h, h)[None]), kind="stable")[:candidates]
    # Problem (8) for every candidate at once: one classifier call over candidates × C, each blend over the
    # longer of its two signals (as best_c pads them), ends of C over the pure signals' own durations.
    grid = blending.C_GRID
    blends = blending.blend(signals.pad(v_h, h)[None, None], en_h[order][:, None], grid[None, :, None, None])
    scores = blending.score(np.asarray(enc.predict(blends.reshape(-1, h, 3))).reshape(len(order), len(grid)), e_des)
    c_all = grid[blending.choose(scores, scores[:, 0], 0.9)]
    d_h = v_h.sum(axis=0) * trial.dt
    best_key, best = None, None
    n_usable = 0
    for rank, (j, c) in enumerate(zip(order, c_all)):
        v_b = blending.blend(signals.pad(v_h, h), en_h[j], c)
        v_b = v_b[: int(signals.signal_length(v_b))]
        s = duration_factor(v_b, v_h)
        v_a = retime(v_b, s)
        eps = float(enc.predict(v_a[None])[0])
        encodes = float(blending.score(np.asarray(eps), e_des)) > SUCCESS_THRESHOLD
        ends = float(np.linalg.norm(v_a.sum(axis=0) * trial.dt - d_h)) <= delta_pos
        # Offline: nothing switches inside the movement, so the jump checks look at no instant (as for offline_exact).
        human = all(ch.passed for ch in check(v_a, ranges, dt=trial.dt, switches=np.empty(0, np.int64)))
        usable = encodes and ends and human
        n_usable += usable
        key = (usable, encodes and ends, encodes, float(c), -rank)
        if best_key is None or key > best_key:
            best_key, best = key, (v_a, int(j), float(c), s, eps)
    v_a, j, c, s, eps = best
    return Retimed(v_a, j, c, s, eps, n_usable, len(order))
