"""`kinencode bench`: speed figures of the hot paths, measured side by side in one run, medians over repeats.

Each record is ``{"name", "value", "unit", "baseline", "ratio", "detail"}`` (DESIGN.md). ``ratio`` is the
speed-up over the baseline measured in the same run, or None: the baseline's time over this one for times, this
rate over the baseline's for rates (trials/s), so that above 1 always means better than the baseline. The machines
are shared and noisy: trust ratios over absolute figures.
"""

from __future__ import annotations

import gc
import statistics
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from kinencode import blending
from kinencode.bundle import Bundle
from kinencode.trials import TrialSet
from kinencode.errors import InputError

__all__ = ["GROUPS", "format_records", "record", "run_benchmarks"]


def record(name: str, value: float, unit: str, *, baseline: str | None = None, ratio: float | None = None,
           **detail: Any) -> dict[str, Any]:
    """One benchmark figure in the DESIGN.md schema."""
    return {"name": name, "value": float(value), "unit": unit, "baseline": baseline,
            "ratio": None if ratio is None else float(ratio), "detail": detail}


def _median_time(fn: Callable[[], Any], repeats: int) -> float:
    fn()  # warm-up: caches (resampling matrices, imports) are not what is measured
    return statistics.median(_time_once(fn) for _ in range(repeats))


def _time_once(fn: Callable[[], Any]) -> float:
    gc.collect()
    t = time.perf_counter()
    fn()
    return time.perf_counter() - t


def bench_table(bundle: Bundle, *, repeats: int = 3, n_rows: int = 24, n_cols: int = 24) -> list[dict[str, Any]]:
    """The w̃ table vectorised against Algorithm 1 run literally on the same pairs, and the whole study's tables."""
    ne, en = bundle.sets(1)
    rows, cols = ne[:n_rows], en[:n_cols]
    enc = bundle.encoder
    fast_out = blending.w_table(enc, rows, cols, progress=False).index
    literal_out = blending.literal_table(enc, rows, cols)
    identical = bool(np.array_equal(fast_out, literal_out))
    literal_times, fast_times = [], []
    for _ in range(repeats):  # interleaved so that both see the same machine load
        literal_times.append(_time_once(lambda: blending.literal_table(enc, rows, cols)))
        fast_times.append(_time_once(lambda: blending.w_table(enc, rows, cols, progress=False)))
    t_literal, t_fast = statistics.median(literal_times), statistics.median(fast_times)
    t_full = _median_time(lambda: [blending.w_table(enc, *bundle.sets(e), e_des=e, progress=False) for e in (1, 0)],
                          max(1, repeats // 2))
    pairs = len(rows) * len(cols)
    n_full = sum(np.prod(bundle.tables[e].index.shape) for e in (1, 0))
    return [
        record("table.literal", t_literal, "s", pairs=pairs),
        record("table.vectorised", t_fast, "s", baseline="table.literal", ratio=t_literal / t_fast, pairs=pairs,
               identical_to_literal=identical),
        record("table.full_study", t_full, "s", pairs=int(n_full), tables="e_des = 1 and 0", target_s=5.0),
    ]


def bench_online(bundle: Bundle, study: TrialSet, *, corrector: bool = False, limit: int | None = None) -> list[dict[str, Any]]:
    """Per-sample latency of the streaming alterer over every validation trial (budget: 10 ms at 100 Hz)."""
    from kinencode.evaluate import validation_trials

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


def bench_predict(bundle: Bundle, study: TrialSet, *, repeats: int = 5) -> list[dict[str, Any]]:
    """Throughput of the batched classifier over the whole study, and one trial at a time as the baseline."""
    v = study.velocities(bundle.horizon)
    batched = _median_time(lambda: bundle.encoder.predict(v), repeats)
    one = _median_time(lambda: [bundle.encoder.predict(x) for x in v[:50]], repeats) / 50
    return [record("encoder.predict", len(v) / batched, "trials/s", baseline="encoder.predict_one_by_one",
                   ratio=(len(v) / batched) / (1.0 / one), trials=len(v)),
            record("encoder.predict_one_by_one", 1.0 / one, "trials/s")]


def _load():
    from kinencode.cli import load_bundle_or_default, load_study

    return load_bundle_or_default(None), load_study(None)


def _group_table(b, s, repeats):
    return bench_table(b, repeats=repeats)


def _group_online(b, s, repeats):
    return bench_online(b, s)


def _group_predict(b, s, repeats):
    return bench_predict(b, s, repeats=repeats)


def _group_ik(b, s, repeats):
    from kinencode._bench_ik import bench_ik

    return bench_ik(n_repeats=max(repeats, 3))


def _group_corrector(b, s, repeats):
    from kinencode.corrector import bench_corrector

    return bench_corrector(b)


def _group_stimuli(b, s, repeats):
    from kinencode.stimuli import bench_render

    return bench_render(b, s, repeats=max(1, repeats // 2))


def _group_live(b, s, repeats):
    from kinencode.live.bench import bench_live

    return bench_live(b, s, transports=("lsl", "tcp"))


GROUPS: dict[str, Callable[[Bundle, TrialSet, int], list[dict[str, Any]]]] = {
    "table": _group_table,
    "online": _group_online,
    "encoder": _group_predict,
    "ik": _group_ik,
    "corrector": _group_corrector,
    "stimuli": _group_stimuli,
    "live": _group_live,
}


def run_benchmarks(only: tuple[str, ...] = (), *, repeats: int = 5, progress: bool = True,
                   extra_groups: dict[str, Callable[[Bundle, TrialSet, int], list[dict[str, Any]]]] | None = None,
                   ) -> list[dict[str, Any]]:
    """Run the benchmark groups (all, or those named in ``only``) on the embedded bundle and study.

    ``extra_groups`` adds groups from outside the library (the CLI adds the app's, which the library never imports).
    """
    from tqdm.auto import tqdm

    groups = {**GROUPS, **(extra_groups or {})}
    unknown = [g for g in only if g not in groups]
    if unknown:
        raise InputError(f"unknown benchmark group(s) {', '.join(unknown)}; groups: {', '.join(groups)}")
    bundle, study = _load()
    names = list(only) or list(groups)
    out: list[dict[str, Any]] = []
    for name in tqdm(names, desc="bench", unit="group", disable=not progress):
        out.extend(groups[name](bundle, study, repeats))
    return out


def format_records(records: list[dict[str, Any]]) -> str:
    """A readable table of benchmark records."""
    lines = [f"{'name':<30}{'value':>14} {'unit':<10}{'baseline':<28}{'ratio':>9}"]
    for r in records:
        ratio = "" if r["ratio"] is None else f"{r['ratio']:.1f}×"
        lines.append(f"{r['name']:<30}{r['value']:>14.4g} {r['unit']:<10}{r['baseline'] or '':<28}{ratio:>9}")
    return "\n".join(lines)
