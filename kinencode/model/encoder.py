"""ε̂: the classifier that approximates the encoding function ε (paper Sec. III-A, step (i)).

Inputs: the wrist velocity [m/s] resampled to ``n_points`` per axis over the movement's own duration (cubic),
flattened axis by axis to ``3 * n_points`` values and standardised with the training set's mean and sd. One hidden
layer of ReLU units with dropout, a sigmoid output: ε̂(v) ∈ [0, 1], 1 meaning "encodes".
:meth:`Encoder.first_layer` is affine in the features (the w̃ table relies on it); :meth:`Encoder.from_first_layer`
finishes the pass.

Protocol: ``repetitions`` trainings (Adam, binary cross-entropy, early stopping on a held-out loss, the best epoch
restored; side by side, one process per core and one torch thread each, so the result does not depend on the
cores: :func:`kinencode._parallel.map_isolated`), the one with the best balanced accuracy at 0.5 on its held-out
trials kept (ties: the lower loss). With
``select`` (:func:`train_encoder`) every repetition trains on the given trials and stops and is chosen on the select
split, stopping at its best balanced accuracy (a network that does not carry over to new people has its lowest
select loss at the first epochs, before it learned anything: docs/method.md §1c); without it, the paper's random
70/30 splits, stopping on the validation loss (docs/method.md §2–3). Clipping: > ``clip`` encodes,
< 1 − ``clip`` does not, undecided otherwise.
"""

from __future__ import annotations

import dataclasses
from typing import Literal

import numpy as np
import torch
from torch import nn
from tqdm.auto import tqdm

from kinencode import signals
from kinencode._parallel import map_isolated
from kinencode.errors import InputError
from kinencode.model.decision import SUCCESS_THRESHOLD
from kinencode.trials import TrialSet

__all__ = ["Encoder", "EncoderConfig", "EncoderReport", "accuracy_report", "train_encoder"]




@dataclasses.dataclass(frozen=True)
class EncoderConfig:
    """Settings of ε̂ and of its training protocol.

    Args:
        n_points: resampled points per axis (the paper: 20, so 60 inputs).
        hidden: ReLU units of the hidden layer (200).
        dropout: dropout probability after the hidden layer during training (0.2).
        lr: Adam learning rate (1e-3).
        batch_size: mini-batch size (10).
        max_epochs: epochs at most per repetition (300).
        patience: epochs without a better validation loss before stopping; the best epoch is restored.
        repetitions: independent splits and trainings; the best on its validation split is kept (5).
        validation_fraction: share of trials (or participants) held out for validation (0.3).
        split: "trial" (each trial to validation with probability 0.3, as the reference) or "participant".
        clip: clipping threshold: > clip encodes, < 1 - clip does not, undecided in between (0.9).
        seed: seed of the splits, the initial weights and the shuffling.
    """

    n_points: int = 20
    hidden: int = 200
    dropout: float = 0.2
    lr: float = 1e-3
    batch_size: int = 10
    max_epochs: int = 300
    patience: int = 20
    repetitions: int = 5
    validation_fraction: float = 0.3
    split: Literal["trial", "participant"] = "trial"
    clip: float = 0.9
    seed: int = 0

    def __post_init__(self) -> None:
        if self.split not in ("trial", "participant"):
            raise InputError(f"EncoderConfig.split must be 'trial' or 'participant', got {self.split!r}")
        if not 0.5 <= self.clip < 1.0:
            raise InputError(f"EncoderConfig.clip must be in [0.5, 1), got {self.clip}")
        if not 0.0 < self.validation_fraction < 1.0:
            raise InputError(f"EncoderConfig.validation_fraction must be in (0, 1), got {self.validation_fraction}")
        for name in ("n_points", "hidden", "batch_size", "max_epochs", "patience", "repetitions"):
            if getattr(self, name) < 1:
                raise InputError(f"EncoderConfig.{name} must be >= 1, got {getattr(self, name)}")

    @property
    def n_inputs(self) -> int:
        """Number of network inputs (3 axes × n_points)."""
        return 3 * self.n_points


