"""Blending (Sec. III): eq. (7), problem (8) and the restricted solution function w̃ (Algorithm 1), ŵ (eq. (11)).

:func:`blend` is eq. (7) as written, sample by sample on the longer horizon (the w̃ table and the online schemes
use it); :func:`blend_normalised` is eq. (7) on each movement's own normalised time, what the offline methods
output (docs/method.md, "The normalised-time blend", says where and why it departs from eq. (7)).

``v_a = c·v_h + (1−c)·v_r`` (7). Problem (8) asks for the largest c of the grid C for which the classifier says
e_des. The reference implementation's rule, used here: the largest c with score ≥ ``threshold`` (0.9), and if no c
reaches it, the largest c whose score is at least ``threshold`` times the pure reference's own score. The score is
ε̂ for e_des = 1 and 1 − ε̂ for e_des = 0 (removing the information mirrors adding it).

The w̃ table holds that c for every pair (v_ne ∈ D_¬e, v_r ∈ D_e), as an index into C. It is computed vectorised:
resampling and the classifier's first layer are affine, so wherever the blend's duration does not depend on c (the
longer of the two movements, for every 0 < c < 1) the first layer's output is ``c·z(v_h) + (1−c)·z(v_r)``. The
first-layer rows are computed once per signal and per duration it is actually blended over (the lengths of its
longer partners, and its own if a partner is not longer). A compiled kernel (:mod:`kinencode.model.table_kernel`,
numba, on every core) then takes each pair in one pass: the head over all of C from each hidden unit's breakpoint in
c, and the rule from the top of C down, in logit space. The ends of the grid (c = 0 and c = 1, where the duration is the
reference's or the human's own) are the pure signals' scores.

The table equals Algorithm 1 run literally (:func:`literal_table`), not just nearly: the two compute the same exact
values in different orders, so their logits differ by at most a rounding bound (:func:`_logit_error_bound`,
Higham's γ_n), and a comparison with a threshold can only come out differently where the logit lies within that
bound of it. Such a pair, and a pair whose blend ends early at some c (its last sample cancels, so the literal
duration is shorter), is decided by the literal algorithm itself (``WTable.rechecked`` counts them).
"""

from __future__ import annotations

import dataclasses
import os
from concurrent.futures import ThreadPoolExecutor
from typing import TYPE_CHECKING

import numpy as np
from tqdm.auto import tqdm

from kinencode import signals
from kinencode._threads import one_blas_thread
from kinencode.errors import InputError
from kinencode.model.decision import score

if TYPE_CHECKING:
    from kinencode.model.encoder import Encoder

__all__ = [
    "C_GRID",
    "WTable",
    "best_c",
    "best_c_normalised",
    "best_c_normalised_many",
    "blend",
    "blend_normalised",
    "blend_positions",
    "literal_table",
    "normalised_length",
    "w_hat",
    "choose",
    "w_table",
]

C_GRID = np.linspace(0.0, 1.0, 50)
"""C: 50 equally spaced values of [0, 1], both ends included (Sec. V)."""


def blend(v_h: np.ndarray, v_r: np.ndarray, c: float | np.ndarray) -> np.ndarray:
    """Eq. (7): ``c·v_h + (1−c)·v_r`` [m/s], for whole signals or single samples.

    ``c`` is a scalar, or one weight per signal along the leading axes of v: c of shape (B,) with v of shape (B, 3)
    (a sample per episode) or (B, T, 3); a grid of weights over one signal is ``blend(v_h[None], v_r[None], grid)``.
    """
    if isinstance(c, float):  # one stream's sample: no array conversion on the per-sample path
        return c * v_h + (1.0 - c) * v_r
    c = np.asarray(c, dtype=np.float64)
    if c.ndim:
        c = c.reshape(c.shape + (1,) * (np.ndim(v_h) - c.ndim))
    return c * v_h + (1.0 - c) * v_r


def blend_positions(v_a: np.ndarray, p_start: np.ndarray, dt: float) -> np.ndarray:
    """Positions [m] of an altered velocity, integrated by eq. (1) from the human's start ``p_a(1) = p_h(1)``."""
    return signals.integrate(v_a, p_start, dt)


