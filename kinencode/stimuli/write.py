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
from kinencode.model.bundle import Bundle
from kinencode.errors import InputError
from kinencode.alter.alteration import Alteration, altered_trial, original_trial
from kinencode.io.atomic import atomic_dir, sha256
from kinencode.io.filenames import safe_names
from kinencode.alter.online import OnlineConfig
from kinencode.stimuli.video import VIEWS, Camera, camera_for, frame_count, render_video
from kinencode.stimuli.experiment import ExperimentConfig, jspsych_dir, write_experiment
from kinencode.stimuli.motion import check_motion, write_motion
from kinencode.stimuli.rank import check_methods, human_ranges, original_row, usable
from kinencode.stimuli.orders import ORDER_RULE, OrderDesign
from kinencode.stimuli.select import Clarity, best_methods, choose, practice_trials
from kinencode.trials import TrialSet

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
                      "csv", "c3d", "joints", "order_rule")


def check_export(out: str | Path, *, trial_ids: Sequence[str] = (), n: int = 5, methods: Iterable[str] | None = (),
                 robot: str = "avatar", video: str = "point-light", view: str = "observer", fps: float = 50,
                 size: tuple[int, int] = (640, 480), controls: Sequence[str] = (), experiment: bool = True,
                 jspsych: str | Path | None = None, bvh: bool = False
                 ) -> tuple[tuple[str, ...], tuple[str, ...], Camera, Path | None]:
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
                   html: PageWriter | None = None, progress: bool = True, gltf: bool = False, bvh: bool = False
                   ) -> Path:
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
            best available: of :data:`kinencode.stimuli.select.BEST_CANDIDATES` the one giving the most usable stimuli (see
            :func:`best_methods`).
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
        progress: Show a progress bar.
        gltf: Also write each stimulus as an animated glTF (``gltf/<stimulus>.glb``, :mod:`kinencode.stimuli.gltf`).
        bvh: Also write each stimulus's joint trajectory as BVH (``bvh/<stimulus>.bvh``); the avatar only.
    """
    from kinencode.robots.ik import solve_trajectory, write_joint_csv
    from kinencode.io.c3d import write_c3d
    from kinencode.io.tidy_csv import write_csv
    from kinencode.robots.registry import load_robot

    out = Path(out)
    methods, controls, camera, node_modules = check_export(
        out, trial_ids=trial_ids, n=n, methods=methods, robot=robot, video=video, view=view, fps=fps, size=size,
        controls=controls, experiment=experiment is not None, jspsych=jspsych, bvh=bvh)
    methods_rule = "given by the caller"
    if not methods:
        methods, methods_rule = best_methods(bundle, study, n, e_des, online)
    trials, rows, alts, selection = choose(bundle, study, tuple(trial_ids), n, methods, e_des, online, clarity)
    selection["methods"] = list(methods)
    selection["methods_rule"] = methods_rule
    selection["chosen"] = [
        {"trial": t.id, "participant": t.participant,
         "held_out": bool(rows[(t.id, methods[0])].held_out),
         "usable": all(usable(rows[(t.id, m)]) for m in methods),
         "methods": {m: {k: rows[(t.id, m)].as_dict()[k]
                         for k in ("success", "plausible", "score", "c", "distance", "final_distance", "failed")}
                     for m in methods}}
        for t in trials]
    ranges = human_ranges(study)
    same = study.fingerprint() == bundle.manifest["dataset"]["fingerprint"]
    held = set(bundle.validation_ids) if same else None
    rob = load_robot(robot)
    versions = ("original", *methods)
    n_practice = experiment.n_practice if experiment is not None and video != "none" else 0
    practice = [study.by_id(t) for t in practice_trials(rows, [t.id for t in trials], methods, n_practice)]
    selection["practice"] = {"rule": "trials not chosen for the test: usable by every method first, then the "
                                     "closest (mean dist), then id; the p-th shown in version p mod k",
                             "trials": [t.id for t in practice]}
    settings = dict(trial_ids=list(trial_ids), n=n, methods=list(methods), e_des=e_des, robot=robot, video=video,
                    view=view, fps=fps, seed=seed, size=list(size), scene=scene, online=dataclasses.asdict(online),
                    html=html is not None, clarity=dataclasses.asdict(clarity), controls=list(controls),
                    n_practice=n_practice, gltf=gltf, bvh=bvh)
    # (trial, version, phase): every test trial in every version, then each practice trial in one version.
    jobs = [(t, v, "test") for t in trials for v in versions]
    jobs += [(t, versions[p % len(versions)], "practice") for p, t in enumerate(practice)]

    stimuli: dict[str, dict[str, Any]] = {}
    movements: dict[str, tuple] = {}
    with atomic_dir(out) as tmp:
        for sub in ("csv", "c3d", "joints") + (("video",) if video != "none" else ()) + (("html",) if html else ()):
            (tmp / sub).mkdir()
        bar = tqdm(total=len(jobs), desc="export", unit="stimulus", disable=not progress)
        # File names come from trial ids, i.e. from data: cleaned, and never outside the folder.
        names = safe_names([t.id for t in trials + practice])
        for trial, version, phase in jobs:
            if version == "original":
                eps0 = float(bundle.encoder.predict(trial.velocity))
                row = original_row(trial, eps0, e_des, ranges, held is None or trial.id in held)
                stim, extras = original_trial(trial, bundle.encoder)
            else:
                row = rows[(trial.id, version)]
                stim, extras = altered_trial(alts[(trial.id, version)], bundle.encoder)
            sid = f"{names[trial.id]}_{version}"
            files = {"csv": f"csv/{sid}.csv", "c3d": f"c3d/{sid}.c3d", "joints": f"joints/{sid}_{robot}.csv"}
            write_csv([stim], tmp / files["csv"], extras={stim.id: extras})
            write_c3d(stim, tmp / files["c3d"], extras={stim.id: extras})
            ik = solve_trajectory(rob, stim.position)
            write_joint_csv(ik, stim.dt, tmp / files["joints"])
            files.update(write_motion(tmp, sid, stim, ik, rob, human=trial.position, altered=version != "original",
                                      video=video, gltf=gltf, bvh=bvh))
            if version == "original":
                human_ik = ik
            if html is not None and phase == "test":
                files["html"] = f"html/{sid}.html"
                page = html(alts[(trial.id, methods[0] if version == "original" else version)],
                            human_ik if version == "original" else ik, human_ik, robot, version == "original")
                (tmp / files["html"]).write_text(page, encoding="utf-8")
            info = None
            if video != "none":
                files["video"] = f"video/{sid}.mp4"
                info = render_video(tmp / files["video"], positions=stim.position, dt=stim.dt, fps=fps, view=camera,
                                    kind=video, robot=rob, q=ik.q, scene=scene)
            if phase == "test":
                movements[sid] = (stim, ik)
            stimuli[sid] = {
                "stimulus": sid, "trial": trial.id, "participant": trial.participant, "method": version,
                "condition": "control" if version == "original" else "altered", "display": "normal", "phase": phase,
                "source_label": "" if trial.label is None else trial.label,
                "figures": row.as_dict(), "checks": [dataclasses.asdict(c) for c in row.checks],
                "n_samples": stim.n_samples, "dt": stim.dt,
                "n_frames": info.n_frames if info else frame_count(stim.n_samples, stim.dt, fps),
                "ik": {"reachable_fraction": ik.reachable_fraction, "max_residual_m": float(ik.residual.max()),
                       "max_joint_step_rad": ik.max_joint_step, "tol_m": ik.tol},
                "files": files,
            }
            bar.update(1)
        bar.close()

        if html is not None:
            (tmp / "index.html").write_text(_index_html(study.name, [s for s in stimuli.values()
                                                                    if s["phase"] == "test"]), encoding="utf-8")
        median_duration = float(np.median([m.n_samples * m.dt for m, _ in movements.values()]))
        for j, display in enumerate(controls):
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
                info = render_video(tmp / files["video"], positions=pos, dt=dt, fps=fps, view=camera, kind=video,
                                    robot=rob, q=q, scene=scene, inverted=display == "inverted",
                                    scramble=seed * 1_000_003 + k if display == "scrambled" else None)
                stimuli[cid] = {**src, "stimulus": cid, "display": display, "source_stimulus": sid,
                                "n_frames": info.n_frames, "duration_s": info.n_frames / fps, "files": files}

        displays = ("normal", *controls)
        design = OrderDesign(n_trials=len(trials), n_versions=len(versions), n_displays=len(displays), seed=seed)
        listed = [(stimuli[f"{names[t.id]}_{v}"], None) for t, v, phase in jobs if phase == "practice"]
        listed += [(stimuli[f"{names[t.id]}_{v}" + ("" if d == "normal" else f"_{d}")], (i, j, di))
                   for di, d in enumerate(displays) for i, t in enumerate(trials) for j, v in enumerate(versions)]
        items = []
        with (tmp / "conditions.csv").open("w", newline="") as fh:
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
                            **{c: _cell(fig[c]) for c in ("eps_before", "eps_after", "score", "success", "c", "distance",
                                                          "final_distance", "duration", "peak_speed", "peak_time",
                                                          "normalised_jerk", "plausible", "failed", "reference",
                                                          "matched")},
                            "n_frames": s["n_frames"], "fps": f"{fps:g}", "video": s["files"].get("video", ""),
                            "csv": s["files"]["csv"], "c3d": s["files"]["c3d"], "joints": s["files"]["joints"],
                            "order_rule": ORDER_RULE if where else "practice: the rows of phase practice, in this "
                                                                   "order, before the test, for every observer"})

        manifest = {
            "kind": STIMULUS_KIND, "format_version": 1, "kinencode_version": kinencode.__version__,
            "created_at": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
            "settings": settings, "seed": seed,
            "bundle": {"fingerprint": bundle.fingerprint, "contrast": bundle.contrast,
                       "dataset_fingerprint": bundle.manifest["dataset"]["fingerprint"]},
            "study": {"name": study.name, "fingerprint": study.fingerprint(), "n_trials": len(study),
                      "is_training_study": same},
            "human_ranges": ranges.to_dict(),
            "selection": selection,
            "counterbalancing": {"design": "latin-square per observer", **dataclasses.asdict(design),
                                 "versions": list(versions), "displays": list(displays), "rule": ORDER_RULE,
                                 "blocks": len(versions) * len(displays),
                                 "practice": [s["stimulus"] for s, where in listed if where is None]},
            "controls": {c: CONTROLS[c] for c in controls},
            "video": None if video == "none" else {
                "kind": video, "view": view, "camera": dataclasses.asdict(camera), "fps": fps, "codec": "h264",
                "pix_fmt": "yuv420p", "audio": False, "frames": "round(n_samples * dt * fps); frame k shows t = k / fps"},
            "experiment": (write_experiment(tmp, items, design, experiment, node_modules) if node_modules is not None
                           else None),
            "trials": [t.id for t in trials],
            "stimuli": list(stimuli.values()),
            "files": {p.relative_to(tmp).as_posix(): sha256(p) for p in sorted(tmp.rglob("*")) if p.is_file()},
        }
        (tmp / "manifest.json").write_text(json.dumps(manifest, indent=2, sort_keys=True, default=_json) + "\n")
    return out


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
