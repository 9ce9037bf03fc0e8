"""MATLAB reader: v5 (scipy) and v7.3 (HDF5 written with h5py in MATLAB's layout) files of the original study."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest
import scipy.io

from kinencode.io import read
from kinencode.io.mat import read_mat
from kinencode.trials import TrialSet

# (phase, subphase, condition, trial number): one of each kind the reader must tell apart.
KINDS = [
    ("BASELINE", 1, 0, 1),        # baseline -> 0
    ("BASELINE", 2, 1, 2),        # baseline, whatever the condition -> 0
    ("ASSOCIATION", 3, 1, 61),    # CS+ association subphase 3 -> 1
    ("ASSOCIATION", 3, 0, 62),    # CS- -> None
    ("ASSOCIATION", 1, 1, 63),    # CS+ but subphase 1 -> None
    ("EXTINCTION", 1, 1, 90),     # CS+ extinction subphase 1 -> 1
    ("EXTINCTION", 2, 1, 91),     # CS+ extinction subphase 2 -> None
]
EXPECTED_LABELS = [0, 0, 1, None, None, 1, None]


def _velocity(k: int) -> np.ndarray:
    t = np.linspace(0, 1, 40 + 5 * k)
    bell = np.sin(np.pi * t) ** 2
    return np.stack([-150 * bell, 900 * bell * (1 + 0.01 * k), 120 * bell * np.cos(3 * t)], 1)  # mm/s


def _records(pid_offset: int = 0):
    return [dict(Phase=ph, Subphase=float(sp), Condition=float(c), Movement_Time=0.8 + 0.01 * k,
                 Trial_Number=float(n), Vxyzf=_velocity(k + pid_offset)) for k, (ph, sp, c, n) in enumerate(KINDS)]


def _write_v5(path: Path, data: dict[str, list[dict]]) -> None:
    dtype = [(f, object) for f in ("Phase", "Subphase", "Condition", "Movement_Time", "Trial_Number", "Vxyzf")]
    vd = {}
    for pid, recs in data.items():
        arr = np.zeros((1, len(recs)), dtype=dtype)
        for k, r in enumerate(recs):
            for f, v in r.items():
                arr[0, k][f] = v
        vd[pid] = arr
    scipy.io.savemat(str(path), {"VelocityData": vd})


def _write_v73(path: Path, data: dict[str, list[dict]]) -> None:
    """Write the layout MATLAB's ``save -v7.3`` produces.

    A 512-byte MATLAB header (userblock), then HDF5: ``/VelocityData`` is a group with ``MATLAB_class='struct'``;
    each participant field is a group (a 1xN struct array) whose fields are (N, 1) datasets of object references
    (MATLAB's 1xN dims reversed) into ``/#refs#``. Numbers are (1, 1) doubles, ``Vxyzf`` (T x 3) is stored as a
    (3, T) dataset, strings are (L, 1) uint16 char codes with ``MATLAB_class='char'``. A participant with a single
    trial is a scalar struct: its fields are stored directly in its group, not as references.
    """
    with h5py.File(str(path), "w", userblock_size=512) as f:
        refs = f.create_group("#refs#")
        counter = iter(range(10**6))
        vd = f.create_group("VelocityData")
        vd.attrs["MATLAB_class"] = np.bytes_("struct")

        def put(group, name, value):
            if isinstance(value, str):
                d = group.create_dataset(name, data=np.array([[ord(ch)] for ch in value], dtype=np.uint16))
                d.attrs["MATLAB_class"] = np.bytes_("char")
            else:
                d = group.create_dataset(name, data=np.atleast_2d(np.asarray(value, np.float64)).T)
                d.attrs["MATLAB_class"] = np.bytes_("double")
            return d

        for pid, recs in data.items():
            g = vd.create_group(pid)
            g.attrs["MATLAB_class"] = np.bytes_("struct")
            if len(recs) == 1:
                for field, value in recs[0].items():
                    put(g, field, value)
                continue
            for field in recs[0]:
                ds = g.create_dataset(field, shape=(len(recs), 1), dtype=h5py.ref_dtype)
                for k, r in enumerate(recs):
                    ds[k, 0] = put(refs, f"r{next(counter)}", r[field]).ref
    with open(path, "r+b") as f:
        head = b"MATLAB 7.3 MAT-file, Platform: GLNXA64, Created on: Mon Jan  1 00:00:00 2024 HDF5 schema 1.00 ."
        f.write(head.ljust(116) + b"\x00" * 8 + b"\x00\x02" + b"IM")


@pytest.fixture(params=["v5", "v7.3"])
def study(request, tmp_path):
    data = {"P006": _records(0), "P007": _records(3), "P008": _records(6)[2:3]}
    path = tmp_path / f"study_{request.param}.mat"
    (_write_v5 if request.param == "v5" else _write_v73)(path, data)
    return path, data


def test_labels_metadata_and_velocities(study):
    path, data = study
    ts = read_mat(path)
    assert isinstance(ts, TrialSet) and len(ts) == 7 + 7 + 1
    assert ts.dt == 0.01
    p6 = [t for t in ts if t.participant == "P006"]
    assert [t.label for t in p6] == EXPECTED_LABELS
    assert [t.metadata["phase"] for t in p6] == [k[0].lower() for k in KINDS]
    assert [t.metadata["condition"] for t in p6] == ["", "", "CS+", "CS-", "CS+", "CS+", "CS+"]
    assert [t.metadata["subphase"] for t in p6] == [k[1] for k in KINDS]
    assert [t.metadata["trial_number"] for t in p6] == [k[3] for k in KINDS]
    assert p6[2].id == "P006_T061"
    assert p6[3].metadata["movement_time"] == pytest.approx(0.83)
    for t, rec in zip(p6, data["P006"]):
        np.testing.assert_allclose(t.velocity, rec["Vxyzf"] / 1000.0)  # mm/s -> m/s
        np.testing.assert_allclose(t.position[0], 0.0)  # integrated from the origin
        np.testing.assert_allclose(t.position[-1], rec["Vxyzf"][:-1].sum(0) / 1000.0 * 0.01)
    single = ts.by_id("P008_T061")
    assert single.label == 1
    np.testing.assert_allclose(single.velocity, data["P008"][0]["Vxyzf"] / 1000.0)


def test_contrasts_work_on_the_metadata(study):
    ts = read_mat(study[0])
    fear = ts.with_contrast("cs+_vs_baseline")
    assert int(np.sum(fear.labels == 0)) == 2 * 2  # baseline trials of P006 and P007
    control = ts.with_contrast("cs-_vs_baseline")
    assert int(np.sum(control.labels == 1)) == 2  # one CS- trial each for P006, P007


def test_dispatch_by_extension(study):
    assert read(study[0]).ids == read_mat(study[0]).ids


def test_missing_variable_names_the_file(tmp_path):
    p = tmp_path / "other.mat"
    scipy.io.savemat(str(p), {"Something": np.zeros(3)})
    with pytest.raises(ValueError, match=r"other\.mat.*VelocityData.*Something"):
        read_mat(p)


def test_bad_trial_names_file_participant_and_trial(tmp_path):
    recs = _records()
    recs[2]["Vxyzf"] = recs[2]["Vxyzf"].copy()
    recs[2]["Vxyzf"][5, 1] = np.nan
    p = tmp_path / "bad.mat"
    _write_v5(p, {"P009": recs})
    with pytest.raises(ValueError, match=r"bad\.mat.*P009.*trial 61.*sample 5"):
        read_mat(p)


def test_empty_trial_is_an_error(tmp_path):
    recs = _records()
    recs[0]["Vxyzf"] = np.zeros((0, 3))
    p = tmp_path / "empty.mat"
    _write_v73(p, {"P010": recs})
    with pytest.raises(ValueError, match=r"empty\.mat.*P010.*trial 1"):
        read_mat(p)


def test_corrupt_file(tmp_path):
    p = tmp_path / "junk.mat"
    p.write_bytes(b"MATLAB 5.0 MAT-file" + b"\x00" * 50)
    with pytest.raises(ValueError, match=r"junk\.mat"):
        read_mat(p)


def test_a_file_that_crashes_scipy_is_one_clear_error_and_the_next_read_works(tmp_path):
    # One flipped bit (found by the fuzz test) makes scipy 1.x's loadmat die of SIGSEGV: the reader process dies
    # instead of the command, and the next file gets a new one.
    from kinencode.errors import InputError

    good = tmp_path / "good.mat"
    _write_v5(good, {"P006": _records(0), "P007": _records(3)[:1]})
    b = bytearray(good.read_bytes())
    b[1889] ^= 0x80
    bad = tmp_path / "bad.mat"
    bad.write_bytes(bytes(b))
    with pytest.raises(InputError, match=r"bad\.mat: not a readable MATLAB file") as err:
        read_mat(bad)
    assert "\n" not in str(err.value)
    assert len(read_mat(good)) == 8
