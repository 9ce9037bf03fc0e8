"""Measure every figure docs/synth.md states about the study model and the embedded study, and print them as markdown.

Each section runs what the tests check (tests/test_synth_model.py, tests/test_synth.py, tests/synth_checks.py) and
prints the figure beside the test's bound; nothing here is chosen by its result.

    PYTHONPATH=. .venv/bin/python docs/synth_figures.py                      # every section (about 25 min)
    PYTHONPATH=. .venv/bin/python docs/synth_figures.py --only seeds frechet # some of them

Progress goes to stderr, the markdown to stdout. BLAS, OpenMP and torch run on one thread each (a shared machine);
the section "calibrated" (about 25 min) runs its 60 draws in two processes.
"""

from __future__ import annotations

import os

for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_name, "1")

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import statistics  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))  # the checks' helpers and bounds live with the tests

from synth_checks import frechet_distance, model_moments, moments, participant_split_accuracy  # noqa: E402
from test_synth import SEPARABILITY  # noqa: E402
from test_synth_model import FRECHET_BOUND, POWER_ACCURACY, ROUND_TRIP_ACCURACY  # noqa: E402

from kinencode.io.tidy_csv import read_csv, write_csv  # noqa: E402
from kinencode.synth import embedded  # noqa: E402
from kinencode.synth import model as study_model  # noqa: E402
from kinencode.synth import people as study_people  # noqa: E402
from kinencode.synth.generator import RECORDED_SMOOTHNESS, RECORDED_STATISTICS, make_study, study_statistics  # noqa: E402
from kinencode_assets import DEFAULT_MODEL, DEFAULT_STUDY  # noqa: E402

SECTIONS = ("round_trip", "frechet", "cli", "separability", "coupling", "seeds", "noise", "people", "calibrated",
            "fresh")
COUPLINGS = (0.5, 0.7, 0.8, 0.9, 0.95, 1.0)
CLI_TRIALS = 650
CLI_REPEATS = 3
PEOPLE_ROWS = ((0.5, False), (0.6, False), (0.7, False), (0.9, False), (0.6, True), (0.7, True), (0.8, True),
               (0.9, True))  # (ρ, match_groups)
PEOPLE_SEEDS = range(10)  # unselected draws
FLOOR_SEEDS = range(embedded.EMBEDDED_SEED + 1, embedded.EMBEDDED_SEED + 6)  # fresh, unselected samples


def _log(message: str) -> None:
    print(f"[{time.strftime('%H:%M:%S')}] {message}", file=sys.stderr, flush=True)


def _baseline(trials) -> list:
    return [t for t in trials if t.metadata["phase"] == "baseline"]


DISCRIMINATORS = (("logistic", False), ("logistic", True), ("mlp", False), ("mlp", True))


