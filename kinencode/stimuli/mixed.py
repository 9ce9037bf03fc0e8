"""Mixed models of the answers with crossed random effects (observers and stimuli), fitted by statsmodels.

Both use ``statsmodels.genmod.bayes_mixed_glm.BinomialBayesMixedGLM`` with its variational Bayes fit (``fit_vb``;
random effects independent Gaussians, log-normal priors on their standard deviations, ``vcp_p`` = 0.5 as statsmodels
recommends for binomial data). statsmodels fits these crossed models with the logit link only (its Laplace fit
``fit_map`` takes other links but collapses the variance components toward 0), so:

- :func:`signal_model`: logit P("encodes") = β0 + β1 x + a_o + b_o x + u_s, x = +½ for the signal (altered),
  −½ for the noise (controls); a_o, b_o per observer, u_s per stimulus. β1 on the probit scale, β1 / 1.702 (the
  logistic-to-normal scale factor), is d′ at a typical observer and stimulus; the interval is β1's posterior
  mean ± 1.96 posterior sd, scaled alike.
- :func:`slope_model`: logit P("encodes") = β0 + β1 ε̂ + a_o + b_o ε̂ + u_s, the slope on ε̂ β1 (logit, like the
  pooled slope).

Variational Bayes underestimates posterior spread; the coverage of these intervals is not what docs/perception_study.md
measured (that is the crossed interval of :mod:`kinencode.stimuli.sdt`).
"""

from __future__ import annotations

import warnings

import numpy as np
import scipy.sparse as sp

__all__ = ["LOGIT_TO_PROBIT", "signal_model", "slope_model"]

LOGIT_TO_PROBIT = 1.702
"""A logistic coefficient over this is the probit one (σ(1.702 z) ≈ Φ(z) within 0.01)."""


def _fit(y: np.ndarray, x: np.ndarray, seed: int) -> tuple[float, float] | None:
    """(posterior mean, sd) of β1 in logit = β0 + β1 x + (1 + x | observer) + (1 | stimulus); None if it cannot fit."""
    from statsmodels.genmod.bayes_mixed_glm import BinomialBayesMixedGLM

    R, C = y.shape
    o, s = np.nonzero(np.isfinite(y))
    endog = y[o, s]
    if len(np.unique(endog)) < 2 or R < 2:
        return None
    xs = x[s]
    n = len(o)
    rows = np.arange(n)
    exog_vc = sp.hstack([sp.csr_matrix((np.ones(n), (rows, o)), (n, R)), sp.csr_matrix((xs, (rows, o)), (n, R)),
                         sp.csr_matrix((np.ones(n), (rows, s)), (n, C))]).tocsr()
    ident = np.r_[np.zeros(R), np.ones(R), np.full(C, 2)].astype(int)
    model = BinomialBayesMixedGLM(endog, np.column_stack([np.ones(n), xs]), exog_vc, ident, vcp_p=0.5,
                                  fep_names=["intercept", "x"],
                                  vcp_names=["observer", "observer:x", "stimulus"])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # convergence warnings: the fit's result is reported as it is
        fit = model.fit_vb(rng=np.random.default_rng(seed))
    return float(fit.fe_mean[1]), float(fit.fe_sd[1])


def signal_model(y: np.ndarray, signal: np.ndarray, *, seed: int = 0) -> dict | None:
    """d′ of the probit-scaled signal effect: ``{estimate, ci, method}`` (the module docstring), None if no fit.

    Args:
        y: answers, observers × stimuli (1, 0, NaN where not shown).
        signal: (stimuli,) True for the altered stimuli.
        seed: seeds the fit's starting point.
    """
    got = _fit(y, np.where(signal, 0.5, -0.5), seed)
    if got is None:
        return None
    m, sd = got
    k = LOGIT_TO_PROBIT
    return {"estimate": m / k, "ci": [(m - 1.96 * sd) / k, (m + 1.96 * sd) / k],
            "method": "statsmodels BinomialBayesMixedGLM.fit_vb: logit P(encodes) = b0 + b1 x + (1 + x | observer) + "
                      "(1 | stimulus), x = +1/2 altered, -1/2 control; estimate b1 / 1.702 (probit scale, d'), "
                      "ci (b1 -/+ 1.96 posterior sd) / 1.702"}


def slope_model(y: np.ndarray, eps: np.ndarray, *, seed: int = 0) -> dict | None:
    """The slope on ε̂ (logit): ``{estimate, ci, method}`` (the module docstring), None if no fit."""
    got = _fit(y, np.asarray(eps, float), seed)
    if got is None:
        return None
    m, sd = got
    return {"estimate": m, "ci": [m - 1.96 * sd, m + 1.96 * sd],
            "method": "statsmodels BinomialBayesMixedGLM.fit_vb: logit P(encodes) = b0 + b1 eps + (1 + eps | "
                      "observer) + (1 | stimulus); estimate b1, ci b1 -/+ 1.96 posterior sd"}
