"""Cross-validation by participant (``kinencode evaluate --cv K``): every participant is tested exactly once.

The participants are dealt into K folds (:func:`participant_folds`; K = 0: one participant per fold). For each fold a
bundle is trained as ``kinencode train`` trains it, with the fold's participants as its test split and the others
split into train and select as usual (:func:`kinencode.model.train.train_bundle`), and every test trial that does not
encode e_des is altered by every method and the trivial baseline and scored (:func:`run_fold`). Folds are cached in
a folder, keyed on the study (metadata included), the fold, the settings and the code, so an interrupted run resumes
and a stale fold is never read back.

The report (:func:`cross_validate`) pools every participant's trials: each rate with its 95 % interval from a
bootstrap over participants, per participant and per fold; the encoding judge (trained per fold on the participants
outside it) with the same intervals; and the identity-balanced realism judge over all participants at once (folds
grouped by participant, so knowing who moved never helps).
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from tqdm.auto import tqdm

from kinencode._cache import code_fingerprint, study_key
from kinencode.alter.online import OnlineConfig
from kinencode.alter.registry import METHODS, available_methods, baselines
from kinencode.errors import InputError
from kinencode.io.atomic import atomic_path, atomic_write
from kinencode.model import decision, judge
from kinencode.model.plausibility import check
from kinencode.model.scoring import Scored, participant_interval, per_participant, rates
from kinencode.trials import CONTRASTS, TrialSet

if TYPE_CHECKING:
    from kinencode.model.encoder import EncoderConfig

__all__ = ["CVConfig", "FoldResult", "cross_validate", "cv_table", "format_cv_markdown", "participant_folds",
           "run_fold", "with_interval"]

FOLD_FORMAT = 1
"""Version of a cached fold's files."""


@dataclasses.dataclass(frozen=True)
class CVConfig:
    """Settings of a cross-validated evaluation.

    Args:
        k: folds over participants (0: one participant per fold).
        seed: seeds the folds, and each fold's training as ``kinencode train --seed``.
        corrector: train and evaluate the correctors (False: the offline and corrector-free methods alone).
        online: T0 and ΔT of the online methods.
        permutations: label permutations behind the realism judge's p-value.
        encoder: ε̂'s training settings (default: ``kinencode train``'s, seeded with ``seed``).
        methods: the methods to evaluate (default: every one each fold's bundle can run); the trivial baselines
            always.
        encoder_kind: "population" (the paper's ε̂) or "person" (:mod:`kinencode.model.person`: every test person's
            trials are altered and judged with the encoder read against their own neutral reaches, and a population
            ε̂ is trained on the same split beside it for ``classifier_population``).
    """

    k: int = 5
    seed: int = 0
    corrector: bool = True
    online: OnlineConfig = OnlineConfig()
    permutations: int = judge.PERMUTATIONS
    encoder: EncoderConfig | None = None
    methods: tuple[str, ...] | None = None
    encoder_kind: str = "population"


def participant_folds(study: TrialSet, k: int, *, seed: int = 0) -> list[tuple[str, ...]]:
    """The study's participants shuffled with ``seed`` and dealt into ``k`` folds (0: one each), each sorted."""
    people = sorted(set(study.participants.tolist()))
    if k == 0:
        k = len(people)
    if not 2 <= k <= len(people):
        raise InputError(f"{study.name or 'the study'}: --cv {k} needs 2 to {len(people)} folds over its "
                         f"{len(people)} participants (0: one per fold)")
    order = np.random.default_rng(seed).permutation(len(people))
    return [tuple(sorted(people[j] for j in order[f::k])) for f in range(k)]


