"""PNG figures of a bundle and an alteration (matplotlib, off-screen); colours follow the paper's Fig. 6."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from kinencode.bundle import Bundle
from kinencode.io.atomic import atomic_path
from kinencode.online import OnlineConfig
from kinencode.trials import TrialSet
from kinencode.errors import InputError

__all__ = ["COLOURS", "write_figures"]

COLOURS = {"human": "#d62728", "reference": "#2ca02c", "altered": "#1f77b4"}
"""Human red, reference green, altered blue (the paper's figure)."""


def _save(fig, path: Path) -> Path:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, bbox_inches="tight", format="png")
    return path


def write_figures(bundle: Bundle, study: TrialSet, out_dir: str | Path, *, e_des: int = 1,
                  online: OnlineConfig = OnlineConfig()) -> list[Path]:
    """Training curves, the w̃ heat map and one example online alteration, as PNG files in ``out_dir``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from kinencode.evaluate import alter, validation_trials

    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise InputError(f"{out}: exists and is not a folder (--figures names a folder for the PNG files)")
    out.mkdir(exist_ok=True)
    written = []

    curve = bundle.manifest["metrics"]["training_curve"]
    fig, ax = plt.subplots(figsize=(6, 3.5))
    ax.plot(curve["train_loss"], label="training")
    ax.plot(curve["val_loss"], label="validation")
    ax.set(xlabel="epoch", ylabel="binary cross-entropy", title="ε̂ training (kept repetition)")
    ax.legend()
    written.append(_save(fig, out / "training_curves.png"))
    plt.close(fig)

    table = bundle.tables[e_des]
    fig, ax = plt.subplots(figsize=(6, 4.5))
    im = ax.imshow(table.grid[table.index], aspect="auto", cmap="viridis", vmin=0, vmax=1, interpolation="nearest")
    ax.set(xlabel="reference v_r ∈ D_e (index)", ylabel="v_ne ∈ D_¬e (index)", title=f"w̃ (e_des = {e_des}): c per pair")
    fig.colorbar(im, ax=ax, label="c")
    written.append(_save(fig, out / "w_table.png"))
    plt.close(fig)

    trial = validation_trials(bundle, study, e_des)[0][0]
    a = alter(bundle, trial, "online", e_des=e_des, online=online)
    t = np.arange(len(a.velocity)) * trial.dt
    fig, axes = plt.subplots(4, 1, figsize=(7, 8), sharex=True)
    n_h = trial.n_samples - 1  # the last velocity sample has no successor position (eq. (1)): not drawn
    for k, axis in enumerate("xyz"):
        axes[k].plot(t[:n_h], a.human_velocity[:n_h, k], color=COLOURS["human"], label="human v_h")
        axes[k].plot(t, a.reference_velocity[:, k], color=COLOURS["reference"], label="reference v_r")
        axes[k].plot(t, a.velocity[:, k], color=COLOURS["altered"], label="altered v_a")
        axes[k].set_ylabel(f"v{axis} [m/s]")
    fig.legend(*axes[0].get_legend_handles_labels(), loc="upper center", ncol=3, fontsize=8, bbox_to_anchor=(0.5, 1.0))
    axes[0].set_title(f"online alteration of trial {trial.id}: ε̂ {a.eps_original:.2f} → {a.eps:.2f}, "
                      f"final distance {1000 * a.final_distance:.0f} mm", pad=22)
    axes[3].step(t, a.c, where="post", color="k")
    axes[3].set(ylabel="c(t)", xlabel="time [s]", ylim=(-0.05, 1.05))
    written.append(_save(fig, out / "example_alteration.png"))
    plt.close(fig)
    return written
