"""The streaming alterer (Sec. III-C): push one human velocity sample, get one altered sample.

c(t) is piecewise constant. Before ``T0`` the output is the human signal (c = 1). At ``T0`` the reference v_r is
chosen once, as the encoding trial nearest (eq. (3)) to the first T0 samples. At every ``T_i = T0 + i·ΔT`` the
partial human signal (the first T_i samples) is projected onto D_¬e restricted to T_i samples, expanded to the
full training signal η_i, and c_i = w̃(e_des, η_i, v_r) is read from the table.

* Causal: c_i is computed from samples ``[0, T_i)`` and applies from sample ``T_i`` on; output t never depends on
  an input after t. O(N) work per sample.
* ``match="human"`` (default) projects the person's samples, ``match="altered"`` the altered buffer.
* ``finish()`` emits ``(1 − c)·v_r`` until H = max(len v_r, len v_h).
* Corrector (Sec. IV, eq. (16)): an optional policy choosing α ∈ {0,1}³ every ΔT samples from T0 on; the output
  then adds ``k_u·α⊙(p_h − p_a)``.

Where and why this follows the reference implementation rather than the paper: docs/rationale.md, "online.py".
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Hashable
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from kinencode import signals
from kinencode._cache import LRUCache
from kinencode.errors import InputError
from kinencode.model.blending import WTable, blend

if TYPE_CHECKING:
    from kinencode.model.encoder import Encoder

__all__ = ["Corrector", "OnlineAlterer", "OnlineConfig", "correction", "eps_so_far", "per_array", "squared_distances",
           "time_major"]


class Corrector(Protocol):
    """A terminal-condition corrector: chooses α ∈ {0,1}³ from the stream's state (Sec. IV)."""

    def act(self, t: int, p_h: np.ndarray, p_a: np.ndarray, v_h: np.ndarray, v_a: np.ndarray) -> np.ndarray:
        """α for samples t … t+ΔT−1, from positions p(t) [m] relative to the start and the last velocities v(t−1)
        [m/s]."""
        ...


@dataclasses.dataclass(frozen=True)
class OnlineConfig:
    """Settings of the streaming alterer."""

    t0: int = 10
    """T0 [samples]: output copies the human before it; the reference is chosen at it."""
    delta_t: int = 10
    """ΔT [samples]: c is re-read from the table every ΔT samples."""
    match: str = "human"
    """Which signal is projected onto D_¬e: "human" (the paper) or "altered" (the reference implementation)."""
    k_u: float = 6.0
    """Corrector gain k_u [1/s] of eq. (16)."""


def correction(p_h: np.ndarray, p_a: np.ndarray, alpha: np.ndarray, k_u: float) -> np.ndarray:
    """Eq. (16)'s corrective velocity ``v_u = k_u·α⊙(p_h − p_a)`` [m/s], from positions [m] and gain k_u [1/s].

    Shapes broadcast: (3,) for one stream, (B, 3) for the corrector's batch of episodes.
    """
    return k_u * alpha * (p_h - p_a)


