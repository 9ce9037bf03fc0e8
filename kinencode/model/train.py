"""train_bundle: ε̂, both w̃ tables, the reference pools and the correctors trained on a study's training split
(:func:`split_study`'s three splits, or the paper's protocol), as one :class:`~kinencode.model.bundle.Bundle`."""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import datetime
import threading
import time
from collections.abc import Callable, Iterable
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numpy as np
from tqdm.auto import tqdm

import kinencode
from kinencode._parallel import cancel_shared, shared_workers
from kinencode._threads import one_blas_thread
from kinencode.alter import retime
from kinencode.alter.registry import METHODS
from kinencode.alter.retime import CANDIDATES
from kinencode.corrector import CorrectorConfig
from kinencode.corrector.jobs import CorrectorJob, train_jobs
from kinencode.errors import InputError
from kinencode.model.blending import C_GRID, w_table
from kinencode.model.bundle import FORMAT_VERSION, Bundle
from kinencode.model.decision import SUCCESS_THRESHOLD, score
from kinencode.model.encoder import (
    Encoder,
    EncoderConfig,
    EncoderReport,
    accuracy_report,
    check_two_classes,
    train_encoder,
)
from kinencode.model.person import KINDS, PersonEncoder, train_person_encoder
from kinencode.model.plausibility import HumanRanges
from kinencode.trials import CONTROL_OF, TrialSet

__all__ = ["SPLITS", "Split", "selection_trials", "split_study", "train_bundle"]

MIN_HORIZON = 200
"""Signals are zero-padded to at least 200 samples, as in the reference implementation."""


SMOOTH_TRAINING: dict[str, Any] = {"episodes": 400, "select_every": 32}
"""How the smooth correctors' training differs from the paper corrector's config: fewer episodes (two of them must
fit in the bundle's time budget), selection every 32 episodes."""
USABLE_TARGET = {1: 0.80, 0: 0.70}
"""The usable rate the smooth corrector of each e_des is timed to reach on its selection trials (docs/corrector.md)."""


SPLITS = ("auto", "participant", "trial", "paper")
"""Protocols of `kinencode train --split`: three splits (train fits, select chooses, test only reports) by
participant, or by trial, or ``auto`` (by participant when the study has :data:`MIN_PARTICIPANTS` or more); and
``paper``, the paper's (5 random 70/30 splits by trial, the held-out trials both choose and report)."""
SPLIT_FRACTIONS = (0.6, 0.2, 0.2)
"""Shares of participants (or trials) in train, select and test."""
MIN_PARTICIPANTS = 6
"""Fewest participants for the three splits to be by participant under ``auto``."""


@dataclasses.dataclass(frozen=True)
class Split:
    """Which trials fit (train), choose (select) and only report (test), by id; ``protocol`` names the rule."""

    protocol: str
    train: tuple[str, ...]
    select: tuple[str, ...]
    test: tuple[str, ...]

    def to_manifest(self, study: TrialSet) -> dict[str, Any]:
        """The manifest's record of the split: protocol, counts and, by participant, who is where."""
        who = dict(zip(study.ids, study.participants.tolist()))
        return {"protocol": self.protocol, "n_train": len(self.train), "n_select": len(self.select),
                "n_test": len(self.test),
                **{f"{k}_participants": sorted({who[i] for i in getattr(self, k)})
                   for k in ("train", "select", "test")}}