def round_trip(shared: study_model.StudyModel) -> list[str]:
    """tests/test_synth_model.py's round trip and power check on all four discriminators, with two controls."""
    _log("round trip: sampling 33 participants (seed 10), fitting, sampling the fit (seed 11)")
    large = study_model.sample(shared, 33, seed=10)
    refitted = study_model.fit(large)
    pairs = {"round trip, participants moment-matched (the default draw; biased low)":
             (large, study_model.sample(refitted, 33, seed=11)),
             "null: two samples of the embedded model (seeds 10, 11)": (large, study_model.sample(shared, 33, seed=11)),
             "power: the study against the old parametric generator (`make_study(0, n_participants=33)`)":
             (large, make_study(0, n_participants=33))}
    _log("round trip: the controls, participants drawn independently")
    free = study_model.sample(shared, 33, seed=10, matched=False)
    pairs["round trip, participants drawn independently (the test)"] = (
        free, study_model.sample(study_model.fit(free), 33, seed=11, matched=False))
    pairs["null, participants drawn independently"] = (free, study_model.sample(shared, 33, seed=11, matched=False))
    header = " | ".join(f"{m}, {'peak-scaled' if p else 'raw'}" for m, p in DISCRIMINATORS)
    out = [f"Baseline trials of 33-participant studies ({len(_baseline(large))} a side). Participant-split balanced "
           "accuracy, 5 folds by participant name (0.5 = indistinguishable). The test's bounds: round trip "
           f"≤ {ROUND_TRIP_ACCURACY:.2f} on all four, power ≥ {POWER_ACCURACY:.2f} on logistic, peak-scaled. The fit "
           f"of the round trip has coupling ρ = {refitted.coupling:.3f} (the embedded model's {shared.coupling:.2f}).",
           "", f"| pair | {header} |", "|---|" + "---|" * len(DISCRIMINATORS)]
    for name, (a, b) in pairs.items():
        cells = []
        for model, peak_scaled in DISCRIMINATORS:
            _log(f"round trip: {name.split(':')[0]}, {model}, peak scaled {peak_scaled}")
            accuracy = participant_split_accuracy(_baseline(a), _baseline(b), model=model, peak_scaled=peak_scaled)
            cells.append(f"{accuracy:.3f}")
        out.append(f"| {name} | {' | '.join(cells)} |")
    off = embedded.deviations(large)
    out += ["", f"The unselected 33-participant study (seed 10) against §5/§5b at the embedded study's tolerances "
                f"misses {len(off)} check(s): " + ("; ".join(off) if off else "none") + "."]
    return out


def frechet(shared: study_model.StudyModel, study) -> list[str]:
    """tests/test_synth_model.py's Fréchet distance, with a floor: unselected samples of the same size."""
    _log("Fréchet: the model's moments (20 000 draws)")
    mean, cov = model_moments(shared, "baseline")

    def distance(trials) -> float:
        return frechet_distance(*moments(study_model.features(_baseline(trials))), mean, cov)

    rows = [("the embedded study (seed 10, selected)", distance(study), len(_baseline(study)))]
    floor = []
    for seed in FLOOR_SEEDS:
        _log(f"Fréchet: a fresh sample, seed {seed}")
        fresh = study_model.sample(shared, seed=seed)
        floor.append(distance(fresh))
        rows.append((f"a fresh sample of the model, seed {seed} (unselected)", floor[-1], len(_baseline(fresh))))
    old = make_study(0)
    rows.append(("the old parametric generator, `make_study(0)`", distance(old), len(_baseline(old))))
    out = ["Baseline x (50-point profile per axis [m/s] and log duration [s]) of 11-participant studies against the "
           "embedded model's baseline mean and covariance (20 000 draws, seed 0); the test's bound "
           f"≤ {FRECHET_BOUND:.2f} for the embedded study.", "",
           "| study | baseline trials | Fréchet distance |", "|---|---|---|"]
    out += [f"| {name} | {n} | {d:.3f} |" for name, d, n in rows]
    out += ["", f"Floor: unselected samples of the same size give {min(floor):.3f}–{max(floor):.3f} "
                f"(median {statistics.median(floor):.3f}): what 11 people's sampling alone leaves."]
    return out


