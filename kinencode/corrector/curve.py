"""The corrector's training curve, written into the bundle folder beside the policy: per-episode returns as CSV and
the curve against σ as PNG (matplotlib, off-screen)."""

from __future__ import annotations

import csv
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from kinencode.corrector.dqn import TrainingHistory

__all__ = ["write_training_curve"]


def write_training_curve(history: TrainingHistory, out_dir: str | Path) -> tuple[Path, Path]:
    """Write the per-episode return, its moving average and ε as CSV, and the curve against σ as PNG."""
    from matplotlib.figure import Figure  # not pyplot: no global backend or figure state is touched

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    avg = history.moving_average
    csv_path = out / "corrector_training.csv"
    with csv_path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["episode", "discounted_return", "moving_average", "epsilon"])
        for i, (r, a, e) in enumerate(zip(history.returns, avg, history.epsilons)):
            w.writerow([i, f"{r:.6g}", "" if np.isnan(a) else f"{a:.6g}", f"{e:.6g}"])
    fig = Figure(figsize=(7, 4))
    ax = fig.subplots()
    ax.plot(history.returns, color="0.75", lw=0.6, label="discounted return")
    ax.plot(avg, color="tab:blue", lw=1.6, label=f"moving average ({history.window} episodes)")
    ax.axhline(history.sigma, color="tab:red", ls="--", lw=1.0, label="σ")
    if history.episode_reached_sigma is not None:
        ax.axvline(history.episode_reached_sigma, color="tab:red", ls=":", lw=1.0)
    ax.set_xlabel("episode")
    ax.set_ylabel("discounted return")
    ax.set_ylim(bottom=max(np.min(history.returns), -3 * history.sigma) if history.returns else None,
                top=max(2 * history.sigma, np.nanmax(avg) * 1.1 if np.isfinite(avg).any() else 0))
    ax.legend(loc="lower right")
    fig.tight_layout()
    png_path = out / "corrector_training.png"
    fig.savefig(png_path, dpi=120)
    return csv_path, png_path
