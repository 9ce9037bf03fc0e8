"""Every altered trial scored on its own, and the rates pooled from them with intervals over participants.

:func:`score_alterations` turns one method's alterations into a :class:`Scored` record (one entry per trial: who
moved, which reference, ε̂'s score, ends-on-object, plausibility and the checks that failed), so that a
cross-validated run can pool trials over folds and resample people. :func:`rates` gives the report's figures;
:func:`participant_interval` the 95 % interval of a pooled rate from a bootstrap that resamples participants, not
trials (trials of one person are not independent).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

from kinencode import signals
from kinencode.alter.alteration import Alteration
from kinencode.model.decision import SUCCESS_THRESHOLD
from kinencode.model.plausibility import CHECKS, HumanRanges, check, steps

__all__ = ["BOOTSTRAP", "RATES", "Scored", "cut", "participant_interval", "per_participant", "rates",
           "score_alterations"]

CLIPPED_THRESHOLD = 0.9
"""The paper's clipping: ε̂ says e_des clearly above 0.9 (for e_des = 1; mirrored for 0)."""
BOOTSTRAP = 2000
"""Resamples of the participants behind each interval."""
RATES = ("success_rate", "success_rate_clipped", "final_position_rate", "plausible_rate", "usable_rate")
"""The pooled rates, each a share of the trials (the JSON of docs/design.md)."""


def cut(v: np.ndarray) -> np.ndarray:
    """A zero-padded velocity cut to its signal's length (the whole array when it has none)."""
    return v[: int(signals.signal_length(v)) or len(v)]


@dataclasses.dataclass
class Scored:
    """One method's alterations, scored trial by trial (every array has one entry per trial)."""

    method: str
    e_des: int
    ids: list[str]
    participants: list[str]
    references: list[str]
    score: np.ndarray
    """ε̂'s score for e_des of the altered movement."""
    ends: np.ndarray
    plausible: np.ndarray
    final_distance: np.ndarray
    """[m]"""
    mean_c: np.ndarray
    failing: list[tuple[str, ...]]
    """The names of the plausibility checks each trial fails."""
    at_switch: np.ndarray
    """A jump beyond the human range at a switching instant."""
    elsewhere: np.ndarray
    """A jump beyond the human range at another instant."""
    velocities: list[np.ndarray]
    """The altered velocities cut to their length (T_i, 3) [m/s], for the judges."""

    @property
    def encodes(self) -> np.ndarray:
        return self.score > SUCCESS_THRESHOLD

    @property
    def usable(self) -> np.ndarray:
        """Encodes, ends within δ_pos and plausible at every sample, at once."""
        return self.encodes & self.ends & self.plausible

    def flags(self) -> dict[str, np.ndarray]:
        """Each rate's per-trial flag, by the name of the rate."""
        return {"success_rate": self.encodes, "success_rate_clipped": self.score > CLIPPED_THRESHOLD,
                "final_position_rate": self.ends, "plausible_rate": self.plausible, "usable_rate": self.usable}

    def __len__(self) -> int:
        return len(self.ids)

    @classmethod
    def concat(cls, parts: Sequence[Scored]) -> Scored:
        """The trials of several records of one method (e.g. the folds of a cross-validation), in order."""
        first = parts[0]
        lists = {f.name: [x for p in parts for x in getattr(p, f.name)] for f in dataclasses.fields(cls)
                 if f.name not in ("method", "e_des")}
        arrays = {k: np.asarray(v) for k, v in lists.items()
                  if k in ("score", "ends", "plausible", "final_distance", "mean_c", "at_switch", "elsewhere")}
        return cls(first.method, first.e_des, **{**lists, **arrays})

    def to_json(self) -> dict[str, Any]:
        """Everything but the velocities, as JSON values (a cross-validation's cache)."""
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.name != "velocities":
                out[f.name] = value.tolist() if isinstance(value, np.ndarray) else value
        return out

    @classmethod
    def from_json(cls, record: dict[str, Any], velocities: list[np.ndarray]) -> Scored:
        """The record :meth:`to_json` wrote, with its velocities."""
        arrays = {k: np.asarray(record[k],
                                dtype=bool if k in ("ends", "plausible", "at_switch", "elsewhere") else float)
                  for k in ("score", "ends", "plausible", "final_distance", "mean_c", "at_switch", "elsewhere")}
        return cls(record["method"], int(record["e_des"]), list(record["ids"]), list(record["participants"]),
                   list(record["references"]), failing=[tuple(f) for f in record["failing"]], velocities=velocities,
                   **arrays)