def cli() -> list[str]:
    """`kinencode synth --fit` then `kinencode synth --model` on a 650-trial study, each timed in its own process."""
    command = [sys.executable, "-m", "kinencode", "synth"]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")]))}
    times: dict[str, list[float]] = {"fit": [], "model": []}
    with tempfile.TemporaryDirectory() as tmp:
        # Plain .csv, as issue 22's commands (a .csv.gz adds gzip's time to both ends).
        study, fitted, back = Path(tmp, "study.csv"), Path(tmp, "model.npz"), Path(tmp, "back.csv")
        _log(f"cli: writing a {CLI_TRIALS}-trial study")
        subprocess.run(command + ["--n-trials", str(CLI_TRIALS), "--out", str(study)], env=env, check=True,
                       stdout=subprocess.DEVNULL)
        steps = {"fit": ["--fit", str(study), "--out", str(fitted)],
                 "model": ["--model", str(fitted), "--n-trials", str(CLI_TRIALS), "--out", str(back)]}
        for repeat in range(CLI_REPEATS):
            for step, args in steps.items():
                _log(f"cli: synth --{step} ({repeat + 1} of {CLI_REPEATS})")
                start = time.perf_counter()
                subprocess.run(command + args, env=env, check=True, stdout=subprocess.DEVNULL)
                times[step].append(time.perf_counter() - start)
        _log("cli: the interpreter and kinencode's import alone")
        start = time.perf_counter()
        subprocess.run([sys.executable, "-c", "import kinencode.cli.main"], env=env, check=True)
        startup = time.perf_counter() - start
        n_back = len(read_csv(back))
        _log("cli: the same steps in one process")
        start = time.perf_counter()
        trials = read_csv(study)
        parts = {"read the study": time.perf_counter() - start}
        start = time.perf_counter()
        refit = study_model.fit(trials)
        parts["fit"] = time.perf_counter() - start
        start = time.perf_counter()
        again = study_model.sample(refit, seed=embedded.EMBEDDED_SEED)
        parts[f"sample {len(again)} trials"] = time.perf_counter() - start
        start = time.perf_counter()
        write_csv(again, Path(tmp, "again.csv"))
        parts["write the study"] = time.perf_counter() - start
    load = os.getloadavg()[0]
    med = {step: statistics.median(t) for step, t in times.items()}
    out = [f"A {CLI_TRIALS}-trial study (`kinencode synth --n-trials {CLI_TRIALS}`), fitted and sampled back "
           f"({n_back} trials), each command in a fresh process (wall time, median of {CLI_REPEATS}, one BLAS "
           "thread; the issue's target is under 10 s for both):", "",
           "| step | median [s] | runs [s] |", "|---|---|---|"]
    for step, label in (("fit", "`kinencode synth --fit study.csv --out model.npz`"),
                        ("model", f"`kinencode synth --model model.npz --n-trials {CLI_TRIALS} --out back.csv`")):
        out.append(f"| {label} | {med[step]:.2f} | {', '.join(f'{t:.2f}' for t in times[step])} |")
    out.append(f"| **round trip** | **{med['fit'] + med['model']:.2f}** | |")
    out += ["", f"Of each command, {startup:.2f} s is the interpreter starting and importing kinencode's CLI. The "
                f"machine's load average was {load:.1f} on {os.cpu_count()} cores when the runs ended. In one "
                "process, once: " + ", ".join(f"{k} {v:.2f} s" for k, v in parts.items()) + "."]
    return out


def separability(study) -> list[str]:
    """tests/test_synth.py's separabilities: the paper's classifier protocol on the embedded study."""
    import torch

    from kinencode.model.encoder import EncoderConfig, train_encoder

    torch.set_num_threads(1)
    out = ["The paper's classifier protocol (`train_encoder`, default `EncoderConfig`: random 70/30 splits by "
           "trial, 5 repetitions, accuracy at 0.5) on the embedded study; the original's figures are docs/method.md "
           "§5's.", "", "| contrast | accuracy (mean ± sd over repetitions) | range (tests/test_synth.py) | in range |",
           "|---|---|---|---|"]
    for contrast, (low, high) in SEPARABILITY.items():
        _log(f"separability: {contrast}")
        _, report = train_encoder(study.with_contrast(contrast), EncoderConfig(), progress=False)
        acc = report.mean_accuracy
        out.append(f"| {contrast} | {acc:.3f} ± {report.sd_accuracy:.3f} | {low:.2f}–{high:.2f} | "
                   f"{'yes' if low <= acc <= high else '**no**'} |")
    return out


