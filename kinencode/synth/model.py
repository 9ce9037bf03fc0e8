"""A statistical model of a study's reaches: :func:`fit` it to any study, :func:`sample` a study from it, save/load.

Per group g ("baseline", "csplus", "csminus": the classes of :mod:`kinencode.synth.design`) a reach is the vector
x = [v_x, v_y, v_z at ``n_points`` points of the movement's own duration [m/s], log duration [s]] (3·n_points + 1),
and a trial of participant p is::

    x = mean_g + Δ_pg + w @ components_g + r

* Δ_pg, the participant's effect: covariance Σ_g = components_gᵀ · between_cov_g · components_g, drawn as
  Σ_g^½ (ρ·u_p + √(1−ρ²)·u_pg) with u ~ N(0, I), so a participant's groups share their effect with correlation
  ρ = ``coupling``;
* w, the within-participant scores: a Gaussian copula (``within_corr_g``) with the marginals given by
  ``within_quantiles_g`` at ``quantile_levels`` (linear between them);
* r ~ N(0, diag(residual_sd_g²)).

The file is the layout of ``../shared/data/recordings_model.npz`` (``<g>_mean``, ``<g>_components``, ...) plus
``format_version``, ``fingerprint`` (of the fitting data), ``source``, ``dt``, ``coupling`` and ``checksum``.
The estimators, their shrinkage and the calibration are in docs/synth.md.
"""

from __future__ import annotations

import dataclasses
import hashlib
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import scipy.interpolate
import scipy.stats

from kinencode import lab, signals
from kinencode._threads import one_blas_thread
from kinencode.errors import InputError
from kinencode.io.atomic import atomic_write, sha256
from kinencode.synth import design
from kinencode.synth.generator import (
    RECORDED_NET_DISPLACEMENT,
    RECORDED_PROFILE_MEAN,
    RECORDED_PROFILE_SD,
    RECORDED_STATISTICS,
    SynthConfig,
    recording_noise,
)
from kinencode.trials import Trial, TrialSet

__all__ = ["CALIBRATED_FIGURES", "DEFAULT_COUPLING", "END_SPEED_LIMIT", "FORMAT_VERSION", "GROUPS", "MIN_TRIALS",
           "MODEL_BETWEEN_FIGURES", "NOISE_GAIN", "Endpoint", "GroupModel",
           "StudyModel", "draw", "features", "fit", "load", "participant_effects",
           "read_layout", "recorded_endpoints", "sample", "save"]

FORMAT_VERSION = 1
GROUPS = tuple(design.GROUP_OF_CLASS.values())
"""Group names in a model file, in the order of :data:`kinencode.synth.design.CLASSES`."""
MIN_TRIALS = 10
"""Fewest trials of a group that :func:`fit` accepts."""
DEFAULT_COUPLING = 0.9
"""ρ for a model whose file does not state it (the shared recordings' model): docs/synth.md, calibrated on the
separabilities of docs/method.md §5."""
END_SPEED_LIMIT = 2.5 * SynthConfig.end_threshold
"""Fastest last point [m/s] of a sampled reach: the recordings end at the end threshold (docs/method.md §5)."""
NOISE_GAIN = 1.0
"""Scale of :func:`kinencode.synth.generator.recording_noise` added to sampled profiles (docs/synth.md)."""
_CLASS_OF_GROUP = {g: c for c, g in design.GROUP_OF_CLASS.items()}
_GROUP_KEYS = ("mean", "components", "within_quantiles", "within_corr", "between_cov", "residual_sd")
_ENDPOINT_KEYS = ("mean", "between_sd", "within_sd")


@dataclasses.dataclass(frozen=True)
class Endpoint:
    """Where a group's reaches end: net displacement (last minus first position) [m], per axis (x, y, z)."""

    mean: np.ndarray  # (3,)
    between_sd: np.ndarray  # (3,), sd of the participants' offsets
    within_sd: np.ndarray  # (3,), sd of a participant's trials around their own


@dataclasses.dataclass(frozen=True)
class GroupModel:
    """One group's statistics; D = 3·n_points + 1 values per reach, k components."""

    mean: np.ndarray  # (D,)
    components: np.ndarray  # (k, D), orthonormal rows
    within_quantiles: np.ndarray  # (Q, k)
    within_corr: np.ndarray  # (k, k)
    between_cov: np.ndarray  # (k, k)
    residual_sd: np.ndarray  # (D,)
    n_trials: int
    n_participants: int
    endpoint: Endpoint | None = None


@dataclasses.dataclass(frozen=True)
class StudyModel:
    """A fitted study model: groups by name, the quantile levels, the profile's points and the sampling time [s]."""

    groups: dict[str, GroupModel]
    quantile_levels: np.ndarray
    n_points: int
    dt: float
    coupling: float
    fingerprint: str
    source: str = ""

    @property
    def n_participants(self) -> int:
        """Participants of the fitting data (the most of any group)."""
        return max(g.n_participants for g in self.groups.values())


def features(trials: TrialSet | list[Trial], n_points: int = 50) -> np.ndarray:
    """Each trial's x (N, 3·n_points + 1): its velocity resampled over its own duration, per axis, and log(T·dt) [s]."""
    out = np.empty((len(trials), 3 * n_points + 1))
    for row, t in zip(out, trials):
        if t.n_samples < 4:
            raise InputError(f"trial {t.id}: {t.n_samples} samples; a study model needs at least 4 per trial")
        row[:-1] = signals.resample(t.velocity, n_points, lengths=t.n_samples).T.ravel()
        row[-1] = np.log(t.duration)
    return out


def fit(study: TrialSet, *, n_components: int = 30, n_points: int = 50, source: str = "") -> StudyModel:
    """The study model of ``study``'s baseline, CS+ and CS− trials (phase/condition metadata, :mod:`.design`).

    Components: a PCA of x per group, k = min(n_components, n − 1). The copula correlation is shrunk towards the
    identity by λ = min(1, k / n); the between-participant covariance is the participants' mean scores' covariance
    minus the within part it carries, with negative eigenvalues set to 0. Nothing is inverted, so no matrix need be
    regular. A group with fewer than :data:`MIN_TRIALS` trials is an InputError.
    """
    with one_blas_thread:  # small products: BLAS threads only spin against each other (kinencode/_threads.py)
        return _fit(study, n_components, n_points, source)


