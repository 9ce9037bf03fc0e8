"""Helpers shared by the motion-capture readers (C3D, Vicon Nexus CSV): marker lookup, units, gaps, reach cuts.

Positions are (T, 3) [m], the sampling time dt [s]; ``source`` (a path or name) only names the file in errors.
:func:`find_reaches` cuts reaches at speed thresholds [m/s] of the low-passed wrist speed (eq. (1)); the returned
positions are the recorded, gap-filled ones. :func:`lab_transform` moves a reach rigidly into the lab frame
(docs/design.md, "Units and frames"), ``p_lab = R @ p_file + o``, kept in the ``frame``, ``up``, ``lab_rotation``
(3x3, row-major) and ``lab_offset`` [m] metadata.

The full rules (the filter, onsets and offsets, several reaches, gaps, the frame): docs/design.md, "Motion-capture
helpers".
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from pathlib import Path
from typing import Literal

import numpy as np
import scipy.interpolate

from kinencode.errors import InputError
from kinencode.lab import START_POSITION
from kinencode.trials import Trial

Frame = Literal["lab", "file"]
Up = Literal["x", "y", "z", "-x", "-y", "-z"]

__all__ = [
    "MAX_GAP",
    "MIN_PEAK_SPEED",
    "OFFSET_SPEED",
    "ONSET_SPEED",
    "MocapOptions",
    "Reach",
    "TO_METRES",
    "cut_by_events",
    "fill_gaps",
    "find_reaches",
    "lab_transform",
    "lookup_marker",
    "main_reach",
    "marker_positions",
    "speed",
    "split_label",
    "to_metres",
    "trials_from_points",
]

TO_METRES = {"mm": 1e-3, "cm": 1e-2, "m": 1.0}
SMOOTHING_CUTOFF_HZ = 10.0
FRAMES = ("lab", "file")
UP_AXES = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0),
           "-x": (-1.0, 0.0, 0.0), "-y": (0.0, -1.0, 0.0), "-z": (0.0, 0.0, -1.0)}
MIN_HORIZONTAL_M = 0.005
"""Shortest horizontal start-to-end displacement [m] that defines the lab frame's forward axis."""
ONSET_SPEED = 0.024
"""[m/s] a reach starts after the last frame at or below it before its peak (smoothed wrist speed)."""
OFFSET_SPEED = 0.040
"""[m/s] a reach ends at the first frame below it after its peak."""
MIN_PEAK_SPEED = 0.1
"""[m/s] a speed peak below it is no movement."""
MAX_GAP = 10
"""[frames] the longest run of missing samples that is filled by interpolation."""


@dataclasses.dataclass(frozen=True)
class MocapOptions:
    """How a motion-capture reader (C3D, Nexus CSV) turns a recording into trials; speeds in m/s.

    Attributes:
        marker: The wrist marker, with or without subject prefix, or several names (their centroid).
        onset_speed: [m/s] see :data:`ONSET_SPEED`.
        offset_speed: [m/s] see :data:`OFFSET_SPEED`.
        max_gap: [frames] see :data:`MAX_GAP`; a longer gap inside a cut is an error.
        segment: Cut the reach(es) out; False keeps the whole recording.
        events: A (start, stop) pair of event labels to cut by instead of the speed (C3D only).
        all_reaches: Every reach as a trial, not only the one with the highest speed peak.
        min_peak_speed: [m/s] see :data:`MIN_PEAK_SPEED`.
        participant: The trials' participant (default: the marker's subject prefix).
        label: The trials' label (default: the file's, or None).
        frame: "lab" moves each reach into the lab frame (module doc); "file" keeps the file's coordinates.
        up: The file's vertical axis, for ``frame="lab"``.
        allow_truncated: Read what a file cut short holds (with a warning) instead of refusing it.
    """

    marker: str | tuple[str, ...] = "WRIST"
    onset_speed: float = ONSET_SPEED
    offset_speed: float = OFFSET_SPEED
    max_gap: int = MAX_GAP
    segment: bool = True
    events: tuple[str, str] | None = None
    all_reaches: bool = False
    min_peak_speed: float = MIN_PEAK_SPEED
    participant: str | None = None
    label: int | None = None
    frame: Frame = "lab"
    up: Up = "z"
    allow_truncated: bool = False

    def __post_init__(self) -> None:
        if not isinstance(self.marker, str):  # a list of names (the command line's) is kept as a tuple
            object.__setattr__(self, "marker", tuple(self.marker))
        if self.events is not None:
            object.__setattr__(self, "events", tuple(self.events))

    @classmethod
    def of(cls, options: MocapOptions | None = None, **keywords: object) -> MocapOptions:
        """``options`` (default: the defaults) with the fields named in ``keywords`` replaced."""
        base = cls() if options is None else options
        unknown = sorted(set(keywords) - {f.name for f in dataclasses.fields(cls)})
        if unknown:
            raise TypeError(f"unknown motion-capture option(s) {', '.join(unknown)}")
        return dataclasses.replace(base, **keywords) if keywords else base

    def changed(self) -> list[str]:
        """The names of the fields that differ from the defaults."""
        return [f.name for f in dataclasses.fields(self) if getattr(self, f.name) != f.default]