def choose(scores: np.ndarray, ref_score: np.ndarray, threshold: float) -> np.ndarray:
    """Index of the largest grid value accepted by the rule, for scores (..., |C|) ordered like C (ascending)."""
    n_c = scores.shape[-1]
    ok = scores >= threshold
    fallback = scores >= threshold * ref_score[..., None]
    top = n_c - 1 - np.argmax(ok[..., ::-1], axis=-1)
    top_fb = n_c - 1 - np.argmax(fallback[..., ::-1], axis=-1)
    # c = 0 is the reference itself, so the fallback always accepts at least index 0.
    return np.where(ok.any(axis=-1), top, np.where(fallback.any(axis=-1), top_fb, 0))


def best_c(encoder: Encoder, v_h: np.ndarray, v_r: np.ndarray, *, e_des: int = 1, grid: np.ndarray = C_GRID,
           threshold: float = 0.9) -> tuple[float, float]:
    """Problem (8) for one pair: the largest c ∈ C the rule accepts, and ε̂ of the blend at that c (exact)."""
    h = max(len(v_h), len(v_r))
    v_h, v_r = signals.pad(v_h, h), signals.pad(v_r, h)
    eps = encoder.predict(blend(v_h[None], v_r[None], grid))
    s = score(eps, e_des)
    k = int(choose(s, np.asarray(s[0]), threshold))
    return float(grid[k]), float(eps[k])


def normalised_length(n_h: int, n_r: int, c: float | np.ndarray) -> np.ndarray:
    """Samples of the normalised-time blend: round(c·L_h + (1−c)·L_r), at least 2 (the duration blends too)."""
    c = np.asarray(c, np.float64)
    return np.maximum(2, np.rint(c * n_h + (1.0 - c) * n_r)).astype(np.int64)


