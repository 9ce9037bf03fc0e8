"""C3D reader/writer: the real Vicon recording, round trips through ezc3d and the `c3d` package, bad input."""

from __future__ import annotations

import statistics
import subprocess
import sys
import time
from pathlib import Path

import c3d as c3d_pkg
import c3d_vendors
import ezc3d
import numpy as np
import pytest
from conftest import HANG_S, SHARED_DATA, require
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from kinencode.errors import InputError, InputWarning
from kinencode.io import read
from kinencode.io.c3d import read_c3d, read_c3d_analogs, write_c3d
from kinencode.lab import START_POSITION
from kinencode.trials import Trial, TrialSet

VICON = SHARED_DATA / "vicon_box_reach.c3d"


@pytest.fixture(scope="module")
def vicon_recording() -> Path:
    """The real Vicon recording: skipped when absent, a failure under CI=true."""
    require(VICON.is_file(), f"real recording {VICON} absent (shared data folder missing)")
    return VICON


needs_vicon = pytest.mark.usefixtures("vicon_recording")


def _reach(n: int = 90, dt: float = 0.01, participant: str = "P001", tid: str = "trial", label=1, **meta) -> Trial:
    s = np.linspace(0, 1, n)
    prog = 10 * s**3 - 15 * s**4 + 6 * s**5  # minimum jerk
    p = np.stack([0.05 - 0.07 * prog, 0.1 + 0.38 * prog, 0.02 + 0.09 * np.sin(np.pi * s)], 1)
    return Trial.from_position(tid, participant, label, dt, p, **meta)


# --- the real recording ------------------------------------------------------------------------------------------

@needs_vicon
def test_real_recording_marker_with_or_without_prefix():
    a, b, c = read_c3d(VICON, marker="WRIST"), read_c3d(VICON, marker="Daphnee:WRIST"), read_c3d(VICON, marker="wrist")
    assert len(a) == 1 and a.ids == ["vicon_box_reach"]
    for other in (b, c):
        np.testing.assert_array_equal(a[0].position, other[0].position)
    t = a[0]
    assert t.participant == "Daphnee" and t.dt == 0.01
    assert t.metadata["source"] == "vicon_box_reach.c3d" and t.metadata["marker"] == "WRIST"


@needs_vicon
def test_real_recording_units_and_reach_window():
    t = read_c3d(VICON, frame="file")[0]
    raw = ezc3d.c3d(str(VICON))
    i = list(raw["parameters"]["POINT"]["LABELS"]["value"]).index("Daphnee:WRIST")
    onset = t.metadata["first_frame"]
    offset = onset + t.n_samples - 1
    assert 25 <= onset <= 45 and 135 <= offset <= 165, (onset, offset)
    # mm -> m: the same numbers divided by 1000, a reach of a few decimetres, peak speed near 1.5 m/s.
    np.testing.assert_allclose(t.position, raw["data"]["points"][:3, i, onset:offset + 1].T / 1000.0)
    assert 0.2 < np.linalg.norm(t.position[-1] - t.position[0]) < 0.8
    assert 0.8 < np.linalg.norm(t.velocity, axis=1).max() < 3.0
    # The cut starts and ends slow.
    assert np.linalg.norm(t.velocity[0]) < 0.1 and np.linalg.norm(t.velocity[-2]) < 0.15


def _transform(t: Trial) -> tuple[np.ndarray, np.ndarray]:
    rot = np.array([float(v) for v in t.metadata["lab_rotation"].split()]).reshape(3, 3)
    off = np.array([float(v) for v in t.metadata["lab_offset"].split()])
    return rot, off


