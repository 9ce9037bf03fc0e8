"""How many observers a study needs: the width of the mean d′'s interval against the number of observers.

From a pilot's answers, for each method and each number of observers n: draw n observers with replacement from the
pilot's, and as many signal and noise stimuli as the pilot had, with replacement from the pilot's (a new sample of
stimuli too, since the interval counts both; :func:`kinencode.stimuli.sdt.crossed_mean`); compute the 95 % interval
of the mean d′ of that study. The median width over the draws, against n, says how many observers give an interval
narrower than a target. The pilot's observers stand in for the population, so a small pilot gives a rough answer.

For a continuum (:func:`plan_continuum`): studies simulated from stated psychometric observers (or a pilot's
fitted population) over numbers of observers and answers per level; the median width of the population PSE's
interval says which pairs meet a target.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from tqdm.auto import tqdm

from kinencode.errors import InputError
from kinencode.stimuli.readout import Response, StimulusInfo, method_matrices
from kinencode.stimuli.sdt import crossed_mean, observer_sdt
from kinencode.stimuli.simulate import PsychometricObservers

__all__ = ["OBSERVER_GRID", "PSE_OBSERVERS", "PSE_REPEATS", "plan", "plan_continuum", "write_plan_figure"]

OBSERVER_GRID = (4, 6, 8, 12, 16, 24, 32, 48, 64, 96, 128)
"""The numbers of observers tried."""


def plan(stimuli: dict[str, StimulusInfo], responses: Sequence[Response], target_ci: float, *, draws: int = 200,
         seed: int = 0, grid: Sequence[int] = OBSERVER_GRID, progress: bool = True) -> dict[str, Any]:
    """Per method: the median width of the mean d′'s 95 % interval for each number of observers, and the fewest
    observers whose median width is at most ``target_ci`` (None if none of ``grid``).

    Raises:
        InputError: a target that is not positive, fewer than 2 draws, or a pilot with fewer than 2 observers.
    """
    if not target_ci > 0:
        raise InputError(f"--target-ci must be positive, got {target_ci}")
    if draws < 2:
        raise InputError(f"draws must be at least 2, got {draws}")
    rng = np.random.default_rng(seed)
    out: dict[str, Any] = {}
    matrices = method_matrices(stimuli, responses)
    for method, (y, signal) in tqdm(matrices.items(), desc="plan", unit="method", disable=not progress):
        if len(y) < 2:
            raise InputError(f"the pilot has {len(y)} observer(s) who saw {method} and the controls; plan needs 2")
        sig, noise = np.flatnonzero(signal), np.flatnonzero(~signal)
        widths = []
        for n in grid:
            w = []
            for _ in range(draws):
                cols = np.concatenate([rng.choice(sig, len(sig)), rng.choice(noise, len(noise))])
                sub = y[rng.integers(0, len(y), n)][:, cols]
                ci = crossed_mean(sub, lambda m, s=signal[cols]: observer_sdt(m, s)[0])["ci"]
                w.append(ci[1] - ci[0])
            widths.append(float(np.median(w)))
        needed = next((n for n, w in zip(grid, widths) if w <= target_ci), None)
        out[method] = {"n_observers": list(grid), "ci_width_median": widths, "needed": needed,
                       "pilot_observers": len(y), "pilot_signal": len(sig), "pilot_noise": len(noise)}
    return {"target_ci": target_ci, "draws": draws, "seed": seed, "methods": out,
            "rule": "resample the pilot's observers and its signal and noise stimuli with replacement; the width of "
                    "the mean d' 95 % interval crossed over observers and stimuli; median over the draws"}


def write_plan_figure(result: dict[str, Any], path: str | Path) -> Path:
    """The median interval width against the number of observers, one line per method, the target dashed (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    fig, ax = plt.subplots(figsize=(5.5, 3.8))
    for m, r in result["methods"].items():
        ax.plot(r["n_observers"], r["ci_width_median"], marker="o",
                label=f"{m} (needs {r['needed'] or '>'}{'' if r['needed'] else max(r['n_observers'])})")
    ax.axhline(result["target_ci"], color="k", ls="--", lw=1, label=f"target {result['target_ci']:g}")
    ax.set(xscale="log", xlabel="observers", ylabel="width of the mean d′ 95 % CI",
           title=f"from the pilot, {result['draws']} draws each")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


PSE_OBSERVERS = (4, 8, 12, 16, 24, 32)
"""The numbers of observers a continuum's plan tries."""
PSE_REPEATS = (5, 10, 20, 40)
"""The answers per level and observer it tries (trials per level × presentations of each stimulus)."""


def plan_continuum(observers: PsychometricObservers, weights: Sequence[float], target_ci: float, *,
                   draws: int = 50, seed: int = 0, grid: Sequence[int] = PSE_OBSERVERS,
                   repeats: Sequence[int] = PSE_REPEATS, progress: bool = True) -> dict[str, Any]:
    """How many observers and answers per level give a population PSE interval at most ``target_ci`` wide: for
    each pair, ``draws`` studies simulated from ``observers`` (their ``n`` ignored) at ``weights``, each read with
    :func:`kinencode.stimuli.psychometric.mixed_model`; the median width per pair, and for each number of answers
    per level the fewest observers meeting the target (None if none of ``grid`` does).

    Raises:
        InputError: a target that is not positive, fewer than 2 draws or weights.
    """
    from kinencode.stimuli.psychometric import fit_observers, mixed_model

    if not target_ci > 0:
        raise InputError(f"--target-ci must be positive, got {target_ci}")
    if draws < 2 or len(set(weights)) < 2:
        raise InputError("plan needs at least 2 draws and 2 levels")
    rng = np.random.default_rng(seed)
    w = np.asarray(weights, float)
    widths: dict[int, list[float]] = {}
    for r in tqdm(repeats, desc="plan", unit="repeats", disable=not progress):
        widths[r] = []
        for n_obs in grid:
            params = dataclasses.replace(observers, n=int(n_obs))
            _, _, yes = params.draw(w, r, rng, studies=draws)
            f = fit_observers(w, yes.reshape(-1, len(w)), np.full((draws * n_obs, len(w)), r), link=params.link)
            got = []
            for d in range(draws):
                part = slice(d * n_obs, (d + 1) * n_obs)
                m = mixed_model(f.rows(part))
                got.append(np.inf if m is None else m["pse_ci"][1] - m["pse_ci"][0])
            widths[r].append(float(np.median(got)))
    needed = {r: next((n for n, x in zip(grid, widths[r]) if x <= target_ci), None) for r in repeats}
    return {"target_ci": target_ci, "draws": draws, "seed": seed, "weights": w.tolist(),
            "parameters": dataclasses.asdict(observers), "n_observers": list(grid), "repeats": list(repeats),
            "ci_width_median": {str(r): widths[r] for r in repeats}, "needed": {str(r): needed[r] for r in repeats},
            "rule": "simulate the stated observers at the set's weights, fit each study's psychometric functions and "
                    "their population model; the median width of the population PSE's 95 % interval"}