def _fit(study: TrialSet, n_components: int, n_points: int, source: str) -> StudyModel:
    if len(study) == 0:
        raise InputError(f"{study.name or 'study'}: no trials to fit")
    dt = study.dt
    classes = np.array([design.class_of(t) for t in study])
    unknown = np.flatnonzero(~np.isin(classes, design.CLASSES))
    if len(unknown):
        t = study[int(unknown[0])]
        raise InputError(f"trial {t.id}: a study model needs phase/condition metadata (phase 'baseline', or condition "
                         f"'CS+'/'CS-'), got phase {t.metadata.get('phase')!r}, condition "
                         f"{t.metadata.get('condition')!r}")
    x = features(study, n_points)
    net = np.stack([t.position[-1] - t.position[0] for t in study])
    people = study.participants
    groups: dict[str, GroupModel] = {}
    means: dict[str, dict[str, np.ndarray]] = {}
    for cls in design.CLASSES:
        idx = np.flatnonzero(classes == cls)
        if len(idx) == 0:
            continue
        if len(idx) < MIN_TRIALS:
            raise InputError(f"{study.name or 'study'}: {len(idx)} {cls} trial(s); a study model needs at least "
                             f"{MIN_TRIALS} per group")
        group, means[design.GROUP_OF_CLASS[cls]] = _fit_group(x[idx], people[idx], n_components)
        groups[design.GROUP_OF_CLASS[cls]] = dataclasses.replace(group, endpoint=_fit_endpoint(net[idx], people[idx]))
    if not groups:
        raise InputError(f"{study.name or 'study'}: no baseline, CS+ or CS- trials to fit")
    return StudyModel(groups, _LEVELS.copy(), n_points, dt, _coupling(groups, means), study.fingerprint(),
                      source or f"fitted to {study.name or 'a study'} ({len(study)} trials)")


_LEVELS = np.linspace(0.0, 1.0, 21)


def _fit_group(x: np.ndarray, people: np.ndarray, n_components: int) -> tuple[GroupModel, dict[str, np.ndarray]]:
    n = len(x)
    mean = x.mean(axis=0)
    centred = x - mean
    _, sv, vt = np.linalg.svd(centred, full_matrices=False)
    k = int(min(n_components, n - 1, np.sum(sv > sv[0] * 1e-10)))
    components = vt[:k]
    scores = centred @ components.T
    residual_sd = (centred - scores @ components).std(axis=0, ddof=1)
    names = sorted(set(people.tolist()))
    member = [people == p for p in names]
    person_means = np.stack([scores[m].mean(axis=0) for m in member])
    counts = np.array([m.sum() for m in member])
    # Within scores around each participant's mean, rescaled for the mean they lost (n_p / (n_p − 1)).
    within, n_of = [], []
    for m, mu, c in zip(member, person_means, counts):
        if c >= 2:
            within.append((scores[m] - mu) * np.sqrt(c / (c - 1)))
            n_of.append(np.full(c, c))
    if within:
        w = np.concatenate(within)
    else:  # one trial per participant: the scores themselves are the only spread there is
        w, n_of = scores, [np.ones(n)]
    quantiles = np.quantile(w, _LEVELS, axis=0)
    normal = scipy.stats.norm.ppf(scipy.stats.rankdata(w, axis=0) / (len(w) + 1))
    corr = np.atleast_2d(np.corrcoef(normal, rowvar=False)) if len(w) > 2 else np.eye(k)
    corr = np.nan_to_num(corr)  # a constant column (no spread) correlates with nothing
    shrink = min(1.0, k / len(w))
    corr = (1.0 - shrink) * corr + shrink * np.eye(k)
    if len(names) >= 2:
        within_cov = np.atleast_2d(np.cov(w, rowvar=False))
        between = np.atleast_2d(np.cov(person_means, rowvar=False)) - within_cov * np.mean(1.0 / counts)
        vals, vecs = np.linalg.eigh((between + between.T) / 2.0)
        between = (vecs * np.clip(vals, 0.0, None)) @ vecs.T
    else:
        between = np.zeros((k, k))
    group = GroupModel(mean, components, quantiles, corr, between, residual_sd, n, len(names))
    return group, {p: mu @ components for p, mu in zip(names, person_means)}


def _fit_endpoint(net: np.ndarray, people: np.ndarray) -> Endpoint:
    """Net displacements (N, 3) [m]: their mean, the participants' sd (less the within part) and the within sd."""
    names = sorted(set(people.tolist()))
    member = [people == p for p in names]
    counts = np.array([m.sum() for m in member])
    person_means = np.stack([net[m].mean(axis=0) for m in member])
    dof = len(net) - len(names)
    resid = np.concatenate([net[m] - mu for m, mu in zip(member, person_means)])
    within = np.sqrt(np.sum(resid**2, axis=0) / dof) if dof > 0 else net.std(axis=0)
    between = np.zeros(3)
    if len(names) >= 2:
        between = np.sqrt(np.clip(person_means.var(axis=0, ddof=1) - within**2 * np.mean(1.0 / counts), 0.0, None))
    return Endpoint(net.mean(axis=0), between, within)


def _coupling(groups: Mapping[str, GroupModel], means: Mapping[str, dict[str, np.ndarray]]) -> float:
    """ρ of :func:`participant_effects`: √(tr of the participants' cross-covariance between the baseline and a
    conditioning group / tr Σ̄), averaged over the two (the within noise of the means is independent across groups:
    no bias)."""
    names = list(means)
    pooled = np.mean([np.trace(_between_x(groups[name])) for name in names])
    rhos = []
    for g in names[:1] if names and names[0] == "baseline" else []:
        for h in names[1:]:
            shared = sorted(set(means[g]) & set(means[h]))
            if len(shared) < 2 or pooled <= 0:
                continue
            a = np.stack([means[g][p] for p in shared])
            b = np.stack([means[h][p] for p in shared])
            cross = np.sum((a - a.mean(axis=0)) * (b - b.mean(axis=0))) / (len(shared) - 1)
            rhos.append(np.sqrt(np.clip(cross / pooled, 0.0, 1.0)))
    return float(np.mean(rhos)) if rhos else 0.0


def _sqrt_psd(m: np.ndarray) -> np.ndarray:
    """The symmetric square root of a positive semi-definite matrix (negative round-off eigenvalues set to 0)."""
    vals, vecs = np.linalg.eigh((m + m.T) / 2.0)
    return (vecs * np.sqrt(np.clip(vals, 0.0, None))) @ vecs.T


def _between_x(g: GroupModel) -> np.ndarray:
    """Σ_g (D, D): the participants' effects' covariance in x, componentsᵀ · between_cov · components."""
    return g.components.T @ g.between_cov @ g.components


def draw(model: StudyModel, group: str, effects: np.ndarray, rng: np.random.Generator, *,
         residual: bool = True) -> np.ndarray:
    """x (N, D) for N trials of ``group`` whose participants' effects Δ are ``effects`` (N, D).

    ``residual=False`` leaves out r: :func:`sample` puts the recording's noise at the native rate in its place.
    """
    g = model.groups[group]
    n, k = len(effects), len(g.components)
    z = rng.standard_normal((n, k)) @ _sqrt_psd(g.within_corr)
    u = scipy.stats.norm.cdf(z)
    w = np.stack([np.interp(u[:, j], model.quantile_levels, g.within_quantiles[:, j]) for j in range(k)], axis=1)
    x = g.mean + effects + w @ g.components
    return x + rng.standard_normal((n, len(g.mean))) * g.residual_sd if residual else x


