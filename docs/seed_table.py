"""The README's table over training seeds, from the reports `kinencode evaluate --json` wrote.

    for s in 0 1 2; do
      kinencode train --seed $s --out bundle_$s
      kinencode evaluate --bundle bundle_$s --json report_${s}_1.json
      kinencode evaluate --bundle bundle_$s --e-des 0 --json report_${s}_0.json
    done
    python docs/seed_table.py report_*.json

Each row: `offline_retimed`'s usable rate / its trivial baseline's (c = 0, retimed) / `online_smooth_corrector`'s,
then `offline_retimed`'s mean c and its discriminability against the judge's floor, and n, per e_des; and ε̂'s
test-split accuracies. Nothing is typed by hand: every figure is read from a report.
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path


def _cell(report: dict) -> str:
    m, u, ds = report["methods"], report["unaltered"], report["dataset"]
    retimed = m["offline_retimed"]
    trivial = report["baseline"]["reference_retimed"]
    smooth = m.get("online_smooth_corrector", {}).get("usable_rate")
    smooth_text = "—" if smooth is None else f"{smooth:.3f}"
    return (f"{retimed['usable_rate']:.3f} / {trivial['usable_rate']:.3f} / {smooth_text} "
            f"(c {retimed['mean_c']:.2f}; judge {retimed['discriminability']:.3f} vs floor "
            f"{u['discriminability']:.3f}), n = {ds['n_evaluated']}")


def main(paths: list[str]) -> str:
    reports: dict[int, dict[int, dict]] = {}
    for p in paths:
        m = re.search(r"report_(\d+)_([01])\.json$", p)
        if not m:
            raise SystemExit(f"{p}: expected a name report_<seed>_<e_des>.json")
        reports.setdefault(int(m.group(1)), {})[int(m.group(2))] = json.loads(Path(p).read_text())
    out = ["| seed | e_des = 1 | e_des = 0 | ε̂ on the test split at 0.5 (encoding / not) |", "|---|---|---|---|"]
    for seed in sorted(reports):
        r = reports[seed]
        cl = (r.get(1) or r[0])["classifier"]
        out.append(f"| {seed} | {_cell(r[1]) if 1 in r else '—'} | {_cell(r[0]) if 0 in r else '—'} | "
                   f"{cl['accuracy_encoding']:.3f} / {cl['accuracy_not_encoding']:.3f} |")
    return "\n".join(out)


if __name__ == "__main__":
    print(main(sys.argv[1:]))
