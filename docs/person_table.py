"""docs/person.md's measured part, from the JSON of ``kinencode evaluate --cv 6 --no-corrector --encoder person``.

    python docs/person_table.py cv_e1.json cv_e0.json > /tmp/measured.md
    python docs/person_table.py cv_e1.json cv_e0.json --people people_e1.json people_e0.json --write

``--people``: the same reports of a study sampled by :data:`PEOPLE_STUDY` (people who differ as the recordings' do),
given after the embedded study's. Beside a report ``X_e1.json`` or ``X_e0.json``, a report ``X_no_flips_e1.json`` of
the same command run before the person encoder trained on sign-flipped copies adds its person encoder's figures as
a row of their own, and, at e_des = 1, what the copies change in every method's figures.

Every figure below the marker of docs/person.md comes from these files; the script replaces that part of the page
when given ``--write``.
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

from kinencode.model.crossval import cv_table, with_interval

MARKER = "<!-- measured: docs/person_table.py writes everything below -->"
PEOPLE_STUDY = "kinencode synth --coupling 0.8 --match-groups --seed 0 --out people.csv.gz"
"""The command that writes the study of the ``--people`` reports (docs/synth.md §4.8: an unselected seed)."""
NEW = "person_shift"
AGAINST = ("offline_retimed", "reference_retimed")


def _classifier(r: dict, before: dict | None) -> list[str]:
    c, p = r["classifier"], r["classifier_population"]
    out = ["| encoder | balanced accuracy (95 % interval over participants) | encoding | not encoding |",
           "|---|---|---|---|"]
    rows = [("person (all their other neutral reaches)", c)]
    if before is not None:
        rows.append(("person without the sign-flipped copies (the stored report before them)", before["classifier"]))
    for name, x in rows + [("population ε̂, same folds", p)]:
        out.append(f"| {name} | {with_interval(x, 'balanced_accuracy')} | {x['accuracy_encoding']:.3f} | "
                   f"{x['accuracy_not_encoding']:.3f} |")
    out += ["", "Balanced accuracy of the person encoder against the number k of the new person's neutral reaches it "
            "is given (20 random choices of k per person, every other labelled trial of theirs classified):", "",
            "| k | " + " | ".join(str(row["k"]) for row in c["by_neutral_reaches"]) + " |",
            "|---|" + "---|" * len(c["by_neutral_reaches"]),
            "| balanced accuracy | " + " | ".join(f"{row['balanced_accuracy']:.3f}"
                                                  for row in c["by_neutral_reaches"]) + " |",
            "| participants with k + 1 or more | " + " | ".join(str(row["participants"])
                                                             for row in c["by_neutral_reaches"]) + " |"]
    return out


def _what_the_copies_change(r: dict, before: dict) -> list[str]:
    """Each method's figures with the person encoder as trained now and without the sign-flipped copies
    (``person_shift`` is left out: its knobs changed after the reports without the copies were made)."""
    out = ["What the sign-flipped copies change, method by method (the same folds; without → with; "
           f"`{NEW}` is left out, its search changed since):", "",
           "| method | usable | judge: encodes | judge: told from own recorded |", "|---|---|---|---|"]
    for name, now in r["methods"].items():
        then = before["methods"].get(name)
        if then is None or name == NEW:
            continue
        out.append(f"| `{name}` | {then['usable_rate']:.3f} → {now['usable_rate']:.3f} | "
                   f"{then['judge_encodes']:.3f} → {now['judge_encodes']:.3f} | "
                   f"{then['discriminability']:.3f} → {now['discriminability']:.3f} |")
    return out


def _targets(r: dict) -> list[str]:
    m, u, rec = r["methods"][NEW], r["unaltered"], r["recorded"]
    checks = [
        ("usable ≥ 0.90", m["usable_rate"], m["usable_rate"] >= 0.90),
        ("usable interval's low end ≥ 0.80", m["usable_rate_ci"][0], m["usable_rate_ci"][0] >= 0.80),
        ("discriminability ≤ 0.65", m["discriminability"], m["discriminability"] <= 0.65),
        (f"discriminability ≥ 0.15 below unaltered ({u['discriminability']:.3f})",
         u["discriminability"] - m["discriminability"], u["discriminability"] - m["discriminability"] >= 0.15),
        (f"judge_encodes ≥ recorded ({rec['judge_encodes']:.3f})", m["judge_encodes"],
         m["judge_encodes"] >= rec["judge_encodes"]),
    ]
    c, p = r["classifier"]["balanced_accuracy"], r["classifier_population"]["balanced_accuracy"]
    checks.append(("person encoder ≥ 0.05 above the population ε̂", c - p, c - p >= 0.05))
    out = [f"| target (`{NEW}`) | figure | met |", "|---|---|---|"]
    out += [f"| {name} | {value:.3f} | {'yes' if ok else '**no**'} |" for name, value, ok in checks]
    if "usable_rate" in rec:
        out.append(f"| left as recorded: the people's own encoding movements, usable (plausible) | "
                   f"{rec['usable_rate']:.3f} ({rec['plausible_rate']:.3f}) | — |")
    return out


def measured(paths: list[Path], people: list[Path] = ()) -> str:
    """The measured part of docs/person.md for the reports at ``paths`` (one per e_des) and, under a heading of its
    own, those of the ``people`` study."""
    out = [MARKER, ""] + _reports(paths, "")
    if people:
        out += ["## On a study whose people differ as the recordings' do", "",
                f"The study is `{PEOPLE_STUDY}` (docs/synth.md §4.8: its people transfer to one another as the "
                "recordings' do), and each report is `kinencode evaluate --data people.csv.gz` with the options "
                "shown.", ""]
        out += _reports(people, "--data people.csv.gz ")
    return "\n".join(out)


def _reports(paths: list[Path], data: str) -> list[str]:
    out: list[str] = []
    for path in paths:
        r = json.loads(path.read_text())
        earlier = path.with_name(re.sub(r"_e[01]\.json$", "_no_flips_e1.json", path.name))
        before = json.loads(earlier.read_text()) if earlier.exists() else None
        ds, cv = r["dataset"], r["cv"]
        out += [f"### e_des = {ds['e_des']}", "",
                f"*`kinencode evaluate {data}--cv {cv['k']} --no-corrector --encoder person --e-des {ds['e_des']}`: "
                f"{cv['k']} folds, each of the {ds['n_participants']} participants tested once, n = "
                f"{ds['n_evaluated']} trials; {cv['seconds']:.0f} s; intervals 95 %, bootstrap over participants.*",
                ""]
        out += _classifier(r, before) + [""]
        out += cv_table(r, mean_c="mean c (person_shift: g, 0 = shape as recorded)") + [""]
        if before is not None and before["dataset"]["e_des"] == ds["e_des"]:
            out += _what_the_copies_change(r, before) + [""]
        out += _targets(r) + [""]
    return out


def main(argv: list[str]) -> None:
    write = "--write" in argv
    args = [a for a in argv if a != "--write"]
    split = args.index("--people") if "--people" in args else len(args)
    text = measured([Path(a) for a in args[:split]], [Path(a) for a in args[split + 1:]])
    if not write:
        print(text)
        return
    page = Path(__file__).with_name("person.md")
    head = page.read_text().split(MARKER)[0]
    page.write_text(head + text)


if __name__ == "__main__":
    main(sys.argv[1:])
