"""Benchmark of ``kinencode train`` on the embedded study, correctors included: ``train.full_s``.

Each run is a fresh process that trains and saves a bundle as ``kinencode train --seed 0`` does; its wall time is
measured from outside (interpreter start to bundle written: what a user waits for) and the resident memory of its
whole process tree sampled every 0.2 s. The baseline, in the same run, alternating with it, is the path before
issue 33: the correctors one after another in the one process, with torch's own thread count
(``train_bundle(workers=0)``).
"""

from __future__ import annotations

import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

from kinencode.bench.records import Record, record
from kinencode.model.bundle import Bundle
from kinencode.trials import TrialSet

__all__ = ["bench_train", "run"]

_SAMPLE_S = 0.2
"""How often the process tree's memory is sampled [s]."""


def _tree_rss_mb(pid: int) -> float:
    """The resident memory of a process and all its descendants now [MB] (Linux /proc; 0 when it is gone)."""
    total, todo = 0.0, [pid]
    while todo:
        p = todo.pop()
        try:
            with open(f"/proc/{p}/status") as f:
                total += next((int(line.split()[1]) for line in f if line.startswith("VmRSS:")), 0) / 1024
            for task in os.listdir(f"/proc/{p}/task"):
                with open(f"/proc/{p}/task/{task}/children") as f:
                    todo.extend(int(c) for c in f.read().split())
        except (OSError, ValueError):
            continue
    return total


def _run_once(workers: int, quick: bool, keep: Path | None = None) -> dict[str, Any]:
    """One training in a fresh process: wall seconds, the tree's peak memory [MB], the manifest's timings; the bundle
    is copied to ``keep`` when given."""
    with tempfile.TemporaryDirectory(prefix="kinencode-bench-train-") as tmp:
        out = Path(tmp) / "bundle"
        peak = 0.0
        start = time.perf_counter()
        command = [sys.executable, "-m", "kinencode.bench.train", str(out), str(workers), str(int(quick))]
        child = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        done = threading.Event()

        def sample() -> None:
            nonlocal peak
            while not done.is_set():
                peak = max(peak, _tree_rss_mb(child.pid))
                done.wait(_SAMPLE_S)

        sampler = threading.Thread(target=sample, daemon=True)
        sampler.start()
        _, err = child.communicate()
        seconds = time.perf_counter() - start
        done.set()
        sampler.join()
        if child.returncode != 0:
            raise RuntimeError(f"train (workers={workers}) failed with exit code {child.returncode}: {err[-2000:]}")
        manifest = json.loads((out / "manifest.json").read_text())
        if keep is not None:
            shutil.copytree(out, keep)
    return {"seconds": seconds, "peak_mb": peak, "timings": manifest.get("timings", {})}


def bench_train(*, repeats: int = 1, quick: bool = False, keep: Path | None = None) -> list[Record]:
    """``train.full_s`` [s]: the median wall time of the whole ``train`` of the embedded study over ``repeats``
    runs, beside the baseline's (workers=0, the path before issue 33) in the same run, the two alternating; the
    detail gives both medians, every run's stage timings and peak memory [MB], and the load average around.
    ``keep``: a folder to copy each run's bundle into (``serial_0``, ``parallel_0``, ...)."""
    load_before = os.getloadavg()
    runs: dict[str, list[dict[str, Any]]] = {"parallel": [], "serial": []}
    for k in range(repeats):
        order = ("serial", "parallel") if k % 2 == 0 else ("parallel", "serial")
        for path in order:
            runs[path].append(_run_once(0 if path == "serial" else -1, quick,
                                        None if keep is None else Path(keep) / f"{path}_{k}"))
    median = {p: statistics.median(r["seconds"] for r in rs) for p, rs in runs.items()}
    peak = {p: max(r["peak_mb"] for r in rs) for p, rs in runs.items()}
    return [record("train.full_s", median["parallel"], "s", baseline="train.serial_s",
                   ratio=median["serial"] / median["parallel"], serial_s=median["serial"],
                   peak_memory_mb=peak["parallel"], serial_peak_memory_mb=peak["serial"], runs=runs,
                   workers=_default_workers(), load_average_before=load_before, load_average_after=os.getloadavg(),
                   quick=quick)]


def _default_workers() -> int:
    from kinencode._parallel import default_workers

    return default_workers()


def run(bundle: Bundle, study: TrialSet, repeats: int, quick: bool) -> list[Record]:
    """The ``train`` group: ``bench --repeats N`` runs each path at most 3 times (a run takes minutes)."""
    return bench_train(repeats=max(1, min(repeats, 3)), quick=quick)


def _main(out: str, workers: str, quick: str) -> None:
    """One run: train the embedded study as ``kinencode train --seed 0`` does (workers -1: the default count) and
    save the bundle at ``out``; ``quick``: a small encoder, 32 corrector episodes, no ranking."""
    import dataclasses

    from kinencode.corrector import CorrectorConfig
    from kinencode.defaults import load_study
    from kinencode.model.bundle import save_bundle
    from kinencode.model.encoder import EncoderConfig
    from kinencode.model.train import train_bundle

    fast = quick == "1"
    corrector = CorrectorConfig(seed=0)
    encoder = EncoderConfig(seed=0)
    if fast:
        corrector = dataclasses.replace(corrector, episodes=32)
        encoder = dataclasses.replace(encoder, repetitions=1, max_epochs=20)
    smooth = dataclasses.replace(corrector, episodes=32, select_every=32) if fast else None
    n = int(workers)
    bundle, _ = train_bundle(load_study(None), encoder_config=encoder, corrector=corrector, smooth_corrector=smooth,
                             rank=not fast, progress=False, workers=None if n < 0 else n)
    save_bundle(bundle, out)


if __name__ == "__main__":
    _main(*sys.argv[1:4])
