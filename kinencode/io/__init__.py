"""Readers and writers, one module per format, each to and from a :class:`~kinencode.trials.TrialSet`.

:func:`read` and :func:`write` pick the format from the file's extension.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from kinencode.io.atomic import check_parent
from kinencode.io.tidy_csv import read_csv, write_csv
from kinencode.trials import TrialSet
from kinencode.errors import InputError

__all__ = ["check_writable", "read", "read_csv", "write", "write_csv"]


def _is_nexus_csv(path: Path) -> bool:
    # Nexus, like Excel, may start the file with a UTF-8 byte-order mark: "utf-8-sig" drops it.
    with path.open(encoding="utf-8-sig", errors="replace") as f:
        first = f.readline(200).strip().strip(",").strip().lower()
    return first in ("trajectories", "model outputs", "devices")


def read(path: str | Path, **options: Any) -> TrialSet:
    """Read a study in any supported format: tidy CSV, Vicon Nexus CSV, C3D or MATLAB (.mat).

    ``options`` go to the mocap readers (C3D, Nexus CSV: marker, thresholds, frame, ...); the other formats take none.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file")
    suffix = "".join(path.suffixes[-2:]).lower() if path.name.lower().endswith(".csv.gz") else path.suffix.lower()
    if suffix == ".c3d":
        from kinencode.io.c3d import read_c3d

        return read_c3d(path, **options)
    if suffix == ".csv" and _is_nexus_csv(path):
        from kinencode.io.nexus import read_nexus

        return read_nexus(path, **options)
    if suffix not in (".csv", ".csv.gz", ".mat"):
        raise InputError(f"{path}: unknown format {suffix or '(no extension)'!r} (readable: .csv, .csv.gz, .c3d, .mat)")
    if options:
        raise InputError(f"{path}: the option(s) {', '.join(sorted(options))} apply only to motion-capture files "
                         f"(C3D, Nexus CSV); this is a {'MATLAB' if suffix == '.mat' else 'tidy CSV'} study")
    if suffix == ".mat":
        from kinencode.io.mat import read_mat

        return read_mat(path)
    return read_csv(path)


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
