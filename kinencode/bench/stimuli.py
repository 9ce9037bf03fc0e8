"""Benchmarks of the stimulus export: rendering and encoding a video, frames per second; a whole continuum."""

from __future__ import annotations

import os
import resource
import tempfile
import time
from pathlib import Path

import numpy as np

from kinencode.bench.records import Record, record
from kinencode.model.bundle import Bundle
from kinencode.robots.ik import solve_trajectory
from kinencode.robots.registry import load_robot
from kinencode.stimuli.video import render_video
from kinencode.trials import TrialSet

__all__ = ["bench_continuum", "bench_render", "run"]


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


def bench_continuum(bundle: Bundle, study: TrialSet, *, repeats: int = 1, levels: int = 7, n: int = 5) -> list[Record]:
    """Seconds to export a continuum of ``levels`` levels for ``n`` trials with MP4s (point-light, 640 × 480,
    50 frames/s, offline_retimed, the jsPsych experiment when its files are installed), the median of ``repeats``."""
    from kinencode.errors import InputError
    from kinencode.stimuli import export_stimuli
    from kinencode.stimuli.experiment import ExperimentConfig, jspsych_dir

    try:
        jspsych_dir(None)
        experiment: ExperimentConfig | None = ExperimentConfig()
    except InputError:
        experiment = None
    times, cpu = [], []
    with tempfile.TemporaryDirectory() as d:
        for k in range(max(repeats, 1)):
            c = _cpu_s()
            t = time.perf_counter()
            out = export_stimuli(bundle, study, Path(d) / f"set{k}", n=n, methods=("offline_retimed",), levels=levels,
                                 experiment=experiment, progress=False)
            times.append(time.perf_counter() - t)
            cpu.append(_cpu_s() - c)
        videos = len(list((out / "video").glob("*.mp4")))
    return [record("export.continuum_s", float(np.median(times)), "s", levels=levels, trials=n, videos=videos,
                   method="offline_retimed", video="point-light", size="640x480", fps=50,
                   experiment=experiment is not None, repeats=len(times), target_s=60,
                   cpu_s=float(np.median(cpu)), load_average_1min=os.getloadavg()[0],
                   includes="choice, levels, IK, csv/c3d/joints, MP4 encoding, judge per level, manifest")]


def _cpu_s() -> float:
    """CPU seconds of this process and its finished children (ffmpeg), user and system."""
    own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def run(bundle: Bundle, study: TrialSet, repeats: int, quick: bool) -> list[Record]:
    """The ``stimuli`` group."""
    return (bench_render(bundle, study, repeats=1 if quick else max(1, repeats // 2))
            + bench_continuum(bundle, study, repeats=1 if quick else max(1, repeats // 3)))