@dataclasses.dataclass
class FoldResult:
    """One fold's scored alterations and verdicts, per e_des."""

    participants: tuple[str, ...]
    select_participants: tuple[str, ...]
    scored: dict[int, dict[str, Scored]]
    """e_des → method (and baseline) → the fold's test trials, scored."""
    verdicts: dict[int, dict[str, dict[str, list[bool]]]]
    """e_des → method, "unaltered" or "recorded" → reading → the encoding judge's call per movement (called e_des)."""
    unaltered: dict[int, list[str]]
    """e_des → the ids of the trials altered (as recorded: the judge's unaltered side)."""
    classifier: dict[str, list]
    """ε̂ on the fold's test trials: ids, participants, labels, eps."""
    seconds: float
    classifier_population: dict[str, list] | None = None
    """With the person encoder: the population ε̂ trained on the same split, on the same trials."""
    neutral_curve: dict[str, list[list[int]]] | None = None
    """With the person encoder: :func:`kinencode.model.person.curve_counts` on the fold's test people."""
    recorded_plausible: dict[int, dict[str, bool]] | None = None
    """e_des → id → the fold's test people's recorded encoding movements within the human ranges their
    alterations are judged against (what a method that kept them as they are would get)."""

    def to_json(self) -> dict[str, Any]:
        return {"format": FOLD_FORMAT, "participants": list(self.participants),
                "select_participants": list(self.select_participants),
                "scored": {str(e): {m: s.to_json() for m, s in ms.items()} for e, ms in self.scored.items()},
                "verdicts": {str(e): v for e, v in self.verdicts.items()},
                "unaltered": {str(e): v for e, v in self.unaltered.items()},
                "classifier": self.classifier, "seconds": self.seconds,
                "classifier_population": self.classifier_population, "neutral_curve": self.neutral_curve,
                "recorded_plausible": None if self.recorded_plausible is None
                else {str(e): v for e, v in self.recorded_plausible.items()}}

    @classmethod
    def from_files(cls, record: dict[str, Any], velocities: dict[str, np.ndarray]) -> FoldResult:
        scored = {int(e): {m: Scored.from_json(s, [velocities[f"{e}/{m}/{k}"] for k in range(len(s["ids"]))])
                           for m, s in ms.items()} for e, ms in record["scored"].items()}
        return cls(tuple(record["participants"]), tuple(record["select_participants"]), scored,
                   {int(e): v for e, v in record["verdicts"].items()},
                   {int(e): v for e, v in record["unaltered"].items()}, record["classifier"], float(record["seconds"]),
                   record.get("classifier_population"), record.get("neutral_curve"),
                   {int(e): v for e, v in record["recorded_plausible"].items()}
                   if record.get("recorded_plausible") else None)

    def velocity_arrays(self) -> dict[str, np.ndarray]:
        return {f"{e}/{m}/{k}": v for e, ms in self.scored.items() for m, s in ms.items()
                for k, v in enumerate(s.velocities)}


def _fold_key(study: TrialSet, fold: Sequence[str], config: CVConfig) -> dict[str, Any]:
    return {"format": FOLD_FORMAT, "study": study_key(study), "participants": list(fold),
            "config": json.loads(json.dumps(dataclasses.asdict(config), default=str)), "code": code_fingerprint()}


def run_fold(study: TrialSet, fold: Sequence[str], config: CVConfig, *, folder: Path | None = None,
             progress: bool = False) -> FoldResult:
    """Train the fold's bundle (its participants as the test split), alter and score its test trials for both e_des;
    read back from ``folder`` when a fold with the same key is cached there, else write it there."""
    key = _fold_key(study, fold, config)
    cached = _read_fold(folder, key) if folder is not None else None
    if cached is not None:
        return cached
    start = time.perf_counter()
    bundle = _fold_bundle(study, fold, config, folder, key, progress)
    result = _evaluate_fold(bundle, study, fold, config, progress)
    result.seconds = time.perf_counter() - start
    if folder is not None:
        _write_fold(folder, key, result)
    return result