def split_study(data: TrialSet, protocol: str = "auto", *, seed: int = 0,
                test_participants: Iterable[str] | None = None) -> Split:
    """Three disjoint splits of a labelled study (:data:`SPLIT_FRACTIONS`), each holding both classes.

    By participant (whole people in each), or by trial; ``auto`` picks participants when there are at least
    :data:`MIN_PARTICIPANTS`. Not for ``paper`` (that protocol's splits are the encoder's own).
    ``test_participants`` fixes the test split (a fold of a cross-validation, :mod:`kinencode.model.crossval`): the
    other participants are split into train and select as they would be otherwise.
    """
    check_two_classes(data, "the set")
    people = sorted(set(data.participants.tolist()))
    if test_participants is not None:
        return _split_around(data, people, sorted(set(test_participants)), seed)
    if protocol == "auto":
        protocol = "participant" if len(people) >= MIN_PARTICIPANTS else "trial"
    if protocol not in ("participant", "trial"):
        raise InputError(f"unknown split protocol {protocol!r}; choose one of {', '.join(SPLITS)}")
    units = people if protocol == "participant" else list(data.ids)
    if len(units) < 3:
        raise InputError(f"{data.name or 'the study'}: three splits by {protocol} need 3 {protocol}s, has {len(units)}")
    n_test = max(1, int(round(SPLIT_FRACTIONS[2] * len(units))))
    n_select = max(1, int(round(SPLIT_FRACTIONS[1] * len(units))))
    key = data.participants if protocol == "participant" else np.array(data.ids, dtype=object)
    for attempt in range(100):
        order = np.random.default_rng([seed, attempt]).permutation(len(units))
        test = {units[k] for k in order[:n_test]}
        select = {units[k] for k in order[n_test:n_test + n_select]}
        parts = {"test": np.array([u in test for u in key]), "select": np.array([u in select for u in key])}
        parts["train"] = ~(parts["test"] | parts["select"])
        if all(set(data.labels[m].tolist()) == {0, 1} for m in parts.values()):
            ids = np.array(data.ids, dtype=object)
            return Split(protocol, *(tuple(ids[parts[k]].tolist()) for k in ("train", "select", "test")))
    raise InputError(f"{data.name or 'the study'}: no split by {protocol} gives every part both classes")


def _split_around(data: TrialSet, people: list[str], test: list[str], seed: int) -> Split:
    """Train and select among the participants outside ``test`` (the test split), both classes in each part."""
    unknown = sorted(set(test) - set(people))
    if unknown:
        raise InputError(f"{data.name or 'the study'}: no participant {', '.join(unknown)} to test")
    rest = [p for p in people if p not in test]
    n_select = max(1, int(round(SPLIT_FRACTIONS[1] * len(people))))
    if len(rest) < n_select + 1:
        raise InputError(f"{data.name or 'the study'}: testing {len(test)} of {len(people)} participants leaves "
                         f"too few to train and select")
    ids = np.array(data.ids, dtype=object)
    in_test = np.isin(data.participants, test)
    for attempt in range(100):
        order = np.random.default_rng([seed, attempt]).permutation(len(rest))
        in_select = np.isin(data.participants, [rest[k] for k in order[:n_select]])
        parts = (~(in_test | in_select), in_select, in_test)
        if all(set(data.labels[m].tolist()) == {0, 1} for m in parts):
            return Split("participant", *(tuple(ids[m].tolist()) for m in parts))
    raise InputError(f"{data.name or 'the study'}: no split around the test participants {', '.join(test)} gives "
                     f"every part both classes")