@needs_vicon
def test_real_recording_in_the_lab_frame():
    # Vicon's frame: the reach runs along -x/-y and rises in z. The default lab frame turns it to +y
    # from START_POSITION.
    raw, lab = read_c3d(VICON, frame="file")[0], read_c3d(VICON)[0]
    assert raw.metadata["frame"] == "file" and "lab_rotation" not in raw.metadata
    assert lab.metadata["frame"] == "lab" and lab.metadata["up"] == "z"
    assert lab.metadata["first_frame"] == raw.metadata["first_frame"] and lab.n_samples == raw.n_samples
    d_file = raw.position[-1] - raw.position[0]
    horizontal = float(np.hypot(d_file[0], d_file[1]))
    assert 0.4 < horizontal < 0.7 and d_file[0] < 0 and d_file[1] < 0
    np.testing.assert_allclose(lab.position[0], START_POSITION, atol=1e-12)
    np.testing.assert_allclose(lab.position[-1] - lab.position[0], [0.0, horizontal, d_file[2]], atol=1e-12)
    rot, off = _transform(lab)
    np.testing.assert_allclose(rot @ rot.T, np.eye(3), atol=1e-10)
    assert np.linalg.det(rot) == pytest.approx(1.0, abs=1e-10)
    np.testing.assert_allclose(rot[2], [0, 0, 1], atol=1e-12)  # z stays the file's vertical
    # Rigid: p_lab = R p_file + o, v_lab = R v_file, speeds unchanged; the metadata maps results back.
    np.testing.assert_allclose(lab.position, raw.position @ rot.T + off, atol=1e-9)
    np.testing.assert_allclose((lab.position - off) @ rot, raw.position, atol=1e-9)
    np.testing.assert_allclose(lab.velocity, raw.velocity @ rot.T, atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(lab.velocity, axis=1), np.linalg.norm(raw.velocity, axis=1), atol=1e-9)
    # Each reach of a multi-reach read gets its own transform, each starting at START_POSITION, heading +y.
    for t in read_c3d(VICON, all_reaches=True):
        np.testing.assert_allclose(t.position[0], START_POSITION, atol=1e-12)
        d = t.position[-1] - t.position[0]
        assert abs(d[0]) < 1e-12 and d[1] > 0


@needs_vicon
@pytest.mark.parametrize("up, to_file", [
    ("y", lambda p: p[:, [1, 2, 0]]),    # (x, y, z) -> (y, z, x): the vertical is the file's y
    ("-x", lambda p: np.stack([-p[:, 2], p[:, 0], -p[:, 1]], 1)),  # a proper rotation with the vertical along -x
])
def test_up_option_on_a_permuted_copy(tmp_path, up, to_file):
    whole = read_c3d(VICON, segment=False, frame="file")[0]
    moved = to_file(whole.position)
    assert np.linalg.det(to_file(np.eye(3))) == pytest.approx(1.0)
    p = _raw_c3d(tmp_path / f"up_{up}.c3d", moved[None] * 1000, labels=("Daphnee:WRIST",))
    ref = read_c3d(VICON)[0]
    got = read_c3d(p, up=up)[0]
    assert got.metadata["up"] == up and got.metadata["first_frame"] == ref.metadata["first_frame"]
    np.testing.assert_allclose(got.position, ref.position, atol=1e-6)  # float32 mm in the copy
    np.testing.assert_allclose(got.velocity, ref.velocity, atol=1e-3)
    # With the wrong vertical the reach's rise lands in the horizontal plane: net z is not the file's rise.
    wrong = read_c3d(p)[0]
    assert abs((wrong.position[-1] - wrong.position[0])[2] - (ref.position[-1] - ref.position[0])[2]) > 0.1


def test_frame_options_and_kinencode_files(tmp_path):
    t = _reach()
    # A file written by kinencode is in the lab frame already: kept as it is, with an identity transform.
    back = read_c3d(write_c3d(t, tmp_path / "lab.c3d"), segment=False)[0]
    np.testing.assert_allclose(back.position, t.position, atol=1e-6)
    assert back.metadata["frame"] == "lab"
    rot, off = _transform(back)
    np.testing.assert_array_equal(rot, np.eye(3))
    np.testing.assert_array_equal(off, np.zeros(3))
    # A trial read in the file's frame is written as such, and moved to the lab frame when read back.
    f = write_c3d(t.replace(metadata={"frame": "file"}), tmp_path / "file.c3d")
    moved = read_c3d(f, segment=False)[0]
    np.testing.assert_allclose(moved.position[0], START_POSITION, atol=1e-9)
    assert abs(moved.position[-1, 0] - START_POSITION[0]) < 1e-9
    np.testing.assert_allclose(read_c3d(f, segment=False, frame="file")[0].position, t.position, atol=1e-6)
    with pytest.raises(ValueError, match=r"file\.c3d.*unknown frame 'world'"):
        read_c3d(f, frame="world")
    with pytest.raises(ValueError, match=r"file\.c3d.*unknown up axis 'up'"):
        read_c3d(f, up="up")
    # A purely vertical movement has no forward direction: one clear error, or frame="file".
    s = np.linspace(0, 1, 100)
    lift = np.stack([np.full(100, 300.0), np.full(100, 200.0), 100 + 300 * (10 * s**3 - 15 * s**4 + 6 * s**5)], 1)
    p = _raw_c3d(tmp_path / "lift.c3d", lift[None])
    with pytest.raises(ValueError, match=r"lift\.c3d.*trial lift.*horizontal.*frame='file'"):
        read_c3d(p, segment=False)
    assert read_c3d(p, segment=False, frame="file")[0].metadata["frame"] == "file"


