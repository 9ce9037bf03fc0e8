"""Write a stimulus set: every file of every stimulus into a temporary folder, renamed into place when complete."""

from __future__ import annotations

import csv
import dataclasses
import datetime
import json
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from tqdm.auto import tqdm

import kinencode
from kinencode.alter.alteration import Alteration, altered_trial, original_trial
from kinencode.alter.online import OnlineConfig
from kinencode.errors import InputError
from kinencode.io.atomic import atomic_dir, sha256
from kinencode.io.filenames import safe_names
from kinencode.model.bundle import Bundle
from kinencode.stimuli.continuum import (
    WEIGHTED,
    Level,
    check_levels,
    design_of,
    level_alteration,
    level_record,
    levels_of,
)
from kinencode.stimuli.experiment import ExperimentConfig, jspsych_dir, write_experiment
from kinencode.stimuli.motion import check_motion, write_motion
from kinencode.stimuli.orders import ORDER_RULE, OrderDesign
from kinencode.stimuli.rank import check_methods, human_ranges, original_row, usable
from kinencode.stimuli.select import PRACTICE_RULE, Clarity, best_methods, choose, practice_trials
from kinencode.stimuli.video import VIEWS, Camera, camera_for, frame_count, render_video
from kinencode.trials import Trial, TrialSet

if TYPE_CHECKING:
    from kinencode.robots.ik import IKResult

__all__ = ["CONTROLS", "STIMULUS_KIND", "VIDEO_KINDS", "PageWriter", "check_export", "export_stimuli"]

PageWriter = Callable[[Alteration, "IKResult", "IKResult", str, bool], str]
"""Builds one stimulus's HTML page: (alteration, IK of the altered path, IK of the human path, robot, original) to
the page's text; ``original`` asks for the person's own movement. The app provides one
(``kinencode_app.publish.stimulus_html``); the library writes what it returns and never imports it."""

STIMULUS_KIND = "kinencode-stimuli"
"""The ``kind`` of a stimulus folder's manifest (an existing folder is replaced only when it is one)."""

VIDEO_KINDS = ("point-light", "point-light-arm", "robot", "none")

CONTROLS = {
    "inverted": "the video upside down (the picture turned by 180 degrees about the horizontal axis)",
    "reversed": "the movement played backwards in time",
    "duration_matched": "the movement resampled to the median duration of the set's stimuli (speed cues removed)",
    "scrambled": "stick figure or point-light arm: one dot per joint, each moved to a random start in the figure's "
                 "bounding box, keeping its own trajectory (seeded by the set's seed and the stimulus)",
}
"""The display controls of biological-motion research: each is a video of a stimulus shown differently; the
stimulus's csv, c3d and joints files are those of the movement as recorded or altered."""


def _check_out(out: Path) -> None:
    """Refuse to replace anything but an earlier stimulus folder (or an empty one)."""
    if not out.exists():
        return
    if not out.is_dir():
        raise InputError(f"{out}: exists and is not a folder; choose another --out")
    if not any(out.iterdir()):
        return
    try:
        kind = json.loads((out / "manifest.json").read_text()).get("kind")
    except (OSError, ValueError, AttributeError):
        kind = None
    if kind != STIMULUS_KIND:
        raise InputError(f"{out}: exists and is not a kinencode stimulus folder; it would be replaced whole, "
                         "so choose another --out")


_CONDITION_COLUMNS = ("phase", "stimulus", "trial", "trial_index", "version_index", "display_index", "participant",
                      "method", "condition", "display", "e_des", "source_label", "eps_before", "eps_after", "score",
                      "success", "c", "distance", "final_distance", "duration", "peak_speed", "peak_time",
                      "normalised_jerk", "plausible", "failed", "reference", "matched", "n_frames", "fps", "video",
                      "csv", "c3d", "joints", "level", "weight", "order_rule")


