"""The tidy CSV contract: lossless round trip, velocity-only trials, and clear errors that write nothing."""

import numpy as np
import pytest

from kinencode import Trial, TrialSet, io


def _study():
    rng = np.random.default_rng(0)
    out = []
    for i in range(4):
        v = rng.normal(scale=0.3, size=(20 + i, 3))
        out.append(Trial.from_velocity(f"P1_{i}", "P1", [1, 0, None, 0][i], 0.01, v, (0.0, 0.01 * i, 0.05),
                                       phase="baseline", trial_number=i + 1, target="blue"))
    return TrialSet(out)


@pytest.mark.parametrize("name", ["study.csv", "study.csv.gz"])
def test_round_trip_is_lossless(tmp_path, name):
    s = _study()
    io.write(s, tmp_path / name)
    back = io.read(tmp_path / name)
    assert back.ids == s.ids and back.labels.tolist() == s.labels.tolist()
    for a, b in zip(s, back):
        np.testing.assert_array_equal(a.position, b.position)
        np.testing.assert_array_equal(a.velocity, b.velocity)
        assert a.metadata == b.metadata and a.dt == b.dt


def test_velocity_only_trials_integrate_from_x0(tmp_path):
    path = tmp_path / "v.csv"
    path.write_text("trial,participant,label,t,vx,vy,vz,x0,y0,z0\n"
                    "a,P,1,0.0,1.0,0,0,0.5,0,0\na,P,1,0.01,1.0,0,0,0.5,0,0\na,P,1,0.02,0,0,0,0.5,0,0\n")
    (t,) = io.read(path)
    np.testing.assert_allclose(t.position[:, 0], [0.5, 0.51, 0.52])
    assert t.label == 1 and t.dt == pytest.approx(0.01)


@pytest.mark.parametrize("body, message", [
    ("trial,t,x,y,z\na,0,1,2,nan\n", r"trial a, line 2: column z is not finite"),
    ("trial,t,x,y,z\na,0,1,2,oops\n", r"column z is not a number"),
    ("trial,t,q\na,0,1\n", r"needs x,y,z"),
    ("trial,t,x,y,z,phase\na,0,1,2,3,p\na,0.01,1,2,3,q\n", r"phase.*not constant"),
    ("", r"empty file"),
])
def test_bad_csv_names_file_trial_and_problem(tmp_path, body, message):
    path = tmp_path / "bad.csv"
    path.write_text(body)
    with pytest.raises(ValueError, match=message) as err:
        io.read(path)
    assert "bad.csv" in str(err.value)


def test_a_failed_write_leaves_nothing(tmp_path, monkeypatch):
    s = _study()
    target = tmp_path / "out.csv"
    target.write_text("precious")
    import kinencode.io.tidy_csv as mod

    def boom(x):
        raise RuntimeError("disk full")

    monkeypatch.setattr(mod, "_format_value", boom)
    with pytest.raises(RuntimeError):
        io.write(s, target)
    assert target.read_text() == "precious"
    assert [p.name for p in tmp_path.iterdir()] == ["out.csv"]


def test_mocap_options_on_a_tidy_csv_are_a_clear_error(tmp_path):
    io.write(_study(), tmp_path / "s.csv")
    with pytest.raises(ValueError, match="s.csv: the option.*marker.*apply only to motion-capture files"):
        io.read(tmp_path / "s.csv", marker="WRIST")


def test_writing_into_a_missing_folder_is_an_error_not_a_new_tree(tmp_path):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        io.write(_study(), tmp_path / "no" / "such" / "s.csv")
    assert list(tmp_path.iterdir()) == []


def test_several_trials_to_a_folder_become_one_c3d_each(tmp_path):
    s = _study()
    (tmp_path / "c3d").mkdir()
    io.write(s, tmp_path / "c3d")
    assert sorted(p.name for p in (tmp_path / "c3d").iterdir()) == sorted(f"{i}.c3d" for i in s.ids)
