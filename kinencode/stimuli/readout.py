"""What observers read: the answers of a perception study against the stimulus set they saw.

Input is one or more response files, each in one of three forms, told apart by their header:

- the set's own browser experiment (``experiment/index.html``, jsPsych): rows with ``task`` = ``choice`` and
  ``phase`` = ``test`` carry ``observer``, ``stimulus_id``, ``encodes`` (1 when the observer chose the "encodes"
  key) and ``rt`` [ms]; the ``confidence`` row that follows each choice carries its rating;
- PsychoPy's trial-by-trial CSV of a loop over ``conditions.csv``: ``participant``, ``stimulus`` and a keyboard
  component's ``<name>.keys`` and ``<name>.rt`` [s]; the key of "encodes" comes from the set's manifest (or is given);
- a tidy file: ``observer, stimulus, response, rt_ms`` (response 1 = "encodes"; rt_ms may be empty).

Signal detection per method: the altered stimuli of the method are the signal, the controls (the originals) the
noise; "encodes" is a yes. Rates use the log-linear correction, (k + 0.5) / (n + 1), so that rates of 0 and 1 give
finite z; d′ = z(H) − z(F) and c = −(z(H) + z(F)) / 2, computed from the counts pooled over observers. Intervals are
95 % percentile intervals of a bootstrap over observers (resampled with replacement, ``n_boot`` times, seeded).

Against ε̂: a logistic regression P("encodes") = σ(a + b ε̂) over every test response, ε̂ being the stimulus's
``eps_after`` (ε̂ of the original for a control), fitted by Newton's method; its slope's interval is a bootstrap
over observers too. Stimuli shown in a display control (inverted, reversed, …) are their own "methods"
(``<method>/<display>``, against the controls in the same display) and stay out of the regression.
"""

from __future__ import annotations

import csv
import dataclasses
import json
from collections.abc import Iterable, Sequence
from pathlib import Path
from statistics import NormalDist
from typing import Any

import numpy as np

from kinencode.errors import InputError

__all__ = ["Response", "StimulusInfo", "d_prime", "logistic_fit", "rates", "read_responses", "read_set", "readout"]

_Z = NormalDist().inv_cdf


@dataclasses.dataclass(frozen=True)
class StimulusInfo:
    """One stimulus of a set, as ``conditions.csv`` describes it."""

    stimulus: str
    condition: str
    method: str
    display: str
    eps_before: float
    eps_after: float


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
                                                _float(row["eps_after"]))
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
        InputError: a file of no known form, a PsychoPy file without the key of "encodes", or a response to a
            stimulus the set does not hold (the file, row and stimulus named).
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
        if not row["stimulus"] or not row[f"{comp}.keys"]:
            continue  # instructions, practice without a stimulus, or a missed answer
        key = row[f"{comp}.keys"].strip("[]'\" ").split("'")[0]
        out.append((i, Response(row["participant"] or path.stem, row["stimulus"], int(key == encodes_key),
                                1000.0 * _float(row.get(f"{comp}.rt", "").strip("[]")))))
    return out


def rates(yes: np.ndarray, n: np.ndarray) -> np.ndarray:
    """The log-linear corrected rate (yes + 0.5) / (n + 1), element-wise."""
    return (np.asarray(yes, float) + 0.5) / (np.asarray(n, float) + 1.0)