def check_export(out: str | Path, *, trial_ids: Sequence[str] = (), n: int = 5, methods: Iterable[str] | None = (),
                 robot: str = "avatar", video: str = "point-light", view: str = "observer", fps: float = 50,
                 size: tuple[int, int] = (640, 480), controls: Sequence[str] = (), experiment: bool = True,
                 jspsych: str | Path | None = None, levels: int | None = None, bvh: bool = False,
                 beyond: bool = False) -> tuple[tuple[str, ...], tuple[str, ...], Camera, Path | None]:
    """Refuse :func:`export_stimuli`'s arguments that need no study or bundle to be wrong (one :class:`InputError`
    each), so that a caller can check them before loading either; returns the methods and controls checked and
    deduplicated, the video's camera and jsPsych's folder (None without an experiment or a video)."""
    from kinencode.robots.registry import ROBOTS

    out = Path(out)
    methods = tuple(methods or ())
    if methods:
        methods = check_methods(methods)
    if "original" in methods:
        raise InputError("'original' is always exported as the control; list only alteration methods")
    check_levels(levels, beyond, methods)
    if video not in VIDEO_KINDS:
        raise InputError(f"unknown video {video!r}; choose one of {', '.join(VIDEO_KINDS)}")
    if view not in VIEWS:
        raise InputError(f"unknown view {view!r}; choose one of {', '.join(VIEWS)}")
    if robot not in ROBOTS:
        raise InputError(f"unknown robot {robot!r}; choose one of {', '.join(ROBOTS)}")
    if not fps > 0:
        raise InputError(f"fps must be positive, got {fps}")
    if not trial_ids and n < 1:
        raise InputError(f"n must be at least 1, got {n}")
    controls = tuple(dict.fromkeys(controls))
    unknown = [c for c in controls if c not in CONTROLS]
    if unknown:
        raise InputError(f"unknown control(s) {', '.join(unknown)}; choose from {', '.join(CONTROLS)}")
    if controls and video == "none":
        raise InputError("the display controls are videos; export with --video point-light or robot")
    if "scrambled" in controls and video not in ("robot", "point-light-arm"):
        raise InputError("the scrambled control needs the stick figure or the point-light arm (--video robot or "
                         "point-light-arm)")
    check_motion(robot, video, bvh=bvh)
    camera = camera_for(view, video, size)
    node_modules = jspsych_dir(jspsych) if experiment and video != "none" else None
    _check_out(out)
    return methods, controls, camera, node_modules


