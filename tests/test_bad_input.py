"""The bad-input corpus (issue 14): every case runs the `kinencode` command line on a bad file, bundle or flag and
asserts exit status 2, exactly one line on stderr that names the file, trial, line or flag and the problem (never
a traceback), and nothing left at the output path (nor a temporary file beside it).

Each case is ``(command line, output path)`` built in a fresh folder, and a pattern the one line must match.
Commands are chosen to fail before heavy work: `convert` for the readers, `alter --trial` for bundles and flags.
The corpus runs through :func:`kinencode.cli.main.entrypoint` (what the console script calls) in this process;
one case of each category also runs through the installed console script, in a process of its own.
"""

from __future__ import annotations

import dataclasses
import gzip
import json
import os
import shutil
import subprocess
import sys
import warnings
from collections.abc import Callable
from pathlib import Path

import c3d_vendors
import h5py
import numpy as np
import pytest
import scipy.io

KINENCODE = Path(sys.executable).with_name("kinencode")
TRIAL = "P006_T001"  # a trial of the embedded study


@dataclasses.dataclass(frozen=True)
class Case:
    """One bad input: ``build(folder)`` writes the input and returns (arguments, output path); ``says`` is a regex."""

    category: str
    name: str
    build: Callable[[Path], tuple[list[str], Path]]
    says: str
    xfail: str = ""


def _tidy(rows: int = 5, trial: str = "a", label: str = "1") -> str:
    return "".join(f"{trial},P,{label},{i / 100},0,{0.1 * i},0\n" for i in range(rows))


HEADER = "trial,participant,label,t,x,y,z\n"


def _convert_file(name: str, data: bytes | str, *extra: str) -> Callable[[Path], tuple[list[str], Path]]:
    def build(d: Path) -> tuple[list[str], Path]:
        src = d / name
        src.write_bytes(data.encode() if isinstance(data, str) else data)
        return ["convert", str(src), str(d / "out.csv"), *extra], d / "out.csv"

    return build


def _convert_built(make: Callable[[Path], Path], *extra: str) -> Callable[[Path], tuple[list[str], Path]]:
    def build(d: Path) -> tuple[list[str], Path]:
        return ["convert", str(make(d)), str(d / "out.csv"), *extra], d / "out.csv"

    return build


# --- CSV ---------------------------------------------------------------------------------------------------------