def d_prime(hits: np.ndarray, n_signal: np.ndarray, fas: np.ndarray, n_noise: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(d′, c) of counts, log-linear corrected: d′ = z(H) − z(F), c = −(z(H) + z(F)) / 2, element-wise."""
    z = np.vectorize(_Z, otypes=[float])
    zh, zf = z(rates(hits, n_signal)), z(rates(fas, n_noise))
    return zh - zf, -(zh + zf) / 2.0


def logistic_fit(x: np.ndarray, y: np.ndarray, w: np.ndarray | None = None, iterations: int = 50) -> tuple[float, float]:
    """(a, b) of P(y = 1) = σ(a + b x) by Newton's method (weights w; a tiny ridge keeps separable data finite)."""
    X = np.column_stack([np.ones_like(x), x])
    w = np.ones_like(x) if w is None else w
    beta = np.zeros(2)
    for _ in range(iterations):
        p = 1.0 / (1.0 + np.exp(-X @ beta))
        g = X.T @ (w * (y - p)) - 1e-6 * beta
        H = (X * (w * p * (1 - p))[:, None]).T @ X + 1e-6 * np.eye(2)
        step = np.linalg.solve(H, g)
        beta += step
        if np.abs(step).max() < 1e-9:
            break
    return float(beta[0]), float(beta[1])


def _interval(samples: np.ndarray) -> list[float]:
    return [float(np.nanpercentile(samples, 2.5)), float(np.nanpercentile(samples, 97.5))]


def readout(stimuli: dict[str, StimulusInfo], responses: Sequence[Response], *, n_boot: int = 2000,
            seed: int = 0) -> dict[str, Any]:
    """The report: per stimulus, per method (against the controls), per observer, and the slope on ε̂.

    Keys: ``n_observers``, ``n_responses``, ``stimuli`` (a list), ``methods.<m>.{hit_rate, false_alarm_rate,
    d_prime, d_prime_ci, criterion, criterion_ci, n_signal, n_noise}`` (rates as observed; d′ and c from the
    corrected ones), ``observers.<id>.<m>`` (d′ of each observer), ``eps_slope.{intercept, slope, ci}``.

    Raises:
        InputError: no responses to the controls, or none to an altered stimulus.
    """
    observers = sorted({r.observer for r in responses})
    oi = {o: k for k, o in enumerate(observers)}
    by_stim: dict[str, list[Response]] = {}
    for r in responses:
        by_stim.setdefault(r.stimulus, []).append(r)
    per_stimulus = []
    for sid in sorted(by_stim):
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

    # Counts per (group, observer): a group is a method (or control) in one display.
    def group(info: StimulusInfo) -> str:
        base = "control" if info.condition == "control" else info.method
        return base if info.display == "normal" else f"{base}/{info.display}"

    yes: dict[str, np.ndarray] = {}
    n: dict[str, np.ndarray] = {}
    for r in responses:
        g = group(stimuli[r.stimulus])
        yes.setdefault(g, np.zeros(len(observers)))[oi[r.observer]] += r.response
        n.setdefault(g, np.zeros(len(observers)))[oi[r.observer]] += 1
    rng = np.random.default_rng(seed)
    boot = rng.integers(0, len(observers), size=(n_boot, len(observers)))
    weights = np.stack([np.bincount(b, minlength=len(observers)) for b in boot])  # (n_boot, observers)
    methods: dict[str, Any] = {}
    per_observer: dict[str, dict[str, float]] = {o: {} for o in observers}
    for g in sorted(k for k in yes if not k.startswith("control")):
        display = g.split("/", 1)[1] if "/" in g else None
        noise = "control" if display is None else f"control/{display}"
        if noise not in yes:
            raise InputError(f"no responses to the controls{'' if display is None else ' in display ' + display}: "
                             f"d' of {g} needs them")
        hs, ns, fs, nn = yes[g], n[g], yes[noise], n[noise]
        d, c = d_prime(hs.sum(), ns.sum(), fs.sum(), nn.sum())
        db, cb = d_prime(weights @ hs, weights @ ns, weights @ fs, weights @ nn)
        methods[g] = {"hit_rate": float(hs.sum() / ns.sum()), "false_alarm_rate": float(fs.sum() / nn.sum()),
                      "d_prime": float(d), "d_prime_ci": _interval(db), "criterion": float(c),
                      "criterion_ci": _interval(cb), "n_signal": int(ns.sum()), "n_noise": int(nn.sum()),
                      "n_observers": int(((ns > 0) & (nn > 0)).sum())}
        do, _ = d_prime(hs, ns, fs, nn)
        for o, k in oi.items():
            if ns[k] and nn[k]:
                per_observer[o][g] = float(do[k])
    if not methods:
        raise InputError("no responses to an altered stimulus: nothing to compare with the controls")

    normal = [r for r in responses if stimuli[r.stimulus].display == "normal"]
    x = np.array([stimuli[r.stimulus].eps_after for r in normal])
    y = np.array([r.response for r in normal], float)
    obs = np.array([oi[r.observer] for r in normal])
    a, b = logistic_fit(x, y)
    slopes = np.array([logistic_fit(x, y, wk[obs].astype(float)) for wk in weights[: min(n_boot, 1000)]])
    return {"n_observers": len(observers), "n_responses": len(responses), "stimuli": per_stimulus,
            "methods": methods, "observers": per_observer,
            "eps_slope": {"intercept": a, "slope": b, "ci": _interval(slopes[:, 1]),
                          "intercept_ci": _interval(slopes[:, 0]), "n": len(normal)},
            "correction": "log-linear: (k + 0.5) / (n + 1)",
            "interval": f"95 % percentile bootstrap over observers, {n_boot} resamples (slope: "
                        f"{min(n_boot, 1000)}), seed {seed}"}


def _nan(v: float) -> float | None:
    return float(v) if np.isfinite(v) else None
