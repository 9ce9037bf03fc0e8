"""``person_shift``: the person's own movement plus a gain g times the population's person-relative encoding
difference, so that what encodes changes and the rest of the person stays (their path, its timing and variability).

The difference is measured in each training person against themselves (:func:`population_shift`): every trial's
velocity resampled to :data:`PROFILE_POINTS` points over its own duration and multiplied by its length L, a
displacement profile U(s) [m/s · samples] that does not change when a movement is only played faster; per person the
mean U of their trials labelled e_des minus the mean U of their trials labelled 1 − e_des, and the mean log ratio of
the two classes' durations; then the means over the people who have both. (A bundle that does not record its
training trials' participants, or whose people each hold one class, pools every training trial as one person.)

One trial (:func:`shifted`): its duration L becomes L' = round(L · exp(g · λ)) (λ the population's log duration
ratio); its velocity is retimed to L' samples through a spline of its cumulative displacement, so that the retimed
movement covers exactly the same displacement; the difference ΔU, resampled to L' points and divided by L', is made
to sum to zero with a sin² taper (its ends stay as they are), so that adding g times it leaves the endpoint exactly
where the person ends. g is the smallest of :data:`GAINS` whose movement ε̂ scores at the bundle's threshold (0.9)
within the training trials' human ranges, as the other methods choose c; else the smallest that scores, else the
best scoring one.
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
from kinencode.model.plausibility import check

if TYPE_CHECKING:
    from kinencode.model.bundle import Bundle
    from kinencode.trials import Trial

__all__ = ["GAINS", "PROFILE_POINTS", "EncodingShift", "population_shift", "retime_exact", "shift_velocity",
           "shifted"]

PROFILE_POINTS = 50
"""Points of the normalised-time profiles the difference is measured on."""
GAINS = np.round(np.linspace(0.0, 3.0, 61), 3)
"""The gains g tried, smallest first (0: the person's movement as recorded)."""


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

    def retimed(self, n_out: int) -> np.ndarray:
        """The velocity played over ``n_out`` samples (:func:`retime_exact`)."""
        at = self.spline(np.linspace(0.0, 1.0, n_out + 1))
        at[0], at[-1] = self.cumulative[0], self.cumulative[-1]
        return np.diff(at, axis=0)


def retime_exact(velocity: np.ndarray, n_out: int) -> np.ndarray:
    """A velocity (L, 3) [m/s] played over ``n_out`` samples along a spline of its cumulative displacement: the
    same path, the same displacement to the last bit (the sum of the samples is kept)."""
    return Displacement(velocity).retimed(n_out)


def shift_velocity(velocity: np.ndarray | Displacement, shift: EncodingShift, gain: float) -> np.ndarray:
    """The person's velocity (L, 3) [m/s] (or its :class:`Displacement`, built once for many gains) with g = ``gain``
    times the shift: retimed to round(L·exp(g·λ)) samples, plus g·ΔU/L' with zero sum (module docstring). Its
    samples sum exactly to the person's."""
    path = velocity if isinstance(velocity, Displacement) else Displacement(velocity)
    n_out = max(4, int(round(path.n_samples * np.exp(gain * shift.log_duration))))
    base = path.retimed(n_out)
    d = signals.resample(shift.profile, n_out, lengths=PROFILE_POINTS, kind="cubic") / n_out
    taper = np.sin(np.pi * (np.arange(n_out) + 0.5) / n_out) ** 2
    d = d - taper[:, None] * (d.sum(axis=0) / taper.sum())[None]
    return base + gain * d


def shifted(bundle: Bundle, trial: Trial, e_des: int, *, gain: float | None = None) -> tuple[np.ndarray, float, float]:
    """One trial's ``person_shift`` (module docstring): (v_a (L', 3) [m/s], g, ε̂ of v_a); ``gain`` forces g."""
    shift = population_shift(bundle, e_des)
    v_h = np.asarray(trial.velocity, np.float64)[: int(signals.signal_length(trial.velocity))]
    gains = GAINS if gain is None else np.array([float(gain)])
    path = Displacement(v_h)
    cands = [shift_velocity(path, shift, g) for g in gains]
    h = max(len(c) for c in cands)
    eps = np.atleast_1d(bundle.encoder.predict(np.stack([signals.pad(c, h) for c in cands]),
                                               np.array([len(c) for c in cands])))
    scores = decision.score(eps, e_des)
    threshold = float(bundle.manifest["config"].get("threshold", 0.9))
    ranges = bundle.training_ranges(SELECTION_PERCENTILES)
    reach = np.flatnonzero(scores >= threshold)
    pick = next((int(k) for k in reach if all(ch.passed for ch in check(cands[k], ranges, dt=trial.dt))),
                int(reach[0]) if len(reach) else int(np.argmax(scores)))
    return cands[pick], float(gains[pick]), float(eps[pick])
