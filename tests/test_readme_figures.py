"""The results page's evaluation tables (docs/results.md, linked from the README) are what `kinencode evaluate
--markdown` prints on the embedded bundle and study, character for character (issue 21: every figure from a command
the page names)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "docs" / "results.md"


def readme_block(e_des: int) -> str:
    """The results page's block between ``<!-- evaluate e_des=N -->`` and ``<!-- /evaluate -->``."""
    text = RESULTS.read_text()
    m = re.search(rf"<!-- evaluate e_des={e_des} [^>]*-->\n(.*?)\n<!-- /evaluate -->", text, re.S)
    assert m, f"{RESULTS} has no evaluation block for e_des={e_des}"
    return m.group(1).strip()


@pytest.fixture(scope="module")
def embedded():
    from kinencode.defaults import load_bundle, load_study

    return load_bundle(), load_study()


@pytest.fixture(scope="module")
def reports(embedded):
    """e_des → `evaluate`'s report on the embedded bundle and study (computed once per e_des)."""
    from kinencode.model.evaluate import evaluate

    bundle, study = embedded
    cache: dict[int, dict] = {}

    def report(e_des: int) -> dict:
        if e_des not in cache:
            cache[e_des] = evaluate(bundle, study, e_des=e_des, progress=False)
        return cache[e_des]

    return report


@pytest.mark.parametrize("e_des", [1, 0])
def test_the_readme_evaluation_table_is_evaluates_output(reports, e_des):
    from kinencode.model.evaluate import format_markdown

    report = reports(e_des)
    assert report["dataset"]["split"] == "test"
    assert readme_block(e_des) == format_markdown(report).strip()


@pytest.mark.parametrize("e_des", [1, 0])
def test_the_readme_seed_table_row_of_the_embedded_bundle_is_evaluates(reports, e_des):
    """Seed 0's row of the table over seeds (docs/seed_table.py) is the embedded bundle's report."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("seed_table", ROOT / "docs" / "seed_table.py")
    seed_table = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(seed_table)
    m = re.search(r"<!-- seed table [^>]*-->\n(.*?)\n<!-- /seed table -->", RESULTS.read_text(), re.S)
    assert m, f"{RESULTS} has no seed table"
    row = next(line for line in m.group(1).splitlines() if line.startswith("| 0 |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[1 if e_des == 1 else 2] == seed_table._cell(reports(e_des))
