"""How close two studies are, as the study-model tests judge it: a participant-split discriminator on the classifier's
20-point profiles, and the Fréchet distance between profile moments (docs/synth.md)."""

from __future__ import annotations

import numpy as np
import scipy.linalg
from sklearn.linear_model import LogisticRegression
from sklearn.model_selection import GroupKFold
from sklearn.neural_network import MLPClassifier
from sklearn.pipeline import make_pipeline
from sklearn.preprocessing import StandardScaler

from kinencode import signals
from kinencode.synth import model as study_model
from kinencode.trials import Trial


def profiles(trials: list[Trial], *, peak_scaled: bool = False) -> np.ndarray:
    """(N, 60): each trial's velocity at 20 points of its own duration per axis [m/s] (or over its peak speed)."""
    out = np.stack([signals.resample(t.velocity, 20, lengths=t.n_samples).T.ravel() for t in trials])
    if peak_scaled:
        out /= np.array([np.linalg.norm(t.velocity, axis=1).max() for t in trials])[:, None]
    return out


def participant_split_accuracy(a: list[Trial], b: list[Trial], *, model: str = "logistic", peak_scaled: bool = False,
                               folds: int = 5, seed: int = 0) -> float:
    """Balanced accuracy of telling ``a``'s trials from ``b``'s, cross-validated by participant (0.5:
    indistinguishable).

    A participant's trials in ``a`` and in ``b`` (by name) are held out together, so every test fold has unseen
    people on both sides.
    """
    x = np.concatenate([profiles(a, peak_scaled=peak_scaled), profiles(b, peak_scaled=peak_scaled)])
    y = np.r_[np.zeros(len(a)), np.ones(len(b))]
    groups = np.array([t.participant for t in a] + [t.participant for t in b])
    if model == "logistic":
        clf = LogisticRegression(C=1.0, max_iter=5000)
    else:
        clf = MLPClassifier(hidden_layer_sizes=(64,), alpha=1e-3, max_iter=2000, random_state=seed)
    scores = []
    for train, test in GroupKFold(n_splits=folds).split(x, y, groups):
        pipe = make_pipeline(StandardScaler(), clf).fit(x[train], y[train])
        guess = pipe.predict(x[test])
        scores.append(np.mean([np.mean(guess[y[test] == c] == c) for c in (0, 1)]))
    return float(np.mean(scores))


def frechet_distance(mean_a: np.ndarray, cov_a: np.ndarray, mean_b: np.ndarray, cov_b: np.ndarray) -> float:
    """‖μa − μb‖² + tr(Σa + Σb − 2 (Σa Σb)^½): the Fréchet (2-Wasserstein²) distance of two Gaussians."""
    root = scipy.linalg.sqrtm(cov_a @ cov_b)
    return float(np.sum((mean_a - mean_b) ** 2) + np.trace(cov_a + cov_b - 2.0 * np.real(root)))


def moments(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean and covariance of rows."""
    return x.mean(axis=0), np.cov(x, rowvar=False)


def model_moments(model: study_model.StudyModel, group: str, n: int = 20000,
                  seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """A study model's mean and covariance of x for ``group``, from ``n`` draws (each its own participant)."""
    rng = np.random.default_rng(seed)
    effects = study_model.participant_effects(model, n, rng)[group][0]
    return moments(study_model.draw(model, group, effects, rng))
