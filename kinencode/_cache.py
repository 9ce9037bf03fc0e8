"""The one cache of kinencode and its app (a thread-safe least-recently-used map, by key or by object identity), and
the keys of stored results that cannot go stale.

:func:`code_fingerprint` is a SHA-256 of every source file of the installed ``kinencode`` package that computes
results (read once per process), so a result stored by one version of the code is never served by another.
:func:`study_key` extends :meth:`kinencode.trials.TrialSet.fingerprint` (ids, labels, samples) with every trial's
metadata, since the phase and the condition define the contrasts.
"""

from __future__ import annotations

import collections
import functools
import hashlib
import json
import threading
from collections.abc import Callable, Hashable
from pathlib import Path
from typing import Any

__all__ = ["NOT_COMPUTING", "LRUCache", "code_fingerprint", "study_key"]


class LRUCache:
    """A least-recently-used map shared by threads; a missing value is computed outside the lock.

    Args:
        maxsize: entries kept (the least recently used goes first); None keeps every entry.
    """

    def __init__(self, maxsize: int | None = 128) -> None:
        self.maxsize = maxsize
        self._data: collections.OrderedDict[Hashable, Any] = collections.OrderedDict()
        self._lock = threading.Lock()
        self.hits = 0
        self.misses = 0

    def get(self, key: Hashable, compute: Callable[[], Any]) -> Any:
        """The cached value of ``key``, computing and storing it on a miss."""
        with self._lock:
            if key in self._data:
                self._data.move_to_end(key)
                self.hits += 1
                return self._data[key]
            self.misses += 1
        value = compute()
        with self._lock:
            self._data[key] = value
            self._data.move_to_end(key)
            while self.maxsize is not None and len(self._data) > self.maxsize:
                self._data.popitem(last=False)
        return value

    def get_for(self, obj: object, compute: Callable[[], Any], *key: Hashable) -> Any:
        """``compute()`` once per object (by identity) and ``key``: for values derived from an unhashable object
        such as an array. The entry keeps the object alive, so that no other object can take its id meanwhile."""
        return self.get((id(obj), *key), lambda: (obj, compute()))[1]

    def __len__(self) -> int:
        return len(self._data)


NOT_COMPUTING = ("cli", "bench")
"""Sub-packages that compute no stored result (the command line, the benchmarks): left out of the fingerprint."""


@functools.lru_cache(maxsize=1)
def code_fingerprint() -> str:
    """SHA-256 of the package's ``.py`` files outside :data:`NOT_COMPUTING` (paths and contents, sorted)."""
    root = Path(__file__).resolve().parent
    h = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        if path.relative_to(root).parts[0] in NOT_COMPUTING:
            continue
        h.update(path.relative_to(root).as_posix().encode() + b"\0")
        h.update(path.read_bytes() + b"\0")
    return h.hexdigest()


def study_key(study: Any) -> str:
    """SHA-256 of a :class:`~kinencode.trials.TrialSet`'s fingerprint and every trial's metadata (typed loosely:
    the trials module imports this one)."""
    h = hashlib.sha256(study.fingerprint().encode())
    for t in study:
        h.update(json.dumps(t.metadata, sort_keys=True, default=str).encode())
    return h.hexdigest()
