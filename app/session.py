"""The computations behind a tab (from :mod:`kinencode` only, cached and shared by tabs) and one tab's session.

A :class:`Session` holds one tab's :class:`~kinencode_app.settings.Settings`; :meth:`Session.view` turns them into a
:class:`View` (the alteration, the joint trajectories and the :class:`~kinencode_app.readout.Readout`) through
:class:`Computations`, which caches every result per (trial, settings) so that tabs and repeated moves of a slider
share the work.
"""

from __future__ import annotations

import dataclasses
import functools
import threading
from collections.abc import Hashable
from typing import Any

import numpy as np

from kinencode import LRUCache
from kinencode.alter.alteration import Alteration
from kinencode.alter.online import OnlineConfig, eps_so_far
from kinencode.alter.registry import METHODS, alter, available_methods
from kinencode.model.bundle import Bundle
from kinencode.model.evaluate import validation_trials
from kinencode.model.plausibility import HumanRanges
from kinencode.robots.ik import IKResult, solve_trajectory
from kinencode.robots.registry import load_robot
from kinencode.stimuli import human_ranges
from kinencode.stimuli.precomputed import SUMMARY_METHOD, natural_e_des, stored_results
from kinencode.stimuli.rank import contrast_sets, rows_of, trial_rows
from kinencode.trials import Trial, TrialSet
from kinencode_app.readout import Readout, Verdict
from kinencode_app.settings import Settings, check_settings, t0_limit

__all__ = ["Computations", "Session", "TrialSummary", "View"]

@dataclasses.dataclass(frozen=True)
class TrialSummary:
    """What the trial menu shows for a trial: ε̂ of the original, its best c and that blend's final distance."""

    trial_id: str
    participant: str
    label: int | None
    e_des: int
    eps_original: float
    best_c: float
    final_distance: float

    @property
    def option(self) -> str:
        """The menu entry (unique: it starts with the trial id)."""
        label = "?" if self.label is None else str(self.label)
        return (f"{self.trial_id} · {self.participant} · label {label} · ε̂ {self.eps_original:.2f} · "
                f"best c {self.best_c:.2f} · {1000 * self.final_distance:.0f} mm")


@dataclasses.dataclass(frozen=True)
class View:
    """What a tab draws for its settings."""

    settings: Settings
    alteration: Alteration
    ik: IKResult
    ghost: IKResult | None
    best_c: float
    readout: Readout
    verdict: Verdict | None = None
    """Whether the movement is usable (None: not judged, as on a page of a stimulus set)."""

    @property
    def n_frames(self) -> int:
        """Samples of the altered movement."""
        return len(self.alteration.velocity)

    @property
    def dt(self) -> float:
        """Sampling time [s]."""
        return self.alteration.trial.dt