def _forward_displacement(x: np.ndarray, n_points: int, dt: float) -> np.ndarray:
    """Net forward (y) displacement (N,) [m] of x (N, D): the trapezoid over the points, (T − 1)·dt long."""
    weights = np.full(n_points, 1.0 / (n_points - 1))
    weights[[0, -1]] /= 2.0
    return (np.exp(x[:, -1]) - dt) * (x[:, n_points: 2 * n_points] @ weights)


def participant_effects(model: StudyModel, n_participants: int, rng: np.random.Generator, *,
                        matched: bool = True, match_groups: bool = False, calibrated: bool = False,
                        share_conditioning: bool = False, fear_carriers: int = 0
                        ) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Per group: Δ (n_participants, D) and the endpoint offsets (n_participants, 3) [m].

    Δ_pg = ρ·Σ̄^½·u_p + √(1−ρ²)·Σ_g^½·u_pb with Σ̄ the groups' mean Σ_g and b the block of g (baseline, or the
    conditioning blocks where CS+ and CS− alternate): with ρ = ``model.coupling`` a participant keeps their own way of
    reaching from the baseline to the conditioning blocks (cross-covariance ρ²Σ̄); the endpoint offsets likewise. The
    normal draws are moment-matched over the participants (:func:`_matched_normal`): a study's people have, together,
    the model's mean and its participants' covariance in its leading directions, not by chance more or less.
    ``matched=False`` draws them independently (plain normals), as new people would come: a participant-split
    comparison needs that, since matched draws put a held-out fold's people opposite the others (docs/synth.md §4.1).

    ``match_groups`` (with ``matched``) then matches each group's effects as drawn, the sum of the shared and the
    block's part: their sample covariance becomes Σ_g along its n − 1 leading directions, and the endpoint offsets'
    sds the group's (:func:`_match_to`). Matching the two parts alone leaves their sample cross-covariance, so a
    group's people still scatter from the model by chance; this takes that out too (docs/synth.md §6). Each group
    is moved on its own, so the cross-covariance ρ²Σ̄ between groups, and CS+ and CS−'s shared block part, then hold
    only approximately.

    ``calibrated`` then moves each participant's effect, along the conditional direction Σ_g·aᵀ(a·Σ_g·aᵀ)⁻¹, so that
    the reach figures of :data:`CALIBRATED_FIGURES` of the participants' own reaches have, over the study's people,
    the between-participant sds those figures need for docs/method.md §5's sds over trials, the model's own within
    part taken off, and in CS+ and CS− the velocity at the end of each person's reach kept as drawn
    (:func:`_calibrate`); the baseline group's effects then also give docs/method.md §5b's profile
    (:func:`_calibrate_profile`): its sds at the points most off, and its mean. It draws no random number from ``rng``.

    ``fear_carriers`` k (with ``calibrated``) gives the CS+ group each participant's calibrated CS− effect instead
    of its own calibrated one, and puts the spread CS+'s duration needs beyond it on the k participants whose drawn
    CS+ effect lengthens their reach most against their CS− one, whose CS+ reach (the CS+ mean plus their CS−
    effect) is then made slower along the same path (:func:`_carry_fear`; 1 ≤ k < n_participants, 3 or more
    participants): most people's CS+ reaching is then their CS− reaching, a few are much slower under threat.
    docs/synth.md §6 says why, and that it was measured at 11 participants.

    ``share_conditioning`` gives the CS− group each participant's CS+ effect as it comes out of the steps above (the
    two alternate in the same blocks; its endpoint offsets stay its own): a person's CS+ and CS− reaches then differ
    only by the groups' means and within scores. docs/synth.md §4.9 measures what it does to the separabilities.
    """
    if fear_carriers:
        _check_fear_carriers(model, n_participants, fear_carriers, calibrated, share_conditioning)
    normal = _matched_normal if matched else (lambda n, root, rng: rng.standard_normal((n, len(root))))
    present = [name for name in GROUPS if name in model.groups]
    pooled = _sqrt_psd(np.mean([_between_x(model.groups[name]) for name in present], axis=0))
    shared, shared_end = normal(n_participants, pooled, rng), normal(n_participants, np.eye(3), rng)
    rho, rest = model.coupling, np.sqrt(1.0 - model.coupling**2)
    out = {}
    blocks: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for name in GROUPS:
        g = model.groups.get(name)
        root = _sqrt_psd(_between_x(g)) if g is not None else pooled
        # CS+ and CS− trials alternate within the same blocks: they share the participant's own part.
        block = "baseline" if name == "baseline" else "conditioning"
        if block not in blocks:
            blocks[block] = (normal(n_participants, root, rng), normal(n_participants, np.eye(3), rng))
        own, own_end = blocks[block]
        if g is not None:
            end_sd = g.endpoint.between_sd if g.endpoint is not None else np.zeros(3)
            shape, ends = rho * shared @ pooled + rest * own @ root, (rho * shared_end + rest * own_end) * end_sd
            if matched and match_groups:
                shape, ends = _match_to(shape, _between_x(g)), _match_to(ends, np.diag(end_sd**2))
            carried = fear_carriers and name == "csplus"
            if share_conditioning and name == "csminus" and "csplus" in out:
                shape = out["csplus"][0].copy()
            elif calibrated and not carried:
                shape = _calibrate(model, name, shape)
            out[name] = (shape, ends)
    if fear_carriers:
        out["csplus"] = (_carry_fear(model, out["csplus"][0], out["csminus"][0], fear_carriers), out["csplus"][1])
    return out


def _check_fear_carriers(model: StudyModel, n_participants: int, carriers: int, calibrated: bool,
                         share_conditioning: bool) -> None:
    """Refuse a ``fear_carriers`` that :func:`_carry_fear` cannot honour, naming why."""
    if not calibrated:
        raise InputError("fear_carriers carries the CS+ spread beyond the calibrated CS− effects: it needs calibrated")
    if share_conditioning:
        raise InputError("fear_carriers gives CS+ the CS− effects and share_conditioning CS− the CS+ ones: not both")
    if not {"csplus", "csminus"} <= set(model.groups):
        raise InputError("fear_carriers needs a model with CS+ and CS− groups")
    if n_participants < 3:
        raise InputError(f"fear_carriers needs 3 or more participants to give them a spread, got {n_participants}")
    if carriers < 0:
        raise InputError(f"fear_carriers must be 0 or more, got {carriers}")
    if carriers >= n_participants:
        raise InputError(f"fear_carriers must lie between 1 and {n_participants - 1} (fewer than the "
                         f"{n_participants} participants: moving everyone alike changes no spread), got {carriers}")


CALIBRATED_FIGURES = ("samples", "peak_speed", "net_x", "net_z", "highest_z")
"""The figures of docs/method.md §5 (``RECORDED_STATISTICS``) whose sds ``sample(..., calibrated=True)`` aims at:
each is a smooth enough function of a reach's x (the peak time, an arg max, is not; the net y is imposed)."""


