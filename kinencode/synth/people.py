"""How much a study's people differ: does the class difference learned from some people transfer to a new one?

Issue 34 measured it, as a reviewer would, on the embedded study and on the original recordings (11 people each),
with a logistic regression on each reach's 20-point profiles of velocity (per axis), speed, |acceleration| and
|jerk|, plus its duration, peak speed and path length (:func:`reach_features`):

* **transfer** (``raw``): leave one participant out, train on the others' baseline against CS+ trials, and classify
  the left-out person's (balanced accuracy, one figure per person);
* **centred**: the same, each person's features minus the mean of all of their trials in the contrast;
* **within**: each person alone, their baseline against their own CS+ trials, cross-validated in 5 folds (fewer for
  a person with fewer trials of a class);
* **distance**: leave one participant out, as ``raw``, on one feature: how far a reach lies from the person's other
  baseline reaches (the mean square of its features minus their mean, each over the training people's pooled
  within-person sd of baseline reaches; its log). An observer who knows the actor's ordinary reach and calls
  anything unlike it fear. Not measured on the recordings.

The recordings gave 0.62 / 0.67 / 0.98 and the embedded study 0.738 / 0.784 / 0.88 (within: over the bundle's test pair
of two people only; here, the mean over every person): fear learned from other people transfers to a new person of
the embedded study far better than to a real one. docs/synth.md §6 measures these on
the study model's draws.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from kinencode.errors import InputError
from kinencode.trials import Trial, TrialSet

__all__ = ["MEASURES", "RECORDED", "RECORDINGS_COUPLING", "PeopleFigures", "people_figures", "reach_features"]

RECORDED = {"raw": 0.62, "centred": 0.67, "within": 0.98}
"""The original recordings' figures (issue 34's table, logistic regression): mean balanced accuracy over people
(within: over their test pair of two people)."""
MEASURES = (*RECORDED, "distance")
"""What :func:`people_figures` measures (module docstring)."""
RECORDINGS_COUPLING = 0.8
"""The coupling ρ at which the study model's 11-person draws, each group's people matched
(``sample(..., match_groups=True)``), show the recordings' three figures: over seeds 0–9, 0.621 / 0.677 / 0.972
(docs/synth.md §4.8). ``kinencode synth --coupling 0.8 --match-groups`` samples such a study."""
_POINTS = 20


@dataclasses.dataclass(frozen=True)
class PeopleFigures:
    """Balanced accuracy per person (participant order of ``participants``) for each of the four measurements."""

    participants: tuple[str, ...]
    raw: np.ndarray
    centred: np.ndarray
    within: np.ndarray
    distance: np.ndarray

    def mean(self) -> dict[str, float]:
        """The mean over people of each measurement (:data:`RECORDED` holds the recordings' first three)."""
        return {name: float(np.mean(getattr(self, name))) for name in MEASURES}


def _resampled(a: np.ndarray) -> np.ndarray:
    s, t = np.linspace(0.0, 1.0, len(a)), np.linspace(0.0, 1.0, _POINTS)
    if a.ndim == 1:
        return np.interp(t, s, a)
    return np.stack([np.interp(t, s, a[:, j]) for j in range(a.shape[1])], axis=1)


def reach_features(t: Trial) -> np.ndarray:
    """(123,): the 20-point velocity profile per axis, speed, |acceleration| and |jerk| over the reach's own
    duration, then its duration [s], peak speed [m/s] and path length [m]."""
    v = np.asarray(t.velocity, np.float64)
    acc = np.gradient(v, t.dt, axis=0)
    jerk = np.gradient(acc, t.dt, axis=0)
    speed = np.linalg.norm(v, axis=1)
    return np.concatenate([_resampled(v).T.ravel(), _resampled(speed), _resampled(np.linalg.norm(acc, axis=1)),
                           _resampled(np.linalg.norm(jerk, axis=1)),
                           [t.n_samples * t.dt, speed.max(), speed.sum() * t.dt]])


def _classifier():
    from sklearn.linear_model import LogisticRegression
    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import StandardScaler

    return make_pipeline(StandardScaler(), LogisticRegression(C=1.0, max_iter=2000))


def people_figures(study: TrialSet) -> PeopleFigures:
    """The four measurements of the module's docstring on ``study``'s trials labelled 0 (baseline) and 1 (CS+)."""
    from sklearn.metrics import balanced_accuracy_score
    from sklearn.model_selection import StratifiedKFold, cross_val_predict

    trials = [t for t in study if t.label in (0, 1)]
    x = np.array([reach_features(t) for t in trials])
    y = np.array([t.label for t in trials])
    who = np.array([t.participant for t in trials])
    # A person is measured with at least two trials of each class (else within has nothing to cross-validate).
    people = tuple(p for p in sorted(set(who.tolist())) if np.bincount(y[who == p], minlength=2).min() >= 2)
    if len(people) < 3:
        raise InputError(f"{study.name}: {len(people)} participant(s) with two or more trials labelled 0 and 1 each; "
                         f"a transfer between people needs at least 3")
    keep = np.isin(who, people)
    x, y, who = x[keep], y[keep], who[keep]
    centred = x.copy()
    for p in people:
        centred[who == p] -= x[who == p].mean(axis=0)
    away = _from_own_neutral(x, y, who)
    scores: dict[str, list[float]] = {name: [] for name in MEASURES}
    for p in people:
        mine = who == p
        scale = np.sqrt(np.mean([np.var(x[(who == q) & (y == 0)], axis=0) for q in people if q != p], axis=0))
        distance = np.log(np.mean(np.square(away / np.maximum(scale, 1e-9)), axis=1, keepdims=True))
        fitted = _classifier().fit(distance[~mine], y[~mine])
        scores["distance"].append(balanced_accuracy_score(y[mine], fitted.predict(distance[mine])))
        for name, f in (("raw", x), ("centred", centred)):
            fitted = _classifier().fit(f[~mine], y[~mine])
            scores[name].append(balanced_accuracy_score(y[mine], fitted.predict(f[mine])))
        folds = StratifiedKFold(min(5, int(np.bincount(y[mine]).min())), shuffle=True, random_state=0)
        scores["within"].append(balanced_accuracy_score(y[mine], cross_val_predict(_classifier(), x[mine], y[mine],
                                                                                     cv=folds)))
    return PeopleFigures(people, *(np.array(scores[name]) for name in MEASURES))


def _from_own_neutral(x: np.ndarray, y: np.ndarray, who: np.ndarray) -> np.ndarray:
    """Each reach's features minus the mean of the person's baseline reaches other than itself."""
    out = np.empty_like(x)
    for p in set(who.tolist()):
        mine, neutral = who == p, (who == p) & (y == 0)
        total, n = x[neutral].sum(axis=0), int(neutral.sum())
        out[mine] = x[mine] - total / n
        out[neutral] = x[neutral] - (total - x[neutral]) / (n - 1)
    return out
