"""``map_isolated``: a function over items, each item in a worker process on one thread, results in input order.

kinencode's long jobs are several independent trainings (the repetitions of ε̂, the correctors of a bundle, the folds
of a cross-validated evaluation), each a long chain of small products that one core runs as fast as two. Run side by
side, one process per core, they use the machine; run each on one BLAS/OpenMP/torch thread, the processes do not
fight over the cores and the result of an item does not depend on how many there are: the same item gives the same
floats whether it runs alone in this process (``workers=1``) or beside others in a worker.

Workers are started with ``spawn`` (a fresh interpreter: no copy of this process's threads or locks, which ``fork``
would make under torch) and import ``fn``'s module. Use a module-level function; a module that uses torch imports
it at its top, so that the thread limit is set on it before ``fn`` runs. Inside a worker, ``map_isolated`` runs
its items in that worker (no pool within a pool).
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import sys
import threading
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import Any, TypeVar

from kinencode.errors import InputError

__all__ = ["WORKERS_ENV", "WorkerError", "cancel_shared", "default_workers", "map_isolated", "shared_workers"]

T = TypeVar("T")
R = TypeVar("R")

WORKERS_ENV = "KINENCODE_WORKERS"
"""An environment variable capping the worker processes (``KINENCODE_WORKERS=1``: everything in one process)."""

_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS")
_in_worker = False
_shared: ProcessPoolExecutor | None = None
_shared_lock = threading.Lock()
_shared_futures: set[Any] = set()  # what the shared pool has queued and not finished (guarded by _shared_lock)


class WorkerError(RuntimeError):
    """An item of :func:`map_isolated` failed; the message names it, ``__cause__`` is what it raised."""

    def __init__(self, message: str, *, index: int, item: Any) -> None:
        super().__init__(message)
        self.index, self.item = index, item


def default_workers() -> int:
    """Worker processes to use: the cores (``os.cpu_count()``), capped by :data:`WORKERS_ENV` when set; 1 inside a
    worker of :func:`map_isolated`."""
    if _in_worker:
        return 1
    n = os.cpu_count() or 1
    cap = os.environ.get(WORKERS_ENV, "").strip()
    if cap:
        try:
            limit = int(cap)
        except ValueError:
            limit = 0
        if limit < 1:
            raise InputError(f"{WORKERS_ENV}={cap!r}: must be a whole number of worker processes, at least 1")
        n = min(n, limit)
    return n


@contextlib.contextmanager
def shared_workers(workers: int | None = None) -> Iterator[int]:
    """Inside the block, every :func:`map_isolated` of this process (from any thread) runs on one pool of
    ``workers`` processes (default :func:`default_workers`), started once: a worker's start (a fresh interpreter
    importing torch and kinencode, about 5 s on this machine) is paid once for a sequence of stages, and stages
    mapped from several threads at once share the cores. Yields the pool's size; with one worker (or inside a
    worker) there is no pool and everything runs in this process, as without the block. Results are the same as
    without it."""
    global _shared
    n = default_workers() if workers is None else int(workers)
    if n <= 1 or _shared is not None:
        yield max(n, 1) if _shared is None else _shared._max_workers  # type: ignore[attr-defined]
        return
    pool = ProcessPoolExecutor(n, mp_context=multiprocessing.get_context("spawn"), initializer=_start_worker)
    with _shared_lock:
        _shared = pool
    try:
        yield n
    except BaseException:
        cancel_shared(stop_running=True)  # nothing the workers still do is wanted: stop them now
        raise
    finally:
        with _shared_lock:
            _shared = None
            _shared_futures.clear()
        pool.shutdown(wait=True, cancel_futures=True)


def cancel_shared(*, stop_running: bool = False) -> None:
    """Cancel every item queued on :func:`shared_workers`' pool that has not started: each :func:`map_isolated`
    waiting on one raises :class:`concurrent.futures.CancelledError`. Items already running finish, unless
    ``stop_running``: then the pool's worker processes are terminated, and a map waiting on a running item raises a
    :class:`WorkerError` (the pool is of no further use). Without a shared pool, nothing happens."""
    with _shared_lock:
        pool, queued = _shared, list(_shared_futures)
    for future in queued:
        future.cancel()
    if stop_running and pool is not None:
        for process in list((getattr(pool, "_processes", None) or {}).values()):  # CPython's pool keeps them here
            process.terminate()


def map_isolated(fn: Callable[[T], R], items: Iterable[T], *, workers: int | None = None,
                 names: Sequence[str] | None = None, on_result: Callable[[int], None] | None = None,
                 on_submitted: Callable[[], None] | None = None) -> list[R]:
    """``[fn(item) for item in items]``, each call on one BLAS/OpenMP/torch thread, in up to ``workers`` processes.

    Args:
        fn: a module-level function (it is pickled by name for the workers); items and results must pickle.
        items: the work, one call each.
        workers: processes at most (default :func:`default_workers`); 1 runs every item here, one after another,
            under the same one-thread limit, so it gives the same results as any other count. Inside
            :func:`shared_workers` the items go to its pool (unless ``workers`` is 1).
        names: how an error names each item (default: its position and ``repr``).
        on_result: called here with each item's position once its result is in (in input order): a progress bar's
            update.
        on_submitted: called once every item is queued (at once when they run here): another thread may then
            queue its own work behind these on a shared pool.

    Raises:
        WorkerError: the first item (in input order) that raised, named, from the worker's exception; an
            :class:`~kinencode.errors.InputError` stays one, its message prefixed with the item's name.
    """
    items = list(items)
    if names is not None and len(names) != len(items):
        raise ValueError(f"{len(names)} names for {len(items)} items")
    n = min(default_workers() if workers is None else int(workers), len(items))
    shared = _shared
    if n <= 1 or (shared is None and _in_worker):
        if on_submitted is not None:
            on_submitted()
        out = []
        for k, item in enumerate(items):
            try:
                out.append(_run_isolated(fn, item))
            except Exception as e:  # noqa: BLE001 - re-raised, named
                raise _named(e, k, item, names) from e
            if on_result is not None:
                on_result(k)
        return out
    if shared is not None:
        return _gather(shared, fn, items, names, on_result, on_submitted, own_pool=False)
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(n, mp_context=context, initializer=_start_worker) as pool:
        return _gather(pool, fn, items, names, on_result, on_submitted, own_pool=True)


def _gather(pool: ProcessPoolExecutor, fn: Callable[[T], R], items: list[T], names: Sequence[str] | None,
            on_result: Callable[[int], None] | None, on_submitted: Callable[[], None] | None, *,
            own_pool: bool) -> list[R]:
    """Queue every item on ``pool`` and collect the results in input order; on the first failure (in input order:
    the error does not depend on which item the machine finished first) the items not started yet are cancelled
    (the whole pool when it is this call's own) and the failure raised, named. On a shared pool, the items are also
    :func:`cancel_shared`'s to stop."""
    futures = [pool.submit(_run_isolated, fn, item) for item in items]
    if not own_pool:
        with _shared_lock:
            _shared_futures.update(futures)
        for f in futures:
            f.add_done_callback(_forget)
    if on_submitted is not None:
        on_submitted()
    out = []
    for k, (item, future) in enumerate(zip(items, futures)):
        try:
            out.append(future.result())
        except BrokenProcessPool as e:
            _cancel(pool, futures, own_pool)
            raise WorkerError(f"{_name(k, item, names)}: its worker process died ({e})", index=k, item=item) from e
        except Exception as e:  # noqa: BLE001 - re-raised, named
            _cancel(pool, futures, own_pool)
            raise _named(e, k, item, names) from e
        if on_result is not None:
            on_result(k)
    return out


def _forget(future: Any) -> None:
    with _shared_lock:
        _shared_futures.discard(future)


def _cancel(pool: ProcessPoolExecutor, futures: list[Any], own_pool: bool) -> None:
    if own_pool:
        pool.shutdown(wait=False, cancel_futures=True)
    else:
        for f in futures:
            f.cancel()


def _start_worker() -> None:
    """A worker's start: one thread for every library that reads its count from the environment when loaded."""
    global _in_worker
    _in_worker = True
    for var in _THREAD_VARS:
        os.environ[var] = "1"


def _run_isolated(fn: Callable[[T], R], item: T) -> R:
    """``fn(item)`` with BLAS/OpenMP (threadpoolctl) and torch on one thread, the previous counts restored after."""
    from threadpoolctl import threadpool_limits

    torch = sys.modules.get("torch")
    before = torch.get_num_threads() if torch is not None else None
    if torch is not None:
        torch.set_num_threads(1)
    try:
        with threadpool_limits(limits=1):
            return fn(item)
    finally:
        if torch is not None:
            torch.set_num_threads(before)


def _name(k: int, item: Any, names: Sequence[str] | None) -> str:
    if names is not None:
        return names[k]
    text = repr(item)
    return f"item {k} ({text if len(text) <= 80 else text[:77] + '...'})"


def _named(e: Exception, k: int, item: Any, names: Sequence[str] | None) -> Exception:
    """The error to raise for item k: an InputError stays one (the CLI's one clear line), anything else a
    WorkerError; both name the item."""
    if isinstance(e, InputError):
        return InputError(f"{_name(k, item, names)}: {e}")
    return WorkerError(f"{_name(k, item, names)}: {type(e).__name__}: {e}", index=k, item=item)
