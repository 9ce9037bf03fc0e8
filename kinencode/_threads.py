"""BLAS on one thread while kinencode's latency-bound work runs: one process-wide, reference-counted limit.

Every product kinencode computes while someone waits is small: a 128×128 layer of the corrector per decision, one
signal through ε̂, a 3×3 system of the IK, the table's blocks (which run their own threads). OpenBLAS splits such
products over its worker threads, and after each call a worker spins for a while, taking a core from the thread
that waits for the next sample. Measured on 2 shared cores: a live session over LSL with BLAS on one thread had a
p99 of 4.9–5.8 ms against 8.2–8.7 ms with the default two (3 000 samples each, alternated in one run); the app's CPU
time for a new trial halved; a table's mid-sized products ran up to ten times faster.

The limit is process-wide (threadpoolctl), and the app, a live session and a table can hold it at once and end in
any order: it is taken by the first holder and lifted by the last, to what it was before the first.
"""

from __future__ import annotations

import threading

__all__ = ["OneBlasThread", "one_blas_thread"]


class OneBlasThread:
    """The reference-counted limit: :meth:`acquire` / :meth:`release`, or ``with one_blas_thread:``."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._holders = 0
        self._limit = None
        self._controller = None

    @property
    def held(self) -> bool:
        """Some holder has the limit now."""
        return self._holders > 0

    def acquire(self) -> None:
        """Limit BLAS to one thread (or count one more holder of the limit)."""
        with self._lock:
            if self._holders == 0:
                if self._controller is None:
                    from threadpoolctl import ThreadpoolController

                    self._controller = ThreadpoolController()  # finding the loaded libraries takes ~0.5 ms: once
                self._limit = self._controller.limit(limits=1, user_api="blas")
            self._holders += 1

    def release(self) -> None:
        """One holder fewer; the last one restores the limits found by the first."""
        with self._lock:
            if self._holders == 0:
                raise RuntimeError("one_blas_thread released more often than acquired")
            self._holders -= 1
            if self._holders == 0:
                self._limit.restore_original_limits()
                self._limit = None

    def __enter__(self) -> None:
        self.acquire()

    def __exit__(self, *exc: object) -> None:
        self.release()


one_blas_thread = OneBlasThread()
"""The process's one limit."""
