"""Per-tab settings, the computation they ask for (from :mod:`kinencode` only) and a small LRU shared by tabs.

A :class:`Session` holds one tab's :class:`Settings`; :meth:`Session.view` turns them into a :class:`View` (the
alteration, the joint trajectories, ε̂(t) and the readout) through :class:`Computations`, which caches every
result per (trial, settings) under a lock so that tabs and repeated moves of a slider share the work.
"""

from __future__ import annotations

import collections
import dataclasses
import functools
import hashlib
import json
import threading
from collections.abc import Callable, Hashable
from pathlib import Path
from typing import Any, Literal

import numpy as np

from kinencode import io

from kinencode.model import blending
from kinencode.model.bundle import Bundle
from kinencode.alter.alteration import Alteration, alter, altered_trial_set, available_methods
from kinencode.model.evaluate import validation_trials
from kinencode.io.filenames import inside, safe_name
from kinencode.robots.ik import IKResult, solve_trajectory, write_joint_csv
from kinencode.alter.online import OnlineConfig, eps_so_far
from kinencode.model.plausibility import HumanRanges, check
from kinencode.robots.registry import load_robot
from kinencode.stimuli import human_ranges
from kinencode.trials import Trial, TrialSet
from kinencode.errors import InputError

__all__ = ["MODES", "Computations", "LRUCache", "Readout", "Session", "Settings", "TrialSummary", "View", "check_settings",
           "export_files", "t0_limit"]

Mode = Literal["online", "offline", "retimed"]
MODES = ("online", "offline", "retimed")
"""online: a scheme of Sec. III-C as a stream; offline: problem (8) at a chosen or the best c (offline_exact);
retimed: offline_retimed, the blend retimed to end where the person ends (the most usable stimuli)."""
Scheme = Literal["smooth", "paper"]
SCHEMES = ("smooth", "paper")


@dataclasses.dataclass(frozen=True)
class Settings:
    """Everything one tab chose: which trial, how it is altered, what follows it."""

    trial_id: str
    e_des: int = 1
    """1 encodes the information, 0 removes it."""
    mode: Mode = "online"
    c: float | None = None
    """Offline blend weight c ∈ [0, 1]; None is the best c (problem (8))."""
    t0: int = 10
    """T0 [samples] of the online scheme."""
    delta_t: int = 10
    """ΔT [samples] of the online scheme."""
    corrector: bool = False
    """The corrector of the scheme (online mode only): eq. (16)'s DQN (paper) or the graded one (smooth)."""
    scheme: Scheme = "smooth"
    """The online scheme: "smooth" (no step at its switching instants, the default) or "paper" (Sec. III-C as
    published, kinks and all)."""
    robot: str = "panda"
    ghost: bool = False
    """Also solve the IK for the human path (a ghost arm)."""

    @property
    def method(self) -> str:
        """The :data:`kinencode.alter.alteration.METHODS` entry these settings run."""
        if self.mode == "offline":
            return "offline_exact"
        if self.mode == "retimed":
            return "offline_retimed"
        base = "online_smooth" if self.scheme == "smooth" else "online"
        return f"{base}_corrector" if self.corrector else base

    @classmethod
    def for_method(cls, trial_id: str, method: str, **others: Any) -> Settings:
        """The settings that run ``method`` (a :data:`kinencode.alter.alteration.METHODS` entry the app shows)."""
        modes = {"offline_exact": ("offline", "smooth", False), "offline_retimed": ("retimed", "smooth", False),
                 "online": ("online", "paper", False), "online_corrector": ("online", "paper", True),
                 "online_smooth": ("online", "smooth", False), "online_smooth_corrector": ("online", "smooth", True)}
        if method not in modes:
            raise InputError(f"the app shows {', '.join(modes)}; not {method!r}")
        mode, scheme, corrector = modes[method]
        return cls(trial_id, mode=mode, scheme=scheme, corrector=corrector, **others)

    def alteration_key(self) -> tuple[Hashable, ...]:
        """The settings the alteration depends on (and only those, so unrelated changes hit the cache)."""
        if self.mode == "offline":
            return (self.trial_id, self.e_des, self.method, None if self.c is None else round(float(self.c), 6))
        if self.mode == "retimed":
            return (self.trial_id, self.e_des, self.method)
        return (self.trial_id, self.e_des, self.method, int(self.t0), int(self.delta_t))


