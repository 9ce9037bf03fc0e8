"""``person_shift``: the person's own movement plus a gain g times the population's person-relative encoding
difference, so that what encodes changes and the rest of the person stays: their path, the shape of their speed and
their variability, each trial shifted from itself; its duration and the timing of its phases move by two more knobs
only as far as the search needs.

The difference is measured in each training person against themselves (:func:`population_shift`): every trial's
velocity resampled to :data:`PROFILE_POINTS` points over its own duration and multiplied by its length L, a
displacement profile U(s) [m/s · samples] that does not change when a movement is only played faster; per person the
mean U of their trials labelled e_des minus the mean U of their trials labelled 1 − e_des, and the mean log ratio of
the two classes' durations; then the means over the people who have both. (A bundle that does not record its
training trials' participants, or whose people each hold one class, pools every training trial as one person.)

One trial (:func:`shift_velocity`) has three knobs, each 0 for the person as recorded: the gain g on the difference
ΔU, a gain h on its duration (L becomes L' = round(L · exp(h · λ)), λ the population's log duration ratio) and a
warp a of the person's own timing (normalised time u read at u + a · sin(πu)/π, which moves the peak of speed
earlier for a > 0 and keeps both ends). The person's cumulative displacement is read through a spline at the warped
times of L' + 1 points, so the retimed movement covers exactly the same displacement; ΔU, resampled to L' points and
divided by L', is made to sum to zero with a sin² taper (its ends stay as they are), so that adding g times it leaves
the endpoint exactly where the person ends.

The knobs are chosen (:func:`shifted`) on a grid (:data:`GAINS`, :data:`DURATION_GAINS`, :data:`WARPS`), smallest
change first by :func:`change` (ties in the grid's order: the smaller value of each knob first, so h < 0 before
h > 0): the first candidate that ε̂ scores at the bundle's threshold (0.9) and that lies within the training trials'
human ranges at :data:`~kinencode.alter.retime.SELECTION_PERCENTILES` (every check, the ranges ``offline_retimed``
also selects within); else the first within them that still scores :data:`FLOOR`; else, of the candidates at the
threshold, the one failing the fewest checks; else the best scoring one. So a trial can end outside the ranges, and
below the threshold. Separate gains for the shape and the duration, and the warp, are what let a person whose
reaches already lie near a human range's edge (a slow mover, an early peak) be shifted without leaving it.
"""

from __future__ import annotations

import dataclasses
import weakref
from typing import TYPE_CHECKING

import numpy as np
from scipy.interpolate import CubicSpline

from kinencode import signals
from kinencode.alter.retime import SELECTION_PERCENTILES
from kinencode.errors import InputError
from kinencode.model import decision
from kinencode.model.plausibility import HumanRanges, check

if TYPE_CHECKING:
    from kinencode.model.bundle import Bundle
    from kinencode.trials import Trial

__all__ = ["DURATION_GAINS", "FLOOR", "GAINS", "PROFILE_POINTS", "WARPS", "EncodingShift", "change",
           "population_shift", "retime_exact", "shift_velocity", "shifted", "tapered_to_sum"]

PROFILE_POINTS = 50
"""Points of the normalised-time profiles the difference is measured on."""
GAINS = np.round(np.linspace(0.0, 5.0, 21), 3)
"""The gains g on the shape difference ΔU tried (0: the person's shape as recorded)."""
DURATION_GAINS = np.round(np.linspace(-1.0, 3.0, 9), 3)
"""The gains h on the log duration ratio λ tried (0: the person's duration; below 0 against the population's way)."""
WARPS = np.round(np.linspace(-0.4, 0.4, 9), 3)
"""The warps a of the person's normalised time tried (0: their own timing; |a| < 1 keeps it monotone)."""
FLOOR = 0.6
"""The score a candidate within the human ranges must still reach when none at the threshold is within them."""


@dataclasses.dataclass(frozen=True)
class EncodingShift:
    """The population's person-relative encoding difference for one e_des."""

    profile: np.ndarray
    """ΔU (PROFILE_POINTS, 3) [m/s · samples]: mean over people of their e_des minus their 1 − e_des profile."""
    log_duration: float
    """λ: mean over people of log(duration of e_des trials / duration of 1 − e_des trials)."""
    people: int
    """How many people it is the mean over."""


