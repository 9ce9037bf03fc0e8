"""App benchmarks: server-side time from a control change to the scene update, and the playback rate.

A :class:`~kinencode_app.gui.Tab` is driven directly with the server itself as its target (no browser): the
time measured is the session update, the (uncached) library calls and the batched scene and plot update, once the
Stimuli ranking that the server's first tab starts in the background has finished (the records say so).
"""

from __future__ import annotations

import socket
import threading
import time
from typing import Any

import numpy as np
import viser

from kinencode.bench.records import Record, record
from kinencode._threads import one_blas_thread
from kinencode.model.bundle import Bundle
from kinencode.trials import TrialSet
from kinencode_app.gui import Tab
from kinencode_app.server import FRAME_S, Player
from kinencode_app.session import Computations
from kinencode_app.stimuli import ranker_for

__all__ = ["bench_app", "run"]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _stats(ms: list[float]) -> dict[str, float]:
    a = np.asarray(ms)
    return {"median_ms": float(np.median(a)), "p95_ms": float(np.percentile(a, 95)), "max_ms": float(a.max()),
            "n": len(a)}


def _timed(tab: Tab, **change: Any) -> tuple[float, float]:
    """[ms] from a control change to the scene update, and to the end (plots included)."""
    t = time.perf_counter()
    tab.change(**change)
    end = time.perf_counter()
    return 1e3 * (tab.scene_drawn_at - t), 1e3 * (end - t)


def bench_app(bundle: Bundle, study: TrialSet, *, n_changes: int = 30, n_trials: int = 12,
              playback_s: float = 3.0, n_playing: int = 2) -> list[dict[str, Any]]:
    """``app.change_c_p95``, ``app.new_trial_p95`` [ms] and ``app.playback_fps`` [frames/s] (docs/design.md records)."""
    # BLAS on one thread, as the app's server runs it (kinencode._threads); restored after.
    with one_blas_thread:
        return _bench_app(bundle, study, n_changes=n_changes, n_trials=n_trials, playback_s=playback_s,
                          n_playing=n_playing)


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
    c_stats, trial_stats = _stats(list(change_c)), _stats(list(new_trial))
    ranking = {"ranking": "done before timing" if ranked else "not ready", "ranking_wait_s": ranking_s,
               "blas_threads": 1}
    return [
        record("app.change_c_p95", c_stats["p95_ms"], "ms", **c_stats, robot="panda", ik=True, mode="offline",
               target_ms=50.0, with_plots=_stats(list(change_c_all)), **ranking),
        record("app.new_trial_p95", trial_stats["p95_ms"], "ms", **trial_stats, robot="panda", mode="online",
               corrector=corrector, target_ms=20.0, with_plots=_stats(list(new_trial_all)), **ranking,
               includes="the session update (online alteration, IK of every frame, readout) and the one batch of "
                        "controls, readout and scene; with_plots adds the plots (ε̂(t) of every prefix) that follow"),
        record("app.playback_fps", fps, "frames/s", target_fps=1.0 / FRAME_S, tabs_playing=n_playing,
               late_frames=player.late, frames=player.frames, last_draw_ms=max(draw_ms)),
        record("app.startup", startup, "s", trials=len(study), what="trial menu: ε̂ and best c of every trial"),
    ]


def run(bundle: Bundle, study: TrialSet, repeats: int, quick: bool) -> list[Record]:
    """The ``app`` group."""
    return bench_app(bundle, study, n_changes=10 if quick else 30, n_trials=5 if quick else 12,
                     playback_s=1.0 if quick else 3.0)
