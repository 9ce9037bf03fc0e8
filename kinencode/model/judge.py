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

import dataclasses
from collections.abc import Iterable, Sequence
from typing import TYPE_CHECKING

import numpy as np

from kinencode import signals
from kinencode._threads import one_blas_thread
from kinencode.errors import InputError
from kinencode.model.plausibility import figures

if TYPE_CHECKING:
    from kinencode.trials import Trial

__all__ = ["FOLDS", "N_POINTS", "PERMUTATIONS", "REPEATS", "EncodingJudge", "Judged", "discriminability", "features",
           "identity_balanced", "neutral_means", "separability"]

N_POINTS = 20
"""Points per profile (as ε̂ reads a movement)."""
FOLDS = 5
"""Cross-validation folds (stratified, shuffled with the seed; fewer when a side has fewer movements)."""
REPEATS = 10
"""Repetitions of the cross-validation, each with its own shuffle: the figure is their mean, so that it does not
hang on one way of cutting a few dozen movements into folds."""


def features(velocities: list[np.ndarray], dt: float) -> np.ndarray:
    """(N, 6·N_POINTS + 6) features of movements given as unpadded velocities (T_i, 3) [m/s]."""
    rows = [np.empty((0, 6 * N_POINTS + 6))]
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
        rows.append(np.concatenate(profiles + [np.array([n * dt, f["peak_speed"], path,
                                                         np.log(min(max(f["normalised_jerk"], 1.0), 1e6)),
                                                         f["velocity_jump"], f["acceleration_jump"]])])[None])
    return np.concatenate(rows)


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


PERMUTATIONS = 100
"""Label permutations behind :func:`identity_balanced`'s p-value and chance level."""
BALANCED_REPEATS = 3
"""Repetitions of the participant folds behind :func:`identity_balanced`'s figure (each with its own shuffle)."""


@dataclasses.dataclass(frozen=True)
class Judged:
    """Movements to judge: unpadded velocities (T_i, 3) [m/s], who moved each, and its reference key.

    ``keys`` name what a movement was made from (an altered movement: its reference's trial id; a recorded one: its
    own id): movements whose keys meet are never on both sides of a fold's train/test cut.
    """

    velocities: list[np.ndarray]
    participants: list[str]
    keys: list[frozenset[str]]
    rows: np.ndarray | None = dataclasses.field(default=None, repr=False, compare=False)
    """Their :func:`features`, one row each, when computed once for several judgements (:meth:`with_features`)."""
    rows_dt: float | None = None
    """The sampling interval ``rows`` were computed at [s]."""

    @classmethod
    def recorded(cls, trials: Iterable[Trial]) -> Judged:
        """Recorded trials, each keyed by its own id."""
        trials = list(trials)
        return cls([t.velocity for t in trials], [t.participant for t in trials],
                    [frozenset({t.id}) for t in trials])

    def with_features(self, dt: float) -> Judged:
        """The same movements with their features computed (e.g. the recorded side that every method of a report is
        told from: computed once, not once per method)."""
        return dataclasses.replace(self, rows=features(self.velocities, dt), rows_dt=dt)

    def feature_rows(self, keep: Sequence[int], dt: float) -> np.ndarray:
        """The features of the movements at ``keep``: the stored rows when they were computed at ``dt`` (each row
        depends on its own movement alone, so they are the figures :func:`features` gives), else computed."""
        if self.rows is not None and self.rows_dt == dt:
            return self.rows[np.asarray(keep, dtype=int)]
        return features([self.velocities[k] for k in keep], dt)

    def __len__(self) -> int:
        return len(self.velocities)


def identity_balanced(altered: Judged, recorded: Judged, *, dt: float, seed: int = 0,
                      permutations: int = PERMUTATIONS, repeats: int = BALANCED_REPEATS) -> dict[str, float]:
    """The realism judge that cannot win by recognising who moved: altered movements against recorded ones of the same
    participants, cross-validated with folds grouped by participant.

    Each fold tests some participants (both sides of them) and trains on the others, leaving out of the training
    every movement whose reference key meets one of the tested movements' (a copy of a tested recording, or a
    sibling of a tested copy). The figure is the balanced accuracy of the pooled out-of-fold verdicts, the mean over
    ``repeats`` shuffles of the participants into folds; ``p`` is the share of ``permutations`` that reach it when
    the labels are permuted within each participant (identity then carries nothing), and ``chance`` their mean.
    ``discriminability_ci`` is its 95 % interval from a bootstrap over participants of the out-of-fold verdicts.
    Returns {discriminability, discriminability_ci, p, chance, n_altered, n_recorded, n_participants}.
    """
    with one_blas_thread:  # many small fits: BLAS's worker threads only oversubscribe the cores
        return _identity_balanced(altered, recorded, dt=dt, seed=seed, permutations=permutations, repeats=repeats)