def _reach_figures(model: StudyModel, x: np.ndarray, forward: float) -> np.ndarray:
    """:data:`CALIBRATED_FIGURES` of a reach x (D,) scaled to go ``forward`` [m], in the units of
    ``RECORDED_STATISTICS`` (samples, mm/s, mm), on its n_points profile."""
    n, dt = model.n_points, model.dt
    x = x.copy()
    x[:-1] *= forward / _forward_displacement(x[None], n, dt)[0]
    duration = np.exp(x[-1])
    v = x[: 3 * n].reshape(3, n)
    step = (duration - dt) / (n - 1)
    z = np.concatenate([[0.0], np.cumsum((v[2, 1:] + v[2, :-1]) / 2.0) * step])
    net = np.array([z[-1] if axis == 2 else np.sum((v[axis, 1:] + v[axis, :-1]) / 2.0) * step for axis in (0, 2)])
    return np.array([duration / dt, np.linalg.norm(v, axis=0).max() * 1e3, net[0] * 1e3, net[1] * 1e3,
                     max(z.max(), 0.0) * 1e3])


def _central_differences(f, x: np.ndarray, step: float = 1e-6) -> np.ndarray:
    """The Jacobian (m, D) of f: (D,) → (m,) at x, by central differences."""
    e = np.eye(len(x)) * step
    return np.stack([(f(x + e[j]) - f(x - e[j])) / (2 * step) for j in range(len(x))], axis=1)