def blend_normalised(v_h: np.ndarray, v_r: np.ndarray, c: float | np.ndarray, *,
                     resampled_h: dict[int, np.ndarray] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Eq. (7) on the movements' own normalised time: v_h and v_r (T, 3) [m/s] are each resampled (cubic, as ε̂
    reads them) over their unpadded lengths to L = :func:`normalised_length` samples, then ``c·ṽ_h + (1−c)·ṽ_r``.

    Both signals end together, so the blend has no step where the shorter one runs out; c = 1 is v_h and c = 0 is
    v_r exactly. Returns the blends (K, H, 3) zero-padded to H = max(L_h, L_r) and their lengths (K,), K = the
    number of values of c (a scalar c gives K = 1). ``resampled_h`` keeps v_h resampled to each length, for calls
    that blend the same v_h with many references (the same floats as without it).
    """
    n_h, n_r = int(signals.signal_length(v_h)), int(signals.signal_length(v_r))
    cs = np.atleast_1d(np.asarray(c, np.float64))
    lengths = normalised_length(n_h, n_r, cs)
    out = np.zeros((len(cs), max(n_h, n_r, int(lengths.max())), 3))
    h, r = np.asarray(v_h, np.float64)[:n_h], np.asarray(v_r, np.float64)[:n_r]
    for length in np.unique(lengths):
        k = np.flatnonzero(lengths == length)
        a = resampled_h.get(int(length)) if resampled_h is not None else None
        if a is None:
            a = signals.resampling_matrix(n_h, int(length), "cubic") @ h
            if resampled_h is not None:
                resampled_h[int(length)] = a
        b = signals.resampling_matrix(n_r, int(length), "cubic") @ r
        out[k, :length] = blend(a[None], b[None], cs[k])
    return out, lengths


def best_c_normalised(encoder: Encoder, v_h: np.ndarray, v_r: np.ndarray, *, e_des: int = 1,
                      grid: np.ndarray = C_GRID, threshold: float = 0.9) -> tuple[float, float]:
    """Problem (8) with the normalised-time blend (:func:`blend_normalised`): the largest c ∈ C the rule accepts,
    and ε̂ of that blend."""
    c, eps = best_c_normalised_many(encoder, v_h, np.asarray(v_r)[None], e_des=e_des, grid=grid, threshold=threshold)
    return float(c[0]), float(eps[0])


def best_c_normalised_many(encoder: Encoder, v_h: np.ndarray, references: np.ndarray, *, e_des: int = 1,
                           grid: np.ndarray = C_GRID, threshold: float = 0.9) -> tuple[np.ndarray, np.ndarray]:
    """:func:`best_c_normalised` for one v_h (T, 3) and several references (K, T', 3), in one classifier call:
    c (K,) and ε̂ of each chosen blend (K,)."""
    resampled_h: dict[int, np.ndarray] = {}
    parts = [blend_normalised(v_h, v_r, grid, resampled_h=resampled_h) for v_r in references]
    h = max(p[0].shape[1] for p in parts)
    blends = np.concatenate([np.pad(b, ((0, 0), (0, h - b.shape[1]), (0, 0))) for b, _ in parts])
    eps = np.asarray(encoder.predict(blends, np.concatenate([n for _, n in parts]))).reshape(len(parts), len(grid))
    s = score(eps, e_des)
    k = choose(s, s[:, 0], threshold)
    return grid[k], eps[np.arange(len(parts)), k]


@dataclasses.dataclass(frozen=True)
class WTable:
    """w̃(e_des, ·, ·) on a training set: ``index[i, j]`` is the grid index of c for (D_¬e[i], D_e[j])."""

    e_des: int
    index: np.ndarray
    grid: np.ndarray
    not_encoding_ids: tuple[str, ...]
    encoding_ids: tuple[str, ...]
    fallback: np.ndarray
    rechecked: int = 0
    """Pairs that :func:`w_table` left to Algorithm 1 run literally (a logit within its rounding bound of a
    threshold, or a blend that ends early); 0 for a table read from a bundle."""

    def c(self, i: int | np.ndarray, j: int | np.ndarray) -> np.ndarray:
        """The c of pair(s) (D_¬e[i], D_e[j])."""
        return self.grid[self.index[i, j]]

    @property
    def fallback_rate(self) -> float:
        """Fraction of pairs where no c reached the threshold and the relative rule decided."""
        return float(self.fallback.mean())


def w_table(encoder: Encoder, not_encoding: np.ndarray, encoding: np.ndarray, *, e_des: int = 1,
            grid: np.ndarray = C_GRID, threshold: float = 0.9, batch_pairs: int = 4096, progress: bool = True,
            not_encoding_ids: tuple[str, ...] = (), encoding_ids: tuple[str, ...] = ()) -> WTable:
    """Algorithm 1 for every pair at once: velocities (N_ne, H, 3) and (N_e, H, 3) [m/s] on one horizon.

    Blocks of about ``batch_pairs`` pairs (whole rows) go to the compiled kernel, on as many threads as there are
    cores (it releases the GIL); only each pair's chosen index and fallback flag are kept, so memory grows with
    N_ne · N_e, not with |C|. ``grid`` must be ascending within [0, 1].
    """
    ne = np.asarray(not_encoding, np.float64)
    en = np.asarray(encoding, np.float64)
    if ne.shape[1:] != en.shape[1:]:
        raise InputError(f"both sets must share a horizon, got {ne.shape} and {en.shape}")
    grid = np.asarray(grid, np.float64)
    if grid.ndim != 1 or len(grid) == 0 or np.any(np.diff(grid) <= 0) or grid[0] < 0.0 or grid[-1] > 1.0:
        raise InputError("the grid of c must be strictly ascending within [0, 1]")
    if not 0.0 < threshold < 1.0:
        raise InputError(f"the threshold must lie in (0, 1), got {threshold}")
    if len(grid) > 256:
        raise InputError(f"the table stores grid indices as uint8: at most 256 values of c, got {len(grid)}")
    n_ne, n_en = len(ne), len(en)
    if n_ne == 0 or n_en == 0:
        empty = np.zeros((n_ne, n_en), dtype=np.uint8)
        return WTable(e_des, empty, grid, tuple(not_encoding_ids), tuple(encoding_ids), empty.astype(bool))
    all_v = np.concatenate([ne, en])
    all_len = signals.signal_length(all_v)
    len_ne, len_en = all_len[:n_ne], all_len[n_ne:]

    with one_blas_thread, ThreadPoolExecutor(max_workers=_n_cores()) as pool:
        index, fallback, near = _decide_pairs(encoder, all_v, all_len, n_ne, e_des=e_des, grid=grid,
                                              threshold=threshold, batch_pairs=batch_pairs, progress=progress,
                                              pool=pool)
    # Pairs the fast path cannot vouch for are decided by the literal algorithm itself.
    recheck = near | _blends_that_shorten(ne, en, len_ne, len_en, grid[(grid > 0.0) & (grid < 1.0)])
    for i, j in zip(*np.nonzero(recheck)):
        index[i, j], fallback[i, j] = _literal_pair(encoder, ne[i], en[j], e_des=e_des, grid=grid, threshold=threshold)
    return WTable(e_des, index, grid, tuple(not_encoding_ids), tuple(encoding_ids), fallback,
                  rechecked=int(recheck.sum()))


def _decide_pairs(encoder: Encoder, all_v: np.ndarray, all_len: np.ndarray, n_ne: int, *, e_des: int,
                  grid: np.ndarray, threshold: float, batch_pairs: int, progress: bool,
                  pool: ThreadPoolExecutor) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The fast path over every pair of rows all_v[:n_ne] and columns all_v[n_ne:]: index, fallback and the pairs
    it cannot vouch for (``near``), each (N_ne, N_e); blocks of rows on the pool's threads."""
    # numba: imported (and compiled, or loaded from its cache) on first use
    from kinencode.model import table_kernel as wkernel

    n_en = len(all_v) - n_ne
    z, pos = _first_layer_rows(encoder, all_v, _rows_needed(all_len[:n_ne], all_len[n_ne:], all_v.shape[1]), pool)
    # The pure signals' scores from their rows over their own length: ε̂ as predict() computes it, within the bound.
    s_pure = score(encoder.from_first_layer(z[pos[np.arange(len(all_v)), all_len]]), e_des)
    c_in = grid[(grid > 0.0) & (grid < 1.0)]
    w2, b2 = encoder.head
    sign = 1.0 if e_des == 1 else -1.0  # score = sigmoid(sign · logit): the kernel compares sign · logit
    bound = _logit_error_bound(encoder, all_v, np.flatnonzero(pos.max(axis=0) >= 0), len(grid))
    # The rule's thresholds: the absolute one, then each column's relative one (the fallback).
    rules = _threshold_rules(np.r_[threshold, threshold * s_pure[n_ne:]], bound)
    step = _uniform_step(c_in)

    index = np.empty((n_ne, n_en), dtype=np.uint8)
    fallback = np.empty((n_ne, n_en), dtype=bool)
    near = np.empty((n_ne, n_en), dtype=bool)
    rows_per_block = max(1, batch_pairs // max(n_en, 1))

    def run_block(start: int) -> int:
        stop = min(start + rows_per_block, n_ne)
        wkernel.decide_rows(start, stop, z, pos, all_len, n_ne, s_pure, c_in, 1.0 / step if step else 0.0,
                            int(grid[0] == 0.0), bool(grid[-1] == 1.0), sign * w2, sign * b2, rules,
                            index, fallback, near)
        return (stop - start) * n_en

    with tqdm(total=n_ne * n_en, desc=f"w̃ table (e_des={e_des})", unit="pair", disable=not progress) as bar:
        for done in pool.map(run_block, range(0, n_ne, rows_per_block)):
            bar.update(done)
    return index, fallback, near


def _n_cores() -> int:
    """Cores this process may run on (the kernel's threads)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def _uniform_step(c: np.ndarray) -> float:
    """The grid's spacing if it is uniform (the kernel then counts breakpoints by arithmetic), else 0."""
    if len(c) < 2:
        return 0.0
    step = (c[-1] - c[0]) / (len(c) - 1)
    return float(step) if np.allclose(np.diff(c), step, rtol=1e-12, atol=0.0) else 0.0


_ROUNDING = 64 * 2.0**-53
"""Slack for the few roundings of a sigmoid, a log or a product next to a comparison (≈ 7e-15, generous)."""


def _threshold_rules(t: np.ndarray, bound: float) -> np.ndarray:
    """(t, logit(t), margin in logit, margin in score) per threshold t, for the kernel's comparisons.

    Literally, a score sigmoid(x) is compared with t; the kernel compares its own logit with logit(t), which agrees
    unless its logit lies within ``bound`` (the two logits' largest difference) plus the literal sigmoid's rounding
    seen through its slope t(1 − t) at the threshold; a pure score is compared with t directly, within bound/4 (the
    sigmoid's largest slope). A relative threshold carries its pure score's error too: margins doubled. A t outside
    (0, 1) (a pure score of 0) gets infinite margins: the literal algorithm decides those pairs.
    """
    t = np.asarray(t, np.float64)
    ok = (t > 0.0) & (t < 1.0)
    ts = np.where(ok, t, 0.5)
    logit = np.log(ts / (1.0 - ts))
    margin_x = bound + _ROUNDING * (1.0 + np.abs(logit) + 1.0 / (ts * (1.0 - ts)))
    margin_s = np.full(t.shape, 0.25 * bound + _ROUNDING)
    relative = np.arange(len(t)) > 0
    margin_x, margin_s = np.where(relative, 2.0, 1.0) * margin_x, np.where(relative, 2.0, 1.0) * margin_s
    return np.stack([t, np.where(ok, logit, 0.0), np.where(ok, margin_x, np.inf), np.where(ok, margin_s, np.inf)], -1)


def _rows_needed(len_ne: np.ndarray, len_en: np.ndarray, horizon: int) -> np.ndarray:
    """need[s, d]: whether signal s (rows of D_¬e, then D_e) is needed resampled over d samples: the duration of a
    blend with one of its partners (the longer of the two), and its own (its pure score): (N, horizon + 1) booleans."""
    d = np.maximum(len_ne[:, None], len_en[None, :])
    need = np.zeros((len(len_ne) + len(len_en), horizon + 1), dtype=bool)
    need[np.arange(need.shape[0]), np.r_[len_ne, len_en]] = True
    need[np.arange(len(len_ne))[:, None], d] = True
    need[len(len_ne) + np.arange(len(len_en))[None, :], d] = True
    return need


def _first_layer_rows(encoder: Encoder, velocities: np.ndarray, need: np.ndarray,
                      pool: ThreadPoolExecutor) -> tuple[np.ndarray, np.ndarray]:
    """First-layer rows of every needed (signal, duration): rows (R, hidden) and pos (N, horizon + 1), the row of
    signal s over d samples at pos[s, d] (−1 where not needed). One resampling matrix and two products per duration,
    the durations shared out over the pool's threads (NumPy releases the GIL in them)."""
    durations, signals_ = np.nonzero(need.T)  # ordered by duration, so each duration's rows are contiguous
    pos = np.full(need.shape, -1, dtype=np.int64)
    pos[signals_, durations] = np.arange(len(signals_))
    z = np.empty((len(signals_), encoder.first_affine[0].shape[1]))
    bounds = np.flatnonzero(np.diff(durations)) + 1
    by_axis = np.ascontiguousarray(velocities.transpose(0, 2, 1))  # each axis's samples contiguous: one gather

    def rows_over(a: int, b: int) -> None:
        d = int(durations[a])
        encoder.first_layer(encoder.features_by_axis(by_axis[signals_[a:b], :, :d]), out=z[a:b])

    # One task per duration: no two threads build the same resampling matrix into signals' cache.
    for _ in pool.map(rows_over, np.r_[0, bounds], np.r_[bounds, len(signals_)]):
        pass
    return z, pos


def _logit_error_bound(encoder: Encoder, velocities: np.ndarray, durations: np.ndarray, n_grid: int) -> float:
    """An upper bound on how far a logit of the kernel and the literal algorithm's logit of the same blend can differ.

    Both compute the same exact value (resampling and the first layer are linear) in different orders; each result
    is within γ_K·S of it (Higham's bound for sums and dot products, γ_K = K·u / (1 − K·u), u = 2⁻⁵³), where K counts
    the operations in a chain (resampling over d samples, the first layer, the head, the grid's prefix sum) and S
    bounds the sum of the magnitudes involved: |resampled value| ≤ Λ·V (Λ the largest absolute row sum of a
    resampling matrix, V the largest |velocity|), then through |W1|, |b1| and |w2|. The factor 8 covers the kernel's
    extra roundings (differences of rows, the histogram's added and removed terms, a unit put on the wrong side of
    its breakpoint at a grid value where its pre-activation is a rounding error) with room to spare.
    """
    n_points = encoder.config.n_points
    if len(durations) == 0:
        return 0.0
    lam = max(np.abs(signals.resampling_matrix(int(d), n_points, "cubic")).sum(axis=1).max(initial=0.0)
              for d in durations)
    v_max = float(np.abs(velocities).max(initial=0.0))
    w1, b1 = encoder.first_affine
    w2, b2 = encoder.head
    s = float(np.abs(w2) @ (lam * v_max * np.abs(w1).sum(axis=0) + np.abs(b1)) + abs(b2))
    k = int(durations.max()) + w1.shape[0] + w1.shape[1] + n_grid + 8
    u = 2.0**-53
    return 8.0 * k * u / (1.0 - k * u) * s


def _blends_that_shorten(ne: np.ndarray, en: np.ndarray, len_ne: np.ndarray, len_en: np.ndarray,
                         c: np.ndarray) -> np.ndarray:
    """Pairs (N_ne, N_e) whose blend at some inner c is zero at the longer signal's last sample, so that its
    duration (the literal algorithm's resampling span) is shorter than the pair's: never for real movements, checked.

    Only two kinds of pair can: signals of equal length (their last samples could cancel), and a longer signal whose
    last sample is so small that c times it underflows; those are blended exactly as :func:`blend` does.
    """
    tiny = 1e-290  # far above the sizes that underflow when scaled by a c of the grid
    small_ne = np.abs(_last_samples(ne, len_ne)).max(-1) < tiny
    small_en = np.abs(_last_samples(en, len_en)).max(-1) < tiny
    suspect = ((len_ne[:, None] == len_en[None, :]) | (small_ne[:, None] & (len_ne[:, None] >= len_en[None, :]))
               | (small_en[None, :] & (len_en[None, :] >= len_ne[:, None])))
    out = np.zeros(suspect.shape, dtype=bool)
    i, j = np.nonzero(suspect)
    if len(i):
        t = np.maximum(len_ne[i], len_en[j]) - 1
        ends = blend(ne[i, t][:, None], en[j, t][:, None], c[None, :])  # (pairs, |c|, 3)
        out[i, j] = np.any(np.all(ends == 0.0, axis=-1), axis=-1)
    return out


def _last_samples(v: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """Each signal's last sample of its own length (N, 3); zeros for an empty signal."""
    return np.where((lengths > 0)[:, None], v[np.arange(len(v)), np.maximum(lengths - 1, 0)], 0.0)


def literal_table(encoder: Encoder, not_encoding: np.ndarray, encoding: np.ndarray, *, e_des: int = 1,
                  grid: np.ndarray = C_GRID, threshold: float = 0.9) -> np.ndarray:
    """Algorithm 1 run literally, the baseline for tests and benchmarks: pair by pair, c from 1 down, one call per
    step."""
    out = np.empty((len(not_encoding), len(encoding)), dtype=np.uint8)
    for i, v_ne in enumerate(not_encoding):
        for j, v_r in enumerate(encoding):
            out[i, j] = _literal_pair(encoder, v_ne, v_r, e_des=e_des, grid=grid, threshold=threshold)[0]
    return out


def _literal_pair(encoder: Encoder, v_ne: np.ndarray, v_r: np.ndarray, *, e_des: int, grid: np.ndarray,
                  threshold: float) -> tuple[int, bool]:
    """Algorithm 1 for one pair, literally: the chosen grid index, and whether no c reached the threshold."""
    s_ref = float(score(encoder.predict(v_r[None])[0], e_des))
    for k in range(len(grid) - 1, -1, -1):
        if float(score(encoder.predict(blend(v_ne, v_r, grid[k])[None])[0], e_des)) >= threshold:
            return k, False
    for k in range(len(grid) - 1, -1, -1):
        if float(score(encoder.predict(blend(v_ne, v_r, grid[k])[None])[0], e_des)) >= threshold * s_ref:
            return k, True
    return 0, True


def w_hat(table: WTable, not_encoding: np.ndarray, encoding: np.ndarray, v_h: np.ndarray) -> tuple[float, int, int]:
    """Eq. (11): c = w̃(proj_{D_¬e}(v_h), v_r) with v_r = proj_{D_e}(v_h); returns c and both indices."""
    i, _ = signals.proj(v_h, not_encoding)
    j, _ = signals.proj(v_h, encoding)
    return float(table.c(i, j)), i, j