def train_bundle(study: TrialSet, *, contrast: str | None = None, encoder_config: EncoderConfig = EncoderConfig(),
                 threshold: float = 0.9, reference_threshold: float | None = None, progress: bool = True,
                 control: bool = True, corrector: CorrectorConfig | None = None,
                 smooth_corrector: CorrectorConfig | None = None, split: str = "auto",
                 rank: bool = True, test_participants: Iterable[str] | None = None,
                 workers: int | None = None, encoder_kind: str = "population") -> tuple[Bundle, dict[str, Any]]:
    """Train ε̂, both w̃ tables on the training split, and the correctors.

    ``split`` is a protocol of :data:`SPLITS`: three splits (:func:`split_study`, seeded by the encoder's seed) in
    which train fits ε̂, the tables, the reference pools and the correctors, select chooses (ε̂'s early stopping and
    kept run, ``offline_retimed``'s candidate count, every corrector's snapshot) and test is left for evaluate; or
    ``paper``, the paper's. ``test_participants`` fixes the test split (:func:`split_study`; by participant).

    With a ``corrector`` config, the DQN corrector of Sec. IV is trained for e_des = 1 on the bundle's own training
    trials and kept with its training history, and the smooth scheme's graded corrector is trained once per e_des
    (``smooth_corrector``, default: ``corrector`` with :data:`SMOOTH_TRAINING`), selected by the usable rate against
    the training trials' human ranges. Every corrector is trained on the training trials and its snapshot chosen on
    the select split's (on the training trials under ``paper``, which has none); None leaves the bundle without
    correctors. The correctors train side by side in up to ``workers`` processes, each on one torch/BLAS thread
    (:func:`kinencode.corrector.jobs.train_jobs`; default: the cores, capped by ``KINENCODE_WORKERS``; any count gives
    the same correctors). ``workers=0`` trains them one after another in this process with its own thread counts:
    the path before issue 33, kept as the benchmark's baseline (``train.full_s``).

    The manifest's ``timings`` holds each stage's wall seconds (:data:`STAGES`).

    ``contrast`` picks the classes from metadata (e.g. "cs+_vs_cs-"); by default the study's own labels.
    With ``control`` and CS− trials present, a second network is trained on the control contrast and its
    accuracies go into the metrics, to show whether the first learned the threat or the phase.

    The reference pool D_e is the training trials labelled e_des whose score reaches ``reference_threshold``
    (default: the table's own ``threshold``). The paper takes every trial with ε = e_des and relies on ε̂ agreeing
    with ε on them (an overfitted network does); a reference that ε̂ rejects makes problem (8) infeasible even at
    c = 0, which is what the reference implementation's fallback rule patches. Requiring the pool to pass the rule
    keeps c = 0 feasible for every pair. ``reference_threshold=0`` restores the paper's pool.

    With ``rank``, the bundle also carries the app's trial menu and the Stimuli ranking of ``study`` (every method,
    both e_des; :func:`kinencode.stimuli.rank.precompute`), written with it by ``save_bundle``.

    ``encoder_kind`` "person" trains the person encoder (:mod:`kinencode.model.person`) in ε̂'s place: the bundle's
    ``encoder`` is then its reading against the population's neutral mean, the reference pools are chosen with each
    training trial read against its own person, and the manifest's ``config.encoder_kind`` says which judged.
    """
    if encoder_kind not in KINDS:
        raise InputError(f"unknown encoder {encoder_kind!r}; choose one of {', '.join(KINDS)}")
    if split not in SPLITS:
        raise InputError(f"unknown split protocol {split!r}; choose one of {', '.join(SPLITS)}")
    if test_participants is not None and split in ("trial", "paper"):
        raise InputError(f"test participants fix a split by participant, not the {split!r} protocol")
    with shared_workers(workers) if workers != 0 else contextlib.nullcontext():  # one pool for every stage
        clock = _Clock()
        data = study.with_contrast(contrast) if contrast else study.labelled()
        fitted = _fit(data, split, encoder_kind, encoder_config, test_participants, progress, workers)
        clock.lap("encoder")
        by_id = {tid: k for k, tid in enumerate(data.ids)}
        train = data.subset([by_id[i] for i in fitted.report.train_ids])
        v = train.velocities(max(MIN_HORIZON, data.horizon()))
        references, tables = _references_and_tables(fitted, train, v, threshold, reference_threshold, progress,
                                                    study.name)
        clock.lap("tables")
        manifest = _manifest(study, train, fitted, tables, references, encoder_config, encoder_kind,
                             contrast or study.contrast_of_labels(), threshold,
                             threshold if reference_threshold is None else reference_threshold, v.shape[1])
        bundle = Bundle(fitted.encoder, tables, v, tuple(train.ids), train.labels, tuple(fitted.test_ids), manifest,
                        references, person=fitted.person, train_participants=tuple(train.participants.tolist()))
        select = data.subset([by_id[i] for i in fitted.select_ids])
        manifest["config"]["retimed_candidates"], manifest["metrics"]["selection"] = (
            (CANDIDATES, {"retimed_candidates": "fixed (the paper's protocol has no select split)"})
            if split == "paper" else _choose_candidates(bundle, select, progress=progress))
        clock.lap("candidate count")
        _last_stages(bundle, study, data, clock, contrast_name=manifest["config"]["contrast"],
                     encoder_config=encoder_config, control=control, corrector=corrector,
                     smooth_corrector=smooth_corrector, split=split, ranges=HumanRanges.from_trials(train), rank=rank,
                     progress=progress, workers=workers)
        manifest["timings"] = clock.timings()
        return bundle, {"report": fitted.report}


