"""What observers read: the answers of a perception study against the stimulus set they saw.

Input is one or more response files, each in one of three forms, told apart by their header, or the database of
``kinencode collect`` (:mod:`kinencode.stimuli.collect`):

- the set's own browser experiment (``experiment/index.html``, jsPsych): rows with ``task`` = ``choice`` and
  ``phase`` = ``test`` carry ``observer``, ``stimulus_id``, ``encodes`` (1 when the observer chose the "encodes"
  key), ``rt`` [ms], ``order_index`` and ``order_seed``; the ``confidence`` row that follows each choice carries
  its rating;
- PsychoPy's trial-by-trial CSV of a loop over ``conditions.csv``: ``participant``, ``stimulus`` and a keyboard
  component's ``<name>.keys`` and ``<name>.rt`` [s]; the key of "encodes" comes from the set's manifest (or is given);
- a tidy file: ``observer, stimulus, response, rt_ms`` (response 1 = "encodes"; rt_ms may be empty).

Practice stimuli (``phase`` = ``practice`` in ``conditions.csv``) are never scored: an answer to one in the test
phase (or in a PsychoPy or tidy file without a ``phase`` column saying practice) is an error, as is a second answer
of one observer to one stimulus.

Signal detection per method (:mod:`kinencode.stimuli.sdt`): the altered stimuli of the method are the signal, the
controls (the originals) the noise; "encodes" is a yes. The figures to report are per observer (log-linear rates,
d′, c), their mean with a 95 % interval crossed over observers and stimuli, and a probit mixed model
(:mod:`kinencode.stimuli.mixed`). The pooled figures (``hit_rate``, ``false_alarm_rate``, ``d_prime``, ``criterion``)
come from counts pooled over observers, with 95 % percentile intervals of a bootstrap over observers; they stay for
comparison, and are biased toward 0 when the observers' criteria differ.

Against ε̂: P("encodes") = σ(a + b ε̂), ε̂ being the stimulus's ``eps_after`` (ε̂ of the original for a control):
pooled over every test answer (its interval a bootstrap over observers), per observer, their mean slope with the
crossed interval, and a logit mixed model. Stimuli shown in a display control (inverted, reversed, …) are their own
"methods" (``<method>/<display>``, against the controls in the same display) and stay out of the slope.
"""

from __future__ import annotations

import csv
import dataclasses
import json
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from kinencode.errors import InputError
from kinencode.stimuli.crossed import crossed_model, trial_shifts
from kinencode.stimuli.mixed import signal_model, slope_model
from kinencode.stimuli.psychometric import Link, fit_observers
from kinencode.stimuli.psychometric import mixed_model as population_model
from kinencode.stimuli.sdt import crossed_mean, d_prime, logistic_fit, observer_sdt, observer_slopes, rates

__all__ = ["POOLED", "Response", "StimulusInfo", "continuum_answers", "continuum_cells", "d_prime", "logistic_fit",
           "method_matrices", "psychometric", "rates", "read_responses", "read_set", "readout"]


@dataclasses.dataclass(frozen=True)
class StimulusInfo:
    """One stimulus of a set, as ``conditions.csv`` describes it."""

    stimulus: str
    condition: str
    method: str
    display: str
    eps_before: float
    eps_after: float
    phase: str = "test"
    trial: str = ""
    level: float = float("nan")
    """A continuum's level (0 …; NaN outside a continuum)."""
    weight: float = float("nan")
    """A continuum's weight w (0 = the person's movement, 1 = the method's altered one; NaN outside a continuum)."""


@dataclasses.dataclass(frozen=True)
class Response:
    """One answer: who, to which stimulus, "encodes" (1) or not (0), the response time [ms] and the confidence."""

    observer: str
    stimulus: str
    response: int
    rt_ms: float = float("nan")
    confidence: float = float("nan")