@needs_vicon
def test_real_recording_all_reaches_and_whole():
    many = read_c3d(VICON, all_reaches=True)
    assert len(many) >= 2 and many.ids[0] == "vicon_box_reach_r1"
    starts = [t.metadata["first_frame"] for t in many]
    assert starts == sorted(starts)
    main = read_c3d(VICON)[0]
    assert main.metadata["first_frame"] in starts
    whole = read_c3d(VICON, segment=False)[0]
    assert whole.n_samples == 580 and whole.metadata["first_frame"] == 0


@needs_vicon
def test_real_recording_centroid_between_markers():
    cen = read_c3d(VICON, marker=["STYLr", "STYLu"], segment=False, max_gap=40, frame="file")[0]
    r = read_c3d(VICON, marker="STYLr", segment=False, max_gap=40, frame="file")[0]
    u = read_c3d(VICON, marker="STYLu", segment=False, max_gap=40, frame="file")[0]
    np.testing.assert_allclose(cen.position, (r.position + u.position) / 2)
    lo, hi = np.minimum(r.position, u.position), np.maximum(r.position, u.position)
    assert np.all(cen.position >= lo - 1e-12) and np.all(cen.position <= hi + 1e-12)
    assert cen.metadata["marker"] == "STYLr+STYLu"


@needs_vicon
def test_real_recording_long_gap_names_marker_and_frames():
    # STYLu is occluded from frame 137 on (ezc3d gives NaN for residual < 0).
    with pytest.raises(ValueError, match=r"vicon_box_reach\.c3d.*STYLu.*gap of \d+ frames \(137-\d+\)"):
        read_c3d(VICON, marker="STYLu", segment=False)


@needs_vicon
def test_real_recording_missing_marker_lists_labels():
    with pytest.raises(ValueError, match=r"vicon_box_reach\.c3d.*'ELBOW'.*51 labels.*boite:gauche_ext.*Daphnee:WRIST"):
        read_c3d(VICON, marker="ELBOW")


@needs_vicon
@pytest.mark.parametrize("cut", [0, 100, 511, 700, 900, 1024, 6000, 14000, 20000])
def test_truncated_before_the_reach_is_one_clear_error(tmp_path, cut):
    # ezc3d loops for ever on some of these cuts (700, 900 did with earlier versions): its process is then stopped.
    p = tmp_path / f"cut{cut}.c3d"
    p.write_bytes(VICON.read_bytes()[:cut])
    start = time.perf_counter()
    with pytest.raises(InputError, match=rf"cut{cut}\.c3d"):
        read_c3d(p, timeout=5.0)
    assert time.perf_counter() - start < HANG_S  # ezc3d's process is stopped at the timeout: only a hang gets here


@needs_vicon
@pytest.mark.parametrize("cut", [1_000_000, 2_250_000])
def test_truncated_after_the_reach_reads_the_frames_it_holds(tmp_path, cut):
    # Asked to (allow_truncated), a data section cut short is read up to its last whole frame (3856 bytes a frame
    # here), as ezc3d reads it, with a warning naming both counts; without, it is refused (test_io_truncated.py).
    p = tmp_path / f"cut{cut}.c3d"
    p.write_bytes(VICON.read_bytes()[:cut])
    held = (cut - 28 * 512) // 3856
    with pytest.warns(InputWarning, match=rf"cut{cut}\.c3d: truncated: the file promises 580 frames but holds {held}"):
        short = read_c3d(p, segment=False, frame="file", allow_truncated=True)[0]
    whole = read_c3d(VICON, segment=False, frame="file")[0]
    assert short.n_samples == held
    np.testing.assert_array_equal(short.position, whole.position[:held])
    with pytest.warns(InputWarning):
        reach = read_c3d(p, allow_truncated=True)[0]
    np.testing.assert_array_equal(reach.position, read_c3d(VICON)[0].position)


