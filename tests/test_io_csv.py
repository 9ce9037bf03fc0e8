"""The tidy CSV contract: lossless round trip, velocity-only trials, and clear errors that write nothing."""

import gzip

import numpy as np
import pytest

from kinencode import Trial, TrialSet, io
from kinencode.errors import InputError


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


def _tidy_text() -> str:
    return "trial,participant,label,t,x,y,z\n" + "".join(f"a,P,1,{i / 100},0,{i / 100},0\n" for i in range(5))


@pytest.mark.parametrize("bom, newline", [(True, "\n"), (False, "\r\n"), (True, "\r\n")])
def test_byte_order_mark_and_crlf_line_ends(tmp_path, bom, newline):
    for name in ("s.csv", "s.csv.gz"):
        data = (b"\xef\xbb\xbf" if bom else b"") + _tidy_text().replace("\n", newline).encode()
        path = tmp_path / name
        path.write_bytes(gzip.compress(data) if name.endswith(".gz") else data)
        (t,) = io.read(path)
        assert t.id == "a" and t.label == 1 and t.n_samples == 5
        np.testing.assert_allclose(t.position[:, 1], np.arange(5) / 100)


@pytest.mark.parametrize("label", ["2", "yes", "-1", "0.5", "nan"])
def test_a_label_other_than_0_1_or_empty_names_file_trial_and_line(tmp_path, label):
    path = tmp_path / "labels.csv"
    path.write_text(_tidy_text().replace("a,P,1,0.02,", f"b,P,{label},0.02,"))
    with pytest.raises(InputError, match=rf"labels\.csv: trial b, line 4: label '{label}' is not 0, 1 or empty"):
        io.read(path)


def test_labels_1_0_and_empty_are_read_and_a_label_may_not_change_within_a_trial(tmp_path):
    path = tmp_path / "ok.csv"
    path.write_text(_tidy_text().replace(",1,", ",1.0,"))
    assert io.read(path)[0].label == 1
    path.write_text(_tidy_text().replace("a,P,1,0.03,", "a,P,0,0.03,"))
    with pytest.raises(InputError, match=r"ok\.csv: trial a, line 5: the label changes within the trial"):
        io.read(path)


@pytest.mark.parametrize("cut", [5, 30, -20, -4])
def test_a_truncated_csv_gz_is_one_clear_error(tmp_path, cut):
    whole = gzip.compress((_tidy_text() + "".join(
        f"c,P,0,{i / 100},0,{i / 100},0\n" for i in range(400))).encode())
    path = tmp_path / "cut.csv.gz"
    path.write_bytes(whole[:cut])
    with pytest.raises(InputError, match=r"cut\.csv\.gz: .*(truncated|gzip)"):
        io.read(path)


@pytest.mark.parametrize("data, message", [
    ("trial,t,x,y,z\n".encode("utf-16"), r"UTF-16 text"),
    (b"trial;participant;label;t;x;y;z\na;P;1;0;0;0;0\n", r"separated by ';'"),
    (b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR\xff\xd8", r"not UTF-8 text"),
    (b"trial,t,x,y,z\na,0,1,2,3\na,0.01,1,2\n", r"line 3 has fewer cells than the header"),
    (b"trial,t,x,y,z\na,0.01,1,2,3\na,0.01,1,2,3\n", r"trial a, line 3: time does not increase"),
    (b"trial,t,x,y,z\na,0,1,2,inf\n", r"trial a, line 2: column z is not finite"),
    (b"trial,participant,label,t\n", r"needs x,y,z"),
    (b"trial,t,x,y,z\n", r"no samples"),
])
def test_bytes_that_are_no_tidy_csv_are_one_clear_error(tmp_path, data, message):
    path = tmp_path / "bad.csv"
    path.write_bytes(data)
    with pytest.raises(InputError, match=rf"bad\.csv: .*{message}"):
        io.read(path)
