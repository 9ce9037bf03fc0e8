"""Blending (Sec. III): eq. (7), problem (8) and the restricted solution function w̃ (Algorithm 1), ŵ (eq. (11)).

``v_a = c·v_h + (1−c)·v_r`` (7). Problem (8) asks for the largest c of the grid C for which the classifier says
e_des. The reference implementation's rule, used here: the largest c with score ≥ ``threshold`` (0.9), and if no c
reaches it, the largest c whose score is at least ``threshold`` times the pure reference's own score. The score is
ε̂ for e_des = 1 and 1 − ε̂ for e_des = 0 (removing the information mirrors adding it).

The w̃ table holds that c for every pair (v_ne ∈ D_¬e, v_r ∈ D_e), as an index into C. It is computed vectorised:
resampling and the classifier's first layer are affine, so wherever the blend's duration does not depend on c (the
longer of the two movements, for every 0 < c < 1) the first layer's output is ``c·z(v_h) + (1−c)·z(v_r)``; a pair
costs two cached first-layer rows, and the head over all of C follows from each hidden unit's breakpoint in c
(:func:`_head_on_grid`), batched over pairs. The ends of the grid (c = 0 and c = 1, where the duration is the
reference's or the human's own) are the pure signals' scores.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

import numpy as np
from tqdm.auto import tqdm

from kinencode import signals
from kinencode.encoder import sigmoid
from kinencode.errors import InputError

if TYPE_CHECKING:
    from kinencode.encoder import Encoder

__all__ = [
    "C_GRID",
    "WTable",
    "best_c",
    "blend",
    "blend_positions",
    "literal_table",
    "score",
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


def score(eps: np.ndarray, e_des: int) -> np.ndarray:
    """How strongly a classifier output says e_des: ε̂ for e_des = 1, 1 − ε̂ for e_des = 0."""
    return eps if e_des == 1 else 1.0 - eps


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


@dataclasses.dataclass(frozen=True)
class WTable:
    """w̃(e_des, ·, ·) on a training set: ``index[i, j]`` is the grid index of c for (D_¬e[i], D_e[j])."""

    e_des: int
    index: np.ndarray
    grid: np.ndarray
    not_encoding_ids: tuple[str, ...]
    encoding_ids: tuple[str, ...]
    fallback: np.ndarray

    def c(self, i: int | np.ndarray, j: int | np.ndarray) -> np.ndarray:
        """The c of pair(s) (D_¬e[i], D_e[j])."""
        return self.grid[self.index[i, j]]

    @property
    def fallback_rate(self) -> float:
        """Fraction of pairs where no c reached the threshold and the relative rule decided."""
        return float(self.fallback.mean())


def w_table(encoder: Encoder, not_encoding: np.ndarray, encoding: np.ndarray, *, e_des: int = 1,
            grid: np.ndarray = C_GRID, threshold: float = 0.9, batch_pairs: int = 512, progress: bool = True,
            not_encoding_ids: tuple[str, ...] = (), encoding_ids: tuple[str, ...] = ()) -> WTable:
    """Algorithm 1 for every pair at once: velocities (N_ne, H, 3) and (N_e, H, 3) [m/s] on one horizon.

    ``batch_pairs`` pairs are evaluated at once (their (pairs, hidden) breakpoint arrays stay in cache); only each
    pair's chosen index and fallback flag are kept, so memory grows with N_ne · N_e, not with |C|.
    """
    ne = np.asarray(not_encoding, np.float64)
    en = np.asarray(encoding, np.float64)
    if ne.shape[1:] != en.shape[1:]:
        raise InputError(f"both sets must share a horizon, got {ne.shape} and {en.shape}")
    len_ne, len_en = signals.signal_length(ne), signals.signal_length(en)
    all_v = np.concatenate([ne, en])
    all_len = np.concatenate([len_ne, len_en])

    # First-layer rows of every signal resampled over every duration a blend can take (the longer of the pair).
    durations = np.unique(np.maximum(len_ne[:, None], len_en[None, :]))
    z = np.stack([encoder.first_layer(encoder.features(all_v, np.full(len(all_v), d))) for d in durations])
    eps_pure = encoder.predict(all_v, all_len)
    s_pure = score(eps_pure, e_des)
    s_h, s_r = s_pure[: len(ne)], s_pure[len(ne):]

    ii, jj = np.meshgrid(np.arange(len(ne)), np.arange(len(en)), indexing="ij")
    ii, jj = ii.ravel(), jj.ravel()
    n_pairs = len(ii)
    # Only the chosen index and the fallback flag are kept per pair: memory grows with the pairs, not with |C|.
    index = np.empty(n_pairs, dtype=np.uint8)
    fallback = np.empty(n_pairs, dtype=bool)
    inner = (grid > 0.0) & (grid < 1.0)
    c_in = grid[inner]
    w2, b2 = encoder.head
    with tqdm(total=n_pairs, desc=f"w̃ table (e_des={e_des})", unit="pair", disable=not progress) as bar:
        for start in range(0, n_pairs, batch_pairs):
            i, j = ii[start:start + batch_pairs], jj[start:start + batch_pairs]
            d = np.searchsorted(durations, np.maximum(len_ne[i], len_en[j]))
            zr = z[d, len(ne) + j]
            scores = np.empty((len(i), len(grid)))
            scores[:, inner] = score(sigmoid(_head_on_grid(zr, z[d, i] - zr, c_in, w2, b2)), e_des)
            # The ends of the grid are the pure signals, over their own durations.
            scores[:, grid == 0.0] = s_r[j][:, None]
            scores[:, grid == 1.0] = s_h[i][:, None]
            index[start:start + len(i)] = choose(scores, s_r[j], threshold)
            fallback[start:start + len(i)] = ~(scores >= threshold).any(axis=-1)
            bar.update(len(i))
    return WTable(e_des, index.reshape(len(ne), len(en)), np.asarray(grid), tuple(not_encoding_ids),
                  tuple(encoding_ids), fallback.reshape(len(ne), len(en)))


def _head_on_grid(z_r: np.ndarray, delta: np.ndarray, c: np.ndarray, w: np.ndarray, b: float) -> np.ndarray:
    """Logits ``b + w·relu(z_r + c_g·delta)`` (P, G) for every pair and every grid value c_g (ascending).

    A hidden unit's pre-activation is linear in c, so it is active on one side of its breakpoint
    ``−z_r/delta``: above it when delta > 0, at or below it when delta < 0. Each unit's weight goes into one bin of
    a per-pair histogram (the number of grid values at or below its breakpoint, one histogram per side), and
    cumulative sums over the bins give every grid value's active sum: O(P·H + P·G) instead of the (P, G, H) blend.
    """
    n_pairs, hidden = z_r.shape
    n_c = len(c)
    pos, neg = delta > 0, delta < 0
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(pos | neg, -z_r / np.where(pos | neg, delta, 1.0), 0.0)
    m = _count_at_or_below(c, t)
    # A unit with delta = 0 is active everywhere (z_r > 0) or nowhere: as "above" with no grid value below or all.
    m = np.where(pos | neg, m, np.where(z_r > 0, 0, n_c))
    bins = (np.arange(n_pairs) * (2 * (n_c + 1)))[:, None] + m + neg * (n_c + 1)
    size = n_pairs * 2 * (n_c + 1)

    def active_sums(weights: np.ndarray) -> np.ndarray:
        hist = np.bincount(bins.ravel(), weights.ravel(), size).reshape(n_pairs, 2, n_c + 1)
        up, down = np.cumsum(hist[:, 0, :n_c], axis=1), np.cumsum(hist[:, 1], axis=1)
        return up + (down[:, -1:] - down[:, :n_c])  # above: breakpoint bin ≤ g; at or below: bin > g

    return b + active_sums(w * z_r) + c * active_sums(w * delta)


def _count_at_or_below(c: np.ndarray, t: np.ndarray) -> np.ndarray:
    """How many grid values are ≤ t, for every t; arithmetic on a uniform grid, a binary search otherwise.

    At a grid value exactly on a breakpoint the unit's pre-activation is 0, so either count gives the same logit.
    """
    n_c = len(c)
    step = (c[-1] - c[0]) / (n_c - 1) if n_c > 1 else 0.0
    if n_c > 1 and np.allclose(np.diff(c), step, rtol=1e-12, atol=0.0):
        k = np.floor((np.clip(t, c[0] - step, c[-1] + step) - c[0]) / step) + 1
        return np.clip(k, 0, n_c).astype(np.int64)
    return np.searchsorted(c, t.ravel(), side="right").reshape(t.shape)


def literal_table(encoder: Encoder, not_encoding: np.ndarray, encoding: np.ndarray, *, e_des: int = 1,
                  grid: np.ndarray = C_GRID, threshold: float = 0.9) -> np.ndarray:
    """Algorithm 1 run literally, the baseline for tests and benchmarks: pair by pair, c from 1 down, one call per step."""
    out = np.empty((len(not_encoding), len(encoding)), dtype=np.uint8)
    for i, v_ne in enumerate(not_encoding):
        for j, v_r in enumerate(encoding):
            s_ref = float(score(encoder.predict(v_r[None])[0], e_des))
            chosen = None
            for k in range(len(grid) - 1, -1, -1):
                if float(score(encoder.predict(blend(v_ne, v_r, grid[k])[None])[0], e_des)) >= threshold:
                    chosen = k
                    break
            if chosen is None:
                for k in range(len(grid) - 1, -1, -1):
                    if float(score(encoder.predict(blend(v_ne, v_r, grid[k])[None])[0], e_des)) >= threshold * s_ref:
                        chosen = k
                        break
            out[i, j] = chosen
    return out


def w_hat(table: WTable, not_encoding: np.ndarray, encoding: np.ndarray, v_h: np.ndarray) -> tuple[float, int, int]:
    """Eq. (11): c = w̃(proj_{D_¬e}(v_h), v_r) with v_r = proj_{D_e}(v_h); returns c and both indices."""
    i, _ = signals.proj(v_h, not_encoding)
    j, _ = signals.proj(v_h, encoding)
    return float(table.c(i, j)), i, j
