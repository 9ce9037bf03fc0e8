"""Which of the model's studies is embedded: the first seed whose study shows the recordings' figures.

A study of 11 participants drawn from the study model is one draw of 11 people: its between-participant figures
(sds of peak speed, duration, ...) scatter by ±20 % from seed to seed, as the recordings' own 11 people are one draw.
The embedded study stands in for those recordings, so it is the first seed (0, 1, …) whose study meets docs/method.md
§5 and §5b within the tolerances below (tests/test_synth.py states them as claims on the embedded file; the model's
own figures are checked on unselected samples in tests/test_synth_model.py). docs/synth.md gives the seeds tried.
"""

from __future__ import annotations

import numpy as np

from kinencode.model import plausibility
from kinencode.synth import design
from kinencode.synth.generator import (
    RECORDED_PROFILE_MEAN,
    RECORDED_PROFILE_SD,
    RECORDED_SMOOTHNESS,
    RECORDED_STATISTICS,
    baseline_profile,
    study_statistics,
)
from kinencode.trials import TrialSet

__all__ = ["EMBEDDED_SEED", "JERK_TOLERANCE", "JUMP_TOLERANCE", "MEAN_TOLERANCE", "PROFILE_MEAN_TOLERANCE",
           "PROFILE_SD_FLOOR",
           "PROFILE_SD_TOLERANCE", "SD_TOLERANCE", "deviations", "first_seed"]

EMBEDDED_SEED = 10
"""``first_seed`` of the embedded model's 11-participant studies (seeds 0–9 miss 2 to 6 checks: docs/synth.md)."""
MEAN_TOLERANCE = 0.15  # relative, §5's means per class
SD_TOLERANCE = 0.30  # relative, §5's sds per class
PROFILE_MEAN_TOLERANCE = 0.03  # [m/s], §5b's mean profile at every one of the 20 points, per axis
PROFILE_SD_TOLERANCE = 0.30  # relative, §5b's sd wherever it is at least PROFILE_SD_FLOOR
PROFILE_SD_FLOOR = 0.03  # [m/s]
JERK_TOLERANCE = {50: 0.20, 99: 0.30}  # relative, per percentile of the normalised jerk
JUMP_TOLERANCE = 0.25  # relative, medians of the largest acceleration and velocity jumps


def smoothness(study: TrialSet) -> dict[str, np.ndarray]:
    """:func:`kinencode.model.plausibility.figures` of the study's baseline trials."""
    base = [t for t in study if design.class_of(t) == "baseline"]
    lengths = np.array([t.n_samples for t in base])
    padded = np.zeros((len(base), lengths.max(), 3))
    for row, t in zip(padded, base):
        row[: t.n_samples] = t.velocity
    return plausibility.figures(padded, lengths, dt=base[0].dt)


def deviations(study: TrialSet) -> list[str]:
    """What of §5 / §5b the study misses at the tolerances above (empty: it meets them all)."""
    out = []
    stats = study_statistics(study)
    for cls, figures in RECORDED_STATISTICS.items():
        for name, (mean, sd) in figures.items():
            if abs(stats[cls][f"{name}_mean"] - mean) > MEAN_TOLERANCE * abs(mean):
                out.append(f"{cls} {name} mean {stats[cls][f'{name}_mean']:.3g} (§5 {mean})")
            if abs(stats[cls][f"{name}_sd"] - sd) > SD_TOLERANCE * sd:
                out.append(f"{cls} {name} sd {stats[cls][f'{name}_sd']:.3g} (§5 {sd})")
    mean, sd = baseline_profile(study)
    if np.max(np.abs(mean - RECORDED_PROFILE_MEAN)) > PROFILE_MEAN_TOLERANCE:
        out.append(f"profile mean off by {np.max(np.abs(mean - RECORDED_PROFILE_MEAN)):.3f} m/s")
    where = RECORDED_PROFILE_SD >= PROFILE_SD_FLOOR
    ratio = sd[where] / RECORDED_PROFILE_SD[where]
    if np.any(np.abs(ratio - 1.0) > PROFILE_SD_TOLERANCE):
        out.append(f"profile sd ratio {ratio.min():.2f}–{ratio.max():.2f}")
    smooth = smoothness(study)
    recorded = dict(zip((1, 50, 99), RECORDED_SMOOTHNESS["normalised_jerk"]))
    for q, tol in JERK_TOLERANCE.items():
        value = np.percentile(smooth["normalised_jerk"], q)
        if abs(value - recorded[q]) > tol * recorded[q]:
            out.append(f"normalised jerk p{q} {value:.1f} (§5b {recorded[q]})")
    for name in ("acceleration_jump", "velocity_jump"):
        value, target = np.median(smooth[name]), RECORDED_SMOOTHNESS[name][1]
        if abs(value - target) > JUMP_TOLERANCE * target:
            out.append(f"{name} median {value:.3f} (§5b {target})")
    return out


def first_seed(sample, seeds=range(100)) -> tuple[int, list[tuple[int, list[str]]]]:
    """The first seed whose ``sample(seed)`` has no :func:`deviations`, and what each seed before it missed."""
    missed = []
    for seed in seeds:
        off = deviations(sample(seed))
        if not off:
            return seed, missed
        missed.append((seed, off))
    raise ValueError(f"no seed of {seeds} meets §5 and §5b: {missed[-1]}")