class Computations:
    """The library calls behind every view, cached per (trial, settings); shared by all sessions of a server."""

    def __init__(self, bundle: Bundle, study: TrialSet, *, maxsize: int = 128, stored: bool = True) -> None:
        self.bundle = bundle
        self.study = study
        self.stored = stored
        """Use the results the bundle carries for this study (:mod:`kinencode.stimuli.precomputed`), when it does: the
        trial menu's here, the ranking's in the Stimuli panel; False computes them."""
        self.cache = LRUCache(maxsize)
        self._summaries: list[TrialSummary] | None = None
        self._summary_lock = threading.Lock()
        self._encodings: dict[int, TrialSet] = {}
        self._openings: dict[str, str] = {}
        """The method each trial opens on (:meth:`opening`)."""
        self._best_c: dict[tuple[str, int], float] = {}
        """Problem (8)'s c per (trial, e_des), kept apart from the LRU: the menu computes it for every trial, more
        alterations than the LRU holds, and a new trial's view needs it."""

    @property
    def has_corrector(self) -> bool:
        """Whether the bundle carries any trained corrector."""
        return any(self.bundle.correctors.values())

    def corrector_available(self, scheme: str, e_des: int) -> bool:
        """Whether the bundle has the corrector of ``scheme`` for ``e_des`` (none is ever borrowed from the other)."""
        return e_des in self.bundle.correctors.get(scheme, {})

    @functools.cached_property
    def ranges(self) -> HumanRanges:
        """The study's human ranges, the plausibility checks' reference (computed once per study)."""
        # Kept here: human_ranges finds its cache entry by the study's fingerprint, a hash of every sample, which
        # costs more than the rest of a new trial's readout.
        return human_ranges(self.study)

    def trial(self, trial_id: str) -> Trial:
        """A study trial by id."""
        return self.study.by_id(trial_id)

    def default_e_des(self, trial: Trial) -> int:
        """Encode into a trial that does not encode; remove from one that does."""
        return natural_e_des(trial)

    def best(self, trial_id: str, e_des: int) -> Alteration:
        """The offline alteration at the best c (problem (8)): offline_exact without a fixed c."""
        a = self.alteration(Settings.for_method(trial_id, SUMMARY_METHOD, e_des=e_des))
        self._best_c[trial_id, e_des] = float(a.c[0])
        return a

    def best_c(self, trial_id: str, e_des: int) -> float:
        """Problem (8)'s c for a trial."""
        if (trial_id, e_des) not in self._best_c:
            self.best(trial_id, e_des)
        return self._best_c[trial_id, e_des]

    def alteration(self, s: Settings) -> Alteration:
        """:func:`kinencode.alter.alteration.alter` for the settings."""
        return self.cache.get(("alter", *s.alteration_key()), lambda: alter(
            self.bundle, self.trial(s.trial_id), s.method, e_des=s.e_des,
            online=OnlineConfig(t0=int(s.t0), delta_t=int(s.delta_t)), c=s.c if s.entry.takes_c else None))

    def eps_curve(self, key: Hashable, velocity: np.ndarray) -> np.ndarray:
        """ε̂(t) of a signal so far (:func:`kinencode.alter.online.eps_so_far`), cached under ``key``."""
        return self.cache.get(("eps", key), lambda: eps_so_far(self.bundle.encoder, velocity))

    def ik(self, key: Hashable, robot: str, path: np.ndarray) -> IKResult:
        """:func:`kinencode.robots.ik.solve_trajectory` of a lab-frame path for a robot, cached under ``key``."""
        return self.cache.get(("ik", robot, key), lambda: solve_trajectory(load_robot(robot), path))

    def view(self, s: Settings) -> View:
        """Everything a tab draws for its settings."""
        a = self.alteration(s)
        ik = self.ik(s.alteration_key(), s.robot, a.position)
        ghost = self.ik(("human", s.trial_id, len(a.human_position)), s.robot, a.human_position) if s.ghost else None
        return View(s, a, ik, ghost, self.best_c(s.trial_id, s.e_des), Readout.of(a, ik, self.ranges),
                    self.verdict(s.alteration_key(), a))

    def verdict(self, key: Hashable, a: Alteration) -> Verdict:
        """The alteration's row as the ranking computes it (:func:`kinencode.stimuli.rank.rows_of`, the study's human
        ranges), cached under ``key``, with the evaluation's readings of its method where the bundle has them."""
        def compute() -> Verdict:
            row = rows_of([a], self.ranges, self._encoding(a.e_des), self._held)
            return Verdict(row[0], self.judged(a.method, a.e_des))
        return self.cache.get(("verdict", key), compute)

    @functools.cached_property
    def _fingerprint(self) -> str:
        """The study's fingerprint, a hash of every sample (computed once: it costs more than a verdict)."""
        return self.study.fingerprint()

    @functools.cached_property
    def _held(self) -> set[str] | None:
        """The trials the bundle was not trained on (None: another study, all of them)."""
        same = self._fingerprint == self.bundle.manifest["dataset"]["fingerprint"]
        return set(self.bundle.validation_ids) if same else None

    def _encoding(self, e_des: int) -> TrialSet:
        """The study's trials that encode e_des (the ranking's matches), once per e_des."""
        if e_des not in self._encodings:
            self._encodings[e_des] = contrast_sets(self.bundle, self.study, e_des)[0]
        return self._encodings[e_des]

    def judged(self, method: str, e_des: int) -> dict[str, Any] | None:
        """The evaluation's readings of a method (usable_rate, discriminability, n, split) that the bundle stores for
        this study, or None."""
        results = stored_results(self.bundle, self.study, fingerprint=self._fingerprint) if self.stored else None
        return None if results is None else results.evaluation(method, e_des)

    def app_methods(self, e_des: int) -> tuple[str, ...]:
        """The methods the app shows that the bundle can run for e_des (registry order)."""
        return tuple(m for m in available_methods(self.bundle, e_des) if METHODS[m].app_mode)

    def opening(self, trial_id: str, **others: Any) -> Settings:
        """The settings a tab opens a trial with: its most usable method by the ranking (stored where the bundle has
        it; :func:`kinencode.stimuli.rank.trial_rows`), in the trial's natural direction."""
        e_des = self.default_e_des(self.trial(trial_id))
        if trial_id not in self._openings:  # once per trial: every new tab opens on the same one
            s = Settings(trial_id, e_des=e_des)
            online = OnlineConfig(t0=s.t0, delta_t=s.delta_t)
            self._openings[trial_id] = trial_rows(self.bundle, self.study, trial_id, self.app_methods(e_des),
                                                  e_des=e_des, online=online, stored=self.stored)[0].method
        return Settings.for_method(trial_id, self._openings[trial_id], e_des=e_des, **others)

    def curves(self, view: View) -> tuple[np.ndarray, np.ndarray]:
        """ε̂(t) so far of the altered and of the human signal (H,), for the plots (drawn after the scene)."""
        s, a = view.settings, view.alteration
        return (self.eps_curve(s.alteration_key(), a.velocity),
                self.eps_curve(("human", s.trial_id, len(a.human_velocity)), a.human_velocity))

    def summaries(self) -> list[TrialSummary]:
        """One menu entry per study trial (once per server: ε̂ and problem (8) for every trial, or what the bundle
        stored for this study)."""
        with self._summary_lock:
            if self._summaries is None and self.stored:
                self._summaries = self._stored_summaries()
            if self._summaries is None:
                eps = np.asarray(self.bundle.encoder.predict(self.study.velocities(self.bundle.horizon),
                                                             self.study.lengths))
                out = []
                for t, e in zip(self.study, eps):
                    e_des = self.default_e_des(t)
                    best = self.best(t.id, e_des)
                    out.append(TrialSummary(t.id, t.participant, t.label, e_des, float(e), float(best.c[0]),
                                            best.final_distance))
                self._summaries = out
            return self._summaries

    def _stored_summaries(self) -> list[TrialSummary] | None:
        results = stored_results(self.bundle, self.study)
        if results is None:
            return None
        stored = results.summaries()
        if set(stored) != set(self.study.ids):
            return None
        out = []
        for t in self.study:
            e_des, eps, best_c, final = stored[t.id]
            out.append(TrialSummary(t.id, t.participant, t.label, e_des, eps, best_c, final))
            self._best_c[t.id, e_des] = best_c
        return out

    def first_trial(self) -> str:
        """A held-out trial that does not encode (the paper's validation case), else the study's first."""
        return self._first_trial

    @functools.cached_property
    def _first_trial(self) -> str:
        try:
            trials, _ = validation_trials(self.bundle, self.study, 1)
            return trials[0].id
        except ValueError:
            return self.study[0].id