@dataclasses.dataclass(frozen=True)
class _Fitted:
    """The encoder stage of :func:`train_bundle`: the split and the encoder fitted on it."""

    encoder: Encoder
    person: PersonEncoder | None
    report: EncoderReport
    select_ids: tuple[str, ...]
    test_ids: tuple[str, ...]
    split_record: dict[str, Any]
    classifier: dict[str, Any]


def _fit(data: TrialSet, split: str, encoder_kind: str, config: EncoderConfig,
         test_participants: Iterable[str] | None, progress: bool, workers: int | None) -> _Fitted:
    """Split ``data`` by the protocol and fit the encoder (:func:`_fit_encoder`), its test-split accuracies with it."""
    if split == "paper":
        encoder, person, report = _fit_encoder(encoder_kind, data, config, None, progress, workers)
        ids = tuple(report.validation_ids)
        record = {"protocol": "paper", "n_train": report.n_train, "n_select": report.n_validation,
                  "n_test": report.n_validation}
        return _Fitted(encoder, person, report, ids, ids, record, {k: getattr(report, k) for k in _CLASSIFIER_KEYS})
    by_id = {tid: k for k, tid in enumerate(data.ids)}
    sp = split_study(data, split, seed=config.seed, test_participants=test_participants)
    fit, chooser, tester = (data.subset([by_id[i] for i in ids]) for ids in (sp.train, sp.select, sp.test))
    encoder, person, report = _fit_encoder(encoder_kind, fit, config, chooser, progress, workers)
    scored = (accuracy_report(encoder, tester, config.clip) if person is None
              else person.accuracy_report(tester, config.clip))
    return _Fitted(encoder, person, report, sp.select, sp.test, sp.to_manifest(data),
                   {k: scored[k] for k in _CLASSIFIER_KEYS})


def _references_and_tables(fitted: _Fitted, train: TrialSet, v: np.ndarray, threshold: float,
                           reference_threshold: float | None, progress: bool, name: str | None
                           ) -> tuple[dict[int, np.ndarray], dict[int, Any]]:
    """The reference pool D_e of each e_des (the training trials labelled e_des that ε̂ accepts) and both w̃ tables."""
    encoder, person, labels = fitted.encoder, fitted.person, train.labels
    eps_train = encoder.predict(v, train.lengths) if person is None else person.predict_people(train)
    ref_thr = threshold if reference_threshold is None else reference_threshold
    references, tables = {}, {}
    for e_des in (1, 0):
        references[e_des] = (labels == e_des) & (score(eps_train, e_des) >= ref_thr)
        if person is not None and not references[e_des].any():
            references[e_des] = _upper_half(labels == e_des, score(eps_train, e_des))
        if not references[e_des].any():
            raise InputError(f"{name or 'the study'}: ε̂ accepts none of the {int((labels == e_des).sum())} "
                             f"training trials labelled {e_des} at {ref_thr}; lower reference_threshold")
        ne, en = train.subset(labels == 1 - e_des), train.subset(references[e_des])
        tables[e_des] = w_table(encoder, v[labels == 1 - e_des], v[references[e_des]], e_des=e_des,
                                threshold=threshold, progress=progress, not_encoding_ids=tuple(ne.ids),
                                encoding_ids=tuple(en.ids))
    return references, tables


