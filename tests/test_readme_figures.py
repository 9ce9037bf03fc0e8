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


@pytest.mark.parametrize("e_des", [1, 0])
def test_the_readme_evaluation_table_is_evaluates_output(embedded, e_des):
    from kinencode.model.evaluate import evaluate, format_markdown

    bundle, study = embedded
    report = evaluate(bundle, study, e_des=e_des, progress=False)
    assert report["dataset"]["split"] == "test"
    assert readme_block(e_des) == format_markdown(report).strip()
