"""The paper's validation (Sec. V) on trials no choice has seen: alter every test trial that does not encode and
score the result, as the JSON of docs/design.md (``kinencode evaluate --json``).

Per method: the paper's rates; ``plausible_rate`` (every check of :func:`kinencode.model.plausibility.check`, every
sample of the movement, against the human ranges of the study's recorded trials outside the test split);
``usable_rate`` (encodes at 0.5, ends within δ_pos and plausible, at once); ``failing_checks`` ({check: trials});
``steps`` (jumps beyond the human range, at a switching instant or elsewhere: where the step is); and
``discriminability`` (:mod:`kinencode.model.judge`: altered test movements against recorded movements that encode
e_des of the participants outside the test split). ``unaltered.discriminability`` is the same judge on the test
split's recorded movements that encode e_des (the floor: real movements of that class, other people);
``unaltered.discriminability_source`` on the unaltered test trials that were altered (the class difference);
``baseline.reference_retimed`` is the trivial way to the rates: the retimed search with c = 0 (another person's
encoding movement whole, retimed).
"""

from __future__ import annotations

from typing import Any, Literal

import numpy as np
from tqdm.auto import tqdm

from kinencode import signals
from kinencode._threads import one_blas_thread
from kinencode.alter import retime
from kinencode.alter.alteration import Alteration
from kinencode.alter.online import OnlineConfig
from kinencode.alter.registry import alter, available_methods
from kinencode.errors import InputError
from kinencode.model import judge
from kinencode.model.decision import SUCCESS_THRESHOLD, score
from kinencode.model.bundle import Bundle
from kinencode.model.plausibility import CHECKS, HumanRanges, check, steps
from kinencode.trials import CONTRASTS, TrialSet

__all__ = ["available_methods", "evaluate", "format_markdown", "format_report", "judged_pools", "judging_ranges",
           "plausible", "usable_interval", "validation_trials"]

BASELINE = "reference_retimed"
"""The trivial baseline's name in the report."""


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


def judged_pools(bundle: Bundle, study: TrialSet, judged: TrialSet, same: bool,
                 e_des: int) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """(recorded, floor) for the judge: recorded movements that encode e_des of the participants outside the test
    split (what an altered movement claims to be), and the test split's own recorded movements that encode e_des (the
    floor: another person's real movement of that class). On another study: its trials outside ``judged``."""
    data = study.with_contrast(bundle.contrast) if bundle.contrast in CONTRASTS else study.labelled()
    test = set(bundle.validation_ids) if same else set(judged.ids)
    people = set(judged.participants.tolist())
    encoding = [t for t in data if t.label == e_des]
    recorded = [t.velocity for t in encoding if t.id not in test and t.participant not in people]
    if len(recorded) < judge.FOLDS:  # by trial (or too few people): every encoding trial outside the test split
        recorded = [t.velocity for t in encoding if t.id not in test]
    floor = [t.velocity for t in encoding if t.id in test] if same else []
    return recorded, floor


def _cut(v: np.ndarray) -> np.ndarray:
    return v[: int(signals.signal_length(v)) or len(v)]


def _scores(alts: list[Alteration], ranges: HumanRanges, recorded: list[np.ndarray], dt: float) -> dict[str, Any]:
    scores = np.array([a.score for a in alts])
    checks = [check(a, ranges) for a in alts]
    ok = np.array([all(c.passed for c in cs) for cs in checks])
    encodes = scores > SUCCESS_THRESHOLD
    ends = np.array([a.ends_on_object for a in alts])
    where = [steps(a, ranges) for a in alts]
    return {
        "success_rate": float(np.mean(encodes)),
        "success_rate_clipped": float(np.mean(scores > 0.9)),
        "final_position_rate": float(np.mean(ends)),
        "plausible_rate": float(np.mean(ok)),
        "usable_rate": float(np.mean(encodes & ends & ok)),
        "usable_interval": usable_interval(int(np.sum(encodes & ends & ok)), len(alts)),
        "mean_final_distance_m": float(np.mean([a.final_distance for a in alts])),
        "mean_c": float(np.mean([a.mean_c for a in alts])),
        "n": len(alts),
        "failing_checks": {name: int(sum(not c.passed for cs in checks for c in cs if c.name == name))
                           for name in CHECKS},
        "steps": {"trials_at_switching_instant": int(sum(any(s.at_switch for s in w) for w in where)),
                  "trials_elsewhere": int(sum(any(not s.at_switch for s in w) for w in where))},
        "discriminability": judge.discriminability([_cut(a.velocity) for a in alts], recorded, dt=dt),
    }


def usable_interval(usable: int, n: int) -> list[float]:
    """Wilson's 95 % interval [low, high] of a rate of ``usable`` in ``n`` trials (statsmodels). It treats the trials as
    independent; trials of one person are not, so with few test participants it understates the uncertainty."""
    from statsmodels.stats.proportion import proportion_confint

    if n == 0:
        return [0.0, 1.0]
    low, high = proportion_confint(usable, n, alpha=0.05, method="wilson")
    return [float(low), float(high)]


