"""Native readers (ezc3d, scipy.io, h5py) run in a process of their own, with a time limit.

ezc3d loops for ever on some corrupt C3D parameter sections, and scipy.io.loadmat can crash on a damaged MAT file
(a segmentation fault, found by the fuzz test). In the caller's process either would hang or kill the command with
no message; in :mod:`kinencode.io.isolated_worker` it costs a timeout or a restart, and the caller gets one
:class:`~kinencode.errors.InputError` naming the file. The process is started at first use and reused, so a read
costs the transfer of its arrays (milliseconds), not a new interpreter; requests are serialised by one lock, so
threads may share it, and a forked child starts its own.
"""

from __future__ import annotations

import atexit
import contextlib
import os
import signal
import subprocess
import sys
import threading
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

from kinencode.errors import InputError

__all__ = ["READ_TIMEOUT_S", "run"]

READ_TIMEOUT_S = 5.0
"""Time a native reader gets for one file [s], plus 1 s per 10 MB; past it the file is called unreadable."""

_STARTUP_TIMEOUT_S = 60.0
_WORKER = Path(__file__).with_name("isolated_worker.py")


class _ReaderProcess:
    """One worker process, started at first use and reused; replaced after it hangs or dies on a file."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._proc: subprocess.Popen | None = None
        self._pid = 0
        self._requests: Connection | None = None
        self._answers: Connection | None = None

    def _start(self) -> None:
        req_r, req_w = os.pipe()
        ans_r, ans_w = os.pipe()
        try:
            proc = subprocess.Popen([sys.executable, str(_WORKER), str(req_r), str(ans_w), str(os.getpid())],
                                    pass_fds=(req_r, ans_w),
                                    stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        except BaseException:
            for fd in (req_w, ans_r):
                os.close(fd)
            raise
        finally:
            os.close(req_r)
            os.close(ans_w)
        self._proc, self._pid = proc, os.getpid()
        self._requests, self._answers = Connection(req_w, readable=False), Connection(ans_r, writable=False)
        try:
            if not self._answers.poll(_STARTUP_TIMEOUT_S):
                raise RuntimeError(f"the reader process did not start within {_STARTUP_TIMEOUT_S:g} s")
            kind, detail = self._answers.recv()
        except (EOFError, OSError):
            kind, detail = "error", f"it exited with status {proc.wait()}"
        except BaseException:
            self._stop()
            raise
        if kind != "ready":
            self._stop()
            raise RuntimeError(f"the reader process ({_WORKER}) could not start: {detail}")

    def _stop(self) -> int | None:
        proc, self._proc = self._proc, None
        for conn in (self._requests, self._answers):
            if conn is not None:
                conn.close()
        self._requests = self._answers = None
        if proc is None:
            return None
        if proc.poll() is None:
            proc.kill()
        return proc.wait()

    def run(self, task: str, path: Path, options: dict[str, Any], timeout: float, what: str, library: str) -> Any:
        """The worker's answer to ``task`` on ``path``, or an InputError naming the file."""
        with self._lock:
            if self._pid != os.getpid():  # a fork inherited its parent's process: never share it
                self._proc = self._requests = self._answers = None
            if self._proc is None or self._proc.poll() is not None:
                self._stop()
                self._start()
            try:
                self._requests.send((task, str(path), str(path.absolute()), os.getcwd(), options))
                if self._answers.poll(timeout):
                    kind, detail = self._answers.recv()
                    if kind == "ok":
                        return detail
                    if kind == "input":
                        raise InputError(detail)
                    raise RuntimeError(f"the {what} reader failed on {path} in its process:\n{detail}")
            except (EOFError, OSError):
                status = self._stop()
                raise InputError(f"{path}: not a readable {what} file: {library} crashed reading it "
                                 f"({_describe_exit(status)})") from None
            self._stop()
            raise InputError(f"{path}: not a readable {what} file: {library} did not finish reading it in "
                             f"{timeout:g} s (a corrupt or truncated file?)")

    def close(self) -> None:
        """Stop the process (at exit; the next read starts a new one)."""
        with self._lock:
            if self._pid == os.getpid():
                self._stop()


def _describe_exit(status: int | None) -> str:
    if status is not None and status < 0:
        with contextlib.suppress(ValueError):
            return f"killed by {signal.Signals(-status).name}"
    return f"exit status {status}"


_PROCESS = _ReaderProcess()
atexit.register(_PROCESS.close)


def run(task: str, path: Path, *, what: str, library: str, timeout: float | None = None, **options: Any) -> Any:
    """Run ``task`` on ``path`` in the reader process within ``timeout`` [s] (default :data:`READ_TIMEOUT_S` plus
    1 s per 10 MB); a hang, a crash or an unreadable file is one InputError naming it. ``task`` is a format module's
    ``"module:function"`` (called with the path and ``options``), or ``"c3d"`` (:mod:`kinencode.io.isolated_worker`).
    """
    if timeout is None:
        timeout = READ_TIMEOUT_S + path.stat().st_size / 10e6
    return _PROCESS.run(task, path, options, timeout, what, library)