def export_stimuli(bundle: Bundle, study: TrialSet, out: str | Path, *, trial_ids: Sequence[str] = (), n: int = 5,
                   methods: Iterable[str] | None = (), e_des: int = 1, robot: str = "avatar",
                   video: str = "point-light", view: str = "observer", fps: float = 50, seed: int = 0,
                   online: OnlineConfig = OnlineConfig(), size: tuple[int, int] = (640, 480), scene: bool = True,
                   clarity: Clarity = Clarity(), controls: Sequence[str] = (),
                   experiment: ExperimentConfig | None = ExperimentConfig(), jspsych: str | Path | None = None,
                   html: PageWriter | None = None, levels: int | None = None, beyond: bool = False,
                   progress: bool = True, gltf: bool = False, bvh: bool = False) -> Path:
    """Write a complete stimulus set (layout and counterbalancing in the module docstring) and return its folder.

    Args:
        bundle: The trained bundle.
        study: The study holding the trials.
        out: The stimulus folder; written whole into a temporary sibling, then renamed. An existing folder is
            replaced only if it is empty or an earlier stimulus set.
        trial_ids: Trials to export; default the ``n`` best by :data:`SELECTION_RULE`: successful, plausible
            and ending within δ_pos first, held out from training first, closest to the original movement
            (smallest dist(v_h, v_a)), spread over participants.
        n: How many trials when none are named.
        methods: Alteration methods per trial; the original is always added as the control. None or empty: the
            best available: of :data:`kinencode.stimuli.select.BEST_CANDIDATES` the one giving the most usable stimuli
            (see :func:`best_methods`).
        e_des: 1 adds the information, 0 removes it.
        robot: Robot or avatar of :mod:`kinencode.robots.registry` for the joint trajectory (and the "robot" video).
        video: "point-light" (white wrist dot on black), "robot" (stick figure from FK of the IK joints) or "none".
        view: Viewpoint of :data:`kinencode.stimuli.video.VIEWS`.
        fps: Video frame rate [frames/s].
        seed: With each observer's id, seeds that observer's order (:mod:`kinencode.stimuli.orders`).
        online: T0, ΔT and matching of the online methods.
        size: Video width and height [px], both even.
        scene: Draw the table and the cubes faintly behind the movement.
        html: Also write one HTML page per stimulus (``html/<stimulus>.html``, built by this function) and an
            ``index.html`` linking them.
        clarity: The thresholds of a clear control and a clear encoder for the automatic choice (named trials are
            taken as they are); fewer than ``n`` qualifying trials is an error that names the thresholds.
        controls: Display controls of :data:`CONTROLS` to add for every stimulus (a video each, labelled by
            ``display`` in conditions.csv and the manifest); "scrambled" needs ``video="robot"``.
        experiment: The browser experiment's task (``experiment/index.html``, on jsPsych); None: none. Written only
            with a video.
        jspsych: The node_modules folder holding jsPsych (:func:`kinencode.stimuli.experiment.jspsych_dir`).
        levels: K graded stimuli per trial and method instead of one (:mod:`kinencode.stimuli.continuum`): level 0
            the original, level K − 1 the method's movement (weight 1), evenly spaced weights between; each level a
            version of the trial in the observers' orders. None: the original and each method's movement.
        beyond: With ``levels``, weights up to :data:`kinencode.stimuli.continuum.BEYOND_MAX`, past the method's
            movement (only for the methods with a weight, :data:`kinencode.stimuli.continuum.WEIGHTED`).
        progress: Show a progress bar.
        gltf: Also write each stimulus as an animated glTF (``gltf/<stimulus>.glb``, :mod:`kinencode.stimuli.gltf`).
        bvh: Also write each stimulus's joint trajectory as BVH (``bvh/<stimulus>.bvh``); the avatar only.
    """
    from kinencode.robots.registry import load_robot

    out = Path(out)
    methods, controls, camera, node_modules = check_export(
        out, trial_ids=trial_ids, n=n, methods=methods, robot=robot, video=video, view=view, fps=fps, size=size,
        controls=controls, experiment=experiment is not None, jspsych=jspsych, levels=levels, beyond=beyond,
        bvh=bvh)
    n_practice = experiment.n_practice if experiment is not None and video != "none" else 0
    ex = _prepare(bundle, study, tuple(trial_ids), n, methods, e_des, online, clarity, n_practice,
                  levels_of(levels, beyond) if levels else (), progress)
    ex.writer = _Writer(robot, load_robot(robot), video, view, camera, fps, scene, seed, html, controls, gltf, bvh)
    settings = dict(trial_ids=list(trial_ids), n=n, methods=list(ex.methods), e_des=e_des, robot=robot, video=video,
                    view=view, fps=fps, seed=seed, size=list(size), scene=scene, online=dataclasses.asdict(online),
                    html=html is not None, clarity=dataclasses.asdict(clarity), controls=list(controls),
                    n_practice=n_practice, levels=levels, beyond=beyond, gltf=gltf, bvh=bvh)
    with atomic_dir(out) as tmp:
        stimuli, movements = _write_stimuli(ex, tmp, progress)
        if html is not None:
            (tmp / "index.html").write_text(_index_html(study.name, [s for s in stimuli.values()
                                                                    if s["phase"] == "test"]), encoding="utf-8")
        _write_controls(ex, tmp, stimuli, movements, progress)
        design, listed = _presentation(ex, stimuli)
        items = _write_conditions(tmp / "conditions.csv", listed, e_des, fps)
        manifest = _manifest(ex, settings, design, listed, stimuli)
        manifest["continuum"] = _continuum_record(ex, beyond) if ex.levels else None
        manifest["experiment"] = (write_experiment(tmp, items, design, experiment, node_modules)
                                  if node_modules is not None else None)
        manifest["files"] = {p.relative_to(tmp).as_posix(): sha256(p) for p in sorted(tmp.rglob("*")) if p.is_file()}
        (tmp / "manifest.json").write_text(json.dumps(manifest, indent=2, sort_keys=True, default=_json) + "\n")
    return out