def _csv_cases() -> list[Case]:
    rng = np.random.default_rng(0)
    garbage = b"\x89PNG\r\n\x1a\n" + rng.integers(0, 256, 3000, dtype=np.uint8).tobytes()
    long_gz = gzip.compress((HEADER + _tidy(2000)).encode())
    cases = [
        ("empty", "s.csv", b"", r"s\.csv: empty file"),
        ("header_only", "s.csv", HEADER, r"s\.csv: no samples"),
        ("no_position_nor_velocity", "s.csv", "trial,participant,label,t,q\na,P,1,0,1\n", r"s\.csv: needs x,y,z "
                                                                                          r".*vx,vy,vz"),
        ("no_time_column", "s.csv", "trial,x,y,z\na,0,0,0\n", r"s\.csv: missing column\(s\) t\b"),
        ("word_for_a_number", "s.csv", HEADER + _tidy(2) + "a,P,1,0.02,0,oops,0\n",
         r"s\.csv: trial a, line 4: column y is not a number: 'oops'"),
        ("nan", "s.csv", HEADER + _tidy(2) + "a,P,1,0.02,0,nan,0\n",
         r"s\.csv: trial a, line 4: column y is not finite"),
        ("inf", "s.csv", HEADER + _tidy(2) + "a,P,1,0.02,inf,0,0\n",
         r"s\.csv: trial a, line 4: column x is not finite"),
        ("time_backwards", "s.csv", HEADER + _tidy(3) + "a,P,1,0.01,0,0.5,0\n",
         r"s\.csv: trial a, line 5: time does not increase"),
        ("label_2", "s.csv", HEADER + _tidy(3, "b", "2"), r"s\.csv: trial b, line 2: label '2' is not 0, 1 or empty"),
        ("label_yes", "s.csv", HEADER + _tidy(3) + _tidy(3, "c", "yes"),
         r"s\.csv: trial c, line 5: label 'yes' is not 0, 1 or empty"),
        ("label_changes", "s.csv", HEADER + _tidy(2) + "a,P,0,0.02,0,0.2,0\n",
         r"s\.csv: trial a, line 4: the label changes within the trial"),
        ("binary_garbage", "s.csv", garbage, r"s\.csv: .*not UTF-8 text"),
        ("semicolons", "s.csv", HEADER.replace(",", ";") + _tidy(3).replace(",", ";"), r"s\.csv: .*separated by ';'"),
        ("utf16", "s.csv", (HEADER + _tidy(3)).encode("utf-16"), r"s\.csv: the file is UTF-16 text"),
        ("short_row", "s.csv", HEADER + _tidy(2) + "a,P,1,0.02,0\n", r"s\.csv: line 4 has fewer cells than the header"),
        ("long_row", "s.csv", HEADER + _tidy(2) + "a,P,1,0.02,0,0,0,9\n", r"s\.csv: line 4 has more cells than the "
                                                                          r"header"),
        ("truncated_gz", "s.csv.gz", long_gz[: len(long_gz) // 2], r"s\.csv\.gz: .*truncated"),
        ("gz_that_is_not_gzip", "s.csv.gz", HEADER + _tidy(3), r"s\.csv\.gz: not a readable gzip file"),
        ("unknown_input_format", "s.txt", HEADER + _tidy(3), r"s\.txt: unknown format '\.txt'"),
    ]
    return [Case("csv", name, _convert_file(file, data), says) for name, file, data, says in cases]


# --- C3D ---------------------------------------------------------------------------------------------------------

def _bts(d: Path) -> bytes:
    (d / "src").mkdir()
    return c3d_vendors.bts(d / "src")[0].read_bytes()


def _c3d_cut(n: int) -> Callable[[Path], Path]:
    def make(d: Path) -> Path:
        p = d / "cut.c3d"
        p.write_bytes(_bts(d)[:n])
        return p

    return make


def _c3d_patched(offset: int, value: int) -> Callable[[Path], Path]:
    def make(d: Path) -> Path:
        b = bytearray(_bts(d))
        b[offset] = value
        p = d / "bad.c3d"
        p.write_bytes(bytes(b))
        return p

    return make


def _c3d_no_points(d: Path) -> Path:
    import ezc3d

    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [100.0]
    c["parameters"]["ANALOG"]["RATE"]["value"] = [1000.0]
    c["parameters"]["ANALOG"]["LABELS"]["value"] = ["EMG1"]
    c["parameters"]["ANALOG"]["UNITS"]["value"] = ["V"]
    c["data"]["points"] = np.zeros((4, 0, 20))
    c["data"]["analogs"] = np.zeros((1, 1, 200))
    p = d / "analogs_only.c3d"
    c.write(str(p))
    return p


def _c3d_random(signature: bool) -> Callable[[Path], Path]:
    def make(d: Path) -> Path:
        b = bytearray(np.random.default_rng(1).integers(0, 256, 6000, dtype=np.uint8).tobytes())
        if signature:
            b[0], b[1] = 2, 0x50
        p = d / "noise.c3d"
        p.write_bytes(bytes(b))
        return p

    return make


def _c3d_vendor(d: Path) -> Path:
    (d / "src").mkdir()
    return c3d_vendors.bts(d / "src")[0]


def _c3d_cases() -> list[Case]:
    return [
        Case("c3d", "empty", _convert_file("e.c3d", b""), r"e\.c3d: not a readable C3D file: the file is empty"),
        Case("c3d", "random_bytes", _convert_built(_c3d_random(False)), r"noise\.c3d: not a readable C3D file"),
        Case("c3d", "random_bytes_with_signature", _convert_built(_c3d_random(True)), r"noise\.c3d: not a readable C3D "
                                                                                      r"file"),
        Case("c3d", "truncated_in_header", _convert_built(_c3d_cut(300)), r"cut\.c3d: .*shorter than the 512-byte "
                                                                          r"header"),
        # ezc3d loops on this one: its process is stopped after READ_TIMEOUT_S.
        Case("c3d", "truncated_in_parameters", _convert_built(_c3d_cut(700)), r"cut\.c3d: not a readable C3D file"),
        Case("c3d", "truncated_in_parameters_later", _convert_built(_c3d_cut(1200)), r"cut\.c3d: not a readable C3D "
                                                                                     r"file"),
        Case("c3d", "truncated_at_the_data", _convert_built(_c3d_cut(1536), "--marker", "r.wrist"),
             r"cut\.c3d: not a readable C3D file"),
        Case("c3d", "truncated_after_two_frames", _convert_built(_c3d_cut(1536 + 2 * 64), "--marker", "r.wrist"),
             r"cut\.c3d: truncated: the file promises \d+ frames but holds 2 "),
        Case("c3d", "bad_signature", _convert_built(_c3d_patched(1, 0x51)), r"bad\.c3d: .*bad header signature"),
        Case("c3d", "unknown_marker", _convert_built(_c3d_vendor, "--marker", "LWRA"),
             r"bts\.c3d: no marker 'LWRA'; the file has 4 labels: r\.shoulder"),
        Case("c3d", "no_points", _convert_built(_c3d_no_points), r"analogs_only\.c3d: no points in the file"),
    ]


# --- Nexus CSV ---------------------------------------------------------------------------------------------------

def _nexus(rate: str = "100", bom: bool = False) -> str:
    lines = ["Trajectories", rate, ",,S:WRIST,,", "Frame,Sub Frame,X,Y,Z", ",,mm,mm,mm"]
    lines += [f"{i + 1},0,0,{4 * i},0" for i in range(100)]
    return ("\ufeff" if bom else "") + "\n".join(lines) + "\n"


def _nexus_cases() -> list[Case]:
    return [
        Case("nexus", "truncated_header", _convert_file("n.csv", "Trajectories\n100\n,,S:WRIST,,\n"),
             r"n\.csv: the Trajectories block at line 1 is truncated"),
        Case("nexus", "unknown_marker", _convert_file("n.csv", _nexus(), "--marker", "INDEX"),
             r"n\.csv: no marker 'INDEX'; the file has 1 labels: S:WRIST"),
        Case("nexus", "unknown_marker_after_a_bom", _convert_file("n.csv", _nexus(bom=True), "--marker", "INDEX"),
             r"n\.csv: no marker 'INDEX'"),
        Case("nexus", "rate_not_a_number", _convert_file("n.csv", _nexus(rate="fast")),
             r"n\.csv: line 2: expected the rate in Hz, got 'fast'"),
    ]


# --- .mat --------------------------------------------------------------------------------------------------------

def _mat_other_layout(d: Path) -> Path:
    p = d / "other.mat"
    scipy.io.savemat(p, {"Markers": np.zeros((10, 3)), "Rate": 100.0})
    return p


def _mat_not_a_struct(d: Path) -> Path:
    p = d / "flat.mat"
    scipy.io.savemat(p, {"VelocityData": np.zeros((10, 3))})
    return p


def _mat_v73_other_layout(d: Path) -> Path:
    p = d / "other73.mat"
    with h5py.File(p, "w") as f:
        f["Markers"] = np.zeros((3, 10))
    return p


def _mat_cases() -> list[Case]:
    noise = np.random.default_rng(2).integers(0, 256, 4000, dtype=np.uint8).tobytes()
    return [
        Case("mat", "random_bytes", _convert_file("r.mat", noise), r"r\.mat: not a readable MATLAB file"),
        Case("mat", "other_layout", _convert_built(_mat_other_layout),
             r"other\.mat: no variable 'VelocityData' \(variables: Markers, Rate\)"),
        Case("mat", "velocity_data_not_a_struct", _convert_built(_mat_not_a_struct),
             r"flat\.mat: 'VelocityData' must be a 1x1 struct"),
        Case("mat", "v73_other_layout", _convert_built(_mat_v73_other_layout),
             r"other73\.mat: no variable 'VelocityData' \(variables: Markers\)"),
    ]


# --- bundles -----------------------------------------------------------------------------------------------------

def _bundle(change: Callable[[Path], None]) -> Callable[[Path], tuple[list[str], Path]]:
    from kinencode_assets import DEFAULT_BUNDLE

    def build(d: Path) -> tuple[list[str], Path]:
        b = d / "bundle"
        shutil.copytree(DEFAULT_BUNDLE, b)
        change(b)
        return ["alter", "--bundle", str(b), "--trial", TRIAL, "--out", str(d / "out.csv")], d / "out.csv"

    return build


def _rewrite_manifest(b: Path, **changes) -> None:
    m = json.loads((b / "manifest.json").read_text())
    m.update(changes)
    (b / "manifest.json").write_text(json.dumps(m))


def _truncate_npz_and_its_checksum(b: Path) -> None:
    import hashlib

    f = b / "tables.npz"
    f.write_bytes(f.read_bytes()[:200])
    m = json.loads((b / "manifest.json").read_text())
    m["files"]["tables.npz"] = hashlib.sha256(f.read_bytes()).hexdigest()
    (b / "manifest.json").write_text(json.dumps(m))


def _flip_a_byte(b: Path) -> None:
    data = bytearray((b / "tables.npz").read_bytes())
    data[len(data) // 2] ^= 0x01
    (b / "tables.npz").write_bytes(bytes(data))


def _bundle_elsewhere(make: Callable[[Path], Path]) -> Callable[[Path], tuple[list[str], Path]]:
    def build(d: Path) -> tuple[list[str], Path]:
        return ["alter", "--bundle", str(make(d)), "--trial", TRIAL, "--out", str(d / "out.csv")], d / "out.csv"

    return build


def _a_file(d: Path) -> Path:
    (d / "bundle.csv").write_text(HEADER)
    return d / "bundle.csv"


def _bundle_cases() -> list[Case]:
    return [
        Case("bundle", "no_manifest", _bundle(lambda b: (b / "manifest.json").unlink()),
             r"bundle: not a kinencode bundle \(no manifest\.json\)"),
        Case("bundle", "manifest_not_json", _bundle(lambda b: (b / "manifest.json").write_text("{format_version: 1")),
             r"manifest\.json: corrupt manifest"),
        Case("bundle", "manifest_a_json_list", _bundle(lambda b: (b / "manifest.json").write_text("[1, 2]")),
             r"manifest\.json: corrupt manifest"),
        Case("bundle", "truncated_npz", _bundle(_truncate_npz_and_its_checksum), r"tables\.npz: corrupt or unreadable"),
        Case("bundle", "changed_after_training", _bundle(_flip_a_byte),
             r"tables\.npz: checksum does not match the manifest"),
        Case("bundle", "unknown_format_version", _bundle(lambda b: _rewrite_manifest(b, format_version=99)),
             r"bundle: bundle format version 99"),
        Case("bundle", "a_file_for_the_folder", _bundle_elsewhere(_a_file), r"bundle\.csv: not a kinencode bundle"),
        Case("bundle", "missing_folder", _bundle_elsewhere(lambda d: d / "nowhere"),
             r"nowhere: not a kinencode bundle"),
    ]


# --- the command line --------------------------------------------------------------------------------------------

def _alter(*args: str, out: str = "out.csv") -> Callable[[Path], tuple[list[str], Path]]:
    def build(d: Path) -> tuple[list[str], Path]:
        return ["alter", "--out", str(d / out), *args], d / out

    return build


def _command(cmd: str, *args: str, out: str) -> Callable[[Path], tuple[list[str], Path]]:
    def build(d: Path) -> tuple[list[str], Path]:
        return [cmd, "--out", str(d / out), *[a.replace("{d}", str(d)) for a in args]], d / out

    return build


def _study(d: Path, n: int, labels: tuple[int, ...]) -> Path:
    s = np.linspace(0, 1, 60)
    prog = 10 * s**3 - 15 * s**4 + 6 * s**5
    rows = [HEADER]
    for k in range(n):
        label = labels[k % len(labels)]
        rows += [f"T{k},P{k % 3},{label},{i / 100},0,{0.4 * prog[i] * (1 + 0.1 * label)},{0.1 * np.sin(np.pi * s[i])}\n"
                 for i in range(60)]
    p = d / "study.csv"
    p.write_text("".join(rows))
    return p


def _train(n: int, labels: tuple[int, ...]) -> Callable[[Path], tuple[list[str], Path]]:
    def build(d: Path) -> tuple[list[str], Path]:
        return ["train", "--data", str(_study(d, n, labels)), "--out", str(d / "bundle"),
                "--no-corrector"], d / "bundle"

    return build


def _cli_cases() -> list[Case]:
    return [
        Case("cli", "unknown_trial", _alter("--trial", "nosuch"), r"study\.csv\.gz: no trial 'nosuch'"),
        Case("cli", "c_above_1", _alter("--method", "offline_exact", "--trial", TRIAL, "--c", "1.5"),
             r"--c must be in \[0, 1\], got 1\.5"),
        Case("cli", "c_below_0", _alter("--method", "offline_exact", "--trial", TRIAL, "--c=-0.1"),
             r"--c must be in \[0, 1\], got -0\.1"),
        Case("cli", "t0_zero", _alter("--trial", TRIAL, "--t0", "0"), r"--t0 and --delta-t must be at least 1 sample, "
                                                                      r"got --t0 0,"),
        Case("cli", "t0_negative", _alter("--trial", TRIAL, "--t0=-3"), r"--t0 and --delta-t must be at least 1 "
                                                                        r"sample, got --t0 -3"),
        Case("cli", "delta_t_zero", _alter("--trial", TRIAL, "--delta-t", "0"), r"got --t0 10, --delta-t 0"),
        Case("cli", "unknown_output_type", _alter("--trial", TRIAL, out="out.txt"), r"out\.txt: cannot write '\.txt'"),
        Case("cli", "unknown_output_type_convert", lambda d: (["convert", _study(d, 2, (0, 1)).as_posix(),
                                                               str(d / "out.xyz")], d / "out.xyz"),
             r"out\.xyz: cannot write '\.xyz'"),
        Case("cli", "unknown_video_type", _command("export", "--video", "gif", out="stimuli"),
             r"invalid choice 'gif' for argument '--video'"),
        Case("cli", "n_zero", _command("export", "--n", "0", out="stimuli"), r"n must be at least 1, got 0"),
        Case("cli", "fps_zero", _command("export", "--fps", "0", "--trials", TRIAL, out="stimuli"),
             r"fps must be positive, got 0"),
        Case("cli", "missing_input", _alter("--data", "{d}/nosuch.csv"), r"nosuch\.csv: no such file"),
        Case("cli", "missing_input_convert", lambda d: (["convert", str(d / "nosuch.c3d"), str(d / "out.csv")],
                                                        d / "out.csv"), r"nosuch\.c3d: no such file"),
        Case("cli", "missing_output_folder", _alter("--trial", TRIAL, out="nodir/out.csv"),
             r"nodir/out\.csv: the folder .*nodir does not exist"),
        Case("cli", "several_trials_to_one_c3d", _alter(out="out.c3d"),
             r"out\.c3d: a C3D file holds one recording; \d+ trials need a folder"),
        Case("cli", "csv_name_is_a_folder",
             lambda d: (d / "out.csv").mkdir() or (["alter", "--trial", TRIAL, "--out", str(d / "out.csv")],
                                                   d / "out.csv" / "nothing"),
             r"out\.csv: is a folder; name a \.csv file"),
        Case("cli", "train_output_folder_missing", lambda d: (["train", "--out", str(d / "nodir" / "bundle")],
                                                              d / "nodir" / "bundle"),
             r"nodir/bundle: the folder .*nodir does not exist"),
        Case("cli", "train_one_class", _train(12, (1,)), r"study\.csv: the set has only class 1"),
        Case("cli", "train_two_trials", _train(2, (1, 0)), r"study\.csv: three splits by trial need 3 trials, has 2"),
    ]


CASES = _csv_cases() + _c3d_cases() + _nexus_cases() + _mat_cases() + _bundle_cases() + _cli_cases()


def _fixed(case: Case) -> Case:
    # Arguments holding "{d}" are filled in with the case's folder.
    def build(d: Path) -> tuple[list[str], Path]:
        args, out = case.build(d)
        return [a.replace("{d}", str(d)) for a in args], out

    return dataclasses.replace(case, build=build)


@dataclasses.dataclass(frozen=True)
class Ran:
    returncode: int
    stderr: str


def _in_process(args: list[str], cwd: Path, capfd, monkeypatch) -> Ran:
    """``entrypoint(args)`` as the console script runs it: its exit status and what reached file descriptor 2,
    Python's warnings included (the script would print each; pytest would otherwise keep them)."""
    from kinencode.cli.main import entrypoint

    monkeypatch.chdir(cwd)
    monkeypatch.setenv("COLUMNS", "120")
    capfd.readouterr()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("default")  # what a script prints: Python's default filters
        for quiet in (DeprecationWarning, PendingDeprecationWarning, ImportWarning, ResourceWarning):
            warnings.filterwarnings("ignore", category=quiet)
        try:
            entrypoint(list(args))
            code = 0
        except SystemExit as e:
            code = e.code if isinstance(e.code, int) else 1
    return Ran(code, capfd.readouterr().err + "".join(f"{w.category.__name__}: {w.message}\n" for w in caught))


def _console_script(args: list[str], cwd: Path) -> Ran:
    r = subprocess.run([str(KINENCODE), *args], capture_output=True, text=True, timeout=120, cwd=cwd,
                       env={**os.environ, "COLUMNS": "120"})
    return Ran(r.returncode, r.stderr)


def _check(case: Case, folder: Path, run: Callable[[list[str], Path], Ran]) -> None:
    args, out = case.build(folder)
    before = set(out.parent.iterdir()) if out.parent.is_dir() else set()
    r = run(args, folder)
    lines = r.stderr.splitlines()
    assert r.returncode == 2, f"exit {r.returncode}; stderr:\n{r.stderr}"
    assert "Traceback" not in r.stderr and "internal error" not in r.stderr, r.stderr
    assert len(lines) == 1, f"{len(lines)} lines on stderr:\n{r.stderr}"
    assert lines[0].startswith(f"kinencode {args[0]}: error: "), lines[0]
    assert __import__("re").search(case.says, lines[0]), f"{case.says!r} not in {lines[0]!r}"
    assert not out.exists(), f"{out} was written"
    if out.parent.is_dir():
        assert set(out.parent.iterdir()) == before, "a temporary file was left beside the output"


def _params(cases: list[Case]) -> list:
    return [pytest.param(_fixed(c), id=f"{c.category}-{c.name}",
                         marks=[pytest.mark.xfail(reason=c.xfail, strict=True)] if c.xfail else [])
            for c in cases]


@pytest.mark.parametrize("case", _params(CASES))
def test_bad_input_is_one_line_exit_2_and_nothing_written(tmp_path, case, capfd, monkeypatch):
    _check(case, tmp_path, lambda args, cwd: _in_process(args, cwd, capfd, monkeypatch))


# The first case of each category that is not an expected failure, through the installed script.
SCRIPT_CASES = list({c.category: c for c in reversed(CASES) if not c.xfail}.values())


@pytest.mark.parametrize("case", _params(SCRIPT_CASES))
def test_the_console_script_says_the_same_in_a_process_of_its_own(tmp_path, case):
    _check(case, tmp_path, _console_script)


def test_the_corpus_covers_every_category():
    per = {}
    for c in CASES:
        per[c.category] = per.get(c.category, 0) + 1
    assert len(CASES) >= 40 and set(per) == {"csv", "c3d", "nexus", "mat", "bundle", "cli"}, per
    assert {c.category for c in SCRIPT_CASES} == set(per), SCRIPT_CASES


@pytest.mark.parametrize("args", [["evaluate", "--bundle", "{d}/nosuch"], ["alter", "--trial", "nosuch"],
                                  ["alter", "--trial", TRIAL, "--out", "{d}/nodir/out.csv"],
                                  ["train", "--out", "{d}/nodir/bundle"],
                                  ["export", "--n", "0", "--out", "{d}/stimuli"],
                                  ["export", "--fps", "0", "--out", "{d}/stimuli"]])
def test_a_bad_path_or_trial_is_refused_before_torch_is_imported(tmp_path, args):
    """The models take seconds to load (torch): a wrong path, trial id or export setting is refused before that."""
    code = ("import sys\nfrom kinencode.cli.main import entrypoint\ntry:\n    entrypoint(sys.argv[1:])\n"
            "except SystemExit as e:\n    print(e.code, 'torch' in sys.modules)\n")
    r = subprocess.run([sys.executable, "-c", code, *[a.replace("{d}", str(tmp_path)) for a in args]],
                       capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert r.stdout.split() == ["2", "False"], (r.stdout, r.stderr)
