"""The browser experiment of a stimulus set: ``experiment/index.html`` on jsPsych, runnable from disk or a host.

jsPsych and its plugins are not part of kinencode: ``npm ci`` in the repository installs the versions pinned in
``package.json`` into ``node_modules``, and :func:`write_experiment` copies the browser builds it needs into
``experiment/lib/``, so the set runs offline from disk and, unchanged, on JATOS, Pavlovia or Cognition.run. The
folder is found by :func:`jspsych_dir`: the one given, else ``$KINENCODE_JSPSYCH``, else the repository's
``node_modules``.

The timeline: the observer id (from ``?observer=`` in the URL, else a first screen asks for it), instructions,
``n_practice`` practice trials (the first stimuli of the order, marked ``phase = practice``), then every stimulus in
the counterbalanced order of ``conditions.csv``. Each trial is a fixation cross, the video with a forced choice by
key (allowed while it plays; the RT counts from the video's start), and a confidence rating by key. The last screen
saves the data: inside JATOS through ``jatos.submitResultData``, elsewhere as a CSV download (Cognition.run keeps
jsPsych's data itself). The CSV has one row per screen; :mod:`kinencode.stimuli.readout` reads it.
"""

from __future__ import annotations

import dataclasses
import html
import json
import os
import shutil
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from kinencode.errors import InputError

__all__ = ["JSPSYCH_ENV", "LIBRARY_FILES", "ExperimentConfig", "jspsych_dir", "write_experiment"]

JSPSYCH_ENV = "KINENCODE_JSPSYCH"
"""The environment variable naming a ``node_modules`` folder that holds jsPsych and its plugins."""

LIBRARY_FILES = {
    "jspsych.js": "jspsych/dist/index.browser.min.js",
    "jspsych.css": "jspsych/css/jspsych.css",
    "plugin-html-keyboard-response.js": "@jspsych/plugin-html-keyboard-response/dist/index.browser.min.js",
    "plugin-instructions.js": "@jspsych/plugin-instructions/dist/index.browser.min.js",
    "plugin-survey-text.js": "@jspsych/plugin-survey-text/dist/index.browser.min.js",
    "plugin-video-keyboard-response.js": "@jspsych/plugin-video-keyboard-response/dist/index.browser.min.js",
}
"""File in ``experiment/lib/`` → its source under ``node_modules``."""

_PACKAGES = ("jspsych", "@jspsych/plugin-html-keyboard-response", "@jspsych/plugin-instructions",
             "@jspsych/plugin-survey-text", "@jspsych/plugin-video-keyboard-response")


@dataclasses.dataclass(frozen=True)
class ExperimentConfig:
    """The observer's task: the keys and labels of the forced choice, the confidence scale, the practice.

    Attributes:
        encodes_key: The key meaning "the movement shows it" (a response of 1).
        other_key: The key meaning "it does not".
        encodes_label: What the observer reads for ``encodes_key``.
        other_label: What the observer reads for ``other_key``.
        question: The question under the video.
        confidence_levels: Points of the confidence scale, keys 1 … n (1: guessing).
        n_practice: Practice trials before the test.
        fixation_ms: The fixation cross before each video [ms].
    """

    encodes_key: str = "f"
    other_key: str = "j"
    encodes_label: str = "afraid"
    other_label: str = "not afraid"
    question: str = "Was the person who made this movement afraid?"
    confidence_levels: int = 4
    n_practice: int = 2
    fixation_ms: int = 500

    def __post_init__(self) -> None:
        keys = (self.encodes_key, self.other_key)
        if any(len(k) != 1 or not k.isalnum() for k in keys) or self.encodes_key.lower() == self.other_key.lower():
            raise InputError(f"choice keys must be two different letters or digits, got {keys}")
        if not 2 <= self.confidence_levels <= 9:
            raise InputError(f"the confidence scale has 2 to 9 levels, got {self.confidence_levels}")
        if any(k.isdigit() and int(k) <= self.confidence_levels for k in keys):
            raise InputError(f"choice keys {keys} collide with the confidence keys 1-{self.confidence_levels}")
        if self.n_practice < 0 or self.fixation_ms < 0:
            raise InputError("n_practice and fixation_ms must not be negative")