def _fold_bundle(study: TrialSet, fold: Sequence[str], config: CVConfig, folder: Path | None, key: dict[str, Any],
                 progress: bool) -> Any:
    """The fold's bundle, trained as ``kinencode train --seed`` trains it (read back when cached with the key)."""
    from kinencode.corrector import CorrectorConfig
    from kinencode.model.bundle import BundleError, load_bundle, save_bundle
    from kinencode.model.encoder import EncoderConfig
    from kinencode.model.train import train_bundle

    where = folder / "bundle" if folder is not None else None
    if where is not None and (folder / "bundle.key.json").exists():
        try:
            if json.loads((folder / "bundle.key.json").read_text()) == key:
                return load_bundle(where)
        except (BundleError, ValueError, OSError):
            pass
    encoder = config.encoder or EncoderConfig(seed=config.seed)
    bundle, _ = train_bundle(study, encoder_config=encoder, control=False, rank=False,
                             corrector=CorrectorConfig(seed=config.seed) if config.corrector else None,
                             test_participants=fold, progress=progress, encoder_kind=config.encoder_kind)
    if where is not None:
        folder.mkdir(parents=True, exist_ok=True)
        save_bundle(bundle, where)
        _write_text(folder / "bundle.key.json", json.dumps(key, sort_keys=True))
    return bundle


def _evaluate_fold(bundle: Any, study: TrialSet, fold: Sequence[str], config: CVConfig,
                   progress: bool) -> FoldResult:
    """Alter and score the fold's test trials by every method and baseline, for both e_des, with the encoding
    judge's verdicts (trained on the participants outside the fold)."""
    from kinencode._threads import one_blas_thread
    from kinencode.model.evaluate import EncodingCalls, judging_ranges, validation_trials

    data = study.with_contrast(bundle.contrast) if bundle.contrast in CONTRASTS else study.labelled()
    tested = data.subset([i for i, t in enumerate(data) if t.participant in fold])
    outside = data.subset([i for i, t in enumerate(data) if t.participant not in fold])
    scored, verdicts, unaltered, plausible = {}, {}, {}, {}
    with one_blas_thread:
        encoding_calls = EncodingCalls(outside, tested)  # trained once per fold, for both e_des and every method
        for e_des in (1, 0):
            trials, _ = validation_trials(bundle, study, e_des)
            ranges = judging_ranges(bundle, study, trials, True)
            runnable = available_methods(bundle, e_des)
            methods = tuple(m for m in config.methods or runnable if m in runnable) + baselines()
            scored[e_des] = _alter_people(bundle, tested, trials, methods, e_des, config, ranges, progress)
            encoding = tested.subset([i for i, t in enumerate(tested) if t.label == e_des])
            judged = {**{m: (s.velocities, s.participants) for m, s in scored[e_des].items()},
                      "unaltered": ([t.velocity for t in trials], trials.participants.tolist()),
                      "recorded": ([t.velocity for t in encoding], encoding.participants.tolist())}
            verdicts[e_des] = {name: {r: v.tolist() for r, v in encoding_calls(*vp, e_des).items()}
                               for name, vp in judged.items()}
            unaltered[e_des] = list(trials.ids)
            plausible[e_des] = {t.id: all(c.passed for c in check(t.velocity[: t.n_samples], ranges, dt=t.dt))
                                for t in encoding}
        if bundle.person is None:
            eps = np.atleast_1d(bundle.encoder.predict(tested.velocities(), tested.lengths))
        else:
            eps = bundle.person.predict_people(tested)
    classifier = {"ids": list(tested.ids), "participants": tested.participants.tolist(),
                  "labels": tested.labels.tolist(), "eps": eps.tolist()}
    result = FoldResult(tuple(fold), tuple(bundle.split.get("select_participants", ())), scored, verdicts,
                        unaltered, classifier, 0.0, recorded_plausible=plausible)
    if bundle.person is not None:
        from kinencode.model.person import curve_counts

        population = _population_encoder(data, fold, config, progress)
        result.classifier_population = {**classifier, "eps": np.atleast_1d(
            population.predict(tested.velocities(), tested.lengths)).tolist()}
        result.neutral_curve = curve_counts(bundle.person, tested, seed=config.seed)
    return result