def read_set(folder: str | Path) -> tuple[dict[str, StimulusInfo], dict[str, Any]]:
    """The stimuli of a set (by id, from ``conditions.csv``) and its manifest."""
    folder = Path(folder)
    cond, man = folder / "conditions.csv", folder / "manifest.json"
    if not cond.is_file() or not man.is_file():
        raise InputError(f"{folder}: not a stimulus set (no conditions.csv and manifest.json); give --stimuli SET")
    manifest = json.loads(man.read_text())
    out: dict[str, StimulusInfo] = {}
    with cond.open(newline="") as fh:
        for row in csv.DictReader(fh):
            out[row["stimulus"]] = StimulusInfo(row["stimulus"], row["condition"], row["method"],
                                                row.get("display") or "normal", _float(row["eps_before"]),
                                                _float(row["eps_after"]), row.get("phase") or "test",
                                                row.get("trial") or "", _float(row.get("level")),
                                                _float(row.get("weight")))
    return out, manifest


def _float(v: str | None) -> float:
    try:
        return float(v) if v not in (None, "") else float("nan")
    except ValueError:
        return float("nan")


def read_responses(paths: Iterable[str | Path], stimuli: dict[str, StimulusInfo], *,
                   encodes_key: str | None = None) -> list[Response]:
    """Every test response of the files (experiment, PsychoPy or tidy form, by header), checked against the set.

    Raises:
        InputError: a file of no known form, a PsychoPy file without the key of "encodes", a response to a
            stimulus the set does not hold or to a practice stimulus (the file, row and stimulus named).
    """
    out: list[Response] = []
    for path in map(Path, paths):
        with path.open(newline="", encoding="utf-8-sig") as fh:
            rows = list(csv.DictReader(fh))
        header = set(rows[0]) if rows else set()
        if {"task", "stimulus_id", "encodes"} <= header:
            got = _experiment(rows)
        elif {"observer", "stimulus", "response"} <= header:
            got = _tidy(path, rows)
        elif "participant" in header and "stimulus" in header and any(h.endswith(".keys") for h in header):
            got = _psychopy(path, rows, encodes_key)
        else:
            raise InputError(f"{path}: not a response file (want the experiment's CSV, PsychoPy's CSV with "
                             "participant, stimulus and <key>.keys, or observer, stimulus, response, rt_ms)")
        for line, r in got:
            if r.stimulus not in stimuli:
                raise InputError(f"{path}: row {line}: stimulus {r.stimulus!r} is not in the stimulus set")
            if stimuli[r.stimulus].phase == "practice":
                raise InputError(f"{path}: row {line}: stimulus {r.stimulus!r} is a practice stimulus answered in "
                                 "the test phase; practice is never scored")
            out.append(r)
    if not out:
        raise InputError("no test responses in " + ", ".join(map(str, paths)))
    return out


def _experiment(rows: list[dict[str, str]]) -> list[tuple[int, Response]]:
    out: list[tuple[int, Response]] = []
    for i, row in enumerate(rows):
        if row["task"] != "choice" or row.get("phase") != "test":
            continue
        conf = float("nan")
        nxt = rows[i + 1] if i + 1 < len(rows) else None
        if nxt and nxt["task"] == "confidence" and nxt["stimulus_id"] == row["stimulus_id"]:
            conf = _float(nxt.get("confidence"))
        out.append((i + 2, Response(row.get("observer", ""), row["stimulus_id"], int(float(row["encodes"])),
                                    _float(row.get("rt")), conf)))
    return out


def _tidy(path: Path, rows: list[dict[str, str]]) -> list[tuple[int, Response]]:
    out = []
    for i, row in enumerate(rows, start=2):
        if row.get("phase") == "practice":
            continue
        if row["response"] not in ("0", "1"):
            raise InputError(f"{path}: row {i}: response must be 1 (encodes) or 0, got {row['response']!r}")
        out.append((i, Response(row["observer"], row["stimulus"], int(row["response"]), _float(row.get("rt_ms")),
                                _float(row.get("confidence")))))
    return out


