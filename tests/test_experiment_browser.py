"""The exported browser experiment, run end to end in Chromium from disk with the network refused: instructions,
practice (other trials), every stimulus video playing from the set in the observer's own order (the page's order is
kinencode.stimuli.orders's), answers by key presses, a CSV download that readout reads."""

from __future__ import annotations

import csv
import json

import pytest
from browser import app_data, browser  # noqa: F401  (fixtures)
from conftest import HANG_S, require

from kinencode.cli.main import entrypoint
from kinencode.stimuli.orders import OrderDesign, observer_order, order_seed

pytestmark = pytest.mark.browser

PLAYING = "() => { const v = document.querySelector('video'); return v && v.readyState >= 2 && v.currentTime > 0; }"


@pytest.fixture(scope="module")
def stimulus_set(app_data, tmp_path_factory):  # noqa: F811
    from kinencode.stimuli import export_stimuli
    from kinencode.stimuli.experiment import jspsych_dir

    try:
        jspsych_dir()
    except ValueError as e:
        require(False, str(e))
    bundle, study = app_data
    out = tmp_path_factory.mktemp("exp") / "set"
    return export_stimuli(bundle, study, out, n=2, methods=("offline_exact",), fps=25, size=(320, 240), seed=3,
                          progress=False)


def expected_order(stimulus_set, observer: str) -> tuple[list[str], list[str]]:
    """(practice stimuli, the observer's test order) of the set, computed in Python."""
    with open(stimulus_set / "conditions.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    c = json.loads((stimulus_set / "manifest.json").read_text())["counterbalancing"]
    design = OrderDesign(c["n_trials"], c["n_versions"], c["n_displays"], c["seed"])
    by = {(int(r["display_index"]), int(r["trial_index"]), int(r["version_index"])): r["stimulus"]
          for r in rows if r["phase"] == "test"}
    return ([r["stimulus"] for r in rows if r["phase"] == "practice"],
            [by[(p.display_index, p.trial_index, p.version_index)] for p in observer_order(design, observer)])


def _play(browser, stimulus_set, observer: str, tmp_path, n_shown: int, n_practice: int):  # noqa: F811
    """Run the experiment in Chromium offline as ``observer``, answering every stimulus; (the stimuli shown in
    turn, the test answers by stimulus, the saved CSV, the URLs asked of the network)."""
    context = browser.new_context(accept_downloads=True, offline=True)
    asked = []  # anything but the set's own files is refused, and recorded

    def refuse(route):
        asked.append(route.request.url)
        route.abort()

    context.route("http*://**/*", refuse)
    page = context.new_page()
    try:
        page.goto((stimulus_set / "experiment" / "index.html").as_uri() + f"?observer={observer}")
        page.get_by_text("moving dots").wait_for(timeout=1000 * HANG_S)
        page.keyboard.press("ArrowRight")
        page.keyboard.press("ArrowRight")
        shown, answers = [], {}
        for k in range(n_shown):
            if k == n_practice:
                page.get_by_text("The experiment starts now").wait_for(timeout=1000 * HANG_S)
                page.keyboard.press(" ")
            page.locator("video").wait_for(timeout=1000 * HANG_S)
            page.wait_for_function(PLAYING, timeout=1000 * HANG_S)  # the video loads from ../video/ and plays
            src = page.locator("video").evaluate("v => v.currentSrc")
            shown.append(src.rsplit("/", 1)[-1].removesuffix(".mp4"))
            key = "f" if k % 3 else "j"
            page.keyboard.press(key)
            page.get_by_text("How sure are you?").wait_for(timeout=1000 * HANG_S)
            page.keyboard.press(str(1 + k % 4))
            if k >= n_practice:
                answers[shown[-1]] = (int(key == "f"), 1 + k % 4)
        page.get_by_text("Press the space bar to save").wait_for(timeout=1000 * HANG_S)
        with page.expect_download(timeout=1000 * HANG_S) as download:
            page.keyboard.press(" ")
        saved = tmp_path / "responses.csv"
        download.value.save_as(saved)
    except Exception:
        page.screenshot(path=str(tmp_path / "experiment-failure.png"))
        raise
    finally:
        context.close()
    return shown, answers, saved, asked


def test_the_experiment_runs_offline_from_disk_and_its_answers_read_back(browser, stimulus_set, tmp_path):  # noqa: F811
    practice, order = expected_order(stimulus_set, "obs-7")
    manifest = json.loads((stimulus_set / "manifest.json").read_text())
    n_practice = manifest["experiment"]["n_practice"]
    assert n_practice == len(practice) == 2 and not set(practice) & set(order)
    assert {s.rsplit("_", 1)[0] for s in practice}.isdisjoint(s.rsplit("_", 1)[0] for s in order), \
        "practice shows other trials than the test"
    shown, answers, saved, asked = _play(browser, stimulus_set, "obs-7", tmp_path, n_practice + len(order), n_practice)
    assert shown == practice + order, "the practice, then the observer's own order (kinencode.stimuli.orders)"
    assert asked == [], f"the experiment asked the network for {asked}"
    report_path = tmp_path / "report.json"
    entrypoint(["readout", "--stimuli", str(stimulus_set), "--responses", str(saved), "--json", str(report_path),
                "--n-boot", "200"])
    report = json.loads(report_path.read_text())
    with open(saved, newline="") as f:
        choices = [r for r in csv.DictReader(f) if r["task"] == "choice" and r["phase"] == "test"]
    assert [int(r["order_index"]) for r in choices] == list(range(1, len(order) + 1))
    assert {r["order_seed"] for r in choices} == {str(order_seed(3, "obs-7"))}
    assert report["n_observers"] == 1 and report["n_responses"] == len(order)
    per = {s["stimulus"]: s for s in report["stimuli"]}
    assert set(per) == set(order)
    for sid, (encodes, _) in answers.items():
        assert per[sid]["p_encodes"] == encodes and per[sid]["n"] == 1 and per[sid]["rt_mean_ms"] > 0
    assert {per[s]["confidence_mean"] for s in answers} == {c for _, c in answers.values()}
    assert "offline_exact" in report["methods"]


def test_without_an_observer_in_the_url_a_first_screen_asks_for_a_valid_one(browser, stimulus_set, tmp_path):  # noqa: F811
    context = browser.new_context(offline=True)
    page = context.new_page()
    try:
        page.goto((stimulus_set / "experiment" / "index.html").as_uri())
        page.get_by_text("Your observer id").wait_for(timeout=1000 * HANG_S)
        page.locator("input[type=text]").fill("obs 9/..")
        page.locator("#jspsych-survey-text-next").click()
        page.get_by_text("Use 1 to 64 letters").wait_for(timeout=1000 * HANG_S)
        page.locator("input[type=text]").fill("obs-9")
        page.locator("#jspsych-survey-text-next").click()
        page.get_by_text("moving dots").wait_for(timeout=1000 * HANG_S)
        observer = page.evaluate("() => [KINENCODE.observer, new URL(location.href).searchParams.get('observer')]")
    finally:
        context.close()
    assert observer == ["obs-9", "obs-9"]


def test_the_pages_orders_are_the_pythons(browser, stimulus_set):  # noqa: F811
    """The page computes each observer's order itself; for ids with a number and without, it is the Python one."""
    context = browser.new_context(offline=True)
    page = context.new_page()
    ids = ["S01", "S02", "S0000000017", "anna", "x_y-z", "Obs123456789012"]
    designs = [OrderDesign(2, 2, 1, 3), OrderDesign(9, 4, 3, 123456789), OrderDesign(40, 2, 1, 0)]
    try:
        page.goto((stimulus_set / "experiment" / "index.html").as_uri() + "?observer=S01")
        page.get_by_text("moving dots").wait_for(timeout=1000 * HANG_S)
        for d in designs:
            got = page.evaluate("([d, ids]) => ids.map((id) => KINENCODE_ORDERS.observerOrder(d, id))",
                                [d.__dict__, ids])
            for oid, js in zip(ids, got):
                assert js == [p.__dict__ for p in observer_order(d, oid)], (d, oid)
        seeds = page.evaluate("(ids) => ids.map((id) => KINENCODE_ORDERS.orderSeed(7, id))", ids)
    finally:
        context.close()
    assert seeds == [order_seed(7, i) for i in ids]


@pytest.fixture(scope="module")
def continuum_set(app_data, tmp_path_factory):  # noqa: F811
    from kinencode.stimuli import export_stimuli
    from kinencode.stimuli.experiment import jspsych_dir

    try:
        jspsych_dir()
    except ValueError as e:
        require(False, str(e))
    bundle, study = app_data
    out = tmp_path_factory.mktemp("cont") / "set"
    return export_stimuli(bundle, study, out, n=2, methods=("offline_exact",), levels=3, fps=25, size=(320, 240),
                          seed=4, progress=False)


def test_a_continuum_plays_every_level_of_every_trial_in_the_observers_own_order(browser, continuum_set, tmp_path):  # noqa: F811
    """Issue 36: the experiment presents every level in per-observer orders; practice shows only the two ends."""
    practice, order = expected_order(continuum_set, "S02")
    manifest = json.loads((continuum_set / "manifest.json").read_text())
    levels = {s["stimulus"]: s["level"] for s in manifest["stimuli"] if s["phase"] == "test"}
    assert sorted(levels[s] for s in order) == [0, 0, 1, 1, 2, 2]
    assert all(s.endswith(("_original", "_offline_exact")) for s in practice)
    shown, answers, saved, asked = _play(browser, continuum_set, "S02", tmp_path, len(practice) + len(order),
                                         len(practice))
    assert shown == practice + order and asked == []
    assert order != expected_order(continuum_set, "S03")[1], "each observer has an order of their own"
    report_path = tmp_path / "report.json"
    entrypoint(["readout", "--stimuli", str(continuum_set), "--responses", str(saved), "--json", str(report_path),
                "--n-boot", "200"])
    p = json.loads(report_path.read_text())["psychometric"]["methods"]["offline_exact"]
    assert p["weights"] == [0.0, 0.5, 1.0] and p["n_answers"] == [2, 2, 2]
    assert [o["observer"] for o in p["per_observer"]] == ["S02"]
