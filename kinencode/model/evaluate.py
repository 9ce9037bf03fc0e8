"""The paper's validation (Sec. V) on trials no choice has seen: alter every test trial that does not encode and
score the result, as the JSON of docs/design.md (``kinencode evaluate --json``).

Per method: the paper's rates; ``plausible_rate`` (every check of :func:`kinencode.model.plausibility.check`, every
sample of the movement, against the human ranges of the study's recorded trials of the participants outside the
test split); ``usable_rate`` (encodes at 0.5, ends within δ_pos and plausible, at once) with Wilson's interval over
trials (``usable_interval``) and the bootstrap over participants (``usable_rate_ci``); ``failing_checks`` ({check:
trials}); ``steps`` (jumps beyond the human range, at a switching instant or elsewhere). Two judges that no method
uses to choose (:mod:`kinencode.model.judge`):

- ``discriminability``: the identity-balanced realism judge, the altered movements against the same participants'
  own recorded movements that encode e_des (folds grouped by participant; 0.5 = indistinguishable), with
  ``discriminability_p`` and ``discriminability_chance`` from label permutations within each participant;
- ``judge_encodes``: the share an encoding judge trained on the participants outside the test split calls e_des,
  reading each movement against the person's own neutral reaches (``judge_encodes_uncentred`` without).

``unaltered`` holds the same figures for the test trials as recorded (``discriminability``: the class difference the
alteration has to cross), ``recorded`` the judge's share for the test participants' recorded movements that encode
(its sensitivity on people it never saw), ``identity_baseline`` the old judge of the test participants' own
encoding movements against other people's (what recognising who moved is worth). ``baseline`` is the trivial way to
the rates, a registry entry (:func:`kinencode.alter.registry.baselines`): the retimed search with c = 0.
:mod:`kinencode.model.crossval` runs all of it once per fold of participants.
"""

from __future__ import annotations

from typing import Any, Literal

import numpy as np
from tqdm.auto import tqdm

from kinencode._threads import one_blas_thread
from kinencode.alter import retime
from kinencode.alter.alteration import Alteration
from kinencode.alter.online import OnlineConfig
from kinencode.alter.registry import alter, available_methods, baselines
from kinencode.errors import InputError
from kinencode.model import judge
from kinencode.model.bundle import Bundle
from kinencode.model.decision import SUCCESS_THRESHOLD, score
from kinencode.model.plausibility import HumanRanges, check
from kinencode.model.scoring import Scored, rates, score_alterations
from kinencode.trials import CONTRASTS, TrialSet

__all__ = ["EncodingCalls", "available_methods", "evaluate", "format_markdown", "format_report", "judged_pools",
           "judging_ranges", "plausible", "usable_interval", "validation_trials"]

BASELINE = "reference_retimed"
"""The trivial baseline's name in the report (the registry's entry)."""


def plausible(alteration: Alteration, ranges: HumanRanges) -> bool:
    """Every plausibility check passes (every sample judged)."""
    return all(c.passed for c in check(alteration, ranges))


def _same_study(bundle: Bundle, study: TrialSet) -> bool:
    return study.fingerprint() == bundle.manifest["dataset"]["fingerprint"]


def validation_trials(bundle: Bundle, study: TrialSet, e_des: int = 1,
                      split: Literal["test", "select"] = "test") -> tuple[TrialSet, bool]:
    """The study's trials that do not encode e_des in the bundle's ``split`` (test: only reports; select: chose);
    (trials, is_held_out). On a study other than the bundle's, every trial of it that does not encode."""
    data = study.with_contrast(bundle.contrast) if bundle.contrast in CONTRASTS else study.labelled()
    not_enc = data.partition(e_des)[1]
    same = _same_study(bundle, study)
    if same:
        held = set(bundle.validation_ids if split == "test" else bundle.select_ids)
        not_enc = not_enc.subset([i for i, t in enumerate(not_enc) if t.id in held])
    if len(not_enc) == 0:
        raise InputError(f"{study.name or 'the study'}: no trial that does not encode e_des={e_des} to validate on")
    return not_enc, same


