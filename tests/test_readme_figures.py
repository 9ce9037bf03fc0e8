"""The README's evaluation tables are what `kinencode evaluate --markdown` prints on the embedded bundle and study,
character for character (issue 21: every figure from a command the README names)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"


def readme_block(e_des: int) -> str:
    """The README's block between ``<!-- evaluate e_des=N -->`` and ``<!-- /evaluate -->``."""
    text = README.read_text()
    m = re.search(rf"<!-- evaluate e_des={e_des} [^>]*-->\n(.*?)\n<!-- /evaluate -->", text, re.S)
    assert m, f"README.md has no evaluation block for e_des={e_des}"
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

    spec = importlib.util.spec_from_file_location("seed_table", README.parent / "docs" / "seed_table.py")
    seed_table = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(seed_table)
    m = re.search(r"<!-- seed table [^>]*-->\n(.*?)\n<!-- /seed table -->", README.read_text(), re.S)
    assert m, "README.md has no seed table"
    row = next(line for line in m.group(1).splitlines() if line.startswith("| 0 |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[1 if e_des == 1 else 2] == seed_table._cell(reports(e_des))