def check_frame(frame: str, up: str, source: str | Path) -> None:
    """Raise a ValueError naming the file if ``frame`` or ``up`` is not one of the known values."""
    if frame not in FRAMES:
        raise InputError(f"{source}: unknown frame {frame!r} (known: {', '.join(FRAMES)})")
    if up not in UP_AXES:
        raise InputError(f"{source}: unknown up axis {up!r} (known: {', '.join(UP_AXES)})")


def lab_transform(position_m: np.ndarray, up: str, source: str | Path,
                  trial: str = "") -> tuple[np.ndarray, np.ndarray]:
    """(R, o) moving a reach [m] into the lab frame, ``p_lab = R @ p + o`` (see the module doc); rigid, det R = +1.

    Rows of R are the lab's x, y, z axes in file coordinates. A reach whose horizontal start-to-end displacement is
    under :data:`MIN_HORIZONTAL_M` has no forward direction: ValueError naming the file and trial.
    """
    p = np.asarray(position_m, dtype=np.float64)
    ez = np.array(UP_AXES[up])
    d = p[-1] - p[0]
    h = d - (d @ ez) * ez
    n = float(np.linalg.norm(h))
    if not n >= MIN_HORIZONTAL_M:
        raise InputError(f"{source}: trial {trial}: cannot express it in the lab frame: its horizontal start-to-end "
                         f"displacement (up={up}) is {n * 1000:.1f} mm, under {MIN_HORIZONTAL_M * 1000:g} mm, "
                         "so there is no forward direction; use frame='file' (or check up=)")
    ey = h / n
    ex = np.cross(ey, ez)
    rot = np.stack([ex, ey, ez])
    offset = START_POSITION - rot @ p[0]
    return rot, offset


def _numbers(values: np.ndarray) -> str:
    return " ".join(f"{float(v) + 0.0:.12g}" for v in np.ravel(values))


def split_label(label: str) -> tuple[str, str]:
    """``"Subject:Marker"`` -> ``("Subject", "Marker")``; a label without prefix -> ``("", label)``."""
    label = label.strip()
    if ":" in label:
        subject, name = label.rsplit(":", 1)
        return subject.strip(), name.strip()
    return "", label


def lookup_marker(labels: Sequence[str], name: str, source: str | Path) -> int:
    """Index of marker ``name`` in ``labels``, with or without subject prefix, case-insensitive.

    ``"WRIST"`` matches ``"Daphnee:WRIST"``; ``"Daphnee:WRIST"`` matches only that subject's marker.
    A missing (or ambiguous) marker raises a ValueError naming the file and listing its labels.
    """
    want = name.strip().lower()
    clean = [lab.strip() for lab in labels]
    exact = [i for i, lab in enumerate(clean) if lab.lower() == want]
    if len(exact) == 1:
        return exact[0]
    if ":" not in want:
        short = [i for i, lab in enumerate(clean) if split_label(lab)[1].lower() == want]
        if len(short) == 1:
            return short[0]
        if len(short) > 1:
            raise InputError(f"{source}: marker {name!r} is ambiguous, it matches "
                             f"{', '.join(clean[i] for i in short)}; "
                             "give the subject prefix")
    raise InputError(f"{source}: no marker {name!r}; the file has {len(clean)} labels: {', '.join(clean) or '(none)'}")