def _data(bundle: Bundle, study: TrialSet) -> TrialSet:
    """The study's labelled trials in the bundle's contrast."""
    return study.with_contrast(bundle.contrast) if bundle.contrast in CONTRASTS else study.labelled()


def _held_out(bundle: Bundle, study: TrialSet, trials: TrialSet, same: bool) -> TrialSet:
    """Every trial of the study that belongs to the held-out part: on the bundle's own study split by participant,
    every trial (any label) of the test participants; else the test trials themselves (``trials`` on another
    study)."""
    if not same:
        held = set(trials.ids)
        return study.subset([i for i, t in enumerate(study) if t.id in held])
    if bundle.split.get("protocol") == "participant":
        people = set(bundle.split.get("test_participants", ()))
        return study.subset([i for i, t in enumerate(study) if t.participant in people])
    held = set(bundle.validation_ids)
    return study.subset([i for i, t in enumerate(study) if t.id in held])


def judged_pools(bundle: Bundle, study: TrialSet, judged: TrialSet, same: bool,
                 e_des: int) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """(others, own) recorded movements that encode e_des: of the participants outside the test split, and of the
    test participants themselves (on another study: outside and inside ``judged``). The old judge of ``own``
    against ``others`` is the report's ``identity_baseline``: what recognising who moved is worth."""
    people = set(judged.participants.tolist())
    held = set(_held_out(bundle, study, judged, same).ids)
    encoding = [t for t in _data(bundle, study) if t.label == e_des]
    others = [t.velocity for t in encoding if t.id not in held and t.participant not in people]
    own = [t.velocity for t in encoding if t.participant in people]
    return others, own


def usable_interval(usable: int, n: int) -> list[float]:
    """Wilson's 95 % interval [low, high] of a rate of ``usable`` in ``n`` trials (statsmodels). It treats the trials as
    independent; trials of one person are not, so with few test participants it understates the uncertainty (the
    report's ``usable_rate_ci`` resamples participants instead)."""
    from statsmodels.stats.proportion import proportion_confint

    if n == 0:
        return [0.0, 1.0]
    low, high = proportion_confint(usable, n, alpha=0.05, method="wilson")
    return [float(low), float(high)]


def judging_ranges(bundle: Bundle, study: TrialSet, trials: TrialSet, held_out: bool) -> HumanRanges:
    """The human ranges ``evaluate`` judges plausibility against: those of the study's recorded trials outside the
    held-out part (every trial of the test participants, any label, when the split is by participant; outside
    ``trials`` when the study is not the bundle's), or of the whole study when none is left."""
    held = set(_held_out(bundle, study, trials, held_out).ids)
    seen = study.subset([i for i, t in enumerate(study) if t.id not in held])
    return HumanRanges.from_trials(seen if len(seen) else study)


