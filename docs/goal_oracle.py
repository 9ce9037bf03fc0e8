"""The goal-directed stream's figures (docs/goal.md): `python docs/goal_oracle.py [--goals oracle|learned] ...`.

Prints, per e_des, usable / encodes / ends ≤ 20 mm / plausible (every sample judged) on the embedded study's
held-out trials that do not encode, for the scheme and its trivial baselines (kinencode.alter.goal_eval)."""

from __future__ import annotations

import json
from collections import Counter
from typing import Literal

import numpy as np
import tyro

from kinencode.alter.goal_eval import SELECTED, endpoint, goal_report, judge, run_goal, select_on_training
from kinencode.defaults import load_bundle, load_study
from kinencode.model import decision
from kinencode.model.evaluate import validation_trials
from kinencode.model.plausibility import HumanRanges


def why(b, study, e_des: int) -> None:
    """Where the oracle scheme loses usable stimuli on the held-out trials: the encoding failures against the chosen
    retimed reference alone, where the largest acceleration jump of the implausible ones lies, the miss at T0."""
    trials, _ = validation_trials(b, study, e_des)
    ranges = HumanRanges.from_trials(study)
    rows = []
    for t in trials:
        a = run_goal(b, t, endpoint(t), e_des, goal_config=SELECTED[e_des])
        j = judge(a.velocity, t, b.encoder, e_des, ranges)
        v = a.velocity[: max(int(np.flatnonzero(np.any(a.velocity != 0, axis=1)).max()) + 1, 1)]
        acc = np.linalg.norm(v[2:] - 2 * v[1:-1] + v[:-2], axis=1)
        at = int(np.argmax(acc)) + 1
        t0, dT = a.config.t0, a.config.delta_t
        where = "T0 ramp" if t0 <= at < t0 + dT + 2 else "last 15 samples" if at >= len(v) - 15 else "between"
        ref = a._rv[a.reference, a.rate_index, : a.reference_length]
        alone = float(decision.score(np.asarray(b.encoder.predict(ref)), e_des)) > 0.5
        rows.append((j, where, alone, float(np.mean(a.c_history[t0:]))))
    bad = [r for r in rows if not r[0]["encodes"]]
    print(f"e_des = {e_des}: {len(bad)} of {len(rows)} do not encode; the chosen retimed reference alone encodes in "
          f"{sum(r[2] for r in bad)} of them; mean c there {np.mean([r[3] for r in bad]) if bad else float('nan'):.2f}"
          f" (all: {np.mean([r[3] for r in rows]):.2f})")
    imp = [r for r in rows if not r[0]["plausible"]]
    print(f"  {len(imp)} implausible; their largest acceleration jump: {dict(Counter(r[1] for r in imp))}; "
          f"failed: {dict(Counter(n for r in imp for n in r[0]['failed']))}")


def main(goals: Literal["oracle", "learned"] = "oracle", e_des: tuple[int, ...] = (1, 0), k: int = 3,
         by_target: bool = False, compare: tuple[str, ...] = ("online_smooth_corrector",),
         bundle: str | None = None, json_out: str | None = None, select: bool = False,
         diagnose: bool = False) -> None:
    """Run goal_report on the embedded study (or ``bundle``) and print the table; ``select``: instead, the settings'
    rates on training trials (select_on_training), best first; ``diagnose``: where the oracle loses (why)."""
    b, study = load_bundle(bundle), load_study()
    out = {}
    if diagnose:
        for e in e_des:
            why(b, study, e)
        return
    if select:
        for e in e_des:
            print(f"e_des = {e}: training trials, oracle goal (usable / encodes / ends / plausible)")
            for cfg, r in select_on_training(b, e, progress=True):
                print(f"  {r['usable']:.3f} / {r['encodes']:.3f} / {r['ends']:.3f} / {r['plausible']:.3f}  {cfg}")
        return
    for e in e_des:
        rep = goal_report(b, study, e, goals=goals, k=k, by_target=by_target, compare=compare, progress=True)
        out[e] = rep
        print(f"e_des = {e}, goals = {goals}" + (f" (k = {k}{', by target' if by_target else ''}; goal error median "
              f"{rep['goal_error']['median_mm']:.1f} mm, within 20 mm {rep['goal_error']['within_20mm']:.3f})"
              if goals == "learned" else ""))
        print(f"  {'method':<36}{'usable':>8}{'encodes':>9}{'ends':>7}{'plausible':>11}{'final mm':>10}{'n':>5}  "
              "failed checks")
        for name, m in rep.items():
            if name in ("settings", "goal_error") or not m.get("n"):
                continue
            print(f"  {name:<36}{m['usable']:>8.3f}{m['encodes']:>9.3f}{m['ends']:>7.3f}{m['plausible']:>11.3f}"
                  f"{m['mean_final_distance_mm']:>10.1f}{m['n']:>5}  {m['failed']}")
    if json_out:
        with open(json_out, "w") as f:
            json.dump(out, f, indent=1)


if __name__ == "__main__":
    tyro.cli(main)
