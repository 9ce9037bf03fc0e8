"""How much of the online schemes' encoding is their tail: `python docs/online_tail.py [--e-des 1]`
(docs/method.md, "What the online schemes' encoding rests on").

An online scheme plays its output until the longer of the person's movement and the reference ends (H = max(len v_h,
len v_r), eq. (7)); once the person has stopped, the rest of the output is (1 − c)·v_r, a tail that can be slow
for tens of samples when c is near 1. ε̂ reads the profile over the movement's whole duration, tail included, and the
normalised jerk grows with it. A recording ends where the speed falls below a threshold (≈ 40 mm/s, docs/method.md
§5); this script ends each altered movement of the embedded bundle's test split the same way, at the first sample
after the person's end whose speed is below the threshold, brought to rest there (`come_to_rest`), and judges it
again: ε̂ on the movement so ended, its final distance, every check at every sample against `evaluate`'s ranges.
Threshold 0 is `evaluate`'s own figure. Nothing here chooses anything. Prints Markdown; nothing is typed by hand.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
import tyro

from kinencode import signals
from kinencode.alter.alteration import DELTA_POS
from kinencode.alter.registry import alter
from kinencode.alter.smooth import come_to_rest
from kinencode.defaults import load_bundle, load_study
from kinencode.model import decision
from kinencode.model.decision import SUCCESS_THRESHOLD
from kinencode.model.evaluate import available_methods, judging_ranges, validation_trials
from kinencode.model.plausibility import check


def ended_at(velocity: np.ndarray, person_length: int, threshold: float, dt: float) -> np.ndarray:
    """An altered velocity (T, 3) [m/s] ended as a recording ends: at the first sample from ``person_length`` on whose
    speed is below ``threshold`` [m/s], brought to rest there; unchanged when there is none or the threshold is 0."""
    v = velocity[: int(signals.signal_length(velocity))]
    if threshold <= 0:
        return v
    slow = np.flatnonzero(np.linalg.norm(v[person_length:], axis=1) < threshold)
    return come_to_rest(v[: person_length + int(slow[0])], 0, dt) if len(slow) else v


def main(e_des: Literal[0, 1] = 1, thresholds: tuple[float, ...] = (0.0, 0.02, 0.04)) -> None:
    """Print, per online method and threshold, encodes / ends ≤ 20 mm / plausible / usable on the test split.

    Args:
        e_des: 1 adds the information, 0 removes it.
        thresholds: end speeds [m/s]; 0 leaves the movement as the scheme played it.
    """
    bundle, study = load_bundle(), load_study()
    trials, held_out = validation_trials(bundle, study, e_des, "test")
    ranges = judging_ranges(bundle, study, trials, held_out)
    methods = [m for m in available_methods(bundle, e_des) if m.startswith("online")]
    print(f"*Embedded bundle, test split, e_des = {e_des}, n = {len(trials)}: encodes / ends ≤ 20 mm / plausible / "
          "**usable**, the movement ended where its speed first falls below the threshold after the person's end.*\n")
    print("| method | " + " | ".join(f"{t * 1000:.0f} mm/s" if t else "as played (`evaluate`)" for t in thresholds)
          + " |")
    print("|---|" + "---|" * len(thresholds))
    for method in methods:
        altered = [alter(bundle, t, method, e_des=e_des) for t in trials]
        cells = []
        for threshold in thresholds:
            rows = []
            for trial, a in zip(trials, altered):
                v = ended_at(a.velocity, int(signals.signal_length(trial.velocity)), threshold, study.dt)
                eps = a.eps if threshold <= 0 else float(bundle.encoder.predict(v[None])[0])
                encodes = float(decision.score(np.asarray(eps), e_des)) > SUCCESS_THRESHOLD
                miss = np.linalg.norm((trial.velocity.sum(axis=0) - v.sum(axis=0)) * study.dt)
                ends = a.ends_on_object if threshold <= 0 else miss <= DELTA_POS
                plausible = all(c.passed for c in check(v, ranges, dt=study.dt))
                rows.append((encodes, ends, plausible))
            r = np.array(rows)
            cells.append(f"{r[:, 0].mean():.3f} / {r[:, 1].mean():.3f} / {r[:, 2].mean():.3f} / "
                         f"**{r.all(axis=1).mean():.3f}**")
        print(f"| `{method}` | " + " | ".join(cells) + " |", flush=True)


if __name__ == "__main__":
    tyro.cli(main)
