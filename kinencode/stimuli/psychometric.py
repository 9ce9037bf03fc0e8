"""Psychometric functions of a continuum's answers: per observer, P("encodes") against the level's weight w.

The model (a yes/no task, lapses symmetric): P(w) = λ/2 + (1 − λ) F(β (w − PSE)), F the logistic or the normal
cdf (probit). The PSE is where P = ½ (in weight units: 0 = the person's movement, 1 = the method's altered one),
β the slope of F's argument [1 / weight], λ the lapse rate (bounded to [0, :data:`LAPSE_MAX`]).

:func:`fit_observers` fits every observer at once by maximum likelihood: a damped Newton iteration on the
observers' independent 3-parameter problems side by side (analytic gradient, Hessian by central differences of it).
It is written here because SciPy has no solver for thousands of small independent problems at once: its L-BFGS-B
on the stacked problem took 3,700 iterations (30 s for one study of 20 observers on this machine), one call per
observer about 0.2 s; the tests check the fit against ``scipy.optimize.minimize`` observer by observer.
Intervals are Wald's, from each observer's observed information; where λ sits at a bound its row is left out (a
parameter on the boundary carries no curvature). :func:`mixed_model` fits the population with statsmodels'
random-effects model over observers (random PSE and slope), fitted in two stages with statsmodels' meta-analysis
(each observer's estimate and its standard error, then the population's mean and spread). statsmodels'
BinomialBayesMixedGLM (logit, random intercept and slope per observer, random intercept per trial, variational
Bayes) was tried first: 9 s per study of 20 observers on this machine and its PSE interval covered the truth in
3 of 10 simulated studies (mean-field VB is known to understate posterior spread), so it is not used. The trials as
a second random effect (each trial's shift of the PSE): :mod:`kinencode.stimuli.crossed`.
"""

from __future__ import annotations

import dataclasses
import warnings
from typing import Any, Literal

import numpy as np
from scipy import special, stats

from kinencode.errors import InputError

__all__ = ["LAPSE_MAX", "Link", "ObserverFits", "fit_observers", "mixed_model", "probability", "random_effects"]

Link = Literal["logit", "probit"]
LAPSE_MAX = 0.1
"""The largest lapse rate the fit allows (lapses above a few per cent mean an observer not doing the task)."""
_Z = float(stats.norm.ppf(0.975))


def _cdf(z: np.ndarray, link: Link) -> tuple[np.ndarray, np.ndarray]:
    """F(z) and its density f(z)."""
    if link == "logit":
        f = special.expit(z)
        return f, f * (1.0 - f)
    return special.ndtr(z), np.exp(-0.5 * z * z) / np.sqrt(2.0 * np.pi)


def probability(w: np.ndarray, pse: np.ndarray, slope: np.ndarray, lapse: np.ndarray | float,
                link: Link = "logit") -> np.ndarray:
    """P("encodes") at weights w for observers (broadcast): λ/2 + (1 − λ) F(β (w − PSE))."""
    return lapse / 2 + (1 - lapse) * _cdf(slope * (w - pse), link)[0]


@dataclasses.dataclass(frozen=True)
class ObserverFits:
    """Per observer (arrays (O,)): the estimates, their standard errors, 95 % Wald intervals ((O, 2)) and whether
    the fit converged (an observer whose answers jump from none to all between two levels has no finite slope:
    its slope stops at the box's bound, 1000 per unit weight, and it is marked not converged)."""

    pse: np.ndarray
    slope: np.ndarray
    lapse: np.ndarray
    pse_se: np.ndarray
    pse_ci: np.ndarray
    slope_ci: np.ndarray
    lapse_ci: np.ndarray
    converged: np.ndarray

    def rows(self, part: slice) -> ObserverFits:
        """The fits of some observers (one study's, of many fitted at once)."""
        return ObserverFits(*(getattr(self, f.name)[part] for f in dataclasses.fields(self)))


