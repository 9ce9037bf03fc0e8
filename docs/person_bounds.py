"""What knowing the person's own fear would add: ``person_shift`` given each tested person's *own* encoding difference.

    python docs/person_bounds.py --cv-dir cv_person/ [--data people.csv.gz] [--write [--study NAME]]

``--cv-dir`` is the folder a ``kinencode evaluate --cv 6 --no-corrector --encoder person --cv-dir …`` run wrote (the
same ``--data``): its folds' bundles and results are read back, nothing is trained. For every fold and e_des, each
tested person's trials are altered by ``person_shift``'s own search (the same knobs, the same choice, the same
person reading of ε̂) with one change: the difference ΔU and the log duration ratio λ are the person's own, from
their recorded trials of both classes, instead of the training people's mean. The altered movements are then scored
and judged exactly as ``evaluate --cv`` judges a method.

That is an oracle, not a method: it looks at the tested person's own recorded encoding movements, which a lab's new
actor does not have and which the identity-balanced judge compares the altered movements with. Its gap to
``person_shift`` is what not knowing the person's fear costs the shift's family, as the family chooses its knobs (the
smallest change that ε̂, read against the person, accepts). Beside it the table gives the people's recorded encoding
movements scored as a method's are (``recorded.usable_rate``): what leaving them as recorded reaches, which ε̂ (read
against the person) judges as it judges a method, so a method chosen on that ε̂ can exceed it.

A second reading is the issue's own example: each altered trial replaced by the same person's recorded reach of the
target class (their own fear, for e_des = 1) that ends nearest where it ends, retimed to the duration of the reach
it replaces and moved to end exactly there (:func:`own_retimed`). It is what the person's own encoding movement gives
at the duration of the movement being altered: neither ε̂ nor any search chose it.

``--write`` puts the tables into docs/person.md between its ``bounds`` markers (each study its own pair: ``--study``
names it, by default ``embedded`` without ``--data`` and ``people`` with it; ``carrier`` for the one-fear-carrier
study).
"""

from __future__ import annotations

import json
import re
import sys
from collections import Counter
from pathlib import Path

import numpy as np

from kinencode._cache import study_key
from kinencode._threads import one_blas_thread
from kinencode.alter import shift
from kinencode.alter.methods import run_person_shift
from kinencode.defaults import load_study
from kinencode.model.bundle import load_bundle
from kinencode.model.crossval import CVConfig, FoldResult, pooled_report, with_interval
from kinencode.model.evaluate import EncodingCalls, judging_ranges, validation_trials
from kinencode.model.person import neutral_mask
from kinencode.model.plausibility import check
from kinencode.model.scoring import Scored, score_alterations
from kinencode.trials import CONTRASTS, TrialSet

NAME = "person_shift, own difference"
RETIMED = "own encoding reach, retimed"
PAGE = Path(__file__).with_name("person.md")


def own_shifts(data: TrialSet) -> dict[tuple[str, int], shift.EncodingShift]:
    """(participant, e_des) → the person's own ΔU and λ (:func:`kinencode.alter.shift._differences` on their
    trials alone)."""
    out = {}
    for p in sorted(set(data.participants.tolist())):
        mine = data.subset(data.participants == p)
        u, lengths = shift._profiles(mine.velocities())
        for e_des in (0, 1):
            found = shift._differences(u, lengths, mine.labels, np.zeros(len(mine)), e_des)
            if found:
                (d, ratio), = found
                out[p, e_des] = shift.EncodingShift(d, ratio, 1)
    return out


def own_retimed(reading, trial, own: list, *, e_des: int):
    """The Alteration of ``trial`` by the person's own recorded reach of the target class (of ``own``) that ends
    nearest where ``trial`` ends, played over ``trial``'s duration along its cumulative displacement
    (:func:`kinencode.alter.shift.retime_exact`), then given, with the sin² taper of ``person_shift``
    (:func:`kinencode.alter.shift.tapered_to_sum`), the displacement ``trial`` has, so that it ends exactly where
    ``trial`` ends; the taper is near zero at both ends. c = 0: nothing of ``trial``'s own time course is kept."""
    from kinencode import signals
    from kinencode.alter.alteration import Alteration

    if not own:
        raise SystemExit(f"{trial.participant}: no recorded reach of class {e_des} to retime")
    v_h = trial.velocity[: int(signals.signal_length(trial.velocity))]
    ends = [t.velocity[: int(signals.signal_length(t.velocity))].sum(axis=0) for t in own]
    k = int(np.argmin([np.linalg.norm(end - v_h.sum(axis=0)) for end in ends]))
    ref = own[k]
    v_r = ref.velocity[: int(signals.signal_length(ref.velocity))]
    v_a = shift.tapered_to_sum(shift.retime_exact(v_r, len(v_h)), v_h.sum(axis=0))
    RETIMING.setdefault(e_des, []).append((len(v_a) / len(v_r),
                                           float(np.linalg.norm(v_h.sum(axis=0) - ends[k]) * trial.dt)))
    return Alteration.from_velocities(trial, method=RETIMED, e_des=e_des, velocity=v_a, reference_velocity=v_r,
                                      reference_id=ref.id, reference_index=-1, c=0.0,
                                      eps=float(reading.encoder.predict(v_a)),
                                      eps_original=float(reading.encoder.predict(trial.velocity)),
                                      horizon=max(len(v_a), len(v_h), len(v_r)) + 1)


