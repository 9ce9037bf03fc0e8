"""map_isolated (kinencode/_parallel.py): the serial map's results, in order, each item on one thread, in worker
processes; an error names its item; the worker count is the cores capped by KINENCODE_WORKERS."""

from __future__ import annotations

import os
import threading

import numpy as np
import pytest
import torch

from kinencode._parallel import WORKERS_ENV, WorkerError, default_workers, map_isolated, shared_workers
from kinencode.errors import InputError


def _train_a_little(seed: int) -> tuple[int, bytes]:
    """A seeded float computation whose last bits depend on the order of its sums (a small torch fit)."""
    torch.manual_seed(seed)
    x = torch.randn(512, 13)
    net = torch.nn.Sequential(torch.nn.Linear(13, 64), torch.nn.ReLU(), torch.nn.Linear(64, 1))
    opt = torch.optim.Adam(net.parameters(), lr=1e-2)
    for _ in range(20):
        loss = (net(x).squeeze(1) - x.sum(1)).pow(2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
    return os.getpid(), b"".join(p.detach().numpy().tobytes() for p in net.parameters())


def _threads(_: int) -> tuple[int, int, int]:
    """(torch's threads, the most threads any BLAS/OpenMP pool has, default_workers()) where the item runs."""
    from threadpoolctl import threadpool_info

    return torch.get_num_threads(), max(p["num_threads"] for p in threadpool_info()), default_workers()


def _refuse_three(k: int) -> int:
    if k == 3:
        raise ValueError("three is refused")
    if k == 4:
        raise InputError("trial T4: no samples")
    return k * k


def test_the_results_are_the_serial_maps_in_input_order_whatever_the_worker_count():
    seeds = [5, 1, 4, 2, 3]
    parallel = map_isolated(_train_a_little, seeds, workers=2)
    serial = map_isolated(_train_a_little, seeds, workers=1)
    assert [w for _, w in parallel] == [w for _, w in serial]  # the same bytes, seed by seed
    assert len({w for _, w in parallel}) == len(seeds)  # and they differ between seeds: the order is the input's
    assert all(pid != os.getpid() for pid, _ in parallel)  # in other processes
    assert all(pid == os.getpid() for pid, _ in serial)  # workers=1: here


def test_every_item_runs_on_one_thread_and_this_process_keeps_its_own():
    before = torch.get_num_threads()
    for workers in (1, 2):
        for torch_threads, blas_threads, inner in map_isolated(_threads, range(2), workers=workers):
            assert torch_threads == 1 and blas_threads == 1
            if workers == 2:
                assert inner == 1  # a worker runs its own map_isolated serially: no pool within a pool
    assert torch.get_num_threads() == before


@pytest.mark.parametrize("workers", [1, 2])
def test_an_error_in_an_item_reaches_the_caller_naming_the_item(workers):
    with pytest.raises(WorkerError, match=r"^item 3 \(3\): ValueError: three is refused") as info:
        map_isolated(_refuse_three, range(6), workers=workers)
    assert info.value.index == 3 and isinstance(info.value.__cause__, ValueError)
    with pytest.raises(InputError, match="^fold P004: trial T4: no samples$"):
        map_isolated(_refuse_three, [4], workers=workers, names=["fold P004"])


def test_the_worker_count_is_the_cores_capped_by_the_environment(monkeypatch):
    monkeypatch.delenv(WORKERS_ENV, raising=False)
    assert default_workers() == os.cpu_count()
    monkeypatch.setenv(WORKERS_ENV, "1")
    assert default_workers() == 1
    assert all(pid == os.getpid() for pid, _ in map_isolated(_train_a_little, [0, 1]))  # capped at 1: here
    monkeypatch.setenv(WORKERS_ENV, "1000")
    assert default_workers() == os.cpu_count()
    for bad in ("0", "two"):
        monkeypatch.setenv(WORKERS_ENV, bad)
        with pytest.raises(InputError, match=WORKERS_ENV):
            default_workers()


def test_no_items_no_work():
    assert map_isolated(_refuse_three, [], workers=2) == []
    assert np.array_equal(map_isolated(np.square, [np.arange(3)], workers=2)[0], [0, 1, 4])


def test_a_shared_pool_starts_its_workers_once_and_serves_maps_from_several_threads():
    """Issue 33: inside shared_workers every map goes to one pool of two processes (started once), maps from two
    threads at once share it (the second queued once the first called on_submitted), results are the serial map's,
    and a failing map cancels only its own items: the pool serves the next map."""
    serial = [b for _, b in map_isolated(_train_a_little, range(6), workers=1)]
    with shared_workers(2) as n:
        assert n == 2
        first = map_isolated(_train_a_little, range(6))
        queued = threading.Event()
        other: list = []
        thread = threading.Thread(target=lambda: (queued.wait(), other.extend(map_isolated(_train_a_little, range(3)))))
        thread.start()
        second = map_isolated(_train_a_little, range(6), on_submitted=queued.set)
        thread.join()
        with pytest.raises(WorkerError, match="item 3"):
            map_isolated(_refuse_three, range(6))
        after = map_isolated(_train_a_little, range(2))
    assert [b for _, b in first] == [b for _, b in second] == serial
    assert [b for _, b in other] == serial[:3] and [b for _, b in after] == serial[:2]
    pids = {pid for results in (first, second, other, after) for pid, _ in results}
    assert len(pids) == 2 and os.getpid() not in pids  # the same two workers throughout


def _fail_or_linger(k: int) -> int:
    """Item 0 fails at once; every other item would run for ten minutes."""
    import time

    if k == 0:
        raise ValueError("zero fails")
    time.sleep(600)
    return k


def test_a_failure_stops_the_shared_pool_s_other_work_instead_of_waiting_for_it():
    """The train leftover of issue 33: a corrector that fails must not wait for the other correctors and the stages
    queued behind them. On a shared pool, a failing item raises (in input order, as ever), and
    cancel_shared(stop_running=True) then ends every other item on the pool, running or queued, its own map's and
    another thread's, with an error, so nothing runs out its ten minutes: this test ends when the errors arrive."""
    from kinencode._parallel import cancel_shared

    errors: list[BaseException] = []

    def behind() -> None:
        try:
            map_isolated(_fail_or_linger, [1, 2, 3])
        except BaseException as e:  # noqa: BLE001 - what the test inspects
            errors.append(e)

    with pytest.raises(RuntimeError, match="the corrector failed"):
        with shared_workers(2):
            queued = threading.Event()
            thread = threading.Thread(target=lambda: (queued.wait(), behind()))
            thread.start()
            try:
                # item 0 fails while item 1 lingers on the other worker, then the other thread's items
                map_isolated(_fail_or_linger, [0, 1], on_submitted=queued.set)
            except WorkerError as e:
                assert "zero fails" in str(e)
                cancel_shared(stop_running=True)
                thread.join()
                raise RuntimeError("the corrector failed") from e
    assert len(errors) == 1 and isinstance(errors[0], Exception)
