"""The goal-directed stream judged as a stimulus: every altered movement as a bare velocity, every sample judged.

:func:`goal_report` alters the held-out trials (:func:`kinencode.model.evaluate.validation_trials`) that do not
encode e_des with :class:`kinencode.alter.goal.GoalAlterer`, the goal given by the oracle (the person's own
endpoint) or learned (:func:`learned_goals`: the mean endpoint of the same person's last k reaches), beside the
trivial baselines of the same run, and judges each output the same way (:func:`judge`):

* encodes: score(ε̂(v_a)) > 0.5, ε̂ on the whole altered movement (cut to its unpadded length);
* ends: ‖p_a(end) − p_h(end)‖ ≤ δ_pos, the person's own end (not the goal);
* plausible: every check of :func:`kinencode.model.plausibility.check` on v_a as a bare velocity, so the velocity and
  acceleration jumps are taken at every sample, against the ranges ``evaluate`` judges with (the study's trials outside
  the test participants');
* usable: all three at once.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterable
from typing import TYPE_CHECKING, Any

import numpy as np

from kinencode import signals
from kinencode.alter.alteration import DELTA_POS
from kinencode.alter.goal import RATES, GoalAlterer, GoalConfig, plausible_references, retimed_references
from kinencode.alter.online import OnlineConfig
from kinencode.alter.registry import alter
from kinencode.model import decision
from kinencode.model.decision import SUCCESS_THRESHOLD
from kinencode.model.evaluate import judging_ranges, validation_trials
from kinencode.model.plausibility import HumanRanges, check

if TYPE_CHECKING:
    from kinencode.model.bundle import Bundle
    from kinencode.model.encoder import Encoder
    from kinencode.trials import Trial, TrialSet

__all__ = ["SELECTED", "SELECTION_GRID", "SELECTION_PERCENTILES", "endpoint", "goal_report", "judge", "learned_goals",
           "pure_reference", "run_goal", "select_on_training"]

SELECTION_PERCENTILES = (2.5, 97.5)
"""The training trials' ranges the reference choice holds retimed references against (as ``offline_retimed``)."""
SELECTION_GRID = tuple(GoalConfig(tolerance=t, late_from=f, late_gain=g) for t in (0.010, 0.015, 0.020, 0.030)
                       for f in (0.3, 0.5, 0.7) for g in (0.5, 1.0)) + tuple(
                           GoalConfig(c_scale=s) for s in (0.8, 0.6)) + tuple(
                           GoalConfig(first_ramp=m) for m in (2, 3))
"""The settings :func:`select_on_training` compares (docs/goal.md)."""
SELECTED = {1: GoalConfig(), 0: GoalConfig(c_scale=0.6)}
"""Per e_des, the settings :func:`select_on_training` kept on the embedded bundle's training trials (ties: the
larger c)."""


def endpoint(trial: Trial) -> np.ndarray:
    """The person's end [m, lab frame], p(0) + Σ v·dt, as the alterations integrate it."""
    return np.asarray(trial.position[0], np.float64) + np.asarray(trial.velocity, np.float64).sum(axis=0) * trial.dt


def learned_goals(trials: Iterable[Trial], k: int = 3, *, by_target: bool = False) -> dict[str, np.ndarray | None]:
    """Each trial's goal from the trials before it: the mean endpoint [m] of the same participant's last ``k``
    reaches in the order of their ``trial_number`` (the order given when a trial has none), or None for the first k.

    ``by_target``: only earlier reaches to the same ``target`` (metadata) count.
    """
    order: dict[Any, list[Trial]] = defaultdict(list)
    for i, t in enumerate(trials):
        key = (t.participant, t.metadata.get("target")) if by_target else t.participant
        order[key].append((t.metadata.get("trial_number", i), i, t))
    goals: dict[str, np.ndarray | None] = {}
    for items in order.values():
        items.sort(key=lambda x: (x[0], x[1]))
        ends: list[np.ndarray] = []
        for _, _, t in items:
            goals[t.id] = np.mean(ends[-k:], axis=0) if len(ends) >= k else None
            ends.append(endpoint(t))
    return goals


