"""The browser experiment of a stimulus set: ``experiment/index.html`` on jsPsych, run from disk or from a server.

jsPsych and its plugins are not part of kinencode: ``npm ci`` in the repository installs the versions pinned in
``package.json`` into ``node_modules``, and :func:`write_experiment` copies the browser builds it needs into
``experiment/lib/``. The folder is found by :func:`jspsych_dir`: the one given, else ``$KINENCODE_JSPSYCH``, else the
repository's ``node_modules``. The page uses relative paths into the set only.

Where it has been run: from disk in Chromium (file-only mode: the last screen downloads a CSV) and from
``kinencode collect`` (:mod:`kinencode.stimuli.collect`, which serves ``experiment/collect.js``: each answer is sent
the moment it is given, buffered in ``localStorage`` while the server cannot be reached). The page calls
``jatos.submitResultData`` when a ``jatos.js`` beside it defines ``jatos``, but it has not been tried on JATOS,
Pavlovia (which needs its own plugin to save) or Cognition.run.

The timeline: the observer id (from ``?observer=`` in the URL, else a first screen asks for one and reloads the page
with it; ids are ``[A-Za-z0-9_-]{1,64}``), instructions, the practice stimuli (other trials, ``phase = practice``,
never sent or scored), then the observer's own order of the test stimuli (:mod:`kinencode.stimuli.orders`, computed
in the page; the tests check it against the Python). Each trial is a fixation cross, the video with a forced choice
by key (allowed while it plays; the RT counts from the video's start), and a confidence rating by key. From a
server, a page reopened with the same observer id resumes at the first trial the server has no answer to. The CSV
has one row per screen; choice rows carry ``order_index`` and ``order_seed``; :mod:`kinencode.stimuli.readout`
reads it.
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
from kinencode.stimuli.orders import OrderDesign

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
        n_practice: Practice trials before the test (other trials than the test's).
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


def write_experiment(set_dir: Path, items: Sequence[dict[str, Any]], design: OrderDesign, config: ExperimentConfig,
                     node_modules: Path, *, title: str = "Movement perception") -> dict[str, Any]:
    """Write ``experiment/`` into a stimulus set: index.html, the jsPsych files, and return the manifest's record.

    Args:
        set_dir: The stimulus set's (temporary) folder.
        items: Every stimulus, as ``conditions.csv`` lists it: ``stimulus``, ``video`` (relative to the set),
            ``condition``, ``method``, ``display``, ``phase`` and, for the test, ``trial_index``, ``version_index``
            and ``display_index`` of ``design``.
        design: How each observer's order is formed (:mod:`kinencode.stimuli.orders`).
        config: Keys, labels, confidence scale and practice.
        node_modules: Where jsPsych is installed (:func:`jspsych_dir`).
        title: The page's title.
    """
    if not items or any(not t.get("video") for t in items):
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
    keys = ("stimulus", "condition", "method", "display")
    practice = [{**{k: t[k] for k in keys}, "video": "../" + t["video"]} for t in items if t["phase"] == "practice"]
    test = [{**{k: t[k] for k in keys}, "video": "../" + t["video"], "trial_index": t["trial_index"],
             "version_index": t["version_index"], "display_index": t["display_index"]}
            for t in items if t["phase"] == "test"]
    settings = {"trials": test, "practice": practice, "design": dataclasses.asdict(design),
                **dataclasses.asdict(config)}
    (exp / "index.html").write_text(_PAGE.replace("%TITLE%", html.escape(title))
                                    .replace("%SETTINGS%", json.dumps(settings, indent=1).replace("</", "<\\/")))
    return {"file": "experiment/index.html", "jspsych": versions, "config": dataclasses.asdict(config),
            "n_trials": len(test), "n_practice": len(practice),
            "output": "CSV, one row per screen; choices: task = choice, phase = practice | test, stimulus_id, "
                      "encodes (1 = the encodes key), rt [ms], order_index (1 ...: the place in the observer's "
                      "order), order_seed, block; the confidence row after it: task = confidence, confidence "
                      "(1 = guessing)"}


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
<!-- JATOS serves jatos.js beside the page, kinencode collect serves collect.js; from disk both are absent. -->
<script src="jatos.js" onerror="this.remove()"></script>
<script src="collect.js" onerror="this.remove()"></script>
<style>body { background: #111; color: #eee; } .kin-keys { font-size: 1.2em; margin-top: 1em; }
#kin-status { position: fixed; bottom: 4px; right: 8px; font-size: 11px; color: #888; }</style>
</head>
<body>
<div id="kin-status"></div>
<script>
// Written by kinencode export. Each observer's order: kinencode/stimuli/orders.py, mirrored here.
const SETTINGS = %SETTINGS%;
const COLLECT = window.KINENCODE_COLLECT || null;
const ID = /^[A-Za-z0-9_-]{1,64}$/;

function fnv1a(text) {
  let h = 0x811c9dc5;
  for (const b of new TextEncoder().encode(text)) h = Math.imul(h ^ b, 0x01000193) >>> 0;
  return h >>> 0;
}
function lowbias32(x) {
  x = x >>> 0; x ^= x >>> 16; x = Math.imul(x, 0x7feb352d); x ^= x >>> 15; x = Math.imul(x, 0x846ca68b);
  x ^= x >>> 16; return x >>> 0;
}
function observerIndex(id) { const m = /(\d{1,9})$/.exec(id); return m ? parseInt(m[1], 10) : fnv1a(id); }
function orderSeed(seed, id) { return fnv1a(String(seed) + ":" + id); }
function observerOrder(design, id) {
  const k = design.n_versions, n = design.n_trials, row = observerIndex(id) % k, state = orderSeed(design.seed, id);
  let counter = 0;
  const out = [];
  for (let d = 0; d < design.n_displays; d++) {
    for (let b = 0; b < k; b++) {
      const block = [];
      for (let i = 0; i < n; i++) block.push([i, (i + b + row) % k]);
      for (let j = n - 1; j > 0; j--) {
        counter++;
        const r = lowbias32(state + Math.imul(counter, 0x9e3779b9)) % (j + 1);
        [block[j], block[r]] = [block[r], block[j]];
      }
      for (const [i, v] of block) {
        out.push({order_index: out.length + 1, block: d * k + b + 1, trial_index: i, version_index: v,
                  display_index: d});
      }
    }
  }
  return out;
}

// Answers on their way to kinencode collect: kept in localStorage until the server has stored them.
function Outbox(observer) {
  const key = "kinencode:" + location.pathname + ":" + observer;
  const read = () => JSON.parse(localStorage.getItem(key) || "[]");
  const write = (list) => localStorage.setItem(key, JSON.stringify(list));
  let sending = false, timer = null;
  const status = () => {
    const n = read().length;
    document.getElementById("kin-status").textContent = n ? n + " answer(s) waiting for the server" : "saved";
  };
  async function flush() {
    if (sending) return;
    sending = true;
    try {
      for (let list = read(); list.length; list = read()) {
        let r;
        try {
          r = await fetch(COLLECT.answers, {method: "POST", headers: {"Content-Type": "application/json"},
                                            body: JSON.stringify(list[0])});
        } catch (e) { break; }  // the server cannot be reached: keep the answer, try again later
        if (r.status >= 500) break;
        if (r.status >= 400) console.error("kinencode collect refused an answer", r.status, await r.text());
        write(read().slice(1));
      }
    } finally {
      sending = false;
      status();
      if (read().length && timer === null) timer = setTimeout(() => { timer = null; flush(); }, 1000);
    }
  }
  window.addEventListener("online", flush);
  return {push: (a) => { write(read().concat([a])); status(); flush(); }, pending: read, flush: flush};
}

function askObserver() {
  const jsPsych = initJsPsych();
  let bad = false;
  jsPsych.run([{
    timeline: [{
      type: jsPsychSurveyText, data: {task: "observer"},
      questions: () => [{prompt: (bad ? "<p>Use 1 to 64 letters, digits, _ or -.</p>" : "") +
                         "Your observer id (as given by the experimenter):", name: "observer", required: true}],
    }],
    loop_function: (data) => { bad = !ID.test(data.values()[0].response.observer.trim()); return bad; },
    on_timeline_finish: () => {
      const id = jsPsych.data.get().last(1).values()[0].response.observer.trim();
      const params = new URLSearchParams(location.search);
      params.set("observer", id);
      location.search = params.toString();
    },
  }]);
}

async function run(observer) {
  const seed = orderSeed(SETTINGS.design.seed, observer);
  const byIndex = new Map(SETTINGS.trials.map(
    (t) => [t.display_index + ":" + t.trial_index + ":" + t.version_index, t]));
  const order = observerOrder(SETTINGS.design, observer).map(
    (p) => ({...p, item: byIndex.get(p.display_index + ":" + p.trial_index + ":" + p.version_index)}));
  const done = new Set();
  let outbox = null;
  if (COLLECT) {
    outbox = Outbox(observer);
    const r = await fetch(COLLECT.observers + encodeURIComponent(observer));
    if (r.ok) (await r.json()).answered.forEach((i) => done.add(i));
    outbox.pending().forEach((a) => done.add(a.order_index));
    outbox.flush();
  }
  const jsPsych = initJsPsych({
    on_finish: function () {
      if (COLLECT) {
        const wait = () => {
          const n = outbox.pending().length;
          document.body.innerHTML = '<p style="margin:3em" id="kin-end">' + (n ? "Saving your answers (" + n +
            " waiting for the server)&hellip;" : "Thank you. Your answers are saved.") + "</p>";
          if (n) { outbox.flush(); setTimeout(wait, 500); }
        };
        wait();
        return;
      }
      const csv = jsPsych.data.get().csv();
      if (typeof jatos !== "undefined") { jatos.submitResultData(csv).then(() => jatos.endStudy()); return; }
      jsPsych.data.get().localSave("csv", "responses_" + observer + ".csv");
      document.body.innerHTML = '<p style="margin:3em">Thank you. Your answers were saved as a CSV file.</p>';
    },
  });
  jsPsych.data.addProperties({observer: observer});
  const K = SETTINGS.encodes_key, N = SETTINGS.other_key;
  const label = (k) => "<b>" + k.toUpperCase() + "</b>";
  const keysLine = '<p class="kin-keys">' + label(K) + ": " + SETTINGS.encodes_label + " &nbsp;&nbsp; " + label(N) +
    ": " + SETTINGS.other_label + "</p>";
  const levels = Array.from({length: SETTINGS.confidence_levels}, (_, i) => String(i + 1));
  const todo = order.filter((p) => !done.has(p.order_index));
  const timeline = [];
  if (done.size === 0) {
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
  } else if (todo.length) {
    timeline.push({type: jsPsychHtmlKeyboardResponse, choices: [" "], data: {task: "resume"},
                   stimulus: "<p>Welcome back. You go on at trial " + todo[0].order_index + " of " + order.length +
                             ".</p>" + keysLine + "<p>Press the space bar.</p>"});
  }
  function trial(item, phase, place) {
    const data = {phase: phase, stimulus_id: item.stimulus, condition: item.condition, method: item.method,
                  display: item.display, order_index: place ? place.order_index : null,
                  block: place ? place.block : null, order_seed: place ? seed : null};
    let choice = null;
    return [
      {type: jsPsychHtmlKeyboardResponse, stimulus: '<p style="font-size:48px">+</p>', choices: "NO_KEYS",
       trial_duration: SETTINGS.fixation_ms, data: {...data, task: "fixation"}},
      {type: jsPsychVideoKeyboardResponse, stimulus: [item.video], choices: [K, N], width: 640,
       response_allowed_while_playing: true, trial_ends_after_video: false, autoplay: true,
       prompt: "<p>" + SETTINGS.question + "</p>" + keysLine, data: {...data, task: "choice"},
       on_finish: (d) => { d.encodes = jsPsych.pluginAPI.compareKeys(d.response, K) ? 1 : 0; choice = d; }},
      {type: jsPsychHtmlKeyboardResponse, choices: levels, data: {...data, task: "confidence"},
       stimulus: "<p>How sure are you?</p><p>1 (guessing) &hellip; " + SETTINGS.confidence_levels + " (certain)</p>",
       on_finish: (d) => {
         d.confidence = Number(d.response);
         if (outbox && phase === "test") {
           outbox.push({observer: observer, stimulus: item.stimulus, order_index: place.order_index,
                        order_seed: seed, encodes: choice.encodes, rt: choice.rt, confidence: d.confidence});
         }
       }},
    ];
  }
  if (done.size === 0) {
    SETTINGS.practice.forEach((item) => timeline.push(...trial(item, "practice", null)));
    timeline.push({type: jsPsychHtmlKeyboardResponse, choices: [" "], data: {task: "start"},
                   stimulus: "<p>That was the practice. The experiment starts now.</p><p>Press the space bar.</p>"});
  }
  todo.forEach((p) => timeline.push(...trial(p.item, "test", p)));
  timeline.push({type: jsPsychHtmlKeyboardResponse, choices: [" "], data: {task: "end"},
                 stimulus: "<p>Done, thank you.</p><p>Press the space bar to save your answers.</p>"});
  if (COLLECT) {  // from a server, every video in memory first: a server that goes away for a while stops nothing
    const videos = SETTINGS.practice.concat(todo.map((p) => p.item)).map((t) => t.video);
    await new Promise((resolve) => jsPsych.pluginAPI.preloadVideo(videos, resolve, () => {}, resolve));
  }
  window.KINENCODE = {observer: observer, order: order, outbox: outbox, jsPsych: jsPsych};
  jsPsych.run(timeline);
}

window.KINENCODE_ORDERS = {observerOrder: observerOrder, orderSeed: orderSeed, observerIndex: observerIndex};
const given = new URLSearchParams(location.search).get("observer");
if (given && ID.test(given)) run(given); else askObserver();
</script>
</body>
</html>
"""
