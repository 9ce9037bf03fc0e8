"""The command line: help, clean one-line errors, and the commands a user runs first."""

import subprocess
import sys

import pytest

from kinencode import io
from kinencode.cli import entrypoint


def run(*args):
    return subprocess.run([sys.executable, "-m", "kinencode.cli", *args], capture_output=True, text=True, timeout=300)


def test_help_lists_every_command():
    out = run("--help")
    assert out.returncode == 0
    for cmd in ("synth", "convert", "train", "alter", "evaluate", "export", "bench", "serve"):
        assert cmd in out.stdout
    for cmd in ("synth", "train", "evaluate", "serve"):
        assert run(cmd, "--help").returncode == 0


def test_synth_writes_a_study_that_reads_back(tmp_path):
    out = tmp_path / "study.csv"
    entrypoint(["synth", "--out", str(out), "--n-participants", "2"])
    study = io.read(out)
    assert len(study) > 40 and set(study.labels.tolist()) == {-1, 0, 1}


@pytest.mark.parametrize("args, message", [
    (("convert", "missing.c3d", "out.csv"), "missing.c3d: no such file"),
    (("convert", "{bad}", "out.csv"), "unknown format"),
    (("convert", "{bad}", "out.xyz"), "cannot write '.xyz'"),  # the output is checked before the input is read
])
def test_bad_input_is_one_clear_line_and_writes_nothing(tmp_path, args, message):
    if args[1] == "{bad}":
        (tmp_path / "in.txt").write_text("x")
        args = ("convert", str(tmp_path / "in.txt"), str(tmp_path / args[2]))
    else:
        args = (args[0], str(tmp_path / args[1]), str(tmp_path / args[2]))
    out = run(*args)
    assert out.returncode == 2
    lines = [ln for ln in out.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and message in lines[0] and "Traceback" not in out.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) in ([], ["in.txt"])


def test_an_unknown_flag_is_a_usage_error():
    out = run("synth", "--no-such-flag")
    assert out.returncode == 2 and "no-such-flag" in out.stderr