def _identity_balanced(altered: Judged, recorded: Judged, *, dt: float, seed: int, permutations: int,
                       repeats: int) -> dict[str, float]:
    people = sorted(set(altered.participants) & set(recorded.participants))
    if len(people) < 2:
        raise InputError(f"the identity-balanced judge needs at least 2 participants on both sides, got {len(people)}")
    keep_a = [k for k, p in enumerate(altered.participants) if p in people]
    keep_r = [k for k, p in enumerate(recorded.participants) if p in people]
    x = np.concatenate([altered.feature_rows(keep_a, dt), recorded.feature_rows(keep_r, dt)])
    y = np.r_[np.ones(len(keep_a)), np.zeros(len(keep_r))]
    who = np.array([altered.participants[k] for k in keep_a] + [recorded.participants[k] for k in keep_r])
    keys = [altered.keys[k] for k in keep_a] + [recorded.keys[k] for k in keep_r]
    rng = np.random.default_rng(seed)
    cuts = [_participant_folds(people, rng) for _ in range(repeats)]
    plans = [[_fold_plan(who, keys, fold) for fold in cut] for cut in cuts]
    verdicts = [_verdicts(x, y, plan) for plan in plans]
    observed = float(np.mean([_balanced(y, v) for v in verdicts]))
    null = np.array([_balanced(yp, _verdicts(x, yp, plans[k % repeats]))
                     for k, yp in ((k, _permuted_within(y, who, rng)) for k in range(permutations))])
    p = float((1 + np.sum(null >= observed - 1e-12)) / (1 + permutations)) if permutations else float("nan")
    return {"discriminability": observed, "discriminability_ci": _interval_over_people(y, verdicts, who, seed),
            "p": p, "chance": float(null.mean()) if permutations else float("nan"),
            "n_altered": len(keep_a), "n_recorded": len(keep_r), "n_participants": len(people)}


def _interval_over_people(y: np.ndarray, verdicts: list[np.ndarray], who: np.ndarray, seed: int) -> list[float]:
    """95 % interval of the balanced accuracy of the out-of-fold verdicts (every repeat's, stacked: their balanced
    accuracy is the mean over repeats) from a bootstrap over participants (scipy, percentile).

    The statistic is vectorised over the resamples: each person's counts (movements of each class, those judged,
    those judged right) summed over a resample's people give :func:`_balanced`'s two shares as the same ratios of
    whole numbers, so the same floats as per resample, at a fraction of the cost.
    """
    from scipy.stats import bootstrap

    people = np.unique(who)
    ys, vs = np.concatenate([y] * len(verdicts)), np.concatenate(verdicts)
    whos = np.concatenate([who] * len(verdicts))
    judged = ~np.isnan(vs)
    # per person (columns in ``people``'s order): [class 1, class 0, judged 1, judged 0, right 1, right 0]
    counts = np.array([[np.sum(mine & (ys == c)) for c in (1, 0)] + [np.sum(mine & judged & (ys == c)) for c in (1, 0)]
                       + [np.sum(mine & judged & (ys == c) & (vs == c)) for c in (1, 0)]
                       for mine in (whos == p for p in people)]).T

    def statistic(idx: np.ndarray, axis: int = -1) -> np.ndarray:
        n1, n0, j1, j0, r1, r0 = counts[:, np.asarray(idx, dtype=int)].sum(axis=axis)
        with np.errstate(invalid="ignore", divide="ignore"):
            value = 0.5 * (r1 / j1 + r0 / j0)
        return np.where((n1 > 0) & (n0 > 0), value, np.nan)

    res = bootstrap((np.arange(len(people)),), statistic, vectorized=True, n_resamples=999, method="percentile",
                    random_state=np.random.default_rng(seed))
    return [float(v) for v in res.confidence_interval]


def _balanced(y: np.ndarray, verdict: np.ndarray) -> float:
    """Balanced accuracy of the verdicts that were given (NaN: no verdict)."""
    judged = ~np.isnan(verdict)
    y, v = y[judged], verdict[judged]
    return float(0.5 * (np.mean(v[y == 1] == 1) + np.mean(v[y == 0] == 0)))


def _participant_folds(people: list[str], rng: np.random.Generator) -> list[list[str]]:
    """The participants shuffled into min(FOLDS, n) folds."""
    order = rng.permutation(len(people))
    n = min(FOLDS, len(people))
    return [[people[k] for k in order[j::n]] for j in range(n)]