def judge(v_a: np.ndarray, trial: Trial, encoder: Encoder, e_des: int, ranges: HumanRanges) -> dict[str, Any]:
    """One altered movement (T, 3) [m/s] of ``trial`` judged as a bare velocity (module docstring)."""
    v = np.asarray(v_a, np.float64)
    v = v[: max(int(signals.signal_length(v)), 1)]
    score = float(decision.score(np.asarray(encoder.predict(v)), e_des))
    final = float(np.linalg.norm(trial.position[0] + v.sum(axis=0) * trial.dt - endpoint(trial)))
    checks = check(v, ranges, dt=trial.dt)
    plausible = all(c.passed for c in checks)
    encodes, ends = score > SUCCESS_THRESHOLD, final <= DELTA_POS
    return {"encodes": encodes, "ends": ends, "plausible": plausible, "usable": encodes and ends and plausible,
            "final_distance_m": final, "failed": [c.name for c in checks if not c.passed]}


def run_goal(bundle: Bundle, trial: Trial, goal: np.ndarray, e_des: int = 1, *,
             goal_config: GoalConfig = GoalConfig(), online: OnlineConfig = OnlineConfig(),
             exclude: int | None = None) -> GoalAlterer:
    """The goal-directed stream over a recorded trial, sample by sample, then its tail; the alterer afterwards."""
    ne, en = bundle.sets(e_des)
    alterer = GoalAlterer(bundle.tables[e_des], ne, en, dt=trial.dt, goal=goal, p_start=trial.position[0],
                          config=online, goal_config=goal_config, exclude=exclude,
                          ranges=bundle.training_ranges(SELECTION_PERCENTILES))
    for v in trial.velocity:
        alterer.push(v)
    alterer.finish(trial.n_samples)
    return alterer


def pure_reference(bundle: Bundle, trial: Trial, goal: np.ndarray, e_des: int = 1) -> np.ndarray:
    """The most trivial stimulus for a goal: someone else's encoding movement, retimed, shown from the start (c = 0
    everywhere, no pass-through): of the retimed references that pass the checks alone (training ranges), the one
    whose displacement is nearest to goal − start. (T, 3) [m/s]."""
    _, en = bundle.sets(e_des)
    v, d, _, _ = retimed_references(en, trial.dt, bundle.horizon)
    ok = plausible_references(en, trial.dt, bundle.horizon, bundle.training_ranges(SELECTION_PERCENTILES))
    miss = np.linalg.norm(d[:, :, 0] - (np.asarray(goal) - trial.position[0]), axis=-1)
    miss = np.where(ok, miss, np.inf) if ok.any() else miss
    j, r = np.unravel_index(np.argmin(miss), miss.shape)
    return v[j, r]


def _rates(rows: list[dict[str, Any]]) -> dict[str, Any]:
    if not rows:
        return {"n": 0}
    out: dict[str, Any] = {k: float(np.mean([r[k] for r in rows])) for k in ("encodes", "ends", "plausible", "usable")}
    out["mean_final_distance_mm"] = 1000.0 * float(np.mean([r["final_distance_m"] for r in rows]))
    if "mean_c" in rows[0]:
        out["mean_c"] = float(np.mean([r["mean_c"] for r in rows]))
    failed: dict[str, int] = defaultdict(int)
    for r in rows:
        for name in r["failed"]:
            failed[name] += 1
    out["failed"] = dict(sorted(failed.items()))
    out["n"] = len(rows)
    return out


