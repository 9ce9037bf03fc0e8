"""Stimuli for perception studies: rank the trials worth showing, check them, export a whole stimulus set at once.

:func:`rank_trials` alters every trial of the study that does not encode (in the bundle's contrast) by each method
and gives one :class:`Row` per trial and method: ε̂ before and after, c, dist(v_h, v_a), the final distance, the
movement's duration and peak speed, the plausibility verdict of :mod:`kinencode.plausibility` against the study's
own human ranges, and the matched pair: the participant's own encoding trial nearest to the altered movement (by
dist on the velocities), so an experiment can show a real fearful reach beside an altered one. The alterations and
figures are computed once per (bundle, study, methods, e_des, online settings) and cached; sorting and filtering
are then free, which is what the app's panel needs.

:func:`export_stimuli` writes, for each chosen trial, the original movement (method ``original``, the control) and
each altered version into one folder, built in a temporary folder and renamed into place when complete::

    csv/<stimulus>.csv           tidy CSV at the data's own rate: x, y, z [m], vx, vy, vz [m/s], c(t), ε̂(t)
    c3d/<stimulus>.c3d           the wrist as one C3D point [mm], c(t) and ε̂(t) as analog channels
    joints/<stimulus>_<robot>.csv  the IK joint trajectory [rad] at the data's rate
    video/<stimulus>.mp4         the rendered stimulus (H.264, yuv420p, constant fps, no audio)
    conditions.csv               one row per stimulus, in presentation order, for PsychoPy / jsPsych
    manifest.json                every setting, seed, the bundle's fingerprint, figures, checks, SHA-256 of each file

``<stimulus>`` is ``<trial>_<method>``. Paths in ``conditions.csv`` are relative to the folder, with ``/``.

The automatic choice (no trials named) is :data:`SELECTION_RULE`: stimuli that encode, are plausible and still
end on the object (final distance ≤ δ_pos) come first, held-out trials before trained ones, then the closest to the
person's own movement, at most ⌈n / participants⌉ per participant; the manifest's ``selection`` records the rule,
how the methods were chosen and each chosen trial's figures (c, dist, final distance, held out).

Counterbalancing (the order of ``conditions.csv``): a Latin square over k = 1 + len(methods) versions (original
first, then the methods in the order given). There are k blocks; in block b, the i-th chosen trial is shown in
version ``(i + b) mod k``. So every block holds each trial exactly once (no trial repeats within a block), every
trial appears in every version exactly once over the k blocks, and each version is spread evenly over the blocks.
Within a block the order is a shuffle seeded by ``seed`` (``numpy.random.default_rng(seed)``, one permutation per
block in block order). To rotate blocks across observers, present them starting at a different ``block``.
"""

from __future__ import annotations

import collections
import csv
import dataclasses
import datetime
import json
import time
import weakref
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from tqdm.auto import tqdm

import kinencode
from kinencode import export, signals
from kinencode.bundle import Bundle
from kinencode.alteration import DELTA_POS, METHODS, Alteration, alter
from kinencode.encoder import SUCCESS_THRESHOLD
from kinencode.io.atomic import atomic_dir
from kinencode.online import OnlineConfig
from kinencode.plausibility import Check, HumanRanges, check, figures
from kinencode.render import VIEWS, camera_for, frame_count, render_video
from kinencode.trials import CONTRASTS, Trial, TrialSet
from kinencode.errors import InputError

__all__ = ["CLOSENESS", "Row", "SELECTION_RULE", "STIMULUS_KIND", "bench_render", "export_stimuli", "human_ranges",
           "rank_trials", "usable"]

STIMULUS_KIND = "kinencode-stimuli"
"""The ``kind`` of a stimulus folder's manifest (an existing folder is replaced only when it is one)."""

VIDEO_KINDS = ("point-light", "robot", "none")


