"""Benchmarks of ε̂: batched classifier calls against one trial at a time."""

from __future__ import annotations

from kinencode.bench.records import Record, median_time, record
from kinencode.model.bundle import Bundle
from kinencode.trials import TrialSet

__all__ = ["run"]


def bench_predict(bundle: Bundle, study: TrialSet, *, repeats: int = 5) -> list[Record]:
    """Throughput of the batched classifier over the whole study, and one trial at a time as the baseline."""
    v = study.velocities(bundle.horizon)
    batched = median_time(lambda: bundle.encoder.predict(v), repeats)
    one = median_time(lambda: [bundle.encoder.predict(x) for x in v[:50]], repeats) / 50
    return [record("encoder.predict", len(v) / batched, "trials/s", baseline="encoder.predict_one_by_one",
                   ratio=(len(v) / batched) / (1.0 / one), trials=len(v)),
            record("encoder.predict_one_by_one", 1.0 / one, "trials/s")]




def run(bundle: Bundle, study: TrialSet, repeats: int, quick: bool) -> list[Record]:
    """The ``encoder`` group."""
    return bench_predict(bundle, study, repeats=repeats)
