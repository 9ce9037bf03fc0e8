"""Five observers at once in Chromium against `kinencode collect`, each in their own order: one tab closed after 10
answers and reopened resumes at answer 11, the server is stopped and restarted mid-session (the pages keep their
answers in localStorage meanwhile), and at the end the database holds exactly one row per answer; readout of the
database gives the same JSON as readout of the CSVs of the same answers."""

from __future__ import annotations

import csv
import json
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from browser import app_data, browser, free_port  # noqa: F401  (fixtures)
from conftest import HANG_S, require
from test_experiment_browser import PLAYING, expected_order

from kinencode.cli.main import entrypoint
from kinencode.stimuli.store import AnswerStore, set_sha256

pytestmark = pytest.mark.browser

OBSERVERS = ["S01", "S02", "S03", "S04", "S05"]
CURRENT = "() => KINENCODE.jsPsych.getCurrentTrial().data"
LAST_CHOICE = "() => KINENCODE.jsPsych.data.get().filter({task: 'choice'}).last(1).values()[0]"


@pytest.fixture(scope="module")
def stimulus_set(app_data, tmp_path_factory):  # noqa: F811
    from kinencode.stimuli import export_stimuli
    from kinencode.stimuli.experiment import jspsych_dir

    try:
        jspsych_dir()
    except ValueError as e:
        require(False, str(e))
    bundle, study = app_data
    out = tmp_path_factory.mktemp("collect") / "set"
    return export_stimuli(bundle, study, out, n=6, methods=("offline_exact",), fps=10, size=(160, 120), seed=5,
                          progress=False)


class Server:
    """`kinencode collect` as its own process on a fixed port, so that it can be stopped and started again."""

    def __init__(self, folder: Path, db: Path, port: int) -> None:
        self.args = [sys.executable, "-m", "kinencode", "collect", "--stimuli", str(folder), "--db", str(db),
                     "--port", str(port)]
        self.proc: subprocess.Popen | None = None

    def start(self) -> None:
        self.proc = subprocess.Popen(self.args, stdout=subprocess.PIPE, text=True)
        line = self.proc.stdout.readline()  # printed once the socket listens
        assert "observers open" in line, line

    def stop(self) -> None:
        self.proc.terminate()
        # uvicorn shuts down gracefully on SIGTERM, then re-raises it: the exit status is the signal's
        assert self.proc.wait(timeout=HANG_S) in (0, -signal.SIGTERM)


class Observer:
    """One observer's tab: answers one trial at a time, records what it was shown and what it answered."""

    def __init__(self, context, url: str, oid: str) -> None:
        self.context, self.url, self.oid = context, url, oid
        self.shown: list[str] = []
        self.answers: list[dict] = []
        self.open()

    def open(self) -> None:
        self.page = self.context.new_page()
        self.page.goto(self.url)

    def begin(self, n_practice: int) -> None:
        self.page.get_by_text("moving dots").wait_for(timeout=1000 * HANG_S)
        self.page.keyboard.press("ArrowRight")
        self.page.keyboard.press("ArrowRight")
        for _ in range(n_practice):
            self.answer(practice=True)
        self.page.get_by_text("The experiment starts now").wait_for(timeout=1000 * HANG_S)
        self.page.keyboard.press(" ")

    def answer(self, practice: bool = False) -> None:
        page = self.page
        page.locator("video").wait_for(timeout=1000 * HANG_S)
        page.wait_for_function(PLAYING, timeout=1000 * HANG_S)
        data = page.evaluate(CURRENT)
        assert data["task"] == "choice" and data["phase"] == ("practice" if practice else "test")
        k = len(self.answers)
        key = "f" if (k + len(self.oid)) % 3 else "j"
        page.keyboard.press(key)
        page.get_by_text("How sure are you?").wait_for(timeout=1000 * HANG_S)
        page.keyboard.press(str(1 + k % 4))
        page.wait_for_function(f"() => KINENCODE.jsPsych.getCurrentTrial().data.stimulus_id !== "
                               f"{json.dumps(data['stimulus_id'])} || KINENCODE.jsPsych.getCurrentTrial().data.task "
                               "!== 'confidence'", timeout=1000 * HANG_S)
        if practice:
            return
        choice = page.evaluate(LAST_CHOICE)
        assert choice["stimulus_id"] == data["stimulus_id"] and choice["order_index"] == k + 1
        self.shown.append(data["stimulus_id"])
        self.answers.append({"observer": self.oid, "stimulus": data["stimulus_id"], "response": int(key == "f"),
                             "rt_ms": float(choice["rt"]), "confidence": 1 + k % 4})

    def pending(self) -> int:
        return self.page.evaluate("() => KINENCODE.outbox.pending().length")