@dataclasses.dataclass(frozen=True)
class Row:
    """One trial altered by one method, with the figures a psychologist chooses stimuli by.

    Attributes:
        trial: The original trial's id.
        participant: Its participant.
        method: The alteration method (or ``original`` for the unaltered control).
        e_des: 1 adds the information, 0 removes it.
        held_out: The trial was not used to train the bundle (always true for another study).
        eps_before: ε̂ of the original movement.
        eps_after: ε̂ of the altered movement (as :func:`kinencode.alteration.alter` scores it).
        score: How strongly ε̂ says e_des after the alteration (ε̂, or 1 − ε̂ for e_des = 0).
        success: score > 0.5.
        c: The blend weight: the best c of the offline methods, the mean c from T0 on for the online ones.
        distance: dist(v_h, v_a) [m/s, L2 over the signal].
        final_distance: ‖p_h − p_a‖ at the end [m].
        duration: Duration of the altered movement [s].
        peak_speed: Its peak speed [m/s].
        peak_time: Time of the peak speed from the start [s].
        peak_time_fraction: The same over the duration.
        normalised_jerk: Dimensionless jerk (:mod:`kinencode.plausibility`).
        plausible: Every plausibility check passed.
        failed: Names of the checks that failed.
        reference: Id of the encoding trial v_r the alteration blends towards.
        matched: The participant's own encoding trial nearest to the altered movement ("" if they have none).
        matched_distance: dist(v_a, v_matched) [m/s] (NaN without a match).
        checks: Every check with its figure and range.
    """

    trial: str
    participant: str
    method: str
    e_des: int
    held_out: bool
    eps_before: float
    eps_after: float
    score: float
    success: bool
    c: float
    distance: float
    final_distance: float
    duration: float
    peak_speed: float
    peak_time: float
    peak_time_fraction: float
    normalised_jerk: float
    plausible: bool
    failed: tuple[str, ...]
    reference: str
    matched: str
    matched_distance: float
    checks: tuple[Check, ...] = dataclasses.field(default=(), repr=False)

    def as_dict(self) -> dict[str, Any]:
        """The row's figures as plain JSON-ready values (checks left out, failed joined by ``;``)."""
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name != "checks"}
        d["failed"] = ";".join(self.failed)
        return {k: (None if isinstance(v, float) and not np.isfinite(v) else v) for k, v in d.items()}


_DESCENDING = {"score", "eps_after", "eps_before", "c", "success", "plausible", "held_out"}
"""Sort keys whose better end is the high one; every other key sorts ascending by default."""

CLOSENESS = "closeness"
"""The sort key of a psychologist's stimuli: rows that :func:`usable` first, then the smallest dist(v_h, v_a)
(the altered movement closest to the person's own), then the largest c."""

SELECTION_RULE = (
    "usable = success (score > 0.5) and plausible (every check passed) and final_distance <= delta_pos; "
    "trials ranked: usable by every method first, then held out from training first, then by mean "
    "dist(v_h, v_a) over the methods (low first), then mean c (high first), then trial id; the n trials taken in "
    "that order with at most ceil(n / participants) per participant (participants: those with a ranked trial), "
    "the rest filled in the same order without the cap only if too few remain")
"""The automatic choice of :func:`export_stimuli`, as recorded in its manifest."""


def usable(row: Row, delta_pos: float = DELTA_POS) -> bool:
    """The row encodes (score > 0.5), is plausible and ends within δ_pos of the person's own final position."""
    return bool(row.success and row.plausible and row.final_distance <= delta_pos)


def _closeness(row: Row) -> tuple:
    return (not usable(row), row.distance, -row.c)


@dataclasses.dataclass
class _Ranking:
    rows: list[Row]
    alterations: dict[tuple[str, str], Alteration]
    ranges: HumanRanges


_CACHE: dict[int, tuple[weakref.ref, collections.OrderedDict]] = {}
_RANGES: collections.OrderedDict[str, HumanRanges] = collections.OrderedDict()
_CACHE_SIZE = 8


def human_ranges(study: TrialSet) -> HumanRanges:
    """The plausibility ranges of a study's real trials (all of them, any label), cached per study fingerprint."""
    fp = study.fingerprint()
    if fp not in _RANGES:
        _RANGES[fp] = HumanRanges.from_trials(study)
        while len(_RANGES) > _CACHE_SIZE:
            _RANGES.popitem(last=False)
    return _RANGES[fp]


