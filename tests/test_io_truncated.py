"""A truncated recording says what it lost (issue 35, item 9).

ezc3d reads a C3D file whose data section is cut short without a word, up to its last whole frame, and rewrites
the header's and POINT:FRAMES' counts to what it read (checked below, so that the reader's own count stays needed).
The reader compares the frames the file promises with those it holds: it refuses with one line naming the file and
both counts, or, asked to (``allow_truncated``, ``--allow-truncated``), reads them with a warning naming both.
"""

from __future__ import annotations

import subprocess
import sys
import warnings
from pathlib import Path

import c3d_vendors
import ezc3d
import pytest
from conftest import HANG_S, SHARED_DATA, require

from kinencode import io
from kinencode.defaults import load_study
from kinencode.errors import InputError, InputWarning
from kinencode.io.c3d import read_c3d

VICON = SHARED_DATA / "vicon_box_reach.c3d"
WHOLE_FRAMES = 580  # the Vicon recording's header and POINT:FRAMES


@pytest.fixture(scope="module")
def half(tmp_path_factory) -> Path:
    """The real Vicon recording cut to half its size."""
    require(VICON.is_file(), f"real recording {VICON} absent (shared data folder missing)")
    data = VICON.read_bytes()
    path = tmp_path_factory.mktemp("half") / "half.c3d"
    path.write_bytes(data[: len(data) // 2])
    return path


def _held(path: Path) -> int:
    return ezc3d.c3d(str(path))["data"]["points"].shape[2]


def test_ezc3d_reads_a_cut_file_silently_and_forgets_its_promise(half):
    c = ezc3d.c3d(str(half))
    held = c["data"]["points"].shape[2]
    assert held == 288 < WHOLE_FRAMES
    assert c["parameters"]["POINT"]["FRAMES"]["value"][0] == held
    assert c["header"]["points"]["last_frame"] - c["header"]["points"]["first_frame"] + 1 == held


def test_a_real_recording_cut_in_half_is_refused_naming_both_counts(half):
    with pytest.raises(InputError) as e:
        io.read(half)
    message = str(e.value)
    assert message.startswith(f"{half}: truncated: the file promises 580 frames but holds 288"), message
    assert "\n" not in message and "allow_truncated" in message


def test_asked_to_the_reader_keeps_what_is_there_and_warns_with_both_counts(half):
    with pytest.warns(InputWarning, match=rf"{half.name}: truncated: the file promises 580 frames but holds 288"):
        (short,) = io.read(half, segment=False, frame="file", allow_truncated=True)
    (whole,) = read_c3d(VICON, segment=False, frame="file")
    assert short.n_samples == 288
    assert short.position == pytest.approx(whole.position[:288], abs=0)
    with pytest.warns(InputWarning):
        assert load_study(half, allow_truncated=True).ids == ["half"]


def test_a_whole_recording_reads_without_a_warning():
    require(VICON.is_file(), f"real recording {VICON} absent (shared data folder missing)")
    with warnings.catch_warnings():
        warnings.simplefilter("error", InputWarning)
        assert read_c3d(VICON, segment=False)[0].n_samples == WHOLE_FRAMES


@pytest.mark.parametrize("vendor", sorted(c3d_vendors.VENDORS))
def test_every_vendor_file_cut_in_half_is_refused_and_read_when_asked(tmp_path, vendor):
    path, markers = c3d_vendors.VENDORS[vendor](tmp_path)
    promised = _held(path)  # ezc3d reads the whole file: what it holds (Optotrak's header says 1149, its data 29)
    cut = tmp_path / f"cut_{path.name}"
    data = path.read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    held = _held(cut)
    assert 0 < held < promised
    with pytest.raises(InputError, match=rf"^{cut}: truncated: the file promises {promised} frames but holds {held} "):
        read_c3d(cut, marker=list(markers), segment=False)
    with pytest.warns(InputWarning, match=rf"promises {promised} frames but holds {held}; reading the {held}$"):
        (t,) = read_c3d(cut, marker=list(markers), segment=False, allow_truncated=True)
    assert t.n_samples == held


def test_a_file_cut_inside_its_parameters_is_one_line_naming_it(half, tmp_path):
    # ezc3d raises on these itself: the reader's message, not the truncation check's, and on one line.
    for size in (700, 4000, 14000):
        p = tmp_path / f"cut{size}.c3d"
        p.write_bytes(VICON.read_bytes()[:size])
        with pytest.raises(InputError) as e:
            read_c3d(p, allow_truncated=True, timeout=5.0)
        assert str(e.value).startswith(f"{p}: not a readable C3D file") and "\n" not in str(e.value)


def _kinencode(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    script = Path(sys.executable).with_name("kinencode")
    return subprocess.run([str(script), *args], capture_output=True, text=True, timeout=HANG_S, cwd=cwd)


def test_convert_refuses_a_truncated_file_in_one_line_and_writes_nothing(half, tmp_path):
    r = _kinencode("convert", str(half), "out.csv", cwd=tmp_path)
    assert r.returncode == 2, r.stderr
    assert r.stderr.strip().splitlines() == [
        f"kinencode convert: error: {half}: truncated: the file promises 580 frames but holds 288 (an interrupted "
        f"copy?); --allow-truncated (allow_truncated=True) reads the 288 it holds"]
    assert list(tmp_path.iterdir()) == []


def test_convert_allow_truncated_writes_the_frames_held_and_warns_in_one_line(half, tmp_path):
    r = _kinencode("convert", str(half), "out.csv", "--allow-truncated", "--frame", "file", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert r.stderr.strip().splitlines() == [
        f"kinencode convert: warning: {half}: truncated: the file promises 580 frames but holds 288; reading the 288"]
    with pytest.warns(InputWarning):
        (direct,) = read_c3d(half, frame="file", allow_truncated=True)
    (back,) = io.read(tmp_path / "out.csv")
    assert back.n_samples == direct.n_samples
    assert back.position == pytest.approx(direct.position, abs=1e-12)


def test_data_of_another_command_takes_the_flag_too(half, tmp_path):
    # alter reads --data before its bundle: refused without the flag; with it, read (a warning) and on to --trial.
    r = _kinencode("alter", "--data", str(half), "--trial", "nosuch", cwd=tmp_path)
    assert r.returncode == 2 and "promises 580 frames but holds 288" in r.stderr, r.stderr
    r = _kinencode("alter", "--data", str(half), "--trial", "nosuch", "--allow-truncated", cwd=tmp_path)
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 2, r.stderr
    assert lines[0].startswith("kinencode alter: warning: ") and "holds 288; reading the 288" in lines[0]
    assert lines[1].startswith("kinencode alter: error: ") and "nosuch" in lines[1]


def test_a_tidy_csv_refuses_the_flag(tmp_path):
    require(VICON.is_file(), f"real recording {VICON} absent (shared data folder missing)")
    study = tmp_path / "s.csv"
    io.write(read_c3d(VICON), study)
    with pytest.raises(InputError, match=r"s\.csv: the option\(s\) allow_truncated apply only to motion-capture"):
        load_study(study, allow_truncated=True)


def test_every_command_with_data_takes_the_flag():
    import inspect

    from kinencode.cli.live import live_replay
    from kinencode.cli.main import COMMANDS

    with_data = [f for f in (*COMMANDS.values(), live_replay) if "data" in inspect.signature(f).parameters]
    assert {f.__name__ for f in with_data} >= {"train", "rank", "evaluate", "alter", "serve", "export", "publish",
                                               "live_replay"}
    assert [f.__name__ for f in with_data if "allow_truncated" not in inspect.signature(f).parameters] == []
