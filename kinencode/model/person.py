"""The person encoder (``kinencode train --encoder person``): ε̂ reading a movement against the person's own neutral
reaches.

Its inputs are ε̂'s (:meth:`kinencode.model.encoder.Encoder.features`: 60 resampled velocities [m/s]) minus the
person's neutral mean: the mean features of their label-0 trials where the study labels them, else of all their
reaches. It is trained as ε̂ is (:func:`kinencode.model.encoder.train_encoder`), on those centred features; a training
trial of label 0 is centred on the mean of the person's *other* neutral reaches, as a new person's movement is
centred on reaches other than itself.

Centring subtracts one constant vector per person, and ε̂'s first layer standardises its features
(``(f − mean) / std``), so the person encoder read for one person is an ordinary :class:`Encoder` whose standardising
mean is shifted by the person's neutral mean (:meth:`PersonEncoder.for_person`). Every method, the w̃ table and the
online schemes therefore run on it unchanged: a bundle trained with it judges a movement with the encoder read for
that movement's person (:meth:`kinencode.model.bundle.Bundle.for_person`), and the population's neutral mean (the
mean over the training people's) stands for a person it has no reaches of.

The paper's population ε̂ models an observer who sees one clip of a stranger; this one an observer who knows the
actor's ordinary reach.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from kinencode.errors import InputError
from kinencode.model.encoder import Encoder, EncoderConfig, EncoderReport, train_encoder
from kinencode.trials import TrialSet

__all__ = ["KINDS", "SIGN_FLIPS", "PersonEncoder", "neutral_mask", "neutral_offsets", "train_person_encoder"]

SIGN_FLIPS = 8
"""Copies of the training people with their centred features' signs flipped at random that the person encoder
trains on beside them (:func:`kinencode.model.encoder._sign_flipped`, docs/person.md)."""
KINDS = ("population", "person")
"""The encoders ``kinencode train --encoder`` offers: the paper's ε̂, and this module's."""


def neutral_mask(trials: TrialSet) -> np.ndarray:
    """(N,) bool: the trials a person's reading is centred on: their label-0 trials, or all their reaches for a
    person with none labelled 0."""
    labels, who = trials.labels, trials.participants
    mask = labels == 0
    for p in set(who.tolist()):
        mine = who == p
        if not mask[mine].any():
            mask[mine] = True
    return mask


def neutral_offsets(features: np.ndarray, trials: TrialSet) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Per trial (N, F), the mean features of the person's neutral reaches other than the trial itself (a person with
    a single neutral reach: that reach), and per participant the mean over all of them."""
    mask, who = neutral_mask(trials), trials.participants
    per_trial = np.empty_like(features)
    means: dict[str, np.ndarray] = {}
    for p in sorted(set(who.tolist())):
        mine, ref = who == p, (who == p) & mask
        total, n = features[ref].sum(axis=0), int(ref.sum())
        means[p] = total / n
        per_trial[mine] = means[p]
        if n > 1:
            own = np.flatnonzero(ref)
            per_trial[own] = (total[None] - features[own]) / (n - 1)
    return per_trial, means


@dataclasses.dataclass
class PersonEncoder:
    """The centred network as an :class:`Encoder` (features minus a person's neutral mean), the training people's
    neutral means (participant → (F,) features) and the population's (their mean)."""

    centred: Encoder
    references: dict[str, np.ndarray]
    population: np.ndarray

    def for_person(self, offset: np.ndarray) -> Encoder:
        """ε̂ read against a person whose neutral mean features are ``offset`` (F,): an ordinary Encoder."""
        c = self.centred
        return Encoder(c.config, c.mean + np.asarray(offset, np.float64), c.std, c.net)

    def offset_of(self, velocities: np.ndarray, lengths: np.ndarray | None = None) -> np.ndarray:
        """The neutral mean features of a person's neutral reaches (N, T, 3) [m/s] (N ≥ 1)."""
        v = np.asarray(velocities, np.float64)
        if v.ndim != 3 or len(v) == 0:
            raise InputError("the person encoder needs at least one neutral reach of the person, (N, T, 3)")
        return self.centred.features(v, lengths).mean(axis=0)

    def reading(self, participant: str | None = None, neutral: np.ndarray | None = None,
                lengths: np.ndarray | None = None) -> Encoder:
        """ε̂ for one person: from their neutral reaches when given, else a training person's stored mean, else the
        population's."""
        if neutral is not None:
            return self.for_person(self.offset_of(neutral, lengths))
        return self.for_person(self.references.get(participant, self.population))

    @property
    def default(self) -> Encoder:
        """The reading against the population's neutral mean (a person it knows nothing of)."""
        return self.for_person(self.population)

    def state(self) -> dict[str, np.ndarray]:
        """The per-person means as plain arrays (the bundle's ``person.npz``; the network is ``encoder.npz``)."""
        people = sorted(self.references)
        return {"participants": np.array(people, dtype=str), "population": self.population,
                "offsets": np.stack([self.references[p] for p in people]) if people else np.zeros((0, 0))}

    @classmethod
    def from_state(cls, default: Encoder, d: dict[str, np.ndarray]) -> PersonEncoder:
        """The person encoder from the bundle's default reading (``encoder.npz``) and :meth:`state`'s arrays."""
        population = np.asarray(d["population"], np.float64)
        if population.shape != default.mean.shape:
            raise InputError(f"person encoder: population mean of shape {population.shape}, the encoder has "
                             f"{default.mean.shape}")
        centred = Encoder(default.config, default.mean - population, default.std, default.net)
        refs = {str(p): np.asarray(o, np.float64) for p, o in zip(d["participants"], d["offsets"])}
        return cls(centred, refs, population)

    def accuracy_report(self, trials: TrialSet, clip: float = 0.9) -> dict[str, float]:
        """:func:`kinencode.model.encoder.accuracy_report`'s figures with each trial read against its person's
        other neutral reaches in ``trials``."""
        from kinencode.model.encoder import scores

        labelled = trials.labelled()
        return scores(self.predict_people(labelled), labelled.labels, clip)

    def predict_people(self, trials: TrialSet) -> np.ndarray:
        """ε̂ of each trial read against its person's other neutral reaches in ``trials`` (leave one out), (N,)."""
        feats = self.centred.features(trials.velocities(), trials.lengths)
        offsets, _ = neutral_offsets(feats, trials)
        c = self.centred
        return c.from_first_layer(c.first_layer(feats - offsets))