def _alter_people(bundle: Any, tested: TrialSet, trials: TrialSet, methods: tuple[str, ...], e_des: int,
                  config: CVConfig, ranges: Any, progress: bool) -> dict[str, Scored]:
    """Every trial altered by every method: with the person encoder, each person's trials with the bundle read
    against that person's neutral reaches (:func:`kinencode.model.person.neutral_mask` of the fold's trials)."""
    from kinencode.model.evaluate import alter_all
    from kinencode.model.person import neutral_mask

    if bundle.person is None:
        return alter_all(bundle, trials, methods, e_des, config.online, ranges, progress=progress)
    mask = neutral_mask(tested)
    parts = []
    for p in sorted(set(trials.participants.tolist())):
        own = tested.subset(mask & (tested.participants == p))
        reading = bundle.for_person(own.velocities(bundle.horizon), own.lengths)
        mine = trials.subset(trials.participants == p)
        parts.append(alter_all(reading, mine, methods, e_des, config.online, ranges, progress=progress))
    return {m: Scored.concat([part[m] for part in parts]) for m in methods}


def _population_encoder(data: TrialSet, fold: Sequence[str], config: CVConfig, progress: bool) -> Any:
    """The paper's population ε̂ trained on the fold's own train and select split (as ``train`` splits it)."""
    from kinencode.model.encoder import EncoderConfig, train_encoder
    from kinencode.model.train import split_study

    encoder = config.encoder or EncoderConfig(seed=config.seed)
    sp = split_study(data, seed=encoder.seed, test_participants=fold)
    by_id = {t: k for k, t in enumerate(data.ids)}
    fit, chooser = (data.subset([by_id[i] for i in ids]) for ids in (sp.train, sp.select))
    return train_encoder(fit, encoder, progress=progress, select=chooser)[0]


def _write_text(path: Path, text: str) -> None:
    with atomic_write(path) as f:
        f.write(text)


def _write_fold(folder: Path, key: dict[str, Any], result: FoldResult) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    with atomic_path(folder / "velocities.npz") as tmp:
        with open(tmp, "wb") as f:
            np.savez_compressed(f, **result.velocity_arrays())
    _write_text(folder / "result.json", json.dumps({"key": key, "result": result.to_json()}))


def _read_fold(folder: Path, key: dict[str, Any]) -> FoldResult | None:
    """The cached fold when its key matches (a damaged or stale cache is ignored and recomputed)."""
    try:
        record = json.loads((folder / "result.json").read_text())
        if record.get("key") != key:
            return None
        with np.load(folder / "velocities.npz") as npz:
            return FoldResult.from_files(record["result"], {k: npz[k] for k in npz.files})
    except (OSError, ValueError, KeyError):
        return None


def cross_validate(study: TrialSet, config: CVConfig = CVConfig(), *, e_des: int = 1, folder: Path | None = None,
                   progress: bool = True, workers: int | None = None) -> dict[str, Any]:
    """The cross-validated report for e_des (module docstring), every fold run (or read back from ``folder``).

    The folds run side by side in up to ``workers`` processes (default: one per core,
    :func:`kinencode._parallel.map_isolated`, one BLAS/torch thread each, so the figures do not depend on the count);
    with one, in this process, with a progress bar over the folds and each fold's trials.
    """
    from kinencode._parallel import default_workers, map_isolated

    start = time.perf_counter()
    folds = participant_folds(study, config.k, seed=config.seed)
    jobs = [(study, fold, config, folder / f"fold_{f:02d}" if folder is not None else None, False)
            for f, fold in enumerate(folds)]
    n = min(default_workers() if workers is None else workers, len(jobs))
    if n > 1:
        if progress:
            print(f"cross-validation: {len(jobs)} folds, {n} at a time in worker processes", flush=True)
        results = map_isolated(_run_job, jobs, workers=n, names=[f"fold {f} ({', '.join(x)})"
                                                                  for f, x in enumerate(folds)])
    else:
        bar = tqdm(jobs, desc="cross-validation", unit="fold", disable=not progress)
        results = [_run_job(job[:4] + (progress,)) for job in bar]
    report = pooled_report(study, results, config, e_des)
    report["cv"] = {"k": len(folds), "folds": [list(f) for f in folds], "seed": config.seed,
                    "seconds": time.perf_counter() - start, "fold_seconds": [r.seconds for r in results],
                    "corrector": config.corrector}
    return report