def jspsych_dir(given: str | Path | None = None) -> Path:
    """The ``node_modules`` folder holding jsPsych and its plugins: ``given``, else $KINENCODE_JSPSYCH, else the
    repository's (beside ``kinencode/``).

    Raises:
        InputError: a file of :data:`LIBRARY_FILES` is missing there; the message says how to install them.
    """
    if given is not None:
        folder, source = Path(given), "--jspsych"
    elif os.environ.get(JSPSYCH_ENV):
        folder, source = Path(os.environ[JSPSYCH_ENV]), f"${JSPSYCH_ENV}"
    else:
        folder, source = Path(__file__).resolve().parents[2] / "node_modules", "the repository's node_modules"
    missing = [src for src in LIBRARY_FILES.values() if not (folder / src).is_file()]
    if missing:
        raise InputError(
            f"{folder} ({source}): jsPsych is not installed there (missing {missing[0]}); run `npm ci` in the "
            "kinencode repository (package.json pins the versions), or point --jspsych or "
            f"${JSPSYCH_ENV} at a node_modules folder holding jspsych and @jspsych/plugin-*; --no-experiment skips "
            "the browser experiment")
    return folder


def _versions(folder: Path) -> dict[str, str]:
    out = {}
    for p in _PACKAGES:
        meta = json.loads((folder / p / "package.json").read_text())
        out[p] = f"{meta.get('version', '?')} ({meta.get('license', '?')})"
    return out


def write_experiment(set_dir: Path, trials: Sequence[dict[str, Any]], config: ExperimentConfig,
                     node_modules: Path, *, title: str = "Movement perception") -> dict[str, Any]:
    """Write ``experiment/`` into a stimulus set: index.html, the jsPsych files, and return the manifest's record.

    Args:
        set_dir: The stimulus set's (temporary) folder.
        trials: The test trials in presentation order, each with ``stimulus``, ``video`` (relative to the set),
            ``condition``, ``method``, ``display``, ``block`` and ``order``.
        config: Keys, labels, confidence scale and practice.
        node_modules: Where jsPsych is installed (:func:`jspsych_dir`).
        title: The page's title.
    """
    if not trials or any(not t.get("video") for t in trials):
        raise InputError("the browser experiment needs a video of every stimulus; export with a video")
    exp = set_dir / "experiment"
    lib = exp / "lib"
    lib.mkdir(parents=True)
    for name, src in LIBRARY_FILES.items():
        shutil.copyfile(node_modules / src, lib / name)
    versions = _versions(node_modules)
    (lib / "NOTICE.txt").write_text("Copied by kinencode export from npm packages (version, licence):\n"
                                    + "".join(f"  {p} {v}\n" for p, v in versions.items())
                                    + "jsPsych: https://www.jspsych.org (MIT licence, (c) Joshua R. de Leeuw)\n")
    items = [{"stimulus": t["stimulus"], "video": "../" + t["video"], "condition": t["condition"],
              "method": t["method"], "display": t["display"], "block": t["block"], "order": t["order"]}
             for t in trials]
    n_practice = min(config.n_practice, len(items))
    settings = {"trials": items, "practice": items[:n_practice], **dataclasses.asdict(config)}
    (exp / "index.html").write_text(_PAGE.replace("%TITLE%", html.escape(title))
                                    .replace("%SETTINGS%", json.dumps(settings, indent=1).replace("</", "<\\/")))
    return {"file": "experiment/index.html", "jspsych": versions, "config": dataclasses.asdict(config),
            "n_trials": len(items), "n_practice": n_practice,
            "output": "CSV, one row per screen; choices: task = choice, phase = practice | test, stimulus_id, "
                      "encodes (1 = the encodes key), rt [ms]; the confidence row after it: task = confidence, "
                      "confidence (1 = guessing)"}