def _fold_plan(who: np.ndarray, keys: list[frozenset[str]], fold: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """(train, test) indices of one fold: test is the fold's participants; train the rest, less what shares a key."""
    test = np.flatnonzero(np.isin(who, fold))
    tested_keys = frozenset().union(*(keys[k] for k in test))
    train = np.array([k for k in np.flatnonzero(~np.isin(who, fold)) if not keys[k] & tested_keys], dtype=int)
    return train, test


def _verdicts(x: np.ndarray, y: np.ndarray, plan: list[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
    """The out-of-fold verdicts of a standardised logistic regression over ``plan``'s folds (NaN: not judged)."""
    verdict = np.full(len(y), np.nan)
    for train, test in plan:
        if len(set(y[train].tolist())) < 2:
            continue
        verdict[test] = _model().fit(x[train], y[train]).predict(x[test])
    return verdict


def _permuted_within(y: np.ndarray, who: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """The labels permuted among each participant's own movements."""
    out = y.copy()
    for p in np.unique(who):
        idx = np.flatnonzero(who == p)
        out[idx] = y[rng.permutation(idx)]
    return out


def _model():
    """The judges' classifier: a standardised, class-balanced logistic regression (scikit-learn)."""
    from sklearn.linear_model import LogisticRegression
    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import StandardScaler

    return make_pipeline(StandardScaler(), LogisticRegression(C=1.0, class_weight="balanced", max_iter=5000))


class EncodingJudge:
    """The independent encoding judge: a logistic regression on :func:`features`, trained on recorded movements of
    participants outside those it judges, encoding against not.

    ``centred`` reads each movement against the person's own neutral reaches: a person's features less the mean of
    their reaches labelled 0 (all their reaches when none is). ``rows``: the features of ``trials`` (one row each,
    at ``dt``) when already computed, e.g. for a centred and an uncentred judge of the same trials. Never used by a
    method to choose.
    """

    def __init__(self, trials: Iterable[Trial], *, dt: float, centred: bool = True,
                 rows: np.ndarray | None = None) -> None:
        given = list(trials)
        keep = [k for k, t in enumerate(given) if t.label in (0, 1)]
        trials = [given[k] for k in keep]
        labels = np.array([t.label for t in trials])
        if len(set(labels.tolist())) < 2:
            raise InputError("the encoding judge needs recorded movements of both classes to learn from")
        self.dt, self.centred = dt, centred
        x = features([t.velocity for t in trials], dt) if rows is None else np.asarray(rows)[keep]
        with one_blas_thread:
            self._model = _model().fit(_less_means(x, trials, neutral_means(trials, dt, rows=x)) if centred else x,
                                       labels)

    def calls(self, velocities: list[np.ndarray], participants: list[str], e_des: int,
              neutral_pool: Iterable[Trial] = ()) -> np.ndarray:
        """Whether the judge calls each movement e_des (bool (N,)); centred on the people's reaches in
        ``neutral_pool``."""
        x = features(velocities, self.dt)
        if not len(x):
            return np.zeros(0, dtype=bool)
        return self.calls_on(x, participants, e_des, neutral_means(neutral_pool, self.dt) if self.centred else {})

    def calls_on(self, x: np.ndarray, participants: list[str], e_des: int,
                 means: dict[str, np.ndarray]) -> np.ndarray:
        """:meth:`calls` on feature rows (N, F) of movements (:func:`features` at the judge's dt), centred on
        ``means`` (:func:`neutral_means` of the pool of reaches, computed once for many calls)."""
        if not len(x):
            return np.zeros(0, dtype=bool)
        if self.centred:
            x = _less_means(x, list(participants), means)
        return self._model.predict(x) == e_des


def _less_means(x: np.ndarray, who: list, means: dict[str, np.ndarray]) -> np.ndarray:
    """Rows less their person's neutral mean (``who``: a participant or a trial per row)."""
    missing = sorted({getattr(w, "participant", w) for w in who} - set(means))
    if missing:
        raise InputError(f"the encoding judge has no reach of participant {', '.join(missing)} to read against")
    return x - np.array([means[getattr(w, "participant", w)] for w in who])


def neutral_means(trials: Iterable[Trial], dt: float, *, rows: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Per participant, the mean feature row of their reaches labelled 0 (of all their reaches when none is);
    ``rows``: the trials' features (one row each) when already computed."""
    trials = list(trials)
    by_person: dict[str, list[int]] = {}
    for k, t in enumerate(trials):
        by_person.setdefault(t.participant, []).append(k)
    out = {}
    for person, own in by_person.items():
        neutral = [k for k in own if trials[k].label == 0] or own
        x = features([trials[k].velocity for k in neutral], dt) if rows is None else rows[neutral]
        out[person] = x.mean(axis=0)
    return out
