"""PNG figures of a bundle and an alteration (matplotlib, off-screen); colours follow the paper's Fig. 6."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from kinencode.alter.online import OnlineConfig
from kinencode.errors import InputError
from kinencode.io.atomic import atomic_path
from kinencode.trials import TrialSet

if TYPE_CHECKING:
    from kinencode.model.bundle import Bundle

__all__ = ["COLOURS", "write_figures", "write_readout_figures"]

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

    from kinencode.alter.registry import alter
    from kinencode.model.evaluate import validation_trials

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


def write_readout_figures(report: dict, out_dir: str | Path) -> list[Path]:
    """The readout's PNGs (:func:`kinencode.stimuli.readout.readout`): P("encodes") against ε̂ with the logistic fit,
    d′ per method with its 95 % interval, and each observer's d′ per method."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    normal = [s for s in report["stimuli"] if s["display"] == "normal" and s["eps_after"] is not None]
    fig, ax = plt.subplots(figsize=(5.5, 4))
    for cond, colour in (("control", COLOURS["human"]), ("altered", COLOURS["altered"])):
        pts = [s for s in normal if s["condition"] == cond]
        ax.scatter([s["eps_after"] for s in pts], [s["p_encodes"] for s in pts], s=[12 + 2 * s["n"] for s in pts],
                   color=colour, alpha=0.7, label=f"{cond} stimuli")
    fit = report["eps_slope"]
    x = np.linspace(0, 1, 101)
    ax.plot(x, 1 / (1 + np.exp(-(fit["intercept"] + fit["slope"] * x))), color="k",
            label=f"logistic fit, slope {fit['slope']:.2f} [{fit['ci'][0]:.2f}, {fit['ci'][1]:.2f}]")
    ax.set(xlabel="ε̂ of the stimulus (the classifier)", ylabel='P("encodes") (the observers)', xlim=(-0.02, 1.02),
           ylim=(-0.02, 1.02), title=f"{report['n_observers']} observers, {report['n_responses']} responses")
    ax.legend(loc="upper left", fontsize=8)
    paths.append(_save(fig, out_dir / "psychometric.png"))
    plt.close(fig)

    methods = list(report["methods"])
    fig, ax = plt.subplots(figsize=(max(4, 1.2 * len(methods) + 2), 3.5))
    d = np.array([report["methods"][m]["d_prime"] for m in methods])
    ci = np.array([report["methods"][m]["d_prime_ci"] for m in methods]).reshape(-1, 2)
    ax.bar(range(len(methods)), d, color=COLOURS["altered"], yerr=np.abs(ci.T - d), capsize=6)
    ax.axhline(0, color="k", lw=0.8)
    ax.set_xticks(range(len(methods)), methods, rotation=20, ha="right")
    ax.set(ylabel="d′ (95 % bootstrap CI over observers)", title="altered against the controls")
    paths.append(_save(fig, out_dir / "d_prime.png"))
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(max(4, 1.2 * len(methods) + 2), 3.5))
    for k, m in enumerate(methods):
        vals = [o[m] for o in report["observers"].values() if m in o]
        jitter = np.random.default_rng(k).uniform(-0.15, 0.15, len(vals))
        ax.scatter(k + jitter, vals, s=14, color=COLOURS["altered"], alpha=0.6)
        ax.plot([k - 0.3, k + 0.3], [report["methods"][m]["d_prime"]] * 2, color="k")
    ax.axhline(0, color="k", lw=0.8)
    ax.set_xticks(range(len(methods)), methods, rotation=20, ha="right")
    ax.set(ylabel="d′ of each observer", title="per observer (line: pooled d′)")
    paths.append(_save(fig, out_dir / "observer_d_prime.png"))
    plt.close(fig)
    return paths
