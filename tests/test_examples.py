"""Every example runs as a user runs it, ``python examples/NN_name.py``, in a process of its own started in an empty
folder, on the embedded data, and writes what its docstring says (issue 35). Each test reads the files back."""

from __future__ import annotations

import ast
import csv
import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
from conftest import SHARED_DATA, require

import kinencode

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
HANG_S = 600.0
"""Only a hang reaches it: each example runs in well under a minute on a quiet machine."""


def run(name: str, tmp_path: Path, *args: str | Path) -> str:
    """Run one example from an empty folder; its stdout (a failure shows both streams)."""
    (script,) = EXAMPLES.glob(f"{name}_*.py")
    work = tmp_path / "cwd"
    work.mkdir()
    done = subprocess.run([sys.executable, str(script), *map(str, args)], cwd=work, capture_output=True, text=True,
                          timeout=HANG_S)
    assert done.returncode == 0, f"{script.name} exited {done.returncode}:\n{done.stdout}\n{done.stderr}"
    assert not any(work.iterdir()), f"{script.name} wrote outside --out: {sorted(p.name for p in work.iterdir())}"
    return done.stdout


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def test_there_are_at_least_five_numbered_examples_each_saying_what_it_shows():
    scripts = sorted(EXAMPLES.glob("[0-9][0-9]_*.py"))
    assert len(scripts) >= 5, scripts
    for script in scripts:
        tree = ast.parse(script.read_text())
        doc = ast.get_docstring(tree)
        assert doc and len(doc.splitlines()[0]) > 10, f"{script.name}: no docstring saying what it shows"
        assert f"python examples/{script.name}" in doc, f"{script.name}: its docstring does not say how to run it"
        assert "tyro.cli(main)" in script.read_text(), f"{script.name}: does not end with tyro.cli(main)"
        private = [n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module
                   and n.module.startswith("kinencode")]
        private += [a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names
                    if a.name.startswith("kinencode.")]
        assert not private, f"{script.name} imports {private}: the examples use kinencode's re-exports and the CLI"


def test_01_alters_one_trial_and_saves_it_as_csv_and_c3d(tmp_path):
    out = tmp_path / "out"
    printed = run("01", tmp_path, "--out", out, "--trial", "P006_T003")
    csv_path, c3d_path = out / "P006_T003_offline_retimed.csv", out / "P006_T003_offline_retimed.c3d"
    assert csv_path.is_file() and c3d_path.is_file(), sorted(out.iterdir())
    (saved,) = kinencode.load_study(csv_path)
    a = kinencode.alter(kinencode.load_bundle(), kinencode.load_study().by_id("P006_T003"), "offline_retimed")
    assert saved.metadata["method"] == "offline_retimed" and saved.metadata["source_trial"] == "P006_T003"
    np.testing.assert_allclose(saved.velocity, a.velocity, atol=1e-9)  # the file holds what the API computed
    rows = _rows(csv_path)
    c = np.array([float(r["c"]) for r in rows])
    eps = np.array([float(r["eps"]) for r in rows])
    assert len(rows) == len(a.velocity) and np.allclose(c, a.c) and ((eps >= 0) & (eps <= 1)).all()
    assert f"ε̂ {a.eps_original:.3f} -> {a.eps:.3f}" in printed
    (from_c3d,) = kinencode.load_study(c3d_path, frame="file", segment=False)  # the file as written, uncut
    np.testing.assert_allclose(from_c3d.position, saved.position, atol=1e-5)  # C3D stores float32 millimetres


def test_02_reads_a_c3d_it_wrote_itself_cuts_the_reach_and_turns_it_into_the_lab_frame(tmp_path):
    out = tmp_path / "out"
    printed = run("02", tmp_path, "--out", out)
    assert (out / "demo_reach.c3d").is_file()
    (reach,) = kinencode.load_study(out / "demo_reach.csv")
    # The file holds 2.2 s at 100 Hz with the hand still for 0.6 s first: the reader keeps the 0.9 s reach.
    assert 60 <= reach.n_samples <= 120 and int(reach.metadata["first_frame"]) >= 50
    np.testing.assert_allclose(reach.position[0], [0.0, 0.0, 0.05], atol=1e-9)  # the lab frame's start
    end = reach.position[-1] - reach.position[0]
    assert abs(np.linalg.norm(end) - np.linalg.norm([0.385, 0.070, 0.055])) < 0.01  # millimetres read as such
    assert end[1] > 0.9 * np.linalg.norm(end)  # the reach along the lab's y, though the file's was along x
    assert np.isfinite(reach.position).all()  # the 4 occluded frames were filled
    (altered,) = kinencode.load_study(out / "demo_reach_altered.csv")
    assert altered.metadata["method"] == "offline_retimed" and altered.metadata["source_trial"] == "demo_reach"
    assert "altered demo_reach" in printed