def _contrast_sets(bundle: Bundle, study: TrialSet, e_des: int) -> tuple[TrialSet, TrialSet]:
    """(D_e, D_¬e) of the study in the bundle's contrast."""
    data = study.with_contrast(bundle.contrast) if bundle.contrast in CONTRASTS else study.labelled()
    return data.partition(e_des)


def _default_methods(bundle: Bundle) -> tuple[str, ...]:
    return tuple(m for m in METHODS if m != "online_corrector" or bundle.corrector is not None)


def _rows(alts: list[Alteration], ranges: HumanRanges, encoding: TrialSet, held: set[str] | None) -> list[Row]:
    """Rows of a list of alterations: figures vectorised over the set, matched pairs by one distance matrix."""
    if not alts:
        return []
    dt = alts[0].trial.dt
    lens = np.array([max(int(signals.signal_length(a.velocity)), 1) for a in alts])
    h = max(int(lens.max()), encoding.horizon() if len(encoding) else 0)
    va = signals.pad_stack([a.velocity for a in alts], h)
    f = figures(va, lens, dt=dt)
    if len(encoding):
        ve = encoding.velocities(h).reshape(len(encoding), -1)
        flat = va.reshape(len(alts), -1)
        d2 = (flat**2).sum(1)[:, None] + (ve**2).sum(1)[None] - 2 * flat @ ve.T
        same = np.array([a.trial.participant for a in alts], object)[:, None] == encoding.participants[None]
        d = np.where(same, np.sqrt(np.maximum(d2, 0.0)), np.inf)
        j = np.argmin(d, axis=1)
        has = np.isfinite(d[np.arange(len(alts)), j])
    rows = []
    for k, a in enumerate(alts):
        checks = tuple(check(a, ranges))
        m_id = encoding.ids[j[k]] if len(encoding) and has[k] else ""
        m_d = float(d[k, j[k]]) if m_id else float("nan")
        peak = float(f["peak_time"][k])
        rows.append(Row(
            trial=a.trial.id, participant=a.trial.participant, method=a.method, e_des=a.e_des,
            held_out=held is None or a.trial.id in held, eps_before=a.eps_original, eps_after=a.eps,
            score=a.score, success=a.success, c=a.mean_c, distance=a.distance_to_human,
            final_distance=a.final_distance, duration=float(f["duration"][k]), peak_speed=float(f["peak_speed"][k]),
            peak_time=peak * float(max(lens[k] - 1, 1)) * dt, peak_time_fraction=peak,
            normalised_jerk=float(f["normalised_jerk"][k]), plausible=all(c.passed for c in checks),
            failed=tuple(c.name for c in checks if not c.passed), reference=str(a.reference_id), matched=str(m_id),
            matched_distance=m_d, checks=checks))
    return rows


def _ranking(bundle: Bundle, study: TrialSet, methods: tuple[str, ...], e_des: int, online: OnlineConfig,
             progress: bool = False) -> _Ranking:
    """The cached alterations and rows of every not-encoding trial of the study by each method."""
    ref, per_bundle = _CACHE.get(id(bundle), (None, None))
    if ref is None or ref() is not bundle:
        per_bundle = collections.OrderedDict()
        _CACHE[id(bundle)] = (weakref.ref(bundle, lambda _, k=id(bundle): _CACHE.pop(k, None)), per_bundle)
    fp = study.fingerprint()
    key = (fp, methods, e_des, online)
    if key in per_bundle:
        per_bundle.move_to_end(key)
        return per_bundle[key]
    encoding, not_encoding = _contrast_sets(bundle, study, e_des)
    same = fp == bundle.manifest["dataset"]["fingerprint"]
    held = set(bundle.validation_ids) if same else None
    alts: list[Alteration] = []
    with tqdm(total=len(methods) * len(not_encoding), desc="rank", unit="alteration", disable=not progress) as bar:
        for method in methods:
            for t in not_encoding:
                alts.append(alter(bundle, t, method, e_des=e_des, online=online))
                bar.update(1)
    ranges = human_ranges(study)
    result = _Ranking(_rows(alts, ranges, encoding, held), {(a.trial.id, a.method): a for a in alts}, ranges)
    per_bundle[key] = result
    while len(per_bundle) > _CACHE_SIZE:
        per_bundle.popitem(last=False)
    return result


