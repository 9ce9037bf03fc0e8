"""C3D files written to reproduce the peculiarities of vendors' files, for the reader's tests.

No vendor's sample file could be had offline (none in the PyPI packages looked in: pyomeca, pyCGM2, biomechzoo,
c3d-parser, kineticstoolkit, gaitalytics, mokka; nor in Debian's), so each builder writes a file with ezc3d (or, for
16-bit integer storage, the ``c3d`` package) and patches its header or parameter section. The Plug-in-Gait and
Optotrak files reproduce the two refusals of issue 14 to the byte count of the old messages; the Qualisys, Motion
Analysis and BTS files stand for storage choices those systems make (analog rates, integer storage, units in metres,
padded labels) and were not checked against their real files. The one real file is the Vicon recording in the
shared data folder.

Each builder returns the path and the wrist marker(s) whose reach the file holds.
"""

from __future__ import annotations

import struct
from pathlib import Path

import c3d as c3d_pkg
import ezc3d
import numpy as np

PIG_MARKERS = ("LFHD", "RFHD", "LBHD", "RBHD", "C7", "T10", "CLAV", "STRN", "RBAK", "LSHO", "LELB", "LWRA", "LWRB",
               "LFIN", "RSHO", "RELB", "RWRA", "RWRB", "RFIN")


def reach_mm(n: int, rate: float, *, start=(300.0, 200.0, 900.0), length=400.0, seed: int = 0) -> np.ndarray:
    """(n, 3) wrist positions [mm] of a minimum-jerk reach along +y with a lift (at most 1 s, from 15 % of the
    recording), still before and after."""
    rng = np.random.default_rng(seed)
    duration = min(1.0, 0.7 * n / rate)
    s = np.clip((np.arange(n) / rate - 0.15 * n / rate) / duration, 0.0, 1.0)
    prog = 10 * s**3 - 15 * s**4 + 6 * s**5
    p = np.array(start) + np.stack([-0.15 * length * prog, length * prog, 0.2 * length * np.sin(np.pi * prog)], 1)
    return p + rng.normal(scale=0.05, size=p.shape)


def _markers_around(wrist: np.ndarray, n_markers: int, seed: int) -> np.ndarray:
    """(n_markers, T, 3): rigid offsets of the wrist path, so that every marker moves like a body part."""
    rng = np.random.default_rng(seed)
    return wrist[None] + rng.uniform(-300, 300, size=(n_markers, 1, 3))


def _write_ezc3d(path: Path, labels: list[str], points_mm: np.ndarray, rate: float, *,
                 analogs: np.ndarray | None = None,
                 analog_rate: float | None = None, units: str = "mm", descriptions: list[str] | None = None) -> Path:
    c = ezc3d.c3d()
    if descriptions is not None:
        c["parameters"]["POINT"]["DESCRIPTIONS"]["value"] = descriptions
    c["parameters"]["POINT"]["RATE"]["value"] = [rate]
    c["parameters"]["POINT"]["LABELS"]["value"] = labels
    c["parameters"]["POINT"]["UNITS"]["value"] = [units]
    pts = np.ones((4, len(labels), points_mm.shape[1]))
    pts[:3] = np.transpose(points_mm, (2, 0, 1))
    c["data"]["points"] = pts
    if analogs is not None:
        c["parameters"]["ANALOG"]["RATE"]["value"] = [analog_rate]
        c["parameters"]["ANALOG"]["LABELS"]["value"] = [f"EMG{i + 1}" for i in range(analogs.shape[0])]
        c["parameters"]["ANALOG"]["UNITS"]["value"] = ["V"] * analogs.shape[0]
        c["data"]["analogs"] = analogs[None]
    c.write(str(path))
    return path


def _patch(path: Path, offset: int, fmt: str, value) -> None:
    b = bytearray(path.read_bytes())
    struct.pack_into(fmt, b, offset, value)
    path.write_bytes(bytes(b))


def _parameter_start(path: Path) -> int:
    return (path.read_bytes()[0] - 1) * 512