@dataclasses.dataclass(frozen=True)
class Job:
    """One stimulus to write: a trial in one version (``original`` or a method), shown in the test or practice."""

    trial: Trial
    version: str
    phase: str

    @property
    def original(self) -> bool:
        """The person's own movement (the control)."""
        return self.version == "original"


@dataclasses.dataclass(frozen=True)
class _Writer:
    """How each stimulus is written: the robot for the joints (and its video), the video's settings, the pages."""

    robot_name: str
    robot: Any
    video: str
    view: str
    camera: Camera
    fps: float
    scene: bool
    seed: int
    html: PageWriter | None
    controls: tuple[str, ...]
    gltf: bool = False
    bvh: bool = False


@dataclasses.dataclass
class _Export:
    """Everything an export decides before its first file: the trials, their rows and alterations, the jobs."""

    bundle: Bundle
    study: TrialSet
    e_des: int
    methods: tuple[str, ...]
    trials: list[Trial]
    practice: list[Trial]
    versions: tuple[str, ...]
    jobs: list[Job]
    rows: dict[tuple[str, str], Any]
    alts: dict[tuple[str, str], Alteration]
    selection: dict[str, Any]
    levels: tuple[Level, ...]
    continuum: dict[str, tuple[str, Level]]
    """Continua only: each test version's method and level (``original`` is level 0 of every method)."""
    ranges: Any
    same: bool
    held: set[str] | None
    names: dict[str, str]
    writer: _Writer | None = None


def _prepare(bundle: Bundle, study: TrialSet, trial_ids: tuple[str, ...], n: int, methods: tuple[str, ...],
             e_des: int, online: OnlineConfig, clarity: Clarity, n_practice: int, levels: tuple[Level, ...] = (),
             progress: bool = False) -> _Export:
    """Choose the methods, the test and practice trials (:mod:`kinencode.stimuli.select`) and list the jobs; with
    ``levels``, every level of every method is a version of each test trial."""
    methods_rule = "given by the caller"
    if not methods:
        methods, methods_rule = best_methods(bundle, study, n, e_des, online,
                                             WEIGHTED if levels and levels[-1].weight > 1 else None)
    trials, rows, alts, selection = choose(bundle, study, trial_ids, n, methods, e_des, online, clarity)
    selection.update(methods=list(methods), methods_rule=methods_rule, chosen=_chosen(trials, rows, methods))
    practice = [study.by_id(t) for t in practice_trials(rows, [t.id for t in trials], methods, n_practice,
                                                        clarity, e_des)]
    selection["practice"] = {"rule": PRACTICE_RULE, "trials": [t.id for t in practice]}
    same = study.fingerprint() == bundle.manifest["dataset"]["fingerprint"]
    held = set(bundle.validation_ids) if same else None
    continuum = {"original": ("original", levels[0])} if levels else {}
    continuum.update({lv.version(m): (m, lv) for m in methods for lv in levels[1:]})
    versions = tuple(continuum) if levels else ("original", *methods)
    if levels:
        _level_rows(bundle, study, trials, continuum, rows, alts, e_des, held, progress)
    # Every test trial in every version, then each practice trial in one version (the original or a method's own
    # movement, never an intermediate level: practice teaches the two ends).
    ends = ("original", *methods)
    jobs = [Job(t, v, "test") for t in trials for v in versions]
    jobs += [Job(t, ends[p % len(ends)], "practice") for p, t in enumerate(practice)]
    # File names come from trial ids, i.e. from data: cleaned, and never outside the folder.
    return _Export(bundle, study, e_des, tuple(methods), trials, practice, versions, jobs, rows, alts, selection,
                   levels, continuum, human_ranges(study), same, held, safe_names([t.id for t in trials + practice]))