def test_five_observers_at_once_lose_nothing_through_a_closed_tab_and_a_server_restart(
        browser, stimulus_set, tmp_path):  # noqa: F811
    db = tmp_path / "answers.sqlite"
    port = free_port()
    server = Server(stimulus_set, db, port)
    server.start()
    practice, _ = expected_order(stimulus_set, "S01")
    n = len(expected_order(stimulus_set, "S01")[1])
    assert n == 12
    contexts = [browser.new_context() for _ in OBSERVERS]
    tabs = [Observer(c, f"http://127.0.0.1:{port}/experiment/?observer={o}", o) for c, o in zip(contexts, OBSERVERS)]
    try:
        for t in tabs:
            t.begin(len(practice))
        restarted = reopened = False
        while any(len(t.answers) < n for t in tabs):
            if not restarted and all(len(t.answers) == 4 for t in tabs):
                server.stop()  # the server goes away: each tab answers one trial meanwhile, kept in localStorage
                for t in tabs:
                    t.answer()
                    t.page.get_by_text("waiting for the server").wait_for(timeout=1000 * HANG_S)
                    assert t.pending() >= 1
                server.start()
                restarted = True
            if not reopened and len(tabs[0].answers) == 10:  # S01's tab is closed after 10 answers, opened again
                s01 = tabs[0]
                s01.page.close()
                s01.open()
                s01.page.get_by_text("You go on at trial 11 of 12").wait_for(timeout=1000 * HANG_S)
                s01.page.keyboard.press(" ")
                reopened = True
            for t in tabs:
                if len(t.answers) < n:
                    t.answer()
        assert restarted and reopened
        for t in tabs:
            t.page.get_by_text("Press the space bar to save").wait_for(timeout=1000 * HANG_S)
            t.page.keyboard.press(" ")
            t.page.get_by_text("Your answers are saved.").wait_for(timeout=1000 * HANG_S)
            assert t.pending() == 0
    except Exception:
        for t in tabs:
            t.page.screenshot(path=str(tmp_path / f"collect-failure-{t.oid}.png"))
        raise
    finally:
        for c in contexts:
            c.close()
        server.stop()

    for t in tabs:  # each tab showed the observer's own order, S01's across its reopening too
        assert t.shown == expected_order(stimulus_set, t.oid)[1]
    assert len({tuple(t.shown) for t in tabs}) == len(tabs)
    store = AnswerStore(db, set_sha256(stimulus_set), create=False)
    stored = {(r.observer, r.stimulus): r for r in store.responses()}
    assert store.count() == len(stored) == len(OBSERVERS) * n, "one row per answer: none lost, none doubled"
    store.close()
    for t in tabs:
        for a in t.answers:
            r = stored[(a["observer"], a["stimulus"])]
            assert (r.response, r.rt_ms, r.confidence) == (a["response"], a["rt_ms"], a["confidence"])
    files = []
    for t in tabs:
        files.append(tmp_path / f"responses_{t.oid}.csv")
        with files[-1].open("w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(t.answers[0]))
            w.writeheader()
            w.writerows({**a, "rt_ms": repr(a["rt_ms"])} for a in t.answers)
    entrypoint(["readout", "--stimuli", str(stimulus_set), "--db", str(db), "--json", str(tmp_path / "db.json"),
                "--n-boot", "300"])
    entrypoint(["readout", "--stimuli", str(stimulus_set), "--responses", *map(str, files), "--json",
                str(tmp_path / "csv.json"), "--n-boot", "300"])
    from_db, from_csv = (json.loads((tmp_path / f"{k}.json").read_text()) for k in ("db", "csv"))
    assert from_db == from_csv and from_db["n_responses"] == len(OBSERVERS) * n