def _manifest(study: TrialSet, train: TrialSet, fitted: _Fitted, tables: dict[int, Any],
              references: dict[int, np.ndarray], encoder_config: EncoderConfig, encoder_kind: str,
              contrast_name: str, threshold: float, ref_thr: float, horizon: int) -> dict[str, Any]:
    """The bundle's manifest as far as the tables: settings, the data and its split, the classifier's metrics."""
    report, labels = fitted.report, train.labels
    metrics: dict[str, Any] = {
        "classifier": fitted.classifier,
        "classifier_select": {k: getattr(report, k) for k in _CLASSIFIER_KEYS},
        "table": {str(e): {"mean_c": float(t.c(*np.indices(t.index.shape)).mean()),
                           "fallback_rate": t.fallback_rate, "references": int(references[e].sum()),
                           "labelled": int((labels == e).sum())}
                  for e, t in tables.items()},
        "training_curve": {"train_loss": list(map(float, report.train_loss)),
                           "val_loss": list(map(float, report.val_loss))},
    }
    return {
        "format_version": FORMAT_VERSION,
        "kinencode_version": kinencode.__version__,
        "created_at": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "config": {"encoder": dataclasses.asdict(encoder_config), "encoder_kind": encoder_kind,
                   "contrast": contrast_name, "threshold": threshold, "reference_threshold": ref_thr,
                   "grid_size": len(C_GRID), "horizon": horizon, "dt": study.dt},
        "dataset": {"name": study.name, "fingerprint": study.fingerprint(), "n_trials": len(study),
                    "n_train": len(train), "n_validation": len(fitted.test_ids), "split": fitted.split_record,
                    "select_ids": list(fitted.select_ids)},
        "metrics": metrics,
    }


STAGES = ("encoder", "tables", "candidate count", "control encoder", "correctors", "offline ranking", "ranking")
"""The stages of :func:`train_bundle` the manifest's ``timings`` times (those that ran), with ``total``, in seconds.
The control encoder and the offline methods' ranking run while the correctors train: their seconds overlap the
correctors' (``ranking`` is what is left of it after them)."""


def _last_stages(bundle: Bundle, study: TrialSet, data: TrialSet, clock: _Clock, *, contrast_name: str,
                 encoder_config: EncoderConfig, control: bool, corrector: CorrectorConfig | None,
                 smooth_corrector: CorrectorConfig | None, split: str, ranges: HumanRanges, rank: bool,
                 progress: bool, workers: int | None) -> None:
    """The control encoder, the correctors and the ranking of :func:`train_bundle`, into ``bundle``.

    The correctors are queued first (the longest work); the control encoder and the ranking of the methods that need
    no corrector are then queued behind them on the same workers, from two threads, so that the cores stay busy
    while the longest corrector trains. ``workers=0``, the path before issue 33, runs them one after another: the
    correctors, then the control encoder, then the ranking."""
    from kinencode.stimuli.rank import MENU, default_methods, precompute, precompute_parts

    serial = workers == 0  # the path before issue 33: one stage after another
    gate = threading.Event()  # set once the correctors are queued (or, serially, trained)
    failed = threading.Event()  # set when a corrector failed
    offline = [MENU] + [(e, m) for e in (1, 0) for m in default_methods(bundle, e) if METHODS[m].corrector is None]
    alone = dataclasses.replace(bundle, correctors={"paper": {}, "smooth": {}},
                                manifest=copy.deepcopy(bundle.manifest))  # what the ranking threads pickle

    def after_the_correctors(stage: str, fn: Callable[..., Any], *args: Any, **kwargs: Any) -> Any:
        gate.wait()
        if failed.is_set():  # a corrector failed: its error is what the user gets, nothing else is wanted
            return None
        start = time.perf_counter()
        out = fn(*args, **kwargs)
        clock.stages[stage] = round(time.perf_counter() - start, 3)
        return out

    with ThreadPoolExecutor(1 if serial else 2, thread_name_prefix="train") as threads:
        control_metrics = (threads.submit(after_the_correctors, "control encoder", _control_metrics, study,
                                          contrast_name, bundle.encoder, encoder_config, progress, workers)
                           if control else None)
        ranked = (threads.submit(after_the_correctors, "offline ranking", precompute_parts, alone, study, offline,
                                 progress=False, workers=_ranking_workers(workers)) if rank else None)
        try:
            if corrector is not None:
                start = time.perf_counter()
                _train_correctors(bundle, data, corrector, smooth_corrector, split=split, workers=workers,
                                  ranges=ranges, on_submitted=None if serial else gate.set)
                clock.stages["correctors"] = round(time.perf_counter() - start, 3)
        except BaseException:
            failed.set()
            cancel_shared(stop_running=True)  # the other correctors, and what the threads queued behind them
            raise
        finally:
            gate.set()
        if control_metrics is not None and (found := control_metrics.result()) is not None:
            bundle.manifest["metrics"]["control"] = found
        done = ranked.result() if ranked is not None else None
    clock.last = time.perf_counter()
    if rank:
        bundle.stored = precompute(bundle, study, progress=progress, workers=_ranking_workers(workers), done=done)
        clock.lap("ranking")