RETIMING: dict[int, list[tuple[float, float]]] = {}
"""e_des → each retimed reach's duration factor (the replaced reach's duration over its own) and how far [m] its
endpoint was moved onto the replaced reach's."""
OUTSIDE: dict[str, Counter] = {}
"""participant → how many of their recorded labelled reaches fail each check against their fold's judging ranges
(key "trials": how many were checked, "any": how many fail one or more)."""
KNOBS: dict[tuple[str, int], list[tuple[float, float, float]]] = {}
"""(variant, e_des) → every altered trial's (g, duration L'/L, a), for the knobs' table."""


def _knobs(reading, trial, e_des: int, variant: str, difference=None) -> None:
    v_a, (g, _, a), _ = shift.shifted(reading, trial, e_des, difference=difference)
    KNOBS.setdefault((variant, e_des), []).append((g, len(v_a) / trial.n_samples, a))


def _fold(folder: Path, study: TrialSet, own: dict, key: str) -> FoldResult:
    record = json.loads((folder / "result.json").read_text())
    if record["key"]["study"] != key:
        raise SystemExit(f"{folder}: its folds were run on another study than the one given (--data)")
    with np.load(folder / "velocities.npz") as npz:
        result = FoldResult.from_files(record["result"], {k: npz[k] for k in npz.files})
    bundle = load_bundle(folder / "bundle")
    data = study.with_contrast(bundle.contrast) if bundle.contrast in CONTRASTS else study.labelled()
    tested = data.subset([i for i, t in enumerate(data) if t.participant in result.participants])
    outside = data.subset([i for i, t in enumerate(data) if t.participant not in result.participants])
    mask = neutral_mask(tested)
    with one_blas_thread:
        calls = EncodingCalls(outside, tested)
        for e_des in (1, 0):
            trials, _ = validation_trials(bundle, study, e_des)
            ranges = judging_ranges(bundle, study, trials, True)
            if e_des == 1:
                _outside(tested, ranges)
            parts, retimed = [], []
            for p in sorted(set(trials.participants.tolist())):
                reading = bundle.for_person(*_neutral(tested, mask, p, bundle.horizon))
                mine = trials.subset(trials.participants == p)
                for t in mine:
                    _knobs(reading, t, e_des, "person_shift")
                alts = [run_person_shift(reading, t, method=NAME, e_des=e_des, difference=own[p, e_des])
                        for t in mine]
                for t in mine:
                    _knobs(reading, t, e_des, NAME, own[p, e_des])
                parts.append(score_alterations(alts, ranges, method=NAME, e_des=e_des))
                targets = [t for t in tested if t.participant == p and t.label == e_des]
                retimed.append(score_alterations([own_retimed(reading, t, targets, e_des=e_des) for t in mine],
                                                 ranges, method=RETIMED, e_des=e_des))
            result.scored[e_des] = {NAME: Scored.concat(parts), RETIMED: Scored.concat(retimed)}
            for name in (NAME, RETIMED):
                scored = result.scored[e_des][name]
                result.verdicts[e_des][name] = {r: v.tolist() for r, v in
                                                calls(scored.velocities, scored.participants, e_des).items()}
    return result


def _outside(tested: TrialSet, ranges) -> None:
    for t in tested:
        failed = [c.name for c in check(t, ranges) if not c.passed]
        OUTSIDE.setdefault(t.participant, Counter()).update(failed + ["trials"] + (["any"] if failed else []))


def _neutral(tested: TrialSet, mask: np.ndarray, participant: str, horizon: int) -> tuple[np.ndarray, np.ndarray]:
    own = tested.subset(mask & (tested.participants == participant))
    return own.velocities(horizon), own.lengths