@needs_vicon
def test_a_file_ezc3d_loops_on_times_out_and_the_next_read_works(tmp_path):
    # One bit of the parameter section (found by flipping bits at random) sends ezc3d 1.7.2 into an endless loop.
    b = bytearray(VICON.read_bytes())
    b[14110] ^= 0x02
    p = tmp_path / "loops.c3d"
    p.write_bytes(bytes(b))
    start = time.perf_counter()
    with pytest.raises(InputError,
                       match=r"loops\.c3d: not a readable C3D file: ezc3d did not finish reading it in 2 s"):
        read_c3d(p, timeout=2.0)  # the message says the timeout stopped it
    assert time.perf_counter() - start < HANG_S  # only a hang gets here
    assert read_c3d(VICON).ids == ["vicon_box_reach"]


# --- vendors' peculiarities (files written to reproduce them; see c3d_vendors) -------------------------------------

@pytest.mark.parametrize("vendor", sorted(c3d_vendors.VENDORS))
def test_vendor_files_are_read_as_ezc3d_reads_them(tmp_path, vendor):
    path, markers = c3d_vendors.VENDORS[vendor](tmp_path)
    whole = read_c3d(path, marker=list(markers), segment=False, frame="file")[0]
    raw = ezc3d.c3d(str(path))
    labels = [str(s).strip().lower() for s in raw["parameters"]["POINT"]["LABELS"]["value"]]
    idx = [next(i for i, lab in enumerate(labels) if lab.split(":")[-1] == m.lower()) for m in markers]
    pts = raw["data"]["points"][:3, idx].mean(axis=1).T
    unit = {"mm": 1e-3, "m": 1.0}[raw["parameters"]["POINT"]["UNITS"]["value"][0].strip()]
    ok = np.all(pts != 0.0, axis=1)
    assert whole.n_samples == raw["data"]["points"].shape[2]
    assert whole.dt == pytest.approx(1.0 / raw["parameters"]["POINT"]["RATE"]["value"][0])
    np.testing.assert_allclose(whole.position[ok], pts[ok] * unit, atol=1e-6)
    # The reach (about 40 cm, at most 1 s) is found and cut.
    reach = read_c3d(path, marker=list(markers))[0]
    assert 0.35 < np.linalg.norm(reach.position[-1] - reach.position[0]) < 0.45
    assert reach.n_samples * reach.dt <= 1.2


def test_plug_in_gait_25hz_whose_block_counts_disagree_converts(tmp_path):
    path, _ = c3d_vendors.vicon_plug_in_gait_25hz(tmp_path)
    out = tmp_path / "pig.csv"
    r = subprocess.run([_console_script(), "convert", str(path), str(out), "--marker", "RWRA", "RWRB"],
                       capture_output=True, text=True, timeout=HANG_S)
    assert r.returncode == 0, r.stderr
    t = read(out)[0]
    assert t.dt == 0.04 and t.metadata["marker"] == "RWRA+RWRB" and t.participant == "Subj"


def test_optotrak_whose_header_counts_1149_frames_is_read_not_called_truncated(tmp_path):
    path, markers = c3d_vendors.optotrak(tmp_path)
    assert int.from_bytes(path.read_bytes()[8:10], "little") == 1149
    whole = read_c3d(path, marker=markers[0], segment=False)[0]
    assert whole.n_samples == 29 and whole.dt == pytest.approx(1 / 30)


def _console_script() -> str:
    script = Path(sys.executable).with_name("kinencode")
    assert script.is_file(), f"no console script beside {sys.executable}"
    return str(script)


def test_isolation_is_cheap_per_file(tmp_path):
    # ezc3d runs in one long-lived process: after its start, a small file costs milliseconds, not a new interpreter.
    paths = []
    for i in range(20):
        (tmp_path / str(i)).mkdir()
        paths.append(c3d_vendors.bts(tmp_path / str(i))[0])
    read_c3d(paths[0], marker="r.wrist")
    times = []
    for p in paths:
        start = time.perf_counter()
        read_c3d(p, marker="r.wrist")
        times.append(time.perf_counter() - start)
    assert statistics.median(times) < 0.1, times