def coupling(shared: study_model.StudyModel) -> list[str]:
    """The separabilities as ρ (``coupling``) moves, on the embedded seed: what DEFAULT_COUPLING was chosen by."""
    import torch

    from kinencode.model.encoder import EncoderConfig, train_encoder

    torch.set_num_threads(1)
    out = [f"The embedded seed's study ({embedded.EMBEDDED_SEED}, 11 participants) sampled with each coupling ρ "
           f"(`dataclasses.replace(model, coupling=ρ)`; the shared file does not state one, `DEFAULT_COUPLING` = "
           f"{study_model.DEFAULT_COUPLING}), and the paper's classifier protocol on it, as above (mean over 5 "
           "repetitions):", "", "| ρ | " + " | ".join(
               f"{c} ({lo:.2f}–{hi:.2f})" for c, (lo, hi) in SEPARABILITY.items())
           + " |", "|---|" + "---|" * len(SEPARABILITY)]
    for rho in COUPLINGS:
        study = study_model.sample(dataclasses.replace(shared, coupling=rho), seed=embedded.EMBEDDED_SEED)
        cells = []
        for contrast, (low, high) in SEPARABILITY.items():
            _log(f"coupling {rho}: {contrast}")
            acc = train_encoder(study.with_contrast(contrast), EncoderConfig(), progress=False)[1].mean_accuracy
            cells.append(f"{acc:.3f}" if low <= acc <= high else f"**{acc:.3f}** (out)")
        out.append(f"| {rho:g} | {' | '.join(cells)} |")
    return out


def seeds(shared: study_model.StudyModel) -> list[str]:
    """What each seed before the embedded one missed (kinencode/synth/embedded.py's first_seed, run again)."""
    def sample(seed: int):
        _log(f"seeds: seed {seed}")
        return study_model.sample(shared, seed=seed)

    seed, missed = embedded.first_seed(sample, range(embedded.EMBEDDED_SEED + 1))
    counts = [len(off) for _, off in missed]
    out = [f"`embedded.first_seed` over seeds 0–{embedded.EMBEDDED_SEED} of the embedded model's 11-participant "
           f"studies: the first with no deviation is seed **{seed}** (`EMBEDDED_SEED` = {embedded.EMBEDDED_SEED}). "
           f"Seeds 0–{seed - 1} miss {min(counts)} to {max(counts)} checks each:", "",
           "| seed | checks missed | which |", "|---|---|---|"]
    out += [f"| {s} | {len(off)} | {'; '.join(off)} |" for s, off in missed]
    out.append(f"| {seed} | 0 | — |")
    return out


def noise(shared: study_model.StudyModel) -> list[str]:
    """The recording noise's scale (NOISE_GAIN) against §5b's smoothness, on the embedded seed's study."""
    recorded = dict(zip((1, 50, 99), RECORDED_SMOOTHNESS["normalised_jerk"]))
    out = [f"The embedded seed's study ({embedded.EMBEDDED_SEED}) sampled with the recording noise scaled by each "
           f"gain (`sample(..., noise_gain=g)`; the default `NOISE_GAIN` = {study_model.NOISE_GAIN}), its baseline "
           f"trials' `plausibility.figures` against §5b's recordings:", "",
           "| noise gain | normalised jerk p1 / p50 / p99 | acceleration jump median [m/s²] | velocity jump median "
           "[m/s] | peak speed sd [mm/s] |", "|---|---|---|---|---|",
           f"| §5b, recordings | {recorded[1]} / {recorded[50]} / {recorded[99]} | "
           f"{RECORDED_SMOOTHNESS['acceleration_jump'][1]} | {RECORDED_SMOOTHNESS['velocity_jump'][1]} | "
           f"{RECORDED_STATISTICS['baseline']['peak_speed'][1]} |"]
    for gain in (0.0, 0.5, 0.7, 0.85, 1.0, 1.5):
        _log(f"noise: gain {gain}")
        study = study_model.sample(shared, seed=embedded.EMBEDDED_SEED, noise_gain=gain)
        smooth = embedded.smoothness(study)
        jerk = np.percentile(smooth["normalised_jerk"], [1, 50, 99])
        sd = study_statistics(study)["baseline"]["peak_speed_sd"]
        out.append(f"| {gain:g} | {jerk[0]:.1f} / {jerk[1]:.1f} / {jerk[2]:.1f} | "
                   f"{np.median(smooth['acceleration_jump']):.3f} | {np.median(smooth['velocity_jump']):.3f} | "
                   f"{sd:.0f} |")
    return out


