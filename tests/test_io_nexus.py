"""Vicon Nexus CSV reader, on files written by a fixture from known data (with Devices/Model Outputs blocks)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from kinencode.io import read
from kinencode.io.nexus import read_nexus, write_nexus
from kinencode.lab import START_POSITION
from kinencode.trials import Trial


def _path_mm(n_rest: int = 25, n_move: int = 80) -> np.ndarray:
    s = np.linspace(0, 1, n_move)
    prog = 10 * s**3 - 15 * s**4 + 6 * s**5
    move = np.stack([50 - 70 * prog, 100 + 380 * prog, 20 + 90 * np.sin(np.pi * s)], 1)
    return np.concatenate([np.repeat(move[:1], n_rest, 0), move, np.repeat(move[-1:], n_rest, 0)])


def write_export(path: Path, markers: dict[str, np.ndarray], *, rate: float = 100.0, first_frame: int = 1,
                 units: str = "mm", gaps: dict[str, slice] | None = None) -> Path:
    """A Nexus-style export: a Devices block, the Trajectories block (empty cells for gaps), a Model Outputs block."""
    n = len(next(iter(markers.values())))
    lines = ["Devices", "1000", ",,Force Plate 1 - Force,,", "Frame,Sub Frame,Fx,Fy,Fz", ",,N,N,N"]
    lines += [f"{first_frame + i // 10},{i % 10},0.1,0.2,0.3" for i in range(20)]
    lines += ["", "Trajectories", f"{rate:g}"]
    lines.append(",," + ",".join(f"{name},," for name in markers).rstrip(","))
    lines.append("Frame,Sub Frame," + ",".join("X,Y,Z" for _ in markers))
    lines.append(",," + ",".join(f"{units},{units},{units}" for _ in markers))
    for i in range(n):
        cells = []
        for name, p in markers.items():
            g = (gaps or {}).get(name)
            cells += ["", "", ""] if g is not None and g.start <= i < g.stop else [repr(float(x)) for x in p[i]]
        lines.append(f"{first_frame + i},0," + ",".join(cells))
    lines += ["", "Model Outputs", "100", ",,Daphnee:LAngle,,", "Frame,Sub Frame,X,Y,Z", ",,deg,deg,deg", "1,0,1,2,3",
              ""]
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.fixture
def export(tmp_path):
    wrist = _path_mm()
    elbow = wrist + [0.0, -250.0, 80.0]
    return write_export(tmp_path / "session1.csv", {"Daphnee:WRIST": wrist, "Daphnee:ELB": elbow},
                        first_frame=101), wrist


def test_read_whole_and_segmented(export):
    path, wrist = export
    whole = read_nexus(path, segment=False, frame="file")[0]
    assert whole.id == "session1" and whole.participant == "Daphnee" and whole.dt == 0.01
    assert whole.metadata["first_frame"] == 100  # Frame 101 -> 0-based 100
    np.testing.assert_allclose(whole.position, wrist / 1000.0)
    cut = read_nexus(path, frame="file")[0]
    start = cut.metadata["first_frame"] - 100
    assert 20 <= start <= 30 and 75 <= cut.n_samples <= 90
    np.testing.assert_allclose(cut.position, wrist[start:start + cut.n_samples] / 1000.0)
    # Dispatch by content (first line "Devices"), the centroid and the prefix.
    assert read(path).ids == ["session1"]
    both = read_nexus(path, marker=["WRIST", "Daphnee:ELB"], segment=False, frame="file")[0]
    np.testing.assert_allclose(both.position, (wrist + wrist + [0.0, -250.0, 80.0]) / 2000.0)


def test_lab_frame(export, tmp_path):
    path, wrist = export
    raw, lab = read_nexus(path, frame="file")[0], read_nexus(path)[0]
    assert lab.metadata["frame"] == "lab" and raw.metadata["frame"] == "file"
    d = raw.position[-1] - raw.position[0]
    np.testing.assert_allclose(lab.position[0], START_POSITION, atol=1e-12)
    np.testing.assert_allclose(lab.position[-1] - lab.position[0], [0.0, np.hypot(d[0], d[1]), d[2]], atol=1e-12)
    rot = np.array([float(v) for v in lab.metadata["lab_rotation"].split()]).reshape(3, 3)
    off = np.array([float(v) for v in lab.metadata["lab_offset"].split()])
    np.testing.assert_allclose(rot @ rot.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(rot) == pytest.approx(1.0)
    np.testing.assert_allclose(lab.position, raw.position @ rot.T + off, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(lab.velocity, axis=1), np.linalg.norm(raw.velocity, axis=1), atol=1e-12)
    # up: the same path with the file's vertical along y gives the same lab-frame reach.
    yup = write_export(tmp_path / "yup.csv", {"Daphnee:WRIST": wrist[:, [1, 2, 0]]}, first_frame=101)
    np.testing.assert_allclose(read_nexus(yup, up="y")[0].position, lab.position, atol=1e-12)
    with pytest.raises(ValueError, match=r"yup\.csv.*unknown frame 'Lab'"):
        read_nexus(yup, frame="Lab")


def test_gaps(tmp_path):
    wrist = _path_mm()
    short = write_export(tmp_path / "short.csv", {"S:WRIST": wrist}, gaps={"S:WRIST": slice(50, 56)})
    np.testing.assert_allclose(read_nexus(short, segment=False, frame="file")[0].position, wrist / 1000.0, atol=3e-4)
    long = write_export(tmp_path / "long.csv", {"S:WRIST": wrist}, gaps={"S:WRIST": slice(50, 70)})
    with pytest.raises(ValueError, match=r"long\.csv.*S:WRIST.*gap of 20 frames \(50-69\)"):
        read_nexus(long, segment=False)


def test_bad_input(tmp_path):
    wrist = _path_mm()
    p = write_export(tmp_path / "m.csv", {"S:WRIST": wrist})
    with pytest.raises(ValueError, match=r"m\.csv.*no marker 'INDEX'.*S:WRIST"):
        read_nexus(p, marker="INDEX")
    u = write_export(tmp_path / "u.csv", {"S:WRIST": wrist}, units="yd")
    with pytest.raises(ValueError, match=r"u\.csv.*unknown position unit 'yd'"):
        read_nexus(u)
    still = write_export(tmp_path / "still.csv", {"S:WRIST": np.repeat(wrist[:1], 100, 0)})
    with pytest.raises(ValueError, match=r"still\.csv.*no movement"):
        read_nexus(still)
    empty = tmp_path / "empty.csv"
    empty.write_text("Trajectories\n100\n,,S:WRIST,,\nFrame,Sub Frame,X,Y,Z\n,,mm,mm,mm\n\n")
    with pytest.raises(ValueError, match=r"empty\.csv.*no frames"):
        read_nexus(empty)
    none = tmp_path / "devices_only.csv"
    none.write_text("Devices\n1000\n,,FP,,\nFrame,Sub Frame,Fx,Fy,Fz\n,,N,N,N\n1,0,1,2,3\n")
    with pytest.raises(ValueError, match=r"devices_only\.csv.*no 'Trajectories' block.*Devices"):
        read_nexus(none)


def test_write_nexus_round_trip(tmp_path):
    t = Trial.from_position("x", "P3", 1, 0.01, _path_mm() / 1000.0, first_frame=7)
    out = write_nexus(t, tmp_path / "w.csv")
    back = read(out, segment=False, frame="file")[0]
    assert back.participant == "P3" and back.metadata["first_frame"] == 7
    np.testing.assert_allclose(back.position, t.position, atol=1e-12)


@pytest.mark.parametrize("bom, newline", [(True, "\n"), (False, "\r\n"), (True, "\r\n")])
def test_byte_order_mark_and_crlf_line_ends(tmp_path, bom, newline):
    # A real Nexus export starts with a UTF-8 BOM right before "Trajectories"; on Windows its lines end in CRLF.
    wrist = _path_mm()
    text = write_export(tmp_path / "plain.csv", {"Daphnee:WRIST": wrist}).read_text()
    text = text[text.index("Trajectories"):]
    p = tmp_path / "export.csv"
    p.write_bytes((b"\xef\xbb\xbf" if bom else b"") + text.replace("\n", newline).encode())
    assert p.read_bytes().startswith(b"\xef\xbb\xbfTrajectories" if bom else b"Trajectories")
    got = read(p, marker="WRIST", segment=False, frame="file")[0]
    np.testing.assert_allclose(got.position, wrist / 1000.0, atol=1e-12)
    assert got.participant == "Daphnee"


def test_byte_order_mark_export_converts_on_the_command_line(tmp_path):
    import subprocess
    import sys

    wrist = _path_mm()
    text = write_export(tmp_path / "plain.csv", {"Daphnee:WRIST": wrist}).read_text()
    p = tmp_path / "bom.csv"
    p.write_bytes(b"\xef\xbb\xbf" + text[text.index("Trajectories"):].encode())
    out = tmp_path / "out.csv"
    r = subprocess.run([str(Path(sys.executable).with_name("kinencode")), "convert", str(p), str(out), "--marker",
                        "WRIST"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert read(out)[0].participant == "Daphnee"


def test_infinite_or_bad_numbers_are_clear_errors(tmp_path):
    wrist = _path_mm()
    text = write_export(tmp_path / "ok.csv", {"S:WRIST": wrist}).read_text()
    rate = tmp_path / "rate.csv"
    rate.write_text(text.replace("Trajectories\n100\n", "Trajectories\n0\n"))
    with pytest.raises(ValueError, match=r"rate\.csv: line \d+: the rate must be a positive number of Hz, got 0"):
        read_nexus(rate)
    inf = tmp_path / "inf.csv"
    lines = text.split("\n")
    k = lines.index("Trajectories") + 7
    lines[k] = lines[k].split(",")[0] + ",0,inf,1,2"
    inf.write_text("\n".join(lines))
    with pytest.raises(ValueError, match=rf"inf\.csv: line {k + 1}: marker S:WRIST: an infinite coordinate"):
        read_nexus(inf)
