"""BLAS on one thread while the app, a live session or a table runs, lifted by the last of them (kinencode._threads)."""

from __future__ import annotations

import pytest
from threadpoolctl import threadpool_info, threadpool_limits

from kinencode._threads import OneBlasThread, one_blas_thread
from kinencode.live import LiveConfig, LiveSession


def _blas_threads() -> set[int]:
    return {int(lib["num_threads"]) for lib in threadpool_info() if lib["user_api"] == "blas"}


@pytest.fixture
def two_blas_threads():
    """BLAS on two threads to start with (on a one-core machine it would already be one, and nothing would show)."""
    with threadpool_limits(limits=2, user_api="blas"):
        assert _blas_threads() == {2}
        yield


def test_the_limit_holds_until_the_last_holder_releases_it_in_any_order(two_blas_threads):
    limit = OneBlasThread()
    limit.acquire()  # e.g. the app
    assert _blas_threads() == {1}
    with limit:  # a table computed meanwhile
        assert _blas_threads() == {1}
    assert _blas_threads() == {1}
    limit.acquire()  # a live session
    limit.release()  # the app stops first
    assert _blas_threads() == {1} and limit.held
    limit.release()
    assert _blas_threads() == {2} and not limit.held
    with pytest.raises(RuntimeError, match="released more often"):
        limit.release()


def test_a_live_session_runs_with_one_blas_thread_and_restores_it(two_blas_threads, toy_bundle):
    session = LiveSession(toy_bundle, LiveConfig(kind="position", unit="mm"), source="tcp", port=0, out_port=0)
    session.start()
    try:
        assert _blas_threads() == {1} and one_blas_thread.held
    finally:
        session.stop()
    session.stop()  # a second stop releases nothing more
    assert _blas_threads() == {2} and not one_blas_thread.held