def people(shared: study_model.StudyModel, study) -> list[str]:
    """How the people differ (kinencode/synth/people.py) against ρ, on unselected draws, beside the recordings'."""
    rec = study_people.RECORDED
    head = ["| study | draws | transfer to a new person (raw) | centred per person | within a person | distance from "
            "own neutral | draws meeting method.md §5 / §5b |", "|---|---|---|---|---|---|---|",
            f"| the original recordings (issue 34) | 11 people | {rec['raw']:.2f} | {rec['centred']:.2f} | "
            f"{rec['within']:.2f} | — | — |"]
    embedded_figures = study_people.people_figures(study).mean()
    head.append(f"| the embedded study (seed {embedded.EMBEDDED_SEED}, ρ {shared.coupling:g}, selected) | 1 | "
                + " | ".join(f"{embedded_figures[name]:.3f}" for name in study_people.MEASURES) + " | 1 of 1 |")
    missed: dict[str, list[int]] = {}  # at the recordings' coupling: which seeds miss each check
    person_study = study_model.sample(dataclasses.replace(shared, coupling=study_people.RECORDINGS_COUPLING), seed=0,
                                      match_groups=True)
    figures_0 = study_people.people_figures(person_study).mean()
    head.append(f"| docs/person.md's people study (ρ {study_people.RECORDINGS_COUPLING:g}, groups matched, seed 0) "
                "| 1 | " + " | ".join(f"{figures_0[name]:.3f}" for name in study_people.MEASURES)
                + f" | {0 if embedded.deviations(person_study) else 1} of 1 |")
    for rho, match_groups in PEOPLE_ROWS:
        figures, passing = [], 0
        for seed in PEOPLE_SEEDS:
            _log(f"people: ρ {rho}, groups matched {match_groups}, seed {seed}")
            draw = study_model.sample(dataclasses.replace(shared, coupling=rho), seed=seed, match_groups=match_groups)
            figures.append(study_people.people_figures(draw).mean())
            off = embedded.deviations(draw)
            passing += not off
            if (rho, match_groups) == (study_people.RECORDINGS_COUPLING, True):
                for line in off:
                    missed.setdefault(_check_name(line), []).append(seed)
        cells = []
        for name in study_people.MEASURES:
            values = [f[name] for f in figures]
            cells.append(f"{np.mean(values):.3f} ({min(values):.2f}–{max(values):.2f})")
        what = f"ρ {rho:g}" + (", each group's people matched (`match_groups`)" if match_groups else "")
        if (rho, match_groups) == (study_people.RECORDINGS_COUPLING, True):
            what = f"**{what}**"
        head.append(f"| {what} | seeds {PEOPLE_SEEDS[0]}–{PEOPLE_SEEDS[-1]} | {' | '.join(cells)} | "
                    f"{passing} of {len(PEOPLE_SEEDS)} |")
    checks = ["", f"The checks of `embedded.deviations` that the draws at ρ {study_people.RECORDINGS_COUPLING:g} with "
              f"each group's people matched miss, over seeds {PEOPLE_SEEDS[0]}–{PEOPLE_SEEDS[-1]}:", "",
              "| check | seeds that miss it |", "|---|---|"]
    checks += [f"| {name} | {len(seeds_)}: {', '.join(map(str, seeds_))} |"
               for name, seeds_ in sorted(missed.items(), key=lambda kv: (-len(kv[1]), kv[0]))]
    return ["Baseline against CS+, logistic regression on each reach's 20-point velocity, speed, |acceleration| and "
            "|jerk| profiles, duration, peak speed and path length (`kinencode.synth.people`): the mean over people "
            "of the balanced accuracy, for the model's draws the mean over seeds (lowest–highest seed). Distance from "
            "own neutral: leave one person out on one feature, how far a reach lies from the person's other baseline "
            "reaches.", ""] + head + checks