def table(cv_dir: Path, data: str | None) -> str:
    study = load_study(data)
    own, key = own_shifts(study.labelled()), study_key(study)
    folds = sorted(cv_dir.glob("fold_*"))
    if not folds:
        raise SystemExit(f"{cv_dir}: no fold_* folder (run kinencode evaluate --cv … --cv-dir {cv_dir} first)")
    results = [_fold(f, study, own, key) for f in folds]
    data_opt = f" --data {Path(data).name}" if data else ""
    out = [f"*`python docs/person_bounds.py --cv-dir …{data_opt}` on the folds of `kinencode evaluate{data_opt} "
           f"--cv {len(folds)} --no-corrector --encoder person`: intervals 95 %, bootstrap over participants.*", "",
           "| e_des | `person_shift` with the person's own difference | usable | judge: encodes | "
           "judge: told from own recorded | mean g | left as recorded: usable (plausible), n | "
           "unaltered: told from own recorded |", "|---|---|---|---|---|---|---|---|"]
    for e_des in (1, 0):
        r = pooled_report(study, results, CVConfig(encoder_kind="person"), e_des)
        m, rec, u = r["methods"][NAME], r["recorded"], r["unaltered"]
        out.append(f"| {e_des} | n = {m['n']} | {with_interval(m, 'usable_rate', True)} | "
                   f"{with_interval(m, 'judge_encodes')} | {with_interval(m, 'discriminability')} | "
                   f"{m['mean_c']:.3f} | {rec['usable_rate']:.3f} ({rec['plausible_rate']:.3f}), n = {rec['n']} | "
                   f"{u['discriminability']:.3f} |")
    out += ["", "Each altered trial replaced by the same person's own recorded reach of the target class (for "
            "e_des = 1 their fear, for 0 their neutral reaches) that ends nearest where it ends, retimed to its "
            "duration and moved to end exactly there: nothing chosen by ε̂ or by a search.", "",
            "| e_des | variant | usable | judge: encodes | judge: told from own recorded | duration factor, median "
            "(middle half) | endpoint moved [mm], median (90th pct) | recorded: judge encodes |",
            "|---|---|---|---|---|---|---|---|"]
    for e_des in (1, 0):
        r = pooled_report(study, results, CVConfig(encoder_kind="person"), e_des)
        m, rec = r["methods"][RETIMED], r["recorded"]
        factor, moved = np.array(RETIMING[e_des]).T
        q1, q2, q3 = np.percentile(factor, [25, 50, 75])
        mm = np.percentile(moved, [50, 90]) * 1e3
        out.append(f"| {e_des} | `{RETIMED}`, n = {m['n']} | {with_interval(m, 'usable_rate', True)} | "
                   f"{with_interval(m, 'judge_encodes')} | {with_interval(m, 'discriminability')} | "
                   f"{q2:.2f} ({q1:.2f}–{q3:.2f}) | {mm[0]:.0f} ({mm[1]:.0f}) | {rec['judge_encodes']:.3f} |")
    out += ["", "How far each variant moves the person (over the same trials): the gain g on the shape difference, the "
            "duration's factor L'/L, and the warp a of the person's timing (0: their own).", "",
            "| e_des | variant | mean g | median L'/L (middle half) | trials with L' = L | mean abs(a) | "
            "trials with a = 0 |",
            "|---|---|---|---|---|---|---|"]
    for e_des in (1, 0):
        for variant in ("person_shift", NAME):
            g, ratio, a = np.array(KNOBS[variant, e_des]).T
            q1, q2, q3 = np.percentile(ratio, [25, 50, 75])
            out.append(f"| {e_des} | `{variant}` | {g.mean():.2f} | {q2:.2f} ({q1:.2f}–{q3:.2f}) | "
                       f"{np.mean(ratio == 1.0):.2f} | {np.abs(a).mean():.2f} | {np.mean(a == 0):.2f} |")
    worst = sorted(OUTSIDE.items(), key=lambda kv: -kv[1]["any"] / kv[1]["trials"])[:2]
    out += ["", "The two people whose recorded reaches (both labels) lie outside the human ranges their alterations "
            "are judged against most often, and the checks they fail:", ""]
    for p, n in worst:
        checks = ", ".join(f"{name} {k}" for name, k in n.most_common() if name not in ("trials", "any"))
        out.append(f"- {p}: {n['any']} of {n['trials']} ({checks})")
    return "\n".join(out)


def main(argv: list[str]) -> None:
    args = [a for a in argv if a != "--write"]
    study = args[args.index("--study") + 1] if "--study" in args else None
    cv_dir = Path(args[args.index("--cv-dir") + 1])
    data = args[args.index("--data") + 1] if "--data" in args else None
    text = table(cv_dir, data)
    if "--write" not in argv:
        print(text)
        return
    which = study or ("people" if data else "embedded")
    page = PAGE.read_text()
    pattern = rf"(<!-- bounds {which}: docs/person_bounds.py -->\n)(?:.*?\n)?(<!-- /bounds {which} -->)"
    if not re.search(pattern, page, re.S):
        raise SystemExit(f"{PAGE} has no bounds markers for the {which} study")
    PAGE.write_text(re.sub(pattern, lambda mm: mm.group(1) + text + "\n" + mm.group(2), page, count=1, flags=re.S))


if __name__ == "__main__":
    main(sys.argv[1:])