def select_on_training(bundle: Bundle, e_des: int = 1, *, grid: tuple[GoalConfig, ...] = SELECTION_GRID,
                       n: int = 80, seed: int = 0, progress: bool = False) -> list[tuple[GoalConfig, dict[str, float]]]:
    """Each setting's rates on ``n`` random D_¬e training trials (the oracle goal, each trial left out of its own
    η candidates, judged against the training trials' ranges): [(config, rates)], best usable first (ties: the larger
    c_scale, then the order of ``grid``). The held-out trials are never seen."""
    from tqdm.auto import tqdm

    ne, _ = bundle.sets(e_des)
    lens = np.asarray(signals.signal_length(ne), np.int64)
    rows = np.sort(np.random.default_rng(seed).choice(len(ne), size=min(n, len(ne)), replace=False))
    ranges = bundle.training_ranges()
    from kinencode.trials import Trial

    trials = [Trial.from_velocity(f"train{i}", "train", 1 - e_des, bundle.dt, ne[i, : lens[i]]) for i in rows]
    out = []
    for cfg in tqdm(grid, desc="settings", disable=not progress):
        judged = [judge(run_goal(bundle, t, endpoint(t), e_des, goal_config=cfg, exclude=int(i)).velocity, t,
                        bundle.encoder, e_des, ranges) for i, t in zip(rows, trials)]
        out.append((cfg,
                    {k: float(np.mean([j[k] for j in judged])) for k in ("usable", "encodes", "ends", "plausible")}))
    order = sorted(range(len(out)), key=lambda i: (-out[i][1]["usable"], -out[i][0].c_scale, i))
    return [out[i] for i in order]


def goal_report(bundle: Bundle, study: TrialSet, e_des: int = 1, *, goal_config: GoalConfig | None = None,
                goals: str = "oracle", k: int = 3, by_target: bool = False, compare: tuple[str, ...] = (),
                progress: bool = False) -> dict[str, Any]:
    """Usable, encodes, ends and plausible (:func:`judge`) over the held-out trials that do not encode e_des.

    ``goal_config``: default :data:`SELECTED` for e_des. ``goals``: "oracle" (each trial's own endpoint) or "learned"
    (:func:`learned_goals` over the whole study in trial order; trials without k earlier reaches are counted apart,
    under ``no_goal``, altered by ``online_smooth_corrector`` when the bundle has it). Methods: ``goal`` (the scheme),
    ``goal_c0`` (the same with c fixed at 0 and no correction: the retimed reference alone after T0), ``pure_reference``
    (:func:`pure_reference`), and any method of :func:`kinencode.alter.registry.alter` named in ``compare``.
    """
    from tqdm.auto import tqdm

    goal_config = SELECTED.get(e_des, GoalConfig()) if goal_config is None else goal_config
    trials, held_out = validation_trials(bundle, study, e_des)
    ranges = judging_ranges(bundle, study, trials, held_out)
    enc = bundle.encoder
    goal_of = learned_goals(study, k, by_target=by_target) if goals == "learned" else None
    c0 = GoalConfig(tolerance=goal_config.tolerance, late_gain=0.0, c=0.0)
    rows: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for trial in tqdm(list(trials), desc=f"goal ({goals})", unit="trial", disable=not progress):
        goal = endpoint(trial) if goal_of is None else goal_of[trial.id]
        if goal is None:
            if e_des in bundle.correctors["smooth"]:
                a = alter(bundle, trial, "online_smooth_corrector", e_des=e_des)
                rows["no_goal:online_smooth_corrector"].append(judge(a.velocity, trial, enc, e_des, ranges))
            continue
        for name, cfg in (("goal", goal_config), ("goal_c0", c0)):
            alterer = run_goal(bundle, trial, goal, e_des, goal_config=cfg)
            row = judge(alterer.velocity, trial, enc, e_des, ranges)
            row["mean_c"] = float(np.mean(alterer.c_history[alterer.config.t0:]))
            row["goal_error_m"] = float(np.linalg.norm(goal - endpoint(trial)))
            rows[name].append(row)
        rows["pure_reference"].append(judge(pure_reference(bundle, trial, goal, e_des), trial, enc, e_des, ranges))
        for method in compare:
            rows[method].append(judge(alter(bundle, trial, method, e_des=e_des).velocity, trial, enc, e_des, ranges))
    report = {name: _rates(r) for name, r in rows.items()}
    if "goal" in rows:
        err = np.array([r["goal_error_m"] for r in rows["goal"]])
        report["goal_error"] = {"median_mm": 1000.0 * float(np.median(err)), "within_20mm": float(np.mean(err <= 0.02))}
    report["settings"] = {"e_des": e_des, "goals": goals, "k": k, "by_target": by_target, "rates": RATES.tolist(),
                          "goal_config": {"tolerance": goal_config.tolerance, "late_from": goal_config.late_from,
                                          "late_gain": goal_config.late_gain, "c_scale": goal_config.c_scale}}
    return report
