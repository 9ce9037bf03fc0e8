"""C3D motion-capture files (via ezc3d): one recording -> the wrist marker's reach(es) as trials [m, m/s, s].

Reading: units from ``POINT:UNITS`` (mm, cm or m; mm when absent), rate from ``POINT:RATE``; only the point data is
read. Marker lookup, gaps, the reach cut (by speed, or by ``events=`` labels of the ``EVENT`` group) and the frame
(``frame="lab"``, the default, or ``"file"``) follow :mod:`kinencode.io.mocap` (its :class:`~kinencode.io.mocap.
MocapOptions`); ``first_frame`` metadata is the cut's first frame, 0-based. ezc3d runs in a reused process of its
own (:mod:`kinencode.io.isolated`) under a time limit; every failure is one :class:`~kinencode.errors.InputError`
naming the file. A file that holds fewer frames than it promises (its header, or ``POINT:FRAMES`` when smaller) is
refused, naming both counts, unless ``allow_truncated``: then its frames are read with an
:class:`~kinencode.errors.InputWarning` naming both.

Writing: one trial per file, one point ``Participant:MARKER`` in ``units`` at ``POINT:RATE = 1/dt``; per-sample extras
(``c``, ``eps``...) as analog channels at the point rate (:func:`read_c3d_analogs`), the label in ``KINENCODE:LABEL``,
the frame in ``KINENCODE:FRAME``.

The full rules (missing points, events, analog scaling): docs/design.md, "C3D files"; truncated files:
docs/readers.md.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from kinencode.errors import InputError, InputWarning
from kinencode.io import isolated, mocap
from kinencode.io.atomic import atomic_path, check_parent
from kinencode.trials import Trial, TrialSet

__all__ = ["check_c3d_target", "read_c3d", "read_c3d_analogs", "write_c3d"]

_BLOCK = 512


def _cheap_checks(path: Path) -> None:
    """Refuse only what no C3D reader could read: a file shorter than its header, or without the C3D signature."""
    size = path.stat().st_size
    if size == 0:
        raise InputError(f"{path}: not a readable C3D file: the file is empty")
    if size < _BLOCK:
        raise InputError(f"{path}: not a readable C3D file: {size} bytes, shorter than the 512-byte header "
                         "(truncated?)")
    with path.open("rb") as f:
        head = f.read(2)
    if head[1] != 0x50:
        raise InputError(f"{path}: not a readable C3D file: bad header signature (byte 2 is {head[1]:#04x}, expected "
                         "0x50)")


def _load(path: Path, *, with_analogs: bool = False, timeout: float | None = None) -> dict[str, Any]:
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file")
    _cheap_checks(path)
    return isolated.run("c3d", path, what="C3D", library="ezc3d", timeout=timeout, with_analogs=with_analogs)


def _param(c: dict[str, Any], group: str, name: str, default: Any = None) -> Any:
    return c["parameters"].get(group, {}).get(name, default)


def _strings(c: dict[str, Any], group: str, name: str) -> list[str]:
    value = _param(c, group, name, [])
    return [str(v) for v in value] if isinstance(value, (list, tuple)) else []


def _number(c: dict[str, Any], group: str, name: str, default: float) -> float:
    """The first number of a numeric parameter, or ``default`` when it is absent, empty or not numeric."""
    value = _param(c, group, name, None)
    try:
        a = np.ravel(np.asarray(value, dtype=np.float64))
    except (TypeError, ValueError):
        return default
    return float(a[0]) if a.size else default


def _check_whole(c: dict[str, Any], path: Path, allow_truncated: bool) -> None:
    """Refuse a recording cut short (fewer point frames than promised), or with ``allow_truncated`` warn of it."""
    promised, held = c.get("promised_frames"), c["points"].shape[2] if c["points"].ndim == 3 else 0
    if promised is None or held >= promised:
        return
    if not allow_truncated:
        raise InputError(f"{path}: truncated: the file promises {promised} frames but holds {held} (an interrupted "
                         f"copy?); --allow-truncated (allow_truncated=True) reads the {held} it holds")
    warnings.warn(f"{path}: truncated: the file promises {promised} frames but holds {held}; reading the {held}",
                  InputWarning, stacklevel=3)


def read_c3d(path: str | Path, options: mocap.MocapOptions | None = None, *, timeout: float | None = None,
             **keywords: Any) -> TrialSet:
    """Read a C3D recording as trials [m, m/s, s]: the main reach of the marker (speeds in m/s), or all reaches.

    ``options`` (:class:`~kinencode.io.mocap.MocapOptions`), with any of its fields replaced by ``keywords``:
    ``marker`` is a name with or without subject prefix, or several names (their centroid). ``segment=False``
    keeps the whole recording; ``events`` cuts by a (start, stop) pair of event labels instead of the speed.
    ``frame="lab"`` (default) expresses each reach in the lab frame: z = the file's vertical axis ``up`` (Vicon:
    ``"z"``), y = the horizontal direction from the reach's start to its end, x = y x z, and the start moved to
    ``lab.START_POSITION`` -- the table is assumed to be 5 cm below the wrist's start. Rigid (rotation +
    translation); ``p_lab = R @ p_file + o`` with R, o in the ``lab_rotation`` / ``lab_offset`` metadata.
    ``frame="file"`` keeps the file's coordinates (in metres). ``timeout`` [s] bounds ezc3d's reading (default
    :data:`kinencode.io.isolated.READ_TIMEOUT_S` plus 1 s per 10 MB).
    """
    path = Path(path)
    o = mocap.MocapOptions.of(options, **keywords)
    mocap.check_frame(o.frame, o.up, path)
    c = _load(path, timeout=timeout)
    _check_whole(c, path, o.allow_truncated)
    labels = [str(s) for s in _strings(c, "POINT", "LABELS")]
    pts = c["points"]  # (4, n, T)
    n = pts.shape[1] if pts.ndim == 3 else 0
    labels = labels[:n] + [f"point{i}" for i in range(len(labels), n)]
    points = np.transpose(pts[:3], (1, 2, 0)).copy() if n else np.zeros((0, 0, 3))
    if n:
        points[c["residuals"][0] < 0] = np.nan
        points[np.all(points == 0.0, axis=2)] = np.nan
    units_v = _strings(c, "POINT", "UNITS")
    unit = str(units_v[0]).strip() if units_v else "mm"
    rate = _number(c, "POINT", "RATE", float(c["header"]["points"]["frame_rate"]))
    if not (np.isfinite(rate) and rate > 0):
        raise InputError(f"{path}: not a usable C3D file: the point rate (POINT:RATE) is {rate:g} Hz")
    first = int(c["header"]["points"]["first_frame"])
    if o.label is None:
        stored = _number(c, "KINENCODE", "LABEL", -1.0)
        if stored in (0.0, 1.0):
            o = dataclasses.replace(o, label=int(stored))
    event_frames = None if o.events is None else _event_cuts(c, o, rate, first, points.shape[1], path)
    if n == 0 or points.shape[1] == 0:
        what = "no points" if n == 0 else f"{n} points but no frames"
        raise InputError(f"{path}: {what} in the file (no marker {o.marker!r} to read)")
    stored_frame = _strings(c, "KINENCODE", "FRAME")
    file_frame = str(stored_frame[0]).strip().lower() if stored_frame else None
    trials = mocap.trials_from_points(labels, points, unit, rate, path, o, stem=path.stem, event_frames=event_frames,
                                      frame_offset=first, file_frame=file_frame)
    return TrialSet(trials, name=path.stem)


def _event_cuts(c: dict[str, Any], o: mocap.MocapOptions, rate: float, first: int, n_frames: int,
                path: Path) -> list[tuple[int, int]]:
    """The (start, stop) frame pairs of ``o.events`` in the ``EVENT`` group (only the first unless all_reaches)."""
    ev_labels = [str(s) for s in _strings(c, "EVENT", "LABELS")]
    times = np.asarray(_param(c, "EVENT", "TIMES", np.zeros((2, 0))), dtype=np.float64)
    if times.size % 2 or not np.all(np.isfinite(times)):
        raise InputError(f"{path}: not a usable C3D file: EVENT:TIMES is not a finite 2 x n array")
    seconds = times.reshape(2, -1)
    seconds = seconds[0] * 60.0 + seconds[1]
    frames = [int(round(t * rate)) - first for t in seconds[: len(ev_labels)]]
    event_frames = mocap.cut_by_events(ev_labels, frames, tuple(o.events), n_frames, path)
    return event_frames if o.all_reaches else event_frames[:1]


def read_c3d_analogs(path: str | Path, *, timeout: float | None = None) -> tuple[float, dict[str, np.ndarray]]:
    """(analog rate [Hz], {channel label: samples}) of a C3D file, e.g. the per-sample extras :func:`write_c3d` adds."""
    path = Path(path)
    c = _load(path, with_analogs=True, timeout=timeout)
    labels = [str(s).strip() for s in _strings(c, "ANALOG", "LABELS")]
    data = c["analogs"]
    rate = _number(c, "ANALOG", "RATE", 0.0) if labels else 0.0
    return rate, {lab: data[0, i].copy() for i, lab in enumerate(labels[: data.shape[1]])}


def _fits_uint16(x: Any) -> bool:
    return isinstance(x, (int, np.integer)) and 0 <= int(x) < 65535


def check_c3d_target(path: Path, n_trials: int) -> None:
    """A C3D file holds one recording: ``n_trials`` > 1 need a folder, not a .c3d path."""
    if n_trials > 1 and path.suffix.lower() == ".c3d":
        raise InputError(f"{path}: a C3D file holds one recording; {n_trials} trials need a folder, not a .c3d path")


def write_c3d(
    trials: TrialSet | Sequence[Trial] | Trial,
    path: str | Path,
    *,
    marker: str = "WRIST",
    extras: dict[str, dict[str, np.ndarray]] | None = None,
    units: str = "mm",
) -> Path:
    """Write each trial as one C3D file [positions in ``units``], atomically; returns the file (or the folder).

    One trial: ``path`` is the file (or an existing folder, then ``{trial id}.c3d`` inside). Several trials:
    ``path`` must be a folder (``{trial id}.c3d`` each); a ``.c3d`` path raises. ``extras[trial_id][name]`` adds
    per-sample analog channels. Nothing is written if any trial fails.
    """
    import ezc3d

    items = [trials] if isinstance(trials, Trial) else list(trials)
    path = Path(path)
    if not items:
        raise InputError(f"{path}: nothing to write (no trials)")
    if units.strip().lower() not in mocap.TO_METRES:
        raise InputError(f"{path}: unknown position unit {units!r} (known: {', '.join(mocap.TO_METRES)})")
    if ":" in marker or not marker.strip():
        raise InputError(f"{path}: marker name {marker!r} must be non-empty and without a subject prefix")
    check_c3d_target(path, len(items))
    as_folder = len(items) > 1 or path.is_dir() or path.suffix.lower() != ".c3d"
    targets = []
    for t in items:
        if as_folder:
            if not t.id or any(ch in t.id for ch in "/\\\0") or t.id in (".", ".."):
                raise InputError(f"{path}: trial {t.id!r}: id is not usable as a file name")
            targets.append(path / f"{t.id}.c3d")
        else:
            targets.append(path)
        ex = (extras or {}).get(t.id, {})
        for k, v in ex.items():
            if np.shape(v) != (t.n_samples,):
                raise InputError(f"{path}: trial {t.id}: extra {k!r} has shape {np.shape(v)}, expected "
                                 f"({t.n_samples},)")
            if len(k.strip()) == 0 or len(k) > 255:
                raise InputError(f"{path}: trial {t.id}: extra name {k!r} is not a valid channel label")
    scale = 1.0 / mocap.TO_METRES[units.strip().lower()]
    created = as_folder and not path.exists()
    if created:
        check_parent(path)
        path.mkdir()  # the output folder itself (one level); removed again if a write fails
    try:
        with contextlib.ExitStack() as stack:
            for t, target in zip(items, targets):
                tmp = stack.enter_context(atomic_path(target))
                c = ezc3d.c3d()
                rate = 1.0 / t.dt
                name = f"{t.participant}:{marker}" if t.participant else marker
                c["parameters"]["POINT"]["RATE"]["value"] = [rate]
                c["parameters"]["POINT"]["LABELS"]["value"] = [name]
                c["parameters"]["POINT"]["UNITS"]["value"] = [units.strip()]
                pts = np.ones((4, 1, t.n_samples))
                pts[:3, 0, :] = (t.position * scale).T
                c["data"]["points"] = pts
                ex = (extras or {}).get(t.id, {})
                if ex:
                    c["parameters"]["ANALOG"]["RATE"]["value"] = [rate]
                    c["parameters"]["ANALOG"]["LABELS"]["value"] = list(ex)
                    c["parameters"]["ANALOG"]["UNITS"]["value"] = [""] * len(ex)
                    c["data"]["analogs"] = np.stack([np.asarray(v, np.float64) for v in ex.values()])[None]
                c.add_parameter("KINENCODE", "LABEL", [-1 if t.label is None else int(t.label)])
                c.add_parameter("KINENCODE", "FRAME", ["file" if t.metadata.get("frame") == "file" else "lab"])
                ff = t.metadata.get("first_frame", 0)
                fits = _fits_uint16(ff) and int(ff) + t.n_samples < 65535
                c["header"]["points"]["first_frame"] = int(ff) if fits else 0
                try:
                    c.write(str(tmp))
                except Exception as e:
                    raise InputError(f"{target}: trial {t.id}: ezc3d could not write it: {e}") from None
    except BaseException:
        if created:
            with contextlib.suppress(OSError):
                os.rmdir(path)
        raise
    return path if as_folder else targets[0]