def _level_rows(bundle: Bundle, study: TrialSet, trials: Sequence[Trial], continuum: dict[str, tuple[str, Level]],
                rows: dict, alts: dict, e_des: int, held: set[str] | None, progress: bool) -> None:
    """Every level's alteration and row (:func:`kinencode.stimuli.continuum.level_alteration`), added to ``rows``
    and ``alts`` under (trial, version)."""
    from kinencode.stimuli.rank import contrast_sets, rows_of

    todo = [(t, v, m, lv) for t in trials for v, (m, lv) in continuum.items() if lv.level > 0]
    made = [level_alteration(bundle, alts[(t.id, m)], lv.weight)
            for t, v, m, lv in tqdm(todo, desc="levels", unit="level", disable=not progress)]
    encoding, _ = contrast_sets(bundle, study, e_des)
    for (t, v, _, _), a, row in zip(todo, made, rows_of(made, human_ranges(study), encoding, held)):
        alts[(t.id, v)] = a
        rows[(t.id, v)] = row


def _chosen(trials: Sequence[Trial], rows: dict[tuple[str, str], Any], methods: Sequence[str]) -> list[dict]:
    """The manifest's record of each chosen trial: held out, usable, and each method's figures."""
    keys = ("success", "plausible", "score", "c", "distance", "final_distance", "failed")
    return [{"trial": t.id, "participant": t.participant, "held_out": bool(rows[(t.id, methods[0])].held_out),
             "usable": all(usable(rows[(t.id, m)]) for m in methods),
             "methods": {m: {k: rows[(t.id, m)].as_dict()[k] for k in keys} for m in methods}}
            for t in trials]


def _movement(ex: _Export, job: Job) -> tuple[Any, Trial, dict[str, np.ndarray]]:
    """A job's row of figures and its movement as a trial with per-sample columns (c(t), ε̂(t), …)."""
    trial = job.trial
    if job.original:
        eps0 = float(ex.bundle.encoder.predict(trial.velocity))
        row = original_row(trial, eps0, ex.e_des, ex.ranges, ex.held is None or trial.id in ex.held)
        return (row, *original_trial(trial, ex.bundle.encoder))
    stim, extras = altered_trial(ex.alts[(trial.id, job.version)], ex.bundle.encoder)
    if job.version in ex.continuum:  # a level: named by its version, its level and weight in the metadata
        _, level = ex.continuum[job.version]
        stim = dataclasses.replace(stim, id=f"{trial.id}_{job.version}",
                                   metadata={**stim.metadata, "level": level.level, "weight": level.weight})
    return ex.rows[(trial.id, job.version)], stim, extras


def _write_motion(w: _Writer, tmp: Path, sid: str, stim: Trial, extras: dict[str, np.ndarray]) -> tuple[
        dict[str, str], IKResult]:
    """The per-stimulus motion files (csv, c3d, the robot's joints): each format one entry of ``files``."""
    from kinencode.io.c3d import write_c3d
    from kinencode.io.tidy_csv import write_csv
    from kinencode.robots.ik import solve_trajectory, write_joint_csv

    files = {"csv": f"csv/{sid}.csv", "c3d": f"c3d/{sid}.c3d", "joints": f"joints/{sid}_{w.robot_name}.csv"}
    write_csv([stim], tmp / files["csv"], extras={stim.id: extras})
    write_c3d(stim, tmp / files["c3d"], extras={stim.id: extras})
    ik = solve_trajectory(w.robot, stim.position)
    write_joint_csv(ik, stim.dt, tmp / files["joints"])
    return files, ik


