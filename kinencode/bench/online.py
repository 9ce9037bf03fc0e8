"""Benchmarks of the streaming alterer (Sec. III-C): latency per sample over the validation trials."""

from __future__ import annotations

import time

import numpy as np

from kinencode.bench.records import Record, record
from kinencode.bundle import Bundle
from kinencode.evaluate import validation_trials
from kinencode.trials import TrialSet

__all__ = ["run"]


def bench_online(bundle: Bundle, study: TrialSet, *, corrector: bool = False, limit: int | None = None) -> list[Record]:
    """Per-sample latency of the streaming alterer over every validation trial (budget: 10 ms at 100 Hz)."""
    trials, _ = validation_trials(bundle, study, 1)
    trials = list(trials)[:limit] if limit else list(trials)
    lat = []
    for trial in trials:
        alterer = bundle.alterer(1, corrector=corrector, p_start=trial.position[0])
        for v in trial.velocity:
            t = time.perf_counter()
            alterer.push(v)
            lat.append(time.perf_counter() - t)
    ms = 1e3 * np.array(lat)
    detail = dict(samples=len(ms), trials=len(trials), max_ms=float(ms.max()), budget_ms=10.0, corrector=corrector)
    return [record("online.per_sample_median", float(np.median(ms)), "ms", **detail),
            record("online.per_sample_p99", float(np.percentile(ms, 99)), "ms", **detail)]




def run(bundle: Bundle, study: TrialSet, repeats: int) -> list[Record]:
    """The ``online`` group."""
    return bench_online(bundle, study)