def _check_methods(methods: Iterable[str]) -> tuple[str, ...]:
    methods = tuple(methods)
    unknown = [m for m in methods if m not in METHODS]
    if unknown:
        raise InputError(f"unknown method(s) {', '.join(unknown)}; choose from {', '.join(METHODS)}")
    if not methods:
        raise InputError("no alteration method given")
    return methods


def rank_trials(bundle: Bundle, study: TrialSet, *, methods: Iterable[str] | None = None, e_des: int = 1,
                sort_by: str = "score", descending: bool | None = None, plausible_only: bool = False,
                successful_only: bool = False, held_out_only: bool = False,
                participants: Iterable[str] | None = None, online: OnlineConfig = OnlineConfig(),
                progress: bool = False) -> list[Row]:
    """Every trial of the study that does not encode e_des, altered by each method: one :class:`Row` each, sorted.

    Args:
        bundle: The trained bundle.
        study: The study whose trials are ranked (its real trials also give the human ranges).
        methods: Methods of :data:`kinencode.alteration.METHODS`; default every one the bundle supports.
        e_des: 1 adds the information, 0 removes it.
        sort_by: A :class:`Row` field, or ``"closeness"`` (:data:`CLOSENESS`: successful, plausible and ending
            within δ_pos first, then the smallest dist(v_h, v_a), then the largest c); ties are broken by trial
            id then method.
        descending: Sort order; default high-first for score, ε̂, c and the verdicts, low-first for the rest
            (closeness: best first; ``True`` reverses it).
        plausible_only: Keep only rows whose every plausibility check passed.
        successful_only: Keep only rows whose alteration reached score > 0.5.
        held_out_only: Keep only trials the bundle was not trained on.
        participants: Keep only these participants.
        online: T0, ΔT and matching of the online methods.
        progress: Show a progress bar while computing (the first call for a bundle and study only).
    """
    methods = _default_methods(bundle) if methods is None else _check_methods(methods)
    fields = {f.name for f in dataclasses.fields(Row)} - {"checks"}
    if sort_by not in fields | {CLOSENESS}:
        raise InputError(f"cannot sort by {sort_by!r}; choose one of {', '.join(sorted(fields | {CLOSENESS}))}")
    rows = _ranking(bundle, study, methods, e_des, online, progress).rows
    keep = set(participants) if participants is not None else None
    rows = [r for r in rows if (not plausible_only or r.plausible) and (not successful_only or r.success)
            and (not held_out_only or r.held_out) and (keep is None or r.participant in keep)]
    if sort_by == CLOSENESS:
        rows.sort(key=lambda r: (r.trial, r.method))
        return sorted(rows, key=_closeness, reverse=bool(descending))
    desc = sort_by in _DESCENDING if descending is None else descending

    def key(r: Row):
        v = getattr(r, sort_by)
        if isinstance(v, float) and not np.isfinite(v):
            v = -np.inf if desc else np.inf  # NaN (no match) sorts last either way
        return v

    rows.sort(key=lambda r: (r.trial, r.method))
    return sorted(rows, key=key, reverse=desc)


def _original_row(trial: Trial, eps: float, e_des: int, ranges: HumanRanges, held: bool) -> Row:
    """The unaltered control as a row: c = 1, no distance, its own figures and checks."""
    f = {k: float(x[0]) for k, x in figures(trial.velocity[None], np.array([trial.n_samples]), dt=trial.dt).items()}
    checks = tuple(check(trial, ranges))
    score = eps if e_des == 1 else 1.0 - eps
    return Row(trial=trial.id, participant=trial.participant, method="original", e_des=e_des, held_out=held,
               eps_before=eps, eps_after=eps, score=score, success=score > SUCCESS_THRESHOLD, c=1.0, distance=0.0,
               final_distance=0.0, duration=f["duration"], peak_speed=f["peak_speed"],
               peak_time=f["peak_time"] * max(trial.n_samples - 1, 1) * trial.dt, peak_time_fraction=f["peak_time"],
               normalised_jerk=f["normalised_jerk"], plausible=all(c.passed for c in checks),
               failed=tuple(c.name for c in checks if not c.passed), reference="", matched="",
               matched_distance=float("nan"), checks=checks)


