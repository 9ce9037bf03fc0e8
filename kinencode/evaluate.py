"""The paper's validation (Sec. V): alter every validation trial that does not encode and score the result.

Methods: ``offline_exact`` (problem (8) solved for the trial itself, v_r = proj_{D_e}(v_h)), ``offline_table``
(ŵ of eq. (11)), ``online`` (Sec. III-C) and ``online_corrector`` (Sec. IV), each giving altered velocities v_a.

Success is ``score(ε̂(v_a)) > 0.5`` and, clipped, ``> 0.9`` (score = ε̂ for e_des = 1, 1 − ε̂ for e_des = 0).
For the online methods ε̂ is taken on v_a cut to the reference's length, as the reference implementation does;
for the offline methods on the whole blend, the signal problem (8) judged. Final position: ``‖p_h(H−1) −
p_a(H−1)‖ ≤ δ_pos`` with H = max(len v_r, len v_h) and positions integrated from the person's start.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
from tqdm.auto import tqdm

from kinencode import blending, signals
from kinencode.bundle import Bundle
from kinencode.online import AlteredTrial, OnlineConfig, alter_online
from kinencode.trials import CONTRASTS, Trial, TrialSet
from kinencode.errors import InputError

__all__ = ["METHODS", "Alteration", "alter", "evaluate", "format_report", "validation_trials"]

METHODS = ("offline_exact", "offline_table", "online", "online_corrector")
DELTA_POS = 0.020
"""δ_pos [m]: the terminal condition's radius (20 mm)."""


@dataclasses.dataclass(frozen=True)
class Alteration:
    """One altered movement: the signals on a common horizon H and the figures the paper scores."""

    trial: Trial
    method: str
    e_des: int
    velocity: np.ndarray
    position: np.ndarray
    human_velocity: np.ndarray
    human_position: np.ndarray
    reference_velocity: np.ndarray
    reference_position: np.ndarray
    reference_id: str
    c: np.ndarray
    alpha: np.ndarray
    eps: float
    eps_original: float
    final_distance: float
    t0: int = 0

    @property
    def score(self) -> float:
        """How strongly ε̂ says e_des for the altered movement."""
        return float(blending.score(self.eps, self.e_des))

    @property
    def mean_c(self) -> float:
        """Mean c over the altered samples (from T0 on for the online methods)."""
        return float(np.mean(self.c[self.t0:])) if len(self.c) > self.t0 else 1.0

    @property
    def distance_to_human(self) -> float:
        """dist(v_h, v_a) [m/s, L2 over the signal]."""
        return float(signals.dist(self.human_velocity, self.velocity))


def _padded(v: np.ndarray, h: int) -> np.ndarray:
    out = np.zeros((h, 3))
    out[: min(h, len(v))] = v[:h]
    return out


def alter(bundle: Bundle, trial: Trial, method: str = "online", *, e_des: int = 1,
          online: OnlineConfig = OnlineConfig(), c: float | None = None) -> Alteration:
    """Alter one trial with a method of :data:`METHODS`; ``c`` forces the blend weight of the offline methods."""
    if method not in METHODS:
        raise InputError(f"unknown method {method!r}; choose one of {', '.join(METHODS)}")
    ne, en = bundle.sets(e_des)
    enc = bundle.encoder
    eps_orig = float(enc.predict(trial.velocity))
    if method.startswith("online"):
        alt: AlteredTrial = alter_online(trial, bundle.tables[e_des], ne, en, config=online,
                                         corrector=_corrector(bundle, method))
        ref_len = int(signals.signal_length(alt.reference_velocity))
        eps = float(enc.predict(alt.velocity[: max(ref_len, 1)]))
        ref_id = bundle.tables[e_des].encoding_ids[alt.reference_index] if bundle.tables[e_des].encoding_ids else str(alt.reference_index)
        return Alteration(trial, method, e_des, alt.velocity, alt.position, alt.human_velocity, alt.human_position,
                          alt.reference_velocity, alt.reference_position, ref_id, alt.c, alt.alpha, eps, eps_orig,
                          float(np.linalg.norm(alt.human_position[-1] - alt.position[-1])), online.t0)
    h = max(bundle.horizon, trial.n_samples)
    v_h = _padded(trial.velocity, h)
    en_h = np.pad(en, ((0, 0), (0, h - en.shape[1]), (0, 0)))
    j, _ = signals.proj(v_h, en_h)
    v_r = en_h[j]
    if c is None:
        if method == "offline_exact":
            c, _ = blending.best_c(enc, v_h, v_r, e_des=e_des)
        else:
            ne_h = np.pad(ne, ((0, 0), (0, h - ne.shape[1]), (0, 0)))
            c, _, _ = blending.w_hat(bundle.tables[e_des], ne_h, en_h, v_h)
    v_a = blending.blend(v_h, v_r, c)
    horizon = max(trial.n_samples, int(signals.signal_length(v_r)))
    v_a, v_h, v_r = v_a[:horizon], v_h[:horizon], v_r[:horizon]
    p0 = trial.position[0]
    p_a, p_h, p_r = (signals.integrate(x, p0, trial.dt) for x in (v_a, v_h, v_r))
    ref_ids = bundle.tables[e_des].encoding_ids
    return Alteration(trial, method, e_des, v_a, p_a, v_h, p_h, v_r, p_r, ref_ids[j] if ref_ids else str(j),
                      np.full(horizon, float(c)), np.zeros((horizon, 3)), float(enc.predict(v_a)), eps_orig,
                      float(np.linalg.norm(p_h[-1] - p_a[-1])))


def _corrector(bundle: Bundle, method: str):
    if method != "online_corrector":
        return None
    if bundle.corrector is None:
        raise InputError("method online_corrector needs a bundle trained with the corrector")
    return bundle.corrector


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
    """The paper's validation as the JSON of DESIGN.md (plus the control contrast when the bundle has it)."""
    if methods is None:
        methods = tuple(m for m in METHODS if m != "online_corrector" or bundle.corrector is not None)
    trials, held_out = validation_trials(bundle, study, e_des)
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
        report["methods"][method] = {
            "success_rate": float(np.mean(scores > 0.5)),
            "success_rate_clipped": float(np.mean(scores > 0.9)),
            "final_position_rate": float(np.mean(final <= DELTA_POS)),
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
    lines.append(f"{'method':<18}{'success':>9}{'clipped':>9}{'final<=20mm':>13}{'final mm':>10}{'mean c':>8}{'n':>5}")
    for name, m in report["methods"].items():
        lines.append(f"{name:<18}{m['success_rate']:>9.3f}{m['success_rate_clipped']:>9.3f}{m['final_position_rate']:>13.3f}"
                     f"{1000 * m['mean_final_distance_m']:>10.1f}{m['mean_c']:>8.3f}{m['n']:>5}")
    return "\n".join(lines)
