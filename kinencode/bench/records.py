"""The one record builder of ``kinencode bench`` and its timing helpers.

A record is ``{"name", "value", "unit", "baseline", "ratio", "detail"}`` (docs/design.md). ``ratio`` is the
speed-up over the baseline measured in the same run, or None: the baseline's time over this one for times, this
rate over the baseline's for rates, so that above 1 always means better than the baseline.
"""

from __future__ import annotations

import gc
import statistics
import time
from collections.abc import Callable
from typing import Any

__all__ = ["Record", "median_time", "memory_mb", "record", "time_once"]

Record = dict[str, Any]


def record(name: str, value: float, unit: str, *, baseline: str | None = None, ratio: float | None = None,
           **detail: Any) -> Record:
    """One benchmark figure in the schema of docs/design.md."""
    return {"name": name, "value": float(value), "unit": unit, "baseline": baseline,
            "ratio": None if ratio is None else float(ratio), "detail": detail}


def median_time(fn: Callable[[], Any], repeats: int) -> float:
    fn()  # warm-up: caches (resampling matrices, imports) are not what is measured
    return statistics.median(time_once(fn) for _ in range(repeats))


def time_once(fn: Callable[[], Any]) -> float:
    gc.collect()
    t = time.perf_counter()
    fn()
    return time.perf_counter() - t


def memory_mb(field: str = "VmRSS") -> float:
    """A memory figure of this process from Linux's /proc/self/status [MB]: ``VmRSS`` (resident now) or ``VmHWM``
    (its own peak; unlike ``ru_maxrss``, not carried over an exec from the parent). NaN where there is no /proc."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith(f"{field}:"):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    return float("nan")
