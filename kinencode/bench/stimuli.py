"""Benchmarks of the stimulus export: rendering and encoding a video, frames per second."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from kinencode.bench.records import Record, record
from kinencode.model.bundle import Bundle
from kinencode.robots.ik import solve_trajectory
from kinencode.stimuli.video import render_video
from kinencode.robots.registry import load_robot
from kinencode.trials import TrialSet

__all__ = ["bench_render", "run"]


def bench_render(bundle: Bundle, study: TrialSet, *, repeats: int = 3, size: tuple[int, int] = (640, 480),
                 fps: float = 50) -> list[Record]:
    """Frames per second of rendering and encoding one stimulus to MP4: point-light and the avatar's stick figure."""
    trial = max(study, key=lambda t: t.n_samples)
    rob = load_robot("avatar")
    q = solve_trajectory(rob, trial.position).q
    out = []
    with tempfile.TemporaryDirectory() as d:
        for name, kind in (("stimuli.render_fps", "point-light"), ("stimuli.render_fps_stick", "robot")):
            rates, frames = [], 0
            for k in range(max(repeats, 1)):
                t = time.perf_counter()
                info = render_video(Path(d) / f"{k}.mp4", positions=trial.position, dt=trial.dt, fps=fps,
                                    kind=kind, robot=rob, q=q, size=size)
                rates.append(info.n_frames / (time.perf_counter() - t))
                frames = info.n_frames
            out.append(record(name, float(np.median(rates)), "frames/s", kind=kind, width=size[0], height=size[1],
                              fps=fps, frames=frames, trial=trial.id, includes="rasterising + H.264 encoding"))
    return out


def run(bundle: Bundle, study: TrialSet, repeats: int, quick: bool) -> list[Record]:
    """The ``stimuli`` group."""
    return bench_render(bundle, study, repeats=1 if quick else max(1, repeats // 2))
