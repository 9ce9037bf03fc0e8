"""Choose the stimuli to export: the trials named, or the n best by :data:`SELECTION_RULE`; the counterbalanced order."""

from __future__ import annotations

import collections
from collections.abc import Sequence
from typing import Any

import numpy as np

from kinencode.alteration import DELTA_POS, Alteration, alter
from kinencode.bundle import Bundle
from kinencode.errors import InputError
from kinencode.online import OnlineConfig
from kinencode.stimuli.rank import CLOSENESS, Row, contrast_sets, ranking, rows_of, usable
from kinencode.trials import Trial, TrialSet

__all__ = ["SELECTION_RULE", "best_methods", "choose", "counterbalanced"]

SELECTION_RULE = (
    "usable = success (score > 0.5) and plausible (every check passed) and final_distance <= delta_pos; "
    "trials ranked: usable by every method first, then held out from training first, then by mean "
    "dist(v_h, v_a) over the methods (low first), then mean c (high first), then trial id; the n trials taken in "
    "that order with at most ceil(n / participants) per participant (participants: those with a ranked trial), "
    "the rest filled in the same order without the cap only if too few remain")
"""The automatic choice of :func:`export_stimuli`, as recorded in its manifest."""


def best_methods(bundle: Bundle, study: TrialSet, n: int, e_des: int, online: OnlineConfig) -> tuple[tuple[str, ...], str]:
    """The best available method when the caller names none, and why.

    ``online_corrector`` when the bundle has a corrector, else ``offline_exact``; the corrector is passed over for
    ``offline_exact`` when it cannot give n trials that are :func:`usable` (successful, plausible, final ≤ δ_pos)
    and ``offline_exact`` gives more.
    """
    if bundle.corrector is None:
        return ("offline_exact",), "offline_exact: the bundle has no corrector"
    count = {m: sum(usable(r) for r in ranking(bundle, study, (m,), e_des, online).rows)
             for m in ("online_corrector", "offline_exact")}
    if count["online_corrector"] >= n or count["online_corrector"] >= count["offline_exact"]:
        return ("online_corrector",), (f"online_corrector: the bundle has a corrector and it gives "
                                       f"{count['online_corrector']} usable trial(s)")
    return ("offline_exact",), (f"offline_exact: the bundle has a corrector, but online_corrector gives only "
                                f"{count['online_corrector']} usable trial(s) (successful, plausible and final "
                                f"distance <= delta_pos) for n = {n}, offline_exact {count['offline_exact']}")


def choose(bundle: Bundle, study: TrialSet, trial_ids: Sequence[str], n: int, methods: tuple[str, ...],
            e_des: int, online: OnlineConfig) -> tuple[list[Trial], dict[tuple[str, str], Row],
                                                     dict[tuple[str, str], Alteration], dict[str, Any]]:
    """The trials to export with the rows and alterations of each method, and how they were chosen: named ones,
    else the n best by :data:`SELECTION_RULE`.
    """
    ranked = ranking(bundle, study, methods, e_des, online)
    rows = {(r.trial, r.method): r for r in ranked.rows}
    alts = dict(ranked.alterations)
    if trial_ids:
        chosen = [study.by_id(t) for t in dict.fromkeys(trial_ids)]
        todo = [(t, m) for t in chosen for m in methods if (t.id, m) not in alts]
        if todo:
            encoding, _ = contrast_sets(bundle, study, e_des)
            same = study.fingerprint() == bundle.manifest["dataset"]["fingerprint"]
            extra = [alter(bundle, t, m, e_des=e_des, online=online) for t, m in todo]
            for r, a in zip(rows_of(extra, ranked.ranges, encoding, set(bundle.validation_ids) if same else None), extra):
                rows[(r.trial, r.method)] = r
                alts[(a.trial.id, a.method)] = a
        return chosen, rows, alts, {"rule": "trials named by the caller", "sort_by": None}
    if n < 1:
        raise InputError(f"n must be at least 1, got {n}")
    by_trial: dict[str, list[Row]] = collections.defaultdict(list)
    for r in ranked.rows:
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


def counterbalanced(trial_ids: Sequence[str], versions: Sequence[str], seed: int) -> list[tuple[int, str, str]]:
    """(block, trial, version) in presentation order: the Latin square of the module docstring, shuffled per block."""
    rng = np.random.default_rng(seed)
    k = len(versions)
    out = []
    for b in range(k):
        block = [(b, t, versions[(i + b) % k]) for i, t in enumerate(trial_ids)]
        out.extend(block[i] for i in rng.permutation(len(block)))
    return out


