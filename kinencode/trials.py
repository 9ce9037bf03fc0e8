"""The data model: one wrist movement (:class:`Trial`) and a labelled collection of them (:class:`TrialSet`).

Arrays are SI (m, m/s, s). A set stacks its trials to a common horizon with zero-padded velocity and held
position, the form every numerical routine of the library takes.
"""

from __future__ import annotations

import dataclasses
import hashlib
from collections.abc import Callable, Iterable, Iterator, Sequence
from typing import Any

import numpy as np

from kinencode import signals
from kinencode.errors import InputError

__all__ = ["CONTRASTS", "CONTROL_OF", "DEFAULT_CONTRAST", "Contrast", "Trial", "TrialSet"]


@dataclasses.dataclass(frozen=True)
class Trial:
    """One wrist movement: positions [m] and velocities [m/s], both (T, 3), sampled every ``dt`` [s].

    ``label`` is 1 (encodes the information), 0 (does not) or None (unknown). ``metadata`` holds anything
    constant over the trial (phase, condition, trial number, target, ...).
    """

    id: str
    participant: str
    label: int | None
    dt: float
    position: np.ndarray
    velocity: np.ndarray
    metadata: dict[str, Any] = dataclasses.field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in ("velocity", "position"):
            arr = np.asarray(getattr(self, name), dtype=np.float64)
            if arr.ndim != 2 or arr.shape[1] != 3:
                raise InputError(f"trial {self.id}: {name} must be (T, 3), got {arr.shape}")
            if not np.all(np.isfinite(arr)):
                frame = int(np.flatnonzero(~np.isfinite(arr).all(axis=1))[0])
                raise InputError(f"trial {self.id}: {name} is not finite at frame {frame}")
            object.__setattr__(self, name, arr)
        if self.position.shape != self.velocity.shape:
            raise InputError(f"trial {self.id}: position {self.position.shape} and velocity {self.velocity.shape} "
                             "differ")
        if len(self.velocity) == 0:
            raise InputError(f"trial {self.id}: empty trial (no samples)")
        if self.label not in (0, 1, None):
            raise InputError(f"trial {self.id}: label must be 1, 0 or empty, got {self.label!r}")
        if not self.dt > 0:
            raise InputError(f"trial {self.id}: sampling time must be positive, got {self.dt}")

    @classmethod
    def from_position(cls, id: str, participant: str, label: int | None, dt: float, position: np.ndarray,
                      **metadata: Any) -> Trial:
        """A trial from positions [m]; velocities follow by eq. (1)."""
        p = np.asarray(position, dtype=np.float64)
        return cls(id, participant, label, dt, p, signals.differentiate(p, dt), metadata)

    @classmethod
    def from_velocity(cls, id: str, participant: str, label: int | None, dt: float, velocity: np.ndarray,
                      p0: Sequence[float] = (0.0, 0.0, 0.0), **metadata: Any) -> Trial:
        """A trial from velocities [m/s]; positions integrated by eq. (1) from ``p0`` [m]."""
        v = np.asarray(velocity, dtype=np.float64)
        return cls(id, participant, label, dt, signals.integrate(v, np.asarray(p0, np.float64), dt), v, metadata)

    @property
    def n_samples(self) -> int:
        """Number of samples T."""
        return len(self.velocity)

    @property
    def duration(self) -> float:
        """Duration [s]."""
        return self.n_samples * self.dt

    def replace(self, **changes: Any) -> Trial:
        """A copy with some fields changed."""
        return dataclasses.replace(self, **changes)


@dataclasses.dataclass(frozen=True)
class Contrast:
    """Which trials count as encoding (label 1) and which as not (label 0), chosen from trial metadata.

    A trial matching neither predicate is left out of the contrast.
    """

    name: str
    encodes: Callable[[Trial], bool]
    does_not: Callable[[Trial], bool]
    description: str = ""


def _phase(t: Trial) -> str:
    return str(t.metadata.get("phase", "")).lower()


def _cs(t: Trial) -> str:
    return str(t.metadata.get("condition", "")).upper()