def _baseline(bundle: Bundle, trials: TrialSet, e_des: int) -> list[Alteration]:
    """The trivial baseline as Alterations: retimed search over the same candidates with c = 0."""
    out = []
    ids = bundle.tables[e_des].encoding_ids
    _, en = bundle.sets(e_des)
    for t in trials:
        r = retime.retimed(bundle, t, e_des, c=0.0)
        v_r = _cut(en[r.reference_index])
        h = max(len(r.velocity), t.n_samples, len(v_r))
        v_a, v_h, v_r = (signals.pad(x, h) for x in (r.velocity, t.velocity, v_r))
        p0 = t.position[0]
        p_a, p_h, p_r = (signals.integrate(x, p0, t.dt) for x in (v_a, v_h, v_r))
        out.append(Alteration(t, BASELINE, e_des, v_a, p_a, v_h, p_h, v_r, p_r,
                              ids[r.reference_index] if ids else str(r.reference_index), np.zeros(h),
                              np.zeros((h, 3)), r.eps, float(bundle.encoder.predict(t.velocity)),
                              float(np.linalg.norm(p_h[-1] - p_a[-1])), 0, r.reference_index))
    return out


def judging_ranges(bundle: Bundle, study: TrialSet, trials: TrialSet, held_out: bool) -> HumanRanges:
    """The human ranges ``evaluate`` judges plausibility against: those of the study's recorded trials outside the
    held-out ones (outside ``trials`` when the study is not the bundle's), or of the whole study when none is left."""
    held = set(bundle.validation_ids) if held_out else set(trials.ids)
    seen = study.subset([i for i, t in enumerate(study) if t.id not in held])
    return HumanRanges.from_trials(seen if len(seen) else study)


def evaluate(bundle: Bundle, study: TrialSet, *, e_des: int = 1, methods: tuple[str, ...] | None = None,
             online: OnlineConfig = OnlineConfig(), progress: bool = True,
             split: Literal["test", "select"] = "test", baseline: bool = True) -> dict[str, Any]:
    """The validation as the JSON of docs/design.md (plus the control contrast when the bundle has it)."""
    if methods is None:
        methods = available_methods(bundle, e_des)
    trials, held_out = validation_trials(bundle, study, e_des, split)
    recorded, floor = judged_pools(bundle, study, trials, held_out, e_des)
    ranges = judging_ranges(bundle, study, trials, held_out)
    ds = bundle.manifest["dataset"]
    sp = bundle.split
    name = ("paper" if sp["protocol"] == "paper" else split) if held_out else "other study"
    report: dict[str, Any] = {
        "dataset": {"n_train": int(ds["n_train"]), "n_validation": int(ds["n_validation"]), "contrast": bundle.contrast,
                    "split": name, "protocol": sp["protocol"], "n_select": int(sp["n_select"]),
                    "n_test": int(sp["n_test"]), "n_evaluated": len(trials), "held_out": held_out, "e_des": e_des,
                    "n_recorded_for_judge": len(recorded), "retimed_candidates":
                        int(bundle.manifest["config"].get("retimed_candidates", retime.CANDIDATES))},
        "classifier": dict(bundle.manifest["metrics"]["classifier"]),
        "methods": {},
    }
    with one_blas_thread:
        _run(report, bundle, trials, methods, e_des, online, ranges, recorded, study.dt, baseline, progress)
        u = report["unaltered"]
        u["discriminability_source"] = u.pop("discriminability")
        u["discriminability"] = (judge.discriminability(floor, recorded, dt=study.dt) if len(floor) >= 2
                                 else float("nan"))
        u["n_floor"] = len(floor)
    control = bundle.manifest["metrics"].get("control")
    if control:
        report["control"] = dict(control)
    return report


def _run(report: dict[str, Any], bundle: Bundle, trials: TrialSet, methods: tuple[str, ...], e_des: int,
         online: OnlineConfig, ranges: HumanRanges, recorded: list[np.ndarray], dt: float, baseline: bool,
         progress: bool) -> None:
    """Alter and score every trial by every method, the baseline and the unaltered floor, into ``report``."""
    bar = tqdm(total=(len(methods) + baseline) * len(trials), desc="evaluate", unit="trial", disable=not progress)
    for method in methods:
        alts = []
        for t in trials:
            alts.append(alter(bundle, t, method, e_des=e_des, online=online))
            bar.update(1)
        report["methods"][method] = _scores(alts, ranges, recorded, dt)
    if baseline:
        alts = _baseline(bundle, trials, e_des)
        bar.update(len(trials))
        report["baseline"] = {BASELINE: _scores(alts, ranges, recorded, dt)}
    bar.close()
    eps = np.atleast_1d(bundle.encoder.predict(trials.velocities()))
    report["unaltered"] = {
        "discriminability": judge.discriminability([t.velocity for t in trials], recorded, dt=dt),
        "plausible_rate": float(np.mean([all(c.passed for c in check(t, ranges)) for t in trials])),
        "success_rate": float(np.mean(score(eps, e_des) > SUCCESS_THRESHOLD)),
        "n": len(trials)}


