"""The process in which :mod:`kinencode.io.isolated` runs the readers' native libraries (ezc3d, scipy, h5py).

Run as a script (``python isolated_worker.py READ_FD WRITE_FD PARENT_PID``). It answers one request at a time on a
:class:`multiprocessing.connection.Connection`: a request is ``(task, path as given, absolute path, the caller's
folder, options)``, the answer
``("ok", value)`` with plain values and arrays, ``("input", message)`` for a file the task cannot read (the message
names the shown path), or ``("error", traceback)`` for anything else, a bug. It exits when its request pipe
closes, which is also what happens when the reading process dies. The C3D task needs numpy and ezc3d only, so the
process starts in a quarter of a second; the MATLAB tasks import kinencode's reader at their first use.
"""

from __future__ import annotations

import sys
from typing import Any

# Half the machine's memory: a corrupt file that asks a library for more fails as a MemoryError in this process
# instead of swapping or waking the OOM killer.
_MEMORY_SHARE = 0.5


class _Unreadable(Exception):
    """The task's library refused the file; the message is the answer's."""


def _c3d_parameters(c: Any) -> dict[str, dict[str, Any]]:
    out: dict[str, dict[str, Any]] = {}
    for group in c["parameters"]:
        if group == "__METADATA__":
            continue
        out[group] = {}
        for name, entry in c["parameters"][group].items():
            if name != "__METADATA__" and isinstance(entry, dict) and "value" in entry:
                value = entry["value"]
                out[group][name] = list(value) if isinstance(value, list) else value
    return out


def _one_line(message: str) -> str:
    # ezc3d's messages end with advice about its C++ options, which a kinencode user cannot set.
    message = " ".join(message.split())
    for advice in (" If you want to ignore this error, set ignoreBadFormatting to true", ": iostream error"):
        message = message.replace(advice, "")
    return message


def c3d(path: str, shown: str, with_analogs: bool = False) -> dict[str, Any]:
    """ezc3d's reading of ``path`` as plain data: header, parameters (group -> name -> value), points, residuals."""
    import ezc3d
    import numpy as np

    try:
        c = ezc3d.c3d(path)
    except Exception as e:  # ezc3d raises RuntimeError, OSError, ValueError, IndexError... on bad files
        raise _Unreadable(f"{shown}: not a readable C3D file (ezc3d: {type(e).__name__}: {_one_line(str(e))})") from None
    header = c["header"]
    record = {
        "header": {"points": dict(header["points"]), "analogs": dict(header["analogs"])},
        "parameters": _c3d_parameters(c),
        "points": np.asarray(c["data"]["points"], dtype=np.float64),
        "residuals": np.asarray(c["data"]["meta_points"]["residuals"], dtype=np.float64),
    }
    if with_analogs:
        record["analogs"] = np.asarray(c["data"]["analogs"], dtype=np.float64)
    return record


def mat(path: str, shown: str) -> dict[str, list[dict[str, Any]]]:
    """The trial records of a MATLAB file (v5 through scipy, v7.3 through h5py), as :mod:`kinencode.io.mat` reads them."""
    from pathlib import Path

    from kinencode.errors import InputError
    from kinencode.io import mat as reader

    try:
        return reader.load_records(Path(path))
    except InputError as e:
        raise _Unreadable(str(e)) from None


TASKS = {"c3d": c3d, "mat": mat}


def _limit_memory() -> None:
    try:
        import os
        import resource

        limit = int(_MEMORY_SHARE * os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
        soft, hard = resource.getrlimit(resource.RLIMIT_AS)
        if hard == resource.RLIM_INFINITY or hard > limit:
            resource.setrlimit(resource.RLIMIT_AS, (limit, hard))
    except (ImportError, ValueError, OSError, AttributeError):
        pass


def _die_with(parent: int) -> None:
    # A caller killed outright (SIGKILL) closes the request pipe, which ends the loop below, but not a read that
    # ezc3d is looping in: on Linux the kernel kills this process with its parent.
    import os
    import signal

    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass
    if os.getppid() != parent:  # the parent died before prctl took effect
        raise SystemExit(0)


def main(read_fd: int, write_fd: int, parent: int) -> None:
    """Serve requests until the request pipe closes."""
    import os
    import traceback
    from multiprocessing.connection import Connection

    _die_with(parent)
    _limit_memory()
    requests, answers = Connection(read_fd, writable=False), Connection(write_fd, readable=False)
    try:
        import ezc3d  # noqa: F401  (fail at start, once, rather than at each request)
        import numpy  # noqa: F401
    except Exception as e:
        answers.send(("error", f"{type(e).__name__}: {e}"))
        return
    answers.send(("ready", None))
    while True:
        try:
            task, shown, absolute, cwd, options = requests.recv()
        except (EOFError, OSError):
            return
        try:
            # Work in the caller's folder, so that the path it gave (and names in messages) means the same file here.
            try:
                os.chdir(cwd)
                path = shown
            except OSError:
                path = absolute
            answer = ("ok", TASKS[task](path, shown, **options))
        except _Unreadable as e:
            answer = ("input", str(e))
        except MemoryError:
            answer = ("input", f"{shown}: not readable: it asks for more memory than this machine has (corrupt?)")
        except BaseException:
            answer = ("error", traceback.format_exc())
        answers.send(answer)


if __name__ == "__main__":
    # Run as a script, this folder is sys.path[0]: drop it, so that kinencode's c3d.py never shadows a package.
    sys.path.pop(0)
    main(int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3]))
