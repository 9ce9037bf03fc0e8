"""The paper's validation (Sec. V): alter every validation trial that does not encode and score the result.

The methods and how each is scored are those of :mod:`kinencode.alter.alteration`. Beside the paper's rates, each method
gets the figure of merit of issue 11: ``plausible_rate`` (every check of :func:`kinencode.model.plausibility.check`
passes against the study's own unaltered trials' ranges, every trial of the study, any label, as
``stimuli.human_ranges`` takes them; the jumps at T0, at every change of c and at every change of the correction
α or gain, where a step can appear) and ``usable_rate`` (encodes at 0.5, ends within δ_pos and plausible, at once).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from tqdm.auto import tqdm

from kinencode.alter.alteration import Alteration
from kinencode.alter.registry import alter, available_methods
from kinencode.model.bundle import Bundle
from kinencode.model.encoder import SUCCESS_THRESHOLD
from kinencode.errors import InputError
from kinencode.alter.online import OnlineConfig
from kinencode.model.plausibility import HumanRanges, check
from kinencode.trials import CONTRASTS, TrialSet

__all__ = ["available_methods", "evaluate", "format_report", "plausible", "validation_trials"]


def plausible(alteration: Alteration, ranges: HumanRanges) -> bool:
    """Every plausibility check passes (the jumps taken at every switching instant: T0, c, α or the gain)."""
    return all(c.passed for c in check(alteration, ranges))


def validation_trials(bundle: Bundle, study: TrialSet, e_des: int = 1) -> tuple[TrialSet, bool]:
    """The study's trials that do not encode e_des and were held out from training; (trials, is_held_out).

    When the study is not the one the bundle was trained on, every trial of it that does not encode is used.
    """
    data = study.with_contrast(bundle.contrast) if bundle.contrast in CONTRASTS else study.labelled()
    not_enc = data.partition(e_des)[1]
    same = study.fingerprint() == bundle.manifest["dataset"]["fingerprint"]
    if same:
        held = set(bundle.validation_ids)
        not_enc = not_enc.subset([i for i, t in enumerate(not_enc) if t.id in held])
    if len(not_enc) == 0:
        raise InputError(f"{study.name or 'the study'}: no trial that does not encode e_des={e_des} to validate on")
    return not_enc, same


def evaluate(bundle: Bundle, study: TrialSet, *, e_des: int = 1, methods: tuple[str, ...] | None = None,
             online: OnlineConfig = OnlineConfig(), progress: bool = True) -> dict[str, Any]:
    """The paper's validation as the JSON of docs/design.md (plus the control contrast when the bundle has it)."""
    if methods is None:
        methods = available_methods(bundle, e_des)
    trials, held_out = validation_trials(bundle, study, e_des)
    ranges = HumanRanges.from_trials(study)
    ds = bundle.manifest["dataset"]
    report: dict[str, Any] = {
        "dataset": {"n_train": int(ds["n_train"]), "n_validation": int(ds["n_validation"]), "contrast": bundle.contrast,
                    "n_evaluated": len(trials), "held_out": held_out, "e_des": e_des},
        "classifier": dict(bundle.manifest["metrics"]["classifier"]),
        "methods": {},
    }
    bar = tqdm(total=len(methods) * len(trials), desc="evaluate", unit="trial", disable=not progress)
    for method in methods:
        alts = []
        for t in trials:
            alts.append(alter(bundle, t, method, e_des=e_des, online=online))
            bar.update(1)
        scores = np.array([a.score for a in alts])
        final = np.array([a.final_distance for a in alts])
        ok = np.array([plausible(a, ranges) for a in alts])
        encodes = scores > SUCCESS_THRESHOLD
        ends = np.array([a.ends_on_object for a in alts])
        report["methods"][method] = {
            "success_rate": float(np.mean(encodes)),
            "success_rate_clipped": float(np.mean(scores > 0.9)),
            "final_position_rate": float(np.mean(ends)),
            "plausible_rate": float(np.mean(ok)),
            "usable_rate": float(np.mean(encodes & ends & ok)),
            "mean_final_distance_m": float(np.mean(final)),
            "mean_c": float(np.mean([a.mean_c for a in alts])),
            "n": len(alts),
        }
    bar.close()
    control = bundle.manifest["metrics"].get("control")
    if control:
        report["control"] = dict(control)
    return report


def format_report(report: dict[str, Any]) -> str:
    """The readable table printed beside the JSON."""
    ds, cl = report["dataset"], report["classifier"]
    lines = [f"contrast {ds['contrast']}: {ds['n_train']} training, {ds['n_validation']} validation trials; "
             f"{ds['n_evaluated']} {'held-out ' if ds['held_out'] else ''}trials altered (e_des = {ds['e_des']})",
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
                 f"{'final mm':>10}{'mean c':>8}{'n':>5}")
    for name, m in report["methods"].items():
        lines.append(f"{name:<25}{m['success_rate']:>9.3f}{m['success_rate_clipped']:>9.3f}{m['final_position_rate']:>13.3f}"
                     f"{m['plausible_rate']:>11.3f}{m['usable_rate']:>8.3f}"
                     f"{1000 * m['mean_final_distance_m']:>10.1f}{m['mean_c']:>8.3f}{m['n']:>5}")
    return "\n".join(lines)
