"""The Stimuli folder of a tab: the study's ranking as a sortable table, trials marked for the study, and an
"Export study" button writing the same folder as ``kinencode stimuli`` into the app's output folder, offered as
a zip download.

The ranking (:func:`kinencode.stimuli.rank_trials`, cached per bundle, study and method) takes seconds the first
time, unless the bundle carries it for the study (:mod:`kinencode.stimuli.precomputed`: then it is read at once): a
:class:`Ranker` shared by the tabs of one :class:`~kinencode_app.session.Computations` computes it on a
background thread one method at a time, the streams (the cheaper) first, and tells every panel after each method,
so that a panel shows the methods ranked so far until every one is. Nothing the browser sends is used as a path: the
study folder and the zip are named on the server (``study_<timestamp>_<hash>``) inside the output folder.
"""

from __future__ import annotations

import hashlib
import shutil
import threading
import time
import weakref
from collections.abc import Callable
from pathlib import Path
from typing import Any

import viser

from kinencode.alter.registry import METHODS
from kinencode.errors import InputError
from kinencode.io.filenames import inside
from kinencode.stimuli import Row, export_stimuli, rank_trials
from kinencode.stimuli.experiment import ExperimentConfig, jspsych_dir
from kinencode.stimuli.rank import default_methods
from kinencode_app.session import Computations

__all__ = ["ROWS_SHOWN", "SORTS", "Ranker", "StimuliPanel", "ranker_for", "study_name"]

SORTS = {
    "closeness": "closeness",
    "score": "score",
    "c": "c",
    "final distance": "final_distance",
    "distance to human": "distance",
    "ε̂ after": "eps_after",
    "ε̂ before": "eps_before",
    "jerk": "normalised_jerk",
    "trial": "trial",
}
"""Sort dropdown label → :func:`rank_trials` ``sort_by``."""
ROWS_SHOWN = 15
VIDEOS = ("point-light", "none")
E_DES = {"encode (1)": 1, "remove (0)": 0}


class Ranker:
    """Computes the ranking of one bundle and study per e_des once, off the GUI thread, and notifies listeners."""

    def __init__(self, computations: Computations) -> None:
        self.computations = computations
        self._lock = threading.Lock()
        self._done = threading.Condition(self._lock)
        self._ready: set[int] = set()
        self._ranked: dict[int, tuple[str, ...]] = {}
        """The methods ranked so far per e_des, in the order they are computed."""
        self._errors: dict[int, str] = {}
        self._running: set[int] = set()
        self._listeners: list[weakref.WeakMethod] = []

    def start(self, e_des: int = 1) -> None:
        """Start computing the ranking for e_des on a daemon thread (no-op when done or running)."""
        with self._lock:
            if e_des in self._ready or e_des in self._running:
                return
            self._running.add(e_des)
        threading.Thread(target=self._run, args=(e_des,), name=f"kinencode-ranking-{e_des}", daemon=True).start()

    def order(self, e_des: int) -> tuple[str, ...]:
        """The methods in the order they are ranked, the cheaper first: the smooth scheme's streams (one compiled
        step per sample, its corrector's first), then the paper's, then the offline methods (problem (8) per trial,
        over 40 references for the retimed one); the registry's order within each."""
        methods = default_methods(self.computations.bundle, e_des)
        return tuple(sorted(methods, key=lambda m: (METHODS[m].timing != "online", METHODS[m].scheme != "smooth",
                                                    METHODS[m].corrector is None)))

    def _run(self, e_des: int) -> None:
        comp = self.computations
        methods = self.order(e_des)
        try:
            for k in range(1, len(methods) + 1):
                # computes (or reads the stored rows of) method k only
                rank_trials(comp.bundle, comp.study, e_des=e_des, methods=methods[:k], stored=comp.stored)
                with self._lock:
                    self._ranked[e_des] = methods[:k]
                    if k == len(methods):
                        self._ready.add(e_des)
                        self._running.discard(e_des)
                        self._done.notify_all()
                self._tell()
        except Exception as exc:  # noqa: BLE001  (shown in the panel)
            with self._lock:
                self._errors[e_des] = f"{type(exc).__name__}: {exc}"
                self._running.discard(e_des)
                self._done.notify_all()
            self._tell()

    def _tell(self) -> None:
        with self._lock:
            listeners = [m() for m in self._listeners]
        for fn in listeners:
            if fn is not None:
                try:
                    fn()
                except Exception:  # noqa: BLE001  (a closed tab)
                    pass

    def progress(self, e_des: int) -> tuple[int, int]:
        """(methods ranked so far, methods to rank) for e_des."""
        with self._lock:
            done = len(self._ranked.get(e_des, ()))
        return done, len(self.order(e_des))

    def listen(self, fn: Callable[[], None]) -> None:
        """Call the bound method ``fn`` after each method is ranked (held weakly: a closed tab is dropped)."""
        with self._lock:
            self._listeners.append(weakref.WeakMethod(fn))

    def wait(self, e_des: int, timeout: float | None = None) -> bool:
        """Block until the ranking for e_des is no longer being computed (or ``timeout`` [s]); whether it is ready."""
        with self._lock:
            self._done.wait_for(lambda: e_des not in self._running, timeout)
            return e_des in self._ready

    def error(self, e_des: int) -> str | None:
        with self._lock:
            return self._errors.get(e_des)

    def rows(self, e_des: int, sort_by: str, *, plausible_only: bool = False) -> list[Row] | None:
        """The sorted rows of the methods ranked so far, or None before the first one is (and then it is started)."""
        with self._lock:
            ranked = self._ranked.get(e_des, ())
            ready = e_des in self._ready
        if not ready:
            self.start(e_des)
        if not ranked:
            return None
        comp = self.computations
        return rank_trials(comp.bundle, comp.study, e_des=e_des, methods=ranked, sort_by=sort_by,
                           plausible_only=plausible_only, stored=comp.stored)


