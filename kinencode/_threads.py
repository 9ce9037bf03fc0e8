"""BLAS on one thread while kinencode's latency-bound work runs: one process-wide, reference-counted limit.

kinencode's products while someone waits are small (a corrector layer, one signal through ε̂, the IK's 3×3 system),
and OpenBLAS's spinning workers take a core from the thread waiting for the next sample (docs/rationale.md,
"_threads.py"). The limit (threadpoolctl) may be held by the app, a live session and a table at once, in any
order: the first holder takes it, the last lifts it back to what it was before the first.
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