def _psychopy(path: Path, rows: list[dict[str, str]], encodes_key: str | None) -> list[tuple[int, Response]]:
    if not encodes_key:
        raise InputError(f"{path}: a PsychoPy file needs the key that means 'encodes' (--encodes-key)")
    # The choice is the keyboard component whose keys are answered on the stimulus rows (not, e.g., a "space to go on").
    comps = [h[: -len(".keys")] for h in rows[0] if h.endswith(".keys")]
    answered = {c: sum(bool(r[f"{c}.keys"]) for r in rows if r["stimulus"]) for c in comps}
    comp = max(comps, key=lambda c: answered[c])
    out = []
    for i, row in enumerate(rows, start=2):
        if not row["stimulus"] or not row[f"{comp}.keys"] or row.get("phase") == "practice":
            continue  # instructions, practice, or a missed answer
        key = row[f"{comp}.keys"].strip("[]'\" ").split("'")[0]
        out.append((i, Response(row["participant"] or path.stem, row["stimulus"], int(key == encodes_key),
                                1000.0 * _float(row.get(f"{comp}.rt", "").strip("[]")))))
    return out


def _interval(samples: np.ndarray) -> list[float]:
    return [float(np.nanpercentile(samples, 2.5)), float(np.nanpercentile(samples, 97.5))]


POOLED = ("hit_rate, false_alarm_rate, d_prime, d_prime_ci, criterion, criterion_ci of each method and intercept, "
          "slope, ci of eps_slope are pooled over observers (counts summed, intervals a bootstrap over observers): "
          "biased toward 0 when the observers' criteria differ; report per_observer, d_prime_mean with "
          "d_prime_mean_ci (crossed over observers and stimuli) and mixed_model")
"""What the report says of its pooled figures."""


def _group(info: StimulusInfo) -> str:
    """The group of a stimulus: its method (or ``control``), with ``/<display>`` outside the normal display."""
    base = "control" if info.condition == "control" else info.method
    return base if info.display == "normal" else f"{base}/{info.display}"


def _matrix(stimuli: dict[str, StimulusInfo], responses: Sequence[Response]) -> tuple[list[str], list[str], np.ndarray]:
    """(observers, stimuli, answers): answers[o, s] is 1, 0 or NaN (not shown), rows and columns sorted by id."""
    observers = sorted({r.observer for r in responses})
    sids = sorted({r.stimulus for r in responses})
    oi, si = {o: k for k, o in enumerate(observers)}, {s: k for k, s in enumerate(sids)}
    y = np.full((len(observers), len(sids)), np.nan)
    for r in responses:
        if np.isfinite(y[oi[r.observer], si[r.stimulus]]):
            raise InputError(f"observer {r.observer!r} answered stimulus {r.stimulus!r} twice; keep one answer")
        y[oi[r.observer], si[r.stimulus]] = r.response
    return observers, sids, y


def _groups(stimuli: dict[str, StimulusInfo], observers: list[str], sids: list[str],
            y: np.ndarray) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Per method (or ``<method>/<display>``): (answers of the observers who saw it and its controls, those
    observers × its and the controls' stimuli; True for its own stimuli; those observers' rows in y)."""
    groups = np.array([_group(stimuli[s]) for s in sids])
    seen = np.isfinite(y)
    out = {}
    for g in sorted(k for k in set(groups) if not k.startswith("control")):
        display = g.split("/", 1)[1] if "/" in g else None
        noise = "control" if display is None else f"control/{display}"
        if noise not in groups:
            raise InputError(f"no responses to the controls{'' if display is None else ' in display ' + display}: "
                             f"d' of {g} needs them")
        rows = np.flatnonzero(seen[:, groups == g].any(1) & seen[:, groups == noise].any(1))
        cols = (groups == g) | (groups == noise)
        out[g] = (y[rows][:, cols], groups[cols] == g, rows)
    return out


def method_matrices(stimuli: dict[str, StimulusInfo], responses: Sequence[Response]) -> dict[
        str, tuple[np.ndarray, np.ndarray]]:
    """Per method (or ``<method>/<display>``): the answers (observers × its and the controls' stimuli; 1, 0, NaN
    where not shown) of the observers who saw both, and True for the method's own stimuli (the signal)."""
    observers, sids, y = _matrix(stimuli, responses)
    return {g: (sub, signal) for g, (sub, signal, _) in _groups(stimuli, observers, sids, y).items()}


