"""Readers and writers, one module per format, each to and from a :class:`~kinencode.trials.TrialSet`.

:func:`read` picks the reader from :data:`READERS`, the table of formats by file-name suffix; :func:`write` picks the
writer from the extension. A new format is its module, a row of the table and a test.
"""

from __future__ import annotations

import dataclasses
import importlib
from collections.abc import Callable
from pathlib import Path
from typing import Any

from kinencode.errors import InputError
from kinencode.io.atomic import check_parent
from kinencode.io.mocap import MocapOptions
from kinencode.io.tidy_csv import read_csv, write_csv
from kinencode.trials import TrialSet

__all__ = ["READERS", "MocapOptions", "Reader", "check_writable", "read", "read_csv", "reader_for", "write",
           "write_csv"]


@dataclasses.dataclass(frozen=True)
class Reader:
    """One format's reader, a row of :data:`READERS`.

    Attributes:
        name: What the format is called in messages ("C3D").
        read: The reader, or its ``"module:function"`` (imported at first use, so that a command that reads CSV
            never imports another format's module). A ``mocap`` reader is called ``read(path, options)`` with a
            :class:`~kinencode.io.mocap.MocapOptions`; any other ``read(path)``, and refuses the options.
        mocap: Whether the file is a motion-capture recording that the options (marker, reach cut, frame...) apply to.
        accepts: For a suffix several formats share (.csv), whether this one reads the file; None: always.
    """

    name: str
    read: str | Callable[..., TrialSet]
    mocap: bool = False
    accepts: Callable[[Path], bool] | None = None

    def function(self) -> Callable[..., TrialSet]:
        """The reader itself (its module imported on the first call)."""
        if callable(self.read):
            return self.read
        module, _, name = self.read.partition(":")
        return getattr(importlib.import_module(module), name)


def _is_nexus_csv(path: Path) -> bool:
    # Nexus, like Excel, may start the file with a UTF-8 byte-order mark: "utf-8-sig" drops it.
    with path.open(encoding="utf-8-sig", errors="replace") as f:
        first = f.readline(200).strip().strip(",").strip().lower()
    return first in ("trajectories", "model outputs", "devices")


READERS: dict[str, tuple[Reader, ...]] = {
    ".csv": (Reader("Vicon Nexus CSV", "kinencode.io.nexus:read_nexus", mocap=True, accepts=_is_nexus_csv),
             Reader("tidy CSV", read_csv)),
    ".csv.gz": (Reader("tidy CSV", read_csv),),
    ".c3d": (Reader("C3D", "kinencode.io.c3d:read_c3d", mocap=True),),
    ".mat": (Reader("MATLAB", "kinencode.io.mat:read_mat"),),
}
"""The readable formats: file-name suffix (lower case) -> its readers, the first that accepts the file reads it."""


def _suffix(path: Path) -> str:
    """The longest suffix of the table that ends the file's name, or the file's own last suffix."""
    name = path.name.lower()
    known = [s for s in READERS if name.endswith(s)]
    return max(known, key=len) if known else path.suffix.lower()


def reader_for(path: str | Path) -> Reader:
    """The row of :data:`READERS` that reads ``path`` (an existing file); InputError for an unknown suffix."""
    path = Path(path)
    suffix = _suffix(path)
    if suffix not in READERS:
        raise InputError(f"{path}: unknown format {suffix or '(no extension)'!r} (readable: {', '.join(READERS)})")
    for reader in READERS[suffix]:
        if reader.accepts is None or reader.accepts(path):
            return reader
    names = ", ".join(r.name for r in READERS[suffix])
    raise InputError(f"{path}: not a {suffix} file kinencode reads ({names})")


def read(path: str | Path, options: MocapOptions | None = None, **keywords: Any) -> TrialSet:
    """Read a study in any format of :data:`READERS`: tidy CSV, Vicon Nexus CSV, C3D or MATLAB (.mat).

    ``options`` (a :class:`~kinencode.io.mocap.MocapOptions`), with any of its fields replaced by ``keywords``
    (marker, thresholds, frame, allow_truncated...), go to the motion-capture readers, and any other keyword to the
    reader itself (C3D: ``timeout``); the other formats refuse them.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file")
    reader = reader_for(path)
    if reader.mocap:
        fields = {f.name for f in dataclasses.fields(MocapOptions)}
        extra = {k: v for k, v in keywords.items() if k not in fields}  # the reader's own (C3D: timeout)
        chosen = MocapOptions.of(options, **{k: v for k, v in keywords.items() if k in fields})
        return reader.function()(path, chosen, **extra)
    given = sorted(set(keywords) | set(options.changed() if options is not None else ()))
    if given:
        raise InputError(f"{path}: the option(s) {', '.join(given)} apply only to motion-capture files "
                         f"(C3D, Nexus CSV); this is a {reader.name} study")
    return reader.function()(path)


def check_writable(path: str | Path, n_trials: int | None = None) -> Path:
    """What :func:`write` checks before it writes ``n_trials`` trials (when known) to ``path``: a type it writes, a
    CSV name that is no folder, one trial per .c3d file, and that the folder holding ``path`` exists. For a caller to
    check before long work; raises :class:`InputError` or :class:`FileNotFoundError` naming the path."""
    path = Path(path)
    name = path.name.lower()
    if not (name.endswith((".csv", ".csv.gz", ".c3d")) or path.suffix == "" or path.is_dir()):
        raise InputError(f"{path}: cannot write {path.suffix!r} (writable: .csv, .csv.gz, .c3d, or a folder of .c3d "
                         f"files)")
    if name.endswith((".csv", ".csv.gz")) and path.is_dir():
        raise InputError(f"{path}: is a folder; name a .csv file")
    if n_trials is not None:
        from kinencode.io.c3d import check_c3d_target

        check_c3d_target(path, n_trials)
    check_parent(path)
    return path


def write(trials: TrialSet, path: str | Path, **options: Any) -> Path:
    """Write trials atomically: tidy CSV (.csv, .csv.gz), C3D (.c3d), or a folder of C3D files (one per trial)."""
    path = check_writable(path, len(trials))
    if path.name.lower().endswith((".csv", ".csv.gz")):
        return write_csv(trials, path, **options)
    from kinencode.io.c3d import write_c3d

    return write_c3d(trials, path, **options)
