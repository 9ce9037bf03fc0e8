"""Issue 33's "no loss" table: the embedded bundle before and after fast training, side by side.

    kinencode evaluate --bundle BEFORE --json before_e1.json     (and --e-des 0 --json before_e0.json)
    kinencode evaluate --bundle AFTER --json after_e1.json       (and --e-des 0 --json after_e0.json)
    python docs/training_before_after.py BEFORE/manifest.json AFTER/manifest.json \
        before_e1.json after_e1.json before_e0.json after_e0.json

prints two tables: every corrector's select-split figures (within 20 mm, encodes, usable) before and after, each
"before" with Wilson's 95 % interval over the select trials it was chosen on and whether "after" lies inside it; and
each method's test-split figures of `kinencode evaluate` before and after. docs/training_speed.md quotes the output
between its markers; tests/test_readme_figures.py checks it against the stored reports.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from statsmodels.stats.proportion import proportion_confint

SELECT_FIGURES = (("within 20 mm", "selected_constraint_rate"), ("encodes", "selected_success_rate"),
                  ("usable", "selected_usable_rate"))
"""The select-split figures of a corrector's kept snapshot, as the manifest's summaries name them."""
TEST_FIGURES = (("usable", "usable_rate"), ("encodes", "success_rate"), ("final ≤ 20 mm", "final_position_rate"),
                ("plausible", "plausible_rate"))


def _correctors(manifest: dict) -> dict[str, dict]:
    """The bundle's corrector summaries by name: the paper's (e_des = 1) and the smooth ones per e_des."""
    m = manifest["metrics"]
    out = {"paper, e_des = 1": m["corrector"]} if "corrector" in m else {}
    out.update({f"smooth, e_des = {e}": s for e, s in sorted(m.get("smooth_corrector", {}).items(), reverse=True)})
    return out


def _n_select(manifest: dict, name: str) -> int:
    """How many select trials a corrector's snapshot was scored on: those that do not encode its e_des."""
    from kinencode.defaults import load_study

    e_des = int(name[-1])
    study = load_study(None).labelled()
    labels = dict(zip(study.ids, study.labels.tolist()))
    return sum(1 for t in manifest["dataset"]["select_ids"] if labels[t] == 1 - e_des)


def select_table(before: dict, after: dict) -> list[str]:
    """The correctors' select-split figures, before (with Wilson's interval) and after."""
    out = ["| corrector | figure | before (95 % interval) | after | inside |", "|---|---|---|---|---|"]
    b, a = _correctors(before), _correctors(after)
    for name in b:
        n = _n_select(before, name)
        for label, key in SELECT_FIGURES:
            x, y = b[name].get(key), a[name].get(key)
            if x is None or y is None:
                continue
            low, high = proportion_confint(round(x * n), n, method="wilson")
            out.append(f"| {name} (n = {n}) | {label} | {x:.3f} ({low:.2f}–{high:.2f}) | {y:.3f} | "
                       f"{'yes' if low <= y <= high else '**no**'} |")
    return out


def test_table(reports: list[tuple[dict, dict]]) -> list[str]:
    """Each method's test-split figures of `kinencode evaluate`, before and after, per e_des."""
    out = ["| e_des | method | " + " | ".join(f"{label} before / after" for label, _ in TEST_FIGURES) + " |",
           "|---|---|" + "---|" * len(TEST_FIGURES)]
    for before, after in reports:
        e_des = before["dataset"]["e_des"]
        for name, m in before["methods"].items():
            n = after["methods"].get(name)
            if n is None:
                continue
            out.append(f"| {e_des} | `{name}` | " + " | ".join(f"{m[k]:.3f} / {n[k]:.3f}" for _, k in TEST_FIGURES)
                       + " |")
    return out


def tables(before_manifest: Path, after_manifest: Path, evaluations: list[Path]) -> str:
    """Both tables, from the two bundles' manifests and the evaluate reports (before, after) of each e_des."""
    before, after = (json.loads(p.read_text()) for p in (before_manifest, after_manifest))
    reports = [(json.loads(evaluations[k].read_text()), json.loads(evaluations[k + 1].read_text()))
               for k in range(0, len(evaluations), 2)]
    return "\n".join(select_table(before, after) + [""] + test_table(reports))


if __name__ == "__main__":
    print(tables(Path(sys.argv[1]), Path(sys.argv[2]), [Path(a) for a in sys.argv[3:]]))