# --- round trips ---------------------------------------------------------------------------------------------------

def test_round_trip_ezc3d_and_c3d_package(tmp_path):
    t = _reach(first_frame=12)
    n = t.n_samples
    extras = {t.id: {"c": np.linspace(1, 0.3, n), "eps": np.linspace(0, 1, n),
                     "alpha_x": (np.arange(n) % 2).astype(float)}}
    out = write_c3d(TrialSet([t]), tmp_path / "rt.c3d", extras=extras)
    assert out == tmp_path / "rt.c3d" and not list(tmp_path.glob(".*"))
    back = read_c3d(out, segment=False)[0]
    assert back.id == "rt" and back.participant == "P001" and back.label == 1 and back.dt == pytest.approx(0.01)
    assert back.metadata["first_frame"] == 12
    np.testing.assert_allclose(back.position, t.position, rtol=0, atol=1e-6)  # float32 mm
    # The independent pure-Python reader sees the same point, rate, frames and analog extras.
    with out.open("rb") as f:
        r = c3d_pkg.Reader(f)
        assert [s.strip() for s in r.point_labels] == ["P001:WRIST"]
        assert r.point_rate == pytest.approx(100.0)
        assert r.header.first_frame == 13  # 1-based in the file
        frames = list(r.read_frames())
    pts = np.array([fr[1][0, :3] for fr in frames]) / 1000.0
    ana = np.array([fr[2][:, 0] for fr in frames])
    np.testing.assert_allclose(pts, t.position, atol=1e-6)
    assert [s.strip() for s in r.analog_labels] == ["c", "eps", "alpha_x"]
    np.testing.assert_allclose(ana, np.stack([extras[t.id][k] for k in ("c", "eps", "alpha_x")], 1), atol=1e-6)
    rate, ch = read_c3d_analogs(out)
    assert rate == pytest.approx(100.0)
    np.testing.assert_allclose(ch["eps"], extras[t.id]["eps"], atol=1e-6)


def test_round_trip_then_segment_finds_the_reach(tmp_path):
    # Rest before and after: segmentation returns the moving part, starting and ending near the thresholds.
    t = _reach(n=80)
    p = np.concatenate([np.repeat(t.position[:1], 30, 0), t.position, np.repeat(t.position[-1:], 30, 0)])
    whole = Trial.from_position("pad", "", None, 0.01, p)
    out = write_c3d(whole, tmp_path / "pad.c3d", units="m")
    got = read(out)[0]
    assert 25 <= got.metadata["first_frame"] <= 36
    assert 75 <= got.n_samples <= 90
    assert got.participant == "" and got.label is None


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(units=st.sampled_from(["mm", "cm", "m"]), n=st.integers(2, 60), scale=st.floats(0.01, 2.0),
       rate=st.sampled_from([50.0, 100.0, 120.0, 250.0]))
def test_round_trip_property(tmp_path, units, n, scale, rate):
    rng = np.random.default_rng(n)
    p = rng.normal(size=(n, 3)) * scale
    t = Trial.from_position("x", "S", 0, 1.0 / rate, p)
    back = read_c3d(write_c3d(t, tmp_path / f"p_{units}.c3d", units=units), segment=False)[0]
    assert back.dt == pytest.approx(1.0 / rate)
    np.testing.assert_allclose(back.position, p, rtol=2e-7, atol=1e-7 * scale)


def test_several_trials_need_a_folder(tmp_path):
    ts = TrialSet([_reach(tid="a"), _reach(tid="b", label=0)])
    with pytest.raises(ValueError, match=r"two\.c3d.*folder"):
        write_c3d(ts, tmp_path / "two.c3d")
    assert not any(tmp_path.iterdir())
    folder = write_c3d(ts, tmp_path / "out")
    assert sorted(q.name for q in folder.iterdir()) == ["a.c3d", "b.c3d"]
    assert read_c3d(folder / "b.c3d", segment=False)[0].label == 0


def test_failed_write_leaves_nothing(tmp_path):
    ts = TrialSet([_reach(tid="a"), _reach(tid="b")])
    bad = {"b": {"c": np.zeros(3)}}  # wrong length
    with pytest.raises(ValueError, match=r"trial b.*extra 'c'"):
        write_c3d(ts, tmp_path / "out", extras=bad)
    assert not (tmp_path / "out").exists()
    with pytest.raises(ValueError, match=r"unknown position unit 'inch'"):
        write_c3d(_reach(), tmp_path / "u.c3d", units="inch")
    assert not any(tmp_path.iterdir())


