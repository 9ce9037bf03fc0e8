"""Rank the trials worth showing: one :class:`Row` per trial and method, with every figure a psychologist sorts by.

See :mod:`kinencode.stimuli` for what a row holds; the alterations and figures are computed once per (bundle, study,
methods, e_des, online settings) and cached, so that sorting and filtering are free. A bundle may carry the rows
already, precomputed for its study
(:mod:`kinencode.stimuli.precomputed`, :func:`precompute`, :func:`store_ranking`): :func:`rank_trials` then reads them
instead of altering anything.
"""

from __future__ import annotations

import collections
import dataclasses
import warnings
import weakref
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import numpy as np
from tqdm.auto import tqdm

import kinencode
from kinencode import signals
from kinencode._cache import code_fingerprint, study_key
from kinencode.alter.alteration import DELTA_POS, Alteration
from kinencode.alter.online import OnlineConfig
from kinencode.alter.registry import METHODS, alter, available_methods
from kinencode.errors import InputError
from kinencode.model.bundle import Bundle, load_bundle, write_stored
from kinencode.model.decision import SUCCESS_THRESHOLD
from kinencode.model.plausibility import Check, HumanRanges, check, figures
from kinencode.stimuli.precomputed import (
    FORMAT,
    StoredResultsWarning,
    evaluation_readings,
    menu_summaries,
    stored_results,
)
from kinencode.trials import CONTRASTS, Trial, TrialSet

__all__ = ["CLOSENESS", "Ranking", "Row", "check_methods", "contrast_sets", "default_methods", "evaluation_payload",
           "human_ranges", "method_rows",
           "original_row", "precompute", "rank_trials", "ranking", "row_from_json", "row_json", "rows_of",
           "store_ranking",
           "trial_rows", "usable"]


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
        eps_after: ε̂ of the altered movement (as :func:`kinencode.alter.alteration.alter` scores it).
        score: How strongly ε̂ says e_des after the alteration (ε̂, or 1 − ε̂ for e_des = 0).
        success: score > 0.5.
        c: The blend weight: the best c of the offline methods, the mean c from T0 on for the online ones.
        distance: dist(v_h, v_a) [m/s, L2 over the signal].
        final_distance: ‖p_h − p_a‖ at the end [m].
        duration: Duration of the altered movement [s].
        peak_speed: Its peak speed [m/s].
        peak_time: Time of the peak speed from the start [s].
        peak_time_fraction: The same over the duration.
        normalised_jerk: Dimensionless jerk (:mod:`kinencode.model.plausibility`).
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


ROW_FIELDS = tuple(f.name for f in dataclasses.fields(Row))
"""A row's fields in order (the stored payload's ``row_fields``)."""
_TYPES = {f.name: f.type for f in dataclasses.fields(Row)}


def row_json(row: Row) -> dict[str, Any]:
    """A row as plain JSON values (floats exact, NaN kept; checks as [name, passed, value, low, high, unit])."""
    out: dict[str, Any] = {}
    for name in ROW_FIELDS:
        v, kind = getattr(row, name), _TYPES[name]
        if name == "checks":
            out[name] = [[str(c.name), bool(c.passed), float(c.value), float(c.low), float(c.high), str(c.unit)]
                         for c in v]
        elif name == "failed":
            out[name] = [str(x) for x in v]
        else:
            out[name] = {"float": float, "bool": bool, "int": int, "str": str}[kind](v)
    return out


def row_from_json(d: dict[str, Any]) -> Row:
    """The row :func:`row_json` wrote."""
    kw = {name: d[name] for name in ROW_FIELDS}
    kw["failed"] = tuple(kw["failed"])
    kw["checks"] = tuple(Check(str(n), bool(p), float(v), float(lo), float(hi), str(u))
                         for n, p, v, lo, hi, u in kw["checks"])
    for name in ROW_FIELDS:
        kind = _TYPES[name]
        if kind in ("float", "bool", "int", "str"):
            kw[name] = {"float": float, "bool": bool, "int": int, "str": str}[kind](kw[name])
    return Row(**kw)


_DESCENDING = {"score", "eps_after", "eps_before", "c", "success", "plausible", "held_out"}
"""Sort keys whose better end is the high one; every other key sorts ascending by default."""

CLOSENESS = "closeness"
"""The sort key of a psychologist's stimuli: rows that :func:`usable` first, then the smallest dist(v_h, v_a)
(the altered movement closest to the person's own), then the largest c."""