def _write_stimulus(ex: _Export, tmp: Path, job: Job, sid: str, human_ik: IKResult | None) -> tuple[
        dict[str, Any], Trial, IKResult]:
    """Write one stimulus (motion files, page, video) and return its manifest record, movement and IK."""
    w = ex.writer
    row, stim, extras = _movement(ex, job)
    files, ik = _write_motion(w, tmp, sid, stim, extras)
    files.update(write_motion(tmp, sid, stim, ik, w.robot, human=job.trial.position, altered=not job.original,
                              video=w.video, gltf=w.gltf, bvh=w.bvh))
    if job.original:
        human_ik = ik
    if w.html is not None and job.phase == "test":
        files["html"] = f"html/{sid}.html"
        alt = ex.alts[(job.trial.id, ex.methods[0] if job.original else job.version)]
        page = w.html(alt, ik, human_ik, w.robot_name, job.original)
        (tmp / files["html"]).write_text(page, encoding="utf-8")
    info = None
    if w.video != "none":
        files["video"] = f"video/{sid}.mp4"
        info = render_video(tmp / files["video"], positions=stim.position, dt=stim.dt, fps=w.fps, view=w.camera,
                            kind=w.video, robot=w.robot, q=ik.q, scene=w.scene)
    trial = job.trial
    record = {
        "stimulus": sid, "trial": trial.id, "participant": trial.participant, "method": job.version,
        "condition": "control" if job.original else "altered", "display": "normal", "phase": job.phase,
        "source_label": "" if trial.label is None else trial.label,
        "figures": row.as_dict(), "checks": [dataclasses.asdict(c) for c in row.checks],
        "n_samples": stim.n_samples, "dt": stim.dt,
        "n_frames": info.n_frames if info else frame_count(stim.n_samples, stim.dt, w.fps),
        "ik": {"reachable_fraction": ik.reachable_fraction, "max_residual_m": float(ik.residual.max()),
               "max_joint_step_rad": ik.max_joint_step, "tol_m": ik.tol},
        "files": files,
    }
    if job.phase == "test" and job.version in ex.continuum:
        method, level = ex.continuum[job.version]
        record.update(method=method, version=job.version, level=level.level, weight=level.weight,
                      continuum=level_record(level, row))
    return record, stim, ik


def _sid(ex: _Export, trial: Trial, version: str) -> str:
    return f"{ex.names[trial.id]}_{version}"


def _write_stimuli(ex: _Export, tmp: Path, progress: bool) -> tuple[dict[str, dict], dict[str, tuple]]:
    """Every job's stimulus: the manifest records by stimulus id, and the test movements with their IK."""
    w = ex.writer
    for sub in ("csv", "c3d", "joints") + (("video",) if w.video != "none" else ()) + (("html",) if w.html else ()):
        (tmp / sub).mkdir()
    stimuli: dict[str, dict[str, Any]] = {}
    movements: dict[str, tuple] = {}
    human_ik = None
    for job in tqdm(ex.jobs, desc="export", unit="stimulus", disable=not progress):
        sid = _sid(ex, job.trial, job.version)
        stimuli[sid], stim, ik = _write_stimulus(ex, tmp, job, sid, human_ik)
        if job.original:
            human_ik = ik
        if job.phase == "test":
            movements[sid] = (stim, ik)
    return stimuli, movements


def _write_controls(ex: _Export, tmp: Path, stimuli: dict[str, dict], movements: dict[str, tuple],
                    progress: bool) -> None:
    """The display controls' videos of every test stimulus (:data:`CONTROLS`), added to ``stimuli``."""
    w = ex.writer
    if not w.controls:
        return
    median_duration = float(np.median([m.n_samples * m.dt for m, _ in movements.values()]))
    for display in w.controls:
        for k, (sid, (stim, ik)) in enumerate(tqdm(list(movements.items()), desc=display, unit="video",
                                                   disable=not progress)):
            src = stimuli[sid]
            cid = f"{sid}_{display}"
            pos, q, dt = stim.position, ik.q, stim.dt
            if display == "reversed":
                pos, q = pos[::-1], q[::-1]
            elif display == "duration_matched":
                dt = median_duration / stim.n_samples
            files = {**src["files"], "video": f"video/{cid}.mp4"}
            info = render_video(tmp / files["video"], positions=pos, dt=dt, fps=w.fps, view=w.camera, kind=w.video,
                                robot=w.robot, q=q, scene=w.scene, inverted=display == "inverted",
                                scramble=w.seed * 1_000_003 + k if display == "scrambled" else None)
            stimuli[cid] = {**src, "stimulus": cid, "display": display, "source_stimulus": sid,
                            "n_frames": info.n_frames, "duration_s": info.n_frames / w.fps, "files": files}