def test_02_reads_the_shared_vicon_recording_when_given(tmp_path):
    vicon = SHARED_DATA / "vicon_box_reach.c3d"
    require(vicon.is_file(), f"no {vicon} (the shared real recordings)")
    out = tmp_path / "out"
    printed = run("02", tmp_path, "--out", out, "--c3d", vicon, "--no-alter")
    (reach,) = kinencode.load_study(out / "vicon_box_reach.csv")
    assert reach.id == "vicon_box_reach" and reach.metadata["marker"] == "WRIST" and reach.n_samples > 50
    assert "vicon_box_reach.c3d: reach vicon_box_reach" in printed
    assert not (out / "vicon_box_reach_altered.csv").exists()  # --no-alter


def test_03_exports_a_set_simulates_observers_and_reads_them_out(tmp_path):
    out = tmp_path / "out"
    printed = run("03", tmp_path, "--out", out, "--observers", "10")
    manifest = json.loads((out / "stimuli" / "manifest.json").read_text())
    stimuli = {s["stimulus"] for s in manifest["stimuli"]}
    assert len(stimuli) == 4 and {s["condition"] for s in manifest["stimuli"]} == {"control", "altered"}
    answers = _rows(out / "simulated.csv")
    assert len(answers) == 10 * 4 and len({a["observer"] for a in answers}) == 10
    assert {a["stimulus"] for a in answers} == stimuli
    report = json.loads((out / "readout.json").read_text())
    assert report["n_observers"] == 10 and report["n_responses"] == 40 and report["methods"]
    for method, r in report["methods"].items():
        lo, hi = r["d_prime_mean_ci"]
        assert np.isfinite(r["d_prime_mean"]) and lo <= r["d_prime_mean"] <= hi
        assert f"{method}: mean d′ {r['d_prime_mean']:.2f}" in printed


def test_04_a_tcp_client_gets_every_sample_back_altered(tmp_path):
    out = tmp_path / "out"
    printed = run("04", tmp_path, "--out", out, "--trial", "P006_T003", "--speed", "8")
    person = kinencode.load_study().by_id("P006_T003")
    rows = _rows(out / "P006_T003_live.csv")
    rest = int(round(1.6 / person.dt))
    first = int(re.search(r"sent (\d+) still samples until the engine answered", printed).group(1))
    assert len(rows) == person.n_samples + 2 * rest  # one output line per input line, each by its number
    assert [int(r["seq"]) for r in rows] == list(range(first, first + len(rows)))
    sent = np.array([[float(r[k]) for k in ("x_in_mm", "y_in_mm", "z_in_mm")] for r in rows])
    np.testing.assert_allclose(sent[rest: rest + person.n_samples], 1000 * person.position, atol=1e-3)
    reach = np.array([int(r["reach"]) for r in rows]) >= 0
    c = np.array([float(r["c"]) for r in rows])
    assert reach.sum() > 20 and ((c >= 0) & (c <= 1)).all() and c[reach].min() < 1  # the reach was altered
    assert (c[:rest // 2] == 1).all() and not reach[:rest // 2].any()  # the still hand before it was not
    got = np.array([[float(r[k]) for k in ("x_mm", "y_mm", "z_mm")] for r in rows])
    assert np.abs(got[reach] - sent[reach]).max() > 1.0  # the altered wrist left the person's path
    m = re.search(r"samples_in=(\d+), samples_out=(\d+)", printed)  # the engine's own counts, at Ctrl-C
    assert m and int(m.group(1)) == int(m.group(2)) == first + len(rows)


def test_05_fits_a_model_of_a_study_csv_and_samples_a_study_from_it(tmp_path):
    out = tmp_path / "out"
    run("05", tmp_path, "--out", out, "--participants", "4", "--seed", "3")
    lab = kinencode.load_study(out / "lab_study.csv")
    assert len(set(t.participant for t in lab)) == 6
    assert (out / "study_model.npz").is_file()
    sampled = kinencode.load_study(out / "sampled_study.csv")
    assert len(set(t.participant for t in sampled)) == 4
    assert {t.metadata["phase"] for t in sampled} == {t.metadata["phase"] for t in lab}
    assert {1, 0} <= {t.label for t in sampled}
    # A sample of the model, not a copy of its data: the same medians within a tenth, no trial repeated.
    for f in (lambda t: t.n_samples, lambda t: np.linalg.norm(t.position[-1] - t.position[0])):
        a, b = np.median([f(t) for t in lab]), np.median([f(t) for t in sampled])
        assert abs(a - b) < 0.1 * a, (a, b)
    lab_paths = {t.velocity.tobytes() for t in lab}
    assert not [t.id for t in sampled if t.velocity.tobytes() in lab_paths]
