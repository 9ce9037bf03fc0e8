"""A bundle's correctors trained side by side: one :class:`CorrectorJob` per corrector, run by
:func:`kinencode._parallel.map_isolated` (one process per core, one torch/BLAS thread each).

The correctors of a bundle (the paper's for e_des = 1, the smooth scheme's per e_des) are independent: each reads
the bundle's ε̂, one w̃ table and its sets, and nothing of the others. On one thread a DQN step of these sizes runs
as fast as on two (a 1024 × 13 → 128 → 128 → 8 network), and on a shared machine torch's second thread spins
waiting for a core: measured under load, one gradient step took 59 ms of CPU on two threads against 6 ms on one.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import torch  # noqa: F401 - imported here, so that map_isolated sets its thread count before a job runs

from kinencode._parallel import map_isolated
from kinencode.corrector.config import CorrectorConfig
from kinencode.corrector.dqn import TrainingHistory, train_corrector
from kinencode.corrector.policy import Policy
from kinencode.model.blending import WTable
from kinencode.model.plausibility import HumanRanges

__all__ = ["CorrectorJob", "train_jobs"]


@dataclasses.dataclass(frozen=True)
class CorrectorJob:
    """One corrector to train: its scheme ("paper" or "smooth"), e_des, w̃ table, sets and settings, as
    :func:`kinencode.corrector.train_corrector` takes them."""

    scheme: str
    e_des: int
    table: WTable
    not_encoding: np.ndarray
    """D_¬e velocities (N, H, 3) [m/s], the table's rows."""
    encoding: np.ndarray
    """D_e velocities (N, H, 3) [m/s], the table's columns."""
    dt: float
    """Sampling time [s]."""
    config: CorrectorConfig
    encoder: Any = None
    ranges: HumanRanges | None = None
    select_trials: np.ndarray | None = None
    """The select split's D_¬e velocities (N, H, 3) [m/s] the snapshots are chosen on (None: the training trials)."""

    @property
    def name(self) -> str:
        """How errors and timings name the job: "paper corrector e_des=1"."""
        return f"{self.scheme} corrector e_des={self.e_des}"

    @property
    def work(self) -> float:
        """A relative cost, to start the longest first: episodes, a paper episode about half a smooth one (measured
        on one thread: 320 paper episodes in 23 s, 128 smooth ones in 18 s)."""
        return self.config.episodes * (0.5 if self.scheme == "paper" else 1.0)


def _train(job: CorrectorJob) -> tuple[Policy, TrainingHistory, float]:
    """Train one job: (policy, history, wall seconds)."""
    start = time.perf_counter()
    policy, history = train_corrector(job.table, job.not_encoding, job.encoding, dt=job.dt, encoder=job.encoder,
                                      config=job.config, progress=False, smooth=job.scheme == "smooth",
                                      ranges=job.ranges, select_trials=job.select_trials)
    return policy, history, time.perf_counter() - start


def train_jobs(jobs: Sequence[CorrectorJob], *, workers: int | None = None,
               on_submitted: Callable[[], None] | None = None
               ) -> list[tuple[Policy, TrainingHistory, float]]:
    """Train every job, side by side in up to ``workers`` processes (default: the cores, capped by
    ``KINENCODE_WORKERS``), the longest started first; (policy, history, seconds) in the jobs' order.

    Each job runs on one torch/BLAS thread wherever it runs, so its policy is the same float for float on any
    number of workers (``workers=1``: one after another in this process). ``workers=0`` runs them one after another
    in this process with its own thread counts, the path before issue 33 (the benchmark's baseline; its policies
    may differ in the last bits, as torch's sums do between thread counts). ``on_submitted`` is called once every
    job is queued (:func:`kinencode._parallel.map_isolated`)."""
    if workers == 0:
        return [_train(job) for job in jobs]
    order = sorted(range(len(jobs)), key=lambda k: -jobs[k].work)
    done = map_isolated(_train, [jobs[k] for k in order], workers=workers, names=[jobs[k].name for k in order],
                        on_submitted=on_submitted)
    out: list[Any] = [None] * len(jobs)
    for k, result in zip(order, done):
        out[k] = result
    return out