class LRUCache:
    """A small least-recently-used map shared by sessions; computes a missing value outside the lock."""

    def __init__(self, maxsize: int = 128) -> None:
        self.maxsize = maxsize
        self._data: collections.OrderedDict[Hashable, Any] = collections.OrderedDict()
        self._lock = threading.Lock()
        self.hits = 0
        self.misses = 0

    def get(self, key: Hashable, compute: Callable[[], Any]) -> Any:
        """The cached value of ``key``, computing and storing it on a miss."""
        with self._lock:
            if key in self._data:
                self._data.move_to_end(key)
                self.hits += 1
                return self._data[key]
            self.misses += 1
        value = compute()
        with self._lock:
            self._data[key] = value
            self._data.move_to_end(key)
            while len(self._data) > self.maxsize:
                self._data.popitem(last=False)
        return value

    def __len__(self) -> int:
        return len(self._data)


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
class Readout:
    """The figures the Readout folder shows, all read off library results."""

    eps: float
    eps_original: float
    e_des: int
    success: bool
    final_distance_mm: float
    distance_to_human: float
    ik_residual_max_mm: float
    unreachable_frames: int
    n_frames: int
    mean_c: float
    failed_checks: tuple[str, ...] | None
    """The plausibility checks (against the study's human ranges) the altered movement fails; empty: plausible;
    None: not judged (no ranges given)."""

    @classmethod
    def of(cls, a: Alteration, ik: IKResult, ranges: HumanRanges | None) -> Readout:
        """The readout of an alteration and its joint trajectory, judged against the study's human ranges (None:
        plausibility not judged)."""
        return cls(eps=a.eps, eps_original=a.eps_original, e_des=a.e_des, success=a.success,
                   final_distance_mm=1000 * a.final_distance, distance_to_human=a.distance_to_human,
                   ik_residual_max_mm=1000 * float(np.max(ik.residual)), unreachable_frames=int(np.sum(~ik.reachable)),
                   n_frames=len(ik.residual), mean_c=a.mean_c,
                   failed_checks=None if ranges is None else tuple(c.name for c in check(a, ranges) if not c.passed))

    @property
    def plausible(self) -> bool | None:
        """Every plausibility check passes (None: not judged)."""
        return None if self.failed_checks is None else not self.failed_checks

    def markdown(self) -> str:
        """The readout as the page shows it (the browser tests parse these lines)."""
        return "\n".join([
            f"- ε̂ altered: **{self.eps:.3f}**",
            f"- ε̂ original: {self.eps_original:.3f}",
            f"- success (e_des = {self.e_des}): **{'yes' if self.success else 'no'}**",
            f"- final distance: {self.final_distance_mm:.1f} mm",
            "- plausible: not judged" if self.plausible is None else f"- plausible: **{'yes' if self.plausible else 'no'}**"
            + ("" if self.plausible else f" (fails {', '.join(self.failed_checks)})"),
            f"- dist(v_h, v_a): {self.distance_to_human:.4f}",
            f"- mean c: {self.mean_c:.3f}",
            f"- IK residual (max): {self.ik_residual_max_mm:.2f} mm",
            f"- unreachable frames: {self.unreachable_frames} / {self.n_frames}",
        ])

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready figures."""
        d = {k: (bool(v) if isinstance(v, (bool, np.bool_)) else v) for k, v in dataclasses.asdict(self).items()}
        return d | {"failed_checks": None if self.failed_checks is None else list(self.failed_checks),
                    "plausible": self.plausible}


@dataclasses.dataclass(frozen=True)
class View:
    """What a tab draws for its settings."""

    settings: Settings
    alteration: Alteration
    ik: IKResult
    ghost: IKResult | None
    best_c: float
    readout: Readout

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

    def __init__(self, bundle: Bundle, study: TrialSet, *, maxsize: int = 128) -> None:
        self.bundle = bundle
        self.study = study
        self.cache = LRUCache(maxsize)
        self._summaries: list[TrialSummary] | None = None
        self._summary_lock = threading.Lock()
        self._best_c: dict[tuple[str, int], float] = {}
        """Problem (8)'s c per (trial, e_des), kept apart from the LRU: the menu computes it for every trial, more
        alterations than the LRU holds, and a new trial's view needs it."""

    @property
    def has_corrector(self) -> bool:
        """Whether the bundle carries the Sec. IV policy."""
        return self.bundle.corrector is not None

    def corrector_available(self, scheme: str, e_des: int) -> bool:
        """Whether the bundle has the corrector of ``scheme`` for ``e_des`` (none is ever borrowed from the other)."""
        method = "online_smooth_corrector" if scheme == "smooth" else "online_corrector"
        return method in available_methods(self.bundle, e_des)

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
        return 0 if trial.label == 1 else 1

    def best(self, trial_id: str, e_des: int) -> Alteration:
        """The offline alteration at the best c (problem (8))."""
        a = self.cache.get(("best", trial_id, e_des),
                           lambda: alter(self.bundle, self.trial(trial_id), "offline_exact", e_des=e_des))
        self._best_c[trial_id, e_des] = float(a.c[0])
        return a

    def best_c(self, trial_id: str, e_des: int) -> float:
        """Problem (8)'s c for a trial."""
        if (trial_id, e_des) not in self._best_c:
            self.best(trial_id, e_des)
        return self._best_c[trial_id, e_des]

    def alteration(self, s: Settings) -> Alteration:
        """:func:`kinencode.alter.alteration.alter` for the settings."""
        if s.mode == "offline" and s.c is None:
            return self.best(s.trial_id, s.e_des)
        return self.cache.get(("alter", *s.alteration_key()), lambda: alter(
            self.bundle, self.trial(s.trial_id), s.method, e_des=s.e_des,
            online=OnlineConfig(t0=int(s.t0), delta_t=int(s.delta_t)), c=s.c if s.mode == "offline" else None))

    def eps_curve(self, key: Hashable, velocity: np.ndarray) -> np.ndarray:
        """ε̂(t) of a signal so far (:func:`kinencode.alter.online.eps_so_far`), cached under ``key``."""
        return self.cache.get(("eps", key), lambda: eps_so_far(self.bundle.encoder, velocity))

    def ik(self, key: Hashable, robot: str, path: np.ndarray) -> IKResult:
        """:func:`kinencode.robots.ik.solve_trajectory` of a lab-frame path for a robot, cached under ``key``."""
        return self.cache.get(("ik", robot, key), lambda: solve_trajectory(load_robot(robot), path))

    def view(self, s: Settings) -> View:
        """Everything a tab draws for its settings."""
        a = self.alteration(s)
        key = s.alteration_key() if not (s.mode == "offline" and s.c is None) else ("best", s.trial_id, s.e_des)
        ik = self.ik(key, s.robot, a.position)
        ghost = self.ik(("human", s.trial_id, len(a.human_position)), s.robot, a.human_position) if s.ghost else None
        return View(s, a, ik, ghost, self.best_c(s.trial_id, s.e_des), Readout.of(a, ik, self.ranges))

    def curves(self, view: View) -> tuple[np.ndarray, np.ndarray]:
        """ε̂(t) so far of the altered and of the human signal (H,), for the plots (drawn after the scene)."""
        s, a = view.settings, view.alteration
        key = s.alteration_key() if not (s.mode == "offline" and s.c is None) else ("best", s.trial_id, s.e_des)
        return (self.eps_curve(key, a.velocity),
                self.eps_curve(("human", s.trial_id, len(a.human_velocity)), a.human_velocity))

    def summaries(self) -> list[TrialSummary]:
        """One menu entry per study trial (computed once per server: ε̂ and problem (8) for every trial)."""
        with self._summary_lock:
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

    def first_trial(self) -> str:
        """A held-out trial that does not encode (the paper's validation case), else the study's first."""
        try:
            trials, _ = validation_trials(self.bundle, self.study, 1)
            return trials[0].id
        except ValueError:
            return self.study[0].id


