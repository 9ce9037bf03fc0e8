"""Fit a model of your lab's study, and sample a new study from it.

``kinencode synth --fit`` fits a statistical model to a study (per phase: the shape of the velocity profiles, their
durations and reach vectors, the recording noise; the phase and condition come from each trial's metadata), and
``kinencode synth --model`` samples any number of participants from it. The embedded study was made this way from a
model of the original recordings (docs/synth.md). A model holds no trial, so it can be shared where the recordings
cannot.

The example fits a CSV of your lab's study (``--data``; by default it writes one: six participants of the embedded
study), samples as many participants from the model, and compares the two studies.

    python examples/05_fit_your_study.py --out model/
    python examples/05_fit_your_study.py --data my_study.csv --participants 20 --out model/
"""

from __future__ import annotations

import subprocess
import sys
from collections import Counter
from pathlib import Path

import numpy as np
import tyro

import kinencode


def kinencode_cli(*args: str | Path) -> None:
    """Run one `kinencode` command (the same Python, so the same installation) and stop if it fails."""
    print("$ kinencode " + " ".join(map(str, args)), flush=True)
    subprocess.run([sys.executable, "-m", "kinencode", *map(str, args)], check=True)


def summary(study: kinencode.TrialSet) -> str:
    """Trials per phase, labels, and the medians of duration [s], reach length [mm] and peak speed [m/s]."""
    phases = Counter(str(t.metadata.get("phase")) for t in study)
    labels = Counter({1: "encodes", 0: "does not", -1: "unlabelled"}[int(t.label if t.label is not None else -1)]
                     for t in study)
    duration = np.median([t.n_samples * t.dt for t in study])
    length = np.median([1000 * np.linalg.norm(t.position[-1] - t.position[0]) for t in study])
    peak = np.median([np.linalg.norm(t.velocity, axis=1).max() for t in study])
    people = len(set(t.participant for t in study))
    return (f"{len(study)} trials of {people} participants; phases {dict(phases)}; labels {dict(labels)}; "
            f"median duration {duration:.2f} s, reach {length:.0f} mm, peak speed {peak:.2f} m/s")


def main(out: Path = Path("model"), data: Path | None = None, participants: int = 6, seed: int = 1) -> None:
    """Fit a study model to a CSV and sample a study from it.

    Args:
        out: the folder to write into (created if missing): the model (.npz) and the sampled study (.csv).
        data: your study (tidy CSV, or any readable format, with phase metadata); default: six participants of the
            embedded study, written to OUT/lab_study.csv.
        participants: how many participants to sample.
        seed: the same seed gives the same study, byte for byte.
    """
    out.mkdir(parents=True, exist_ok=True)
    if data is None:
        embedded = kinencode.load_study()
        keep = sorted({t.participant for t in embedded})[:6]
        lab = embedded.subset([i for i, t in enumerate(embedded) if t.participant in keep], name="lab study")
        data = kinencode.write(lab, out / "lab_study.csv")
    model, sampled = out / "study_model.npz", out / "sampled_study.csv"
    kinencode_cli("synth", "--fit", data, "--out", model)
    kinencode_cli("synth", "--model", model, "--n-participants", participants, "--seed", seed, "--out", sampled)
    print(f"your study:    {summary(kinencode.load_study(data))}")
    print(f"sampled study: {summary(kinencode.load_study(sampled))}")


if __name__ == "__main__":
    tyro.cli(main)
