"""kinencode's one cache: least recently used first out, by key or by object identity, shared by threads."""

from __future__ import annotations

import threading

import numpy as np

from kinencode import LRUCache
from kinencode.alter.online import per_array


def test_lru_cache_counts_hits_and_evicts_the_least_recently_used():
    cache = LRUCache(maxsize=2)
    calls = []
    for key in ("a", "b", "a", "c", "b"):
        cache.get(key, lambda k=key: calls.append(k) or k)
    assert calls == ["a", "b", "c", "b"]  # "b" was evicted by "c" after "a" was used again
    assert (cache.hits, cache.misses, len(cache)) == (1, 4, 2)


def test_an_unbounded_cache_keeps_every_entry():
    cache = LRUCache(maxsize=None)
    for k in range(500):
        cache.get(k, lambda k=k: k * k)
    assert len(cache) == 500 and cache.get(3, lambda: -1) == 9


def test_by_identity_equal_arrays_are_distinct_entries_and_the_same_array_hits():
    cache = LRUCache(maxsize=4)
    a, b = np.zeros(3), np.zeros(3)
    first = cache.get_for(a, lambda: object(), "k")
    assert cache.get_for(a, lambda: object(), "k") is first
    assert cache.get_for(b, lambda: object(), "k") is not first  # equal values, another array
    assert cache.get_for(a, lambda: object(), "other") is not first  # another key of the same array


def test_per_array_computes_once_per_training_set():
    v = np.random.default_rng(0).normal(size=(5, 7, 3))
    calls = []
    for _ in range(3):
        per_array(v, lambda: calls.append(1) or v.sum(), "test-sum")
    assert len(calls) == 1


def test_threads_share_one_cache_and_all_read_the_value():
    cache = LRUCache(maxsize=8)
    out, start = [], threading.Barrier(4)

    def read():
        start.wait()
        out.append(cache.get("key", lambda: 42))

    threads = [threading.Thread(target=read) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert out == [42] * 4 and len(cache) == 1