def _run_job(job: tuple[TrialSet, Sequence[str], CVConfig, Path | None, bool]) -> FoldResult:
    study, fold, config, folder, progress = job
    return run_fold(study, fold, config, folder=folder, progress=progress)


def pooled_report(study: TrialSet, results: Sequence[FoldResult], config: CVConfig, e_des: int) -> dict[str, Any]:
    """Every fold's trials pooled (module docstring)."""
    data = study.labelled()
    by_id = {t.id: t for t in data}
    encoding = [t for t in data if t.label == e_des]
    recorded = judge.Judged.recorded(encoding).with_features(study.dt)  # every method is told from it: featured once
    names = list(results[0].scored[e_des])
    report: dict[str, Any] = {"dataset": {"n_participants": len(set(study.participants.tolist())), "e_des": e_des,
                                          "split": "cross-validation", "protocol": "participant",
                                          "study": study.fingerprint(),
                                          "n_evaluated": int(sum(len(r.unaltered[e_des]) for r in results))},
                              "classifier": _classifier([r.classifier for r in results]), "methods": {},
                              "baseline": {}}
    report["classifier"]["encoder"] = config.encoder_kind
    if all(r.classifier_population is not None for r in results):
        from kinencode.model.person import curve

        report["classifier"]["neutral_reaches"] = "all the person's other neutral reaches (leave one out)"
        report["classifier"]["by_neutral_reaches"] = curve([r.neutral_curve for r in results])
        report["classifier_population"] = {**_classifier([r.classifier_population for r in results]),
                                           "encoder": "population"}
    for name in names:
        parts = [r.scored[e_des][name] for r in results]
        pooled = Scored.concat(parts)
        figures = {**rates(pooled, intervals=True, seed=config.seed), **_judge_figures(
            results, e_des, name, pooled.participants, config.seed)}
        balanced = judge.identity_balanced(
            judge.Judged(pooled.velocities, pooled.participants, [frozenset({r}) for r in pooled.references]),
            recorded, dt=study.dt, seed=config.seed, permutations=config.permutations)
        figures.update(discriminability=balanced["discriminability"],
                       discriminability_ci=balanced["discriminability_ci"], discriminability_p=balanced["p"],
                       discriminability_chance=balanced["chance"], per_participant=per_participant(pooled),
                       per_fold=[rates(p) | {"participants": list(r.participants)} for p, r in zip(parts, results)])
        report["baseline" if name in baselines() else "methods"][name] = figures
    source = [by_id[i] for r in results for i in r.unaltered[e_des]]
    balanced = judge.identity_balanced(judge.Judged.recorded(source), recorded, dt=study.dt, seed=config.seed,
                                       permutations=config.permutations)
    report["unaltered"] = {"discriminability": balanced["discriminability"],
                           "discriminability_ci": balanced["discriminability_ci"], "discriminability_p": balanced["p"],
                           "discriminability_chance": balanced["chance"], "n": len(source),
                           **_judge_figures(results, e_des, "unaltered", [t.participant for t in source], config.seed)}
    report["recorded"] = {"n": len(encoding), **_judge_figures(
        results, e_des, "recorded", [p for r in results for p in _recorded_people(r, data, e_des)], config.seed),
        **_recorded_usable(results, e_des, config.seed)}
    return report