def _per_stimulus(stimuli: dict[str, StimulusInfo], responses: Sequence[Response], sids: list[str]) -> list[dict]:
    """Each stimulus's answers: P("encodes"), response times, confidence, ε̂."""
    by_stim: dict[str, list[Response]] = {}
    for r in responses:
        by_stim.setdefault(r.stimulus, []).append(r)
    per_stimulus = []
    for sid in sids:
        rs, info = by_stim[sid], stimuli[sid]
        rt = np.array([r.rt_ms for r in rs])
        conf = np.array([r.confidence for r in rs])
        per_stimulus.append({
            "stimulus": sid, "condition": info.condition, "method": info.method, "display": info.display,
            "n": len(rs), "p_encodes": float(np.mean([r.response for r in rs])),
            "rt_mean_ms": _nan(np.nanmean(rt)) if np.isfinite(rt).any() else None,
            "rt_median_ms": _nan(np.nanmedian(rt)) if np.isfinite(rt).any() else None,
            "confidence_mean": _nan(np.nanmean(conf)) if np.isfinite(conf).any() else None,
            "eps_before": _nan(info.eps_before), "eps_after": _nan(info.eps_after)})
    return per_stimulus


def readout(stimuli: dict[str, StimulusInfo], responses: Sequence[Response], *, n_boot: int = 2000,
            seed: int = 0, mixed: bool = True, link: Link = "logit") -> dict[str, Any]:
    """The report: per stimulus, per method (against the controls) per observer and across them, the slope on ε̂.

    The result depends on the answers only, not on their order. Keys: ``n_observers``, ``n_responses``,
    ``stimuli`` (a list), ``methods.<m>`` with the pooled ``hit_rate, false_alarm_rate`` (as observed), ``d_prime,
    d_prime_ci, criterion, criterion_ci, n_signal, n_noise, n_observers`` and ``per_observer`` (a list of
    ``{observer, hit_rate, false_alarm_rate, d_prime, criterion, n}``, rates log-linear corrected),
    ``d_prime_mean``, ``d_prime_mean_ci``, ``d_prime_mean_se``, ``criterion_mean``, ``criterion_mean_ci``,
    ``mixed_model`` (``{estimate, ci, method}``; None with ``mixed=False`` or when the answers are all alike);
    ``observers.<id>.<m>`` (d′);
    ``eps_slope`` with the pooled ``intercept, slope, ci, intercept_ci, n`` and ``per_observer`` (``{observer,
    intercept, slope, n}``), ``slope_mean``, ``slope_mean_ci``, ``mixed_model``; ``psychometric`` for a continuum
    (:func:`psychometric`; None otherwise).

    Raises:
        InputError: no responses to the controls, none to an altered stimulus, or two answers of one observer to
            one stimulus.
    """
    responses = sorted(responses, key=lambda r: (r.observer, r.stimulus))
    observers, sids, y = _matrix(stimuli, responses)
    per_stimulus = _per_stimulus(stimuli, responses, sids)

    rng = np.random.default_rng(seed)
    boot = rng.integers(0, len(observers), size=(n_boot, len(observers)))
    weights = np.stack([np.bincount(b, minlength=len(observers)) for b in boot])  # (n_boot, observers)
    methods: dict[str, Any] = {}
    per_observer: dict[str, dict[str, float]] = {o: {} for o in observers}
    for g, (sub, signal, members) in _groups(stimuli, observers, sids, y).items():
        seen = np.isfinite(sub)
        yy = np.where(seen, sub, 0.0)
        hs, ns = (yy * signal).sum(1), (seen * signal).sum(1)
        fs, nn = (yy * ~signal).sum(1), (seen * ~signal).sum(1)
        w = weights[:, members]
        d, c = d_prime(hs.sum(), ns.sum(), fs.sum(), nn.sum())
        db, cb = d_prime(w @ hs, w @ ns, w @ fs, w @ nn)
        do, co = d_prime(hs, ns, fs, nn)
        mean_d = crossed_mean(sub, lambda m, signal=signal: observer_sdt(m, signal)[0])
        mean_c = crossed_mean(sub, lambda m, signal=signal: observer_sdt(m, signal)[1])
        listed = [{"observer": observers[k], "hit_rate": float(h), "false_alarm_rate": float(f), "d_prime": float(dd),
                   "criterion": float(cc), "n": int(m)}
                  for k, h, f, dd, cc, m in zip(members, rates(hs, ns), rates(fs, nn), do, co, ns + nn)]
        methods[g] = {"hit_rate": float(hs.sum() / ns.sum()), "false_alarm_rate": float(fs.sum() / nn.sum()),
                      "d_prime": float(d), "d_prime_ci": _interval(db), "criterion": float(c),
                      "criterion_ci": _interval(cb), "n_signal": int(ns.sum()), "n_noise": int(nn.sum()),
                      "n_observers": len(members), "per_observer": listed,
                      "d_prime_mean": mean_d["mean"], "d_prime_mean_ci": mean_d["ci"], "d_prime_mean_se": mean_d["se"],
                      "criterion_mean": mean_c["mean"], "criterion_mean_ci": mean_c["ci"],
                      "mixed_model": signal_model(sub, signal, seed=seed) if mixed else None}
        for row in listed:
            per_observer[row["observer"]][g] = row["d_prime"]
    if not methods:
        raise InputError("no responses to an altered stimulus: nothing to compare with the controls")

    normal = np.array([stimuli[s].display == "normal" for s in sids])
    eps = np.array([stimuli[s].eps_after for s in sids])
    ys, xs = y[:, normal], eps[normal]
    mask = np.isfinite(ys)
    obs = np.repeat(np.arange(len(observers)), mask.sum(1))
    x_all, y_all = np.broadcast_to(xs, ys.shape)[mask], ys[mask]
    a, b = logistic_fit(x_all, y_all)
    slopes = np.array([logistic_fit(x_all, y_all, wk[obs].astype(float)) for wk in weights[: min(n_boot, 1000)]])
    answered = mask.sum(1) > 0
    ia, ib = observer_slopes(ys[answered], xs)
    mean_b = crossed_mean(ys[answered], lambda m: observer_slopes(m, xs)[1])
    return {"n_observers": len(observers), "n_responses": len(responses), "stimuli": per_stimulus,
            "methods": methods, "observers": per_observer,
            "eps_slope": {"intercept": a, "slope": b, "ci": _interval(slopes[:, 1]),
                          "intercept_ci": _interval(slopes[:, 0]), "n": int(mask.sum()),
                          "per_observer": [{"observer": o, "intercept": float(p), "slope": float(q), "n": int(k)}
                                           for o, p, q, k in zip(np.array(observers)[answered], ia, ib,
                                                                 mask.sum(1)[answered])],
                          "slope_mean": mean_b["mean"], "slope_mean_ci": mean_b["ci"],
                          "mixed_model": slope_model(ys[answered], xs, seed=seed) if mixed else None},
            "psychometric": psychometric(stimuli, responses, link=link),
            "pooled": POOLED, "correction": "log-linear: (k + 0.5) / (n + 1)",
            "interval": f"pooled: 95 % percentile bootstrap over observers, {n_boot} resamples (slope: "
                        f"{min(n_boot, 1000)}), seed {seed}; means: t interval crossed over observers and stimuli "
                        "(kinencode.stimuli.sdt.crossed_mean)"}