class EncodingCalls:
    """The encoding judge's verdicts (bool per movement: called e_des), trained once on ``learn_from``'s recorded
    trials, reading each movement against its person's reaches in ``neutral_pool`` ("centred") and as it is
    ("uncentred"): called for every method of a report, the judges are fitted and the people's neutral means taken
    once, not once per method."""

    READINGS = ("centred", "uncentred")

    def __init__(self, learn_from: TrialSet, neutral_pool: TrialSet) -> None:
        self.dt = learn_from.dt
        rows = judge.features([t.velocity for t in learn_from], self.dt)  # both readings learn from the same rows
        self.judges = {reading: judge.EncodingJudge(learn_from, dt=self.dt, centred=reading == "centred", rows=rows)
                       for reading in self.READINGS}
        self.means = judge.neutral_means(neutral_pool, self.dt)

    def __call__(self, velocities: list[np.ndarray], participants: list[str], e_des: int, *,
                 rows: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """Both readings' verdicts on the movements (``rows``: their features at :attr:`dt`, when computed)."""
        x = judge.features(velocities, self.dt) if rows is None else rows
        return {reading: j.calls_on(x, participants, e_des, self.means) for reading, j in self.judges.items()}


def evaluate(bundle: Bundle, study: TrialSet, *, e_des: int = 1, methods: tuple[str, ...] | None = None,
             online: OnlineConfig = OnlineConfig(), progress: bool = True,
             split: Literal["test", "select"] = "test", baseline: bool = True,
             permutations: int = judge.PERMUTATIONS) -> dict[str, Any]:
    """The validation as the JSON of docs/design.md (plus the control contrast when the bundle has it)."""
    if methods is None:
        methods = available_methods(bundle, e_des)
    trials, held_out = validation_trials(bundle, study, e_des, split)
    ranges = judging_ranges(bundle, study, trials, held_out)
    data = _data(bundle, study)
    held = set(_held_out(bundle, study, trials, held_out).ids)
    tested = set(trials.participants.tolist())
    with one_blas_thread:
        scored = alter_all(bundle, trials, methods + (baselines() if baseline else ()), e_des, online, ranges,
                           progress=progress)
        judged = judge_report(scored, data.subset([i for i, t in enumerate(data) if t.participant in tested]), trials,
                              data.subset([i for i, t in enumerate(data) if t.id not in held]), e_des,
                              permutations=permutations)
        others, own = judged_pools(bundle, study, trials, held_out, e_des)
        identity = judge.discriminability(own, others, dt=study.dt) if min(len(own), len(others)) >= 2 else float("nan")
    report = _report_head(bundle, study, trials, held_out, split, e_des)
    for name, figures in judged["methods"].items():
        usable = int(scored[name].usable.sum())
        report["baseline" if name in baselines() else "methods"][name] = {
            **rates(scored[name], intervals=True), "usable_interval": usable_interval(usable, len(scored[name])),
            **figures}
    report["unaltered"] = {**judged["unaltered"], **_unaltered_rates(bundle, trials, ranges, e_des)}
    report["recorded"] = judged["recorded"]
    report["identity_baseline"] = identity
    control = bundle.manifest["metrics"].get("control")
    if control:
        report["control"] = dict(control)
    return report


def _report_head(bundle: Bundle, study: TrialSet, trials: TrialSet, held_out: bool, split: str,
                 e_des: int) -> dict[str, Any]:
    """The report's dataset and classifier parts, and empty method tables."""
    ds, sp = bundle.manifest["dataset"], bundle.split
    name = ("paper" if sp["protocol"] == "paper" else split) if held_out else "other study"
    return {
        "dataset": {"n_train": int(ds["n_train"]), "n_validation": int(ds["n_validation"]), "contrast": bundle.contrast,
                    "split": name, "protocol": sp["protocol"], "n_select": int(sp["n_select"]),
                    "n_test": int(sp["n_test"]), "n_evaluated": len(trials), "held_out": held_out, "e_des": e_des,
                    "test_participants": sorted(set(trials.participants.tolist())),
                    "retimed_candidates": int(bundle.manifest["config"].get("retimed_candidates", retime.CANDIDATES))},
        "classifier": dict(bundle.manifest["metrics"]["classifier"]),
        "methods": {}, "baseline": {},
    }


def alter_all(bundle: Bundle, trials: TrialSet, methods: tuple[str, ...], e_des: int, online: OnlineConfig,
              ranges: HumanRanges, *, progress: bool = True, bar: Any = None) -> dict[str, Scored]:
    """Every trial altered by every method (and baseline) and scored against ``ranges``, by method."""
    own_bar = bar is None
    if own_bar:
        bar = tqdm(total=len(methods) * len(trials), desc="evaluate", unit="trial", disable=not progress)
    out = {}
    for method in methods:
        alts = []
        for t in trials:
            alts.append(alter(bundle, t, method, e_des=e_des, online=online))
            bar.update(1)
        out[method] = score_alterations(alts, ranges, method=method, e_des=e_des)
    if own_bar:
        bar.close()
    return out


def judge_report(scored: dict[str, Scored], own: TrialSet, unaltered: TrialSet, learn_from: TrialSet, e_des: int,
                 *, permutations: int = judge.PERMUTATIONS) -> dict[str, Any]:
    """Both judges' figures for every method, for the unaltered trials and for the people's recorded movements.

    ``own``: the judged participants' labelled recorded trials (their encoding ones are what an altered movement is
    told from; all of them are the reaches the encoding judge reads a person against); ``unaltered``: the trials
    that were altered, as recorded; ``learn_from``: the recorded trials the encoding judge is trained on (people
    outside those judged).
    """
    encoding = own.subset([i for i, t in enumerate(own) if t.label == e_des])
    dt = own.dt
    recorded = judge.Judged.recorded(encoding).with_features(dt)  # told from by every method: featured once
    encoding_calls = EncodingCalls(learn_from, own)

    def both(judged: judge.Judged) -> dict[str, Any]:
        out: dict[str, Any] = {}
        judged = judged.with_features(dt)  # both judges read the same features
        if len(judged) >= 2 and len(encoding) >= 2 and len(set(judged.participants) & set(encoding.participants)) >= 2:
            r = judge.identity_balanced(judged, recorded, dt=dt, permutations=permutations)
            out.update(discriminability=r["discriminability"], discriminability_ci=r["discriminability_ci"],
                       discriminability_p=r["p"], discriminability_chance=r["chance"])
        else:
            out.update(discriminability=float("nan"), discriminability_ci=[float("nan")] * 2,
                       discriminability_p=float("nan"), discriminability_chance=float("nan"))
        calls = encoding_calls(judged.velocities, judged.participants, e_des,
                               rows=judged.feature_rows(range(len(judged)), encoding_calls.dt))
        out.update(judge_encodes=_share(calls["centred"]), judge_encodes_uncentred=_share(calls["uncentred"]))
        return out

    methods = {name: both(judge.Judged(s.velocities, s.participants, [frozenset({r}) for r in s.references]))
               for name, s in scored.items()}
    rec_calls = encoding_calls(recorded.velocities, recorded.participants, e_des,
                               rows=recorded.feature_rows(range(len(recorded)), encoding_calls.dt))
    return {"methods": methods, "unaltered": both(judge.Judged.recorded(unaltered)),
            "recorded": {"judge_encodes": _share(rec_calls["centred"]),
                         "judge_encodes_uncentred": _share(rec_calls["uncentred"]), "n": len(encoding)}}


def _share(flags: np.ndarray) -> float:
    """The share of True flags (NaN of none)."""
    return float(np.mean(flags)) if len(flags) else float("nan")


def _unaltered_rates(bundle: Bundle, trials: TrialSet, ranges: HumanRanges, e_des: int) -> dict[str, Any]:
    """ε̂'s and the checks' figures of the unaltered test trials."""
    eps = np.atleast_1d(bundle.encoder.predict(trials.velocities()))
    return {"plausible_rate": float(np.mean([all(c.passed for c in check(t, ranges)) for t in trials])),
            "success_rate": float(np.mean(score(eps, e_des) > SUCCESS_THRESHOLD)), "n": len(trials)}


def format_report(report: dict[str, Any]) -> str:
    """The readable table printed beside the JSON."""
    ds, cl = report["dataset"], report["classifier"]
    lines = [f"contrast {ds['contrast']}: {ds['n_train']} training trials, split {ds['split']} "
             f"(protocol {ds['protocol']}; {ds['n_select']} select, {ds['n_test']} test); {ds['n_evaluated']} "
             f"trials altered (e_des = {ds['e_des']}) of {', '.join(ds['test_participants'])}",
             f"classifier at 0.5: encoding {cl['accuracy_encoding']:.3f}, not {cl['accuracy_not_encoding']:.3f}; "
             f"clipped: {cl['clipped_accuracy_encoding']:.3f} / {cl['clipped_accuracy_not_encoding']:.3f}, "
             f"undecided {cl['undecided_rate']:.3f}"]
    if "control" in report:
        c = report["control"]
        lines.append(f"control {c['contrast']}: encoding {c['accuracy_encoding']:.3f}, "
                     f"not {c['accuracy_not_encoding']:.3f}"
                     + (f"; CS- trials called encoding by the main classifier: {c['cs-_called_encoding_rate']:.3f}"
                        if "cs-_called_encoding_rate" in c else ""))
    lines.append("")
    lines.append(f"{'method':<27}{'success':>8}{'final<=20mm':>12}{'plausible':>10}{'usable':>7}{'(participants)':>15}"
                 f"{'judge enc':>10}{'discrim':>8}{'p':>6}{'mean c':>7}{'n':>5}  failing checks")
    for name, m in _rows(report):
        fails = ", ".join(f"{k} {v}" for k, v in m["failing_checks"].items() if v)
        low, high = m["usable_rate_ci"]
        lines.append(f"{name:<27}{m['success_rate']:>8.3f}{m['final_position_rate']:>12.3f}{m['plausible_rate']:>10.3f}"
                     f"{m['usable_rate']:>7.3f}{f'{low:.2f}-{high:.2f}':>15}{m['judge_encodes']:>10.3f}"
                     f"{m['discriminability']:>8.3f}{m['discriminability_p']:>6.2f}{m['mean_c']:>7.3f}{m['n']:>5}  "
                     f"{fails}")
    u, r = report["unaltered"], report["recorded"]
    lines.append(f"{'unaltered (as recorded)':<27}{u['success_rate']:>8.3f}{'':>12}{u['plausible_rate']:>10.3f}{'':>7}"
                 f"{'':>15}{u['judge_encodes']:>10.3f}{u['discriminability']:>8.3f}{u['discriminability_p']:>6.2f}"
                 f"{'':>7}{u['n']:>5}")
    lines.append(f"{'recorded, encoding':<27}{'':>8}{'':>12}{'':>10}{'':>7}{'':>15}{r['judge_encodes']:>10.3f}"
                 f"{'':>8}{'':>6}{'':>7}{r['n']:>5}")
    lines.append(f"identity baseline (the test participants' encoding movements against other people's, the old "
                 f"judge): {report['identity_baseline']:.3f}")
    return "\n".join(lines)


def _rows(report: dict[str, Any]) -> list[tuple[str, dict[str, Any]]]:
    return list(report["methods"].items()) + [(f"{k} (trivial, c = 0)", v)
                                              for k, v in report.get("baseline", {}).items()]


def format_markdown(report: dict[str, Any]) -> str:
    """The evaluation table as Markdown, as docs quote it (`kinencode evaluate --markdown`)."""
    ds = report["dataset"]
    out = [f"*{ds['split']} split ({ds['protocol']} protocol), e_des = {ds['e_des']}, "
           f"n = {ds['n_evaluated']} trials of "
           f"{len(ds['test_participants'])} participants; `offline_retimed` over {ds['retimed_candidates']} "
           f"candidates.*", "",
           "| method | encodes (ε̂ > 0.5) | clipped (ε̂ > 0.9) | final ≤ 20 mm | plausible | **usable** (95 %, over "
           "participants) | judge: encodes | judge: told from own recorded (p) | mean final distance | mean c |",
           "|---|---|---|---|---|---|---|---|---|---|"]
    for name, m in _rows(report):
        low, high = m["usable_rate_ci"]
        out.append(f"| `{name}` | {m['success_rate']:.3f} | {m['success_rate_clipped']:.3f} | "
                   f"{m['final_position_rate']:.3f} | {m['plausible_rate']:.3f} | **{m['usable_rate']:.3f}** "
                   f"({low:.2f}–{high:.2f}) | {m['judge_encodes']:.3f} | {m['discriminability']:.3f} "
                   f"({m['discriminability_p']:.2f}) | {1000 * m['mean_final_distance_m']:.1f} mm | "
                   f"{m['mean_c']:.3f} |")
    u, r = report["unaltered"], report["recorded"]
    out.append(f"| the same trials unaltered | {u['success_rate']:.3f} | — | — | {u['plausible_rate']:.3f} | — | "
               f"{u['judge_encodes']:.3f} | {u['discriminability']:.3f} ({u['discriminability_p']:.2f}) | — | 1 |")
    out.append(f"| their recorded movements that encode (n = {r['n']}) | — | — | — | — | — | "
               f"{r['judge_encodes']:.3f} | "
               f"— | — | — |")
    return "\n".join(out)