_RANKERS: weakref.WeakKeyDictionary[Computations, Ranker] = weakref.WeakKeyDictionary()
_RANKERS_LOCK = threading.Lock()


def ranker_for(computations: Computations) -> Ranker:
    """The one :class:`Ranker` of these computations (shared by every tab)."""
    with _RANKERS_LOCK:
        r = _RANKERS.get(computations)
        if r is None:
            r = _RANKERS[computations] = Ranker(computations)
        return r


def study_name(trial_ids: tuple[str, ...]) -> str:
    """A fresh server-side folder name: ``study_<UTC timestamp>_<8 hex of the trials and the clock>``."""
    digest = hashlib.sha256(("\n".join(trial_ids) + f"\n{time.time_ns()}").encode()).hexdigest()[:8]
    return f"study_{time.strftime('%Y%m%d-%H%M%S', time.gmtime())}_{digest}"


def _fmt(v: Any, spec: str) -> str:
    return "–" if v is None else format(v, spec)


class StimuliPanel:
    """The Stimuli folder's controls, built into ``gui`` for a tab (``current_trial`` gives the tab's trial)."""

    def __init__(self, target: Any, computations: Computations, current_trial: Callable[[], str], *,
                 out_dir: Path | None) -> None:
        self.target = target
        self.computations = computations
        self.current_trial = current_trial
        self.out_dir = out_dir
        self.ranker = ranker_for(computations)
        self.marked: list[str] = []
        self.rows: list[Row] | None = None
        self.last_export: Path | None = None
        self.last_zip: Path | None = None
        self.shown = threading.Event()
        """Set once the table has shown a ranking (the first method's rows or more, either direction)."""
        self.complete = threading.Event()
        """Set once the table has shown the ranking by every method."""
        self._lock = threading.RLock()
        gui = target.gui
        with gui.add_folder("Stimuli", expand_by_default=False):
            self.e_des = gui.add_dropdown("Direction", tuple(E_DES), initial_value="encode (1)",
                                          hint="Rank the trials that do not encode it, altered to encode it (1) "
                                               "or those that do, altered to remove it (0)")
            self.sort = gui.add_dropdown("Sort by", tuple(SORTS), initial_value="closeness")
            self.plausible = gui.add_checkbox("Plausible only", False)
            self.table = gui.add_markdown("*Computing the ranking…*")
            self.mark_btn = gui.add_button("Mark this trial", icon=viser.Icon.STAR,
                                           hint="Add the tab's current trial to the study")
            self.unmark_btn = gui.add_button("Unmark this trial", hint="Remove the tab's current trial")
            self.clear_btn = gui.add_button("Clear marks")
            self.marked_md = gui.add_markdown("")
            self.video = gui.add_dropdown("Video", VIDEOS, initial_value="point-light")
            self.export_btn = gui.add_button("Export study", icon=viser.Icon.DOWNLOAD, disabled=out_dir is None,
                                             hint="The marked trials (else the 5 best) as a stimulus folder (zip)")
            self.export_note = gui.add_markdown("" if out_dir is not None else "Export is off (no output folder).")
        self.e_des.on_update(lambda e: self.render())
        self.sort.on_update(lambda e: self.render())
        self.plausible.on_update(lambda e: self.render())
        self.mark_btn.on_click(lambda e: self.mark())
        self.unmark_btn.on_click(lambda e: self.unmark())
        self.clear_btn.on_click(lambda e: self.clear())
        self.export_btn.on_click(lambda e: self.export())
        self.ranker.listen(self.render)
        self._show_marked()
        self.render()

    # -- the table -------------------------------------------------------------------------------------------
    @property
    def e_des_value(self) -> int:
        return E_DES[self.e_des.value]

    @property
    def sort_by(self) -> str:
        return SORTS[self.sort.value]

    def render(self) -> list[Row] | None:
        """Redraw the table for the chosen direction, sort and filter; returns the rows (None: still computing)."""
        with self._lock:
            e_des = self.e_des_value
            err = self.ranker.error(e_des)
            if err is not None:
                self.rows = None
                self.table.content = f"Ranking failed: `{err}`"
                return None
            done, total = self.ranker.progress(e_des)
            rows = self.ranker.rows(e_des, self.sort_by, plausible_only=bool(self.plausible.value))
            self.rows = rows
            if rows is None:
                self.table.content = "*Computing the ranking… (a few seconds)*"
                return None
            more = "" if done == total else f"*{done} of {total} methods ranked so far; the others follow.*\n\n"
            self.table.content = more + self._markdown(rows)
            self.shown.set()
            if done == total:
                self.complete.set()
            return rows

    def _markdown(self, rows: list[Row]) -> str:
        if not rows:
            return "*No row matches the filter.*"
        lines = [f"{len(rows)} rows, top {min(len(rows), ROWS_SHOWN)} by {self.sort.value}:", "",
                 "| trial | method | ε̂ before→after | c | final mm | plausible |",
                 "|---|---|---|---|---|---|"]
        for r in rows[:ROWS_SHOWN]:
            d = r.as_dict()
            star = " ★" if r.trial in self.marked else ""
            fd = d["final_distance"]
            lines.append(f"| `{r.trial}`{star} | {r.method} | {_fmt(d['eps_before'], '.2f')}→"
                         f"{_fmt(d['eps_after'], '.2f')} | {_fmt(d['c'], '.2f')} | "
                         f"{'–' if fd is None else format(1000 * fd, '.1f')} | {'yes' if r.plausible else 'no'} |")
        return "\n".join(lines)

    # -- marks -----------------------------------------------------------------------------------------------
    def _show_marked(self) -> None:
        self.marked_md.content = ("Marked: " + ", ".join(f"`{t}`" for t in self.marked) if self.marked
                                  else "Marked: none (Export study takes the 5 best).")

    def mark(self, trial_id: str | None = None) -> list[str]:
        """Mark the tab's current trial (or ``trial_id``, a study trial) for the study."""
        with self._lock:
            trial_id = self.current_trial() if trial_id is None else trial_id
            self.computations.trial(trial_id)  # a study trial only
            if trial_id not in self.marked:
                self.marked.append(trial_id)
            self._show_marked()
            if self.rows is not None:
                self.table.content = self._markdown(self.rows)
            return list(self.marked)

    def unmark(self, trial_id: str | None = None) -> list[str]:
        """Unmark the tab's current trial (or ``trial_id``)."""
        with self._lock:
            trial_id = self.current_trial() if trial_id is None else trial_id
            if trial_id in self.marked:
                self.marked.remove(trial_id)
            self._show_marked()
            if self.rows is not None:
                self.table.content = self._markdown(self.rows)
            return list(self.marked)

    def clear(self) -> None:
        with self._lock:
            self.marked.clear()
            self._show_marked()
            if self.rows is not None:
                self.table.content = self._markdown(self.rows)

    # -- export ----------------------------------------------------------------------------------------------
    def export(self) -> Path | None:
        """Write the study folder into a fresh sub-folder of the output folder, zip it there and offer the zip."""
        if self.out_dir is None:
            return None
        with self._lock:
            trial_ids = tuple(self.marked)
            e_des, video = self.e_des_value, self.video.value
        if video not in VIDEOS:
            raise InputError(f"unknown video {video!r}")
        out_dir = Path(self.out_dir).resolve()
        out_dir.mkdir(parents=True, exist_ok=True)
        name = study_name(trial_ids)
        folder = inside(out_dir, name)
        self.export_btn.disabled = True
        self.export_note.content = "*Exporting the study…*"
        try:
            comp = self.computations
            # The browser experiment needs jsPsych (npm ci); a server without it still exports the stimuli.
            try:
                jspsych_dir()
                experiment, missing = (ExperimentConfig() if video != "none" else None), ""
            except InputError:
                experiment, missing = None, " (no browser experiment: jsPsych is not installed on the server)"
            path = export_stimuli(comp.bundle, comp.study, folder, trial_ids=trial_ids, n=5, e_des=e_des,
                                  video=video, experiment=experiment, progress=False)
            zip_path = inside(out_dir, f"{name}.zip")
            made = Path(shutil.make_archive(str(zip_path.with_suffix("")), "zip", root_dir=out_dir, base_dir=name))
            if made.resolve() != zip_path:
                raise RuntimeError(f"the archive went to {made}, not {zip_path}")
            self.target.send_file_download(zip_path.name, zip_path.read_bytes(), save_immediately=True)
        except Exception as exc:  # noqa: BLE001  (shown in the panel)
            self.export_note.content = f"Export failed: `{type(exc).__name__}: {exc}`"
            raise
        finally:
            self.export_btn.disabled = False
        self.last_export, self.last_zip = path, zip_path
        self.export_note.content = (f"Downloaded `{zip_path.name}` (also kept in the server's output folder)"
                                    f"{missing}.")
        return path