def _presentation(ex: _Export, stimuli: dict[str, dict]) -> tuple[OrderDesign, list[tuple[dict, tuple | None]]]:
    """The order design and every stimulus as presented: practice first (no place in the design), then each test
    stimulus with its (trial, version, display) indices."""
    displays = ("normal", *ex.writer.controls)
    design = OrderDesign(n_trials=len(ex.trials), n_versions=len(ex.versions), n_displays=len(displays),
                         seed=ex.writer.seed)
    listed = [(stimuli[_sid(ex, j.trial, j.version)], None) for j in ex.jobs if j.phase == "practice"]
    listed += [(stimuli[_sid(ex, t, v) + ("" if d == "normal" else f"_{d}")], (i, j, di))
               for di, d in enumerate(displays) for i, t in enumerate(ex.trials) for j, v in enumerate(ex.versions)]
    return design, listed


_FIGURE_COLUMNS = ("eps_before", "eps_after", "score", "success", "c", "distance", "final_distance", "duration",
                   "peak_speed", "peak_time", "normalised_jerk", "plausible", "failed", "reference", "matched")


def _write_conditions(path: Path, listed: list[tuple[dict, tuple | None]], e_des: int, fps: float) -> list[dict]:
    """``conditions.csv``, one row per stimulus as presented; returns the experiment's items."""
    items = []
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=_CONDITION_COLUMNS, lineterminator="\n")
        w.writeheader()
        for s, where in listed:
            fig = s["figures"]
            index = dict(zip(("trial_index", "version_index", "display_index"), where or ("", "", "")))
            items.append({"stimulus": s["stimulus"], "video": s["files"].get("video"), "condition": s["condition"],
                          "method": s["method"], "display": s["display"], "phase": s["phase"], **index})
            w.writerow({"phase": s["phase"], "stimulus": s["stimulus"], "trial": s["trial"], **index,
                        "participant": s["participant"], "method": s["method"], "condition": s["condition"],
                        "display": s["display"], "e_des": e_des, "source_label": s["source_label"],
                        **{c: _cell(fig[c]) for c in _FIGURE_COLUMNS},
                        "n_frames": s["n_frames"], "fps": f"{fps:g}", "video": s["files"].get("video", ""),
                        "csv": s["files"]["csv"], "c3d": s["files"]["c3d"], "joints": s["files"]["joints"],
                        "level": s.get("level", ""), "weight": _cell(s.get("weight")),
                        "order_rule": ORDER_RULE if where else "practice: the rows of phase practice, in this "
                                                               "order, before the test, for every observer"})
    return items


def _manifest(ex: _Export, settings: dict[str, Any], design: OrderDesign, listed: list[tuple[dict, tuple | None]],
              stimuli: dict[str, dict]) -> dict[str, Any]:
    """The manifest but for the experiment and the files' checksums (added once those are written)."""
    w, bundle, study = ex.writer, ex.bundle, ex.study
    displays = ("normal", *w.controls)
    return {
        "kind": STIMULUS_KIND, "format_version": 1, "kinencode_version": kinencode.__version__,
        "created_at": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "settings": settings, "seed": w.seed,
        "bundle": {"fingerprint": bundle.fingerprint, "contrast": bundle.contrast,
                   "dataset_fingerprint": bundle.manifest["dataset"]["fingerprint"]},
        "study": {"name": study.name, "fingerprint": study.fingerprint(), "n_trials": len(study),
                  "is_training_study": ex.same},
        "human_ranges": ex.ranges.to_dict(),
        "selection": ex.selection,
        "counterbalancing": {"design": "latin-square per observer", **dataclasses.asdict(design),
                             "versions": list(ex.versions), "displays": list(displays), "rule": ORDER_RULE,
                             "blocks": len(ex.versions) * len(displays),
                             "practice": [s["stimulus"] for s, where in listed if where is None]},
        "controls": {c: CONTROLS[c] for c in w.controls},
        "video": None if w.video == "none" else {
            "kind": w.video, "view": w.view,
            "camera": dataclasses.asdict(w.camera), "fps": w.fps, "codec": "h264", "pix_fmt": "yuv420p",
            "audio": False, "frames": "round(n_samples * dt * fps); frame k shows t = k / fps"},
        "trials": [t.id for t in ex.trials],
        "stimuli": list(stimuli.values()),
    }


