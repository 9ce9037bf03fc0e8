"""Benchmark of ``kinencode collect``: simulated observers posting their answers all at once.

The server runs as its own process (``kinencode collect``, as a lab runs it), on a stimulus set of 40 trials in 2
versions (80 test stimuli; :func:`answer_set` writes its conditions and manifest, no videos). Each simulated observer
is a thread with one keep-alive HTTP connection that posts its 80 answers in its own order, one after the other;
all start together. Records: ``collect.answers_per_s`` (answers stored over the wall time from the start to the
last answer) and ``collect.answer_p99_ms`` (the 99th percentile of one answer's round trip), with the errors and the
rows in the database afterwards in their detail.
"""

from __future__ import annotations

import csv
import http.client
import json
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from kinencode.bench.records import Record, record
from kinencode.model.bundle import Bundle
from kinencode.stimuli.orders import OrderDesign, observer_order, order_seed
from kinencode.stimuli.store import AnswerStore, set_sha256
from kinencode.trials import TrialSet

__all__ = ["answer_set", "post_answers", "run"]


def answer_set(folder: Path, n_trials: int = 40, methods: tuple[str, ...] = ("online",), seed: int = 0,
               n_practice: int = 2) -> Path:
    """A stimulus set as ``collect`` and ``readout`` read it (conditions.csv and manifest.json, no files): n_trials
    trials in 1 + len(methods) versions, plus n_practice practice stimuli."""
    folder.mkdir(parents=True, exist_ok=True)
    versions = ("original", *methods)
    rows = [{"phase": "practice", "stimulus": f"P{p}_{versions[p % len(versions)]}", "trial_index": "",
             "version_index": "", "display_index": "", "condition": "control" if p % len(versions) == 0 else "altered",
             "method": versions[p % len(versions)], "display": "normal", "eps_before": 0.05, "eps_after": 0.5}
            for p in range(n_practice)]
    for i in range(n_trials):
        for j, v in enumerate(versions):
            rows.append({"phase": "test", "stimulus": f"T{i:03d}_{v}", "trial_index": i, "version_index": j,
                         "display_index": 0, "condition": "control" if j == 0 else "altered", "method": v,
                         "display": "normal", "eps_before": 0.05, "eps_after": 0.05 if j == 0 else 0.95})
    with (folder / "conditions.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]), lineterminator="\n")
        w.writeheader()
        w.writerows(rows)
    design = OrderDesign(n_trials, len(versions), 1, seed)
    manifest = {"kind": "kinencode-stimuli", "counterbalancing": {**design.__dict__},
                "experiment": {"config": {"encodes_key": "f", "confidence_levels": 4}}, "files": {}}
    (folder / "manifest.json").write_text(json.dumps(manifest))
    return folder


def _stimulus_of(folder: Path) -> dict[tuple[int, int, int], str]:
    with (folder / "conditions.csv").open(newline="") as f:
        return {(int(r["display_index"]), int(r["trial_index"]), int(r["version_index"])): r["stimulus"]
                for r in csv.DictReader(f) if r["phase"] == "test"}


def post_answers(host: str, port: int, folder: Path, observers: list[str], *, seed: int = 0,
                 token: str | None = None) -> tuple[list[float], list[str]]:
    """Each observer, a thread of its own, posts an answer to every test stimulus of the set in its own order, all
    starting together: (round-trip times [ms] of the answers stored, errors)."""
    manifest = json.loads((folder / "manifest.json").read_text())
    c = manifest["counterbalancing"]
    design = OrderDesign(c["n_trials"], c["n_versions"], c["n_displays"], c["seed"])
    stimulus = _stimulus_of(folder)
    start = threading.Barrier(len(observers))
    times: list[float] = []
    errors: list[str] = []
    lock = threading.Lock()
    headers = {"Content-Type": "application/json", **({"X-Kinencode-Token": token} if token else {})}

    def observer(oid: str, k: int) -> None:
        rng = np.random.default_rng([seed, k])
        conn = http.client.HTTPConnection(host, port, timeout=60)
        mine, bad = [], []
        start.wait()
        for p in observer_order(design, oid):
            body = json.dumps({"observer": oid, "stimulus": stimulus[(p.display_index, p.trial_index, p.version_index)],
                               "order_index": p.order_index, "order_seed": order_seed(design.seed, oid),
                               "encodes": int(rng.random() < 0.5), "rt": float(rng.uniform(300, 2000)),
                               "confidence": int(rng.integers(1, 5))})
            t = time.perf_counter()
            try:
                conn.request("POST", "/api/answers", body, headers)
                r = conn.getresponse()
                r.read()
                if r.status == 200:
                    mine.append(1000 * (time.perf_counter() - t))
                else:
                    bad.append(f"{oid} {p.order_index}: HTTP {r.status}")
            except (OSError, http.client.HTTPException) as e:
                bad.append(f"{oid} {p.order_index}: {type(e).__name__}: {e}")
                conn.close()
                conn = http.client.HTTPConnection(host, port, timeout=60)
        conn.close()
        with lock:
            times.extend(mine)
            errors.extend(bad)

    threads = [threading.Thread(target=observer, args=(o, k)) for k, o in enumerate(observers)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    return times, errors


def bench_collect(n_observers: int = 50, n_trials: int = 40) -> list[Record]:
    """Throughput and per-answer latency of ``kinencode collect`` under n_observers posting at once."""
    with tempfile.TemporaryDirectory() as d:
        folder = answer_set(Path(d) / "set", n_trials=n_trials)
        db = Path(d) / "answers.sqlite"
        server = subprocess.Popen([sys.executable, "-m", "kinencode", "collect", "--stimuli", str(folder), "--db",
                                   str(db), "--port", "0"], stdout=subprocess.PIPE, text=True)
        try:
            line = server.stdout.readline()  # printed once the socket listens
            port = int(line.split("http://127.0.0.1:", 1)[1].split("/", 1)[0])
            observers = [f"B{k:03d}" for k in range(1, n_observers + 1)]
            t = time.perf_counter()
            times, errors = post_answers("127.0.0.1", port, folder, observers)
            wall = time.perf_counter() - t
        finally:
            server.terminate()
            server.wait(timeout=30)
        store = AnswerStore(db, set_sha256(folder), create=False)
        stored = store.count()
        store.close()
    expected = n_observers * 2 * n_trials
    detail = dict(observers=n_observers, answers_each=2 * n_trials, expected=expected, stored=stored,
                  errors=len(errors), first_errors=errors[:5], wall_s=wall,
                  includes="one HTTP POST (keep-alive) -> Starlette -> one SQLite transaction (WAL, synchronous FULL) "
                           "-> the reply; the clients are threads of the benchmark's process")
    return [record("collect.answers_per_s", len(times) / wall, "answers/s", **detail),
            record("collect.answer_p99_ms", float(np.percentile(times, 99)) if times else float("nan"), "ms",
                   median_ms=float(np.median(times)) if times else float("nan"), **detail)]


def run(bundle: Bundle, study: TrialSet, repeats: int, quick: bool) -> list[Record]:
    """The ``collect`` group (the bundle and study are not used: the answers are simulated)."""
    return bench_collect(n_observers=10 if quick else 50)