class Session:
    """One browser tab's state: its settings and the view they give, changed under the tab's own lock."""

    def __init__(self, computations: Computations, settings: Settings) -> None:
        self.computations = computations
        self.settings = settings
        self.lock = threading.RLock()
        self._view: View | None = None

    @property
    def view(self) -> View:
        """The view of the current settings (computed on first use)."""
        with self.lock:
            if self._view is None or self._view.settings != self.settings:
                self._view = self.computations.view(self.settings)
            return self._view

    def update(self, **changes: Any) -> tuple[View, bool]:
        """Apply setting changes; returns the view and whether anything changed.

        A new trial resets e_des to its natural direction and the offline c to the best one, unless given; a T0 the
        new trial is too short for is brought within it. The view is computed before the settings are stored, so a
        setting the trial cannot take raises an InputError and leaves the session as it was.
        """
        with self.lock:
            if "trial_id" in changes and changes["trial_id"] != self.settings.trial_id:
                trial = self.computations.trial(changes["trial_id"])
                changes.setdefault("e_des", self.computations.default_e_des(trial))
                changes.setdefault("c", None)
                changes.setdefault("t0", min(self.settings.t0, t0_limit(trial)))
            new = dataclasses.replace(self.settings, **changes)
            if new == self.settings:
                return self.view, False
            check_settings(new, self.computations.trial(new.trial_id))
            view = self.computations.view(new)
            self.settings, self._view = new, view
            return view, True