CALIBRATED_ROWS = (("the model's draws (ρ 0.9)", None, False, False, False, 0),
                   ("ρ 0.8, each group's people matched", 0.8, True, False, False, 0),
                   ("ρ 0.8, each group's people matched, calibrated (`synth --coupling 0.8 --match-groups "
                    "--calibrated`)", 0.8, True, True, False, 0),
                   ("the same, CS− given each person's CS+ effect (`share_conditioning`)", 0.8, True, True, True, 0),
                   ("ρ 0.9, each group's people matched, calibrated, CS− given the CS+ effect", 0.9, True, True, True,
                    0),
                   ("ρ 0.8, each group's people matched, calibrated, CS+'s extra duration spread on one person, "
                    "slower along the same path (`--fear-carriers 1`)", 0.8, True, True, False, 1))
"""(what, ρ (None: the model's), match_groups, calibrated, share_conditioning, fear_carriers)"""
CALIBRATED_DETAIL = (2, 3, 5)  # the rows whose every seed is shown
CALIBRATED_SEEDS = range(10)  # unselected draws
DEVELOPED_SEEDS = range(10, 30)  # the one-fear-carrier draw's present form was developed on these
FRESH_SEEDS = range(30, 50)  # seeds no choice of the one-fear-carrier draw or the calibration looked at


def _draw_figures(job: tuple[float | None, bool, bool, bool, int, int]) -> dict:
    """One draw's aggregate checks, people figures and the paper's three separabilities (a worker's job)."""
    import torch

    from kinencode.model.encoder import EncoderConfig, train_encoder

    torch.set_num_threads(1)
    rho, match_groups, calibrated, share, carriers, seed = job
    shared = study_model.load(DEFAULT_MODEL)
    if rho is not None:
        shared = dataclasses.replace(shared, coupling=rho)
    draw = study_model.sample(shared, seed=seed, match_groups=match_groups, calibrated=calibrated,
                              share_conditioning=share, fear_carriers=carriers)
    return {"deviations": embedded.deviations(draw), "people": study_people.people_figures(draw).mean(),
            "separability": {c: train_encoder(draw.with_contrast(c), EncoderConfig(), progress=False,
                                              workers=0)[1].mean_accuracy for c in SEPARABILITY}}


def _run_draws(section: str, work, jobs: list[tuple]) -> list[dict]:
    """``work`` on every job in two processes, in order, logging each draw as it comes."""
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(max_workers=min(2, os.cpu_count() or 1)) as pool:
        results = []
        for k, result in enumerate(pool.map(work, jobs)):
            _log(f"{section}: draw {k + 1} of {len(jobs)} {jobs[k]}")
            results.append(result)
    return results


def calibrated() -> list[str]:
    """``sample(..., calibrated=True)`` on unselected seeds beside the draws it calibrates and the model's own: the
    aggregate checks, the transfer of the class difference to a new person, and the paper's separabilities."""
    jobs = [(*row[1:], seed) for row in CALIBRATED_ROWS for seed in CALIBRATED_SEEDS]
    results = _run_draws("calibrated", _draw_figures, jobs)
    span = f"seeds {CALIBRATED_SEEDS[0]}–{CALIBRATED_SEEDS[-1]}"
    out = [f"Each row: the 11-participant draws of {span} (unselected). " + SUMMARY_KEY, "", *SUMMARY_HEAD]
    for r, (what, *_rest) in enumerate(CALIBRATED_ROWS):
        out.append(_summary_row(f"{what}, {span}", results[r * len(CALIBRATED_SEEDS): (r + 1) * len(CALIBRATED_SEEDS)]))
    for r in CALIBRATED_DETAIL:
        row = results[r * len(CALIBRATED_SEEDS): (r + 1) * len(CALIBRATED_SEEDS)]
        out += ["", f"Each seed of the row \"{CALIBRATED_ROWS[r][0]}\":", "", *_per_seed_rows(CALIBRATED_SEEDS, row)]
    return out