def _ranking_workers(workers: int | None) -> int | None:
    """The ranking's workers: the given count; the baseline's 0 is one process (its parts run here)."""
    return None if workers is None else max(workers, 1)


def _control_metrics(study: TrialSet, contrast_name: str, encoder: Encoder, encoder_config: EncoderConfig,
                     progress: bool, workers: int | None) -> dict[str, Any] | None:
    """The control contrast's classifier (CS− against baseline), trained as ε̂ is, and how often ε̂ calls the CS−
    trials encoding: the manifest's ``metrics.control`` (None: the study has no such contrast)."""
    control_name = CONTROL_OF.get(contrast_name)
    if not control_name or not study.has_metadata("phase"):
        return None
    try:
        control_set = study.with_contrast(control_name)
    except ValueError:
        return None
    if len(set(control_set.labels.tolist())) != 2:
        return None
    _, control_report = train_encoder(control_set, encoder_config, progress=progress, workers=workers)
    out = {"contrast": control_name, **{k: getattr(control_report, k) for k in (
        "accuracy_encoding", "accuracy_not_encoding", "clipped_accuracy_encoding",
        "clipped_accuracy_not_encoding", "undecided_rate")}}
    cs_minus = study.with_contrast("cs+_vs_cs-").partition(1)[1]
    called = encoder.predict(cs_minus.velocities()) > SUCCESS_THRESHOLD
    out["cs-_called_encoding_rate"] = float(np.mean(called))
    return out


class _Clock:
    """Wall seconds per stage: :meth:`lap` closes the stage that ran since the last lap."""

    def __init__(self) -> None:
        self.start = self.last = time.perf_counter()
        self.stages: dict[str, float] = {}

    def lap(self, stage: str) -> None:
        now = time.perf_counter()
        self.stages[stage] = round(now - self.last, 3)
        self.last = now

    def timings(self) -> dict[str, float]:
        """Each stage's seconds in :data:`STAGES` order, and the total."""
        ordered = {k: self.stages[k] for k in STAGES if k in self.stages}
        return {**ordered, "total": round(time.perf_counter() - self.start, 3)}


