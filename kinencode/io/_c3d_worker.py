"""The process that runs ezc3d for :mod:`kinencode.io.c3d`, so that a file ezc3d hangs or crashes on costs only it.

Run as a script (``python _c3d_worker.py READ_FD WRITE_FD``), not imported as part of kinencode: it needs numpy and
ezc3d only, so it starts in a quarter of a second. It answers one request at a time on a
:class:`multiprocessing.connection.Connection`: a request is ``(path, with_analogs)``, the answer ``("ok", record)``
with plain values and arrays (an ezc3d object does not pickle) or ``("error", "ExceptionName: message")``. It exits
when its request pipe closes, which is also what happens when the reading process dies.
"""

from __future__ import annotations

import sys
from typing import Any

# Half the machine's memory: a corrupt parameter section that asks ezc3d for more fails as a MemoryError in this
# process instead of swapping or waking the OOM killer.
_MEMORY_SHARE = 0.5


def _parameters(c: Any) -> dict[str, dict[str, Any]]:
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


def extract(path: str, with_analogs: bool) -> dict[str, Any]:
    """ezc3d's reading of ``path`` as plain data: header, parameters (group -> name -> value), points, residuals."""
    import ezc3d
    import numpy as np

    c = ezc3d.c3d(path)
    header = c["header"]
    record = {
        "header": {"points": dict(header["points"]), "analogs": dict(header["analogs"])},
        "parameters": _parameters(c),
        "points": np.asarray(c["data"]["points"], dtype=np.float64),
        "residuals": np.asarray(c["data"]["meta_points"]["residuals"], dtype=np.float64),
    }
    if with_analogs:
        record["analogs"] = np.asarray(c["data"]["analogs"], dtype=np.float64)
    return record


def main(read_fd: int, write_fd: int) -> None:
    """Serve requests until the request pipe closes."""
    from multiprocessing.connection import Connection

    try:
        import resource

        import os

        limit = int(_MEMORY_SHARE * os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
        soft, hard = resource.getrlimit(resource.RLIMIT_AS)
        if hard == resource.RLIM_INFINITY or hard > limit:
            resource.setrlimit(resource.RLIMIT_AS, (limit, hard))
    except (ImportError, ValueError, OSError, AttributeError):
        pass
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
            path, with_analogs = requests.recv()
        except (EOFError, OSError):
            return
        try:
            answer = ("ok", extract(path, with_analogs))
        except BaseException as e:  # ezc3d raises RuntimeError, OSError, MemoryError, IndexError... on bad files
            answer = ("error", f"{type(e).__name__}: {e}")
        answers.send(answer)


if __name__ == "__main__":
    # Run as a script, this folder is sys.path[0]: drop it, so that kinencode's c3d.py never shadows a package.
    sys.path.pop(0)
    main(int(sys.argv[1]), int(sys.argv[2]))
