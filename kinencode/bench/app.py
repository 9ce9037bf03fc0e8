"""App benchmarks: server-side time from a control change to the tab's last message, the playback rate, and the
seconds until the Stimuli panel shows its ranking.

A :class:`~kinencode_app.gui.Tab` is driven directly with the server itself as its target (no browser): the
time measured is the session update, the (uncached) library calls and the batched controls, readout, scene and
plots, handed to viser, once the Stimuli ranking that the server starts in the background has finished.
"""

from __future__ import annotations

import dataclasses
import socket
import threading
import time
from typing import Any

import numpy as np
import viser

from kinencode._threads import one_blas_thread
from kinencode.bench.records import Record, record
from kinencode.model.bundle import Bundle
from kinencode.stimuli.precomputed import stored_results
from kinencode.trials import TrialSet
from kinencode_app.gui import Tab
from kinencode_app.server import FRAME_S, App, Player
from kinencode_app.session import Computations
from kinencode_app.stimuli import ranker_for

__all__ = ["bench_app", "run"]

WAIT_CAP_S = 900.0
"""The cap on a wait for the ranking: only a hang reaches it."""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _stats(ms: list[float]) -> dict[str, float]:
    a = np.asarray(ms)
    return {"median_ms": float(np.median(a)), "p95_ms": float(np.percentile(a, 95)), "max_ms": float(a.max()),
            "n": len(a)}


def _timed(tab: Tab, **change: Any) -> tuple[float, float]:
    """[ms] from a control change to the scene's batch, and to the tab's last batch (the plots)."""
    t = time.perf_counter()
    tab.change(**change)
    end = time.perf_counter()
    return 1e3 * (tab.scene_drawn_at - t), 1e3 * (end - t)


def bench_app(bundle: Bundle, study: TrialSet, *, n_changes: int = 30, n_trials: int = 12,
              playback_s: float = 3.0, n_playing: int = 2, ranking_repeats: int = 1) -> list[dict[str, Any]]:
    """``app.ranking_ready_s`` (baseline ``app.ranking_ready_computed_s``) [s], ``app.change_c_p95``,
    ``app.new_trial_p95`` [ms] and ``app.playback_fps`` [frames/s] (docs/design.md records)."""
    # BLAS on one thread, as the app's server runs it (kinencode._threads); restored after.
    with one_blas_thread:
        ranking = _ranking_ready(bundle, study, repeats=ranking_repeats)
        return ranking + _bench_app(bundle, study, n_changes=n_changes, n_trials=n_trials, playback_s=playback_s,
                                    n_playing=n_playing)


def _ranking_ready(bundle: Bundle, study: TrialSet, repeats: int = 1) -> list[Record]:
    """Seconds from the start of the app (as `kinencode serve` starts it, bundle and study loaded) until a tab's
    Stimuli panel shows a ranking, and until it shows every method's: with the trial menu and ranking the bundle
    carries for the study (when it does) and, side by side, computed as without them (the baseline); the median of
    ``repeats`` runs of each, alternated, each on a fresh copy of the bundle (no ranking cached in the process)."""
    has = stored_results(bundle, study) is not None
    runs: dict[bool, list[dict[str, Any]]] = {True: [], False: []}
    for _ in range(repeats):
        for use in ((True, False) if has else (False,)):
            runs[use].append(_one_start(dataclasses.replace(bundle), study, stored=use))

    def med(rs: list[dict[str, Any]], key: str) -> float:
        return float(np.median([r[key] for r in rs]))

    includes = ("from App(...) (the trial menu's ε̂ and best c of every trial, the ranking started on its thread, "
                "or both read from the bundle) to the first tab's Stimuli table showing the rows of the methods "
                "ranked so far; loading the bundle and the study before it is not included")
    computed = runs[False]
    out = [record("app.ranking_ready_computed_s", med(computed, "shown_s"), "s", target_s=3.0, stored=False,
                  runs=[r["shown_s"] for r in computed], every_method_s=med(computed, "complete_s"),
                  app_started_s=med(computed, "started_s"), methods_shown=computed[-1]["methods_shown"],
                  methods=computed[-1]["methods"], trials=len(study), includes=includes)]
    if has:
        fast = runs[True]
        value = med(fast, "shown_s")
        out.insert(0, record("app.ranking_ready_s", value, "s", baseline="app.ranking_ready_computed_s",
                             ratio=out[0]["value"] / value, target_s=3.0, stored=True,
                             runs=[r["shown_s"] for r in fast], every_method_s=med(fast, "complete_s"),
                             app_started_s=med(fast, "started_s"), methods_shown=fast[-1]["methods_shown"],
                             methods=fast[-1]["methods"], trials=len(study), includes=includes))
    else:  # the bundle carries nothing for this study: the figure is the computed one (`kinencode rank` adds it)
        out.insert(0, record("app.ranking_ready_s", out[0]["value"], "s", **out[0]["detail"],
                             note="no stored ranking for this study in the bundle (`kinencode rank --bundle B`)"))
    return out


