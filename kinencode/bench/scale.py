"""How training's table step scales with the study: both w̃ tables of synthetic studies of 500 to 5 000 trials.

Each size runs in a fresh process, so that its peak memory is its own (``VmHWM``, not ``ru_maxrss``, which Linux
carries over an exec from the parent): a synthetic study of that many trials
(:func:`kinencode.synth.generator.study_of_size`), the embedded bundle's ε̂, and both tables of Algorithm 1 over every
baseline trial against every CS+ trial (the table grows as N_¬e · N_e). One shard, an eighth of the rows, is also
timed: the rows of the table are independent, so that is what one worker of a sharded run would do.
"""

from __future__ import annotations

import multiprocessing
import time
from typing import Any

from kinencode.bench.records import Record, memory_mb, record
from kinencode.model.bundle import Bundle
from kinencode.trials import TrialSet

__all__ = ["SIZES", "measure", "run"]

SIZES = (500, 1000, 2000, 5000)
SHARDS = 8


def _one_size(n_trials: int, shard: bool, out: Any) -> None:
    import numpy as np

    from kinencode.defaults import load_bundle
    from kinencode.model import blending
    from kinencode.synth.generator import study_of_size

    bundle = load_bundle(None)
    study = study_of_size(n_trials, seed=0)
    horizon = max(bundle.horizon, study.horizon())
    rss_before = memory_mb("VmHWM")
    v = study.velocities(horizon)
    labels = study.labels
    sets = {e: (v[labels == 1 - e], v[labels == e]) for e in (1, 0)}
    t = time.perf_counter()
    pairs = 0
    for e, (ne, en) in sets.items():
        if shard:
            ne = ne[: int(np.ceil(len(ne) / SHARDS))]
        blending.w_table(bundle.encoder, ne, en, e_des=e, progress=False)
        pairs += len(ne) * len(en)
    seconds = time.perf_counter() - t
    out.put({"n_trials": n_trials, "seconds": seconds, "pairs": pairs, "shard": shard,
             "peak_rss_mb": memory_mb("VmHWM"),
             "rss_before_tables_mb": rss_before, "n_not_encoding": int((labels == 0).sum()),
             "n_encoding": int((labels == 1).sum())})


def measure(n_trials: int, *, shard: bool = False) -> dict[str, Any]:
    """Both tables for a synthetic study of ``n_trials`` (or one shard of its rows), in a fresh process: seconds,
    pairs and peak RSS [MB]."""
    ctx = multiprocessing.get_context("spawn")
    out = ctx.Queue()
    proc = ctx.Process(target=_one_size, args=(n_trials, shard, out))
    proc.start()
    result = out.get(timeout=1800)
    proc.join()
    return result


def run(bundle: Bundle, study: TrialSet, repeats: int, quick: bool) -> list[Record]:
    """The ``scale`` group: ``scale.tables_<n>`` for each size (5 000 only, and 500, when quick)."""
    sizes = (500,) if quick else SIZES
    out = []
    for n in sizes:
        m = measure(n)
        out.append(record(f"scale.tables_{n}", m["seconds"], "s", **m, target_s=60.0 if n == 5000 else None))
    if not quick:
        m = measure(5000, shard=True)
        out.append(record("scale.tables_5000.one_shard", m["seconds"], "s", **m, shards=SHARDS,
                          what=f"one of {SHARDS} row shards of both tables (rows are independent)"))
    return out