def usable(row: Row, delta_pos: float = DELTA_POS) -> bool:
    """The row encodes (score > 0.5), is plausible and ends within δ_pos of the person's own final position."""
    return bool(row.success and row.plausible and row.final_distance <= delta_pos)


def _closeness(row: Row) -> tuple:
    return (not usable(row), row.distance, -row.c)


@dataclasses.dataclass
class Ranking:
    rows: list[Row]
    alterations: dict[tuple[str, str], Alteration]
    ranges: HumanRanges


_CACHE: dict[int, tuple[weakref.ref, collections.OrderedDict]] = {}
_RANGES: collections.OrderedDict[str, HumanRanges] = collections.OrderedDict()
_CACHE_SIZE = 8
_PARTS_KEPT = 64
"""Per-method parts of rankings kept per bundle (every method of a few studies, both e_des)."""


def human_ranges(study: TrialSet) -> HumanRanges:
    """The plausibility ranges of a study's real trials (all of them, any label), cached per study fingerprint."""
    fp = study.fingerprint()
    if fp not in _RANGES:
        _RANGES[fp] = HumanRanges.from_trials(study)
        while len(_RANGES) > _CACHE_SIZE:
            _RANGES.popitem(last=False)
    return _RANGES[fp]


def contrast_sets(bundle: Bundle, study: TrialSet, e_des: int) -> tuple[TrialSet, TrialSet]:
    """(D_e, D_¬e) of the study in the bundle's contrast."""
    data = study.with_contrast(bundle.contrast) if bundle.contrast in CONTRASTS else study.labelled()
    return data.partition(e_des)


def default_methods(bundle: Bundle, e_des: int) -> tuple[str, ...]:
    """Every method the bundle can run for e_des."""
    return available_methods(bundle, e_des)


def rows_of(alts: list[Alteration], ranges: HumanRanges, encoding: TrialSet, held: set[str] | None) -> list[Row]:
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


def ranking(bundle: Bundle, study: TrialSet, methods: tuple[str, ...], e_des: int, online: OnlineConfig,
            progress: bool = False) -> Ranking:
    """The cached alterations and rows of every not-encoding trial of the study by each method (each method's part
    is cached on its own, so that a ranking by more methods reuses the parts already computed)."""
    ref, per_bundle = _CACHE.get(id(bundle), (None, None))
    if ref is None or ref() is not bundle:
        per_bundle = collections.OrderedDict()
        bundle_key = id(bundle)
        _CACHE[bundle_key] = (weakref.ref(bundle, lambda _, k=bundle_key: _CACHE.pop(k, None)), per_bundle)
    fp = study.fingerprint()
    encoding, not_encoding = contrast_sets(bundle, study, e_des)
    same = fp == bundle.manifest["dataset"]["fingerprint"]
    held = set(bundle.validation_ids) if same else None
    ranges = human_ranges(study)
    parts = []
    todo = [m for m in methods if (fp, m, e_des, online) not in per_bundle]
    with tqdm(total=len(todo) * len(not_encoding), desc="rank", unit="alteration", disable=not progress) as bar:
        for method in methods:
            key = (fp, method, e_des, online)
            if key not in per_bundle:
                alts = []
                for t in not_encoding:
                    alts.append(alter(bundle, t, method, e_des=e_des, online=online))
                    bar.update(1)
                per_bundle[key] = Ranking(rows_of(alts, ranges, encoding, held),
                                          {(a.trial.id, a.method): a for a in alts}, ranges)
            per_bundle.move_to_end(key)
            parts.append(per_bundle[key])
    while len(per_bundle) > _PARTS_KEPT:
        per_bundle.popitem(last=False)
    return Ranking([r for p in parts for r in p.rows], {k: a for p in parts for k, a in p.alterations.items()},
                   ranges)


def check_methods(methods: Iterable[str]) -> tuple[str, ...]:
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
                progress: bool = False, stored: bool = True) -> list[Row]:
    """Every trial of the study that does not encode e_des, altered by each method: one :class:`Row` each, sorted.

    Args:
        bundle: The trained bundle.
        study: The study whose trials are ranked (its real trials also give the human ranges).
        methods: Methods of :data:`kinencode.alter.registry.METHODS`; default every one the bundle supports.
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
        stored: Use the rows the bundle carries for this study, when it does (:func:`precompute`; the same rows);
            False computes them.
    """
    methods = default_methods(bundle, e_des) if methods is None else check_methods(methods)
    fields = {f.name for f in dataclasses.fields(Row)} - {"checks"}
    if sort_by not in fields | {CLOSENESS}:
        raise InputError(f"cannot sort by {sort_by!r}; choose one of {', '.join(sorted(fields | {CLOSENESS}))}")
    rows = method_rows(bundle, study, methods, e_des, online, progress=progress, stored=stored)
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