def to_metres(values: np.ndarray, unit: str, source: str | Path) -> np.ndarray:
    """``values`` in ``unit`` (mm, cm or m) converted to metres; an unknown unit raises naming the file."""
    key = str(unit).strip().lower()
    if key not in TO_METRES:
        raise InputError(f"{source}: unknown position unit {unit!r} (known: {', '.join(TO_METRES)})")
    return np.asarray(values, dtype=np.float64) * TO_METRES[key]


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(start, stop) of each run of True in ``mask``, stop exclusive."""
    m = np.concatenate([[False], np.asarray(mask, bool), [False]])
    d = np.diff(m.astype(np.int8))
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist()))


def fill_gaps(position: np.ndarray, max_gap: int, source: str | Path, marker: str,
              *, frame_offset: int = 0, strict: bool = True) -> np.ndarray:
    """Fill NaN runs of at most ``max_gap`` frames by a cubic spline through the valid frames; (T, 3) -> (T, 3).

    Runs touching the start or end cannot be interpolated and count as long. With ``strict`` a long gap raises a
    ValueError naming the file, the marker and the frames (numbered from ``frame_offset``); otherwise it stays NaN.
    """
    p = np.array(position, dtype=np.float64)
    missing = ~np.isfinite(p).all(axis=1)
    if not missing.any():
        return p
    valid = np.flatnonzero(~missing)
    if len(valid) == 0:
        if strict:
            raise InputError(f"{source}: marker {marker} is missing in every frame "
                             f"({frame_offset}-{frame_offset + len(p) - 1})")
        return p
    long_runs = []
    short = np.zeros(len(p), bool)
    for a, b in _runs(missing):
        if b - a > max_gap or a == 0 or b == len(p):
            long_runs.append((a, b))
        else:
            short[a:b] = True
    if long_runs and strict:
        a, b = long_runs[0]
        raise InputError(f"{source}: marker {marker} has a gap of {b - a} frames "
                         f"({frame_offset + a}-{frame_offset + b - 1}), "
                         f"longer than max_gap={max_gap} (or at an end of the recording)")
    if short.any():
        if len(valid) >= 2:
            spline = scipy.interpolate.CubicSpline(valid, p[valid], axis=0) if len(valid) >= 4 else None
            idx = np.flatnonzero(short)
            if spline is not None:
                p[idx] = spline(idx)
            else:
                for k in range(3):
                    p[idx, k] = np.interp(idx, valid, p[valid, k])
    return p


def marker_positions(labels: Sequence[str], points: np.ndarray, marker: str | Sequence[str], source: str | Path,
                     *, max_gap: int, frame_offset: int = 0, strict: bool = True) -> tuple[np.ndarray, str, list[int]]:
    """(T, 3) positions (file units) of a marker, or the centroid of several, gap-filled marker by marker.

    ``points`` is (n_markers, T, 3) with NaN for missing samples. Returns the positions, the name to record
    (``"A+B"`` for a centroid) and the marker indices used.
    """
    names = [marker] if isinstance(marker, str) else list(marker)
    if not names:
        raise InputError(f"{source}: no marker name given")
    idx = [lookup_marker(labels, n, source) for n in names]
    filled = [fill_gaps(points[i], max_gap, source, labels[i].strip(), frame_offset=frame_offset,
                        strict=strict) for i in idx]
    pos = np.mean(filled, axis=0)
    shown = "+".join(split_label(labels[i])[1] for i in idx) if len(idx) > 1 else split_label(labels[idx[0]])[1]
    return pos, shown, idx


def speed(position: np.ndarray, dt: float, *, smooth: bool = True) -> np.ndarray:
    """Speed [units/s] per frame, eq. (1) (the last frame repeats the one before), optionally low-pass filtered."""
    p = np.asarray(position, dtype=np.float64)
    if len(p) < 2:
        return np.zeros(len(p))
    s = np.linalg.norm(np.diff(p, axis=0), axis=1) / dt
    s = np.append(s, s[-1])
    if smooth and len(s) > 9:
        import scipy.signal  # here, not at the top: io's table imports this module, a command's start never needs it

        nyquist = 0.5 / dt
        cutoff = min(SMOOTHING_CUTOFF_HZ, 0.4 * nyquist)
        sos = scipy.signal.butter(2, cutoff / nyquist, output="sos")
        s = np.abs(scipy.signal.sosfiltfilt(sos, s, padlen=min(len(s) - 1, 15)))
    return s


@dataclasses.dataclass(frozen=True)
class Reach:
    """One reach: frames ``onset`` .. ``offset`` (inclusive) and the frame and value of its speed peak."""

    onset: int
    offset: int
    peak: int
    peak_speed: float


def _bridge(position: np.ndarray) -> np.ndarray:
    """NaN runs replaced by linear interpolation (ends held), for computing the speed across long gaps."""
    p = np.array(position, dtype=np.float64)
    ok = np.isfinite(p).all(axis=1)
    if ok.all() or not ok.any():
        return p
    t = np.arange(len(p))
    for k in range(3):
        p[~ok, k] = np.interp(t[~ok], t[ok], p[ok, k])
    return p


def find_reaches(position_m: np.ndarray, dt: float, source: str | Path, *, onset_speed: float = ONSET_SPEED,
                 offset_speed: float = OFFSET_SPEED, min_peak_speed: float = MIN_PEAK_SPEED) -> list[Reach]:
    """Reaches in a recording of wrist positions [m], in time order (see the module doc for the rule).

    Speeds in m/s. A recording whose smoothed speed never reaches ``min_peak_speed`` has no movement: ValueError.
    """
    p = np.asarray(position_m, dtype=np.float64)
    if len(p) < 3:
        raise InputError(f"{source}: recording too short to find a reach ({len(p)} frames)")
    if not np.isfinite(p).any():
        raise InputError(f"{source}: the marker is missing in every frame")
    import scipy.signal

    s = speed(_bridge(p), dt)
    peaks, _ = scipy.signal.find_peaks(s, height=min_peak_speed)
    if s[0] >= min_peak_speed and s[0] >= s[1]:
        peaks = np.concatenate([[0], peaks])
    if s[-1] >= min_peak_speed and s[-1] > s[-2]:
        peaks = np.concatenate([peaks, [len(s) - 1]])
    if len(peaks) == 0:
        raise InputError(f"{source}: no movement found: the wrist speed peaks at {float(np.max(s)):.3f} m/s, "
                         f"below min_peak_speed={min_peak_speed} m/s")
    reaches: list[Reach] = []
    for pk in sorted(int(x) for x in peaks):
        if reaches and pk <= reaches[-1].offset:
            last = reaches[-1]
            if s[pk] > last.peak_speed:
                reaches[-1] = dataclasses.replace(last, peak=pk, peak_speed=float(s[pk]))
            continue
        start = reaches[-1].offset + 1 if reaches else 0
        before = s[start:pk + 1]
        low = np.flatnonzero(before <= onset_speed)
        if len(low):
            onset = start + int(low[-1]) + 1
        elif reaches:
            onset = start + int(np.argmin(before))
        else:
            onset = 0
        onset = min(onset, pk)
        after = np.flatnonzero(s[pk:] < offset_speed)
        offset = pk + int(after[0]) if len(after) else len(s) - 1
        # A new movement (the speed back above min_peak_speed) before the hand ever gets that slow: the reach ends
        # at the slowest frame in between (e.g. a grasp followed by a lift without a pause).
        dropped = np.flatnonzero(s[pk:offset + 1] < min_peak_speed)
        if len(dropped):
            d = pk + int(dropped[0])
            rise = np.flatnonzero(s[d:offset + 1] >= min_peak_speed)
            if len(rise):
                r = d + int(rise[0])
                offset = d + int(np.argmin(s[d:r]))
        reaches.append(Reach(onset, offset, pk, float(s[pk])))
    return reaches


def main_reach(reaches: Sequence[Reach]) -> Reach:
    """The reach with the largest speed peak."""
    return max(reaches, key=lambda r: r.peak_speed)


def cut_by_events(labels: Sequence[str], frames: Sequence[int], events: tuple[str, str], n_frames: int,
                  source: str | Path) -> list[tuple[int, int]]:
    """(start, stop) frame pairs (inclusive) from event labels and frames: each start event with the next stop event.

    Only events whose label equals ``events[0]`` (start) or ``events[1]`` (stop), case-insensitively, are used;
    any other event (``Foot Strike``, ...) is ignored. No usable pair raises a ValueError listing the events.
    """
    if len(events) != 2:
        raise InputError(f"{source}: events must be a pair (start label, stop label), got {events!r}")
    start_lab, stop_lab = (e.strip().lower() for e in events)
    marks = sorted((int(f), lab.strip().lower()) for lab, f in zip(labels, frames))
    pairs = []
    open_at = None
    for f, lab in marks:
        if lab == start_lab and open_at is None:
            open_at = f
        elif lab == stop_lab and open_at is not None:
            a, b = max(open_at, 0), min(f, n_frames - 1)
            if b > a:
                pairs.append((a, b))
            open_at = None
    if not pairs:
        have = ", ".join(sorted({lab.strip() for lab in labels})) or "(none)"
        raise InputError(f"{source}: no {events[0]!r} ... {events[1]!r} event pair inside the recording; events: "
                         f"{have}")
    return pairs


def _cuts(pos: np.ndarray, dt: float, source: str | Path, options: MocapOptions,
          event_frames: list[tuple[int, int]] | None) -> tuple[list[tuple[int, int]], list[float | None]]:
    """(start, stop) frame pairs (inclusive) to keep, and the speed peak [m/s] of each (None when not cut by speed)."""
    if event_frames is not None:
        return list(event_frames), [None] * len(event_frames)
    if not options.segment:
        return [(0, len(pos) - 1)], [None]
    reaches = find_reaches(pos, dt, source, onset_speed=options.onset_speed, offset_speed=options.offset_speed,
                           min_peak_speed=options.min_peak_speed)
    chosen = reaches if options.all_reaches else [main_reach(reaches)]
    return [(r.onset, r.offset) for r in chosen], [r.peak_speed for r in chosen]


def _check_cut(a: int, b: int, labels: Sequence[str], idx: Sequence[int], filled: Sequence[np.ndarray],
               source: str | Path, max_gap: int, frame_offset: int) -> None:
    """A cut of at least 2 frames with no unfilled gap of any of its markers; else an error naming the frames."""
    for i, f in zip(idx, filled):
        bad = ~np.isfinite(f).all(axis=1)
        if bad[a:b + 1].any():
            for ra, rb in _runs(bad):
                if rb > a and ra <= b:
                    raise InputError(f"{source}: marker {labels[i].strip()} has a gap of {rb - ra} frames "
                                     f"({frame_offset + ra}-{frame_offset + rb - 1}) inside the cut "
                                     f"{frame_offset + a}-{frame_offset + b}, longer than max_gap={max_gap} "
                                     "(or at an end of the recording)")
    if b - a + 1 < 2:
        raise InputError(f"{source}: the cut at frame {frame_offset + a} is empty (fewer than 2 frames)")


def trials_from_points(labels: Sequence[str], points: np.ndarray, unit: str, rate: float, source: str | Path,
                       options: MocapOptions, *, stem: str, event_frames: list[tuple[int, int]] | None = None,
                       frame_offset: int = 0, metadata: dict | None = None,
                       file_frame: str | None = None) -> list[Trial]:
    """The common pipeline of the mocap readers: marker(s) -> gap filling -> metres -> cuts -> frame -> trials.

    ``points`` is (n_markers, T, 3) in ``unit`` with NaN for missing samples, ``rate`` in Hz. ``event_frames``
    (inclusive, file-relative frame pairs) replaces speed segmentation when given. A long gap is an error only when
    it overlaps a returned cut. Trial ids: ``stem``, or ``stem_r{k}`` (k from 1) when several reaches are returned.
    ``options.frame``/``up``: each cut is moved into the lab frame or kept in the file's (module doc);
    ``file_frame="lab"`` says the file's coordinates are already the lab frame's.
    """
    frame, up = options.frame, options.up
    check_frame(frame, up, source)
    if not rate > 0:
        raise InputError(f"{source}: the point rate must be positive, got {rate}")
    n_frames = points.shape[1] if points.ndim == 3 else 0
    if n_frames == 0:
        raise InputError(f"{source}: empty recording (no frames)")
    dt = 1.0 / float(rate)
    names = [options.marker] if isinstance(options.marker, str) else list(options.marker)
    if not names:
        raise InputError(f"{source}: no marker name given")
    idx = [lookup_marker(labels, n, source) for n in names]
    to_metres(np.zeros(1), unit, source)  # an unknown unit fails before any work
    filled = [fill_gaps(points[i], options.max_gap, source, labels[i].strip(), frame_offset=frame_offset, strict=False)
              for i in idx]
    pos = to_metres(np.mean(filled, axis=0), unit, source)
    shown = "+".join(split_label(labels[i])[1] for i in idx)
    cuts, peak_speeds = _cuts(pos, dt, source, options, event_frames)
    subject = options.participant if options.participant is not None else split_label(labels[idx[0]])[0]
    trials = []
    for k, ((a, b), pk) in enumerate(zip(cuts, peak_speeds), start=1):
        _check_cut(a, b, labels, idx, filled, source, options.max_gap, frame_offset)
        tid = stem if len(cuts) == 1 else f"{stem}_r{k}"
        meta = dict(metadata or {})
        meta.update(source=Path(str(source)).name, marker=shown, first_frame=int(frame_offset + a))
        if pk is not None:
            meta["peak_speed"] = round(float(pk), 6)
        cut = pos[a:b + 1]
        if frame == "lab":
            if file_frame == "lab":
                rot, off, used_up = np.eye(3), np.zeros(3), "z"
            else:
                rot, off = lab_transform(cut, up, source, tid)
                cut = cut @ rot.T + off
                used_up = up
            meta.update(frame="lab", up=used_up, lab_rotation=_numbers(rot), lab_offset=_numbers(off))
        else:
            meta["frame"] = "file"
        try:
            trials.append(Trial.from_position(tid, subject, options.label, dt, cut, **meta))
        except ValueError as e:
            raise InputError(f"{source}: {e}") from None
    return trials