def continuum_answers(stimuli: dict[str, StimulusInfo], responses: Sequence[Response]) -> dict[
        str, tuple[list[str], np.ndarray, np.ndarray, np.ndarray]]:
    """Per method of a continuum (normal display): (observers, weights (L,), "encodes" answers (O, L), answers
    (O, L)) of the observers who answered at two levels or more; the controls (weight 0) belong to every method's
    continuum. Empty outside a continuum."""
    return {m: (observers, w, yes.sum(1), n.sum(1))
            for m, (observers, _, w, yes, n) in continuum_cells(stimuli, responses).items()}


def continuum_cells(stimuli: dict[str, StimulusInfo], responses: Sequence[Response]) -> dict[
        str, tuple[list[str], list[str], np.ndarray, np.ndarray, np.ndarray]]:
    """Per method of a continuum (normal display): (observers, trials, weights (L,), "encodes" answers (O, T, L),
    answers (O, T, L)), a trial's control (weight 0) in its row of every method; the observers who answered at two
    levels or more, the trials someone answered. Empty outside a continuum."""
    levelled = {sid: i for sid, i in stimuli.items() if i.phase == "test" and i.display == "normal"
                and np.isfinite(i.weight)}
    methods = sorted({i.method for i in levelled.values() if i.condition == "altered"})
    observers = sorted({r.observer for r in responses if r.stimulus in levelled})
    oi = {o: k for k, o in enumerate(observers)}
    out = {}
    for m in methods:
        mine = {sid: i for sid, i in levelled.items() if i.condition == "control" or i.method == m}
        weights = np.array(sorted({i.weight for i in mine.values()}))
        trials = sorted({i.trial for i in mine.values()})
        wi, ti = {w: k for k, w in enumerate(weights)}, {t: k for k, t in enumerate(trials)}
        yes, n = (np.zeros((len(observers), len(trials), len(weights))) for _ in range(2))
        for r in responses:
            if r.stimulus in mine:
                k = (oi[r.observer], ti[mine[r.stimulus].trial], wi[mine[r.stimulus].weight])
                yes[k] += r.response
                n[k] += 1
        keep = (n.sum(1) > 0).sum(1) >= 2
        shown = n[keep].sum((0, 2)) > 0
        out[m] = ([o for o, k in zip(observers, keep) if k], [t for t, k in zip(trials, shown) if k], weights,
                  yes[keep][:, shown], n[keep][:, shown])
    return out


