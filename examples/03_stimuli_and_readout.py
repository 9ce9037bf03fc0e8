"""Export a stimulus set and read out what observers answered.

The loop of a perception study, through the command line, on the embedded study and bundle:

1. ``kinencode export``: the clearest trials, each as its original (the control) and altered to encode fear, with
   their CSV, C3D, joint trajectories, manifest and ``conditions.csv`` (each observer's order);
2. ``kinencode readout --simulate``: answers of simulated observers (equal-variance signal detection, with a d′ you
   choose), so that the analysis can be tried before anyone sits down;
3. ``kinencode readout``: per method against the controls, each observer's d′ and c, their mean with a 95 %
   interval crossed over observers and stimuli, a mixed model, and P("encodes") against ε̂.

The set is small (``--n 2`` trials, no video) so that the example runs in under a minute; ``--video point-light``
adds MP4s (ffmpeg) and ``--n 8 --observers 24`` gives the study docs/study_loop.md describes. Real observers answer
in the browser experiment ``kinencode export`` writes with a video, served by ``kinencode collect``.

    python examples/03_stimuli_and_readout.py --out study/
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Literal

import tyro


def kinencode(*args: str | Path) -> None:
    """Run one `kinencode` command (the same Python, so the same installation) and stop if it fails."""
    cmd = [sys.executable, "-m", "kinencode", *map(str, args)]
    print("$ kinencode " + " ".join(map(str, args)), flush=True)
    subprocess.run(cmd, check=True)


def main(out: Path = Path("study"), n: int = 2, video: Literal["none", "point-light"] = "none", observers: int = 12,
         d_prime: float = 1.5, seed: int = 0) -> None:
    """Export n trials, simulate observers' answers, and read them out.

    Args:
        out: the folder to write into (created if missing; the stimulus set goes to OUT/stimuli).
        n: trials to export (each as a control and an altered stimulus).
        video: none, or a point-light MP4 per stimulus (with the jsPsych experiment when npm ci has run).
        observers: simulated observers.
        d_prime: their mean d′ at a typical stimulus.
        seed: seeds the simulation and the readout's resampling.
    """
    out.mkdir(parents=True, exist_ok=True)
    stimuli, answers, report = out / "stimuli", out / "simulated.csv", out / "readout.json"
    experiment = ["--no-experiment"] if video == "none" else ["--fps", "25"]
    kinencode("export", "--n", n, "--video", video, *experiment, "--out", stimuli)
    kinencode("readout", "--stimuli", stimuli, "--simulate", "--observers", observers, "--d-prime", d_prime,
              "--seed", seed, "--out", answers)
    kinencode("readout", "--stimuli", stimuli, "--responses", answers, "--seed", seed, "--n-boot", 500,
              "--json", report)

    result = json.loads(report.read_text())  # the report's keys are a contract (docs/design.md)
    for method, r in result["methods"].items():
        lo, hi = r["d_prime_mean_ci"]
        print(f"{method}: mean d′ {r['d_prime_mean']:.2f} [{lo:.2f}, {hi:.2f}] over {result['n_observers']} "
              f"simulated observers (their true mean d′ at a typical stimulus: {d_prime:g})")


if __name__ == "__main__":
    tyro.cli(main)