class _Net(nn.Module):
    def __init__(self, n_inputs: int, hidden: int, dropout: float) -> None:
        super().__init__()
        self.first = nn.Linear(n_inputs, hidden)
        self.drop = nn.Dropout(dropout)
        self.out = nn.Linear(hidden, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Logits (before the sigmoid) of standardised features."""
        return self.out(self.drop(torch.relu(self.first(x)))).squeeze(-1)


_PARAMS = ("first.weight", "first.bias", "out.weight", "out.bias")


class Encoder:
    """A trained ε̂: feature map, standardisation and network, evaluated in float64."""

    def __init__(self, config: EncoderConfig, mean: np.ndarray, std: np.ndarray, net: nn.Module) -> None:
        self.config = config
        self.mean = np.asarray(mean, dtype=np.float64)
        self.std = np.asarray(std, dtype=np.float64)
        self.net = net.double().eval()
        # Standardisation folded into the first layer: pre = f @ W' + b', still affine in the features.
        w = self.net.first.weight.detach().numpy()
        self._w1 = (w / self.std[None, :]).T.copy()
        self._b1 = self.net.first.bias.detach().numpy() - self._w1.T @ self.mean
        self._w2 = self.net.out.weight.detach().numpy()[0].copy()
        self._b2 = float(self.net.out.bias.detach().numpy()[0])

    def features(self, velocities: np.ndarray, lengths: np.ndarray | int | None = None) -> np.ndarray:
        """Raw inputs: (N, T, 3) velocities [m/s] -> (N, 3·n_points), each axis resampled over its own duration.

        ``lengths`` are the unpadded lengths (one int: the same for all); by default
        :func:`kinencode.signals.signal_length`.
        A (T, 3) signal gives a (3·n_points,) vector.
        """
        v = np.asarray(velocities, dtype=np.float64)
        single = v.ndim == 2
        vs = v[None] if single else v
        r = signals.resample(vs, self.config.n_points, lengths=lengths, kind="cubic")  # (N, n, 3)
        f = np.ascontiguousarray(r.transpose(0, 2, 1)).reshape(len(vs), -1)
        return f[0] if single else f

    def features_by_axis(self, velocities: np.ndarray) -> np.ndarray:
        """:meth:`features` of signals given axis by axis, (N, 3, d) [m/s], each resampled over all its d samples:
        (N, 3·n_points), as one matrix product (the w̃ table's many signals over one blend duration)."""
        v = np.asarray(velocities, dtype=np.float64)
        n, axes, d = v.shape
        m = signals.resampling_matrix(d, self.config.n_points, "cubic")
        return (v.reshape(n * axes, d) @ m.T).reshape(n, axes * self.config.n_points)

    def first_layer(self, features: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Standardisation + first Linear: (..., 3·n_points) -> (..., hidden) pre-activations, affine in the features.

        ``out``: an array to write them into (no temporaries; the w̃ table's rows go straight into one array)."""
        out = np.matmul(np.asarray(features, dtype=np.float64), self._w1, out=out)
        out += self._b1
        return out

    def from_first_layer(self, pre: np.ndarray) -> np.ndarray:
        """ReLU -> output Linear -> sigmoid in eval mode (no dropout): (..., hidden) -> (...) probabilities."""
        logits = np.maximum(np.asarray(pre, dtype=np.float64), 0.0) @ self._w2 + self._b2
        return sigmoid(logits)

    @property
    def first_affine(self) -> tuple[np.ndarray, np.ndarray]:
        """(W, b) of :meth:`first_layer`, standardisation folded in: ``pre = features @ W + b``, W of shape
        (3·n_points, hidden)."""
        return self._w1, self._b1

    @property
    def head(self) -> tuple[np.ndarray, float]:
        """(w, b) of the output layer: ε̂ = sigmoid(w · relu(pre) + b) for first-layer pre-activations ``pre``."""
        return self._w2, self._b2

    def predict(self, velocities: np.ndarray, lengths: np.ndarray | None = None) -> np.ndarray | float:
        """ε̂ of velocities [m/s]: (N, T, 3) -> (N,) probabilities, (T, 3) -> float."""
        out = self.from_first_layer(self.first_layer(self.features(velocities, lengths)))
        return float(out) if np.ndim(out) == 0 else out

    @classmethod
    def untrained(cls, config: EncoderConfig) -> Encoder:
        """An encoder with fresh weights and no standardisation: for its :meth:`features` alone."""
        return cls(config, np.zeros(config.n_inputs), np.ones(config.n_inputs),
                   _Net(config.n_inputs, config.hidden, config.dropout))

    def state_dict(self) -> dict[str, np.ndarray]:
        """Weights and standardisation as plain float64 arrays (for the bundle)."""
        d = {"mean": self.mean.copy(), "std": self.std.copy()}
        for k, v in self.net.state_dict().items():
            d[k] = v.detach().numpy().astype(np.float64).copy()
        return d

    @classmethod
    def from_state_dict(cls, d: dict[str, np.ndarray], config: EncoderConfig) -> Encoder:
        """The encoder saved by :meth:`state_dict`; a shape mismatch with ``config`` raises a ValueError."""
        n_in, h = config.n_inputs, config.hidden
        expected = {"mean": (n_in,), "std": (n_in,), "first.weight": (h, n_in), "first.bias": (h,),
                    "out.weight": (1, h), "out.bias": (1,)}
        for k, shape in expected.items():
            if k not in d:
                raise InputError(f"encoder weights: missing {k!r} (has {', '.join(sorted(d))})")
            if tuple(np.shape(d[k])) != shape:
                raise InputError(f"encoder weights: {k} has shape {tuple(np.shape(d[k]))}, the config needs {shape}")
        net = _Net(n_in, h, config.dropout).double()
        net.load_state_dict({k: torch.as_tensor(np.asarray(d[k], dtype=np.float64)) for k in _PARAMS})
        return cls(config, d["mean"], d["std"], net)


def sigmoid(x: np.ndarray) -> np.ndarray:
    """The logistic function, computed without overflow."""
    x = np.asarray(x, dtype=np.float64)
    e = np.exp(-np.abs(x))
    return np.where(x >= 0, 1.0 / (1.0 + e), e / (1.0 + e))


@dataclasses.dataclass
class EncoderReport:
    """How the kept network does on its validation split, and what every repetition did.

    The accuracies are fractions in [0, 1]: at 0.5 per class, after clipping per class (a trial counts as right
    only if its output is beyond the clip on the right side), and the share of undecided outputs.
    ``repetitions`` holds, per repetition, its validation figures (:func:`accuracy_report` keys plus
    ``val_loss``, ``epochs``, ``best_epoch``); ``train_loss`` / ``val_loss`` are the kept run's per-epoch curves.
    """

    accuracy_encoding: float
    accuracy_not_encoding: float
    clipped_accuracy_encoding: float
    clipped_accuracy_not_encoding: float
    undecided_rate: float
    accuracy: float
    kept_repetition: int
    repetitions: list[dict[str, float]]
    train_loss: list[float]
    val_loss: list[float]
    n_train: int
    n_validation: int
    train_ids: list[str]
    validation_ids: list[str]

    @property
    def mean_accuracy(self) -> float:
        """Mean over repetitions of the validation accuracy at 0.5 (the separability figure of docs/method.md §5)."""
        return float(np.mean([r["accuracy"] for r in self.repetitions]))

    @property
    def sd_accuracy(self) -> float:
        """Sd over repetitions of the validation accuracy at 0.5."""
        return float(np.std([r["accuracy"] for r in self.repetitions]))


def check_two_classes(trials: TrialSet, what: str) -> None:
    """An InputError naming the set unless ``trials`` holds labelled trials of both classes."""
    labels = trials.labels
    labels = labels[labels >= 0]
    name = trials.name or "trial set"
    if len(labels) == 0:
        raise InputError(f"{name}: {what} has no labelled trial; the encoder needs trials labelled 1 and 0")
    present = set(np.unique(labels).tolist())
    if present != {0, 1}:
        only = present.pop()
        kind = "1 (encodes)" if only == 1 else "0 (does not encode)"
        raise InputError(f"{name}: {what} has only class {kind} ({len(labels)} trials); the encoder needs both classes")


def _scores(p: np.ndarray, y: np.ndarray, clip: float) -> dict[str, float]:
    pos, neg = y == 1, y == 0
    undecided = (p >= 1.0 - clip) & (p <= clip)

    def frac(mask: np.ndarray, of: np.ndarray) -> float:
        return float(mask[of].mean()) if of.any() else float("nan")

    return {
        "accuracy": float(((p > SUCCESS_THRESHOLD) == pos).mean()),
        "accuracy_encoding": frac(p > SUCCESS_THRESHOLD, pos),
        "accuracy_not_encoding": frac(p <= SUCCESS_THRESHOLD, neg),
        "clipped_accuracy_encoding": frac(p > clip, pos),
        "clipped_accuracy_not_encoding": frac(p < 1.0 - clip, neg),
        "undecided_rate": float(undecided.mean()),
        "n_encoding": int(pos.sum()),
        "n_not_encoding": int(neg.sum()),
    }


def scores(p: np.ndarray, y: np.ndarray, clip: float = 0.9) -> dict[str, float]:
    """:func:`accuracy_report`'s figures of outputs ``p`` (N,) in [0, 1] against labels ``y`` (N,) in {0, 1}."""
    return _scores(np.asarray(p, np.float64), np.asarray(y), clip)


def accuracy_report(encoder: Encoder, trials: TrialSet, clip: float = 0.9) -> dict[str, float]:
    """Per-class accuracy at 0.5 and after clipping, undecided rate and overall accuracy on a labelled set."""
    labelled = trials.labelled()
    if len(labelled) == 0:
        raise InputError(f"{trials.name or 'trial set'}: no labelled trial to score")
    p = np.atleast_1d(encoder.predict(labelled.velocities()))
    return _scores(p, labelled.labels, clip)


def _balanced(decided: np.ndarray, y: np.ndarray) -> float:
    """Balanced accuracy of decisions (N,) bool against labels (N,) in {0, 1}."""
    return 0.5 * (float(decided[y == 1].mean()) + float((~decided[y == 0]).mean()))


@dataclasses.dataclass(frozen=True)
class _Repetition:
    """One repetition's work, as :func:`_train_repetition` takes it in a worker process: standardised features and
    labels of its training and held-out trials, the settings, its seed and what its early stopping watches."""

    x_tr: np.ndarray
    y_tr: np.ndarray
    x_va: np.ndarray
    y_va: np.ndarray
    config: EncoderConfig
    seed: int
    stop_on: str


def _train_repetition(job: _Repetition) -> tuple[dict[str, np.ndarray], list[float], list[float], int]:
    """:func:`_train_one` of one repetition, its best net's weights returned as arrays (they cross processes)."""
    net, tc, vc, best_epoch = _train_one(job.x_tr, job.y_tr, job.x_va, job.y_va, job.config, job.seed, job.stop_on)
    return {k: v.numpy() for k, v in net.state_dict().items()}, tc, vc, best_epoch


def _train_one(x_tr: np.ndarray, y_tr: np.ndarray, x_va: np.ndarray, y_va: np.ndarray, config: EncoderConfig,
               seed: int, stop_on: str = "loss") -> tuple[_Net, list[float], list[float], int]:
    """One repetition: Adam on BCE with early stopping on the held-out loss (``stop_on="loss"``) or balanced
    accuracy at 0.5 (``"balanced"``, ties by the loss); returns the best epoch's net."""
    torch.manual_seed(seed)
    gen = torch.Generator().manual_seed(seed)
    net = _Net(x_tr.shape[1], config.hidden, config.dropout)
    opt = torch.optim.Adam(net.parameters(), lr=config.lr)
    loss_fn = nn.BCEWithLogitsLoss()
    xt, yt = torch.as_tensor(x_tr, dtype=torch.float32), torch.as_tensor(y_tr, dtype=torch.float32)
    xv, yv = torch.as_tensor(x_va, dtype=torch.float32), torch.as_tensor(y_va, dtype=torch.float32)
    best, best_epoch, best_state = float("inf"), 0, None
    train_curve: list[float] = []
    val_curve: list[float] = []
    for epoch in range(config.max_epochs):
        net.train()
        order = torch.randperm(len(xt), generator=gen)
        total = 0.0
        for start in range(0, len(xt), config.batch_size):
            idx = order[start:start + config.batch_size]
            opt.zero_grad()
            loss = loss_fn(net(xt[idx]), yt[idx])
            loss.backward()
            opt.step()
            total += loss.item() * len(idx)
        net.eval()
        with torch.no_grad():
            logits = net(xv)
            val = float(loss_fn(logits, yv))
        train_curve.append(total / len(xt))
        val_curve.append(val)
        key = val if stop_on == "loss" else -_balanced(logits.numpy() > 0.0, y_va) + 1e-9 * val
        if key < best:
            best, best_epoch = key, epoch
            best_state = {k: v.clone() for k, v in net.state_dict().items()}
        if epoch - best_epoch >= config.patience:
            break
    assert best_state is not None
    net.load_state_dict(best_state)
    return net, train_curve, val_curve, best_epoch


def _draw_splits(data: TrialSet, n_select: int | None, config: EncoderConfig) -> list[tuple[int, TrialSet, TrialSet]]:
    """Each repetition's (seed, training, held-out) trials: with a select split (its ``n_select`` trials last in
    ``data``) every repetition trains on the rest and holds it out; else the paper's random splits. Every split is
    drawn and checked before the first epoch, so that a set too small to split fails at once."""
    splits = []
    for rep in range(config.repetitions):
        split_seed = config.seed * 1000 + rep
        if n_select is not None:
            n_fit = len(data) - n_select
            splits.append((split_seed, data.subset(np.arange(n_fit)), data.subset(np.arange(n_fit, len(data)))))
            continue
        if config.split == "trial":
            train, val = data.split_random(config.validation_fraction, seed=split_seed)
        else:
            train, val = data.split_by_participant(config.validation_fraction, seed=split_seed)
        check_two_classes(train, f"the training split of repetition {rep}")
        check_two_classes(val, f"the validation split of repetition {rep}")
        splits.append((split_seed, train, val))
    return splits


def _train_repetitions(jobs: list[_Repetition], workers: int | None,
                       progress: bool) -> list[tuple[dict[str, np.ndarray], list[float], list[float], int]]:
    """Every repetition, side by side in up to ``workers`` processes (0: one after another here, torch's threads),
    with a progress bar over them."""
    with tqdm(total=len(jobs), desc="encoder", unit="rep", disable=not progress) as bar:
        if workers == 0:
            trained = []
            for job in jobs:
                trained.append(_train_repetition(job))
                bar.update()
            return trained
        return map_isolated(_train_repetition, jobs, workers=workers, on_result=lambda _k: bar.update(),
                            names=[f"encoder repetition {rep}" for rep in range(len(jobs))])


def _sign_flipped(x: np.ndarray, y: np.ndarray, who: np.ndarray, copies: int,
                  seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Features x (N, F) and labels y, and ``copies`` more of them in which every person's features have their signs
    flipped at random, one sign per person and feature and copy (seeded by ``seed``). The person encoder's features
    are centred on each person's neutral reaches, so a flip turns a departure from them about them.

    The person encoder reads a movement against the person's neutral reaches. Where each person departs from those
    in a direction of their own, a few training people's directions say little about a new person's:
    the flipped copies show the network people who depart from their neutral reaches along other directions, and
    it learns to read how far a movement departs more than which way (docs/person.md)."""
    if copies <= 0:
        return x, y
    rng = np.random.default_rng([int(seed), 34])
    people, row = np.unique(who, return_inverse=True)
    xs, ys = [x], [y]
    for _ in range(copies):
        signs = rng.choice(np.array([-1.0, 1.0]), size=(len(people), x.shape[1]))
        xs.append(x * signs[row])
        ys.append(y)
    return np.concatenate(xs), np.concatenate(ys)


def _repetitions(feats: np.ndarray, y: np.ndarray, who: np.ndarray, splits: list, standardised: list,
                 config: EncoderConfig, stop_on: str, sign_flips: int) -> list[_Repetition]:
    """Each repetition's work: its training trials (with their sign-flipped copies, flipped as given, for the person
    encoder about each person's neutral reaches, then standardised) and its held-out ones."""
    jobs = []
    for (split_seed, _, _), (tr, va, mean, std) in zip(splits, standardised):
        x_tr, y_tr = _sign_flipped(feats[tr], y[tr], who[tr], sign_flips, split_seed)
        jobs.append(_Repetition((x_tr - mean) / std, y_tr, (feats[va] - mean) / std, y[va], config, split_seed,
                                stop_on))
    return jobs


def train_encoder(trials: TrialSet, config: EncoderConfig = EncoderConfig(), *, progress: bool = True,
                  select: TrialSet | None = None,
                  offsets: dict[str, np.ndarray] | None = None, sign_flips: int = 0,
                  workers: int | None = None) -> tuple[Encoder, EncoderReport]:
    """Train ε̂ on the labelled trials of ``trials``; the best repetition is returned.

    Without ``select``, the paper's protocol (random validation splits of ``trials``). With ``select``, every
    repetition trains on all of ``trials`` (its own seed) and early-stops and is chosen on ``select`` only.
    ``offsets`` (trial id → features) are subtracted from each trial's features first (the person encoder,
    :mod:`kinencode.model.person`); None leaves ε̂'s inputs as they are. ``sign_flips`` adds each repetition's
    training trials again that many times, each copy with the sign of every feature (after ``offsets``, before the
    standardisation, whose mean and sd are the unflipped trials') flipped at random per person
    (:func:`_sign_flipped`); 0, ε̂'s protocol, adds none. The held-out trials are never flipped.

    The repetitions train in up to ``workers`` processes, one torch thread each (default: the cores, capped by
    ``KINENCODE_WORKERS``; any count gives the same network). ``workers=0`` trains them one after another in this
    process on torch's own threads: the path before issue 33, kept as the benchmark's baseline.
    """
    data = trials.labelled()
    check_two_classes(data, "the set")
    if select is not None:
        chosen = select.labelled()
        check_two_classes(chosen, "the select split")
        data = TrialSet(list(data) + list(chosen), name=data.name)
    velocities = data.velocities()
    y_all = data.labels.astype(np.float64)
    probe = Encoder(config, np.zeros(config.n_inputs), np.ones(config.n_inputs),
                    _Net(config.n_inputs, config.hidden, config.dropout))
    feats = probe.features(velocities)
    if offsets is not None:
        feats = feats - np.stack([offsets[tid] for tid in data.ids])
    splits = _draw_splits(data, len(chosen) if select is not None else None, config)
    index = {tid: i for i, tid in enumerate(data.ids)}
    standardised = []
    for _, train, val in splits:
        tr = np.array([index[t] for t in train.ids])
        va = np.array([index[t] for t in val.ids])
        mean = feats[tr].mean(axis=0)
        std = feats[tr].std(axis=0)
        std = np.where(std > 1e-12, std, 1.0)
        standardised.append((tr, va, mean, std))
    jobs = _repetitions(feats, y_all, data.participants, splits, standardised, config,
                        "loss" if select is None else "balanced", sign_flips)
    trained = _train_repetitions(jobs, workers, progress)

    runs = []
    for rep, ((_, train, val), (_, va, mean, std), (weights, tc, vc, best_epoch)) in enumerate(
            zip(splits, standardised, trained)):
        net = _Net(config.n_inputs, config.hidden, config.dropout)
        net.load_state_dict({k: torch.from_numpy(w) for k, w in weights.items()})
        net.eval()
        enc = Encoder(config, mean, std, net)
        p = enc.from_first_layer(enc.first_layer(feats[va]))
        scores = _scores(p, data.labels[va], config.clip)
        scores.update(val_loss=vc[best_epoch], epochs=len(vc), best_epoch=best_epoch)
        balanced = 0.5 * (scores["accuracy_encoding"] + scores["accuracy_not_encoding"])
        runs.append((balanced, -vc[best_epoch], rep, enc, scores, tc, vc, train.ids, val.ids))

    _, _, kept, enc, scores, tc, vc, train_ids, val_ids = max(runs, key=lambda r: (r[0], r[1]))
    report = EncoderReport(
        accuracy_encoding=scores["accuracy_encoding"],
        accuracy_not_encoding=scores["accuracy_not_encoding"],
        clipped_accuracy_encoding=scores["clipped_accuracy_encoding"],
        clipped_accuracy_not_encoding=scores["clipped_accuracy_not_encoding"],
        undecided_rate=scores["undecided_rate"],
        accuracy=scores["accuracy"],
        kept_repetition=kept,
        repetitions=[r[4] for r in sorted(runs, key=lambda r: r[2])],
        train_loss=tc,
        val_loss=vc,
        n_train=len(train_ids),
        n_validation=len(val_ids),
        train_ids=list(train_ids),
        validation_ids=list(val_ids),
    )
    return enc, report
