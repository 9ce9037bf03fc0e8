"""The process in which :mod:`kinencode.io.isolated` runs the readers' native libraries (ezc3d, scipy, h5py).

Run as a script (``python isolated_worker.py READ_FD WRITE_FD PARENT_PID``). It answers one request at a time on a
:class:`multiprocessing.connection.Connection`: a request is ``(task, path as given, absolute path, the caller's
folder, options)``, the answer ``("ok", value)`` with plain values and arrays, ``("input", message)`` for a file
the task cannot read (the message names the shown path), or ``("error", traceback)`` for anything else, a bug.
A task is ``"module:function"``, named by the format's reader (its module; :data:`kinencode.io.READERS` lists the
formats), imported at its first use and called as ``function(path)``; an :class:`~kinencode.errors.InputError` it
raises is the file's fault. The one task without a module, ``"c3d"``, is this module's :func:`c3d`: it needs numpy
and ezc3d only, so that a C3D read never waits for kinencode's imports here (measured on a loaded machine:
numpy and ezc3d 0.35-0.5 s, then ``kinencode.io.c3d`` 1.3-2.1 s more). The process exits when its
request pipe closes, which is also what happens when the reading process dies.
"""

from __future__ import annotations

import struct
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


def _section_frames(section: bytes, order: str, dec: bool) -> int | None:
    """POINT:FRAMES of a C3D parameter section (after its 4-byte head), or None when it is absent or unreadable
    (or a DEC float, which is no IEEE float)."""
    groups: dict[int, str] = {}
    params: list[tuple[int, str, int]] = []
    pos = 0
    while pos + 2 <= len(section) and section[pos] != 0:
        n, gid = abs(struct.unpack_from("b", section, pos)[0]), struct.unpack_from("b", section, pos + 1)[0]
        name = section[pos + 2:pos + 2 + n].decode("ascii", "replace").strip().upper()
        after = pos + 2 + n
        (step,) = struct.unpack_from(order + "h", section, after)
        if gid < 0:
            groups[-gid] = name
        else:
            params.append((gid, name, after + 2))
        if step <= 0:
            break
        pos = after + step
    for gid, name, at in params:
        if name == "FRAMES" and groups.get(gid) == "POINT":
            kind, n_dims = struct.unpack_from("bB", section, at)
            at += 2 + n_dims
            codes = {1: "B", 2: "H"} if dec else {1: "B", 2: "H", 4: "f"}  # 16-bit counts above 32767: unsigned
            return int(struct.unpack_from(order + codes[kind], section, at)[0]) if kind in codes else None
    return None


def promised_frames(path: str) -> int | None:
    """The point frames a C3D file says it holds: the header's first-to-last count, or POINT:FRAMES when smaller
    (a header count some systems never update); None when neither can be read.

    By hand, 40 lines of the C3D layout: ezc3d rewrites both counts to the frames it read, and stops without a word
    at the end of a data section cut short.
    """
    try:
        with open(path, "rb") as f:
            head = f.read(512)
            f.seek((head[0] - 1) * 512)
            section = f.read(4 + 255 * 512)
        processor = section[3] - 83  # 1 Intel, 2 DEC, 3 MIPS (big-endian)
        order = ">" if processor == 3 else "<"
        first, last = struct.unpack_from(order + "HH", head, 6)
        counts = [last - first + 1] if last >= first >= 1 else []
        frames = _section_frames(section[4:4 + max(section[2], 1) * 512 - 4], order, dec=processor == 2)
        if frames is not None and frames > 0:
            counts.append(frames)
    except (OSError, IndexError, KeyError, ValueError, struct.error, OverflowError):
        return None
    return min(counts) if counts else None


def c3d(path: str, shown: str, with_analogs: bool = False) -> dict[str, Any]:
    """ezc3d's reading of ``path`` as plain data: header, parameters (group -> name -> value), points, residuals,
    and the point frames the file promised (:func:`promised_frames`)."""
    import ezc3d
    import numpy as np

    try:
        c = ezc3d.c3d(path)
    except Exception as e:  # ezc3d raises RuntimeError, OSError, ValueError, IndexError... on bad files
        raise _Unreadable(f"{shown}: not a readable C3D file "
                          f"(ezc3d: {type(e).__name__}: {_one_line(str(e))})") from None
    header = c["header"]
    record = {
        "header": {"points": dict(header["points"]), "analogs": dict(header["analogs"])},
        "parameters": _c3d_parameters(c),
        "points": np.asarray(c["data"]["points"], dtype=np.float64),
        "residuals": np.asarray(c["data"]["meta_points"]["residuals"], dtype=np.float64),
        "promised_frames": promised_frames(path),
    }
    if with_analogs:
        record["analogs"] = np.asarray(c["data"]["analogs"], dtype=np.float64)
    return record


_TASKS: dict[str, Any] = {"c3d": c3d}
"""Tasks resolved so far, by name ("c3d", or "module:function" once imported)."""


def _task(name: str) -> Any:
    """The function a request names: this module's ``c3d``, or ``module:function`` imported at first use."""
    if name not in _TASKS:
        import importlib

        module, _, function = name.partition(":")
        if not function:
            raise KeyError(f"unknown task {name!r}: expected 'module:function'")
        _TASKS[name] = getattr(importlib.import_module(module), function)
    return _TASKS[name]


def _is_input_error(e: BaseException) -> bool:
    # kinencode's InputError can only have been raised by a task that imported kinencode: look it up, not import it.
    errors = sys.modules.get("kinencode.errors")
    return errors is not None and isinstance(e, errors.InputError)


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
            fn = _task(task)
            answer = ("ok", fn(path, shown, **options) if fn is c3d else fn(path, **options))
        except _Unreadable as e:
            answer = ("input", str(e))
        except MemoryError:
            answer = ("input", f"{shown}: not readable: it asks for more memory than this machine has (corrupt?)")
        except BaseException as e:
            answer = ("input", str(e)) if _is_input_error(e) else ("error", traceback.format_exc())
        answers.send(answer)


if __name__ == "__main__":
    # Run as a script, this folder is sys.path[0]: drop it, so that kinencode's c3d.py never shadows a package.
    sys.path.pop(0)
    main(int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3]))