def _continuum_record(ex: _Export, beyond: bool) -> dict[str, Any]:
    """The manifest's ``continuum``: the levels, how each method's are made, and per level over the test trials
    the figures and the realism judge's reading (:mod:`kinencode.model.judge`, against recorded movements that
    encode e_des of other participants, as ``kinencode evaluate`` judges)."""
    from kinencode.model.evaluate import judged_pools
    from kinencode.model.judge import REPEATS, features, separability

    recorded, _ = judged_pools(ex.bundle, ex.study, TrialSet(list(ex.trials), name="chosen"), ex.same, ex.e_des)
    recorded_x = features(recorded, ex.study.dt)  # the same recorded side for every level: its features once
    per_level = []
    for version, (method, level) in ex.continuum.items():
        rows = [ex.rows[(t.id, version)] if level.level else None for t in ex.trials]
        moves = ([_cut(ex.alts[(t.id, version)].velocity) for t in ex.trials] if level.level
                 else [t.velocity for t in ex.trials])
        # model.judge.discriminability, its recorded features computed once
        judge = (separability(features(moves, ex.study.dt), recorded_x, repeats=_JUDGE_REPEATS)
                 if min(len(moves), len(recorded)) >= 2 else None)
        entry = {"version": version, "method": method, "level": level.level, "weight": level.weight,
                 "judge_discriminability": judge, "n_trials": len(moves), "n_recorded_for_judge": len(recorded)}
        if level.level:
            entry.update(eps_mean=float(np.mean([r.eps_after for r in rows])),
                         passing=sum(level_record(level, r)["passes"] for r in rows))
        per_level.append(entry)
    return {"levels": [dataclasses.asdict(lv) for lv in ex.levels], "beyond": beyond,
            "design": {m: design_of(m) for m in ex.methods},
            "rule": "level 0 is the original (the control, shared by every method); a level that fails a check or "
                    "ends off the object is kept, marked in its stimulus's continuum.fails",
            "judge": "discriminability (kinencode.model.judge): cross-validated balanced accuracy of telling the "
                     "level's movements from recorded ones that encode e_des; 0.5 = indistinguishable; "
                     f"{_JUDGE_REPEATS} repetitions of its folds (evaluate uses {REPEATS})",
            "per_level": per_level}


_JUDGE_REPEATS = 2
"""Repetitions of the judge's folds per level: 10 (evaluate's) took 7.8 s a level on this machine, most of a
7-level export."""


def _cut(v: np.ndarray) -> np.ndarray:
    from kinencode import signals

    return v[: int(signals.signal_length(v)) or len(v)]


def _index_html(title: str, stimuli: Iterable[dict[str, Any]]) -> str:
    """A page linking every stimulus page of the set."""
    from html import escape

    items = "\n".join(f'<li><a href="{escape(s["files"]["html"])}">{escape(s["stimulus"])}</a> · trial '
                      f'{escape(s["trial"])} · {escape(s["method"])} ({s["condition"]})</li>' for s in stimuli)
    heading = escape(f"kinencode stimuli: {title}" if title else "kinencode stimuli")
    return (f'<!doctype html>\n<html lang="en"><head><meta charset="utf-8"><title>{heading}</title></head>\n'
            f"<body><h1>{heading}</h1>\n<p>Each page plays one stimulus offline (open it from disk).</p>\n"
            f"<ul>\n{items}\n</ul>\n</body></html>\n")


def _cell(v: Any) -> Any:
    if v is None:
        return ""
    if isinstance(v, bool):
        return int(v)
    if isinstance(v, float):
        return repr(v)
    return v


def _json(v: Any) -> Any:
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, np.ndarray):
        return v.tolist()
    raise TypeError(f"not JSON-serialisable: {type(v).__name__}")