CONTRASTS: dict[str, Contrast] = {
    c.name: c
    for c in (
        Contrast("cs+_vs_baseline", lambda t: _phase(t) != "baseline" and _cs(t) == "CS+",
                 lambda t: _phase(t) == "baseline",
                 "the paper's contrast: CS+ (feared cube) trials against all baseline trials"),
        Contrast("cs+_vs_cs-", lambda t: _phase(t) != "baseline" and _cs(t) == "CS+",
                 lambda t: _phase(t) != "baseline" and _cs(t) == "CS-",
                 "the threat alone: CS+ against CS- trials of the same phases"),
        Contrast("cs-_vs_baseline", lambda t: _phase(t) != "baseline" and _cs(t) == "CS-",
                 lambda t: _phase(t) == "baseline",
                 "the control: CS- against baseline, i.e. the phase (practice) without the threat"),
    )
}
DEFAULT_CONTRAST = "cs+_vs_baseline"
# The control that tells whether a classifier of a contrast learned the threat or the phase.
CONTROL_OF = {"cs+_vs_baseline": "cs-_vs_baseline", "cs+_vs_cs-": "cs-_vs_baseline"}


class TrialSet(Sequence[Trial]):
    """An ordered collection of trials with the same sampling time."""

    def __init__(self, trials: Iterable[Trial], *, name: str = "") -> None:
        self.trials: list[Trial] = list(trials)
        self.name = name
        dts = {round(t.dt, 12) for t in self.trials}
        if len(dts) > 1:
            raise InputError(f"{name or 'trial set'}: trials have different sampling times {sorted(dts)}")
        ids = [t.id for t in self.trials]
        if len(set(ids)) != len(ids):
            dup = next(i for i in ids if ids.count(i) > 1)
            raise InputError(f"{name or 'trial set'}: trial id {dup!r} appears twice")

    def __len__(self) -> int:
        return len(self.trials)

    def __getitem__(self, i):  # type: ignore[override]
        if isinstance(i, slice):
            return TrialSet(self.trials[i], name=self.name)
        return self.trials[i]

    def __iter__(self) -> Iterator[Trial]:
        return iter(self.trials)

    def __repr__(self) -> str:
        counts = {lab: int(np.sum(self.labels == lab)) for lab in (1, 0, -1)}
        return (f"TrialSet({self.name!r}, n={len(self)}, encodes={counts[1]}, does_not={counts[0]}, "
                f"unknown={counts[-1]})")

    @property
    def dt(self) -> float:
        """Sampling time [s]."""
        if not self.trials:
            raise InputError(f"{self.name or 'trial set'} is empty")
        return self.trials[0].dt

    @property
    def ids(self) -> list[str]:
        """Trial ids in order."""
        return [t.id for t in self.trials]

    @property
    def participants(self) -> np.ndarray:
        """Participant of each trial."""
        return np.array([t.participant for t in self.trials], dtype=object)

    @property
    def labels(self) -> np.ndarray:
        """Labels as int: 1, 0, or -1 for unknown."""
        return np.array([-1 if t.label is None else t.label for t in self.trials], dtype=np.int64)

    @property
    def lengths(self) -> np.ndarray:
        """Number of samples of each trial."""
        return np.array([t.n_samples for t in self.trials], dtype=np.int64)

    def horizon(self) -> int:
        """The longest trial's number of samples."""
        return int(self.lengths.max()) if self.trials else 0

    def velocities(self, horizon: int | None = None) -> np.ndarray:
        """(N, H, 3) velocities [m/s], zero-padded (or cut) to ``horizon`` samples."""
        return signals.pad_stack([t.velocity for t in self.trials], self.horizon() if horizon is None else horizon)

    def positions(self, horizon: int | None = None) -> np.ndarray:
        """(N, H, 3) positions [m], the last position held to ``horizon`` samples."""
        h = self.horizon() if horizon is None else horizon
        out = np.empty((len(self), h, 3))
        for i, t in enumerate(self.trials):
            n = min(h, t.n_samples)
            out[i, :n] = t.position[:n]
            out[i, n:] = t.position[n - 1]
        return out

    def subset(self, mask_or_indices: np.ndarray | Sequence[int], *, name: str | None = None) -> TrialSet:
        """The trials selected by a boolean mask or a list of indices."""
        idx = np.asarray(mask_or_indices)
        if idx.dtype == bool:
            idx = np.flatnonzero(idx)
        return TrialSet([self.trials[int(i)] for i in idx], name=self.name if name is None else name)

    def by_id(self, trial_id: str) -> Trial:
        """The trial with this id (an InputError lists a few ids when missing)."""
        for t in self.trials:
            if t.id == trial_id:
                return t
        raise InputError(f"{self.name or 'trial set'}: no trial {trial_id!r} (ids are e.g. {', '.join(self.ids[:5])})")

    def partition(self, e_des: int = 1) -> tuple[TrialSet, TrialSet]:
        """(D_e, D_not_e): trials whose label equals ``e_des`` and those labelled the other way; unknown dropped."""
        lab = self.labels
        return (self.subset(lab == e_des, name=f"{self.name}[e={e_des}]"),
                self.subset(lab == 1 - e_des, name=f"{self.name}[e!={e_des}]"))

    def labelled(self) -> TrialSet:
        """Only the trials with a known label."""
        return self.subset(self.labels >= 0)

    def with_contrast(self, contrast: str | Contrast) -> TrialSet:
        """The trials that take part in ``contrast``, relabelled by it (1 encodes, 0 does not)."""
        c = CONTRASTS[contrast] if isinstance(contrast, str) else contrast
        kept = []
        for t in self.trials:
            if c.encodes(t):
                kept.append(t.replace(label=1))
            elif c.does_not(t):
                kept.append(t.replace(label=0))
        if not kept:
            raise InputError(f"{self.name or 'trial set'}: no trial matches contrast {c.name!r} "
                             "(needs phase/condition metadata)")
        return TrialSet(kept, name=f"{self.name}:{c.name}")

    def contrast_of_labels(self) -> str:
        """The name of the contrast this set's own labels follow, or "labels" when they follow none of CONTRASTS."""
        # A missing condition reads as empty (baseline trials have none once written to CSV).
        if self.has_metadata("phase"):
            lab = self.labelled()
            for name, c in CONTRASTS.items():
                if all((t.label == 1 and c.encodes(t)) or (t.label == 0 and c.does_not(t)) for t in lab):
                    return name
        return "labels"

    def has_metadata(self, key: str) -> bool:
        """Whether every trial carries metadata ``key``."""
        return bool(self.trials) and all(key in t.metadata for t in self.trials)

    def split_random(self, validation_fraction: float = 0.3, *, seed: int = 0) -> tuple[TrialSet, TrialSet]:
        """(train, validation): each trial goes to validation with probability ``validation_fraction``.

        As in the reference implementation; both parts are guaranteed non-empty for sets of two or more.
        """
        rng = np.random.default_rng(seed)
        to_val = rng.random(len(self)) < validation_fraction
        if len(self) >= 2 and (to_val.all() or not to_val.any()):
            to_val[rng.integers(len(self))] = not to_val.all()
        return self.subset(~to_val, name=f"{self.name}/train"), self.subset(to_val, name=f"{self.name}/validation")

    def split_by_participant(self, validation_fraction: float = 0.3, *, seed: int = 0) -> tuple[TrialSet, TrialSet]:
        """(train, validation) with whole participants held out (at least one on each side)."""
        people = sorted(set(self.participants.tolist()))
        if len(people) < 2:
            raise InputError(f"{self.name or 'trial set'}: a split by participant needs two participants, "
                             f"has {len(people)}")
        rng = np.random.default_rng(seed)
        n_val = int(np.clip(round(validation_fraction * len(people)), 1, len(people) - 1))
        held = set(rng.permutation(people)[:n_val].tolist())
        to_val = np.array([p in held for p in self.participants])
        return self.subset(~to_val, name=f"{self.name}/train"), self.subset(to_val, name=f"{self.name}/validation")

    def fingerprint(self) -> str:
        """A SHA-256 of ids, labels and samples: the same data gives the same fingerprint."""
        h = hashlib.sha256()
        for t in self.trials:
            h.update(f"{t.id}|{t.participant}|{t.label}|{t.dt!r}|".encode())
            h.update(np.ascontiguousarray(t.velocity).tobytes())
            h.update(np.ascontiguousarray(t.position[:1]).tobytes())
        return h.hexdigest()

    def concat(self, other: TrialSet) -> TrialSet:
        """Both sets' trials, this one's first."""
        return TrialSet(self.trials + other.trials, name=self.name)
