"""The one cache of kinencode and its app: a thread-safe least-recently-used map, by key or by object identity."""

from __future__ import annotations

import collections
import threading
from collections.abc import Callable, Hashable
from typing import Any

__all__ = ["LRUCache"]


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