def _best_methods(bundle: Bundle, study: TrialSet, n: int, e_des: int, online: OnlineConfig) -> tuple[tuple[str, ...], str]:
    """The best available method when the caller names none, and why.

    ``online_corrector`` when the bundle has a corrector, else ``offline_exact``; the corrector is passed over for
    ``offline_exact`` when it cannot give n trials that are :func:`usable` (successful, plausible, final ≤ δ_pos)
    and ``offline_exact`` gives more.
    """
    if bundle.corrector is None:
        return ("offline_exact",), "offline_exact: the bundle has no corrector"
    count = {m: sum(usable(r) for r in _ranking(bundle, study, (m,), e_des, online).rows)
             for m in ("online_corrector", "offline_exact")}
    if count["online_corrector"] >= n or count["online_corrector"] >= count["offline_exact"]:
        return ("online_corrector",), (f"online_corrector: the bundle has a corrector and it gives "
                                       f"{count['online_corrector']} usable trial(s)")
    return ("offline_exact",), (f"offline_exact: the bundle has a corrector, but online_corrector gives only "
                                f"{count['online_corrector']} usable trial(s) (successful, plausible and final "
                                f"distance <= delta_pos) for n = {n}, offline_exact {count['offline_exact']}")


def _choose(bundle: Bundle, study: TrialSet, trial_ids: Sequence[str], n: int, methods: tuple[str, ...],
            e_des: int, online: OnlineConfig) -> tuple[list[Trial], dict[tuple[str, str], Row],
                                                     dict[tuple[str, str], Alteration], dict[str, Any]]:
    """The trials to export with the rows and alterations of each method, and how they were chosen: named ones,
    else the n best by :data:`SELECTION_RULE`.
    """
    ranking = _ranking(bundle, study, methods, e_des, online)
    rows = {(r.trial, r.method): r for r in ranking.rows}
    alts = dict(ranking.alterations)
    if trial_ids:
        chosen = [study.by_id(t) for t in dict.fromkeys(trial_ids)]
        todo = [(t, m) for t in chosen for m in methods if (t.id, m) not in alts]
        if todo:
            encoding, _ = _contrast_sets(bundle, study, e_des)
            same = study.fingerprint() == bundle.manifest["dataset"]["fingerprint"]
            extra = [alter(bundle, t, m, e_des=e_des, online=online) for t, m in todo]
            for r, a in zip(_rows(extra, ranking.ranges, encoding, set(bundle.validation_ids) if same else None), extra):
                rows[(r.trial, r.method)] = r
                alts[(a.trial.id, a.method)] = a
        return chosen, rows, alts, {"rule": "trials named by the caller", "sort_by": None}
    if n < 1:
        raise InputError(f"n must be at least 1, got {n}")
    by_trial: dict[str, list[Row]] = collections.defaultdict(list)
    for r in ranking.rows:
        by_trial[r.trial].append(r)

    def key(t: str) -> tuple:
        rs = by_trial[t]
        return (not all(usable(r) for r in rs), not rs[0].held_out, float(np.mean([r.distance for r in rs])),
                -float(np.mean([r.c for r in rs])), t)

    order = sorted(by_trial, key=key)
    people = {by_trial[t][0].participant for t in order}
    cap = -(-n // max(len(people), 1))
    per: collections.Counter[str] = collections.Counter()
    chosen_ids: list[str] = []
    for t in order:
        if len(chosen_ids) == n:
            break
        p = by_trial[t][0].participant
        if per[p] < cap:
            chosen_ids.append(t)
            per[p] += 1
    for t in order:  # too few participants left for the cap: fill in ranking order
        if len(chosen_ids) == n:
            break
        if t not in chosen_ids:
            chosen_ids.append(t)
    chosen_ids.sort(key=order.index)
    n_usable = sum(all(usable(r) for r in by_trial[t]) for t in order)
    selection = {"rule": SELECTION_RULE, "sort_by": CLOSENESS, "delta_pos_m": DELTA_POS,
                 "per_participant_cap": cap, "participants": len(people), "candidates": len(order),
                 "usable_candidates": n_usable,
                 "usable_held_out_candidates": sum(all(usable(r) for r in by_trial[t]) and by_trial[t][0].held_out
                                                   for t in order)}
    trials = {t.id: t for t in study}
    return [trials[t] for t in chosen_ids], rows, alts, selection


def _counterbalanced(trial_ids: Sequence[str], versions: Sequence[str], seed: int) -> list[tuple[int, str, str]]:
    """(block, trial, version) in presentation order: the Latin square of the module docstring, shuffled per block."""
    rng = np.random.default_rng(seed)
    k = len(versions)
    out = []
    for b in range(k):
        block = [(b, t, versions[(i + b) % k]) for i, t in enumerate(trial_ids)]
        out.extend(block[i] for i in rng.permutation(len(block)))
    return out


def _check_out(out: Path) -> None:
    """Refuse to replace anything but an earlier stimulus folder (or an empty one)."""
    if not out.exists():
        return
    if not out.is_dir():
        raise InputError(f"{out}: exists and is not a folder; choose another --out")
    if not any(out.iterdir()):
        return
    try:
        kind = json.loads((out / "manifest.json").read_text()).get("kind")
    except (OSError, ValueError, AttributeError):
        kind = None
    if kind != STIMULUS_KIND:
        raise InputError(f"{out}: exists and is not a kinencode stimulus folder; it would be replaced whole, "
                         "so choose another --out")


_CONDITION_COLUMNS = ("order", "block", "stimulus", "trial", "participant", "method", "condition", "e_des",
                      "source_label", "eps_before", "eps_after", "score", "success", "c", "distance",
                      "final_distance", "duration", "peak_speed", "peak_time", "normalised_jerk", "plausible",
                      "failed", "reference", "matched", "n_frames", "fps", "video", "csv", "c3d", "joints")


def export_stimuli(bundle: Bundle, study: TrialSet, out: str | Path, *, trial_ids: Sequence[str] = (), n: int = 5,
                   methods: Iterable[str] | None = (), e_des: int = 1, robot: str = "avatar",
                   video: str = "point-light", view: str = "observer", fps: float = 50, seed: int = 0,
                   online: OnlineConfig = OnlineConfig(), size: tuple[int, int] = (640, 480), scene: bool = True,
                   progress: bool = True) -> Path:
    """Write a complete stimulus set (layout and counterbalancing in the module docstring) and return its folder.

    Args:
        bundle: The trained bundle.
        study: The study holding the trials.
        out: The stimulus folder; written whole into a temporary sibling, then renamed. An existing folder is
            replaced only if it is empty or an earlier stimulus set.
        trial_ids: Trials to export; default the ``n`` best by :data:`SELECTION_RULE`: successful, plausible
            and ending within δ_pos first, held out from training first, closest to the original movement
            (smallest dist(v_h, v_a)), spread over participants.
        n: How many trials when none are named.
        methods: Alteration methods per trial; the original is always added as the control. None or empty: the
            best available (``online_corrector`` with the bundle's corrector, else ``offline_exact``; see
            :func:`_best_methods`).
        e_des: 1 adds the information, 0 removes it.
        robot: Robot or avatar of :mod:`kinencode.robots` for the joint trajectory (and the "robot" video).
        video: "point-light" (white wrist dot on black), "robot" (stick figure from FK of the IK joints) or "none".
        view: Viewpoint of :data:`kinencode.render.VIEWS`.
        fps: Video frame rate [frames/s].
        seed: Seeds the within-block shuffles of the presentation order.
        online: T0, ΔT and matching of the online methods.
        size: Video width and height [px], both even.
        scene: Draw the table and the cubes faintly behind the movement.
        progress: Show a progress bar.
    """
    from kinencode.ik import solve_trajectory, write_joint_csv
    from kinencode.io.c3d import write_c3d
    from kinencode.io.tidy_csv import write_csv
    from kinencode.robots import ROBOTS, load_robot

    out = Path(out)
    methods = tuple(methods or ())
    methods_rule = "given by the caller"
    if methods:
        methods = _check_methods(methods)
    if "original" in methods:
        raise InputError("'original' is always exported as the control; list only alteration methods")
    if video not in VIDEO_KINDS:
        raise InputError(f"unknown video {video!r}; choose one of {', '.join(VIDEO_KINDS)}")
    if view not in VIEWS:
        raise InputError(f"unknown view {view!r}; choose one of {', '.join(VIEWS)}")
    if robot not in ROBOTS:
        raise InputError(f"unknown robot {robot!r}; choose one of {', '.join(ROBOTS)}")
    if not fps > 0:
        raise InputError(f"fps must be positive, got {fps}")
    camera = camera_for(view, video, size)
    _check_out(out)
    if not methods:
        methods, methods_rule = _best_methods(bundle, study, n, e_des, online)
    trials, rows, alts, selection = _choose(bundle, study, tuple(trial_ids), n, methods, e_des, online)
    selection["methods"] = list(methods)
    selection["methods_rule"] = methods_rule
    selection["chosen"] = [
        {"trial": t.id, "participant": t.participant,
         "held_out": bool(rows[(t.id, methods[0])].held_out),
         "usable": all(usable(rows[(t.id, m)]) for m in methods),
         "methods": {m: {k: rows[(t.id, m)].as_dict()[k]
                         for k in ("success", "plausible", "score", "c", "distance", "final_distance", "failed")}
                     for m in methods}}
        for t in trials]
    ranges = human_ranges(study)
    same = study.fingerprint() == bundle.manifest["dataset"]["fingerprint"]
    held = set(bundle.validation_ids) if same else None
    rob = load_robot(robot)
    versions = ("original", *methods)
    settings = dict(trial_ids=list(trial_ids), n=n, methods=list(methods), e_des=e_des, robot=robot, video=video,
                    view=view, fps=fps, seed=seed, size=list(size), scene=scene, online=dataclasses.asdict(online))

    stimuli: dict[str, dict[str, Any]] = {}
    with atomic_dir(out) as tmp:
        for sub in ("csv", "c3d", "joints") + (("video",) if video != "none" else ()):
            (tmp / sub).mkdir()
        bar = tqdm(total=len(trials) * len(versions), desc="export", unit="stimulus", disable=not progress)
        for trial in trials:
            eps0 = float(bundle.encoder.predict(trial.velocity))
            for version in versions:
                if version == "original":
                    row = _original_row(trial, eps0, e_des, ranges, held is None or trial.id in held)
                    stim, extras = export.original_trial(trial, bundle.encoder)
                else:
                    row = rows[(trial.id, version)]
                    stim, extras = export.altered_trial(alts[(trial.id, version)], bundle.encoder)
                sid = f"{trial.id}_{version}"
                files = {"csv": f"csv/{sid}.csv", "c3d": f"c3d/{sid}.c3d", "joints": f"joints/{sid}_{robot}.csv"}
                write_csv([stim], tmp / files["csv"], extras={stim.id: extras})
                write_c3d(stim, tmp / files["c3d"], extras={stim.id: extras})
                ik = solve_trajectory(rob, stim.position)
                write_joint_csv(ik, stim.dt, tmp / files["joints"])
                info = None
                if video != "none":
                    files["video"] = f"video/{sid}.mp4"
                    info = render_video(tmp / files["video"], positions=stim.position, dt=stim.dt, fps=fps, view=camera,
                                        kind=video, robot=rob, q=ik.q, scene=scene)
                stimuli[sid] = {
                    "stimulus": sid, "trial": trial.id, "participant": trial.participant, "method": version,
                    "condition": "control" if version == "original" else "altered",
                    "source_label": "" if trial.label is None else trial.label,
                    "figures": row.as_dict(), "checks": [dataclasses.asdict(c) for c in row.checks],
                    "n_samples": stim.n_samples, "dt": stim.dt,
                    "n_frames": info.n_frames if info else frame_count(stim.n_samples, stim.dt, fps),
                    "ik": {"reachable_fraction": ik.reachable_fraction, "max_residual_m": float(ik.residual.max()),
                           "max_joint_step_rad": ik.max_joint_step, "tol_m": ik.tol},
                    "files": files,
                }
                bar.update(1)
        bar.close()

        order = _counterbalanced([t.id for t in trials], versions, seed)
        with (tmp / "conditions.csv").open("w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=_CONDITION_COLUMNS, lineterminator="\n")
            w.writeheader()
            for k, (block, tid, version) in enumerate(order, start=1):
                s = stimuli[f"{tid}_{version}"]
                fig = s["figures"]
                w.writerow({"order": k, "block": block + 1, "stimulus": s["stimulus"], "trial": tid,
                            "participant": s["participant"], "method": version, "condition": s["condition"],
                            "e_des": e_des, "source_label": s["source_label"],
                            **{c: _cell(fig[c]) for c in ("eps_before", "eps_after", "score", "success", "c", "distance",
                                                          "final_distance", "duration", "peak_speed", "peak_time",
                                                          "normalised_jerk", "plausible", "failed", "reference",
                                                          "matched")},
                            "n_frames": s["n_frames"], "fps": f"{fps:g}", "video": s["files"].get("video", ""),
                            "csv": s["files"]["csv"], "c3d": s["files"]["c3d"], "joints": s["files"]["joints"]})

        manifest = {
            "kind": STIMULUS_KIND, "format_version": 1, "kinencode_version": kinencode.__version__,
            "created_at": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
            "settings": settings, "seed": seed,
            "bundle": {"fingerprint": bundle.fingerprint, "contrast": bundle.contrast,
                       "dataset_fingerprint": bundle.manifest["dataset"]["fingerprint"]},
            "study": {"name": study.name, "fingerprint": study.fingerprint(), "n_trials": len(study),
                      "is_training_study": same},
            "human_ranges": ranges.to_dict(),
            "selection": selection,
            "counterbalancing": {"design": "latin-square", "blocks": len(versions), "versions": list(versions),
                                 "rule": "block b shows the i-th trial in version (i + b) mod k; "
                                         "within-block order: numpy.random.default_rng(seed).permutation per block",
                                 "seed": seed, "order": [f"{t}_{v}" for _, t, v in order]},
            "video": None if video == "none" else {
                "kind": video, "view": view, "camera": dataclasses.asdict(camera), "fps": fps, "codec": "h264",
                "pix_fmt": "yuv420p", "audio": False, "frames": "round(n_samples * dt * fps); frame k shows t = k / fps"},
            "trials": [t.id for t in trials],
            "stimuli": list(stimuli.values()),
            "files": {p.relative_to(tmp).as_posix(): export.sha256(p) for p in sorted(tmp.rglob("*")) if p.is_file()},
        }
        (tmp / "manifest.json").write_text(json.dumps(manifest, indent=2, sort_keys=True, default=_json) + "\n")
    return out


def _cell(v: Any) -> Any:
    if v is None:
        return ""
    if isinstance(v, bool):
        return int(v)
    if isinstance(v, float):
        return repr(v)
    return v


def _json(v: Any) -> Any:
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, np.ndarray):
        return v.tolist()
    raise TypeError(f"not JSON-serialisable: {type(v).__name__}")


def bench_render(bundle: Bundle, study: TrialSet, *, repeats: int = 3, size: tuple[int, int] = (640, 480),
                 fps: float = 50) -> list[dict[str, Any]]:
    """Frames per second of rendering and encoding one stimulus to MP4: point-light and the avatar's stick figure."""
    import tempfile

    from kinencode.bench import record
    from kinencode.ik import solve_trajectory
    from kinencode.robots import load_robot

    trial = max(study, key=lambda t: t.n_samples)
    rob = load_robot("avatar")
    q = solve_trajectory(rob, trial.position).q
    out = []
    with tempfile.TemporaryDirectory() as d:
        for name, kind in (("stimuli.render_fps", "point-light"), ("stimuli.render_fps_stick", "robot")):
            rates, frames = [], 0
            for k in range(max(repeats, 1)):
                t = time.perf_counter()
                info = render_video(Path(d) / f"{k}.mp4", positions=trial.position, dt=trial.dt, fps=fps,
                                    kind=kind, robot=rob, q=q, size=size)
                rates.append(info.n_frames / (time.perf_counter() - t))
                frames = info.n_frames
            out.append(record(name, float(np.median(rates)), "frames/s", kind=kind, width=size[0], height=size[1],
                              fps=fps, frames=frames, trial=trial.id, includes="rasterising + H.264 encoding"))
    return out
