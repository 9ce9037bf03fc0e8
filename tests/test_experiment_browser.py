"""The exported browser experiment, run end to end in Chromium from disk with the network refused: instructions,
practice, every stimulus video playing from the set, answers by key presses, a CSV download that readout reads."""

from __future__ import annotations

import csv
import json

import pytest

from kinencode.cli.main import entrypoint

from browser import app_data, browser  # noqa: F401  (fixtures)
from conftest import require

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


def test_the_experiment_runs_offline_from_disk_and_its_answers_read_back(browser, stimulus_set, tmp_path):  # noqa: F811
    with open(stimulus_set / "conditions.csv", newline="") as f:
        order = [r["stimulus"] for r in csv.DictReader(f)]
    manifest = json.loads((stimulus_set / "manifest.json").read_text())
    n_practice = manifest["experiment"]["n_practice"]
    context = browser.new_context(accept_downloads=True, offline=True)
    asked = []  # anything but the set's own files is refused, and recorded

    def refuse(route):
        asked.append(route.request.url)
        route.abort()

    context.route("http*://**/*", refuse)
    page = context.new_page()
    try:
        page.goto((stimulus_set / "experiment" / "index.html").as_uri() + "?observer=obs-7")
        page.get_by_text("moving dots").wait_for(timeout=30_000)
        page.keyboard.press("ArrowRight")
        page.keyboard.press("ArrowRight")
        shown, answers = [], {}
        for k in range(n_practice + len(order)):
            if k == n_practice:
                page.get_by_text("The experiment starts now").wait_for(timeout=10_000)
                page.keyboard.press(" ")
            page.locator("video").wait_for(timeout=10_000)
            page.wait_for_function(PLAYING, timeout=30_000)  # the video loads from ../video/ and plays
            src = page.locator("video").evaluate("v => v.currentSrc")
            shown.append(src.rsplit("/", 1)[-1].removesuffix(".mp4"))
            key = "f" if k % 3 else "j"
            page.keyboard.press(key)
            page.get_by_text("How sure are you?").wait_for(timeout=10_000)
            page.keyboard.press(str(1 + k % 4))
            if k >= n_practice:
                answers[shown[-1]] = (int(key == "f"), 1 + k % 4)
        page.get_by_text("Press the space bar to save").wait_for(timeout=10_000)
        with page.expect_download(timeout=30_000) as download:
            page.keyboard.press(" ")
        saved = tmp_path / "responses.csv"
        download.value.save_as(saved)
    except Exception:
        page.screenshot(path=str(tmp_path / "experiment-failure.png"))
        raise
    finally:
        context.close()
    assert shown == order[:n_practice] + order, "the videos follow the counterbalanced order of conditions.csv"
    assert asked == [], f"the experiment asked the network for {asked}"
    report_path = tmp_path / "report.json"
    entrypoint(["readout", "--stimuli", str(stimulus_set), "--responses", str(saved), "--json", str(report_path),
                "--n-boot", "200"])
    report = json.loads(report_path.read_text())
    assert report["n_observers"] == 1 and report["n_responses"] == len(order)
    per = {s["stimulus"]: s for s in report["stimuli"]}
    assert set(per) == set(order)
    for sid, (encodes, _) in answers.items():
        assert per[sid]["p_encodes"] == encodes and per[sid]["n"] == 1 and per[sid]["rt_mean_ms"] > 0
    assert {per[s]["confidence_mean"] for s in answers} == {c for _, c in answers.values()}
    assert "offline_exact" in report["methods"]


def test_without_an_observer_in_the_url_a_first_screen_asks_for_it(browser, stimulus_set, tmp_path):  # noqa: F811
    context = browser.new_context(offline=True)
    page = context.new_page()
    try:
        page.goto((stimulus_set / "experiment" / "index.html").as_uri())
        page.get_by_text("Your observer id").wait_for(timeout=30_000)
        page.locator("input[type=text]").fill("obs-9")
        page.locator("#jspsych-survey-text-next").click()
        page.get_by_text("moving dots").wait_for(timeout=10_000)
        observer = page.evaluate("() => jsPsych.data.get().values().at(-1).observer")
    finally:
        context.close()
    assert observer == "obs-9"