_ROWS: dict[tuple[int, str, str, int, OnlineConfig], tuple[weakref.ref, list[Row]]] = {}


def method_rows(bundle: Bundle, study: TrialSet, methods: tuple[str, ...], e_des: int, online: OnlineConfig, *,
                progress: bool = False, stored: bool = True) -> list[Row]:
    """The rows of every method in order (method by method, each in the study's trial order): the stored ones where
    the bundle has them, the others computed by :func:`ranking`."""
    found: dict[str, list[Row]] = {}
    results = stored_results(bundle, study, row_fields=ROW_FIELDS) if stored else None
    if results is not None:
        for m in methods:
            key = (id(bundle), results.payload["study_fingerprint"], m, e_des, online)
            hit = _ROWS.get(key)
            if hit is not None and hit[0]() is bundle:
                found[m] = hit[1]
                continue
            dicts = results.row_dicts(m, e_des, online)
            if dicts is None:
                continue
            try:
                found[m] = [row_from_json(d) for d in dicts]
            except (KeyError, TypeError, ValueError) as e:
                warnings.warn(f"{results.where}: corrupt stored row of {m} ({type(e).__name__}: {e}); ranking "
                              f"instead", StoredResultsWarning, stacklevel=3)
                continue
            _ROWS[key] = (weakref.ref(bundle, lambda _, k=key: _ROWS.pop(k, None)), found[m])
    todo = tuple(m for m in methods if m not in found)
    computed = ranking(bundle, study, todo, e_des, online, progress).rows if todo else []
    by_method: dict[str, list[Row]] = {m: [] for m in todo}
    for r in computed:
        by_method[r.method].append(r)
    return [r for m in methods for r in (found[m] if m in found else by_method[m])]


PartKey = tuple  # (e_des, method) of one method's rows; (None, None) for the trial menu
"""A part of the payload :func:`precompute` computes: the trial menu, or one method's rows for one e_des."""

MENU: PartKey = (None, None)


def precompute(bundle: Bundle, study: TrialSet, *, online: OnlineConfig = OnlineConfig(),
               progress: bool = True, evaluation: bool = False, workers: int | None = None,
               done: dict[PartKey, Any] | None = None) -> dict[str, Any]:
    """The payload of :mod:`kinencode.stimuli.precomputed` for a study: the trial menu's summaries and the rows of every
    method the bundle can run, both e_des (computed, never read back from the bundle), and (``evaluation``) the
    evaluation's readings of each method on the bundle's test split.

    The parts are computed by :func:`precompute_parts` (side by side, any worker count giving the same payload);
    ``done`` holds parts already computed by it for this bundle and study (``train`` computes the offline methods'
    while the correctors train)."""
    keys = [MENU] + [(e_des, m) for e_des in (1, 0) for m in default_methods(bundle, e_des)]
    parts = dict(done or {})
    parts.update(precompute_parts(bundle, study, [k for k in keys if k not in parts], online=online, workers=workers,
                                  progress=progress))
    rankings: dict[str, dict[str, list]] = {"1": {}, "0": {}}
    for e_des, method in keys[1:]:
        rankings[str(e_des)][method] = parts[(e_des, method)]
    payload = {"format": FORMAT, "study_fingerprint": study.fingerprint(), "study_key": study_key(study),
               "study_name": study.name, "n_trials": len(study), "kinencode_version": kinencode.__version__,
               "code_fingerprint": code_fingerprint(),
               "online": dataclasses.asdict(online), "row_fields": list(ROW_FIELDS),
               "summaries": parts[MENU], "rankings": rankings}
    if evaluation:
        payload["evaluation"] = evaluation_payload(bundle, study, online=online, progress=progress)
    return payload


