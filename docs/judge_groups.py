"""What the judge sees: `python docs/judge_groups.py` (docs/method.md, "What tells the judge").

On the embedded bundle's test split, the judge of `kinencode evaluate` (:func:`kinencode.model.judge.separability`,
its 10 repetitions of 5 folds) run on each group of its features alone and on all the others: for a method's altered
test movements against the recorded movements it is judged against, and for the floor (the test participants' own
recorded movements that encode e_des) against the same. A group where the method's figure stands far above the
floor's is what gives the method away. Then each summary figure's mean, as a z-score against the recorded pool.
`--by-weight` prints instead the judge's figure of `offline_retimed`'s search with the blend weight c held fixed (c = 0:
another person's encoding movement whole, retimed, the trivial baseline; c = 1: the person's own movement), beside
the method's own choice and the floor: how far from recorded movements a blend of two people lies, whatever its c.
Prints Markdown; nothing is typed by hand.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
import tyro

from kinencode import signals
from kinencode.alter import retime
from kinencode.alter.registry import alter
from kinencode.defaults import load_bundle, load_study
from kinencode.model import judge
from kinencode.model.evaluate import judged_pools, validation_trials

SUMMARY = ("duration", "peak speed", "path length", "log normalised jerk", "largest velocity jump",
           "largest acceleration jump")
"""The six summary columns that end :func:`kinencode.model.judge.features`, in order."""


def _groups() -> dict[str, list[int]]:
    n = judge.N_POINTS
    names = ("v_x profile", "v_y profile", "v_z profile", "speed profile", "acceleration profile", "jerk profile")
    out = {name: list(range(k * n, (k + 1) * n)) for k, name in enumerate(names)}
    out["the six summary figures"] = list(range(6 * n, 6 * n + len(SUMMARY)))
    return out


WEIGHTS = (0.0, 0.25, 0.5, 0.75, 1.0)
"""The blend weights c of ``--by-weight`` (c = 1: the unaltered movement)."""


def _cut(v: np.ndarray) -> np.ndarray:
    return v[: int(signals.signal_length(v))]


def judge_by_weight(bundle, study, trials, recorded: list[np.ndarray], floor: list[np.ndarray], e_des: int) -> None:
    """The judge's figure of the retimed search at each fixed c of :data:`WEIGHTS`, the method's own, the floor's."""
    print(f"*`offline_retimed`'s search with c held fixed, e_des = {e_des}, test split: {len(trials)} altered, "
          f"{len(floor)} in the floor, {len(recorded)} recorded.*\n")
    print("| c | judge | usable by the method's own checks (any candidate) |")
    print("|---|---|---|")
    for c in WEIGHTS:
        if c == 1.0:
            moved, usable = [t.velocity for t in trials], "—"
        else:
            kept = [retime.retimed(bundle, t, e_des, c=c) for t in trials]
            moved, usable = [_cut(k.velocity) for k in kept], f"{np.mean([k.n_usable > 0 for k in kept]):.3f}"
        label = f"{c:g}" + (" (the unaltered movements)" if c == 1.0 else " (the trivial baseline)" if c == 0.0 else "")
        print(f"| {label} | {judge.discriminability(moved, recorded, dt=study.dt):.3f} | {usable} |", flush=True)
    own = [retime.retimed(bundle, t, e_des) for t in trials]
    print(f"| the method's own (mean c {np.mean([k.c for k in own]):.2f}) | "
          f"{judge.discriminability([_cut(k.velocity) for k in own], recorded, dt=study.dt):.3f} | "
          f"{np.mean([k.n_usable > 0 for k in own]):.3f} |")
    print("| the floor (recorded, the test participants') | "
          f"{judge.discriminability(floor, recorded, dt=study.dt):.3f} "
          f"| — |")


def main(method: str = "offline_retimed", e_des: Literal[0, 1] = 1, by_weight: bool = False) -> None:
    """Print the judge's figure per feature group for one method on the embedded bundle's test split.

    Args:
        method: the alteration method (kinencode.alter.registry.METHODS).
        e_des: 1 adds the information, 0 removes it.
        by_weight: instead, the judge's figure of offline_retimed's search at fixed blend weights c.
    """
    bundle, study = load_bundle(), load_study()
    trials, held_out = validation_trials(bundle, study, e_des, "test")
    recorded, floor = judged_pools(bundle, study, trials, held_out, e_des)
    if by_weight:
        judge_by_weight(bundle, study, trials, recorded, floor, e_des)
        return
    altered = [a.velocity[: int(signals.signal_length(a.velocity))]
               for a in (alter(bundle, t, method, e_des=e_des) for t in trials)]
    x_alt, x_rec, x_floor = (judge.features(v, study.dt) for v in (altered, recorded, floor))
    every = list(range(x_alt.shape[1]))
    print(f"*`{method}`, e_des = {e_des}, test split: {len(altered)} altered, {len(floor)} in the floor, "
          f"{len(recorded)} recorded.*\n")
    print(f"| features | `{method}` | floor | gap | `{method}` without them | floor without them |")
    print("|---|---|---|---|---|---|")
    a, f = judge.separability(x_alt, x_rec), judge.separability(x_floor, x_rec)
    print(f"| all | {a:.3f} | {f:.3f} | {a - f:+.3f} | — | — |")
    for name, cols in _groups().items():
        rest = [c for c in every if c not in cols]
        a, f = judge.separability(x_alt[:, cols], x_rec[:, cols]), judge.separability(x_floor[:, cols], x_rec[:, cols])
        wa, wf = judge.separability(x_alt[:, rest], x_rec[:, rest]), judge.separability(x_floor[:, rest],
                                                                                        x_rec[:, rest])
        print(f"| {name} | {a:.3f} | {f:.3f} | {a - f:+.3f} | {wa:.3f} | {wf:.3f} |", flush=True)
    print(f"\n| summary figure | recorded mean | `{method}` mean (z) | floor mean (z) |")
    print("|---|---|---|---|")
    first = 6 * judge.N_POINTS
    for k, name in enumerate(SUMMARY):
        mu, sd = x_rec[:, first + k].mean(), x_rec[:, first + k].std()
        ma, mf = x_alt[:, first + k].mean(), x_floor[:, first + k].mean()
        print(f"| {name} | {mu:.3f} | {ma:.3f} ({(ma - mu) / sd:+.2f}) | {mf:.3f} ({(mf - mu) / sd:+.2f}) |")


if __name__ == "__main__":
    tyro.cli(main)
