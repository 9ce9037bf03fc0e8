"""The version has one source, ``kinencode.__version__``: pyproject reads it, the installed metadata and
`kinencode --version` say it (issue 35). The public names of ``kinencode`` are what they say they are."""

from __future__ import annotations

import ast
import importlib.metadata
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import kinencode

ROOT = Path(__file__).resolve().parents[1]


def test_pyproject_reads_the_version_from_the_package_and_writes_none_of_its_own():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert "version" not in project["project"] and "version" in project["project"]["dynamic"]
    assert project["tool"]["setuptools"]["dynamic"]["version"] == {"attr": "kinencode.__version__"}


def test_the_version_is_one_literal_that_setuptools_reads_without_importing():
    """setuptools reads ``attr`` statically only when it is a plain assignment of a literal (else it imports
    kinencode, and torch with it, to build a wheel)."""
    tree = ast.parse((ROOT / "kinencode" / "__init__.py").read_text())
    found = [ast.literal_eval(n.value) for n in tree.body if isinstance(n, ast.Assign)
             and [getattr(t, "id", None) for t in n.targets] == ["__version__"]]
    assert found == [kinencode.__version__] and re.fullmatch(r"\d+\.\d+\.\d+", found[0])
    assert kinencode.__version__ == "0.3.0"  # this round's outputs (issue 35)
    # What a wheel's isolated build does: setuptools and nothing else, numpy unimportable.
    code = ("import sys; sys.modules['numpy'] = None; from setuptools.config.expand import read_attr; "
            "print(read_attr('kinencode.__version__', {'kinencode': 'kinencode'}, sys.argv[1])); "
            "assert 'kinencode' not in sys.modules")
    done = subprocess.run([sys.executable, "-c", code, str(ROOT)], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0 and done.stdout.strip() == kinencode.__version__, done.stderr


def test_the_installed_metadata_says_the_same_version():
    """An install older than the source (pip install -e . not rerun since the version was raised) fails here."""
    assert importlib.metadata.version("kinencode") == kinencode.__version__


def test_kinencode_version_prints_it():
    for flag in ("--version", "-V"):
        done = subprocess.run([sys.executable, "-m", "kinencode", flag], capture_output=True, text=True, timeout=120)
        assert done.returncode == 0, done.stderr
        assert done.stdout == f"kinencode {kinencode.__version__}\n" and not done.stderr


def test_alter_is_the_function_even_after_its_subpackage_is_imported():
    """``kinencode.alter`` names both the subpackage and the function; the function wins, whatever was imported."""
    import kinencode.alter.methods  # noqa: F401  (binds the package attribute to the subpackage, were it lazy)
    from kinencode.alter.registry import alter

    assert kinencode.alter is alter and callable(kinencode.alter)
    code = "import kinencode.alter.registry, kinencode.alter.alteration; print(kinencode.alter.__module__)"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.stdout.strip() == "kinencode.alter.registry", done.stderr


def test_import_kinencode_stays_light():
    """The re-exports that bring torch or Pinocchio load on first use."""
    code = "import sys, kinencode; print(sorted(m for m in ('torch', 'pinocchio', 'numba') if m in sys.modules))"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.stdout.strip() == "[]", done.stdout + done.stderr