PSYCHOMETRIC_MODEL = ("P(encodes | w) = lapse / 2 + (1 - lapse) F(slope (w - pse)), w the level's weight (0 = the "
                      "person's movement, 1 = the method's altered one), F the logistic (logit) or normal (probit) "
                      "cdf; per observer by maximum likelihood with 95 % Wald intervals "
                      "(kinencode.stimuli.psychometric)")


def psychometric(stimuli: dict[str, StimulusInfo], responses: Sequence[Response], *,
                 link: Link = "logit") -> dict[str, Any] | None:
    """A continuum's psychometric readout: per method, each observer's ``pse``, ``slope``, ``lapse`` with ``_ci``,
    ``mixed_model`` (random PSE and slope over observers, :func:`kinencode.stimuli.psychometric.mixed_model`) and
    ``crossed_model`` (over observers and trials: each trial's shift of the PSE, the trials' spread, the population
    PSE's interval counting both, :func:`kinencode.stimuli.crossed.crossed_model`; None with fewer than 2 trials or
    observers to measure the shifts); None outside a continuum."""
    per = continuum_cells(stimuli, responses)
    if not per:
        return None
    methods = {}
    for m, (observers, trials, w, cells_yes, cells_n) in per.items():
        if len(observers) == 0:
            continue
        yes, n = cells_yes.sum(1), cells_n.sum(1)
        f = fit_observers(w, yes, n, link=link)
        listed = [{"observer": o, "pse": float(f.pse[k]), "pse_ci": _finite(f.pse_ci[k]),
                   "slope": float(f.slope[k]), "slope_ci": _finite(f.slope_ci[k]), "lapse": float(f.lapse[k]),
                   "lapse_ci": _finite(f.lapse_ci[k]), "n": int(n[k].sum()), "converged": bool(f.converged[k])}
                  for k, o in enumerate(observers)]
        crossed = crossed_model(f, trial_shifts(w, cells_yes, cells_n), trials)
        methods[m] = {"weights": w.tolist(), "p_encodes": (yes.sum(0) / np.maximum(n.sum(0), 1)).tolist(),
                      "n_answers": n.sum(0).astype(int).tolist(), "per_observer": listed,
                      "mixed_model": population_model(f), "crossed_model": crossed,
                      "converged": int(f.converged.sum())}
    return {"link": link, "model": PSYCHOMETRIC_MODEL, "methods": methods}


def _finite(v: Sequence[float]) -> list[float | None]:
    return [float(x) if np.isfinite(x) else None for x in v]


def _nan(v: float) -> float | None:
    return float(v) if np.isfinite(v) else None
