"""Choose the stimuli to export: the trials named, or the n best by :data:`SELECTION_RULE`; the practice trials."""

from __future__ import annotations

import collections
import dataclasses
from collections.abc import Sequence
from typing import Any

import numpy as np

from kinencode.alter.alteration import DELTA_POS, Alteration
from kinencode.alter.online import OnlineConfig
from kinencode.alter.registry import alter, available_methods
from kinencode.errors import InputError
from kinencode.model.bundle import Bundle
from kinencode.stimuli.rank import CLOSENESS, Row, contrast_sets, human_ranges, method_rows, rows_of, usable
from kinencode.trials import Trial, TrialSet

__all__ = ["ALTERED_MIN", "BEST_CANDIDATES", "CONTROL_MAX", "PRACTICE_RULE", "SELECTION_RULE", "Clarity",
           "best_methods", "choose", "practice_trials"]

CONTROL_MAX = 0.1
"""A control is a clear non-encoder when ε̂ of the original is below this (the paper's clipping; mirrored for
e_des = 0: above 1 − this)."""

ALTERED_MIN = 0.9
"""An altered stimulus is a clear encoder when its score (ε̂, or 1 − ε̂ for e_des = 0) is above this."""

SELECTION_RULE = (
    "qualifying trial = its original is a clear control (score of the original < control_max, i.e. eps < 0.1 for "
    "e_des = 1) and, by every method, the altered movement is a clear encoder (score > altered_min, i.e. eps > 0.9), "
    "plausible (every check passed) and ends within delta_pos; only qualifying trials are chosen, and export fails "
    "naming the thresholds that excluded the rest when fewer than n qualify; qualifying trials ranked: held out from "
    "training first, then by mean dist(v_h, v_a) over the methods (low first), then mean c (high first), then trial "
    "id; the n trials taken in that order with at most ceil(n / participants) per participant (participants: those "
    "with a qualifying trial), the rest filled from the qualifying trials in the same order without the cap only if "
    "too few remain")
"""The automatic choice of :func:`export_stimuli`, as recorded in its manifest."""


@dataclasses.dataclass(frozen=True)
class Clarity:
    """The thresholds a stimulus must pass to be shown: clear controls and clear encoders (scores in [0, 1])."""

    control_max: float = CONTROL_MAX
    altered_min: float = ALTERED_MIN

    def __post_init__(self) -> None:
        if not 0.0 < self.control_max <= 1.0:
            raise InputError(f"control_max must be in (0, 1], got {self.control_max}")
        if not 0.0 <= self.altered_min < 1.0:
            raise InputError(f"altered_min must be in [0, 1), got {self.altered_min}")

    def failures(self, control_score: float, rows: Sequence[Row], delta_pos: float = DELTA_POS) -> list[str]:
        """The thresholds a trial fails: its original's score (ε̂ for e_des = 1) and each method's row."""
        out = []
        if not control_score < self.control_max:
            out.append(f"control eps < {self.control_max:g}")
        if not all(r.score > self.altered_min for r in rows):
            out.append(f"altered eps > {self.altered_min:g}")
        if not all(r.plausible for r in rows):
            out.append("altered plausible")
        if not all(r.final_distance <= delta_pos for r in rows):
            out.append(f"altered final distance <= {1000 * delta_pos:g} mm")
        return out


BEST_CANDIDATES = ("offline_retimed", "online_smooth_corrector", "offline_exact", "online_corrector")
"""The methods the automatic choice weighs, in order of preference when they give as many usable stimuli: the
retimed offline blend (built to be usable), the smooth scheme with its corrector (causal, so the same as a live
stream), the offline optimum, the paper's corrector."""


def best_methods(bundle: Bundle, study: TrialSet, n: int, e_des: int, online: OnlineConfig,
                 only: Sequence[str] | None = None) -> tuple[tuple[str, ...], str]:
    """The best available method when the caller names none, and why: of :data:`BEST_CANDIDATES` (those in ``only``
    when given) the bundle can run for e_des, the one giving the most :func:`usable` stimuli (encode, plausible,
    final ≤ δ_pos)."""
    candidates = [m for m in BEST_CANDIDATES if m in available_methods(bundle, e_des) and (only is None or m in only)]
    count = {m: sum(usable(r) for r in method_rows(bundle, study, (m,), e_des, online)) for m in candidates}
    best = max(candidates, key=lambda m: (count[m], -candidates.index(m)))
    others = ", ".join(f"{m} {count[m]}" for m in candidates if m != best) or "no other candidate"
    return (best,), f"{best}: the most usable stimuli ({count[best]}; {others}) for e_des={e_des}"


class Alterations(dict):
    """Alterations by (trial id, method), each computed when first asked for: a stimulus set uses a few trials of the
    ranking, and the rows that chose them may be the bundle's stored ones (the same :func:`alter` gave them)."""

    def __init__(self, bundle: Bundle, study: TrialSet, e_des: int, online: OnlineConfig) -> None:
        super().__init__()
        self.bundle, self.study, self.e_des, self.online = bundle, study, e_des, online

    def __missing__(self, key: tuple[str, str]) -> Alteration:
        trial_id, method = key
        self[key] = alter(self.bundle, self.study.by_id(trial_id), method, e_des=self.e_des, online=self.online)
        return self[key]


