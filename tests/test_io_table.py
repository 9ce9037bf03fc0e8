"""The readers' table (kinencode.io.READERS): a new format is its reader, a row of the table and this test.

The toy format is a text file of wrist positions [mm] at 100 Hz, one "x y z" line per frame, read in the reader
process (numpy.loadtxt, through io.isolated) and cut into a reach by the motion-capture pipeline with the options
it is handed: nothing else in kinencode knows of it.
"""

from __future__ import annotations

from pathlib import Path

import c3d_vendors
import numpy as np
import pytest

from kinencode import io
from kinencode.cli.main import entrypoint
from kinencode.defaults import load_study
from kinencode.errors import InputError
from kinencode.io import isolated, mocap
from kinencode.trials import TrialSet

RATE = 100.0


def read_toy(path: Path, options: mocap.MocapOptions) -> TrialSet:
    """The toy format's reader: positions [mm] from the reader process, then the shared mocap pipeline."""
    rows = isolated.run("numpy:loadtxt", path, what="toy", library="numpy", ndmin=2)
    if rows.ndim != 2 or rows.shape[1] != 3:
        raise InputError(f"{path}: a toy file has 3 numbers a line, got shape {rows.shape}")
    trials = mocap.trials_from_points(["Toy:HAND"], rows[None], "mm", RATE, path, options, stem=path.stem)
    return TrialSet(trials, name=path.stem)


@pytest.fixture
def toy_format(monkeypatch) -> io.Reader:
    reader = io.Reader("toy", read_toy, mocap=True)
    monkeypatch.setitem(io.READERS, ".toy", (reader,))
    return reader


@pytest.fixture
def toy_file(tmp_path) -> Path:
    path = tmp_path / "reach.toy"
    np.savetxt(path, c3d_vendors.reach_mm(200, RATE, seed=5))
    return path


def test_a_toy_format_registered_in_the_table_is_read_by_load_study(toy_format, toy_file):
    (trial,) = load_study(toy_file, marker=("HAND",))
    whole = c3d_vendors.reach_mm(200, RATE, seed=5) * 1e-3
    assert io.reader_for(toy_file) is toy_format
    assert trial.id == "reach" and trial.participant == "Toy" and trial.dt == pytest.approx(0.01)
    assert trial.metadata["marker"] == "HAND" and trial.metadata["frame"] == "lab"
    # The speed cut kept the 40 cm reach and dropped the still frames around it.
    assert 50 < trial.n_samples < 200
    assert np.linalg.norm(trial.position[-1] - trial.position[0]) == pytest.approx(
        np.linalg.norm(whole[-1] - whole[0]), abs=0.02)


def test_the_options_reach_the_toy_reader(toy_format, toy_file):
    (trial,) = io.read(toy_file, marker="HAND", segment=False, frame="file", participant="P9", label=1)
    np.testing.assert_allclose(trial.position, c3d_vendors.reach_mm(200, RATE, seed=5) * 1e-3, atol=1e-9)
    assert (trial.participant, trial.label, trial.metadata["frame"]) == ("P9", 1, "file")
    options = io.MocapOptions(marker="HAND", segment=False, frame="file")
    assert io.read(toy_file, options)[0].n_samples == 200
    with pytest.raises(InputError, match=r"reach\.toy: no marker 'WRIST'; the file has 1 labels: Toy:HAND"):
        io.read(toy_file)


def test_convert_writes_the_toy_format_through_the_table(toy_format, toy_file, tmp_path, capsys):
    out = tmp_path / "reach.csv"
    entrypoint(["convert", str(toy_file), str(out), "--marker", "HAND", "--frame", "file"])
    assert "wrote 1 trial(s)" in capsys.readouterr().out
    (back,) = io.read(out)
    (direct,) = read_toy(toy_file, io.MocapOptions(marker="HAND", frame="file"))
    np.testing.assert_allclose(back.position, direct.position, atol=1e-12)


def test_the_reader_process_tells_a_tasks_bug_from_a_bad_file(toy_format, tmp_path):
    bad = tmp_path / "bad.toy"
    bad.write_text("1 2 3\n4 five 6\n")
    # numpy's ValueError is no InputError: the reader process reports it as a bug of the task, naming the file...
    with pytest.raises(RuntimeError, match=r"the toy reader failed on .*bad\.toy in its process:(.|\n)*ValueError"):
        io.read(bad, marker="HAND")
    # ...while a kinencode task's InputError is the file's fault: one line naming it.
    with pytest.raises(InputError, match=r"bad\.toy: not a readable MATLAB file"):
        isolated.run("kinencode.io.mat:load_records", bad, what="MATLAB", library="scipy.io")


def test_a_format_without_options_refuses_them(monkeypatch, tmp_path):
    monkeypatch.setitem(io.READERS, ".toy", (io.Reader("plain toy", lambda p: TrialSet([], name=p.stem)),))
    path = tmp_path / "x.toy"
    path.write_text("")
    assert len(io.read(path)) == 0
    with pytest.raises(InputError, match=r"x\.toy: the option\(s\) allow_truncated, marker apply only to motion"):
        io.read(path, marker="HAND", allow_truncated=True)


def test_an_unknown_suffix_lists_the_table(tmp_path):
    path = tmp_path / "x.trc"
    path.write_text("")
    readable = r"\(readable: \.csv, \.csv\.gz, \.c3d, \.mat\)"
    with pytest.raises(InputError, match=rf"x\.trc: unknown format '\.trc' {readable}"):
        io.read(path)


def test_the_reach_thresholds_are_one_set_of_constants():
    import inspect

    from kinencode.live.config import LiveConfig

    defaults = {k: v.default for k, v in inspect.signature(mocap.find_reaches).parameters.items()
                if v.default is not inspect.Parameter.empty}
    assert defaults == {"onset_speed": mocap.ONSET_SPEED, "offset_speed": mocap.OFFSET_SPEED,
                        "min_peak_speed": mocap.MIN_PEAK_SPEED}
    o, live = mocap.MocapOptions(), LiveConfig()
    assert (o.onset_speed, o.offset_speed, o.min_peak_speed, o.max_gap) == (0.024, 0.040, 0.1, mocap.MAX_GAP)
    assert (live.onset_speed, live.offset_speed, live.min_peak_speed) == (0.024, 0.040, 0.1)