def _one_start(bundle: Bundle, study: TrialSet, *, stored: bool) -> dict[str, Any]:
    t = time.perf_counter()
    app = App(bundle, study, robot="panda", port=_free_port(), out_dir=None, stored=stored)
    try:
        started = time.perf_counter() - t
        panel = app.open_tab(app.server, key=-1).stimuli
        shown = panel.shown.wait(WAIT_CAP_S)
        shown_s = time.perf_counter() - t
        ranked = panel.ranker.progress(1)
        complete = panel.complete.wait(WAIT_CAP_S)
        complete_s = time.perf_counter() - t
    finally:
        app.stop()
    return {"started_s": started, "shown_s": shown_s if shown else float("nan"),
            "complete_s": complete_s if complete else float("nan"), "methods_shown": ranked[0],
            "methods": ranked[1]}


def _bench_app(bundle: Bundle, study: TrialSet, *, n_changes: int, n_trials: int, playback_s: float,
               n_playing: int) -> list[dict[str, Any]]:
    server = viser.ViserServer(host="127.0.0.1", port=_free_port(), verbose=False)
    try:
        t = time.perf_counter()
        comp = Computations(bundle, study)
        comp.summaries()
        startup = time.perf_counter() - t
        tab = Tab(server, comp, robot="panda")
        # A server's first tab starts the Stimuli ranking (seconds of Python on a background thread, once per server):
        # timed while it runs, a change would measure its share of the GIL, not the tab's own work.
        ranking_s = time.perf_counter()
        ranked = ranker_for(comp).wait(1, timeout=600.0)
        ranking_s = time.perf_counter() - ranking_s

        tab.change(mode="offline")
        rng = np.random.default_rng(0)
        cs = rng.permutation(np.round(np.linspace(0.01, 0.99, 99), 2))[:n_changes]
        change_c, change_c_all = zip(*[_timed(tab, c=float(c)) for c in cs])

        corrector = comp.has_corrector
        tab.change(mode="online", corrector=corrector)
        ids = [t.id for t in study if t.id != tab.session.settings.trial_id][:n_trials]
        new_trial, new_trial_all = zip(*[_timed(tab, trial_id=i) for i in ids])

        tabs = {0: tab, **{k: Tab(server, comp, robot="panda", prefix=f"/tab{k}") for k in range(1, n_playing)}}
        for other in tabs.values():
            other.playing = True
        player = Player(tabs, threading.Lock())
        player.start()
        time.sleep(playback_s)
        player.stop()
        fps = player.frames / playback_s
        draw_ms = [1e3 * t.last_draw_s for t in tabs.values()]
    finally:
        server.stop()
    c_stats, trial_stats = _stats(list(change_c)), _stats(list(new_trial_all))
    ranking = {"ranking": "done before timing" if ranked else "not ready", "ranking_wait_s": ranking_s,
               "blas_threads": 1}
    return [
        record("app.change_c_p95", c_stats["p95_ms"], "ms", **c_stats, robot="panda", ik=True, mode="offline",
               target_ms=50.0, with_plots=_stats(list(change_c_all)), **ranking),
        record("app.new_trial_p95", trial_stats["p95_ms"], "ms", **trial_stats, robot="panda", mode="online",
               corrector=corrector, target_ms=20.0, scene_only=_stats(list(new_trial)), **ranking,
               includes="the session update (online alteration, IK of every frame, readout), the batch of controls, "
                        "readout and scene, and the plots' batch (ε̂(t) of every prefix): until the tab's last "
                        "message of the new trial is handed to viser; scene_only stops at the scene's batch"),
        record("app.playback_fps", fps, "frames/s", target_fps=1.0 / FRAME_S, tabs_playing=n_playing,
               late_frames=player.late, frames=player.frames, last_draw_ms=max(draw_ms)),
        record("app.startup", startup, "s", trials=len(study), what="trial menu: ε̂ and best c of every trial"),
    ]


def run(bundle: Bundle, study: TrialSet, repeats: int, quick: bool) -> list[Record]:
    """The ``app`` group."""
    return bench_app(bundle, study, n_changes=10 if quick else 30, n_trials=5 if quick else 12,
                     playback_s=1.0 if quick else 3.0, ranking_repeats=1 if quick else min(repeats, 3))
