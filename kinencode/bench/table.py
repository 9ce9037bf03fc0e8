"""Benchmarks of the w̃ table (Algorithm 1): vectorised against the literal algorithm, and the whole study's tables."""

from __future__ import annotations

import statistics

import numpy as np

from kinencode import blending
from kinencode.bench.records import Record, median_time, record, time_once
from kinencode.bundle import Bundle
from kinencode.trials import TrialSet

__all__ = ["run"]


def batched_table(encoder, not_encoding: np.ndarray, encoding: np.ndarray, *, e_des: int = 1,
                  grid: np.ndarray = blending.C_GRID, threshold: float = 0.9) -> np.ndarray:
    """The plain fast way a skeptic would write Algorithm 1: one classifier call per pair, over every value of c."""
    out = np.empty((len(not_encoding), len(encoding)), dtype=np.uint8)
    for i, v_ne in enumerate(not_encoding):
        for j, v_r in enumerate(encoding):
            scores = blending.score(np.asarray(encoder.predict(blending.blend(v_ne[None], v_r[None], grid))), e_des)
            out[i, j] = blending.choose(scores, scores[0], threshold)  # grid[0] = 0: the reference itself
    return out


def bench_table(bundle: Bundle, *, repeats: int = 3, n_rows: int = 24, n_cols: int = 24) -> list[Record]:
    """The w̃ table vectorised against Algorithm 1 run literally and batched per pair on the same pairs (interleaved,
    medians), and both tables of the whole study; every table is checked equal to the literal one in the same run."""
    ne, en = bundle.sets(1)
    rows, cols = ne[:n_rows], en[:n_cols]
    enc = bundle.encoder
    literal_out = blending.literal_table(enc, rows, cols)
    fast_identical = bool(np.array_equal(blending.w_table(enc, rows, cols, progress=False).index, literal_out))
    batched_identical = bool(np.array_equal(batched_table(enc, rows, cols), literal_out))
    times: dict[str, list[float]] = {"literal": [], "batched": [], "vectorised": []}
    for _ in range(repeats):  # interleaved so that all three see the same machine load
        times["literal"].append(time_once(lambda: blending.literal_table(enc, rows, cols)))
        times["batched"].append(time_once(lambda: batched_table(enc, rows, cols)))
        times["vectorised"].append(time_once(lambda: blending.w_table(enc, rows, cols, progress=False)))
    t = {k: statistics.median(v) for k, v in times.items()}
    fastest_baseline = min(("literal", "batched"), key=t.get)
    t_full = median_time(lambda: [blending.w_table(enc, *bundle.sets(e), e_des=e, progress=False) for e in (1, 0)],
                         max(3, repeats))
    pairs = len(rows) * len(cols)
    n_full = sum(np.prod(bundle.tables[e].index.shape) for e in (1, 0))
    return [
        record("table.literal", t["literal"], "s", pairs=pairs),
        record("table.batched", t["batched"], "s", baseline="table.literal", ratio=t["literal"] / t["batched"],
               pairs=pairs, identical_to_literal=batched_identical, what="one classifier call per pair, all of C"),
        record("table.vectorised", t["vectorised"], "s", baseline=f"table.{fastest_baseline}",
               ratio=t[fastest_baseline] / t["vectorised"], pairs=pairs, identical_to_literal=fast_identical,
               ratio_to_literal=t["literal"] / t["vectorised"], ratio_to_batched=t["batched"] / t["vectorised"]),
        record("table.full_study", t_full, "s", pairs=int(n_full), tables="e_des = 1 and 0", target_s=0.1),
    ]


def run(bundle: Bundle, study: TrialSet, repeats: int, quick: bool) -> list[Record]:
    """The ``table`` group."""
    return bench_table(bundle, repeats=repeats, n_rows=12 if quick else 24, n_cols=12 if quick else 24)