def _train_correctors(bundle: Bundle, data: TrialSet, corrector: CorrectorConfig,
                      smooth_corrector: CorrectorConfig | None, *, split: str, workers: int | None,
                      ranges: HumanRanges, on_submitted: Callable[[], None] | None = None) -> None:
    """The paper corrector (e_des = 1) and the smooth ones (both e_des) of :func:`train_bundle`, into ``bundle``
    with their histories, metrics and configs."""
    manifest, metrics = bundle.manifest, bundle.manifest["metrics"]
    select_ids, horizon = bundle.select_ids, bundle.horizon
    smooth = smooth_corrector or dataclasses.replace(corrector, **SMOOTH_TRAINING)

    def job(scheme: str, e: int, cfg: CorrectorConfig) -> CorrectorJob:
        ne, en = bundle.sets(e)
        return CorrectorJob(scheme, e, bundle.tables[e], ne, en, bundle.dt, cfg, bundle.encoder,
                            ranges if scheme == "smooth" else None,
                            None if split == "paper" else selection_trials(data, select_ids, e, horizon))

    jobs = [job("paper", 1, corrector)] + [job("smooth", e, dataclasses.replace(smooth, usable_target=USABLE_TARGET[e]))
                                           for e in (1, 0)]
    (bundle.correctors["paper"][1], bundle.corrector_history, _), *smooth_results = train_jobs(
        jobs, workers=workers, on_submitted=on_submitted)
    metrics["corrector"] = bundle.corrector_history.summary()
    manifest["config"]["corrector"] = dataclasses.asdict(corrector)
    manifest["config"]["smooth_corrector"] = dataclasses.asdict(smooth)
    metrics["smooth_corrector"] = {}
    for e, (policy, history, _) in zip((1, 0), smooth_results):
        bundle.correctors["smooth"][e], bundle.smooth_histories[e] = policy, history
        metrics["smooth_corrector"][str(e)] = history.summary()


def _fit_encoder(kind: str, fit: TrialSet, config: EncoderConfig, chooser: TrialSet | None,
                 progress: bool, workers: int | None) -> tuple[Encoder, PersonEncoder | None, EncoderReport]:
    """ε̂ (``kind`` "population") or the person encoder and its default reading, trained on ``fit``, chosen on
    ``chooser`` (None: the paper's random splits), its repetitions in up to ``workers`` processes."""
    if kind == "person":
        person, report = train_person_encoder(fit, config, progress=progress, select=chooser, workers=workers)
        return person.default, person, report
    encoder, report = train_encoder(fit, config, progress=progress, select=chooser, workers=workers)
    return encoder, None, report


def _upper_half(labelled: np.ndarray, scores: np.ndarray) -> np.ndarray:
    """The person encoder's reference pool when it accepts none at the threshold: the labelled trials scoring at
    least their median (so that a pool exists; c = 0 may then miss the threshold, as in the paper's pool)."""
    return labelled & (scores >= np.median(scores[labelled]))


def selection_trials(study: TrialSet, select_ids: Iterable[str], e_des: int, horizon: int) -> np.ndarray | None:
    """The select split's trials that do not encode e_des, velocities (N, horizon, 3) [m/s]: the correctors' snapshots
    are chosen on them, in the order of ``select_ids`` (None when there are none)."""
    index = {t.id: k for k, t in enumerate(study)}
    chosen = study.subset([index[i] for i in select_ids if study[index[i]].label == 1 - e_des])
    return chosen.velocities(horizon) if len(chosen) else None


_CLASSIFIER_KEYS = ("accuracy_encoding", "accuracy_not_encoding", "clipped_accuracy_encoding",
                    "clipped_accuracy_not_encoding", "undecided_rate")


def _choose_candidates(bundle: Bundle, select: TrialSet, *, progress: bool) -> tuple[int, dict[str, Any]]:
    """``offline_retimed``'s candidate count, chosen on the select split: the smallest of
    :data:`kinencode.alter.retime.CANDIDATE_COUNTS` whose usable rate there (against the training trials'
    selection ranges, both e_des pooled) is within 0.01 of the best count's."""
    counts = retime.CANDIDATE_COUNTS
    hits = np.zeros(len(counts))
    n = 0
    trials = [(e, t) for e in (1, 0) for t in select.partition(e)[1]]
    with one_blas_thread:
        for e, t in tqdm(trials, desc="candidate count (select split)", unit="trial", disable=not progress):
            flags, _ = retime.candidate_table(bundle, t, e, candidates=max(counts))
            hits += [bool(flags[:k, 0].any()) for k in counts]
            n += 1
    rates = hits / max(n, 1)
    chosen = next(k for k, r in zip(counts, rates) if r >= rates.max() - 0.01)
    return int(chosen), {"retimed_usable_by_candidates": {str(k): float(r) for k, r in zip(counts, rates)},
                         "retimed_candidates": int(chosen), "n_select_trials": n}