def _recorded_usable(results: Sequence[FoldResult], e_des: int, seed: int) -> dict[str, Any]:
    """The tested people's recorded encoding movements scored as an alteration is: within the human ranges their
    alterations are judged against, and usable (also called e_des by the fold's ε̂, as ``classifier`` read them;
    they end on the object as recorded), with intervals over participants: what leaving them as recorded reaches.
    Every id is the fold's own (``recorded_plausible`` and ``classifier`` come from the same trials)."""
    if any(r.recorded_plausible is None for r in results):
        return {}
    who, plausible, encodes = [], [], []
    for r in results:
        read = {i: (p, eps) for i, p, eps in zip(r.classifier["ids"], r.classifier["participants"],
                                                  r.classifier["eps"])}
        for i, ok in r.recorded_plausible[e_des].items():
            participant, eps = read[i]
            who.append(participant)
            plausible.append(bool(ok))
            encodes.append(bool(decision.score(np.float64(eps), e_des) > decision.SUCCESS_THRESHOLD))
    usable = np.array(plausible) & np.array(encodes)
    return {"plausible_rate": float(np.mean(plausible)),
            "plausible_rate_ci": participant_interval(plausible, who, seed=seed),
            "usable_rate": float(np.mean(usable)), "usable_rate_ci": participant_interval(usable, who, seed=seed)}


def _recorded_people(result: FoldResult, data: TrialSet, e_des: int) -> list[str]:
    return [t.participant for t in data if t.participant in result.participants and t.label == e_des]


def _judge_figures(results: Sequence[FoldResult], e_des: int, name: str, participants: list[str],
                   seed: int) -> dict[str, Any]:
    """The encoding judge's share of movements called e_des, both readings, with intervals over participants."""
    out: dict[str, Any] = {}
    for reading, key in (("centred", "judge_encodes"), ("uncentred", "judge_encodes_uncentred")):
        calls = np.array([c for r in results for c in r.verdicts[e_des][name][reading]], dtype=bool)
        out[key] = float(calls.mean()) if len(calls) else float("nan")
        out[f"{key}_ci"] = participant_interval(calls, participants, seed=seed)
    return out


def _classifier(records: Sequence[dict[str, list]]) -> dict[str, Any]:
    """ε̂ (each fold's own) on every participant's labelled trials: accuracies at 0.5 and the balanced accuracy with
    its interval over participants (the statistic vectorised over the resamples: each person's counts, summed over a
    resample's people, give the two shares as ratios of whole numbers, the floats the trials would give)."""
    from scipy.stats import bootstrap

    labels = np.array([x for r in records for x in r["labels"]])
    said = np.array([x for r in records for x in r["eps"]]) > 0.5
    who = np.array([x for r in records for x in r["participants"]])
    people = sorted(set(who.tolist()))
    # per person (columns in ``people``'s order): [encoding, not encoding, encoding said, not encoding not said]
    counts = np.array([[np.sum(mine & (labels == 1)), np.sum(mine & (labels == 0)), np.sum(mine & (labels == 1) & said),
                        np.sum(mine & (labels == 0) & ~said)] for mine in (who == p for p in people)]).T

    def balanced(idx: np.ndarray, axis: int = -1) -> np.ndarray:
        n1, n0, h1, h0 = counts[:, np.asarray(idx, dtype=int)].sum(axis=axis)
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where((n1 > 0) & (n0 > 0), 0.5 * (h1 / n1 + h0 / n0), np.nan)

    value = balanced(np.arange(len(people)))
    res = bootstrap((np.arange(len(people)),), balanced, vectorized=True, n_resamples=999, method="percentile",
                    random_state=np.random.default_rng(0))
    low, high = res.confidence_interval
    return {"accuracy_encoding": float(np.mean(said[labels == 1])),
            "accuracy_not_encoding": float(np.mean(~said[labels == 0])),
            "balanced_accuracy": float(value), "balanced_accuracy_ci": [float(low), float(high)],
            "n": int(len(labels))}


