"""Benchmarks of the w̃ table (Algorithm 1): vectorised against the literal algorithm, and the whole study's tables."""

from __future__ import annotations

import statistics

import numpy as np

from kinencode.bench.records import Record, median_time, record, time_once
from kinencode.model import blending, decision
from kinencode.model.bundle import Bundle
from kinencode.trials import TrialSet

__all__ = ["run"]


def batched_table(encoder, not_encoding: np.ndarray, encoding: np.ndarray, *, e_des: int = 1,
                  grid: np.ndarray = blending.C_GRID, threshold: float = 0.9) -> np.ndarray:
    """The plain fast way a skeptic would write Algorithm 1: one classifier call per pair, over every value of c."""
    out = np.empty((len(not_encoding), len(encoding)), dtype=np.uint8)
    for i, v_ne in enumerate(not_encoding):
        for j, v_r in enumerate(encoding):
            scores = decision.score(np.asarray(encoder.predict(blending.blend(v_ne[None], v_r[None], grid))), e_des)
            out[i, j] = blending.choose(scores, scores[0], threshold)  # grid[0] = 0: the reference itself
    return out


def bench_table(bundle: Bundle, *, repeats: int = 3, n_rows: int = 24, n_cols: int = 24,
                n_full_samples: int = 100) -> list[Record]:
    """The w̃ table vectorised against Algorithm 1 run literally and batched per pair on the same pairs (interleaved,
    medians), and both tables of the whole study; every small table is checked equal to the literal one in the same
    run, the full ones on ``n_full_samples`` random pairs each and against the tables stored in the bundle."""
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
    full = {e: blending.w_table(enc, *bundle.sets(e), e_des=e, progress=False) for e in (1, 0)}
    pairs = len(rows) * len(cols)
    n_full = sum(t.index.size for t in full.values())
    sampled = _sampled_identical(enc, bundle, full, n_full_samples)
    return [
        record("table.literal", t["literal"], "s", pairs=pairs),
        record("table.batched", t["batched"], "s", baseline="table.literal", ratio=t["literal"] / t["batched"],
               pairs=pairs, identical_to_literal=batched_identical, what="one classifier call per pair, all of C"),
        record("table.vectorised", t["vectorised"], "s", baseline=f"table.{fastest_baseline}",
               ratio=t[fastest_baseline] / t["vectorised"], pairs=pairs, identical_to_literal=fast_identical,
               ratio_to_literal=t["literal"] / t["vectorised"], ratio_to_batched=t["batched"] / t["vectorised"]),
        record("table.full_study", t_full, "s", pairs=int(n_full), tables="e_des = 1 and 0", target_s=0.1,
               sampled_pairs=n_full_samples * 2, identical_to_literal=sampled,
               identical_to_bundle=all(np.array_equal(full[e].index, bundle.tables[e].index) for e in full),
               rechecked_literally=sum(t.rechecked for t in full.values()), threads=blending._n_cores()),
    ]


def _sampled_identical(enc, bundle: Bundle, tables: dict[int, blending.WTable], n: int) -> bool:
    """Whether ``n`` random pairs of each full table equal Algorithm 1 run literally on them (the whole study
    literally would take a minute; tests/test_blending.py checks every pair against a dense float64 evaluation)."""
    rng = np.random.default_rng(0)
    for e, table in tables.items():
        ne, en = bundle.sets(e)
        for k in rng.choice(table.index.size, min(n, table.index.size), replace=False):
            i, j = np.unravel_index(k, table.index.shape)
            if table.index[i, j] != blending.literal_table(enc, ne[i:i + 1], en[j:j + 1], e_des=e)[0, 0]:
                return False
    return True


def run(bundle: Bundle, study: TrialSet, repeats: int, quick: bool) -> list[Record]:
    """The ``table`` group."""
    return bench_table(bundle, repeats=repeats, n_rows=12 if quick else 24, n_cols=12 if quick else 24,
                       n_full_samples=20 if quick else 100)