def _profiles(velocities: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Displacement profiles U (N, PROFILE_POINTS, 3) and lengths (N,) of padded velocities (N, T, 3) [m/s]."""
    lengths = signals.signal_length(velocities)
    u = signals.resample(velocities, PROFILE_POINTS, lengths=lengths, kind="cubic")
    return u * lengths[:, None, None], np.asarray(lengths, np.float64)


_SHIFTS: dict[int, tuple[weakref.ref, dict[int, EncodingShift]]] = {}
"""Each live bundle's shifts by e_des (they depend on its training trials only; bundles are not hashable)."""


def population_shift(bundle: Bundle, e_des: int) -> EncodingShift:
    """ΔU and λ over the bundle's training people (module docstring), computed once per bundle and e_des."""
    ref, shifts = _SHIFTS.get(id(bundle), (None, None))
    if ref is None or ref() is not bundle:
        key = id(bundle)
        shifts = {}
        _SHIFTS[key] = (weakref.ref(bundle, lambda _, k=key: _SHIFTS.pop(k, None)), shifts)
    if e_des not in shifts:
        shifts[e_des] = _population_shift(bundle, e_des)
    return shifts[e_des]


def _population_shift(bundle: Bundle, e_des: int) -> EncodingShift:
    v, labels = bundle.train_velocities, bundle.train_labels
    who = np.array(bundle.train_participants if bundle.train_participants is not None else ["all"] * len(v))
    u, lengths = _profiles(v)
    found = _differences(u, lengths, labels, who, e_des) or _differences(u, lengths, labels, np.zeros(len(v)), e_des)
    if not found:
        raise InputError(f"person_shift: the bundle's training trials hold no trial labelled {1 - e_des} or none "
                         f"labelled {e_des}")
    diffs, ratios = zip(*found)
    return EncodingShift(np.mean(diffs, axis=0), float(np.mean(ratios)), len(diffs))


def _differences(u: np.ndarray, lengths: np.ndarray, labels: np.ndarray, who: np.ndarray,
                 e_des: int) -> list[tuple[np.ndarray, float]]:
    """Per person with both classes: (mean U of e_des − mean U of 1 − e_des, log duration ratio). A study whose
    people hold one class each has none: :func:`population_shift` then pools every trial as one person's."""
    out = []
    for p in sorted(set(who.tolist())):
        to, away = (who == p) & (labels == e_des), (who == p) & (labels == 1 - e_des)
        if to.any() and away.any():
            out.append((u[to].mean(axis=0) - u[away].mean(axis=0),
                        float(np.log(lengths[to]).mean() - np.log(lengths[away]).mean())))
    return out


class Displacement:
    """A velocity's (L, 3) [m/s] cumulative displacement and the spline through it, over normalised time [0, 1]."""

    def __init__(self, velocity: np.ndarray) -> None:
        v = np.asarray(velocity, np.float64)
        self.n_samples = len(v)
        self.cumulative = np.concatenate([np.zeros((1, 3)), np.cumsum(v, axis=0)])
        self.spline = CubicSpline(np.linspace(0.0, 1.0, len(v) + 1), self.cumulative, axis=0)

    def retimed(self, n_out: int, warp: float = 0.0) -> np.ndarray:
        """The velocity played over ``n_out`` samples (:func:`retime_exact`), its normalised time u read at
        u + warp · sin(πu)/π."""
        u = np.linspace(0.0, 1.0, n_out + 1)
        at = self.spline(u + warp * np.sin(np.pi * u) / np.pi if warp else u)
        at[0], at[-1] = self.cumulative[0], self.cumulative[-1]
        return np.diff(at, axis=0)


def retime_exact(velocity: np.ndarray, n_out: int) -> np.ndarray:
    """A velocity (L, 3) [m/s] played over ``n_out`` samples along a spline of its cumulative displacement: the
    same path, the same displacement to the last bit (the sum of the samples is kept)."""
    return Displacement(velocity).retimed(n_out)


def shift_velocity(velocity: np.ndarray | Displacement, shift: EncodingShift, gain: float, *,
                   duration_gain: float | None = None, warp: float = 0.0) -> np.ndarray:
    """The person's velocity (L, 3) [m/s] (or its :class:`Displacement`, built once for many candidates) with
    g = ``gain`` times the shift, its duration moved by h = ``duration_gain`` (default g) and its timing warped by
    a = ``warp`` (module docstring). Its samples sum exactly to the person's."""
    path = velocity if isinstance(velocity, Displacement) else Displacement(velocity)
    return _candidates(path, shift, [(gain, gain if duration_gain is None else duration_gain, warp)])[0]


def _difference(shift: EncodingShift, n_out: int) -> np.ndarray:
    """ΔU over ``n_out`` samples, divided by n_out and made to sum to zero with a sin² taper (module docstring)."""
    d = signals.resample(shift.profile, n_out, lengths=PROFILE_POINTS, kind="cubic") / n_out
    return tapered_to_sum(d, np.zeros(3))


def tapered_to_sum(velocity: np.ndarray, total: np.ndarray) -> np.ndarray:
    """``velocity`` (L, 3) plus a sin² taper in time scaled so that its samples sum to ``total`` (3,): the ends,
    where the taper is near zero, barely move."""
    taper = np.sin(np.pi * (np.arange(len(velocity)) + 0.5) / len(velocity)) ** 2
    return velocity - taper[:, None] * ((velocity.sum(axis=0) - total) / taper.sum())[None]


def _candidates(path: Displacement, shift: EncodingShift, knobs: list[tuple[float, float, float]]) -> list[np.ndarray]:
    """:func:`shift_velocity` for every (g, h, a) of ``knobs``, each retiming and difference computed once."""
    bases: dict[tuple[float, float], np.ndarray] = {}
    diffs: dict[int, np.ndarray] = {}
    out = []
    for g, h, a in knobs:
        if (h, a) not in bases:
            n_out = max(4, int(round(path.n_samples * np.exp(h * shift.log_duration))))
            bases[h, a] = path.retimed(n_out, a)
        base = bases[h, a]
        if not g:
            out.append(base)
            continue
        if len(base) not in diffs:
            diffs[len(base)] = _difference(shift, len(base))
        out.append(base + g * diffs[len(base)])
    return out


def change(gain: float, duration_gain: float, warp: float) -> float:
    """How far a candidate's knobs take the person from their recorded movement: each knob over its grid's reach,
    squared and summed (0: the person as recorded). The knobs are weighed in their own units, not by what they do
    to the movement: h's effect on the duration scales with λ (λ = −0.065 on the embedded bundle: h = 0.5 is 3 %), and
    two values of h whose durations round to the same number of samples give the same candidate."""
    return float((gain / GAINS[-1]) ** 2 + (duration_gain / DURATION_GAINS[-1]) ** 2 + (warp / WARPS[-1]) ** 2)


_KNOBS = sorted(((float(g), float(h), float(a)) for g in GAINS for h in DURATION_GAINS for a in WARPS),
                key=lambda k: (change(*k), k))
"""Every (g, h, a) of the grid, smallest change first."""


def shifted(bundle: Bundle, trial: Trial, e_des: int, *, gain: float | None = None,
            difference: EncodingShift | None = None) -> tuple[np.ndarray, tuple[float, float, float], float]:
    """One trial's ``person_shift`` (module docstring): (v_a (L', 3) [m/s], its knobs (g, h, a), ε̂ of v_a);
    ``gain`` forces g = h = ``gain`` and a = 0 (the shift of the population's difference alone); ``difference``
    replaces the population's (docs/person_bounds.py gives each person their own)."""
    shift = population_shift(bundle, e_des) if difference is None else difference
    v_h = np.asarray(trial.velocity, np.float64)[: int(signals.signal_length(trial.velocity))]
    knobs = _KNOBS if gain is None else [(float(gain), float(gain), 0.0)]
    path = Displacement(v_h)
    cands = _candidates(path, shift, knobs)
    h = max(len(c) for c in cands)
    eps = np.atleast_1d(bundle.encoder.predict(np.stack([signals.pad(c, h) for c in cands]),
                                               np.array([len(c) for c in cands])))
    pick = _choose(cands, decision.score(eps, e_des), float(bundle.manifest["config"].get("threshold", 0.9)),
                   bundle.training_ranges(SELECTION_PERCENTILES), trial.dt)
    return cands[pick], knobs[pick], float(eps[pick])


def _choose(cands: list[np.ndarray], scores: np.ndarray, threshold: float, ranges: HumanRanges, dt: float) -> int:
    """The index of the candidate :func:`shifted` takes (module docstring); ``cands`` are smallest change first."""
    failed: dict[int, int] = {}

    def fails(k: int) -> int:
        if k not in failed:
            failed[k] = sum(not c.passed for c in check(cands[k], ranges, dt=dt))
        return failed[k]

    at_threshold, at_floor = np.flatnonzero(scores >= threshold), np.flatnonzero(scores >= FLOOR)
    for pool in (at_threshold, at_floor):
        k = next((int(k) for k in pool if fails(int(k)) == 0), None)
        if k is not None:
            return k
    if len(at_threshold):
        return min((int(k) for k in at_threshold), key=lambda k: (fails(k), k))
    return int(np.argmax(scores))