def t0_limit(trial: Trial) -> int:
    """The largest T0 [samples] the online scheme takes for a trial: the stream must reach T0 (its length)."""
    return max(1, trial.n_samples)


def check_settings(s: Settings, trial: Trial) -> None:
    """Refuse, with a message naming the setting and the trial, settings the trial cannot take."""
    if s.e_des not in (0, 1):
        raise InputError(f"e_des must be 0 or 1, got {s.e_des}")
    if s.mode not in MODES:
        raise InputError(f"mode must be one of {MODES}, got {s.mode!r}")
    if s.scheme not in SCHEMES:
        raise InputError(f"scheme must be one of {SCHEMES}, got {s.scheme!r}")
    if s.c is not None and not 0.0 <= s.c <= 1.0:
        raise InputError(f"c must be in [0, 1], got {s.c}")
    if s.t0 < 1 or s.delta_t < 1:
        raise InputError(f"T0 and ΔT must be at least 1 sample, got T0 = {s.t0}, ΔT = {s.delta_t}")
    if s.mode == "online" and s.t0 > t0_limit(trial):
        raise InputError(f"T0 = {s.t0} samples is past the end of trial {trial.id} ({trial.n_samples} samples); "
                         f"choose T0 ≤ {t0_limit(trial)}")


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

    def export(self, out_dir: Path) -> list[Path]:
        """Write the current alteration's files into ``out_dir`` (see :func:`export_files`)."""
        with self.lock:
            view = self.view
        return export_files(view, self.computations.bundle, self.computations.study, out_dir)


