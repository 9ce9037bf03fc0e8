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


CV_JSON = ROOT / "docs" / "results"
"""Where the cross-validated reports live: ``cv_e1.json`` and ``cv_e0.json``, as `kinencode evaluate --cv` wrote
them."""


def cv_report(e_des: int) -> dict:
    import json

    return json.loads((CV_JSON / f"cv_e{e_des}.json").read_text())


def cv_block(e_des: int) -> str:
    """The results page's block between ``<!-- cv e_des=N ... -->`` and ``<!-- /cv -->``."""
    m = re.search(rf"<!-- cv e_des={e_des} [^>]*-->\n(.*?)\n<!-- /cv -->", RESULTS.read_text(), re.S)
    assert m, f"{RESULTS} has no cross-validated block for e_des={e_des}"
    return m.group(1).strip()


@pytest.mark.parametrize("e_des", [1, 0])
def test_the_cross_validated_table_is_the_commands_output_and_tests_everyone_once(embedded, e_des):
    from kinencode.model.crossval import format_cv_markdown

    _, study = embedded
    report = cv_report(e_des)
    tested = [p for fold in report["cv"]["folds"] for p in fold]
    assert sorted(tested) == sorted(set(study.participants.tolist()))  # each participant in exactly one fold
    assert report["dataset"]["e_des"] == e_des
    assert cv_block(e_des) == format_cv_markdown(report).strip()


def test_the_results_page_quotes_the_stored_runs_seconds():
    """The cost quoted beside the cross-validated tables is the stored reports' ``cv.seconds`` and fold seconds."""
    text = " ".join(RESULTS.read_text().split())
    one, zero = cv_report(1)["cv"], cv_report(0)["cv"]
    folds = one["fold_seconds"]
    assert (f"the e_des = 1 run took {one['seconds']:.0f} s in all (`cv.seconds`; folds {min(folds):.0f}–"
            f"{max(folds):.0f} s each, `cv.fold_seconds`), and the e_des = 0 run, reading the folds back, "
            f"{zero['seconds']:.0f} s") in text
    assert one["corrector"] and zero["corrector"]  # the correctors included


def test_a_fold_of_the_stored_cross_validation_recomputes_to_its_figures(embedded):
    """The stored report is the command's, not typed: its smallest fold, trained and evaluated from scratch by this
    code, gives the same per-fold rates for every method and the baseline (both e_des)."""
    from kinencode.alter.online import OnlineConfig
    from kinencode.model.crossval import CVConfig, run_fold
    from kinencode.model.scoring import RATES, rates

    _, study = embedded
    report = cv_report(1)
    cv = report["cv"]
    k = min(range(len(cv["folds"])), key=lambda f: len(cv["folds"][f]))
    config = CVConfig(k=cv["k"], seed=cv["seed"], corrector=cv["corrector"], online=OnlineConfig())
    result = run_fold(study, cv["folds"][k], config)
    for e_des in (1, 0):
        stored = cv_report(e_des)
        for name, m in {**stored["methods"], **stored["baseline"]}.items():
            got = rates(result.scored[e_des][name])
            assert {r: got[r] for r in RATES} == pytest.approx({r: m["per_fold"][k][r] for r in RATES}), (e_des, name)


def test_the_person_page_is_its_scripts_output_of_the_stored_reports(tmp_path):
    """docs/person.md's measured part is what docs/person_table.py makes of the stored cross-validated reports of
    `kinencode evaluate --cv 6 --no-corrector --encoder person` (both e_des), each participant tested once, on the
    embedded study and on the study of docs/person_table.py's PEOPLE_STUDY command (whose fingerprint they record)."""
    import importlib.util
    import json

    spec = importlib.util.spec_from_file_location("person_table", ROOT / "docs" / "person_table.py")
    table = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(table)
    paths = [CV_JSON / f"person_e{e}.json" for e in (1, 0)]
    people = [CV_JSON / f"person_people_e{e}.json" for e in (1, 0)]
    page = (ROOT / "docs" / "person.md").read_text()
    assert page.split(table.MARKER)[1].strip() == table.measured(paths, people).split(table.MARKER)[1].strip()
    for path in paths + people:
        report = json.loads(path.read_text())
        assert report["classifier"]["encoder"] == "person" and "classifier_population" in report
        tested = sorted(p for fold in report["cv"]["folds"] for p in fold)
        assert tested == sorted(set(tested)) and len(tested) == report["dataset"]["n_participants"]
    # the reports before the sign-flipped copies are of the same folds: the same population ε̂ beside them
    for new, old in ((paths[0], CV_JSON / "person_no_flips_e1.json"),
                     (people[0], CV_JSON / "person_people_no_flips_e1.json")):
        before, after = json.loads(old.read_text()), json.loads(new.read_text())
        assert before["classifier_population"] == after["classifier_population"]
        assert before["cv"]["folds"] == after["cv"]["folds"]
    # the people study's reports are of the study its command writes
    from kinencode.cli.main import entrypoint
    from kinencode.io.tidy_csv import read_csv

    out = tmp_path / "people.csv.gz"
    command = table.PEOPLE_STUDY.split()
    entrypoint(command[1:command.index("--out") + 1] + [str(out)])
    assert {json.loads(p.read_text())["dataset"]["study"] for p in people} == {read_csv(out).fingerprint()}