def format_report(report: dict[str, Any]) -> str:
    """The readable table printed beside the JSON."""
    ds, cl = report["dataset"], report["classifier"]
    lines = [f"contrast {ds['contrast']}: {ds['n_train']} training trials, split {ds['split']} "
             f"(protocol {ds['protocol']}; {ds['n_select']} select, {ds['n_test']} test); {ds['n_evaluated']} "
             f"trials altered (e_des = {ds['e_des']}); judge against {ds['n_recorded_for_judge']} recorded trials that "
             f"encode",
             f"classifier at 0.5: encoding {cl['accuracy_encoding']:.3f}, not {cl['accuracy_not_encoding']:.3f}; "
             f"clipped: {cl['clipped_accuracy_encoding']:.3f} / {cl['clipped_accuracy_not_encoding']:.3f}, "
             f"undecided {cl['undecided_rate']:.3f}"]
    if "control" in report:
        c = report["control"]
        lines.append(f"control {c['contrast']}: encoding {c['accuracy_encoding']:.3f}, not {c['accuracy_not_encoding']:.3f}"
                     + (f"; CS- trials called encoding by the main classifier: {c['cs-_called_encoding_rate']:.3f}"
                        if "cs-_called_encoding_rate" in c else ""))
    lines.append("")
    lines.append(f"{'method':<25}{'success':>9}{'clipped':>9}{'final<=20mm':>13}{'plausible':>11}{'usable':>8}"
                 f"{'discrim':>9}{'final mm':>10}{'mean c':>8}{'n':>5}  failing checks")
    for name, m in _rows(report):
        fails = ", ".join(f"{k} {v}" for k, v in m["failing_checks"].items() if v)
        lines.append(f"{name:<25}{m['success_rate']:>9.3f}{m['success_rate_clipped']:>9.3f}{m['final_position_rate']:>13.3f}"
                     f"{m['plausible_rate']:>11.3f}{m['usable_rate']:>8.3f}{m['discriminability']:>9.3f}"
                     f"{1000 * m['mean_final_distance_m']:>10.1f}{m['mean_c']:>8.3f}{m['n']:>5}  {fails}")
    u = report["unaltered"]
    lines.append(f"{'unaltered (own movement)':<25}{u['success_rate']:>9.3f}{'':>9}{'':>13}{u['plausible_rate']:>11.3f}"
                 f"{'':>8}{u['discriminability_source']:>9.3f}{'':>10}{'':>8}{u['n']:>5}")
    lines.append(f"{'encoding test (floor)':<25}{'':>9}{'':>9}{'':>13}{'':>11}{'':>8}"
                 f"{u['discriminability']:>9.3f}{'':>10}{'':>8}{u['n_floor']:>5}")
    return "\n".join(lines)


def _rows(report: dict[str, Any]) -> list[tuple[str, dict[str, Any]]]:
    return list(report["methods"].items()) + [(f"{k} (trivial, c = 0)", v) for k, v in report.get("baseline", {}).items()]


def format_markdown(report: dict[str, Any]) -> str:
    """The evaluation table as Markdown, as the README quotes it (`kinencode evaluate --markdown`)."""
    ds = report["dataset"]
    out = [f"*{ds['split']} split ({ds['protocol']} protocol), e_des = {ds['e_des']}, n = {ds['n_evaluated']}; "
           f"`offline_retimed` over {ds['retimed_candidates']} candidates; judge against "
           f"{ds['n_recorded_for_judge']} recorded trials that encode e_des, of other participants.*", "",
           "| method | encodes (ε̂ > 0.5) | clipped (ε̂ > 0.9) | final ≤ 20 mm | plausible | **usable** (95 % interval) | "
           "discriminability | mean final distance | mean c |",
           "|---|---|---|---|---|---|---|---|---|"]
    for name, m in _rows(report):
        out.append(f"| `{name}` | {m['success_rate']:.3f} | {m['success_rate_clipped']:.3f} | "
                   f"{m['final_position_rate']:.3f} | {m['plausible_rate']:.3f} | **{m['usable_rate']:.3f}** "
                   f"({m['usable_interval'][0]:.2f}–{m['usable_interval'][1]:.2f}) | "
                   f"{m['discriminability']:.3f} | {1000 * m['mean_final_distance_m']:.1f} mm | {m['mean_c']:.3f} |")
    u = report["unaltered"]
    out.append(f"| the same test trials unaltered | {u['success_rate']:.3f} | — | — | {u['plausible_rate']:.3f} | — | "
               f"{u['discriminability_source']:.3f} | — | 1 |")
    out.append(f"| recorded test trials that encode (the judge's floor, n = {u['n_floor']}) | — | — | — | — | — | "
               f"{u['discriminability']:.3f} | — | — |")
    return "\n".join(out)