def precompute_parts(bundle: Bundle, study: TrialSet, keys: Iterable[PartKey], *,
                     online: OnlineConfig = OnlineConfig(), workers: int | None = None, progress: bool = True,
                     on_submitted: Callable[[], None] | None = None) -> dict[PartKey, Any]:
    """The parts ``keys`` of :func:`precompute`'s payload, side by side in up to ``workers`` processes, one thread
    each (:func:`kinencode._parallel.map_isolated`; default: the cores; any count gives the same parts)."""
    from kinencode._parallel import map_isolated

    parts = [_PayloadPart(bundle, study, online, *key) for key in keys]
    with tqdm(total=len(parts), desc="rank", unit="part", disable=not progress) as bar:
        results = map_isolated(_compute_part, parts, workers=workers, on_result=lambda _k: bar.update(),
                               on_submitted=on_submitted, names=[part.name for part in parts])
    return {(part.e_des, part.method): result for part, result in zip(parts, results)}


@dataclasses.dataclass(frozen=True)
class _PayloadPart:
    """One part of :func:`precompute`'s payload: the trial menu (``method`` None) or one method's rows for e_des."""

    bundle: Bundle
    study: TrialSet
    online: OnlineConfig
    e_des: int | None
    method: str | None

    @property
    def name(self) -> str:
        return "the trial menu" if self.method is None else f"the ranking of {self.method} for e_des={self.e_des}"


def _compute_part(part: _PayloadPart) -> Any:
    """A part's payload: the menu's summaries, or a method's rows as JSON."""
    if part.method is None:
        return menu_summaries(part.bundle, part.study)
    assert part.e_des is not None
    rows = ranking(part.bundle, part.study, (part.method,), part.e_des, part.online).rows
    return [row_json(r) for r in rows]


def evaluation_payload(bundle: Bundle, study: TrialSet, *, online: OnlineConfig = OnlineConfig(),
                       methods: dict[int, tuple[str, ...]] | None = None,
                       progress: bool = True) -> dict[str, dict[str, dict[str, Any]]]:
    """The payload's ``evaluation``: per e_des (as a string) with trials to validate on, the readings of
    :func:`kinencode.model.evaluate.evaluate` of each method (``methods``: per e_des; default every one)."""
    from kinencode.model.evaluate import evaluate

    out: dict[str, dict[str, dict[str, Any]]] = {}
    for e_des in (1, 0):
        chosen = None if methods is None else methods.get(e_des)
        if methods is not None and not chosen:
            continue
        try:
            report = evaluate(bundle, study, e_des=e_des, methods=chosen, online=online, progress=progress,
                              baseline=False)
        except InputError:  # no held-out trial that does not encode e_des
            continue
        out[str(e_des)] = evaluation_readings(report)
    return out


def store_ranking(folder: str | Path, study: TrialSet, *, progress: bool = True, evaluation: bool = True) -> Path:
    """Compute :func:`precompute` for a study (with the evaluation's readings, unless told not to) and add it to the
    bundle folder (replacing what it had); the file."""
    bundle = load_bundle(folder)
    return write_stored(folder, precompute(bundle, study, progress=progress, evaluation=evaluation))


def original_row(trial: Trial, eps: float, e_des: int, ranges: HumanRanges, held: bool) -> Row:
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




def trial_rows(bundle: Bundle, study: TrialSet, trial_id: str, methods: Iterable[str], *, e_des: int,
               online: OnlineConfig = OnlineConfig(), stored: bool = True) -> list[Row]:
    """One trial's row by each method, best first by :data:`CLOSENESS` (those that are :func:`usable` first, then
    the nearest to the person's own movement, then the largest c; ties by method): the rows the bundle stores for
    this study where it has every method's, else computed for this trial alone (never the whole ranking)."""
    methods = check_methods(methods)
    results = stored_results(bundle, study, row_fields=ROW_FIELDS) if stored else None
    rows: list[Row] = []
    if results is not None and all(results.row_dicts(m, e_des, online) is not None for m in methods):
        rows = [r for r in method_rows(bundle, study, methods, e_des, online) if r.trial == trial_id]
    if len(rows) != len(methods):  # not stored, or the trial is not among those the ranking alters
        same = study.fingerprint() == bundle.manifest["dataset"]["fingerprint"]
        trial = study.by_id(trial_id)
        alts = [alter(bundle, trial, m, e_des=e_des, online=online) for m in methods]
        rows = rows_of(alts, human_ranges(study), contrast_sets(bundle, study, e_des)[0],
                       set(bundle.validation_ids) if same else None)
    return sorted(sorted(rows, key=lambda r: r.method), key=_closeness)