_PAGE = r"""<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>%TITLE%</title>
<script src="lib/jspsych.js"></script>
<script src="lib/plugin-html-keyboard-response.js"></script>
<script src="lib/plugin-instructions.js"></script>
<script src="lib/plugin-survey-text.js"></script>
<script src="lib/plugin-video-keyboard-response.js"></script>
<link rel="stylesheet" href="lib/jspsych.css">
<!-- JATOS serves jatos.js beside the page; from disk or elsewhere it is absent and the data are downloaded. -->
<script src="jatos.js" onerror="this.remove()"></script>
<style>body { background: #111; color: #eee; } .kin-keys { font-size: 1.2em; margin-top: 1em; }</style>
</head>
<body>
<script>
// Written by kinencode export: the stimuli in the counterbalanced order of ../conditions.csv.
const SETTINGS = %SETTINGS%;
const jsPsych = initJsPsych({
  on_finish: function () {
    const csv = jsPsych.data.get().csv();
    if (typeof jatos !== "undefined") { jatos.submitResultData(csv).then(() => jatos.endStudy()); return; }
    const observer = jsPsych.data.get().values()[0].observer || "unknown";
    jsPsych.data.get().localSave("csv", "responses_" + observer.replace(/[^A-Za-z0-9_-]/g, "_") + ".csv");
    document.body.innerHTML = '<p style="margin:3em">Thank you. Your answers were saved as a CSV file.</p>';
  },
});
const K = SETTINGS.encodes_key, N = SETTINGS.other_key;
const label = (k) => "<b>" + k.toUpperCase() + "</b>";
const keysLine = '<p class="kin-keys">' + label(K) + ": " + SETTINGS.encodes_label + " &nbsp;&nbsp; " + label(N) + ": " +
  SETTINGS.other_label + "</p>";
const levels = Array.from({length: SETTINGS.confidence_levels}, (_, i) => String(i + 1));
const timeline = [];
const fromUrl = jsPsych.data.getURLVariable("observer");
if (fromUrl) {
  jsPsych.data.addProperties({observer: fromUrl});
} else {
  timeline.push({
    type: jsPsychSurveyText,
    questions: [{prompt: "Your observer id (as given by the experimenter):", name: "observer", required: true}],
    data: {task: "observer"},
    on_finish: (data) => jsPsych.data.addProperties({observer: data.response.observer.trim()}),
  });
}
timeline.push({
  type: jsPsychInstructions,
  pages: [
    "<p>You will see short videos of a hand reaching for an object, shown as moving dots.</p>" +
    "<p>After each video, answer: " + SETTINGS.question + "</p>" + keysLine,
    "<p>Then rate how sure you are, from 1 (guessing) to " + SETTINGS.confidence_levels + " (certain), " +
    "with the number keys.</p><p>First come " + SETTINGS.practice.length + " practice trials.</p>",
  ],
  key_forward: "ArrowRight", key_backward: "ArrowLeft", show_clickable_nav: true, allow_keys: true,
  data: {task: "instructions"},
});
function trial(item, phase) {
  const data = {phase: phase, stimulus_id: item.stimulus, condition: item.condition, method: item.method,
                display: item.display, block: item.block, order: item.order};
  return [
    {type: jsPsychHtmlKeyboardResponse, stimulus: '<p style="font-size:48px">+</p>', choices: "NO_KEYS",
     trial_duration: SETTINGS.fixation_ms, data: {...data, task: "fixation"}},
    {type: jsPsychVideoKeyboardResponse, stimulus: [item.video], choices: [K, N], width: 640,
     response_allowed_while_playing: true, trial_ends_after_video: false, autoplay: true,
     prompt: "<p>" + SETTINGS.question + "</p>" + keysLine, data: {...data, task: "choice"},
     on_finish: (d) => { d.encodes = jsPsych.pluginAPI.compareKeys(d.response, K) ? 1 : 0; }},
    {type: jsPsychHtmlKeyboardResponse, choices: levels, data: {...data, task: "confidence"},
     stimulus: "<p>How sure are you?</p><p>1 (guessing) &hellip; " + SETTINGS.confidence_levels + " (certain)</p>",
     on_finish: (d) => { d.confidence = Number(d.response); }},
  ];
}
SETTINGS.practice.forEach((item) => timeline.push(...trial(item, "practice")));
timeline.push({type: jsPsychHtmlKeyboardResponse, choices: [" "], data: {task: "start"},
               stimulus: "<p>That was the practice. The experiment starts now.</p><p>Press the space bar.</p>"});
SETTINGS.trials.forEach((item) => timeline.push(...trial(item, "test")));
timeline.push({type: jsPsychHtmlKeyboardResponse, choices: [" "], data: {task: "end"},
               stimulus: "<p>Done, thank you.</p><p>Press the space bar to save your answers.</p>"});
jsPsych.run(timeline);
</script>
</body>
</html>
"""
