"""Benchmarks of the w̃ table (Algorithm 1): vectorised against the literal algorithm, and the whole study's tables."""

from __future__ import annotations

import statistics

import numpy as np

from kinencode import blending
from kinencode.bench.records import Record, median_time, record, time_once
from kinencode.bundle import Bundle
from kinencode.trials import TrialSet

__all__ = ["run"]


def bench_table(bundle: Bundle, *, repeats: int = 3, n_rows: int = 24, n_cols: int = 24) -> list[Record]:
    """The w̃ table vectorised against Algorithm 1 run literally on the same pairs, and the whole study's tables."""
    ne, en = bundle.sets(1)
    rows, cols = ne[:n_rows], en[:n_cols]
    enc = bundle.encoder
    fast_out = blending.w_table(enc, rows, cols, progress=False).index
    literal_out = blending.literal_table(enc, rows, cols)
    identical = bool(np.array_equal(fast_out, literal_out))
    literal_times, fast_times = [], []
    for _ in range(repeats):  # interleaved so that both see the same machine load
        literal_times.append(time_once(lambda: blending.literal_table(enc, rows, cols)))
        fast_times.append(time_once(lambda: blending.w_table(enc, rows, cols, progress=False)))
    t_literal, t_fast = statistics.median(literal_times), statistics.median(fast_times)
    t_full = median_time(lambda: [blending.w_table(enc, *bundle.sets(e), e_des=e, progress=False) for e in (1, 0)],
                          max(1, repeats // 2))
    pairs = len(rows) * len(cols)
    n_full = sum(np.prod(bundle.tables[e].index.shape) for e in (1, 0))
    return [
        record("table.literal", t_literal, "s", pairs=pairs),
        record("table.vectorised", t_fast, "s", baseline="table.literal", ratio=t_literal / t_fast, pairs=pairs,
               identical_to_literal=identical),
        record("table.full_study", t_full, "s", pairs=int(n_full), tables="e_des = 1 and 0", target_s=5.0),
    ]




def run(bundle: Bundle, study: TrialSet, repeats: int) -> list[Record]:
    """The ``table`` group."""
    return bench_table(bundle, repeats=repeats)
