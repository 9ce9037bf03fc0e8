"""An independent judge of realism: can a classifier tell altered movements from recorded ones?

:func:`discriminability` is the cross-validated balanced accuracy of a logistic regression (scikit-learn) trained
to tell one set of movements (e.g. a method's altered test trials) from recorded movements of other participants,
averaged over :data:`REPEATS` repetitions of :data:`FOLDS` stratified folds: 0.5 means indistinguishable, 1.0
always told apart. Its features (:func:`features`) go beyond ε̂'s inputs: per
movement, the three velocity components, the speed, the acceleration's and the jerk's magnitudes, each resampled
to :data:`N_POINTS` points over the movement's own duration, plus the duration, the peak speed, the path length,
the log normalised jerk and the largest velocity and acceleration jumps. No method uses it to choose anything.
"""

from __future__ import annotations

import numpy as np

from kinencode import signals
from kinencode.errors import InputError
from kinencode.model.plausibility import figures

__all__ = ["FOLDS", "N_POINTS", "REPEATS", "discriminability", "features", "separability"]

N_POINTS = 20
"""Points per profile (as ε̂ reads a movement)."""
FOLDS = 5
"""Cross-validation folds (stratified, shuffled with the seed; fewer when a side has fewer movements)."""
REPEATS = 10
"""Repetitions of the cross-validation, each with its own shuffle: the figure is their mean, so that it does not
hang on one way of cutting a few dozen movements into folds."""


def features(velocities: list[np.ndarray], dt: float) -> np.ndarray:
    """(N, 6·N_POINTS + 6) features of movements given as unpadded velocities (T_i, 3) [m/s]."""
    rows = []
    for v in velocities:
        v = np.asarray(v, np.float64)
        n = len(v)
        if n < 4:
            raise InputError(f"the judge needs movements of at least 4 samples, got {n}")
        acc = np.diff(v, axis=0) / dt
        jerk = np.diff(acc, axis=0) / dt
        profiles = [signals.resample(v, N_POINTS, kind="cubic").T.ravel()]
        for x in (np.linalg.norm(v, axis=1), np.linalg.norm(acc, axis=1), np.linalg.norm(jerk, axis=1)):
            profiles.append(signals.resample(x[:, None], N_POINTS, kind="linear")[:, 0])
        f = {k: float(a[0]) for k, a in figures(v[None], np.array([n]), dt=dt).items()}
        path = float(np.linalg.norm(v, axis=1).sum() * dt)
        rows.append(np.concatenate(profiles + [np.array([n * dt, f["peak_speed"], path, np.log(min(max(f["normalised_jerk"], 1.0), 1e6)),
                                                         f["velocity_jump"], f["acceleration_jump"]])]))
    return np.array(rows)


def discriminability(movements: list[np.ndarray], recorded: list[np.ndarray], *, dt: float, seed: int = 0,
                     repeats: int = REPEATS) -> float:
    """Cross-validated balanced accuracy of telling ``movements`` from ``recorded`` (both lists of unpadded
    velocities (T, 3) [m/s]), the mean over ``repeats`` repetitions of the stratified folds; 0.5 =
    indistinguishable."""
    if repeats < 1:
        raise InputError(f"the judge needs at least one repetition of its folds, got {repeats}")
    if min(FOLDS, len(movements), len(recorded)) < 2:
        raise InputError(f"the judge needs at least 2 movements on each side, got {len(movements)} and "
                         f"{len(recorded)}")
    return separability(features(movements, dt), features(recorded, dt), seed=seed, repeats=repeats)


def separability(x: np.ndarray, x_recorded: np.ndarray, *, seed: int = 0, repeats: int = REPEATS) -> float:
    """The judge's figure on feature rows (N, F) and (M, F) (:func:`features`, or some of its columns): the
    cross-validated balanced accuracy of a standardised logistic regression, the mean over ``repeats`` repetitions
    of min(FOLDS, N, M) stratified folds."""
    from sklearn.linear_model import LogisticRegression
    from sklearn.model_selection import RepeatedStratifiedKFold, cross_val_score
    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import StandardScaler

    folds_n = min(FOLDS, len(x), len(x_recorded))
    y = np.r_[np.ones(len(x)), np.zeros(len(x_recorded))]
    model = make_pipeline(StandardScaler(), LogisticRegression(C=1.0, class_weight="balanced", max_iter=5000))
    folds = RepeatedStratifiedKFold(n_splits=folds_n, n_repeats=repeats, random_state=seed)
    return float(np.mean(cross_val_score(model, np.concatenate([x, x_recorded]), y, cv=folds,
                                         scoring="balanced_accuracy")))
