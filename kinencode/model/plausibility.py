"""Is an altered movement still humanly plausible? Checks against ranges measured on the study's own real trials.

Every figure is computed on a movement's own samples (a (T, 3) velocity [m/s] cut to its unpadded length):

* ``single_peaked``: the speed ‖v‖ has one peak of prominence ≥ 5 % of its maximum (as in
  :func:`kinencode.synth.generator.study_statistics`; 99 % of the original recordings have one, docs/method.md §5).
* ``peak_time``: index of the peak speed over the last index (a fraction of the movement, 0.44 ± 0.07 originally).
* ``peak_speed`` [m/s] and ``duration`` [s] (samples × dt).
* ``normalised_jerk``: the dimensionless jerk ``NJ = sqrt(½ · T⁵ / L² · ∫ ‖d³p/dt³‖² dt)`` with T the duration
  [s], L the path length [m] and the jerk taken as the second difference of the velocity over dt². A
  minimum-jerk reach has NJ = √360 ≈ 19 whatever its size and duration; tremor, noise or a kink raise it.
* ``velocity_jump`` [m/s]: the largest ``‖v(s) − v(s−1)‖`` and ``acceleration_jump`` [m/s²]: the largest
  ``‖v(s+1) − 2v(s) + v(s−1)‖ / dt`` over every sample s of the movement, whatever the method (as the human ranges
  are measured). :func:`steps` says where a jump leaves the human range and whether that sample is a switching
  instant (:func:`switching_instants`): a diagnosis, never a filter.

:class:`HumanRanges` holds, per figure, the 1st–99th percentile over the real trials (for the jumps, of each
trial's largest jump over all its samples: the human data's own sample-to-sample range). A check passes when the
figure lies within its range, bounds included.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable
from typing import TYPE_CHECKING, Any

import numpy as np
import scipy.signal

from kinencode import signals
from kinencode.errors import InputError

if TYPE_CHECKING:
    from kinencode.alter.alteration import Alteration
    from kinencode.trials import Trial

__all__ = ["CHECKS", "Check", "HumanRanges", "Step", "check", "figures", "is_plausible", "steps", "switching_instants"]

PEAK_PROMINENCE = 0.05
"""A speed peak counts when its prominence is at least this fraction of the maximum speed."""

CHECKS = ("single_peaked", "peak_time", "peak_speed", "duration", "normalised_jerk", "velocity_jump",
          "acceleration_jump")
"""The names of the checks, in the order :func:`check` returns them."""

_UNITS = {"single_peaked": "peaks", "peak_time": "fraction", "peak_speed": "m/s", "duration": "s",
          "normalised_jerk": "", "velocity_jump": "m/s", "acceleration_jump": "m/s²"}


@dataclasses.dataclass(frozen=True)
class Check:
    """One named pass/fail verdict with its figure and the human range it was held against."""

    name: str
    passed: bool
    value: float
    low: float
    high: float
    unit: str

    def __str__(self) -> str:
        verdict = "pass" if self.passed else "FAIL"
        return (f"{self.name}: {verdict} ({self.value:.4g} {self.unit}; "
                f"human {self.low:.4g}–{self.high:.4g})").replace(" ;", ";")


def _count_peaks(speed: np.ndarray) -> int:
    if len(speed) < 3 or not speed.max() > 0:
        return 0 if len(speed) == 0 else 1
    peaks, _ = scipy.signal.find_peaks(speed, prominence=PEAK_PROMINENCE * float(speed.max()))
    return max(len(peaks), 1)


def figures(velocities: np.ndarray, lengths: np.ndarray | None = None, *, dt: float) -> dict[str, np.ndarray]:
    """Every figure of the module docstring for a set of movements (N, H, 3) [m/s], vectorised over the set.

    ``lengths`` are the unpadded lengths (default: up to the last non-zero sample). The jumps are the largest over
    all samples of each movement. Returns arrays (N,) keyed by name, plus ``n_peaks`` (single_peaked's figure).
    """
    v = np.asarray(velocities, np.float64)
    n, h = v.shape[:2]
    lens = np.asarray(signals.signal_length(v) if lengths is None else lengths, np.int64)
    t = np.arange(h)
    speed = np.linalg.norm(v, axis=-1)
    speed = np.where(t[None] < lens[:, None], speed, 0.0)
    peak = np.argmax(speed, axis=1)
    d1 = np.linalg.norm(np.diff(v, axis=1), axis=-1)
    d1 = np.where(t[None, 1:] < lens[:, None], d1, 0.0)
    d2 = np.linalg.norm(v[:, 2:] - 2 * v[:, 1:-1] + v[:, :-2], axis=-1) if h >= 3 else np.zeros((n, 0))
    d2 = np.where(t[None, 2:] < lens[:, None], d2, 0.0)
    duration = lens * dt
    path = speed.sum(axis=1) * dt
    jerk_sq = np.sum((d2 / dt**2) ** 2, axis=1) * dt
    with np.errstate(divide="ignore", invalid="ignore"):
        nj = np.where(path > 0, np.sqrt(0.5 * duration**5 / path**2 * jerk_sq), np.inf)
    return {
        "n_peaks": np.array([_count_peaks(speed[i, : lens[i]]) for i in range(n)], np.int64),
        "peak_time": peak / np.maximum(lens - 1, 1),
        "peak_speed": speed[np.arange(n), peak],
        "duration": duration.astype(np.float64),
        "normalised_jerk": nj,
        "velocity_jump": d1.max(axis=1, initial=0.0),
        "acceleration_jump": d2.max(axis=1, initial=0.0) / dt,
    }


@dataclasses.dataclass(frozen=True)
class HumanRanges:
    """Per figure, the (low, high) range over the real trials of a study: its 1st and 99th percentiles.

    Units: peak_speed [m/s], duration [s], peak_time [fraction], normalised_jerk [dimensionless], velocity_jump
    [m/s], acceleration_jump [m/s²].
    """

    peak_speed: tuple[float, float]
    duration: tuple[float, float]
    peak_time: tuple[float, float]
    normalised_jerk: tuple[float, float]
    velocity_jump: tuple[float, float]
    acceleration_jump: tuple[float, float]
    dt: float
    n_trials: int
    single_peaked_fraction: float
    percentiles: tuple[float, float] = (1.0, 99.0)

    @classmethod
    def from_trials(cls, trials: Iterable[Trial], *, percentiles: tuple[float, float] = (1.0, 99.0)) -> HumanRanges:
        """The ranges of a set of real trials (e.g. a whole study, every label)."""
        items = list(trials)
        if not items:
            raise InputError("human ranges need at least one real trial")
        dts = {round(t.dt, 12) for t in items}
        if len(dts) > 1:
            raise InputError(f"trials have different sampling times {sorted(dts)}")
        lens = np.array([t.n_samples for t in items])
        v = np.zeros((len(items), int(lens.max()), 3))
        for i, t in enumerate(items):
            v[i, : t.n_samples] = t.velocity
        return cls.from_velocities(v, lens, dt=items[0].dt, percentiles=percentiles)

    @classmethod
    def from_velocities(cls, velocities: np.ndarray, lengths: np.ndarray, *, dt: float,
                        percentiles: tuple[float, float] = (1.0, 99.0)) -> HumanRanges:
        """The ranges of real movements given as zero-padded velocities (N, H, 3) [m/s] and their lengths."""
        if len(velocities) == 0:
            raise InputError("human ranges need at least one real trial")
        f = figures(velocities, lengths, dt=dt)
        lo, hi = percentiles

        def span(name: str) -> tuple[float, float]:
            x = f[name][np.isfinite(f[name])]
            return float(np.percentile(x, lo)), float(np.percentile(x, hi))

        jumps = {k: (0.0, span(k)[1]) for k in ("velocity_jump", "acceleration_jump")}
        return cls(peak_speed=span("peak_speed"), duration=span("duration"), peak_time=span("peak_time"),
                   normalised_jerk=span("normalised_jerk"), dt=dt, n_trials=len(velocities),
                   single_peaked_fraction=float(np.mean(f["n_peaks"] == 1)), percentiles=(lo, hi), **jumps)

    def range(self, name: str) -> tuple[float, float]:
        """The (low, high) range of a check's figure."""
        return (1.0, 1.0) if name == "single_peaked" else getattr(self, name)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (for manifests)."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(self).items()}


def switching_instants(alteration: Alteration) -> np.ndarray:
    """The samples where an alteration starts blending (T0), changes c, or changes α or the correction gain: where
    a step can appear."""
    c = np.asarray(alteration.c)
    changes = np.flatnonzero(np.diff(c) != 0) + 1
    alpha = np.asarray(alteration.alpha).reshape(len(c), -1)
    corrections = np.flatnonzero(np.any(np.diff(alpha, axis=0) != 0, axis=1)) + 1
    starts = [alteration.t0] if 0 < alteration.t0 < len(c) else []
    return np.unique(np.concatenate([np.asarray(starts, np.int64), changes, corrections]))


def _velocity_of(movement: Alteration | Trial | np.ndarray, ranges: HumanRanges,
                 dt: float | None) -> tuple[np.ndarray, float]:
    """A movement's velocity cut to its unpadded length (T, 3) [m/s] and its sampling time [s]."""
    from kinencode.alter.alteration import Alteration
    from kinencode.trials import Trial

    if isinstance(movement, Alteration):
        v, step = movement.velocity, movement.trial.dt
    elif isinstance(movement, Trial):
        v, step = movement.velocity, movement.dt
    else:
        v, step = np.asarray(movement, np.float64), ranges.dt
    if v.ndim != 2 or v.shape[1] != 3:
        raise InputError(f"a movement's velocity must be (T, 3), got {v.shape}")
    n = int(signals.signal_length(v)) or len(v)
    return v[:n], (dt if dt is not None else step)


def check(movement: Alteration | Trial | np.ndarray, ranges: HumanRanges, *, dt: float | None = None) -> list[Check]:
    """Every check of :data:`CHECKS` for an alteration, a trial or a velocity (T, 3) [m/s] (dt from the ranges);
    the jumps at every sample, for every method."""
    v, step = _velocity_of(movement, ranges, dt)
    f = {k: float(x[0]) for k, x in figures(v[None], np.array([len(v)]), dt=step).items()}
    out = [Check("single_peaked", bool(f["n_peaks"] == 1), f["n_peaks"], 1.0, 1.0, _UNITS["single_peaked"])]
    for name in CHECKS[1:]:
        lo, hi = ranges.range(name)
        out.append(Check(name, bool(lo <= f[name] <= hi), f[name], lo, hi, _UNITS[name]))
    return out


@dataclasses.dataclass(frozen=True)
class Step:
    """A sample where a jump leaves the human range: which jump, its size (m/s or m/s²), and whether the sample is
    a switching instant of the alteration."""

    sample: int
    name: str
    value: float
    at_switch: bool


def steps(movement: Alteration | Trial | np.ndarray, ranges: HumanRanges, *, dt: float | None = None) -> list[Step]:
    """Where the movement's velocity or acceleration jump exceeds the human range, sample by sample (a diagnosis:
    :func:`check` judges every sample whatever this says)."""
    from kinencode.alter.alteration import Alteration

    v, step = _velocity_of(movement, ranges, dt)
    switches = set(switching_instants(movement).tolist()) if isinstance(movement, Alteration) else set()
    dv = np.linalg.norm(np.diff(v, axis=0), axis=-1)  # dv[s - 1]: the jump into sample s
    da = np.linalg.norm(v[2:] - 2 * v[1:-1] + v[:-2], axis=-1) / step if len(v) >= 3 else np.zeros(0)  # at s = k + 1
    out = [Step(int(k + 1), "velocity_jump", float(dv[k]), int(k + 1) in switches)
           for k in np.flatnonzero(dv > ranges.velocity_jump[1])]
    out += [Step(int(k + 1), "acceleration_jump", float(da[k]), int(k + 1) in switches)
            for k in np.flatnonzero(da > ranges.acceleration_jump[1])]
    return sorted(out, key=lambda s: (s.sample, s.name))


def is_plausible(checks: Iterable[Check]) -> bool:
    """Whether every check passed."""
    return all(c.passed for c in checks)
