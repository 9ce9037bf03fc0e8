"""Every reader against random truncations and bit flips of real and written files (hypothesis).

The only outcomes allowed are an :class:`~kinencode.errors.InputError` (naming the file, on one line) or a read
whose trials are usable (finite samples, a positive dt), each within 10 s. Examples are bounded and derandomised,
so the whole file runs in well under a minute and fails the same way twice.
"""

from __future__ import annotations

import time
from pathlib import Path

import c3d_vendors
import numpy as np
import pytest
from conftest import SHARED_DATA, require
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_io_mat import _records, _write_v5, _write_v73

from kinencode import Trial, TrialSet, io
from kinencode.errors import InputError
from kinencode.io.c3d import write_c3d
from kinencode.io.nexus import write_nexus

VICON = SHARED_DATA / "vicon_box_reach.c3d"
LIMIT_S = 10.0
EXAMPLES = 60


def _trial(tid: str = "t1", n: int = 90) -> Trial:
    s = np.linspace(0, 1, n)
    prog = 10 * s**3 - 15 * s**4 + 6 * s**5
    still = np.ones(20)
    p = np.stack([0.05 - 0.07 * prog, 0.1 + 0.38 * prog, 0.02 + 0.09 * np.sin(np.pi * s)], 1)
    p = np.concatenate([p[:1] * still[:, None], p, p[-1:] * still[:, None]])
    return Trial.from_position(tid, "P001", 1, 0.01, p, phase="baseline")


def _seeds(folder: Path) -> dict[str, tuple[bytes, str, dict]]:
    """name -> (file bytes, file name, read options) of every format, written here (and the real Vicon file)."""
    study = TrialSet([_trial("t1"), _trial("t2", 70).replace(label=0)])
    out: dict[str, tuple[bytes, str, dict]] = {}
    io.write(study, folder / "s.csv")
    out["tidy_csv"] = ((folder / "s.csv").read_bytes(), "s.csv", {})
    io.write(study, folder / "s.csv.gz")
    out["tidy_csv_gz"] = ((folder / "s.csv.gz").read_bytes(), "s.csv.gz", {})
    write_nexus(_trial(), folder / "n.csv")
    out["nexus"] = (b"\xef\xbb\xbf" + (folder / "n.csv").read_bytes(), "n.csv", {"marker": "WRIST"})
    write_c3d(_trial(), folder / "k.c3d")
    out["c3d_kinencode"] = ((folder / "k.c3d").read_bytes(), "k.c3d", {"marker": "WRIST", "timeout": 3.0})
    for vendor in ("vicon_pig_25hz", "motion_analysis_int16"):
        (folder / vendor).mkdir()
        path, markers = c3d_vendors.VENDORS[vendor](folder / vendor)
        out[f"c3d_{vendor}"] = (path.read_bytes(), path.name, {"marker": list(markers), "timeout": 3.0})
    if VICON.is_file():
        out["c3d_vicon_real"] = (VICON.read_bytes(), "v.c3d", {"marker": "WRIST", "timeout": 3.0})
    data = {"P006": _records(0), "P007": _records(3)[:1]}
    _write_v5(folder / "m5.mat", data)
    out["mat_v5"] = ((folder / "m5.mat").read_bytes(), "m5.mat", {})
    _write_v73(folder / "m73.mat", data)
    out["mat_v73"] = ((folder / "m73.mat").read_bytes(), "m73.mat", {})
    return out


@pytest.fixture(scope="module")
def seeds(tmp_path_factory) -> dict[str, tuple[bytes, str, dict]]:
    return _seeds(tmp_path_factory.mktemp("seeds"))


def _mutations(size: int):
    """(cut or None, [(byte offset, bit mask), ...]): a truncation, bit flips, or both."""
    flips = st.lists(st.tuples(st.integers(0, size - 1), st.sampled_from([1, 2, 4, 8, 16, 32, 64, 128])),
                     min_size=0, max_size=8)
    cut = st.one_of(st.none(), st.integers(0, size - 1))
    return st.tuples(cut, flips).filter(lambda m: m[0] is not None or m[1])


def _check_usable(result: TrialSet) -> None:
    assert isinstance(result, TrialSet) and len(result) >= 1
    for t in result:
        assert t.dt > 0 and np.isfinite(t.dt)
        assert t.n_samples >= 1
        assert np.all(np.isfinite(t.position)) and np.all(np.isfinite(t.velocity))


@pytest.mark.parametrize("name", ["tidy_csv", "tidy_csv_gz", "nexus", "c3d_kinencode", "c3d_vicon_pig_25hz",
                                  "c3d_motion_analysis_int16", "c3d_vicon_real", "mat_v5", "mat_v73"])
def test_a_damaged_file_is_read_or_one_clear_error(seeds, tmp_path_factory, name):
    require(name in seeds, f"real recording {VICON} absent (shared data folder missing)")
    data, filename, options = seeds[name]
    folder = tmp_path_factory.mktemp(name)
    # Flips are drawn over the whole file for small ones, over the header and metadata for the large C3D ones
    # (a flip in a sample is a wrong number, not a malformed file, and the first 16 kB is where readers get lost).
    span = min(len(data), 16384)

    @settings(max_examples=EXAMPLES, deadline=None, derandomize=True, database=None,
              suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
    @given(_mutations(span))
    def run(mutation):
        cut, flips = mutation
        b = bytearray(data)
        for offset, mask in flips:
            b[offset] ^= mask
        if cut is not None:
            b = b[:cut]
        path = folder / filename
        path.write_bytes(bytes(b))
        start = time.perf_counter()
        try:
            result = io.read(path, **options)
        except InputError as e:
            message = str(e)
            assert str(path) in message and "\n" not in message, message
        else:
            _check_usable(result)
        assert time.perf_counter() - start < LIMIT_S

    run()