def choose(bundle: Bundle, study: TrialSet, trial_ids: Sequence[str], n: int, methods: tuple[str, ...],
            e_des: int, online: OnlineConfig, clarity: Clarity = Clarity()) -> tuple[
        list[Trial], dict[tuple[str, str], Row], dict[tuple[str, str], Alteration], dict[str, Any]]:
    """The trials to export with the rows and alterations of each method, and how they were chosen: named ones
    (taken as they are; the manifest says which fail ``clarity``), else the n best by :data:`SELECTION_RULE`.

    Raises:
        InputError: fewer than n trials qualify; the message says how many did and how many each threshold excluded.
    """
    rows = {(r.trial, r.method): r for r in method_rows(bundle, study, methods, e_des, online)}
    alts = Alterations(bundle, study, e_des, online)
    if trial_ids:
        chosen = [study.by_id(t) for t in dict.fromkeys(trial_ids)]
        todo = [(t, m) for t in chosen for m in methods if (t.id, m) not in rows]
        if todo:  # named trials the ranking has no row for (they encode already): scored here
            encoding, _ = contrast_sets(bundle, study, e_des)
            same = study.fingerprint() == bundle.manifest["dataset"]["fingerprint"]
            extra = [alts[(t.id, m)] for t, m in todo]
            for r in rows_of(extra, human_ranges(study), encoding, set(bundle.validation_ids) if same else None):
                rows[(r.trial, r.method)] = r
        return chosen, rows, alts, {"rule": "trials named by the caller", "sort_by": None,
                                    "clarity": dataclasses.asdict(clarity)}
    if n < 1:
        raise InputError(f"n must be at least 1, got {n}")
    by_trial: dict[str, list[Row]] = collections.defaultdict(list)
    for r in rows.values():
        by_trial[r.trial].append(r)

    def key(t: str) -> tuple:
        rs = by_trial[t]
        return (not rs[0].held_out, float(np.mean([r.distance for r in rs])), -float(np.mean([r.c for r in rs])), t)

    # Every ranked trial does not encode (in the bundle's contrast), but only a clear non-encoder makes a control.
    trials = {t.id: t for t in study}
    originals = np.array([float(bundle.encoder.predict(trials[t].velocity)) for t in by_trial])
    control_scores = dict(zip(by_trial, originals if e_des == 1 else 1.0 - originals))
    failed = {t: clarity.failures(control_scores[t], rs) for t, rs in by_trial.items()}
    order = sorted((t for t in by_trial if not failed[t]), key=key)
    if len(order) < n:
        excluded = collections.Counter(f for fs in failed.values() for f in fs)
        why = ", ".join(f"{k} excludes {v}" for k, v in excluded.most_common()) or "none excluded"
        raise InputError(
            f"{study.name}: only {len(order)} of {len(by_trial)} candidate trials qualify as clear stimuli for "
            f"n = {n} (methods {', '.join(methods)}; e_des = {e_des}): {why} (a trial may fail several); "
            "export fewer (--n), or relax the thresholds explicitly (--control-max, --altered-min)")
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
    excluded = collections.Counter(f for fs in failed.values() for f in fs)
    selection = {"rule": SELECTION_RULE, "sort_by": CLOSENESS, "delta_pos_m": DELTA_POS,
                 "clarity": dataclasses.asdict(clarity), "per_participant_cap": cap, "participants": len(people),
                 "candidates": len(by_trial), "qualifying_candidates": len(order),
                 "qualifying_held_out_candidates": sum(by_trial[t][0].held_out for t in order),
                 "excluded_by": dict(excluded),
                 "usable_candidates": sum(all(usable(r) for r in rs) for rs in by_trial.values())}
    return [trials[t] for t in chosen_ids], rows, alts, selection


PRACTICE_RULE = ("trials not chosen for the test that pass the test's thresholds (Clarity: the original a clear "
                 "control, every method's movement a clear encoder, plausible and ending within delta_pos), the "
                 "closest (mean dist) first, then id; the p-th shown in version p mod k of (original, methods)")
"""How practice trials are chosen, as the manifest records it."""


def practice_trials(rows: dict[tuple[str, str], Row], chosen: Sequence[str], methods: Sequence[str],
                    n: int, clarity: Clarity = Clarity(), e_des: int = 1) -> list[str]:
    """n trials for practice, none of them chosen for the test, each passing the test's thresholds (``clarity``:
    practice must not teach an observer that a movement ε̂ reads as encoding is a control), the closest to the
    person's own movement (mean dist over the methods) first, then by id.

    Raises:
        InputError: fewer than n other trials pass; the message names the thresholds.
    """
    if n <= 0:
        return []
    taken = set(chosen)
    candidates = sorted({t for t, _ in rows} - taken)
    candidates = [t for t in candidates if all((t, m) in rows for m in methods)]
    clear = [t for t in candidates
             if not clarity.failures(_control_score(rows[(t, methods[0])].eps_before, e_des),
                                     [rows[(t, m)] for m in methods])]
    if len(clear) < n:
        raise InputError(f"{n} practice trials asked for, but only {len(clear)} of the {len(candidates)} trials "
                         f"left beside the {len(taken)} of the test pass the test's thresholds (control eps < "
                         f"{clarity.control_max:g}, altered eps > {clarity.altered_min:g}, plausible, ending within "
                         f"{1000 * DELTA_POS:g} mm); ask for fewer (--practice) or fewer test trials (--n)")
    return sorted(clear, key=lambda t: (float(np.mean([rows[(t, m)].distance for m in methods])), t))[:n]


def _control_score(eps: float, e_des: int) -> float:
    """How strongly the original says e_des (ε̂, or 1 − ε̂ for e_des = 0): a clear control scores low."""
    return eps if e_des == 1 else 1.0 - eps