def score_alterations(alts: Sequence[Alteration], ranges: HumanRanges, *, method: str, e_des: int) -> Scored:
    """Each alteration scored against the human ``ranges`` (every plausibility check, every sample)."""
    checks = [check(a, ranges) for a in alts]
    where = [steps(a, ranges) for a in alts]
    return Scored(
        method, e_des, [a.trial.id for a in alts], [a.trial.participant for a in alts],
        [a.reference_id for a in alts], np.array([a.score for a in alts], dtype=float),
        np.array([a.ends_on_object for a in alts], dtype=bool),
        np.array([all(c.passed for c in cs) for cs in checks], dtype=bool),
        np.array([a.final_distance for a in alts], dtype=float), np.array([a.mean_c for a in alts], dtype=float),
        [tuple(c.name for c in cs if not c.passed) for cs in checks],
        np.array([any(s.at_switch for s in w) for w in where], dtype=bool),
        np.array([any(not s.at_switch for s in w) for w in where], dtype=bool),
        [cut(a.velocity) for a in alts])


def rates(scored: Scored, *, intervals: bool = False, seed: int = 0) -> dict[str, Any]:
    """The report's figures of one method: each rate of :data:`RATES`, the mean final distance and c, n, the failing
    checks ({check: trials}) and where the jumps are; with ``intervals``, each rate's ``_ci`` over participants."""
    flags = scored.flags()
    out: dict[str, Any] = {name: float(np.mean(flags[name])) if len(scored) else float("nan") for name in RATES}
    if intervals:
        for name in RATES:
            out[f"{name}_ci"] = participant_interval(flags[name], scored.participants, seed=seed)
    out.update({
        "mean_final_distance_m": float(np.mean(scored.final_distance)) if len(scored) else float("nan"),
        "mean_c": float(np.mean(scored.mean_c)) if len(scored) else float("nan"),
        "n": len(scored),
        "failing_checks": {name: int(sum(name in f for f in scored.failing)) for name in CHECKS},
        "steps": {"trials_at_switching_instant": int(scored.at_switch.sum()),
                  "trials_elsewhere": int(scored.elsewhere.sum())},
    })
    return out


def per_participant(scored: Scored) -> dict[str, dict[str, float]]:
    """Each participant's rates ({participant: {rate: value, "n": trials}})."""
    flags = scored.flags()
    who = np.asarray(scored.participants)
    return {p: {**{name: float(np.mean(flags[name][who == p])) for name in RATES}, "n": int(np.sum(who == p))}
            for p in sorted(set(scored.participants))}


def participant_interval(flags: Iterable[bool], participants: Sequence[str], *, level: float = 0.95,
                         resamples: int = BOOTSTRAP, seed: int = 0) -> list[float]:
    """The ``level`` interval [low, high] of a pooled rate (hits over trials) from a bootstrap that resamples
    participants with replacement, each with all their trials (scipy's BCa bootstrap of the ratio of sums).

    With every participant at the same rate the interval is that rate; with one participant, [0, 1] (nothing is
    known of people the study did not hold).
    """
    from scipy.stats import bootstrap

    flags = np.asarray(list(flags), dtype=float)
    who = np.asarray(participants)
    people = sorted(set(who.tolist()))
    if len(people) < 2:
        return [0.0, 1.0]
    hits = np.array([flags[who == p].sum() for p in people])
    n = np.array([np.sum(who == p) for p in people], dtype=float)
    if np.allclose(hits / n, hits[0] / n[0]):
        return [float(hits[0] / n[0])] * 2

    def pooled(h: np.ndarray, m: np.ndarray, axis: int = -1) -> np.ndarray:
        return h.sum(axis=axis) / m.sum(axis=axis)

    res = bootstrap((hits, n), pooled, paired=True, vectorized=True, n_resamples=resamples, confidence_level=level,
                    method="BCa", random_state=np.random.default_rng(seed))
    low, high = res.confidence_interval
    if not (np.isfinite(low) and np.isfinite(high)):  # BCa undefined (e.g. a degenerate jackknife): percentile
        res = bootstrap((hits, n), pooled, paired=True, vectorized=True, n_resamples=resamples,
                        confidence_level=level, method="percentile", random_state=np.random.default_rng(seed))
        low, high = res.confidence_interval
    return [float(np.clip(low, 0, 1)), float(np.clip(high, 0, 1))]