def export_files(view: View, bundle: Bundle, study: TrialSet, out_dir: Path) -> list[Path]:
    """The view's tidy CSV (with c(t), ε̂(t)), C3D, joint CSV and JSON sidecar, written into ``out_dir`` only.

    File names are built here from the sanitised trial id, the method and a hash of the settings; nothing in
    them comes from the browser.
    """
    s, a = view.settings, view.alteration
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    settings = dataclasses.asdict(s) | {"method": s.method, "c_used": float(a.c[-1]) if s.mode != "online" else None}
    digest = hashlib.sha256(json.dumps(settings, sort_keys=True).encode()).hexdigest()[:8]
    stem = f"{safe_name(s.trial_id)}_{s.method}_{digest}"
    trials, extras = altered_trial_set([a], bundle.encoder)
    csv_path = io.write(trials, inside(out_dir, f"{stem}.csv"), extras=extras)
    c3d_path = io.write(trials, inside(out_dir, f"{stem}.c3d"), extras=extras)
    joints = write_joint_csv(view.ik, a.trial.dt, inside(out_dir, f"{stem}_{safe_name(s.robot)}_joints.csv"))
    sidecar = {
        "settings": settings,
        "trial": s.trial_id,
        "reference_trial": a.reference_id,
        "bundle_fingerprint": bundle.fingerprint,
        "study_fingerprint": study.fingerprint(),
        "readout": view.readout.as_dict(),
        "best_c": view.best_c,
        "c_grid_size": len(blending.C_GRID),
        "files": [p.name for p in (csv_path, c3d_path, joints)],
    }
    json_path = inside(out_dir, f"{stem}.json")
    json_path.write_text(json.dumps(sidecar, indent=2, sort_keys=True) + "\n")
    return [csv_path, c3d_path, joints, json_path]