# --- bad input -----------------------------------------------------------------------------------------------------

def _raw_c3d(path: Path, positions_mm: np.ndarray, *, units="mm", labels=("S:WRIST",), events=None) -> Path:
    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [100.0]
    c["parameters"]["POINT"]["LABELS"]["value"] = list(labels)
    c["parameters"]["POINT"]["UNITS"]["value"] = [units]
    pts = np.ones((4, len(labels), positions_mm.shape[1]))
    pts[:3] = np.nan_to_num(positions_mm.transpose(2, 0, 1), nan=0.0)  # zeros = missing
    c["data"]["points"] = pts
    if events:
        c.add_parameter("EVENT", "USED", [len(events)])
        c.add_parameter("EVENT", "LABELS", [e[0] for e in events])
        c.add_parameter("EVENT", "CONTEXTS", ["Right"] * len(events))
        c.add_parameter("EVENT", "TIMES", np.array([[0.0] * len(events), [e[1] for e in events]]))
    c.write(str(path))
    return path


def test_unknown_units(tmp_path):
    p = _raw_c3d(tmp_path / "furlong.c3d", _reach().position[None] * 1000, units="furlong")
    with pytest.raises(ValueError, match=r"furlong\.c3d.*unknown position unit 'furlong'"):
        read_c3d(p)


def test_gap_filling_short_and_long(tmp_path):
    t = _reach(n=120)
    pos = t.position[None] * 1000
    short = pos.copy()
    short[0, 40:48] = np.nan
    got = read_c3d(_raw_c3d(tmp_path / "short.c3d", short), segment=False, frame="file")[0]
    np.testing.assert_allclose(got.position, t.position, atol=2e-4)  # cubic fill of a smooth path
    long = pos.copy()
    long[0, 40:60] = np.nan
    with pytest.raises(ValueError, match=r"long\.c3d.*S:WRIST.*gap of 20 frames \(40-59\)"):
        read_c3d(_raw_c3d(tmp_path / "long.c3d", long), segment=False)
    assert read_c3d(tmp_path / "long.c3d", segment=False, max_gap=25)[0].n_samples == 120


def test_no_movement_and_empty(tmp_path):
    still = np.repeat(np.array([[[100.0, 200.0, 50.0]]]), 200, axis=1)
    still += np.random.default_rng(0).normal(scale=0.01, size=still.shape)
    with pytest.raises(ValueError, match=r"still\.c3d.*no movement"):
        read_c3d(_raw_c3d(tmp_path / "still.c3d", still))
    # ezc3d cannot write a 0-frame file; a one-frame recording is the smallest "empty" one.
    one = _raw_c3d(tmp_path / "one.c3d", np.ones((1, 1, 3)))
    with pytest.raises(ValueError, match=r"one\.c3d.*too short"):
        read_c3d(one)
    with pytest.raises(ValueError, match=r"one\.c3d.*fewer than 2 frames"):
        read_c3d(one, segment=False)
    with pytest.raises(ValueError, match=r"none\.c3d.*nothing to write"):
        write_c3d(TrialSet([]), tmp_path / "none.c3d")


def test_events_cut_and_other_events_ignored(tmp_path):
    t = _reach(n=100)
    ev = [("Foot Strike", 0.05), ("Reach start", 0.20), ("Foot Strike", 0.30), ("Reach end", 0.70)]
    p = _raw_c3d(tmp_path / "ev.c3d", t.position[None] * 1000, events=ev)
    got = read_c3d(p, events=("Reach start", "Reach end"), frame="file")[0]
    assert got.metadata["first_frame"] == 20 and got.n_samples == 51
    np.testing.assert_allclose(got.position, t.position[20:71], atol=1e-6)
    with pytest.raises(ValueError, match=r"ev\.c3d.*'Grasp'.*Foot Strike"):
        read_c3d(p, events=("Grasp", "Release"))


def test_not_a_c3d(tmp_path):
    p = tmp_path / "noise.c3d"
    p.write_bytes(bytes(range(256)) * 8)
    with pytest.raises(ValueError, match=r"noise\.c3d.*not a readable C3D"):
        read_c3d(p)
