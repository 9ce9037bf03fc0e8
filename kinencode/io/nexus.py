"""Vicon Nexus CSV exports: the ``Trajectories`` block -> the wrist marker's reach(es) as trials [m, m/s, s].

The block is: a ``Trajectories`` line, a line with the rate [Hz], a line with ``Subject:Marker`` names every third
column (from the third), a ``Frame,Sub Frame,X,Y,Z,...`` line, a units line (``mm``), then one line per frame
until a blank line or the end. Empty cells are gaps. Other blocks (``Devices``, ``Model Outputs``, ...) before or
after are skipped. Options, gap filling and segmentation are those of :func:`kinencode.io.c3d.read_c3d` (see
:mod:`kinencode.io.mocap`); ``first_frame`` metadata is the file's ``Frame`` number minus 1 (0-based, like C3D).
``frame="lab"`` (the default) moves each reach into the lab frame as :func:`read_c3d` does (the table assumed 5 cm
below the wrist's start); ``frame="file"`` keeps the file's coordinates. A Nexus export has nowhere to say its
frame, so a file written by :func:`write_nexus` is transformed like any other (read it with ``frame="file"`` to
get the written coordinates back).
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

import numpy as np

from kinencode.errors import InputError
from kinencode.io import mocap
from kinencode.io.atomic import atomic_write
from kinencode.trials import Trial, TrialSet

__all__ = ["read_nexus", "write_nexus"]

_BLOCKS = ("trajectories", "devices", "model outputs", "joints", "segments")


def _blank(row: list[str]) -> bool:
    return all(not c.strip() for c in row)


def read_nexus(path: str | Path, options: mocap.MocapOptions | None = None, **keywords: Any) -> TrialSet:
    """Read a Vicon Nexus CSV export as trials [m, m/s, s] (speeds in m/s); ``options`` and ``keywords`` as
    :func:`~kinencode.io.c3d.read_c3d`'s (``events`` excepted: an export has none; ``allow_truncated`` has nothing
    to check: an export does not say how many frames it holds)."""
    path = Path(path)
    o = mocap.MocapOptions.of(options, **keywords)
    mocap.check_frame(o.frame, o.up, path)
    if o.events is not None:
        raise InputError(f"{path}: a Nexus CSV export has no event block to cut by; use segment=True or a C3D file")
    # "utf-8-sig": a Nexus export may start with a byte-order mark; newline="": CRLF line ends read like LF.
    try:
        with path.open(newline="", encoding="utf-8-sig", errors="replace") as f:
            rows = list(csv.reader(f))
    except csv.Error as e:
        raise InputError(f"{path}: not a readable CSV file ({e})") from None
    start = next((i for i, r in enumerate(rows) if r and r[0].strip().lower() == "trajectories"), None)
    if start is None:
        raise InputError(f"{path}: no 'Trajectories' block (blocks found: "
                         f"{', '.join(r[0].strip() for r in rows if r and r[0].strip().lower() in _BLOCKS) or 'none'})")
    if len(rows) < start + 5:
        raise InputError(f"{path}: the Trajectories block at line {start + 1} is truncated (needs rate, names, header, "
                         "units)")
    try:
        rate = float(rows[start + 1][0])
    except (ValueError, IndexError):
        raise InputError(f"{path}: line {start + 2}: expected the rate in Hz, "
                         f"got {','.join(rows[start + 1])!r}") from None
    if not (np.isfinite(rate) and rate > 0):
        raise InputError(f"{path}: line {start + 2}: the rate must be a positive number of Hz, got {rate:g}")
    names_row, header, units_row = rows[start + 2], rows[start + 3], rows[start + 4]
    if len(header) < 2 or header[0].strip().lower() != "frame":
        raise InputError(f"{path}: line {start + 4}: expected 'Frame,Sub Frame,X,Y,Z,...', got "
                         f"{','.join(header[:5])!r}")
    labels, cols = [], []
    for j in range(2, len(names_row)):
        if names_row[j].strip():
            labels.append(names_row[j].strip())
            cols.append(j)
    if not labels:
        raise InputError(f"{path}: line {start + 3}: no marker names in the Trajectories block")
    units = {units_row[j + k].strip() for j in cols for k in range(3) if j + k < len(units_row)
             and units_row[j + k].strip()}
    if len(units) > 1:
        raise InputError(f"{path}: line {start + 5}: mixed position units {sorted(units)}")
    unit = units.pop() if units else "mm"
    data_rows = []
    for i in range(start + 5, len(rows)):
        r = rows[i]
        if _blank(r):
            break
        data_rows.append((i + 1, r))
    if not data_rows:
        raise InputError(f"{path}: the Trajectories block has no frames")
    n_frames = len(data_rows)
    points = np.full((len(labels), n_frames, 3), np.nan)
    frames = np.empty(n_frames, dtype=np.int64)
    for t, (lineno, r) in enumerate(data_rows):
        try:
            frames[t] = int(float(r[0]))
        except (ValueError, IndexError, OverflowError):
            raise InputError(f"{path}: line {lineno}: frame number {r[0] if r else ''!r} is not a number") from None
        for m, j in enumerate(cols):
            cells = [r[j + k].strip() if j + k < len(r) else "" for k in range(3)]
            if all(cells):
                try:
                    points[m, t] = [float(c) for c in cells]
                except ValueError:
                    raise InputError(f"{path}: line {lineno}: marker {labels[m]}: not a number in {cells}") from None
                if np.isinf(points[m, t]).any():
                    raise InputError(f"{path}: line {lineno}: marker {labels[m]}: an infinite coordinate in {cells}")
    if n_frames > 1 and np.any(np.diff(frames) != 1):
        bad = int(np.flatnonzero(np.diff(frames) != 1)[0]) + 1
        raise InputError(f"{path}: line {data_rows[bad][0]}: frame {frames[bad]} does not follow frame "
                         f"{frames[bad - 1]}")
    trials = mocap.trials_from_points(labels, points, unit, rate, path, o, stem=path.stem,
                                      frame_offset=int(frames[0]) - 1)
    return TrialSet(trials, name=path.stem)


def write_nexus(trial: Trial, path: str | Path, *, marker: str = "WRIST", units: str = "mm") -> Path:
    """Write one trial as a Vicon Nexus CSV ``Trajectories`` block [positions in ``units``], atomically."""
    key = units.strip().lower()
    if key not in mocap.TO_METRES:
        raise InputError(f"{path}: unknown position unit {units!r} (known: {', '.join(mocap.TO_METRES)})")
    scale = 1.0 / mocap.TO_METRES[key]
    name = f"{trial.participant}:{marker}" if trial.participant else marker
    first = int(trial.metadata.get("first_frame", 0)) + 1
    with atomic_write(path, "w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(["Trajectories"])
        w.writerow([repr(1.0 / trial.dt)])
        w.writerow(["", "", name, "", ""])
        w.writerow(["Frame", "Sub Frame", "X", "Y", "Z"])
        w.writerow(["", "", units, units, units])
        for i, p in enumerate(trial.position * scale):
            w.writerow([first + i, 0] + [repr(float(x)) for x in p])
        w.writerow([])
    return Path(path)