def _figure_gradients(model: StudyModel, x: np.ndarray, forward: float,
                      step: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """Central differences of :func:`_reach_figures` at x: (m, D) with respect to x, (m,) to ``forward``."""
    grad = _central_differences(lambda y: _reach_figures(model, y, forward), x, step)
    dforward = (_reach_figures(model, x, forward + step) - _reach_figures(model, x, forward - step)) / (2 * step)
    return grad, dforward


def _reach_end(model: StudyModel, x: np.ndarray, forward: float) -> np.ndarray:
    """The velocity (3,) [m/s] at the last point of the profile of a reach x (D,) scaled to go ``forward`` [m]: of a
    person's own reach, what :func:`_draw_reaches` requires, per trial, to be under :data:`END_SPEED_LIMIT` in norm."""
    n = model.n_points
    return x[n - 1: 3 * n: n] * (forward / _forward_displacement(x[None], n, model.dt)[0])


def _within_figures(model: StudyModel, g: GroupModel, forward: float, n_draws: int = 4000) -> np.ndarray:
    """The variance (m,) of :func:`_reach_figures` over a participant's own reaches: the group's mean plus the
    within scores of :func:`draw`, forward the endpoint model's within spread, by a fixed quadrature (its own
    generator, seed 0: the study's draws are not touched)."""
    rng = np.random.default_rng(0)
    z = rng.standard_normal((n_draws, len(g.components))) @ _sqrt_psd(g.within_corr)
    u = scipy.stats.norm.cdf(z)
    w = np.stack([np.interp(u[:, j], model.quantile_levels, g.within_quantiles[:, j])
                  for j in range(len(g.components))], axis=1)
    spread = g.endpoint.within_sd[1] if g.endpoint is not None else 0.0
    forwards = forward + spread * rng.standard_normal(n_draws)
    figures = np.stack([_reach_figures(model, g.mean + row @ g.components, f) for row, f in zip(w, forwards)])
    return figures.var(axis=0, ddof=1)


MODEL_BETWEEN_FIGURES = ("highest_z",)
"""Of :data:`CALIBRATED_FIGURES`, those whose participants' part keeps, in the :data:`PROFILE_CLASS` group, the fitted
model's own sd (√(a·Σ_g·aᵀ)) rather than §5's less the within part: for the highest z that would be 30 mm of 32 in
the baseline, and the baseline profile's z sd then overshoots §5b. CS+ and CS−, which have no profile to keep, aim
at §5's (aimed, as before, at the model's own sd, CS−'s highest z sd over trials missed §5's in 3 of seeds 10–29:
the §4.10 of commit c310755, docs/synth.md §6)."""


PROFILE_CLASS = "baseline"
"""The class whose trials docs/method.md §5b's profile (``RECORDED_PROFILE_MEAN``, ``RECORDED_PROFILE_SD``) is of."""
PROFILE_SD_MARGIN = 0.10
"""``sample(..., calibrated=True)``: a point of §5b's profile whose sd over trials, as the people's own reaches and
the model's within part predict it, is off §5b's by more than this (relative) gets its people's sd moved to §5b's
less the within part, with :data:`CALIBRATED_FIGURES` (a third of :data:`kinencode.synth.embedded`'s tolerance)."""
PROFILE_SD_FLOOR = 0.03
"""[m/s] §5b's profile sds below this are not aimed at (as :data:`kinencode.synth.embedded.PROFILE_SD_FLOOR`)."""
PROFILE_SD_PASSES = 8
"""Most passes of :func:`_calibrate_profile`, each taking in the worst point of each axis still over the margin."""
PROFILE_FIGURE_SLACK = 0.1
"""A pass of :func:`_calibrate_profile` that leaves the :data:`CALIBRATED_FIGURES` off their aim by more than this
(rms over the people, relative to their sd) is not kept; of the others and the effects before the passes, the one
whose profile sds are, at their worst point, closest to §5b's is."""


def _reach_profiles(model: StudyModel, x: np.ndarray, forward: float) -> np.ndarray:
    """The profiles (N, P·3) of reaches x (N, D) scaled to go ``forward`` [m], resampled to §5b's P points over
    their duration (:func:`kinencode.signals.resample`, as :func:`kinencode.synth.generator.baseline_profile`)."""
    n = model.n_points
    scale = forward / _forward_displacement(x, n, model.dt)
    v = (x[:, : 3 * n] * scale[:, None]).reshape(len(x), 3, n).transpose(0, 2, 1)
    return signals.resample(v, len(RECORDED_PROFILE_MEAN), lengths=n).reshape(len(x), -1)


def _profile_gradients(model: StudyModel, x: np.ndarray, forward: float, step: float = 1e-6) -> np.ndarray:
    """Central differences (P·3, D) of :func:`_reach_profiles` at x (D,)."""
    e = np.eye(len(x)) * step
    return ((_reach_profiles(model, x + e, forward) - _reach_profiles(model, x - e, forward)) / (2 * step)).T


def _trial_profiles(model: StudyModel, name: str, forward: float, n_draws: int = 1000) -> tuple[np.ndarray,
                                                                                                   np.ndarray]:
    """What a recording adds to the profile of a participant's own reach (:func:`_reach_profiles` of the group's
    mean): the mean (P·3,) and variance (P·3,) over the group's reaches about it of the recorded trials' profiles
    (within scores, the endpoint model's forward spread between and within people, the recording's noise and
    thresholds, as :func:`sample` draws them), by a fixed quadrature (its own generator, seed 0)."""
    g = model.groups[name]
    rng = np.random.default_rng(0)
    x = draw(model, name, np.zeros((n_draws, len(g.mean))), rng, residual=False)
    spread = np.hypot(g.endpoint.within_sd[1], g.endpoint.between_sd[1]) if g.endpoint is not None else 0.0
    x[:, :-1] *= ((forward + spread * rng.standard_normal(n_draws)) / _forward_displacement(x, model.n_points,
                                                                                             model.dt))[:, None]
    x = x[np.linalg.norm(x[:, model.n_points - 1: 3 * model.n_points: model.n_points], axis=1) <= END_SPEED_LIMIT]
    cfg = SynthConfig()
    profiles = np.stack([signals.resample(_recorded_velocity(model, row, rng, NOISE_GAIN, cfg),
                                          len(RECORDED_PROFILE_MEAN)).ravel() for row in x])
    return profiles.mean(axis=0) - _reach_profiles(model, g.mean[None], forward)[0], profiles.var(axis=0, ddof=1)


def _figure_aims(model: StudyModel, name: str):
    """What :func:`_calibrate` aims a group at: the indices of :data:`CALIBRATED_FIGURES` §5 gives for it, its
    forward displacement [m], Σ_g, the people's sds of those figures (§5's sd over trials less the model's within
    part, :func:`_within_figures`, and the endpoint model's forward offsets' share; for
    :data:`MODEL_BETWEEN_FIGURES` in the baseline, √(a·Σ_g·aᵀ), a the gradient at the group's mean reach) and the
    function giving a
    set of effects' figures; None for a group without §5's figures."""
    g = model.groups[name]
    recorded = RECORDED_STATISTICS.get(_CLASS_OF_GROUP[name])
    if recorded is None:
        return None
    keep = [j for j, f in enumerate(CALIBRATED_FIGURES) if f in recorded]
    if not keep:
        return None
    forward = float(g.endpoint.mean[1]) if g.endpoint is not None else float(
        _forward_displacement(g.mean[None], model.n_points, model.dt)[0])
    grad, dforward = _figure_gradients(model, g.mean, forward)
    a, dforward = grad[keep], dforward[keep]
    sigma = _between_x(g)
    within = _within_figures(model, g, forward)[keep]
    if g.endpoint is not None:
        within = within + dforward**2 * g.endpoint.between_sd[1] ** 2
    sd = np.array([recorded[CALIBRATED_FIGURES[j]][1] for j in keep], np.float64)
    target_sd = np.sqrt(np.clip(sd**2 - within, 0.0, None))
    for i, j in enumerate(keep):
        if CALIBRATED_FIGURES[j] in MODEL_BETWEEN_FIGURES and _CLASS_OF_GROUP[name] == PROFILE_CLASS:
            target_sd[i] = np.sqrt(a[i] @ sigma @ a[i])

    def figures(x: np.ndarray) -> np.ndarray:
        return np.stack([_reach_figures(model, g.mean + row, forward) for row in x])[:, keep]

    return keep, forward, sigma, target_sd, figures


def _calibrate(model: StudyModel, name: str, shape: np.ndarray, rounds: int = 3) -> np.ndarray:
    """``shape`` (n, D), one group's participant effects, moved so that the :data:`CALIBRATED_FIGURES` of each
    participant's own reach (the group's mean plus their effect) have, over the study's people, the sd D: §5's sd
    over trials less the model's within part (:func:`_within_figures`) and the endpoint model's forward offsets'
    share (for :data:`MODEL_BETWEEN_FIGURES` in the baseline, √(a·Σ_g·aᵀ), a the gradient at the group's mean reach).
    Each figure as drawn is scaled about its mean over the people to that sd; each participant is then moved along
    Σ_g·aᵀ(a·Σ_g·aᵀ)⁻¹, a their own gradient, in a few Newton rounds. In CS+ and CS−, a also holds the velocity at
    the end of the person's own reach (:func:`_reach_end`), kept as drawn: without it a move could make a person's
    reaches not stop (docs/synth.md §6). Each step is halved, up to 12 times, until it brings the person closer to
    their aims (the figures' misses in units of their aimed sds and the end velocity's in
    :data:`END_SPEED_LIMIT`, one norm); a person no halving brings closer stays where they are for that round. A
    figure §5 does not give, or a group without §5's figures, is left as drawn. The baseline group is then moved for
    §5b's profile (:func:`_calibrate_profile`, with neither the hold nor the halving: in every draw of docs/synth.md
    §4.9 and §4.10, seeds 0–49, the baseline's reaches stop)."""
    aims = _figure_aims(model, name) if len(shape) >= 3 else None
    if aims is None:
        return shape
    keep, forward, sigma, target_sd, figures = aims
    g = model.groups[name]
    now = figures(shape)
    spread = now.std(axis=0, ddof=1)
    wanted = now.mean(axis=0) + (now - now.mean(axis=0)) * np.divide(target_sd, spread, out=np.ones_like(spread),
                                                                      where=spread > 0)
    profiled = _CLASS_OF_GROUP[name] == PROFILE_CLASS
    scale = np.concatenate([np.maximum(target_sd, 1e-12), [] if profiled else np.full(3, END_SPEED_LIMIT)])

    def have(effect: np.ndarray) -> np.ndarray:
        x = g.mean + effect
        return np.concatenate([figures(effect[None])[0], [] if profiled else _reach_end(model, x, forward)])

    goal = np.concatenate([wanted, np.empty((len(shape), 0)) if profiled else
                           np.stack([_reach_end(model, g.mean + row, forward) for row in shape])], axis=1)
    out = shape.copy()
    for _ in range(rounds):
        for p in range(len(out)):
            a_p = _central_differences(have, out[p])
            miss = goal[p] - have(out[p])
            step = miss @ np.linalg.pinv(a_p @ sigma @ a_p.T) @ a_p @ sigma
            for _ in range(12):
                if np.linalg.norm((goal[p] - have(out[p] + step)) / scale) < np.linalg.norm(miss / scale):
                    out[p] += step
                    break
                step /= 2.0
    if not profiled:
        return out
    return _calibrate_profile(model, name, out, forward, sigma, keep, figures, wanted, rounds)


def _calibrate_profile(model: StudyModel, name: str, shape: np.ndarray, forward: float, sigma: np.ndarray,
                       keep: list[int], figures, wanted: np.ndarray, rounds: int) -> np.ndarray:
    """``shape`` (n, D), the group's effects with :data:`CALIBRATED_FIGURES` calibrated (to ``wanted``), moved so
    that its trials' profile has §5b's sds and mean: the points of §5b's profile whose sd (the people's own reaches'
    and :func:`_trial_profiles`' within variance) is off §5b's by more than :data:`PROFILE_SD_MARGIN` get the
    people's sd §5b's less the within part, in the same Newton rounds as the figures (which keep ``wanted``), the
    worst point of each axis per pass, for at most :data:`PROFILE_SD_PASSES` passes (the pass kept is chosen as
    :data:`PROFILE_FIGURE_SLACK` says); then one shift common to the people, along Σ_g·Jᵀ(J·Σ_g·Jᵀ)⁺ (J the
    profile's gradient at the people's mean), puts their own reaches' mean profile at §5b's mean less what the
    recording adds (:func:`_trial_profiles`)."""
    g = model.groups[name]
    bias, within = _trial_profiles(model, name, forward)
    recorded_sd = RECORDED_PROFILE_SD.ravel()
    out = shape.copy()
    points: list[int] = []
    best, best_off = out, np.inf
    for step in range(PROFILE_SD_PASSES + 1):
        now = _reach_profiles(model, g.mean + out, forward)
        spread = now.std(axis=0, ddof=1)
        off = np.where(recorded_sd >= PROFILE_SD_FLOOR,
                       np.abs(np.sqrt(spread**2 + within) / np.maximum(recorded_sd, 1e-12) - 1.0), 0.0).reshape(-1, 3)
        miss = np.sqrt(np.mean((figures(out) - wanted) ** 2, axis=0)) / wanted.std(axis=0, ddof=1)
        if (step == 0 or np.max(miss) <= PROFILE_FIGURE_SLACK) and off.max() < best_off:
            best, best_off = out.copy(), off.max()
        # The worst point of each axis (neighbouring points move together: aiming at each would over-determine);
        # a point the move puts over the margin is taken in the next pass.
        new = [int(np.argmax(off[:, k])) * 3 + k for k in range(3) if off[:, k].max() > PROFILE_SD_MARGIN]
        new = [q for q in new if q not in points]
        if not new or step == PROFILE_SD_PASSES:
            break
        points += new
        target = np.sqrt(np.clip(recorded_sd[points] ** 2 - within[points], 0.0, None))
        centre = now[:, points].mean(axis=0)
        aim = centre + (now[:, points] - centre) * np.divide(target, spread[points], out=np.ones(len(points)),
                                                             where=spread[points] > 0)
        goal = np.concatenate([wanted, aim], axis=1)
        for _ in range(rounds):
            for p in range(len(out)):
                x = g.mean + out[p]
                a_p = np.concatenate([_figure_gradients(model, x, forward)[0][keep],
                                      _profile_gradients(model, x, forward)[points]])
                have = np.concatenate([figures(out[p: p + 1])[0], _reach_profiles(model, x[None], forward)[0, points]])
                out[p] += (goal[p] - have) @ np.linalg.pinv(a_p @ sigma @ a_p.T, rcond=1e-10) @ a_p @ sigma
    out = best
    aim = RECORDED_PROFILE_MEAN.ravel() - bias
    for _ in range(rounds):
        jac = _profile_gradients(model, g.mean + out.mean(axis=0), forward)
        miss = aim - _reach_profiles(model, g.mean + out, forward).mean(axis=0)
        out += miss @ np.linalg.pinv(jac @ sigma @ jac.T, rcond=1e-10, hermitian=True) @ jac @ sigma
    return out


def _carry_fear(model: StudyModel, drawn: np.ndarray, csminus: np.ndarray, carriers: int) -> np.ndarray:
    """CS+ effects (n, D) for ``sample(..., fear_carriers=carriers)``: each participant's CS− effect ``csminus``
    (calibrated), and the spread of CS+'s duration that §5 needs beyond what the CS− effects give it (the sd
    :func:`_calibrate` aims at) carried by ``carriers`` participants alone: those whose ``drawn`` CS+ effect
    lengthens their reach most against their CS− one. Their CS+ reach (the CS+ mean plus their CS− effect) is made
    slower along the same path: one common step on the log duration alone, found by bisection (with k > 1 the
    people's sd need not grow monotonically with the step; the bisection finds a step that gives the aim). Their
    velocity profile keeps its shape and, scaled to the same forward distance, its speeds (the end's too) fall in the
    ratio of the duration less one sample; their path (net x, net z, highest z) is kept. If the CS− effects already
    give CS+'s duration sd, nobody is moved. (The first form moved the carrier's figures one by one; on seeds 10–29
    it drew no study on 2 and took CS+'s figures far off on 2 more: docs/synth.md §6.)"""
    keep, _, _, target_sd, figures = _figure_aims(model, "csplus")  # §5 gives CS+'s figures
    i = [CALIBRATED_FIGURES[j] for j in keep].index("samples")
    samples = figures(csminus)[:, i]
    who = np.argsort(-(figures(drawn)[:, i] - samples))[:carriers]
    out = csminus.copy()
    if samples.std(ddof=1) >= target_sd[i]:
        return out

    def sd_at(step: float) -> float:
        values = samples.copy()
        values[who] *= np.exp(step)  # the duration is exp of the last coordinate
        return float(values.std(ddof=1))

    low, high = 0.0, 0.1
    while sd_at(high) < target_sd[i]:  # the carriers' duration grows without bound: this ends
        low, high = high, 2.0 * high
    for _ in range(60):
        middle = (low + high) / 2.0
        low, high = (middle, high) if sd_at(middle) < target_sd[i] else (low, middle)
    out[who, -1] += high
    return out


def _match_to(effects: np.ndarray, cov: np.ndarray) -> np.ndarray:
    """``effects`` (n, d) centred, and moved as little as possible (a symmetric, Löwdin, orthonormalisation) so that
    their sample covariance is ``cov`` along its n − 1 leading eigenvectors; the other directions are kept."""
    n = len(effects)
    centred = effects - effects.mean(axis=0)
    vals, vecs = np.linalg.eigh((cov + cov.T) / 2.0)
    order = np.argsort(vals)[::-1]
    vals, vecs = vals[order], vecs[:, order]
    r = min(n - 1, int(np.sum(vals > 1e-12 * max(vals[0], 1e-300))))
    if r < 1:
        return centred
    a = centred @ vecs
    lead = a[:, :r] / np.sqrt(vals[:r])
    gram_vals, gram_vecs = np.linalg.eigh(lead.T @ lead / (n - 1))
    if gram_vals.min() <= 1e-12:  # the draws do not span the leading directions (never for normal draws)
        return centred
    a[:, :r] = lead @ (gram_vecs / np.sqrt(gram_vals)) @ gram_vecs.T * np.sqrt(vals[:r])
    return a @ vecs.T


def _matched_normal(n: int, root: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """n standard normal rows u (n, d), moment-matched for ``u @ root`` (root symmetric, d × d): centred over the
    rows, and with an identity sample covariance along root's n − 1 leading eigenvectors (the rest rescaled)."""
    z = rng.standard_normal((n, len(root)))
    if n < 2:
        return z
    vals, vecs = np.linalg.eigh(root)
    vecs = vecs[:, np.argsort(vals)[::-1]]
    a = (z - z.mean(axis=0)) @ vecs
    r = min(n - 1, len(root))
    q, _ = np.linalg.qr(a[:, :r])  # orthonormal columns in the span of the centred ones: still centred
    a[:, :r] = q * np.sqrt(n - 1)
    a[:, r:] *= np.sqrt(n / (n - 1))
    return a @ vecs.T


def _draw_reaches(model: StudyModel, group: str, effects: np.ndarray, target: np.ndarray | None,
                  rng: np.random.Generator, *, rounds: int = 100) -> np.ndarray:
    """x (N, D) without the residual; with ``target`` (N,) [m], each reach's velocity is scaled so that it goes
    that far forward (its shape and duration kept). A reach still faster than :data:`END_SPEED_LIMIT` at its last
    point did not end where its recording would, and is drawn again."""
    x = np.empty((len(effects), 3 * model.n_points + 1))
    todo = np.arange(len(effects))
    for _ in range(rounds):
        if len(todo) == 0:
            return x
        x[todo] = draw(model, group, effects[todo], rng, residual=False)
        if target is not None:
            x[todo, :-1] *= (target[todo] / _forward_displacement(x[todo], model.n_points, model.dt))[:, None]
        last = x[todo][:, model.n_points - 1: 3 * model.n_points: model.n_points]
        todo = todo[np.linalg.norm(last, axis=1) > END_SPEED_LIMIT]
    raise InputError(f"group {group}: {len(todo)} reach(es) still moving faster than {END_SPEED_LIMIT} m/s at their "
                     f"end after {rounds} draws: the model does not describe reaches that stop")


def _profile_to_samples(x: np.ndarray, n_points: int, n_samples: int) -> np.ndarray:
    """The profile of x (n_points per axis over the duration) at each of n_samples samples (cubic), (n_samples, 3)."""
    knots = np.linspace(0.0, n_samples - 1.0, n_points)
    profile = x[: 3 * n_points].reshape(3, n_points).T
    return scipy.interpolate.CubicSpline(knots, profile, axis=0)(np.arange(n_samples))


def _recorded_velocity(model: StudyModel, x: np.ndarray, rng: np.random.Generator, noise_gain: float,
                       cfg: SynthConfig) -> np.ndarray:
    """The velocity (T, 3) [m/s] a recording of the reach x (D,) keeps: its profile at its duration's samples, the
    recording's noise, and the samples between the start and end thresholds."""
    n = max(4, int(round(np.exp(x[-1]) / model.dt)))
    velocity = _profile_to_samples(x, model.n_points, n) + recording_noise(n, rng, gain=noise_gain)
    # A recording starts where the speed first exceeds the start threshold and ends after it last exceeds
    # the end one.
    speed = np.linalg.norm(velocity, axis=1)
    moving = np.flatnonzero(speed > cfg.start_threshold)
    first = int(moving[0]) if len(moving) else 0
    last = n - 1 - int(np.argmax(speed[::-1] > cfg.end_threshold)) if np.any(speed > cfg.end_threshold) else n - 1
    return velocity[first: max(last, first + 3) + 1]


def sample(model: StudyModel, n_participants: int | None = None,
           trials_per_group: int | Mapping[str, int] | None = None,
           seed: int = 0, *, noise_gain: float = NOISE_GAIN, matched: bool = True,
           match_groups: bool = False, calibrated: bool = False, share_conditioning: bool = False,
           fear_carriers: int = 0) -> TrialSet:
    """A study drawn from ``model``: the design of :mod:`kinencode.synth.design`, velocities [m/s], positions [m].

    ``trials_per_group``: trials kept per group in total (a mapping by group name, or one count for each; default:
    the model's counts, scaled to ``n_participants``). Each trial's profile is interpolated to its duration
    (round(exp(log duration) / dt) samples), gets the recording's noise (:func:`recording_noise` times
    ``noise_gain``) and is integrated from :data:`kinencode.lab.START_POSITION`. The same seed gives the same study.
    ``matched``: participants moment-matched over the study (the default) or drawn independently; ``match_groups``:
    each group's effects matched as a whole (:func:`participant_effects`); ``calibrated``: each group's effects then
    give §5's sds of the :data:`CALIBRATED_FIGURES`, and the baseline's §5b's profile mean and sds
    (:func:`participant_effects`; off by default, and off gives the same study as before it existed);
    ``share_conditioning``: CS− trials get the participant's CS+ effect (:func:`participant_effects`; off by default);
    ``fear_carriers`` (with ``calibrated``): CS+ trials get the participant's CS− effect, CS+'s extra duration spread
    carried by that many participants, made slower along their path (:func:`participant_effects`; 0 by default).
    """
    with one_blas_thread:
        return _sample(model, n_participants, trials_per_group, seed, noise_gain, matched, match_groups, calibrated,
                       share_conditioning, fear_carriers)


def _sample(model: StudyModel, n_participants: int | None, trials_per_group: int | Mapping[str, int] | None,
            seed: int, noise_gain: float, matched: bool = True, match_groups: bool = False,
            calibrated: bool = False, share_conditioning: bool = False, fear_carriers: int = 0) -> TrialSet:
    people = model.n_participants if n_participants is None else int(n_participants)
    if people < 1:
        raise InputError(f"a study needs at least one participant, got {people}")
    if trials_per_group is None:
        counts = {g: max(1, round(m.n_trials * people / model.n_participants)) for g, m in model.groups.items()}
    elif isinstance(trials_per_group, Mapping):
        counts = {g: int(c) for g, c in trials_per_group.items()}
    else:
        counts = {g: int(trials_per_group) for g in model.groups}
    for g, c in counts.items():
        if g not in model.groups and c > 0:
            raise InputError(f"the model has no group {g!r} (it has {', '.join(model.groups)})")
        capacity = design.PER_PARTICIPANT[_CLASS_OF_GROUP[g]] * people
        if not 0 <= c <= capacity:
            raise InputError(f"{c} {g} trials: the design gives {capacity} for {people} participant(s)")
    rng = np.random.default_rng(seed)
    effects = participant_effects(model, people, rng, matched=matched, match_groups=match_groups, calibrated=calibrated,
                                  share_conditioning=share_conditioning, fear_carriers=fear_carriers)
    rows = [(i, meta) for i in range(people) for meta in design.schedule(design.feared_colour(i), rng)]
    classes = np.array([design.class_of_metadata(meta) for _, meta in rows])
    keep = design.keep_counts(classes, {_CLASS_OF_GROUP[g]: counts.get(g, 0) for g in GROUPS}, rng)
    xs = np.empty((len(rows), 3 * model.n_points + 1))
    for name, g in model.groups.items():
        idx = np.flatnonzero(keep & (classes == _CLASS_OF_GROUP[name]))
        who = np.array([rows[j][0] for j in idx], dtype=int)
        shape, end_offset = effects[name]
        target = None
        if g.endpoint is not None:
            ends = g.endpoint.mean + end_offset[who] + g.endpoint.within_sd * rng.standard_normal((len(idx), 3))
            target = ends[:, 1]
        xs[idx] = _draw_reaches(model, name, shape[who], target, rng)
    cfg = SynthConfig()
    trials = []
    for j in np.flatnonzero(keep):
        i, meta = rows[j]
        velocity = _recorded_velocity(model, xs[j], rng, noise_gain, cfg)
        name = design.participant_name(i)
        trials.append(Trial.from_velocity(f"{name}_T{meta['trial_number']:03d}", name, design.label_of(meta), model.dt,
                                          velocity, lab.START_POSITION, participant_feared=design.feared_colour(i),
                                          **meta))
    return TrialSet(trials, name=f"sampled study (seed {seed})")


def _arrays(model: StudyModel) -> dict[str, np.ndarray]:
    out: dict[str, np.ndarray] = {
        "format_version": np.array(FORMAT_VERSION), "fingerprint": np.array(model.fingerprint),
        "source": np.array(model.source), "dt": np.array(float(model.dt)), "coupling": np.array(float(model.coupling)),
        "n_points": np.array(int(model.n_points)), "quantile_levels": np.asarray(model.quantile_levels, np.float64),
        "layout": np.array("vx[0:N], vy[N:2N], vz[2N:3N], log(duration s)"), "dt_units": np.array("s"),
    }
    for name, g in model.groups.items():
        for key in _GROUP_KEYS:
            out[f"{name}_{key}"] = np.asarray(getattr(g, key), np.float64)
        if g.endpoint is not None:
            for key in _ENDPOINT_KEYS:
                out[f"{name}_endpoint_{key}"] = np.asarray(getattr(g.endpoint, key), np.float64)
        out[f"{name}_n_trials"] = np.array(int(g.n_trials))
        out[f"{name}_n_participants"] = np.array(int(g.n_participants))
    return out


def _checksum(arrays: Mapping[str, np.ndarray]) -> str:
    h = hashlib.sha256()
    for key in sorted(k for k in arrays if k != "checksum"):
        a = np.asarray(arrays[key])
        h.update(f"{key}|{a.dtype.str}|{a.shape}|".encode())
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


def save(model: StudyModel, path: str | Path) -> Path:
    """Write ``model`` as one .npz (written to a temporary file renamed into place); returns the path."""
    arrays = _arrays(model)
    arrays["checksum"] = np.array(_checksum(arrays))
    with atomic_write(path, "wb") as f:
        np.savez_compressed(f, **arrays)
    return Path(path)


def _read(path: Path) -> dict[str, np.ndarray]:
    try:
        with np.load(path, allow_pickle=False) as f:
            return {k: f[k] for k in f.files}
    except FileNotFoundError:
        raise InputError(f"{path}: no such study model") from None
    except (OSError, ValueError) as e:
        raise InputError(f"{path}: not a study model (.npz): {e}") from None


def _from_arrays(a: Mapping[str, np.ndarray], path: Path, *, dt: float, coupling: float, fingerprint: str,
                 source: str, endpoints: Mapping[str, Endpoint] | None = None) -> StudyModel:
    try:
        n_points = int(a["n_points"])
        levels = np.asarray(a["quantile_levels"], np.float64)
    except KeyError as e:
        raise InputError(f"{path}: study model without {e.args[0]}") from None
    d = 3 * n_points + 1
    groups = {}
    for name in GROUPS:
        if f"{name}_mean" not in a:
            continue
        try:
            arrays = {key: np.asarray(a[f"{name}_{key}"], np.float64) for key in _GROUP_KEYS}
            n_trials, n_people = int(a[f"{name}_n_trials"]), int(a[f"{name}_n_participants"])
        except KeyError as e:
            raise InputError(f"{path}: group {name} has no {e.args[0]}") from None
        k = len(arrays["components"])
        want = {"mean": (d,), "components": (k, d), "within_quantiles": (len(levels), k), "within_corr": (k, k),
                "between_cov": (k, k), "residual_sd": (d,)}
        for key, shape in want.items():
            if arrays[key].shape != shape:
                raise InputError(f"{path}: {name}_{key} has shape {arrays[key].shape}, expected {shape}")
            if not np.all(np.isfinite(arrays[key])):
                raise InputError(f"{path}: {name}_{key} is not finite")
        endpoint = None
        if f"{name}_endpoint_mean" in a:
            try:
                ends = {key: np.asarray(a[f"{name}_endpoint_{key}"], np.float64).reshape(3) for key in _ENDPOINT_KEYS}
            except (KeyError, ValueError) as e:
                raise InputError(f"{path}: group {name}'s endpoint statistics are incomplete: {e}") from None
            endpoint = Endpoint(**ends)
        elif endpoints is not None and name in endpoints:
            endpoint = endpoints[name]
        groups[name] = GroupModel(**arrays, n_trials=n_trials, n_participants=n_people, endpoint=endpoint)
    if not groups:
        raise InputError(f"{path}: a study model needs at least one of the groups {', '.join(GROUPS)}")
    if not (np.all(np.diff(levels) > 0) and levels[0] == 0.0 and levels[-1] == 1.0):
        raise InputError(f"{path}: quantile_levels must rise from 0 to 1")
    return StudyModel(groups, levels, n_points, dt, coupling, fingerprint, source)


def load(path: str | Path, *, fingerprint: str | None = None) -> StudyModel:
    """A model written by :func:`save`; checks its format version, checksum and shapes, and, when given, that it
    was fitted to the data of ``fingerprint`` (:meth:`kinencode.trials.TrialSet.fingerprint`)."""
    path = Path(path)
    a = _read(path)
    if "format_version" not in a:
        raise InputError(f"{path}: no format_version: not a kinencode study model (a model in the shared layout "
                         f"is read with kinencode.synth.model.read_layout)")
    if int(a["format_version"]) != FORMAT_VERSION:
        raise InputError(f"{path}: study model format {int(a['format_version'])}, this kinencode reads "
                         f"{FORMAT_VERSION}")
    if "checksum" not in a or str(a["checksum"]) != _checksum(a):
        raise InputError(f"{path}: the study model's checksum does not match its arrays (a damaged file)")
    model = _from_arrays(a, path, dt=float(a["dt"]), coupling=float(a["coupling"]), fingerprint=str(a["fingerprint"]),
                         source=str(a["source"]))
    if fingerprint is not None and model.fingerprint != fingerprint:
        raise InputError(f"{path}: fitted to data {model.fingerprint[:12]}…, not to {fingerprint[:12]}…")
    return model


def recorded_endpoints(within_sd: tuple[float, float, float] = SynthConfig.endpoint_within_sd) -> dict[str, Endpoint]:
    """The original recordings' endpoints per group (docs/method.md §5's net displacements), for the shared model:
    ``within_sd`` [m] per axis is the synthetic study's; the participants' sd is the rest of §5's sd."""
    out = {}
    for cls, (mean, sd) in RECORDED_NET_DISPLACEMENT.items():
        within = np.asarray(within_sd, np.float64)
        out[design.GROUP_OF_CLASS[cls]] = Endpoint(np.asarray(mean, np.float64),
                                                   np.sqrt(np.clip(np.square(sd) - within**2, 0.0, None)), within)
    return out


def read_layout(path: str | Path, *, dt: float = 0.01, coupling: float = DEFAULT_COUPLING,
                endpoints: Mapping[str, Endpoint] | None = None, source: str = "") -> StudyModel:
    """A model in the shared layout (``../shared/data/recordings_model.npz``: no version, no fingerprint).

    Its fingerprint is the file's SHA-256 (the fitting data are not available); ``dt`` [s], ``coupling`` and the
    groups' ``endpoints`` are what the file does not state.
    """
    path = Path(path)
    return _from_arrays(_read(path), path, dt=dt, coupling=coupling, fingerprint=sha256(path),
                        source=source or f"read from {path.name}", endpoints=endpoints)