SUMMARY_KEY = ("Aggregate checks: `embedded.deviations` (§2). Transfer and within: §4.8's raw and within, mean over "
               "the draws (lowest–highest). Separabilities: §4.4's protocol, mean (lowest–highest), and how many draws "
               "lie in `tests/test_synth.py`'s range; the last column counts the draws meeting every aggregate check "
               "and all three ranges.")
SUMMARY_HEAD = ("| draws | meet every aggregate check | transfer (raw; recordings 0.62) | within (0.98) | "
                + " | ".join(f"{c} ({lo:.2f}–{hi:.2f})" for c, (lo, hi) in SEPARABILITY.items())
                + " | meet the checks and all three ranges |",
                "|---|---|---|---|" + "---|" * len(SEPARABILITY) + "---|")


def _summary_row(what: str, row: list[dict]) -> str:
    """One row of the summary tables: :func:`_draw_figures`' results of a recipe's draws."""
    n = len(row)

    def spread(values: list[float]) -> str:
        return f"{np.mean(values):.3f} ({min(values):.2f}–{max(values):.2f})"

    checks = [not x["deviations"] for x in row]
    inside = [all(lo <= x["separability"][c] <= hi for c, (lo, hi) in SEPARABILITY.items()) for x in row]
    cells = [f"{sum(checks)} of {n}", spread([x["people"]["raw"] for x in row]),
             spread([x["people"]["within"] for x in row])]
    for c, (lo, hi) in SEPARABILITY.items():
        values = [x["separability"][c] for x in row]
        cells.append(f"{spread(values)}, {sum(lo <= v <= hi for v in values)} of {n} in range")
    cells.append(f"{sum(a and b for a, b in zip(checks, inside))} of {n}")
    return f"| {what} | " + " | ".join(cells) + " |"


def _per_seed_rows(seeds, row: list[dict]) -> list[str]:
    out = ["| seed | aggregate checks missed | transfer | within | " + " | ".join(SEPARABILITY) + " |",
           "|---|---|---|---|" + "---|" * len(SEPARABILITY)]
    for seed, x in zip(seeds, row):
        out.append(f"| {seed} | {'; '.join(x['deviations']) or '—'} | {x['people']['raw']:.3f} | "
                   f"{x['people']['within']:.3f} | "
                   + " | ".join(f"{x['separability'][c]:.3f}" for c in SEPARABILITY) + " |")
    return out