def train_person_encoder(fit: TrialSet, config: EncoderConfig = EncoderConfig(), *, progress: bool = True,
                         select: TrialSet | None = None,
                         workers: int | None = None) -> tuple[PersonEncoder, EncoderReport]:
    """Train the person encoder as :func:`train_encoder` trains ε̂ (its repetitions in up to ``workers``
    processes), on features centred per person (module docstring); the training people's neutral means are kept."""
    data = fit.labelled()
    both = TrialSet(list(data) + list(select.labelled()), name=data.name) if select is not None else data
    feats = Encoder.untrained(config).features(both.velocities())
    per_trial, means = neutral_offsets(feats, both)
    offsets = {tid: per_trial[k] for k, tid in enumerate(both.ids)}
    centred, report = train_encoder(data, config, progress=progress, select=select, offsets=offsets,
                                    sign_flips=SIGN_FLIPS, workers=workers)
    fitted = sorted(set(data.participants.tolist()))
    references = {p: means[p] for p in fitted}
    population = np.mean([references[p] for p in fitted], axis=0)
    return PersonEncoder(centred, references, population), report


def curve_counts(person: PersonEncoder, trials: TrialSet, *, draws: int = 20, seed: int = 0,
                 most: int | None = None) -> dict[str, list[list[int]]]:
    """How many neutral reaches a new person needs: for k = 1 … (their neutral reaches − 1), ``draws`` random
    choices of k of them as the person's reading, every other labelled trial of theirs classified at 0.5. Per
    participant, per k: [hits, encoding trials, correct rejections, neutral trials] summed over the draws."""
    feats = person.centred.features(trials.velocities(), trials.lengths)
    labels, who = trials.labels, trials.participants
    rng = np.random.default_rng(seed)
    c = person.centred
    out: dict[str, list[list[int]]] = {}
    for p in sorted(set(who.tolist())):
        mine = np.flatnonzero(who == p)
        neutral = mine[labels[mine] == 0]
        top = len(neutral) - 1 if most is None else min(most, len(neutral) - 1)
        rows = []
        for k in range(1, top + 1):
            hits = pos = rej = neg = 0
            for _ in range(draws):
                ref = rng.choice(neutral, size=k, replace=False)
                rest = np.setdiff1d(mine, ref)
                said = c.from_first_layer(c.first_layer(feats[rest] - feats[ref].mean(axis=0))) > 0.5
                lab = labels[rest]
                hits, pos = hits + int(said[lab == 1].sum()), pos + int((lab == 1).sum())
                rej, neg = rej + int((~said[lab == 0]).sum()), neg + int((lab == 0).sum())
            rows.append([hits, pos, rej, neg])
        out[p] = rows
    return out


def curve(counts: Sequence[dict[str, list[list[int]]]]) -> list[dict[str, float]]:
    """Balanced accuracy against the number k of neutral reaches given, pooled over every participant who has k + 1
    or more: [{k, balanced_accuracy, participants}]."""
    merged = {p: rows for c in counts for p, rows in c.items()}
    top = max((len(r) for r in merged.values()), default=0)
    out = []
    for k in range(1, top + 1):
        rows = np.array([r[k - 1] for r in merged.values() if len(r) >= k], dtype=np.float64)
        hits, pos, rej, neg = rows.sum(axis=0)
        out.append({"k": k, "balanced_accuracy": float(0.5 * (hits / pos + rej / neg)), "participants": len(rows)})
    return out
