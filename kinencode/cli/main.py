"""`kinencode …`: the command line (tyro subcommands, one function each); it calls the library, never the reverse.

Every command reads SI data through :mod:`kinencode.io`, defaults to the embedded study and bundle, and on bad
input exits with status 2 and one line naming the file, trial and problem, having written nothing.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import io as io_
import json
import sys
import time
import warnings
from pathlib import Path
from typing import Annotated, Any, Literal

import tyro

from kinencode import io
from kinencode.alter.registry import METHODS
from kinencode.defaults import load_bundle, load_study
from kinencode.errors import InputError, InputWarning
from kinencode.robots.registry import ROBOTS

__all__ = ["entrypoint"]

MethodName = Literal[tuple(METHODS)]  # type: ignore[valid-type]
"""The names of :data:`kinencode.alter.registry.METHODS`, read when this module is imported."""
AppMethodName = Literal[tuple(name for name, m in METHODS.items() if m.app_mode)]  # type: ignore[valid-type]
"""The methods the app shows (`publish` draws the app's page)."""
RobotName = Literal[tuple(ROBOTS)]  # type: ignore[valid-type]
"""The names of :data:`kinencode.robots.registry.ROBOTS` (the registry loads Pinocchio only to build a model)."""


def _check_c(c: float | None, method: str) -> None:
    """--c is a blend weight in [0, 1], for a method that takes a fixed c (the registry's ``takes_c``)."""
    if c is None:
        return
    if not 0.0 <= c <= 1.0:
        raise InputError(f"--c must be in [0, 1], got {c}")
    if not METHODS[method].takes_c:
        takes = ", ".join(name for name, m in METHODS.items() if m.takes_c)
        raise InputError(f"--c fixes the weight of {takes}; {method} chooses c itself")


def _online(t0: int, delta_t: int):
    """The online scheme's settings from --t0 and --delta-t, checked before anything is loaded."""
    from kinencode.alter.online import OnlineConfig

    if t0 < 1 or delta_t < 1:
        raise InputError(f"--t0 and --delta-t must be at least 1 sample, got --t0 {t0}, --delta-t {delta_t}")
    return OnlineConfig(t0=t0, delta_t=delta_t)


def _check_outputs(*paths: Path | None) -> None:
    """Before the work: every output named has an existing folder to go in (each is written atomically after)."""
    from kinencode.io.atomic import check_parent

    for path in paths:
        if path is not None:
            check_parent(path)


def _write_json(path: Path | None, payload) -> None:
    if path is None:
        return
    from kinencode.io.atomic import atomic_write

    with atomic_write(path) as f:
        json.dump(payload, f, indent=2, sort_keys=True)
        f.write("\n")


def synth(out: Path = Path("study.csv"), fit: Path | None = None, model: Path | None = None, seed: int | None = None,
          n_participants: int | None = None, n_trials: int | None = None, coupling: float | None = None,
          match_groups: bool = False, calibrated: bool = False, fear_carriers: int = 0) -> None:
    """Sample a study from a study model (default: the embedded model of the recordings), or fit one with --fit.

    Args:
        out: where to write: the study (.csv or .csv.gz), or with --fit the model (.npz).
        fit: fit a study model to this study (any readable format; phase/condition metadata) and write it to --out.
        model: sample from this study model (a .npz that --fit wrote); default: the embedded model.
        seed: the same seed gives the same study, byte for byte (default: the embedded study's seed, which with the
            embedded model and its 11 participants gives the embedded study).
        n_participants: participants to sample (default: the model's; the trials per group scale with them).
        n_trials: exactly this many trials instead (as many participants as it takes, the last one cut short).
        coupling: sample with this coupling ρ in [0, 1] instead of the model's: how much of a participant's own way
            of reaching carries over from the baseline to the conditioning blocks (docs/synth.md §6: 0.8 with
            --match-groups makes the people differ as the recordings' do).
        match_groups: moment-match each group's participant effects as a whole (docs/synth.md §6).
        calibrated: move the sampled participants so that their between-person sds give the published recordings'
            figures (docs/method.md §5, and §5b's baseline profile); the embedded model only, 3 or more participants.
            With --coupling 0.8 --match-groups every aggregate check is met in 8 of seeds 0–9 and 17 of fresh
            seeds 30–49, the paper's CS+/CS− separability in none of seeds 0–9 (docs/synth.md §4.9, §4.10 and §6).
        fear_carriers: with --calibrated, give CS+ each participant's CS− effect and put the rest of CS+'s duration
            spread on this many participants alone (1 up to one fewer than the participants), those whose drawn CS+
            effect lengthens their reach most against their CS− one, made slower along their own path (docs/synth.md
            §6, measured with 11 participants): with --coupling 0.8 --match-groups and 1, every aggregate check is
            met in 10 of seeds 0–9 and 19 of fresh seeds 30–49, the paper's CS+/CS− separability in 9 of seeds
            0–9, its CS−/baseline one in 3.
    """
    from kinencode.synth import model as study_model

    if fit is not None:
        if (model is not None or n_participants is not None or n_trials is not None or seed is not None
                or coupling is not None or match_groups or calibrated or fear_carriers):
            raise InputError("--fit writes a model: --model, --n-participants, --n-trials, --seed, --coupling, "
                             "--match-groups, --calibrated and --fear-carriers sample one, not with --fit")
        if out.suffix != ".npz":
            raise InputError(f"{out}: --fit writes a study model, give --out a .npz name")
        _check_outputs(out)
        fitted = study_model.fit(load_study(fit))
        study_model.save(fitted, out)
        groups = ", ".join(f"{name} {g.n_trials} trials / {g.n_participants} participants / {len(g.components)} "
                           f"components" for name, g in fitted.groups.items())
        print(f"wrote study model {out} ({groups}; coupling {fitted.coupling:.2f}; data {fitted.fingerprint[:12]})")
        return
    from kinencode.synth.embedded import EMBEDDED_SEED
    from kinencode_assets import DEFAULT_MODEL

    if calibrated and model is not None:
        raise InputError(f"--calibrated aims at the published recordings' figures: it samples the embedded model, not "
                         f"{model}")
    if calibrated and n_participants is not None and n_participants < 3:
        raise InputError(f"--calibrated needs 3 or more participants to give them a spread, got {n_participants}")
    if fear_carriers > 0 and not calibrated:
        raise InputError("--fear-carriers moves the CS+ spread beyond the calibrated CS− effects: add --calibrated")
    io.check_writable(out)
    source = study_model.load(model if model is not None else DEFAULT_MODEL)
    if coupling is not None:
        if not 0.0 <= coupling <= 1.0:
            raise InputError(f"--coupling must lie in [0, 1], got {coupling}")
        source = dataclasses.replace(source, coupling=float(coupling))
    seed = EMBEDDED_SEED if seed is None else seed
    if n_trials is not None:
        if n_trials < 1:
            raise InputError(f"--n-trials must be at least 1, got {n_trials}")
        total = sum(g.n_trials for g in source.groups.values())
        people = max(1, -(-n_trials * source.n_participants // total))
        study = study_model.sample(source, people, seed=seed, match_groups=match_groups, calibrated=calibrated,
                                   fear_carriers=fear_carriers)
        study = study.subset(list(range(min(n_trials, len(study)))), name=f"sampled study of {n_trials} trials")
    else:
        study = study_model.sample(source, n_participants, seed=seed, match_groups=match_groups,
                                   calibrated=calibrated, fear_carriers=fear_carriers)
    io.write(study, out)
    lab = study.labels
    print(f"wrote {len(study)} trials ({int((lab == 1).sum())} encode, {int((lab == 0).sum())} do not, "
          f"{int((lab == -1).sum())} unlabelled CS-) to {out}")


def convert(src: Path, dst: Path, /, marker: tuple[str, ...] = (), frame: Literal["lab", "file"] | None = None,
            up: Literal["x", "y", "z", "-x", "-y", "-z"] | None = None, allow_truncated: bool = False) -> None:
    """Convert a study between formats: any reader (CSV, Nexus CSV, C3D, .mat) to tidy CSV or C3D.

    Args:
        src: input file.
        dst: output file (.csv, .csv.gz or .c3d; an existing folder for several trials to C3D).
        marker: wrist marker name(s) for mocap input (default WRIST); several names give their centroid.
        frame: mocap input only: "lab" (the reader's default) turns each reach into the lab frame (z up, y along the
            reach, start 5 cm above the table); "file" keeps the file's coordinates.
        up: mocap input only: the file's vertical axis (the reader's default: z).
        allow_truncated: C3D input cut short (fewer frames than it says): write the frames it holds, with a warning,
            instead of refusing it.
    """
    io.check_writable(dst)
    trials = load_study(src, marker=marker, frame=frame, up=up, allow_truncated=allow_truncated)
    io.write(trials, dst)
    print(f"wrote {len(trials)} trial(s) from {src} to {dst}")


def train(
    data: Path | None = None,
    allow_truncated: bool = False,
    out: Path = Path("bundle"),
    seed: int = 0,
    contrast: Literal["labels", "cs+_vs_baseline", "cs+_vs_cs-", "cs-_vs_baseline"] = "labels",
    split: Literal["auto", "participant", "trial", "paper"] = "auto",
    corrector: bool = True,
    control: bool = True,
    corrector_episodes: int | None = None,
    ranking: bool = True,
    json: Path | None = None,
    encoder: Literal["population", "person"] = "population",
) -> None:
    """Train ε̂, the w̃ tables and the corrector on a labelled study and write them as one bundle folder.

    The correctors train side by side, one process per core (KINENCODE_WORKERS=N caps the processes; any number
    gives the same bundle). The last lines give each stage's wall seconds, which the manifest keeps (timings).

    Args:
        data: the study (any readable format); default: the embedded synthetic study.
        allow_truncated: a C3D study cut short (fewer frames than it says): read the frames it holds, with a warning.
        out: the bundle folder to write (replaced whole, atomically).
        seed: seeds the splits, the networks and the corrector.
        contrast: which classes to learn: the study's own labels, or a contrast chosen from phase/condition metadata.
        split: auto, participant or trial: three splits (train fits; select chooses the encoder's stopping and run,
            offline_retimed's candidate count and the correctors' snapshots; test only reports), by participant when
            the study has 6 or more (auto), else by trial; paper: the paper's protocol (5 random 70/30 splits by
            trial, the best on its own validation trials kept, which evaluate then reports on).
        corrector: train the DQN terminal-condition corrector (Sec. IV); --no-corrector skips it.
        control: also train a classifier on the control contrast (CS- vs baseline) to show what the first learned.
        corrector_episodes: cap on corrector training episodes (default: the paper's 1100, all run: the paper's early
            stop at σ is off, docs/corrector.md).
        ranking: also store the app's trial menu and Stimuli ranking of this study in the bundle (`kinencode rank`
            adds them later); --no-ranking skips it.
        json: also write the bundle's metrics here.
        encoder: population: the paper's ε̂ (an observer who sees one clip of a stranger); person: ε̂ reading each
            movement against the person's own neutral reaches (an observer who knows the actor; docs/person.md).
    """
    from kinencode.model.bundle import check_bundle_out, save_bundle

    check_bundle_out(out)
    _check_outputs(json)
    study = load_study(data, allow_truncated=allow_truncated)
    from kinencode.corrector import CorrectorConfig
    from kinencode.model.encoder import EncoderConfig
    from kinencode.model.train import train_bundle  # torch: after the checks

    corrector_config = None
    if corrector:
        corrector_config = CorrectorConfig(seed=seed)
        if corrector_episodes is not None:
            corrector_config = dataclasses.replace(corrector_config, episodes=corrector_episodes)
    bundle, _ = train_bundle(study, contrast=None if contrast == "labels" else contrast,
                             encoder_config=EncoderConfig(seed=seed), control=control,
                             corrector=corrector_config, split=split, rank=ranking, encoder_kind=encoder)
    start = time.perf_counter()
    save_bundle(bundle, out)
    _write_json(json, bundle.manifest["metrics"])
    _print_timings(bundle.timings, save=time.perf_counter() - start)
    cl = bundle.manifest["metrics"]["classifier"]
    sp = bundle.split
    print(f"wrote bundle {out} (fingerprint {bundle.fingerprint}): split {sp['protocol']} ({sp['n_train']} train, "
          f"{sp['n_select']} select, {sp['n_test']} test); classifier at 0.5 on the "
          f"{'validation' if sp['protocol'] == 'paper' else 'test'} trials "
          f"{cl['accuracy_encoding']:.3f} / {cl['accuracy_not_encoding']:.3f} (encoding / not)")


def _print_timings(timings: dict[str, float], *, save: float) -> None:
    """One line per stage of the training with its wall seconds, then the bundle's writing and the total."""
    stages = {k: v for k, v in timings.items() if k != "total"}
    for stage, seconds in [*stages.items(), ("save", save), ("total", timings["total"] + save)]:
        print(f"{stage + ':':<17}{seconds:8.1f} s")


def rank(data: Path | None = None, bundle: Path | None = None, allow_truncated: bool = False) -> None:
    """Add (or refresh) the trial menu and Stimuli ranking a bundle carries for a study, so `kinencode serve` on that
    study shows them at once: every method, both e_des, written atomically into the bundle folder (its models and
    fingerprint stay as they are), with the evaluation's readings of each method (what the app shows beside its
    verdict line).

    Args:
        data: the study to rank (any readable format); default: the embedded one.
        allow_truncated: a C3D study cut short (fewer frames than it says): read the frames it holds, with a warning.
        bundle: the bundle folder to add them to; default: the embedded one.
    """
    from kinencode.defaults import default_bundle_path
    from kinencode.stimuli.rank import store_ranking

    folder = Path(bundle) if bundle is not None else default_bundle_path()
    load_bundle(folder)  # a bad bundle fails before the study is read
    study = load_study(data, allow_truncated=allow_truncated)
    path = store_ranking(folder, study)
    print(f"wrote {path} (the trial menu, ranking and evaluation of {len(study)} trials of "
          f"{study.name or data or 'the embedded study'}; the ranking is in-sample: it judges plausibility against the "
          f"whole study's ranges, test participants included, to choose stimuli, not to report a method's figures)")


def evaluate(
    data: Path | None = None,
    allow_truncated: bool = False,
    bundle: Path | None = None,
    e_des: Literal[0, 1] = 1,
    t0: int = 10,
    delta_t: int = 10,
    json: Path | None = None,
    figures: Path | None = None,
    split: Literal["test", "select"] = "test",
    markdown: bool = False,
    cv: int | None = None,
    cv_dir: Path | None = None,
    corrector: bool = True,
    seed: int = 0,
    encoder: Literal["population", "person"] = "population",
) -> None:
    """The paper's validation: alter every test trial that does not encode, by each method, and score it.

    Args:
        data: the study (default: the embedded one); its held-out trials are used when it is the training study.
        allow_truncated: a C3D study cut short (fewer frames than it says): read the frames it holds, with a warning.
        bundle: the bundle folder (default: the embedded one; unused with --cv, which trains one per fold).
        e_des: 1 adds the information, 0 removes it.
        t0: T0 of the online scheme [samples].
        delta_t: ΔT of the online scheme [samples].
        json: write the machine-readable results here (docs/design.md schema).
        figures: write PNG figures here (training curves, the w̃ heat map, an example alteration).
        split: test (trials no choice has seen; the default) or select (the trials that chose).
        markdown: print the evaluation table as Markdown (the docs') instead of the readable table.
        cv: cross-validate over participants in this many folds (0: one participant per fold): a bundle trained per
            fold as `kinencode train --seed` trains it, every participant tested once, intervals over participants.
        cv_dir: cache each fold here (its bundle and scored trials), so an interrupted --cv run resumes.
        corrector: with --cv, train and evaluate the correctors too (--no-corrector: the other methods alone).
        seed: with --cv, seeds the folds and each fold's training.
        encoder: with --cv, the encoder each fold trains (person: read against each person's own neutral reaches,
            with the population ε̂ trained on the same folds beside it; docs/person.md).
    """
    online = _online(t0, delta_t)
    _check_outputs(json, figures)
    if cv is not None:
        return _evaluate_cv(data, allow_truncated, cv, cv_dir, corrector, seed, e_des, online, json, markdown,
                            figures, encoder)
    study = load_study(data, allow_truncated=allow_truncated)
    b = load_bundle(bundle)
    from kinencode.model.evaluate import evaluate as run  # torch: after the checks
    from kinencode.model.evaluate import format_markdown, format_report

    report = run(b, study, e_des=e_des, online=online, split=split)
    print(format_markdown(report) if markdown else format_report(report))
    _write_json(json, report)
    if figures is not None:
        from kinencode.model.figures import write_figures

        for path in write_figures(b, study, figures, e_des=e_des, online=online):
            print(f"wrote {path}")


def _evaluate_cv(data: Path | None, allow_truncated: bool, k: int, cv_dir: Path | None, corrector: bool, seed: int,
                 e_des: int, online: Any, json: Path | None, markdown: bool, figures: Path | None,
                 encoder: str = "population") -> None:
    """`evaluate --cv`: the cross-validated report, printed and written."""
    if figures is not None:
        raise InputError("--figures draws one bundle's figures; with --cv there is one bundle per fold (see --cv-dir)")
    if cv_dir is not None:
        from kinencode.io.atomic import check_parent

        check_parent(cv_dir)
    study = load_study(data, allow_truncated=allow_truncated)
    from kinencode.model.crossval import CVConfig, cross_validate, format_cv_markdown  # torch: after the checks

    config = CVConfig(k=k, seed=seed, corrector=corrector, online=online, encoder_kind=encoder)
    report = cross_validate(study, config, e_des=e_des, folder=cv_dir)
    print(format_cv_markdown(report))
    _write_json(json, report)


def alter(
    data: Path | None = None,
    allow_truncated: bool = False,
    bundle: Path | None = None,
    out: Path = Path("altered.csv"),
    trial: tuple[str, ...] = (),
    method: MethodName = "online",
    e_des: Literal[0, 1] = 1,
    c: float | None = None,
    t0: int = 10,
    delta_t: int = 10,
) -> None:
    """Alter trials so they encode (e_des=1) or stop encoding (e_des=0) the information; write them with c(t).

    Args:
        data: the study holding the trials (default: the embedded one).
        allow_truncated: a C3D study cut short (fewer frames than it says): read the frames it holds, with a warning.
        bundle: the bundle folder (default: the embedded one).
        out: output file: tidy CSV (.csv/.csv.gz) with per-sample c and eps columns, or C3D (a folder for several).
        trial: trial ids to alter; default: every trial labelled as not encoding e_des.
        method: the alteration method (kinencode.alter.registry.METHODS; `kinencode evaluate` compares them).
        e_des: 1 adds the information, 0 removes it.
        c: a fixed blend weight in [0, 1] instead of the method's own, for the methods that take one.
        t0: T0 of the online scheme [samples].
        delta_t: ΔT of the online scheme [samples].
    """
    from kinencode.alter.registry import alter as run

    _check_c(c, method)
    online = _online(t0, delta_t)
    io.check_writable(out)
    study = load_study(data, allow_truncated=allow_truncated)
    chosen = [study.by_id(t) for t in trial] if trial else [t for t in study if t.label == 1 - e_des]
    if not chosen:
        raise InputError(f"{study.name}: no trial labelled as not encoding e_des={e_des}; name trials with --trial")
    io.check_writable(out, len(chosen))
    b = load_bundle(bundle)  # the trials first: the bundle's models take seconds to load
    from kinencode.alter.alteration import DELTA_POS, altered_trial_set

    readings = {p: b.for_study_person(study, p) for p in sorted({t.participant for t in chosen})}
    alterations = [run(readings[t.participant], t, method, e_des=e_des, online=online, c=c) for t in chosen]
    trials, extras = altered_trial_set(alterations, b.encoder)
    io.write(trials, out, extras=extras)

    ok = sum(a.success for a in alterations)
    ends = sum(a.ends_on_object for a in alterations)
    worst = max(a.final_distance for a in alterations)
    print(f"wrote {len(alterations)} altered trial(s) to {out}; ε̂ says e_des={e_des} for {ok} of them; "
          f"{ends} end within {1000 * DELTA_POS:.0f} mm of the person's endpoint (worst {1000 * worst:.0f} mm)")


def bench(only: tuple[str, ...] = (), repeats: int = 5, json: Path | None = None, soak_minutes: float = 60.0,
          quick: bool = False) -> None:
    """Measure the hot paths side by side (medians, ratios to their baselines) on the embedded bundle and study.

    Args:
        only: benchmark groups to run (table, online, encoder, ik, corrector, stimuli, live, app, load, browser, scale,
            collect, train; and soak, run only
            when named: the live chain over TCP and LSL at once for --soak-minutes); default: all but soak.
        repeats: repeats per timed figure (the median is reported).
        json: write the records here (docs/design.md schema).
        soak_minutes: how long --only soak runs [min].
        quick: every group on less data (under 2 minutes): a check that everything runs, not the figures.
    """
    from kinencode.bench import format_records, run_benchmarks

    if repeats < 1:
        raise InputError(f"--repeats must be at least 1, got {repeats}")
    if soak_minutes <= 0:
        raise InputError(f"--soak-minutes must be positive, got {soak_minutes}")
    records = run_benchmarks(only, repeats=repeats, soak_minutes=soak_minutes, quick=quick)
    print(format_records(records))
    _write_json(json, records)


def serve(
    data: Path | None = None,
    allow_truncated: bool = False,
    bundle: Path | None = None,
    robot: RobotName = "panda",
    host: str = "127.0.0.1",
    port: int = 8080,
    out: Path = Path("kinencode-exports"),
    live_port: int | None = None,
    light: bool = False,
    auto_light: bool = True,
) -> None:
    """Start the viser web app on the study and bundle (default: the embedded ones) and print its URL.

    Args:
        data: the study whose trials the app offers (any readable format).
        allow_truncated: a C3D study cut short (fewer frames than it says): read the frames it holds, with a warning.
        bundle: the bundle folder.
        robot: the arm or avatar shown first.
        host: interface to listen on; 127.0.0.1 unless you mean to serve other machines.
        port: port to listen on (the next free one if taken; the URL printed is the real one).
        out: the only folder the app writes exports into.
        live_port: also listen on 127.0.0.1:PORT for a live TCP wrist stream (`X=<mm> Y=<mm> Z=<mm>; <dt s>` per
            line, e.g. from `kinencode live replay --transport tcp --port PORT`); each tab can show it (Source: live).
        light: a light scene for browsers that render without GPU acceleration (a VM, a remote desktop): decimated
            meshes, no shadows, no environment map.
        auto_light: without --light, switch a tab to the light scene when its browser reports a software WebGL
            renderer (SwiftShader, llvmpipe), with a notice in its Avatar folder.
    """
    from kinencode_app.server import serve as run

    run(data=data, bundle=bundle, robot=robot, host=host, port=port, out_dir=out, live_port=live_port, light=light,
        auto_light=auto_light, allow_truncated=allow_truncated)


def export(  # the flags in --help's order, a line per group (one a line would take this function over 80 lines)
    data: Path | None = None, allow_truncated: bool = False, bundle: Path | None = None, out: Path = Path("stimuli"),
    trials: tuple[str, ...] = (), n: int = 5, methods: tuple[MethodName, ...] = (), e_des: Literal[0, 1] = 1,
    robot: RobotName = "avatar", video: Literal["point-light", "point-light-arm", "robot", "none"] = "point-light",
    view: Literal["side", "front", "top", "observer"] = "observer", fps: int = 50, seed: int = 0,
    html: bool = False, gltf: bool = False, bvh: bool = False,
    control_max: float = 0.1, altered_min: float = 0.9, controls: bool = False,
    experiment: bool = True, jspsych: Path | None = None, encodes_key: str = "f", other_key: str = "j",
    encodes_label: str = "afraid", other_label: str = "not afraid", practice: int = 2,
    levels: int | None = None, beyond: bool = False,
) -> None:
    """Export a stimulus set for a perception study: CSV, C3D, joint trajectories, MP4, a browser experiment
    (experiment/index.html, jsPsych), manifest and conditions.

    Args:
        data: the study (default: the embedded one).
        allow_truncated: a C3D study cut short (fewer frames than it says): read the frames it holds, with a warning.
        bundle: the bundle folder (default: the embedded one).
        out: the stimulus folder to write (written whole into a temporary folder, then renamed).
        trials: trial ids to export; default: the n closest stimuli that encode, are plausible and end within 20 mm,
            held out first, spread over participants.
        n: how many trials when none are named.
        methods: alteration methods to export per trial; default: of offline_retimed, online_smooth_corrector,
            offline_exact and online_corrector, the one giving the most usable stimuli.
        e_des: 1 adds the information, 0 removes it.
        robot: the arm or avatar whose joint trajectory is exported (and rendered with --video robot).
        video: MP4 of a point-light wrist, of the avatar's arm as point-lights (shoulder, elbow, wrist, hand; also
            written as arm/*.csv and arm/*.c3d; --robot avatar), of the robot/avatar as a stick figure, or none.
        view: the observer's viewpoint of the video.
        fps: video frame rate (the movement is resampled to it).
        seed: seeds the counterbalanced order of the conditions file.
        html: also one self-contained HTML page per stimulus (html/, as `kinencode publish` writes) and an
            index.html linking them.
        gltf: also each stimulus as an animated binary glTF 2.0 (gltf/*.glb): the robot's or avatar's meshes, one
            animated node per link, the human and altered wrist paths (docs/formats_motion.md).
        bvh: also the avatar's joint trajectory of each stimulus as BVH (bvh/*.bvh); needs --robot avatar.
        control_max: a control (original) is shown only when its ε̂ is below this (clear non-encoder; the paper's
            0.1); raise it to relax. Applies to the automatic choice; for e_des=0, mirrored.
        altered_min: an altered stimulus is shown only when its ε̂ is above this (clear encoder; 0.9), plausible and
            within 20 mm at the end; lower it to relax.
        controls: also export the display controls of every stimulus: inverted, time-reversed, duration-matched,
            and with --video robot or point-light-arm, scrambled.
        experiment: write experiment/index.html, the jsPsych experiment (needs a video); --no-experiment skips it.
        jspsych: the node_modules folder holding jsPsych (default: $KINENCODE_JSPSYCH, else the repository's,
            filled by `npm ci`).
        encodes_key: the key of the answer "encodes" (response 1).
        other_key: the key of the other answer.
        encodes_label: what observers read for encodes_key.
        other_label: what observers read for other_key.
        practice: practice stimuli before the test: other trials than the test's, one version each, never scored.
        levels: a continuum: K stimuli per trial and method from the original (level 0) to the method's movement.
        beyond: with --levels, weights up to 1.5, past the altered movement (methods with a blend weight only).
    """
    from kinencode.stimuli import CONTROLS, check_export, export_stimuli
    from kinencode.stimuli.experiment import ExperimentConfig
    from kinencode.stimuli.select import Clarity

    page = _page_writer() if html else None
    kinds = [c for c in CONTROLS if c != "scrambled" or video in ("robot", "point-light-arm")] if controls else []
    # What needs no study or bundle to be wrong is refused before either is loaded.
    check_export(out, trial_ids=trials, n=n, methods=methods, robot=robot, video=video, view=view, fps=fps,
                 controls=kinds, experiment=experiment, jspsych=jspsych, levels=levels, beyond=beyond, bvh=bvh)
    config = ExperimentConfig(encodes_key=encodes_key, other_key=other_key, encodes_label=encodes_label,
                              other_label=other_label, n_practice=practice) if experiment else None
    study = load_study(data, allow_truncated=allow_truncated)
    path = export_stimuli(load_bundle(bundle), study, out, trial_ids=trials, n=n,
                          methods=methods, e_des=e_des, robot=robot, video=video, view=view, fps=fps, seed=seed,
                          clarity=Clarity(control_max=control_max, altered_min=altered_min), controls=kinds,
                          experiment=config, jspsych=jspsych, html=page, levels=levels, beyond=beyond,
                          gltf=gltf, bvh=bvh)
    _print_export(path)


def _page_writer():
    """The app's stimulus page (``--html``): the library never imports the app."""
    from kinencode_app.publish import stimulus_html

    return stimulus_html


def _print_export(path: Path) -> None:
    """One line on what an export wrote: the stimuli, the controls' and altered ones' ε̂, the qualifying trials."""
    manifest = json.loads((path / "manifest.json").read_text())
    eps = {c: [s["figures"]["eps_after"] for s in manifest["stimuli"]
               if s["condition"] == c and s["display"] == "normal"]
           for c in ("control", "altered")}
    levels = f", {len(manifest['continuum']['levels'])} levels per trial" if manifest.get("continuum") else ""
    print(f"wrote stimulus set {path}{levels}: {len(manifest['stimuli'])} stimuli; ε̂ of the controls "
          f"{min(eps['control']):.3f}-{max(eps['control']):.3f}, of the altered {min(eps['altered']):.3f}-"
          f"{max(eps['altered']):.3f} ({manifest['selection']['qualifying_candidates']} of "
          f"{manifest['selection']['candidates']} candidate trials qualify)"
          + ("; open experiment/index.html in a browser" if manifest["experiment"] else ""))


@dataclasses.dataclass(frozen=True)
class SimulateArgs:
    """`readout --simulate`: write simulated observers' answers to every test stimulus of the set."""

    simulate: bool = False
    """write simulated answers to --out (tidy CSV): two-class observers from --d-prime … (probit units), or, for a
    continuum, psychometric observers from --pse, --slope …"""
    out: Path = Path("responses_simulated.csv")
    """where --simulate writes."""
    observers: int = 24
    """how many observers (S01, S02, …)."""
    d_prime: float = 1.5
    """two classes: their mean d′ at a typical stimulus."""
    d_prime_sd: float = 0.3
    """two classes: the sd of their d′."""
    criterion: float = 0.0
    """two classes: their mean criterion c."""
    criterion_sd: float = 0.5
    """two classes: the sd of their criteria."""
    stimulus_sd: float = 0.3
    """two classes: the sd of the stimuli's strengths."""


@dataclasses.dataclass(frozen=True)
class ContinuumArgs:
    """A continuum's psychometric observers (`export --levels K`): P = lapse/2 + (1 − lapse) F(slope (w − pse))."""

    levels: int | None = None
    """the continuum's number of levels K (--simulate checks the set has them; --plan without a set's answers
    plans for K evenly spaced levels from 0 to 1)."""
    pse: float = 0.5
    """the population's PSE, in weight units (0 = the person's movement, 1 = the method's)."""
    pse_sd: float = 0.1
    """the sd of the observers' PSEs."""
    slope: float = 8.0
    """the population's slope [1 / weight]."""
    slope_sd: float = 0.2
    """the sd of the observers' log slopes."""
    lapse: float = 0.02
    """every observer's lapse rate."""
    link: Literal["logit", "probit"] = "logit"
    """F: the logistic or the normal cdf (the fit uses the same)."""
    stimulus_pse_sd: float = 0.0
    """--simulate: the sd of the trials' shifts of the PSE (weight units; each trial's levels shifted alike, for every
    observer); 0: every trial alike."""


@dataclasses.dataclass(frozen=True)
class PlanArgs:
    """`readout --plan`: how many observers a study needs."""

    plan: bool = False
    """two classes: from the pilot's answers (--responses / --db), how many observers give a mean-d′ 95 % CI at most
    --target-ci wide; a continuum: how many observers and answers per level give a population-PSE 95 % CI at most
    --target-ci wide (simulated from --pse, --slope …, or from the pilot's fit when answers are given)."""
    target_ci: float = 0.5
    """the target width of the CI."""
    draws: int = 50
    """a continuum: simulated studies per number of observers and of answers per level."""


def readout(
    stimuli: Path,
    responses: tuple[Path, ...] = (),
    db: Path | None = None,
    json: Path | None = None,
    figures: Path | None = None,
    encodes_key: str | None = None,
    n_boot: int = 2000,
    seed: int = 0,
    sim: Annotated[SimulateArgs, tyro.conf.OmitArgPrefixes] = SimulateArgs(),
    continuum: Annotated[ContinuumArgs, tyro.conf.OmitArgPrefixes] = ContinuumArgs(),
    sizing: Annotated[PlanArgs, tyro.conf.OmitArgPrefixes] = PlanArgs(),
) -> None:
    """What observers read: per stimulus, per method against the controls (d′, c per observer, their mean, a mixed
    model, the pooled figures), P("encodes") against ε̂, and for a continuum each observer's psychometric function
    (PSE, slope, lapse) and the population's. Or --simulate answers, or --plan a study's size.

    Args:
        stimuli: the stimulus set the observers saw (the folder of `kinencode export`).
        responses: response files: the set's experiment CSV, PsychoPy's CSV, or observer,stimulus,response,rt_ms.
        db: the answers database of `kinencode collect` (instead of, or beside, response files).
        json: write the report here (n_observers, n_responses, stimuli, methods, observers, eps_slope,
            psychometric); with --simulate the truth the answers were drawn from; with --plan the plan.
        figures: write the psychometric plot, d′ per method and per-observer d′ here (PNG); with --plan the CI width
            against the number of observers (plan.png).
        encodes_key: the key meaning "encodes" in a PsychoPy file (default: the set's experiment's).
        n_boot: bootstrap resamples over observers for the pooled figures' 95 % intervals.
        seed: seeds the bootstrap, the mixed models' fits, --simulate and --plan.
    """
    from kinencode.stimuli.readout import read_set

    if n_boot < 100:
        raise InputError(f"--n-boot must be at least 100, got {n_boot}")
    info, manifest = read_set(stimuli)
    weights = sorted({i.weight for i in info.values() if i.phase == "test" and i.weight == i.weight})
    _check_levels(continuum.levels, weights, stimuli)
    if sim.simulate:
        return _simulate_readout(info, bool(weights), sim, continuum, seed, json)
    answers = _answers(stimuli, info, manifest, responses, db, encodes_key, required=not (sizing.plan and weights))
    if sizing.plan:
        return _plan_readout(info, answers, weights, continuum, sizing, seed, json, figures)
    from kinencode.stimuli.readout import readout as run

    report = run(info, answers, n_boot=n_boot, seed=seed, link=continuum.link)
    _print_readout(report)
    _write_json(json, report)
    if figures is not None:
        from kinencode.model.figures import write_readout_figures

        for path in write_readout_figures(report, figures):
            print(f"wrote {path}")


def _check_levels(levels: int | None, weights: list[float], stimuli: Path) -> None:
    """--levels K: at least 2, and the set's number of levels when it is a continuum."""
    if levels is None:
        return
    if levels < 2:
        raise InputError(f"--levels must be at least 2, got {levels}")
    if weights and len(weights) != levels:
        raise InputError(f"{stimuli}: the continuum has {len(weights)} levels, not --levels {levels}")


def _answers(stimuli: Path, info, manifest, responses: tuple[Path, ...], db: Path | None, encodes_key: str | None,
             required: bool = True) -> list:
    """The answers of the response files and the database (none is an error when ``required``)."""
    from kinencode.stimuli.readout import read_responses

    if not responses and db is None:
        if not required:
            return []
        raise InputError("give response files (--responses FILE …) or the database of kinencode collect (--db FILE)")
    key = encodes_key or ((manifest.get("experiment") or {}).get("config") or {}).get("encodes_key")
    answers = read_responses(responses, info, encodes_key=key) if responses else []
    if db is not None:
        from kinencode.stimuli.store import AnswerStore, set_sha256

        store = AnswerStore(db, set_sha256(stimuli), create=False)
        try:
            answers += store.responses()
        finally:
            store.close()
        if not answers:
            raise InputError(f"{db}: no answers yet")
    return answers


def _psychometric_observers(continuum: ContinuumArgs, n: int):
    from kinencode.stimuli.simulate import PsychometricObservers

    return PsychometricObservers(n=n, pse=continuum.pse, pse_sd=continuum.pse_sd, slope=continuum.slope,
                                 slope_sd=continuum.slope_sd, lapse=continuum.lapse, link=continuum.link,
                                 stimulus_sd=continuum.stimulus_pse_sd)


def _simulate_readout(info, is_continuum: bool, sim: SimulateArgs, continuum: ContinuumArgs, seed: int,
                      json: Path | None) -> None:
    """--simulate: answers of observers with stated parameters, to --out; the truth to --json."""
    from kinencode.stimuli.simulate import SimulatedObservers, simulate, simulate_continuum, write_responses

    _check_outputs(sim.out, json)
    if is_continuum:
        answers, truth = simulate_continuum(info, _psychometric_observers(continuum, sim.observers), seed=seed)
        what = (f"PSE {continuum.pse:g} (sd {continuum.pse_sd:g}; trials' shifts sd {continuum.stimulus_pse_sd:g}), "
                f"slope {continuum.slope:g}, lapse {continuum.lapse:g}")
    else:
        params = SimulatedObservers(n=sim.observers, d_prime=sim.d_prime, d_prime_sd=sim.d_prime_sd,
                                    criterion=sim.criterion, criterion_sd=sim.criterion_sd,
                                    stimulus_sd=sim.stimulus_sd)
        answers, truth = simulate(info, params, seed=seed)
        what = (f"mean d′ over observers {truth['true_d_prime']:.3f} (d′ {sim.d_prime:g} at a typical stimulus, "
                f"stimulus sd {sim.stimulus_sd:g})")
    write_responses(answers, sim.out)
    print(f"wrote {len(answers)} simulated answers of {sim.observers} observers to {sim.out}; the truth: {what}")
    _write_json(json, truth)


def _plan_readout(info, answers: list, weights: list[float], continuum: ContinuumArgs, sizing: PlanArgs, seed: int,
                  json: Path | None, figures: Path | None) -> None:
    """--plan: a continuum's observers and answers per level, or the two-class set's observers."""
    target_ci = sizing.target_ci
    if weights or continuum.levels is not None:
        if continuum.stimulus_pse_sd:
            raise InputError("--plan simulates observers only: leave --stimulus-pse-sd at 0")
        from kinencode.stimuli.plan import plan_continuum

        observers = _psychometric_observers(continuum, 1)
        if answers:  # the pilot's fitted population stands in for the stated one
            observers = _pilot_observers(info, answers, observers)
        w = weights or [k / (continuum.levels - 1) for k in range(continuum.levels)]
        result = plan_continuum(observers, w, target_ci, seed=seed, draws=sizing.draws)
        for r, widths in result["ci_width_median"].items():
            got = ", ".join(f"{n}: {x:.3f}" for n, x in zip(result["n_observers"], widths))
            need = result["needed"][r]
            print(f"{r} answers per level: {need or 'more than ' + str(max(result['n_observers']))} observers for a "
                  f"PSE 95 % CI at most {target_ci:g} wide (median width by observers: {got})")
        _write_json(json, result)
        return
    from kinencode.stimuli.plan import plan as size
    from kinencode.stimuli.plan import write_plan_figure

    result = size(info, answers, target_ci, seed=seed)
    for m, r in result["methods"].items():
        widths = ", ".join(f"{n}: {w:.2f}" for n, w in zip(r["n_observers"], r["ci_width_median"]))
        print(f"{m}: {r['needed'] or 'more than ' + str(max(r['n_observers']))} observers for a mean-d′ 95 % CI "
              f"at most {target_ci:g} wide (median width by observers: {widths})")
    _write_json(json, result)
    if figures is not None:
        figures.mkdir(parents=True, exist_ok=True)
        print(f"wrote {write_plan_figure(result, figures / 'plan.png')}")


def _pilot_observers(info, answers: list, stated):
    """The population a pilot's answers give (its first method's model): PSE, its spread, slope, median lapse."""
    import numpy as np

    from kinencode.stimuli.readout import psychometric

    got = psychometric(info, answers, link=stated.link)
    m = next(iter(got["methods"].values()), None) if got else None
    if m is None or m["mixed_model"] is None:
        raise InputError("the pilot's answers give no population fit (too few observers); plan from stated values")
    mm = m["mixed_model"]
    lapse = float(np.median([o["lapse"] for o in m["per_observer"]]))
    return dataclasses.replace(stated, pse=mm["pse"], pse_sd=mm["pse_sd"], slope=mm["slope"],
                               slope_sd=mm["slope_sd_log"], lapse=lapse)


def _print_readout(report: dict) -> None:
    """The report's table: d′ per method, the slope on ε̂, and a continuum's PSE and slope."""
    print(f"{report['n_observers']} observer(s), {report['n_responses']} response(s)")
    print(f"{'method':<24} {'mean d′':>7}  {'95 % CI':<15} {'mixed d′':>8}  {'95 % CI':<15} {'pooled d′':>9} "
          f"{'pooled c':>8}")
    for m, r in report["methods"].items():
        mm = r["mixed_model"] or {"estimate": float("nan"), "ci": [float("nan")] * 2}
        print(f"{m:<24} {r['d_prime_mean']:7.2f}  [{r['d_prime_mean_ci'][0]:5.2f}, {r['d_prime_mean_ci'][1]:5.2f}]  "
              f"{mm['estimate']:8.2f}  [{mm['ci'][0]:5.2f}, {mm['ci'][1]:5.2f}]  {r['d_prime']:9.2f} "
              f"{r['criterion']:8.2f}")
    s = report["eps_slope"]
    print(f"slope of P(encodes) on ε̂ (logit): mean over observers {s['slope_mean']:.2f} "
          f"[{s['slope_mean_ci'][0]:.2f}, {s['slope_mean_ci'][1]:.2f}]; pooled σ({s['intercept']:.2f} + "
          f"{s['slope']:.2f} ε̂), 95 % CI [{s['ci'][0]:.2f}, {s['ci'][1]:.2f}]")
    for m, r in ((report.get("psychometric") or {}).get("methods") or {}).items():
        mm = r["mixed_model"]
        if mm is not None:
            print(f"{m} continuum: PSE {mm['pse']:.3f} [{mm['pse_ci'][0]:.3f}, {mm['pse_ci'][1]:.3f}] (weight), "
                  f"slope {mm['slope']:.2f} [{mm['slope_ci'][0]:.2f}, {mm['slope_ci'][1]:.2f}] over "
                  f"{mm['n_observers']} observers")
        _print_crossed(m, r.get("crossed_model"))


def _print_crossed(method: str, cm: dict | None) -> None:
    """A continuum's model over observers and trials: the PSE's interval counting both, the trials' spread and
    each trial's shift of the PSE."""
    if cm is None:
        return
    print(f"{method} over observers and trials: PSE {cm['pse']:.3f} [{cm['pse_ci'][0]:.3f}, {cm['pse_ci'][1]:.3f}] "
          f"(observers only [{cm['pse_ci_observers_only'][0]:.3f}, {cm['pse_ci_observers_only'][1]:.3f}]); sd of "
          f"the trials' shifts of the PSE {cm['stimulus_sd']:.3f} over {cm['n_stimuli']} trials, of the observers' "
          f"PSEs {cm['pse_sd']:.3f}")
    shifts = [f"{t['trial']} {t['shift']:+.3f}" + (f" [{t['shift_ci'][0]:+.3f}, {t['shift_ci'][1]:+.3f}]"
                                                   if t["shift_ci"] else " [no interval]") for t in cm["stimuli"]]
    print("  each trial's shift of the PSE (weight, 95 % CI): " + "; ".join(shifts))


def collect(stimuli: Path, db: Path = Path("responses.sqlite"), host: str = "127.0.0.1", port: int = 8090,
            token: str | None = None) -> None:
    """Serve a stimulus set's experiment to observers' browsers and store each answer as it is given (SQLite).

    Args:
        stimuli: the stimulus set (the folder of `kinencode export`, with its experiment).
        db: the answers database (created when missing; one set per database); `kinencode readout --db` reads it.
        host: interface to listen on; 127.0.0.1 unless observers use other machines.
        port: port to listen on.
        token: when given, every request must carry it (observers open experiment/?observer=ID&token=TOKEN).
    """
    import uvicorn

    from kinencode.stimuli.collect import build_app, listen

    app = build_app(stimuli, db, token=token)
    sock = listen(host, port)
    url = f"http://{host}:{sock.getsockname()[1]}/"
    query = f"&token={token}" if token else ""
    print(f"collecting answers to {stimuli} into {db}; progress: {url}{'?token=' + token if token else ''}; "
          f"observers open {url}experiment/?observer=ID{query}", flush=True)
    uvicorn.Server(uvicorn.Config(app, log_level="warning", access_log=False)).run(sockets=[sock])


def publish(
    out: Path = Path("demo.html"),
    data: Path | None = None,
    allow_truncated: bool = False,
    bundle: Path | None = None,
    trial: str | None = None,
    method: AppMethodName = "online_smooth",
    e_des: Literal[0, 1] | None = None,
    c: float | None = None,
    t0: int = 10,
    delta_t: int = 10,
    robot: RobotName = "panda",
    ghost: bool = False,
    compare: bool = False,
) -> None:
    """Publish one alteration as one self-contained HTML file that plays offline in any browser (no server).

    Args:
        out: the HTML file to write.
        data: the study holding the trial (default: the embedded one).
        allow_truncated: a C3D study cut short (fewer frames than it says): read the frames it holds, with a warning.
        bundle: the bundle folder (default: the embedded one).
        trial: the trial id; default: the app's first trial (a held-out trial that does not encode).
        method: as in `alter`, one the app shows (online_smooth is the app's default view).
        e_des: 1 adds the information, 0 removes it; default: the opposite of the trial's label, as in `serve`.
        c: a fixed blend weight in [0, 1] instead of the method's own, for the methods that take one.
        t0: T0 of the online scheme [samples].
        delta_t: ΔT of the online scheme [samples].
        robot: the arm or avatar that follows the altered wrist path.
        ghost: also show a translucent arm on the human path.
        compare: the original and the altered movement side by side, two arms playing in sync.
    """
    from kinencode_app.publish import publish as build
    from kinencode_app.publish import write_html
    from kinencode_app.session import Computations
    from kinencode_app.settings import Settings, check_settings

    comp = Computations(load_bundle(bundle), load_study(data, allow_truncated=allow_truncated))
    trial_id = comp.first_trial() if trial is None else comp.trial(trial).id
    _check_c(c, method)
    settings = Settings.for_method(trial_id, method, e_des=comp.default_e_des(comp.trial(trial_id)) if e_des is None
                                   else e_des, c=c, t0=t0, delta_t=delta_t, robot=robot, ghost=ghost)
    if settings.corrector and not comp.corrector_available(settings.scheme, settings.e_des):
        raise InputError(f"this bundle has no corrector for {method} with e_des={settings.e_des} "
                         f"(retrain with `kinencode train`); choose a method without one")
    check_settings(settings, comp.trial(trial_id))
    with contextlib.redirect_stdout(io_.StringIO()):  # the recording server's banner is not this command's output
        page = build(comp, settings, compare=compare)
    path = write_html(page, out)
    print(f"wrote {path} ({path.stat().st_size / 1e6:.1f} MB): trial {trial_id}, {settings.method}, "
          f"e_des={settings.e_des}{', compare' if compare else ''}; open it in a browser, no server needed")


def live() -> None:
    """Live streams: `kinencode live run …` alters a mocap stream (LSL or TCP), `kinencode live replay …` publishes
    trials."""
    _live_cli(["--help"])


def _live_cli(args: list[str], box: _HeldUntilRun | None = None) -> None:
    from kinencode.cli.live import live_replay, live_run

    if box is not None:
        live_run, live_replay = _released(live_run, box), _released(live_replay, box)
    tyro.extras.subcommand_cli_from_dict({"run": live_run, "replay": live_replay},
                                         prog="kinencode live", args=args,
                                         description="Alter a motion-capture stream in real time, or replay recorded "
                                                     "trials.")


COMMANDS = {"synth": synth, "convert": convert, "train": train, "rank": rank, "alter": alter, "evaluate": evaluate,
            "export": export,
            "readout": readout, "collect": collect, "bench": bench, "serve": serve, "publish": publish,
            "live": live}


class _HeldUntilRun(io_.StringIO):
    """stderr while tyro parses: held back (a parse error is condensed to one line); once the command runs, every
    write goes straight to the real stderr, so progress bars and warnings show as they happen."""

    def __init__(self, real) -> None:
        super().__init__()
        self.real = real
        self.running = False

    def release(self) -> None:
        self.running = True
        self.real.write(self.getvalue())
        self.real.flush()

    def write(self, text: str) -> int:
        return self.real.write(text) if self.running else super().write(text)

    def flush(self) -> None:
        if self.running:
            self.real.flush()

    def isatty(self) -> bool:
        return self.running and self.real.isatty()


def _released(command, box: _HeldUntilRun):
    """``command`` for tyro, releasing ``box`` (the held stderr) when it starts: parsing is over by then."""

    @functools.wraps(command)
    def run(*args, **kwargs):
        box.release()
        return command(*args, **kwargs)

    return run


def _parse_and_run(args: list[str]) -> None:
    """tyro's parsing and the command; a flag tyro refuses (an unknown choice, a missing value) is one line too.

    tyro draws its parse errors as a multi-line box on stderr and exits 2; the box is kept aside and condensed to
    the one line the contract promises. Help (stdout, exit 0) and the commands' own output pass through untouched;
    the commands' stderr (progress bars, warnings) as it is written.
    """
    box = _HeldUntilRun(sys.stderr)
    try:
        with contextlib.redirect_stderr(box):
            if args[:1] == ["live"]:  # two levels: `kinencode live run …`, `kinencode live replay …`
                _live_cli(args[1:], box)
            else:
                commands = {name: _released(fn, box) for name, fn in COMMANDS.items()}
                tyro.extras.subcommand_cli_from_dict(commands, prog="kinencode", args=args, description=DESCRIPTION)
    except SystemExit as e:
        if not box.running and e.code not in (0, None) and box.getvalue().strip():
            raise InputError(_condensed(box.getvalue())) from None
        if not box.running:
            box.release()
        raise
    if not box.running:
        box.release()


def _condensed(box: str) -> str:
    """tyro's error box as one line: its text without the frame, the help hint left out."""
    lines = [" ".join(line.strip(" │╭╮╰╯─┃━┏┓┗┛").split()) for line in box.splitlines()]
    lines = [line for line in lines if line and not line.lower().startswith(("for full helptext", "usage:"))]
    # The box's title usually repeats the first words of its text ("Invalid choice" / "invalid choice 'gif' …").
    kept = [a for a, b in zip(lines, lines[1:] + [""]) if not b.lower().startswith(a.lower())]
    return " ".join(kept)


DESCRIPTION = "Encode information in the kinematics of reach-to-grasp movements (`kinencode --version`: the version)."


@contextlib.contextmanager
def _input_warnings_on_one_line(cmd: str):
    """An :class:`InputWarning` (a loss the user asked to accept) printed as one line on stderr, as errors are."""
    with warnings.catch_warnings():
        shown = warnings.showwarning

        def show(message, category, filename, lineno, file=None, line=None):
            if issubclass(category, InputWarning):
                print(f"kinencode {cmd}: warning: {message}", file=sys.stderr, flush=True)
            else:
                shown(message, category, filename, lineno, file, line)

        warnings.showwarning = show
        yield


def entrypoint(argv: list[str] | None = None) -> None:
    """The console script: dispatch to a subcommand; bad input is one line and exit 2, a bug exit 1."""
    args = sys.argv[1:] if argv is None else argv
    if args in (["--version"], ["-V"]):  # before tyro: the subcommand parser has no top-level flags of its own
        import kinencode

        print(f"kinencode {kinencode.__version__}")
        return
    cmd = next((a for a in args if a in COMMANDS), "")
    try:
        with _input_warnings_on_one_line(cmd):
            _parse_and_run(args)
    except (InputError, FileNotFoundError, NotADirectoryError, IsADirectoryError, PermissionError) as e:
        print(f"kinencode {cmd}: error: {e}".replace("  ", " "), file=sys.stderr)
        raise SystemExit(2) from None
    except KeyboardInterrupt:
        raise SystemExit(130) from None
    except BrokenPipeError:  # the reader went away (`kinencode --help | head`): nothing left to say
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        raise SystemExit(0) from None
    except Exception:
        import traceback

        traceback.print_exc()
        print(f"kinencode {cmd}: internal error (a bug in kinencode, not in your input): the traceback is above",
              file=sys.stderr)
        raise SystemExit(1) from None


if __name__ == "__main__":
    entrypoint()