def fresh() -> list[str]:
    """The one-fear-carrier draw (``CALIBRATED_ROWS``' last row) on the seeds its present form was developed on, and
    on seeds no choice looked at beside ``calibrated`` alone (the row it changes)."""
    rows = ((CALIBRATED_ROWS[-1], DEVELOPED_SEEDS, "developed on"), (CALIBRATED_ROWS[2], FRESH_SEEDS, "fresh"),
            (CALIBRATED_ROWS[-1], FRESH_SEEDS, "fresh"))
    jobs = [(*recipe[1:], seed) for recipe, seeds_, _ in rows for seed in seeds_]
    results = _run_draws("fresh", _draw_figures_or_error, jobs)
    out = [f"§4.9's `calibrated` row and its one-fear-carrier row on 11-participant draws of other seeds. The "
           f"calibration's end-velocity hold and the carrier's present form (slower along the same path) were "
           f"developed on seeds {DEVELOPED_SEEDS[0]}–{DEVELOPED_SEEDS[-1]} (and checked on "
           f"{CALIBRATED_SEEDS[0]}–{CALIBRATED_SEEDS[-1]}); seeds {FRESH_SEEDS[0]}–{FRESH_SEEDS[-1]} were not looked "
           "at before this section ran. A seed that draws no study (`sample` raises) is left out of its row, which "
           "says how many do draw. " + SUMMARY_KEY, "", *SUMMARY_HEAD]
    per_row, start = [], 0
    for recipe, seeds_, kind in rows:
        row, start = results[start: start + len(seeds_)], start + len(seeds_)
        drawn = [(seed, x) for seed, x in zip(seeds_, row) if "error" not in x]
        failed = [(seed, x["error"]) for seed, x in zip(seeds_, row) if "error" in x]
        what = f"{recipe[0]}, seeds {seeds_[0]}–{seeds_[-1]} ({kind})"
        out.append(_summary_row(f"{what}, the {len(drawn)} of {len(row)} that draw", [x for _, x in drawn]))
        per_row.append((what, drawn, failed))
    for what, drawn, failed in per_row:
        out += ["", f"Each seed of the row \"{what}\":", "",
                *_per_seed_rows([seed for seed, _ in drawn], [x for _, x in drawn])]
        out += [f"- seed {seed} draws no study: {error}" for seed, error in failed]
    return out


def _draw_figures_or_error(job: tuple) -> dict:
    """:func:`_draw_figures`, or the draw's error (a study the model cannot draw, such as reaches that do not stop)."""
    from kinencode.errors import InputError

    try:
        return _draw_figures(job)
    except InputError as error:
        return {"error": str(error)}


def _check_name(deviation: str) -> str:
    """The check a line of ``embedded.deviations`` reports, without its figures ("baseline net_x sd", ...)."""
    for prefix in ("profile mean", "profile sd", "normalised jerk p50", "normalised jerk p99", "acceleration_jump",
                   "velocity_jump"):
        if deviation.startswith(prefix):
            return prefix
    return " ".join(deviation.split()[:3])


def main(only: list[str]) -> None:
    shared = study_model.load(DEFAULT_MODEL)
    study = read_csv(DEFAULT_STUDY)
    titles = {"round_trip": "Round trip: fit a sampled study, sample the fit",
              "frechet": "Fréchet distance to the shared model", "cli": "`synth --fit` then `synth --model`",
              "separability": "The three separabilities of docs/method.md §5",
              "coupling": "The coupling ρ against the separabilities",
              "seeds": "The seeds tried for the embedded study", "noise": "The recording noise's scale",
              "people": "How the people differ: the class difference from some people, tried on a new one",
              "calibrated": "Calibrated draws: the aggregate checks, the transfer and the separabilities",
              "fresh": "The one-fear-carrier draw on other seeds: developed on 10–29, fresh 30–49"}
    runs = {"round_trip": lambda: round_trip(shared), "frechet": lambda: frechet(shared, study), "cli": cli,
            "separability": lambda: separability(study), "coupling": lambda: coupling(shared),
            "seeds": lambda: seeds(shared), "noise": lambda: noise(shared), "people": lambda: people(shared, study),
            "calibrated": calibrated, "fresh": fresh}
    print("<!-- PYTHONPATH=. python "
          f"docs/synth_figures.py{' --only ' + ' '.join(only) if only != list(SECTIONS) else ''} -->")
    for name in only:
        start = time.perf_counter()
        lines = runs[name]()
        _log(f"{name}: {time.perf_counter() - start:.0f} s")
        print(f"\n### 4.{SECTIONS.index(name) + 1}. {titles[name]}\n")
        print("\n".join(lines), flush=True)


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", nargs="+", choices=SECTIONS, default=list(SECTIONS))
    main(parser.parse_args().only)
