"""Signal detection per observer, and the mean over observers with an interval crossed over observers and stimuli.

Rates use the log-linear correction, (k + 0.5) / (n + 1), so rates of 0 and 1 give finite z; d′ = z(H) − z(F) and
c = −(z(H) + z(F)) / 2.

The interval of a mean over observers (:func:`crossed_mean`) counts both sources of its variation: the observers
(sampled from a population) and the stimuli (a sample of the stimuli that could have been made). For a statistic
f_o of each observer's row of answers, T = mean_o f_o has variance about B_o / R + B_s (R observers), where the
sample variance of f_o over observers, s²_f, estimates B_o + W_e (W_e: the answers' own noise within a row) and the
stimulus term B_s comes from two jackknives over stimuli: V_s of T (leaving one stimulus out for everybody), which
estimates B_s + W_e / R, and the mean over observers of each f_o's own jackknife variance, W, which estimates
B_s + W_e. So B_s = (R V_s − W) / (R − 1), and Var T = s²_f / R + max(0, B_s). The interval is T ± t(R − 1) √Var T
(docs/perception_study.md has the derivation and the coverage measured in simulated studies).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy.special import ndtri
from scipy.stats import t as student_t

__all__ = ["crossed_mean", "d_prime", "logistic_fit", "observer_sdt", "observer_slopes", "rates"]


def rates(yes: np.ndarray, n: np.ndarray) -> np.ndarray:
    """The log-linear corrected rate (yes + 0.5) / (n + 1), element-wise."""
    return (np.asarray(yes, float) + 0.5) / (np.asarray(n, float) + 1.0)


def d_prime(hits: np.ndarray, n_signal: np.ndarray, fas: np.ndarray,
            n_noise: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(d′, c) of counts, log-linear corrected: d′ = z(H) − z(F), c = −(z(H) + z(F)) / 2, element-wise."""
    zh, zf = ndtri(rates(hits, n_signal)), ndtri(rates(fas, n_noise))
    return zh - zf, -(zh + zf) / 2.0


def observer_sdt(y: np.ndarray, signal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(d′, c) of each row of answers y (observers × stimuli; 1 = "encodes", 0, NaN = not shown); signal: (stimuli,)
    bool, True for the signal stimuli."""
    seen = np.isfinite(y)
    yy = np.where(seen, y, 0.0)
    return d_prime((yy * signal).sum(-1), (seen * signal).sum(-1), (yy * ~signal).sum(-1), (seen * ~signal).sum(-1))


def logistic_fit(x: np.ndarray, y: np.ndarray, w: np.ndarray | None = None) -> tuple[float, float]:
    """(a, b) of P(y = 1) = σ(a + b x) by Newton's method (weights w; a tiny ridge keeps separable data finite)."""
    x, y = np.asarray(x, float)[None], np.asarray(y, float)[None]
    a, b = _rowwise_logistic(x, y, np.ones_like(y) if w is None else np.asarray(w, float)[None])
    return float(a[0]), float(b[0])


def observer_slopes(y: np.ndarray, eps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(intercept, slope) of each observer's σ(a + b ε̂): y (observers × stimuli, NaN = not shown), eps (stimuli,).

    Like the log-linear correction of rates, each row gets half an "encodes" and half a "does not" at its lowest and
    at its highest ε̂, so that an observer who separates the stimuli perfectly still has a finite slope."""
    seen = np.isfinite(y)
    lo = np.where(seen, eps, np.inf).min(-1)
    hi = np.where(seen, eps, -np.inf).max(-1)
    x = np.concatenate([eps, [0.0] * 4])
    rows = np.arange(len(y))
    xs = np.broadcast_to(x, (len(y), len(x))).copy()
    xs[rows, -4], xs[rows, -3], xs[rows, -2], xs[rows, -1] = lo, lo, hi, hi
    yy = np.concatenate([y, np.tile([1.0, 0.0, 1.0, 0.0], (len(y), 1))], axis=1)
    w = np.concatenate([np.ones_like(y), np.full((len(y), 4), 0.5)], axis=1)
    return _rowwise_logistic(xs, yy, w)


def _rowwise_logistic(x: np.ndarray, y: np.ndarray, w: np.ndarray, iterations: int = 50,
                      ridge: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """Row-wise (a, b) of σ(a + b x) by Newton's method: x, y and weights w (R, C); NaN in y is no answer."""
    seen = np.isfinite(y)
    w = w * seen
    y = np.where(seen, y, 0.0)
    a, b = np.zeros(len(y)), np.zeros(len(y))
    for _ in range(iterations):
        p = 1.0 / (1.0 + np.exp(-(a[:, None] + b[:, None] * x)))
        r, h = w * (y - p), w * p * (1 - p)
        ga, gb = r.sum(-1) - ridge * a, (r * x).sum(-1) - ridge * b
        haa, hab, hbb = h.sum(-1) + ridge, (h * x).sum(-1), (h * x * x).sum(-1) + ridge
        det = haa * hbb - hab * hab
        da, db = (hbb * ga - hab * gb) / det, (haa * gb - hab * ga) / det
        a, b = a + da, b + db
        if max(np.abs(da).max(), np.abs(db).max()) < 1e-9:
            break
    return a, b


def crossed_mean(y: np.ndarray, statistic: Callable[[np.ndarray], np.ndarray], level: float = 0.95) -> dict:
    """The mean over observers of a per-observer statistic, with its interval crossed over observers and stimuli.

    Args:
        y: answers, observers × stimuli (1, 0, NaN where not shown).
        statistic: maps such a matrix to one figure per row (observer).
        level: the interval's coverage.

    Returns:
        ``{"mean", "ci", "se", "se_observers", "se_stimuli"}`` (the module docstring's estimator; se_observers is
        √(s²_f / R), se_stimuli √max(0, B_s)); with fewer than 2 observers the interval is [NaN, NaN].
    """
    f = statistic(y)
    R, C = y.shape
    mean = float(np.mean(f))
    if R < 2:
        return {"mean": mean, "ci": [float("nan")] * 2, "se": float("nan"), "se_observers": float("nan"),
                "se_stimuli": float("nan")}
    leave = np.empty((C, R))
    for s in range(C):
        held = y.copy()
        held[:, s] = np.nan
        leave[s] = statistic(held)
    shown = np.isfinite(y)
    m = shown.sum(0)  # per stimulus: how many observers saw it
    keep = m > 0
    jack = lambda v: (len(v) - 1) / len(v) * ((v - v.mean(0)) ** 2).sum(0)  # noqa: E731
    v_s = float(jack(leave[keep].mean(1)))
    w = float(np.mean([jack(leave[shown[o] & keep, o]) for o in range(R)]))
    b_s = max(0.0, (R * v_s - w) / (R - 1))
    v_o = float(np.var(f, ddof=1)) / R
    se = float(np.sqrt(v_o + b_s))
    q = float(student_t.ppf(0.5 + level / 2, R - 1))
    return {"mean": mean, "ci": [mean - q * se, mean + q * se], "se": se, "se_observers": float(np.sqrt(v_o)),
            "se_stimuli": float(np.sqrt(b_s))}