def test_the_training_speed_page_quotes_the_stored_benchmark_record():
    """docs/training_speed.md's figures of `train.full_s` are the stored record's (`kinencode bench --only train
    --json docs/results/training/bench_train.json`), not typed."""
    import json

    record = next(r for r in json.loads((CV_JSON / "training" / "bench_train.json").read_text())
                  if r["name"] == "train.full_s")
    detail = record["detail"]
    text = " ".join((ROOT / "docs" / "training_speed.md").read_text().split())
    assert (f"**`train.full_s` {record['value']:.1f} s** against the path one after another (`train.serial_s`) "
            f"{detail['serial_s']:.1f} s in the same run: **{record['ratio']:.2f}×**") in text
    assert (f"Peak memory of the process tree {detail['peak_memory_mb'] / 1024:.2f} GB (the path one after another: "
            f"{detail['serial_peak_memory_mb'] / 1024:.2f} GB)") in text
    for path in ("parallel", "serial"):
        timings = detail["runs"][path][0]["timings"]
        assert f"total {timings['total']:.1f} s" in text


def test_the_training_speed_pages_before_and_after_table_is_its_scripts_output():
    """Issue 33's "no loss" table is what docs/training_before_after.py makes of the stored manifests and evaluate
    reports, and every corrector's select-split figure after lies within Wilson's interval of before."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("training_before_after", ROOT / "docs" / "training_before_after.py")
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    stored = CV_JSON / "training"
    text = script.tables(stored / "before_manifest.json", stored / "after_manifest.json",
                         [stored / f"{w}_e{e}.json" for e in (1, 0) for w in ("before", "after")])
    page = (ROOT / "docs" / "training_speed.md").read_text()
    m = re.search(r"<!-- before-after [^>]*-->\n(.*?)\n<!-- /before-after -->", page, re.S)
    assert m and m.group(1).strip() == text.strip()
    select_rows = [line for line in text.splitlines() if line.startswith("| paper") or line.startswith("| smooth")]
    assert select_rows and all(line.rstrip(" |").endswith("yes") for line in select_rows)


@pytest.mark.parametrize("which, prefix", [("embedded", "person"), ("people", "person_people"),
                                           ("carrier", "person_carrier")])
def test_the_person_pages_left_as_recorded_tables_are_of_the_stored_runs_folds(which, prefix):
    """docs/person.md's "Left as recorded" tables (docs/person_bounds.py, read from the folds of the stored person
    runs): the people's own recorded movements and the unaltered ones are the stored reports' rows, the mean g of
    `person_shift`, which the script finds again by re-running its search, is the stored reports' mean c, and the
    people's own encoding reaches retimed replace as many trials as `person_shift` altered. The oracle's and the
    retimed reaches' own figures are not recomputed here (the script re-runs every fold's search, minutes a study)."""
    import json

    page = (ROOT / "docs" / "person.md").read_text()
    m = re.search(rf"<!-- bounds {which}: docs/person_bounds.py -->\n(.*?)\n<!-- /bounds {which} -->", page, re.S)
    assert m and "python docs/person_bounds.py --cv-dir" in m.group(1), f"docs/person.md: no bounds for {which}"
    lines = m.group(1).splitlines()
    rows = {int(r.split("|")[1]): [c.strip() for c in r.split("|")[1:-1]] for r in lines
            if re.match(r"\| [01] \| n = ", r)}
    knobs = {int(r.split("|")[1]): [c.strip() for c in r.split("|")[1:-1]] for r in lines
             if re.match(r"\| [01] \| `person_shift` \|", r)}
    retimed = {int(r.split("|")[1]): r for r in lines if re.match(r"\| [01] \| `own encoding reach, retimed`, n = ", r)}
    assert sorted(rows) == sorted(knobs) == sorted(retimed) == [0, 1]
    for e_des, cells in rows.items():
        report = json.loads((CV_JSON / f"{prefix}_e{e_des}.json").read_text())
        # the own reaches retimed replace the very trials person_shift altered, and sit beside the recorded row
        assert f"n = {report['methods']['person_shift']['n']} |" in retimed[e_des], (which, e_des)
        assert retimed[e_des].rstrip(" |").endswith(f"| {report['recorded']['judge_encodes']:.3f}"), (which, e_des)
        rec, unaltered = report["recorded"], report["unaltered"]
        assert cells[6] == f"{rec['usable_rate']:.3f} ({rec['plausible_rate']:.3f}), n = {rec['n']}", (which, e_des)
        assert cells[7] == f"{unaltered['discriminability']:.3f}", (which, e_des)
        assert knobs[e_des][2] == f"{report['methods']['person_shift']['mean_c']:.2f}", (which, e_des)


CARRIER_STUDY = "kinencode synth --coupling 0.8 --match-groups --calibrated --fear-carriers 1 --seed 0 --out"
"""The command docs/person.md gives for the study of its one-fear-carrier section (docs/synth.md §6)."""


def test_the_person_pages_fear_carrier_tables_are_the_stored_runs_of_the_study_its_command_writes(tmp_path):
    """docs/person.md's section on the one-fear-carrier study: each table is `kinencode evaluate --cv`'s Markdown of
    the stored person-encoder report (every participant tested once, the population ε̂ beside it), the reports are
    of the study the section's command writes, and the figures its bullets quote (the encoders, `person_shift`
    against the targets, the baselines, the person encoder given k neutral reaches) are the reports'."""
    import json

    from kinencode.cli.main import entrypoint
    from kinencode.io.tidy_csv import read_csv
    from kinencode.model.crossval import format_cv_markdown

    page = (ROOT / "docs" / "person.md").read_text()
    assert f"`{CARRIER_STUDY} carrier.csv.gz`" in page
    reports = {e: json.loads((CV_JSON / f"person_carrier_e{e}.json").read_text()) for e in (1, 0)}
    for e_des, report in reports.items():
        m = re.search(rf"<!-- cv carrier e_des={e_des} -->\n(.*?)\n<!-- /cv carrier -->", page, re.S)
        assert m and m.group(1).strip() == format_cv_markdown(report).strip(), e_des
        assert report["dataset"]["e_des"] == e_des
        assert report["classifier"]["encoder"] == "person" and "classifier_population" in report
        tested = sorted(p for fold in report["cv"]["folds"] for p in fold)
        assert tested == sorted(set(tested)) and len(tested) == report["dataset"]["n_participants"] == 11
    by_k = {row["k"]: row["balanced_accuracy"] for row in reports[1]["classifier"]["by_neutral_reaches"]}
    text = " ".join(page.split())
    # the figures the targets' bullets quote are the reports'
    one, zero = reports[1], reports[0]
    c, pop = one["classifier"]["balanced_accuracy"], one["classifier_population"]["balanced_accuracy"]
    shift1, shift0 = one["methods"]["person_shift"], zero["methods"]["person_shift"]
    margin1 = one["unaltered"]["discriminability"] - 0.15
    margin0 = zero["unaltered"]["discriminability"] - 0.15
    for quoted in (f"at {c:.3f} against the population ε̂'s {pop:.3f}, {c - pop:+.3f}",
                   f"usable {shift1['usable_rate']:.3f} ({shift1['usable_rate_ci'][0]:.2f}–"
                   f"{shift1['usable_rate_ci'][1]:.2f})",
                   f"recorded fear at {shift1['discriminability']:.3f} (≤ 0.65)",
                   f"by the judge at {shift1['judge_encodes']:.3f}, against {one['recorded']['judge_encodes']:.3f}",
                   f"unaltered movements ({one['unaltered']['discriminability']:.3f}), which would need ≤ "
                   f"{margin1:.3f}",
                   f"than `person_shift`, at {one['baseline']['reference_retimed']['discriminability']:.3f}",
                   f"more, at {one['methods']['offline_retimed']['discriminability']:.3f}",
                   f"told apart at {shift0['discriminability']:.3f}, below 0.65 (though "
                   f"{shift0['discriminability'] - margin0:.3f} above the margin's {margin0:.3f})",
                   f"usable: {shift0['usable_rate']:.3f} ({shift0['usable_rate_ci'][0]:.2f}–"
                   f"{shift0['usable_rate_ci'][1]:.2f})",
                   f"at {shift0['judge_encodes']:.3f}, as often as the people's recorded reaches that encode it "
                   f"({zero['recorded']['judge_encodes']:.3f})",
                   f"it gives {by_k[2]:.3f}, {by_k[3]:.3f}, {by_k[4]:.3f} and {by_k[5]:.3f} for k = 2, 3, 4 and 5, "
                   f"and {by_k[1]:.3f} for k = 1",
                   f"g of {shift1['mean_c']:.2f} (e_des = 1) and {shift0['mean_c']:.2f} (e_des = 0)"):
        assert quoted in text, quoted
    # the bullets' verdicts: the encoder meets +0.05 and beats the population ε̂ by more than 0.04 from k = 2;
    # e_des 1 meets ≤ 0.65 and misses the margin; e_des 0 meets ≤ 0.65, misses the margin, meets the judge and
    # misses usable
    assert c - pop >= 0.05 and min(by_k[k] for k in (2, 3, 4, 5)) - pop > 0.04
    assert margin1 < shift1["discriminability"] <= 0.65
    assert margin0 < shift0["discriminability"] <= 0.65
    assert f"the person encoder beats the population ε̂ by {c - pop:+.3f}" in " ".join(
        (ROOT / "README.md").read_text().split())  # the README's quote of it
    assert shift0["judge_encodes"] >= zero["recorded"]["judge_encodes"] and shift0["usable_rate"] < 0.90
    out = tmp_path / "carrier.csv.gz"
    entrypoint(CARRIER_STUDY.split()[1:] + [str(out)])
    assert {r["dataset"]["study"] for r in reports.values()} == {read_csv(out).fingerprint()}