class OnlineAlterer:
    """Alters a velocity stream sample by sample (Sec. III-C); one instance per movement.

    Args:
        encoder: ε̂, used only for ``eps_so_far``.
        table: w̃ for the wanted e_des.
        not_encoding: D_¬e velocities (N_ne, H, 3) [m/s], the table's rows in order.
        encoding: D_e velocities (N_e, H, 3) [m/s], the table's columns in order.
        config: T0, ΔT, matching, k_u.
        corrector: optional policy of eq. (16).
        p_start: the person's start position [m] (for positions and the corrector).
        dt: sampling time [s].
        assumption_checked: skip the Assumption 1 check (the caller did it once for these D_¬e and T0).
    """

    def __init__(self, table: WTable, not_encoding: np.ndarray, encoding: np.ndarray, *, dt: float,
                 config: OnlineConfig = OnlineConfig(), corrector: Corrector | None = None,
                 p_start: np.ndarray | None = None, encoder: Encoder | None = None,
                 assumption_checked: bool = False) -> None:
        if config.t0 < 1 or config.delta_t < 1:
            raise InputError(f"T0 and ΔT must be at least one sample, got T0={config.t0}, ΔT={config.delta_t}")
        if config.match not in ("human", "altered"):
            raise InputError(f"match must be 'human' or 'altered', got {config.match!r}")
        self.table, self.config, self.corrector, self.encoder, self.dt = table, config, corrector, encoder, dt
        self._ne = np.asarray(not_encoding, np.float64)
        self._en = np.asarray(encoding, np.float64)
        self.horizon = self._ne.shape[1]
        if not assumption_checked:
            signals.check_assumption_1(self._ne, min(config.t0, self.horizon), ids=list(table.not_encoding_ids) or None)
        self._ne_by_t = time_major(self._ne)
        self._en_by_t = time_major(self._en)
        self._cum_ne = np.zeros(len(self._ne))
        self._cum_en = np.zeros(len(self._en))
        self.t = 0
        self.c = 1.0
        self.alpha = np.zeros(3)
        self.reference: int | None = None
        self.nearest: int | None = None
        p0 = np.zeros(3) if p_start is None else np.asarray(p_start, np.float64)
        self.p_start = p0
        self.p_h = p0.copy()
        self.p_a = p0.copy()
        self._v_h: list[np.ndarray] = []
        self._v_a: list[np.ndarray] = []
        self.c_history: list[float] = []
        self.alpha_history: list[np.ndarray] = []
        self.nearest_history: list[int] = []

    def _ref_sample(self, t: int) -> np.ndarray:
        if self.reference is None or t >= self.horizon:
            return np.zeros(3)
        return self._en[self.reference, t]

    def push(self, v_h: np.ndarray) -> np.ndarray:
        """Take the human velocity sample at t [m/s]; return the altered one [m/s] and advance t."""
        v_h = np.asarray(v_h, np.float64).reshape(3)
        t = self.t
        if t < self.config.t0:
            v_a = v_h.copy()
        else:
            v_a = blend(v_h, self._ref_sample(t), self.c)
            if self.corrector is not None:
                v_a = v_a + correction(self.p_h, self.p_a, self.alpha, self.config.k_u)
        return self._advance(t, v_h, v_a, self.c if t >= self.config.t0 else 1.0, self.alpha.copy())

    def _advance(self, t: int, v_h: np.ndarray, v_a: np.ndarray, c: float, alpha: np.ndarray) -> np.ndarray:
        """After output sample t: its record, the incremental dist² (eq. (3) on [0, t]), positions, the decision."""
        self.c_history.append(c)
        self.alpha_history.append(alpha)
        self._v_h.append(v_h)
        self._v_a.append(v_a)
        if t < self.horizon:
            matched = v_h if self.config.match == "human" else v_a
            self._cum_ne += squared_distances(self._ne_by_t[t], matched)
            if t < self.config.t0:
                self._cum_en += squared_distances(self._en_by_t[t], v_h)
        self.nearest = int(self._cum_ne.argmin())
        self.nearest_history.append(self.nearest)
        self.p_h = self.p_h + self.dt * v_h
        self.p_a = self.p_a + self.dt * v_a
        self.t = t + 1
        self._decide(v_h, v_a)
        return v_a

    def _decide(self, v_h: np.ndarray, v_a: np.ndarray) -> None:
        """After sample t-1 arrived: at t = T_i choose c_i (and α) for samples T_i, T_i+1, ... ."""
        t = self.t
        t0, dT = self.config.t0, self.config.delta_t
        if t == t0:
            self.reference = int(np.argmin(self._cum_en))
        if t >= t0 and (t - t0) % dT == 0:
            self.c = float(self.table.c(self.nearest, self.reference))
            if self.corrector is not None:
                self.alpha = np.asarray(
                    self.corrector.act(t, self.p_h - self.p_start, self.p_a - self.p_start, v_h, v_a), np.float64)

    def finish(self, human_length: int | None = None) -> np.ndarray:
        """Emit the rest of the altered movement after the person stopped: up to H = max(len v_r, len v_h)."""
        ref_len = int(signals.signal_length(self._en[self.reference])) if self.reference is not None else 0
        end = max(ref_len, human_length or self.t, self.t)
        tail = [self.push(np.zeros(3)) for _ in range(self.t, end)]
        return np.array(tail).reshape(-1, 3)

    @property
    def velocity(self) -> np.ndarray:
        """The altered velocities so far (t, 3) [m/s]."""
        return np.array(self._v_a).reshape(-1, 3)

    def eps_so_far(self) -> float:
        """ε̂ of the altered signal so far."""
        if self.encoder is None:
            raise InputError("this alterer was built without an encoder")
        return float(self.encoder.predict(self.velocity[None])[0])


_ONES3 = np.ones(3)
_PER_ARRAY = LRUCache(32)


def per_array(velocities: np.ndarray, compute: Callable[[], Any], *key: Hashable) -> Any:
    """``compute()``, a figure of a training-set array, computed once per array (by identity) and ``key`` and shared
    by every alterer of a bundle: one reach's alterer is built per movement, and none may redo a pass over the whole
    set. The 32 most recently used entries are kept."""
    return _PER_ARRAY.get_for(velocities, compute, *key)


def time_major(velocities: np.ndarray) -> np.ndarray:
    """A training set (N, H, 3) as a contiguous (H, N, 3) copy, made once per array: sample t of every signal is then
    one contiguous block, which the per-sample distance update reads."""
    return per_array(velocities, lambda: np.ascontiguousarray(np.swapaxes(velocities, 0, 1)), "time-major")


def squared_distances(samples: np.ndarray, v: np.ndarray) -> np.ndarray:
    """‖samples[i] − v‖² for every row of samples (N, 3) and a sample v (3,) -> (N,), or B samples v (B, 3) -> (B, N):
    the per-sample term of eq. (3)'s dist², in one temporary (the stream and the correctors' batched replay share it,
    so they add the same figures)."""
    d = samples - v[..., None, :]
    d *= d
    return d @ _ONES3


def eps_so_far(encoder: Encoder, velocity: np.ndarray) -> np.ndarray:
    """ε̂(t) of the signal so far, for every t: (T, 3) [m/s] -> (T,), one batched classifier call."""
    v = np.asarray(velocity, np.float64)
    n = len(v)
    prefixes = np.where(np.tril(np.ones((n, n), bool))[:, :, None], v[None], 0.0)
    return np.asarray(encoder.predict(prefixes, np.arange(1, n + 1)))
