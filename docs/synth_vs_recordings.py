"""Draw the embedded synthetic study's baseline velocity profile against the original recordings' (docs/method.md §5b).

Each baseline trial is resampled to 20 points over its own duration, as the classifier sees it; the figure shows the
mean ± sd over trials per axis, for the embedded study and for the published aggregates of the recordings.

    .venv/bin/python docs/synth_vs_recordings.py            # writes docs/synth_vs_recordings.png
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from kinencode.io.tidy_csv import read_csv  # noqa: E402
from kinencode.synth.generator import RECORDED_PROFILE_MEAN, RECORDED_PROFILE_SD, baseline_profile  # noqa: E402
from kinencode_assets import DEFAULT_STUDY  # noqa: E402

FIGURE = Path(__file__).with_suffix(".png")
"""Where the figure goes by default: beside this script."""


def main(study: Path = DEFAULT_STUDY, out: Path = FIGURE) -> None:
    mean, sd = baseline_profile(read_csv(study))
    points = np.arange(1, len(mean) + 1)
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.6), sharex=True, constrained_layout=True)
    for axis, (ax, name) in enumerate(zip(axes, ("x (lateral)", "y (forward)", "z (up)"))):
        for m, s, colour, label in ((RECORDED_PROFILE_MEAN, RECORDED_PROFILE_SD, "0.3", "recordings (§5b)"),
                                    (mean, sd, "tab:blue", "embedded study")):
            ax.fill_between(points, m[:, axis] - s[:, axis], m[:, axis] + s[:, axis], color=colour, alpha=0.25, lw=0)
            ax.plot(points, m[:, axis], color=colour, lw=2, label=label)
        ax.axhline(0.0, color="k", lw=0.5)
        ax.set_title(f"v_{name}")
        ax.set_xlabel("resampled point (of 20)")
        ax.set_xticks([1, 5, 10, 15, 20])
    axes[0].set_ylabel("velocity [m/s], mean ± sd over baseline trials")
    axes[0].legend(loc="lower left", fontsize=8)
    fig.savefig(out, dpi=120)
    print(f"wrote {out}")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--study", type=Path, default=DEFAULT_STUDY)
    parser.add_argument("--out", type=Path, default=Path(__file__).with_suffix(".png"))
    args = parser.parse_args()
    main(args.study, args.out)