def _unpack(theta: np.ndarray, n_obs: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    t = theta.reshape(n_obs, 3)
    return t[:, 0:1], np.exp(t[:, 1:2]), LAPSE_MAX * special.expit(t[:, 2:3])


def _nll_grad(theta: np.ndarray, w: np.ndarray, yes: np.ndarray, n: np.ndarray, link: Link) -> tuple[
        np.ndarray, np.ndarray]:
    """Each observer's negative log-likelihood (O,) and its gradient (O, 3) in θ = (PSE, log β,
    logit(λ / LAPSE_MAX))."""
    pse, beta, lam = _unpack(theta, yes.shape[0])
    z = beta * (w - pse)
    big_f, f = _cdf(z, link)
    p = np.clip(lam / 2 + (1 - lam) * big_f, 1e-12, 1 - 1e-12)
    nll = -np.sum(yes * np.log(p) + (n - yes) * np.log1p(-p), axis=1)
    dp = -(yes / p - (n - yes) / (1 - p))  # d nll / d p
    dz = dp * (1 - lam) * f
    grad = np.stack([(dz * -beta).sum(1), (dz * z).sum(1),
                     (dp * (0.5 - big_f)).sum(1) * (lam * (1 - lam / LAPSE_MAX))[:, 0]], axis=1)
    return nll, grad


def _hessians(theta: np.ndarray, w: np.ndarray, yes: np.ndarray, n: np.ndarray, link: Link) -> np.ndarray:
    """(O, 3, 3) each observer's Hessian, by central differences of the analytic gradient (the observers are
    independent: one perturbation of parameter j gives every observer's column j)."""
    h = np.zeros((len(theta), 3, 3))
    for j in range(3):
        e = np.zeros_like(theta)
        e[:, j] = _STEP
        h[:, :, j] = (_nll_grad(theta + e, w, yes, n, link)[1] - _nll_grad(theta - e, w, yes, n, link)[1]) / (2 * _STEP)
    return 0.5 * (h + np.transpose(h, (0, 2, 1)))


_STEP = 1e-5
_LOW = np.array([-np.inf, np.log(1e-2), -12.0])
_HIGH = np.array([np.inf, np.log(1e3), 12.0])


def _start(w: np.ndarray, yes: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Starting θ (O, 3): the PSE where a line through the observed rates crosses ½, β = 4 / span, λ = 2 %."""
    rate = (yes + 0.5) / (n + 1.0)
    span = float(np.ptp(w)) or 1.0
    slope, intercept = np.polyfit(w, rate.T, 1)
    with np.errstate(divide="ignore", invalid="ignore"):
        pse = np.where(slope > 1e-6, (0.5 - intercept) / slope, w.mean())
    pse = np.clip(pse, w.min() - span, w.max() + span)
    return np.column_stack([pse, np.full(len(pse), np.log(4.0 / span)),
                            np.full(len(pse), special.logit(0.02 / LAPSE_MAX))])


def _minimise(theta: np.ndarray, w: np.ndarray, yes: np.ndarray, n: np.ndarray, link: Link) -> tuple[
        np.ndarray, np.ndarray]:
    """Every observer's maximum-likelihood θ at once: damped Newton (Levenberg–Marquardt damping, a step kept only
    where it lowers that observer's likelihood), θ held in its box; and which observers converged."""
    span = float(np.ptp(w))
    low, high = _LOW.copy(), _HIGH.copy()
    low[0], high[0] = w.min() - 2 * span, w.max() + 2 * span
    f, g = _nll_grad(theta, w, yes, n, link)
    mu = np.full(len(theta), 1e-3)
    done = np.zeros(len(theta), bool)
    for _ in range(_MAX_ITER):
        h = _hessians(theta, w, yes, n, link) + mu[:, None, None] * np.eye(3)
        step = -np.linalg.solve(h, g[..., None])[..., 0]
        new = np.clip(theta + step, low, high)
        f_new, g_new = _nll_grad(new, w, yes, n, link)
        better = np.isfinite(f_new) & (f_new <= f) & ~done
        moved = np.abs(new - theta).max(1)
        done |= better & ((f - f_new < 1e-10 * (1 + np.abs(f))) | (moved < 1e-9))
        theta[better], f[better], g[better] = new[better], f_new[better], g_new[better]
        mu = np.where(better, np.maximum(mu / 3, 1e-9), mu * 4)
        done |= mu > 1e8  # no step lowers the likelihood: a (boundary) minimum
        if done.all():
            break
    return theta, done


_MAX_ITER = 200


def fit_observers(w: np.ndarray, yes: np.ndarray, n: np.ndarray, *, link: Link = "logit") -> ObserverFits:
    """Fit every observer's psychometric function (the module docstring).

    Args:
        w: (L,) the levels' weights.
        yes: (O, L) "encodes" answers per observer and level.
        n: (O, L) answers per observer and level.
        link: "logit" or "probit".
    """
    w, yes, n = np.asarray(w, float), np.asarray(yes, float), np.asarray(n, float)
    if yes.ndim != 2 or yes.shape != n.shape or yes.shape[1] != len(w) or len(np.unique(w)) < 2:
        raise InputError("a psychometric fit needs answers at two levels or more for every observer")
    theta, done = _minimise(_start(w, yes, n), w, yes, n, link)
    cov = _covariances(_hessians(theta, w, yes, n, link), theta)
    pse, beta, lam = (a[:, 0] for a in _unpack(theta, len(theta)))
    se = np.sqrt(np.diagonal(cov, axis1=1, axis2=2))
    pse_ci = np.column_stack([pse - _Z * se[:, 0], pse + _Z * se[:, 0]])
    log_b = np.log(beta)
    with np.errstate(over="ignore"):  # an infinite standard error gives an interval to infinity
        slope_ci = np.exp(np.column_stack([log_b - _Z * se[:, 1], log_b + _Z * se[:, 1]]))
    t = theta[:, 2]
    lapse_ci = LAPSE_MAX * special.expit(np.column_stack([t - _Z * se[:, 2], t + _Z * se[:, 2]]))
    return ObserverFits(pse, beta, lam, se[:, 0], pse_ci, slope_ci, lapse_ci, done)


def _covariances(h: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """(O, 3, 3) inverse observed information per observer; a parameter at a bound of its box (the lapse at 0 or
    LAPSE_MAX, a flat slope) carries no curvature and is left out, its variance then infinite."""
    cov = np.full(h.shape, np.inf)
    at_bound = (np.abs(theta[:, 2]) >= _HIGH[2] - 1e-6) | (h[:, 2, 2] <= 1e-8 * np.abs(h[:, 0, 0]))
    for keep, rows in (([0, 1, 2], ~at_bound), ([0, 1], at_bound)):
        block = h[rows][:, keep][:, :, keep]
        ok = np.all(np.linalg.eigvalsh(block) > 0, axis=1) if len(block) else np.zeros(0, bool)
        sub = np.full(block.shape, np.inf)
        sub[ok] = np.linalg.inv(block[ok])
        idx = np.flatnonzero(rows)
        for k, i in enumerate(idx):
            cov[i][np.ix_(keep, keep)] = sub[k]
    return cov


def random_effects(eff: np.ndarray, se: np.ndarray) -> dict[str, Any]:
    """The random-effects mean of estimates seen with their standard errors: statsmodels' ``combine_effects``
    (Paule–Mandel τ², a t interval on k − 1 degrees of freedom): ``mean``, ``se``, ``ci``, ``sd`` (τ), ``df``."""
    from statsmodels.stats.meta_analysis import combine_effects

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # per-estimate intervals use the normal: only the pooled one matters
        r = combine_effects(eff, se**2, method_re="iterated", use_t=True)
        row = r.summary_frame().loc["random effect"]
    return {"mean": float(row["eff"]), "se": float(row["sd_eff"]), "ci": [float(row["ci_low"]), float(row["ci_upp"])],
            "sd": float(np.sqrt(r.tau2)), "df": int(r.df_resid)}


def mixed_model(fits: ObserverFits) -> dict[str, Any] | None:
    """The population's PSE and slope with random PSE and slope over observers: PSE_o ~ N(μ, τ²) (log β_o alike),
    each observer's estimate seen with its own standard error, fitted by statsmodels' random-effects meta-analysis
    (``combine_effects``, Paule–Mandel τ², a t interval on k − 1 degrees of freedom; ``pse_se`` the standard error
    of ``pse``). None with fewer than 2 observers whose fit has an interval."""
    cov_ok = np.isfinite(fits.pse_se) & (fits.pse_se > 0)
    log_b = np.log(fits.slope)
    with np.errstate(divide="ignore", invalid="ignore"):
        log_b_se = (np.log(fits.slope_ci[:, 1]) - np.log(fits.slope_ci[:, 0])) / (2 * _Z)
    ok = cov_ok & np.isfinite(log_b_se) & (log_b_se > 0)
    if ok.sum() < 2:
        return None
    out: dict[str, Any] = {"n_observers": int(ok.sum()), "n_left_out": int((~ok).sum())}
    for name, eff, se in (("pse", fits.pse, fits.pse_se), ("log_slope", log_b, log_b_se)):
        r = random_effects(eff[ok], se[ok])
        out[name], out[f"{name}_ci"], out[f"{name}_sd"], out[f"{name}_se"] = r["mean"], r["ci"], r["sd"], r["se"]
    out["slope"] = float(np.exp(out.pop("log_slope")))
    out["slope_ci"] = [float(np.exp(v)) for v in out.pop("log_slope_ci")]
    out["slope_sd_log"] = out.pop("log_slope_sd")
    out["slope_se_log"] = out.pop("log_slope_se")
    out["pse_sd"] = out.pop("pse_sd")
    out["method"] = ("random PSE and log slope over observers: PSE_o ~ N(pse, pse_sd^2), each fitted PSE seen with "
                     "its Wald standard error; statsmodels.stats.meta_analysis.combine_effects (Paule-Mandel tau^2, "
                     "t interval, k - 1 df); the same for log slope. Trials enter each observer's fit as repetitions")
    return out
