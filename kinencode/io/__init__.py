"""Readers and writers, one module per format, each to and from a :class:`~kinencode.trials.TrialSet`.

:func:`read` and :func:`write` pick the format from the file's extension.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from kinencode.io.tidy_csv import read_csv, write_csv
from kinencode.trials import TrialSet

__all__ = ["read", "read_csv", "write", "write_csv"]


def _is_nexus_csv(path: Path) -> bool:
    with path.open(errors="replace") as f:
        first = f.readline().strip().strip(",").lower()
    return first in ("trajectories", "model outputs", "devices")


def read(path: str | Path, **options: Any) -> TrialSet:
    """Read a study in any supported format: tidy CSV, Vicon Nexus CSV, C3D or MATLAB (.mat)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file")
    suffix = "".join(path.suffixes[-2:]).lower() if path.name.lower().endswith(".csv.gz") else path.suffix.lower()
    if suffix == ".csv.gz":
        return read_csv(path, **options)
    if suffix == ".c3d":
        from kinencode.io.c3d import read_c3d

        return read_c3d(path, **options)
    if suffix == ".mat":
        from kinencode.io.mat import read_mat

        return read_mat(path, **options)
    if suffix == ".csv":
        if _is_nexus_csv(path):
            from kinencode.io.nexus import read_nexus

            return read_nexus(path, **options)
        return read_csv(path, **options)
    raise ValueError(f"{path}: unknown format {suffix!r} (readable: .csv, .c3d, .mat)")


def write(trials: TrialSet, path: str | Path, **options: Any) -> Path:
    """Write trials as tidy CSV or C3D, chosen by the extension; atomically."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".csv" or path.name.lower().endswith(".csv.gz"):
        return write_csv(trials, path, **options)
    if suffix == ".c3d":
        from kinencode.io.c3d import write_c3d

        return write_c3d(trials, path, **options)
    raise ValueError(f"{path}: cannot write {suffix!r} (writable: .csv, .c3d)")