def with_interval(m: dict[str, Any], key: str, bold: bool = False) -> str:
    """A report's figure ``key`` with its 95 % interval (``key_ci``), as the cross-validated tables print it:
    ``0.912 (0.85–0.96)``, the figure in bold with ``bold``."""
    low, high = m[f"{key}_ci"]
    v = f"**{m[key]:.3f}**" if bold else f"{m[key]:.3f}"
    return f"{v} ({low:.2f}–{high:.2f})"


def cv_table(report: dict[str, Any], *, mean_c: str = "mean c") -> list[str]:
    """The lines of the cross-validated table (Markdown): every method in the registry's order, the trivial
    baseline, then the unaltered and recorded rows, each figure with its interval; ``mean_c``: the last column's
    heading (docs/person_table.py says there what person_shift puts in it)."""
    ci = with_interval
    out = ["| method | encodes (ε̂ > 0.5) | final ≤ 20 mm | plausible | **usable** | judge: encodes | "
           f"judge: told from own recorded | {mean_c} |",
           "|---|---|---|---|---|---|---|---|"]
    order = {name: k for k, name in enumerate(METHODS)}  # the registry's order, whatever order the JSON kept
    rows = sorted(report["methods"].items(), key=lambda kv: order.get(kv[0], len(order)))
    rows += [(f"{k} (trivial, c = 0)", v) for k, v in report["baseline"].items()]
    for name, m in rows:
        out.append(f"| `{name}` | {ci(m, 'success_rate')} | {ci(m, 'final_position_rate')} | "
                   f"{ci(m, 'plausible_rate')} | {ci(m, 'usable_rate', True)} | {ci(m, 'judge_encodes')} | "
                   f"{ci(m, 'discriminability')}, p {m['discriminability_p']:.2f} | {m['mean_c']:.3f} |")
    u, r = report["unaltered"], report["recorded"]
    out.append(f"| the same trials unaltered | — | — | — | — | {ci(u, 'judge_encodes')} | "
               f"{ci(u, 'discriminability')}, p {u['discriminability_p']:.2f} | 1 |")
    plausible, usable = ((ci(r, "plausible_rate"), ci(r, "usable_rate", True)) if "usable_rate" in r
                         else ("—", "—"))
    out.append(f"| their recorded movements that encode (n = {r['n']}) | — | — | {plausible} | {usable} | "
               f"{ci(r, 'judge_encodes')} | — | — |")
    return out


def format_cv_markdown(report: dict[str, Any]) -> str:
    """The cross-validated table as Markdown (docs/results.md quotes it): every method, the trivial baseline and the
    unaltered and recorded rows, each figure with its 95 % interval over participants."""
    ds, cv = report["dataset"], report["cv"]
    out = [f"*Cross-validation by participant: {cv['k']} folds, every one of the {ds['n_participants']} participants "
           f"tested once; e_des = {ds['e_des']}, n = {ds['n_evaluated']} trials; correctors "
           f"{'included' if cv['corrector'] else 'left out'}; intervals: 95 %, bootstrap over participants.*", ""]
    out += cv_table(report)
    c = report["classifier"]
    out.append("")
    out.append(f"ε̂ (each fold's own, {c.get('encoder', 'population')} encoder) on the tested participants: balanced "
               f"accuracy {c['balanced_accuracy']:.3f} ({c['balanced_accuracy_ci'][0]:.2f}–"
               f"{c['balanced_accuracy_ci'][1]:.2f}).")
    if "classifier_population" in report:
        p = report["classifier_population"]
        out.append(f"The population ε̂ trained on the same folds: {p['balanced_accuracy']:.3f} "
                   f"({p['balanced_accuracy_ci'][0]:.2f}–{p['balanced_accuracy_ci'][1]:.2f}).")
    return "\n".join(out)