def vicon_plug_in_gait_25hz(folder: Path) -> tuple[Path, tuple[str, ...]]:
    """A 25 Hz Plug-in-Gait upper-body recording (670 frames, ``Subject:RWRA``...) with analog channels at 1 kHz,
    whose parameter section claims more 512-byte blocks than lie before the data section (byte 3 of the parameter
    header), as Nexus files edited by other tools do: the old pre-check said "the data section overlaps the
    parameter section"."""
    n = 670
    wrist = reach_mm(n, 25.0, seed=1)
    pts = _markers_around(wrist, len(PIG_MARKERS), seed=1)
    i, j = PIG_MARKERS.index("RWRA"), PIG_MARKERS.index("RWRB")
    pts[i], pts[j] = wrist + [0, 0, 25.0], wrist - [0, 0, 25.0]
    analogs = np.random.default_rng(1).normal(size=(4, n * 40))
    path = _write_ezc3d(folder / "pig_25hz.c3d", [f"Subj:{m}" for m in PIG_MARKERS], pts, 25.0,
                        analogs=analogs, analog_rate=1000.0, descriptions=[f"Plug-in Gait {m}" for m in PIG_MARKERS])
    _patch(path, _parameter_start(path) + 2, "B", 40)
    return path, ("RWRA", "RWRB")


def optotrak(folder: Path) -> tuple[Path, tuple[str, ...]]:
    """An NDI Optotrak recording: 54 markers, 29 frames at 30 Hz, whose header says frames 1 to 1149 (a header
    frame count that was never updated): the old pre-check called it "truncated ... 996320 expected for 1149
    frames"; the parameters (POINT:FRAMES) and the data hold 29."""
    n = 29
    wrist = reach_mm(n, 30.0, seed=2)
    labels = [f"Marker_{k:02d}" for k in range(1, 55)]
    pts = _markers_around(wrist, 54, seed=2)
    pts[6] = wrist
    path = _write_ezc3d(folder / "optotrak.c3d", labels, pts, 30.0,
                        descriptions=[f"Optotrak 3020 marker {k}, port 1" for k in range(1, 55)])
    _patch(path, 6, "<H", 1)  # header word 4: first frame (1-based)
    _patch(path, 8, "<H", 1149)  # header word 5: last frame
    return path, ("Marker_07",)


def qualisys(folder: Path) -> tuple[Path, tuple[str, ...]]:
    """A Qualisys Track Manager export: 200 Hz, labels without a subject prefix, 16 analog channels at 2 kHz,
    and markers lost for a few frames (residual -1) as QTM writes them."""
    n = 300
    wrist = reach_mm(n, 200.0, seed=3)
    labels = ["Head", "Shoulder_R", "Elbow_R", "Wrist_R", "Hand_R", "Table"]
    pts = _markers_around(wrist, len(labels), seed=3)
    pts[3] = wrist
    pts[3, 100:104] = 0.0  # written as zeros, which the reader treats as missing, like a negative residual
    analogs = np.random.default_rng(3).normal(size=(16, n * 10))
    path = _write_ezc3d(folder / "qualisys.c3d", labels, pts, 200.0, analogs=analogs, analog_rate=2000.0)
    return path, ("Wrist_R",)


def motion_analysis_int16(folder: Path) -> tuple[Path, tuple[str, ...]]:
    """A Motion Analysis (Cortex) file in 16-bit integer storage (POINT:SCALE = 0.1 mm), 120 Hz, padded labels."""
    n = 180
    wrist = reach_mm(n, 120.0, start=(100.0, -200.0, 950.0), seed=4)
    labels = ["R.Shoulder", "R.Elbow", "R.Wrist", "R.Finger"]
    pts = _markers_around(wrist, len(labels), seed=4)
    pts[2] = wrist
    writer = c3d_pkg.Writer(point_rate=120.0, point_scale=0.1)
    writer.set_point_labels(labels)
    frames = []
    for t in range(n):
        p = np.zeros((len(labels), 5), np.float32)
        p[:, :3] = pts[:, t]
        frames.append((p, np.zeros((0, 0), np.float32)))
    writer.add_frames(frames)
    path = folder / "motion_analysis.c3d"
    with path.open("wb") as f:
        writer.write(f)
    return path, ("R.Wrist",)


def bts(folder: Path) -> tuple[Path, tuple[str, ...]]:
    """A BTS SMART export: 100 Hz, positions in metres (POINT:UNITS = m), lower-case labels with trailing blanks,
    first frame 1."""
    n = 150
    wrist = reach_mm(n, 100.0, seed=5) / 1000.0
    labels = ["r.shoulder  ", "r.elbow     ", "r.wrist     ", "r.hand      "]
    pts = _markers_around(wrist * 1000.0, len(labels), seed=5) / 1000.0
    pts[2] = wrist
    path = _write_ezc3d(folder / "bts.c3d", labels, pts, 100.0, units="m")
    _patch(path, 6, "<H", 1)
    _patch(path, 8, "<H", n)
    return path, ("r.wrist",)


VENDORS = {"vicon_pig_25hz": vicon_plug_in_gait_25hz, "optotrak": optotrak, "qualisys": qualisys,
           "motion_analysis_int16": motion_analysis_int16, "bts": bts}
