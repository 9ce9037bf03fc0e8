"""Signal maths of the paper, vectorised over sets of trials.

Conventions (docs/design.md): a signal is a (T, 3) float64 array, a set of signals an (N, T, 3) array,
velocities in m/s, positions in m, the sampling time ``dt`` in s.

Eq. (1) is ``v(t) = (p(t+1) - p(t)) / dt``. A recording of T positions therefore defines T-1 velocities; the
last velocity sample is closed with zero, which is exactly the zero padding used to stack trials of different
lengths (the position is then held). Integration starts from ``p(1) = p_h(1)`` as in the paper.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal

import numpy as np
import scipy.interpolate

from kinencode._cache import LRUCache
from kinencode.errors import InputError

__all__ = [
    "AssumptionError",
    "differentiate",
    "dist",
    "expand",
    "pad",
    "pad_stack",
    "integrate",
    "proj",
    "resample",
    "restrict",
    "signal_length",
    "terminal_instant",
]


class AssumptionError(InputError):
    """Raised when Assumption 1 (no two signals share a restriction) does not hold."""


def pad(signal: np.ndarray, horizon: int) -> np.ndarray:
    """A signal (T, ...) zero-padded or cut to ``horizon`` samples along its first axis."""
    signal = np.asarray(signal, np.float64)
    out = np.zeros((horizon,) + signal.shape[1:])
    n = min(horizon, len(signal))
    out[:n] = signal[:n]
    return out


def pad_stack(signals_: Sequence[np.ndarray], horizon: int) -> np.ndarray:
    """Signals of different lengths, each (T_i, 3), as one zero-padded (N, horizon, 3) array."""
    out = np.zeros((len(signals_), horizon, 3))
    for i, v in enumerate(signals_):
        n = min(horizon, len(v))
        out[i, :n] = v[:n]
    return out


def integrate(velocity: np.ndarray, p0: np.ndarray, dt: float) -> np.ndarray:
    """Positions [m] from velocities [m/s] by eq. (1), ``p[0] = p0``; works on (T, 3) or (N, T, 3)."""
    v = np.asarray(velocity, dtype=np.float64)
    p0 = np.asarray(p0, dtype=np.float64)
    if v.shape[-2] == 0:
        return v.copy()
    steps = np.cumsum(v[..., :-1, :], axis=-2) * dt
    out = np.empty_like(v)
    out[..., 0, :] = p0
    out[..., 1:, :] = p0[..., None, :] + steps
    return out


def differentiate(position: np.ndarray, dt: float) -> np.ndarray:
    """Velocities [m/s] from positions [m] by eq. (1); the last sample, which has no successor, is zero."""
    p = np.asarray(position, dtype=np.float64)
    out = np.zeros_like(p)
    out[..., :-1, :] = np.diff(p, axis=-2) / dt
    return out


def signal_length(velocity: np.ndarray) -> np.ndarray | int:
    """Number of samples up to the last non-zero one (the unpadded length); (T, 3) -> int, (N, T, 3) -> (N,)."""
    v = np.asarray(velocity)
    nonzero = np.any(v != 0.0, axis=-1)
    t = nonzero.shape[-1]
    # Index of the last True along time, +1; 0 for an all-zero signal.
    last = t - np.argmax(nonzero[..., ::-1], axis=-1)
    length = np.where(nonzero.any(axis=-1), last, 0)
    return int(length) if np.ndim(length) == 0 else length


def terminal_instant(velocity: np.ndarray, delta_vel: float) -> np.ndarray | int:
    """First sample index after which ``||v|| <= delta_vel`` [m/s] for good; (T, 3) -> int, (N, T, 3) -> (N,)."""
    speed = np.linalg.norm(np.asarray(velocity, dtype=np.float64), axis=-1)
    fast = speed > delta_vel
    t = fast.shape[-1]
    last_fast = t - 1 - np.argmax(fast[..., ::-1], axis=-1)
    term = np.where(fast.any(axis=-1), last_fast + 1, 0)
    return int(term) if np.ndim(term) == 0 else term


def dist(a: np.ndarray, b: np.ndarray) -> np.ndarray | float:
    """L2 distance over the whole signal (all samples and axes); broadcasts over leading axes."""
    d = np.sqrt(np.sum((np.asarray(a, np.float64) - np.asarray(b, np.float64)) ** 2, axis=(-2, -1)))
    return float(d) if np.ndim(d) == 0 else d


def proj(x: np.ndarray, candidates: np.ndarray) -> tuple[int, np.ndarray]:
    """Eq. (3): index of the candidate (N, T, 3) nearest to x (T, 3) in ``dist``, and all N distances."""
    d = dist(candidates, np.asarray(x)[None])
    d = np.atleast_1d(d)
    return int(np.argmin(d)), d


def restrict(signal: np.ndarray, tau: int) -> np.ndarray:
    """The tau-restriction: the first ``tau`` samples of a signal or a set of signals."""
    if tau < 0:
        raise InputError(f"restriction length must be >= 0, got {tau}")
    return np.asarray(signal)[..., :tau, :]


def expand(restricted: np.ndarray, candidates: np.ndarray, *, ids: list[str] | None = None, atol: float = 0.0) -> int:
    """Index of the unique full signal in ``candidates`` (N, T, 3) whose restriction equals ``restricted``.

    The expansion of the online scheme is well posed only under Assumption 1; if two candidates share the
    restriction an :class:`AssumptionError` names them, and if none matches a ``ValueError`` says so.
    """
    tau = restricted.shape[-2]
    heads = restrict(candidates, tau)
    matches = np.flatnonzero(np.all(np.abs(heads - restricted[None]) <= atol, axis=(-2, -1)))
    names = ids if ids is not None else [str(i) for i in range(len(candidates))]
    if len(matches) == 0:
        raise InputError(f"no candidate signal has this {tau}-sample restriction")
    if len(matches) > 1:
        shared = ", ".join(names[i] for i in matches[:2])
        raise AssumptionError(f"Assumption 1 fails: signals {shared} share their first {tau} samples")
    return int(matches[0])


def check_assumption_1(candidates: np.ndarray, tau: int, *, ids: list[str] | None = None) -> None:
    """Raise :class:`AssumptionError` naming two signals of the set that share their tau-restriction."""
    heads = restrict(candidates, tau).reshape(len(candidates), -1)
    _, first, counts = np.unique(heads, axis=0, return_index=True, return_counts=True)
    if np.all(counts == 1):
        return
    names = ids if ids is not None else [str(i) for i in range(len(candidates))]
    dup_row = heads[first[np.argmax(counts > 1)]]
    pair = np.flatnonzero(np.all(heads == dup_row, axis=1))[:2]
    raise AssumptionError(f"Assumption 1 fails: signals {names[pair[0]]}, {names[pair[1]]} share their first {tau} "
                          "samples")


def resample(
    velocity: np.ndarray,
    n: int,
    *,
    lengths: np.ndarray | int | None = None,
    kind: Literal["cubic", "linear"] = "cubic",
) -> np.ndarray:
    """Resample each signal to ``n`` points per axis over its own duration (its first ``lengths`` samples).

    (T, 3) -> (n, 3), (N, T, 3) -> (N, n, 3). Cubic is the paper's choice (a not-a-knot spline); both kinds are
    linear in the signal, which :mod:`kinencode.model.blending` relies on. A signal already ``n`` samples long is
    returned unchanged.
    """
    v = np.asarray(velocity, dtype=np.float64)
    single = v.ndim == 2
    vs = v[None] if single else v
    if lengths is not None and np.ndim(lengths) == 0:
        # One duration for all (the blends of the w̃ table): one matrix, no grouping and no scattered copies.
        out = resampling_matrix(int(lengths), n, kind) @ vs[:, : int(lengths)]
        return out[0] if single else out
    lens = signal_length(vs) if lengths is None else np.broadcast_to(np.asarray(lengths), (len(vs),))
    out = np.empty((len(vs), n, vs.shape[-1]))
    # Signals of equal length share one interpolation matrix: group by length instead of looping per trial.
    for length in np.unique(lens):
        idx = np.flatnonzero(lens == length)
        out[idx] = resampling_matrix(int(length), n, kind) @ vs[idx, : int(length)]
    return out[0] if single else out


_MATRICES = LRUCache(maxsize=2048)
"""Resampling matrices by (length, n, kind). Bounded: the blends of a study's ranking ask for ~7 500 pairs, about
680 MB in all, where the 2 048 most recent keep its speed at about 340 MB (each worker process of ``train`` holds
its own)."""
_SPLINES = LRUCache(maxsize=256)
"""The identity basis's cubic spline by length (its banded solve is the costly part of a matrix; ~2 MB at 250
samples)."""


def resampling_matrix(length: int, n: int, kind: str = "cubic") -> np.ndarray:
    """The (n, length) matrix M with ``resample(v) = M @ v[:length]`` (interpolation is linear in the data), built
    once per (length, n, kind)."""
    return _MATRICES.get((length, n, kind), lambda: _resampling_matrix(length, n, kind))


def _resampling_matrix(length: int, n: int, kind: str) -> np.ndarray:
    if length < 2:
        # An all-zero (length 0) signal resamples to zeros; a single sample is held.
        m = np.ones((n, length))
    elif length == n:
        m = np.eye(n)
    else:
        grid = np.arange(length, dtype=np.float64)
        query = np.linspace(0.0, length - 1.0, n)
        if kind == "cubic" and length >= 4:
            # The spline of the identity basis, built once per length (its banded solve is the costly part) and
            # evaluated at each n's points.
            m = _SPLINES.get(length, lambda: scipy.interpolate.CubicSpline(grid, np.eye(length), axis=0))(query)
        else:
            basis = np.eye(length)
            m = np.stack([np.interp(query, grid, basis[:, j]) for j in range(length)], axis=1)
    return m
