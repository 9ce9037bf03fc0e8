"""What a live session exposes to readers on other threads: counters, and the latest reaches' samples."""

from __future__ import annotations

import collections
import dataclasses
import threading
from collections.abc import Callable
from typing import Any

import numpy as np

from kinencode.live.sample import LiveSample

__all__ = ["LiveMonitor", "LiveStats"]


@dataclasses.dataclass
class LiveStats:
    """Counters of a live session (read them any time; ints only, so reads are atomic); :meth:`wait_for` waits on
    them."""

    samples_in: int = 0
    samples_out: int = 0
    malformed: int = 0
    gaps: int = 0
    filled: int = 0
    gap_restarts: int = 0
    reaches: int = 0
    cancelled: int = 0
    tails_cut: int = 0
    stalls: int = 0
    out_dropped: int = 0
    ik_dropped: int = 0
    ik_unreachable: int = 0
    connections: int = 0
    errors: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(self, "_changed", threading.Condition())
        object.__setattr__(self, "_waiting", 0)

    def __setattr__(self, name: str, value: Any) -> None:
        object.__setattr__(self, name, value)
        # A counter change wakes the readers in wait_for; with none waiting it costs one attribute read.
        if self.__dict__.get("_waiting"):
            with self._changed:
                self._changed.notify_all()

    def wait_for(self, predicate: Callable[[], bool], timeout: float | None = None) -> bool:
        """Block until ``predicate()`` holds, re-checked at every counter change (or ``timeout`` [s]); its value."""
        with self._changed:
            object.__setattr__(self, "_waiting", self._waiting + 1)
            try:
                return self._changed.wait_for(predicate, timeout)
            finally:
                object.__setattr__(self, "_waiting", self._waiting - 1)

    def as_dict(self) -> dict[str, int]:
        """The counters as a plain dict."""
        return dataclasses.asdict(self)


class LiveMonitor:
    """Thread-safe view of a live session for a GUI: the latest reach's samples and the counters.

    The engine calls :meth:`add`; a reader calls :meth:`snapshot` from any thread. Memory is bounded by
    ``max_samples`` per kept reach.
    """

    def __init__(self, max_samples: int = 2000) -> None:
        self._lock = threading.Lock()
        self._max = max_samples
        self._current: collections.deque = collections.deque(maxlen=max_samples)
        self._last: list = []
        self._reach = -1
        self.version = 0
        self.stats: LiveStats | None = None
        self.latest: LiveSample | None = None

    def add(self, sample: LiveSample, human_position: np.ndarray) -> None:
        """Record one output sample with the human position [m] it answers."""
        with self._lock:
            if sample.reach >= 0 and sample.reach != self._reach:
                if self._current:
                    self._last = list(self._current)
                self._current.clear()
                self._reach = sample.reach
            if sample.reach >= 0:
                self._current.append((sample, human_position))
            self.latest = sample
            self.version += 1

    def cancel_current(self) -> None:
        """The running candidate was a twitch, not a reach (the engine cancelled it): show the last reach again."""
        with self._lock:
            self._current = collections.deque(self._last, maxlen=self._max)
            self.version += 1

    def snapshot(self, which: str = "current") -> dict[str, Any]:
        """Arrays of the latest ("current") or the last finished ("last") reach: t, human/altered position, c, eps,
        flags."""
        with self._lock:
            rows = list(self._current) if which == "current" else list(self._last)
            version = self.version
        if not rows:
            z = np.zeros((0, 3))
            return {"reach": -1, "t": np.zeros(0), "human_position": z, "position": z, "velocity": z, "c": np.zeros(0),
                    "eps": np.zeros(0), "flags": np.zeros(0, int), "version": version}
        s = [r[0] for r in rows]
        return {"reach": s[-1].reach, "t": np.array([x.t for x in s]), "human_position": np.array([r[1] for r in rows]),
                "position": np.array([x.position for x in s]), "velocity": np.array([x.velocity for x in s]),
                "c": np.array([x.c for x in s]), "eps": np.array([x.eps for x in s]),
                "flags": np.array([x.flags for x in s]), "version": version}
