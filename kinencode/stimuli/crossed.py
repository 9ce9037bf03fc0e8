"""A continuum's psychometric model over observers and stimuli: random PSE and slope over observers, and a random
shift of the PSE per stimulus (a trial, shown at every level of the continuum).

The model: observer o answers "encodes" to trial s at weight w with probability

    P = λ_o / 2 + (1 − λ_o) F(β_o (w − PSE_o − v_s)),

PSE_o ~ N(μ, τ²), log β_o ~ N(log β, τ_β²) over observers and v_s ~ N(0, σ²) over trials: a trial whose altered
movement reads as fearful sooner than the others has a negative shift, the same for every observer. The answers are
independent given these.

It is fitted in three stages, each with a maintained library:

1. Observers: each observer's psychometric function over all the trials
   (:func:`kinencode.stimuli.psychometric.fit_observers`) and the population's PSE μ̂ over them (``mixed_model``,
   statsmodels' ``combine_effects``), with s_o, the standard error of μ̂ with these trials.
2. Trials, within observers: statsmodels' logistic GLM of every answer with an intercept per observer, a slope in w
   common to all and an effect per trial, logit P = α_o + b w + γ_s, so that whatever an observer brings to every
   trial (its own PSE) stays in α_o. Trial s's shift of the PSE is v_s = −(γ_s − mean γ) / b (Σ_s v_s = 0: a
   shift is relative to the study's mean trial), its standard error by the delta method from the GLM's covariance
   clustered by observer (statsmodels' ``cov_type="cluster"``, robust to how observers' slopes and lapses differ
   from the GLM's), its interval t on O − 1 degrees of freedom. Observers whose answers are all alike say nothing
   of the trials and are left out of this stage.
3. The trials' spread and the population PSE's interval. statsmodels' ``combine_effects`` on the shifts and their
   standard errors gives σ̂. The study's trials are a sample of the trials that could have been shown: their mean
   shift, in every observer's PSE, varies from sample to sample with variance σ² / S, which a model over observers
   alone misses. So Var μ̂ = s_o² + σ̂² / S, with a t interval on the Welch–Satterthwaite degrees of freedom of the
   two terms (O − 1 and S − 1 of their own). With σ̂ = 0 it is the observers-only interval.

Why these stages (tried in simulated studies of 20 observers, 7 levels, trials' sd 0.1): statsmodels'
``BinomialBayesMixedGLM`` (crossed random effects by variational Bayes) covered the PSE in 3 of 10 studies
(:mod:`kinencode.stimuli.psychometric`); each trial's shift by maximum likelihood with every observer's own fitted
function held was biased toward 0 with few trials (each observer's fit follows its own answers to the trial: the
estimates regressed on the truth with slope 0.70 for 5 trials) and its intervals covered the shifts in 0.53 of the
cases for 5 trials; a joint maximum likelihood of every observer's parameters and every shift took 8 s of CPU per
study of 20 trials. The GLM of stage 2: slope 0.99 and coverage 0.957 with 5 trials, 1.00 and 0.949 with 20.
Stimulus effects on the slope are not modelled. tests/test_readout.py measures the coverage; docs/continua.md
gives the figures.
"""

from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np
from scipy.stats import t as student_t

from kinencode.stimuli import psychometric

__all__ = ["METHOD", "TrialShifts", "crossed_model", "trial_shifts"]


@dataclasses.dataclass(frozen=True)
class TrialShifts:
    """One study's trials (the module docstring's stage 2).

    Attributes:
        shift: (S,) each trial's shift of the PSE v_s (Σ = 0), in weight units.
        shift_se: (S,) its standard error, clustered by observer (inf: the GLM found no finite effect, every answer
            to the trial alike).
        slope: The GLM's slope b common to all observers [1 / weight] (logit scale).
        n_observers: The observers whose answers measured the shifts (the clusters: O − 1 degrees of freedom).
    """

    shift: np.ndarray
    shift_se: np.ndarray
    slope: float
    n_observers: int


def trial_shifts(w: np.ndarray, yes: np.ndarray, n: np.ndarray) -> TrialShifts | None:
    """Each trial's shift of the PSE within observers (the module docstring's stage 2).

    Args:
        w: (K,) the levels' weights.
        yes: (O, S, K) "encodes" answers per observer, trial and level.
        n: (O, S, K) answers per cell (0 where not shown).

    Returns:
        None with fewer than 2 observers whose answers differ, fewer than 2 trials or levels, or a GLM that does not
        converge to a finite positive slope.
    """
    import statsmodels.api as sm

    w, yes, n = (np.asarray(a, float) for a in (w, yes, n))
    mixed = (yes.sum((1, 2)) > 0) & (yes.sum((1, 2)) < n.sum((1, 2)))
    yes, n = yes[mixed], n[mixed]
    n_obs, n_trials, n_levels = yes.shape
    if n_obs < 2 or n_trials < 2 or len(np.unique(w)) < 2:
        return None
    o, s, k = (a.ravel() for a in np.meshgrid(np.arange(n_obs), np.arange(n_trials), np.arange(n_levels),
                                              indexing="ij"))
    shown = n.ravel() > 0
    o, s, k = o[shown], s[shown], k[shown]
    exog = np.column_stack([w[k], o[:, None] == np.arange(n_obs), s[:, None] == np.arange(1, n_trials)]).astype(float)
    endog = np.column_stack([yes.ravel()[shown], (n - yes).ravel()[shown]])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # separation shows as an effect without a finite standard error
        fit = sm.GLM(endog, exog, family=sm.families.Binomial()).fit(cov_type="cluster", cov_kwds={"groups": o})
    slope = float(fit.params[0])
    if not (fit.converged and np.isfinite(slope) and slope > 0):
        return None
    index = np.r_[0, 1 + n_obs + np.arange(n_trials - 1)]
    centre = np.eye(n_trials) - 1.0 / n_trials
    effect = centre @ np.r_[0.0, fit.params[index[1:]]]
    jac = np.column_stack([effect / slope**2, -centre[:, 1:] / slope])  # d shift / d (slope, γ_2 … γ_S)
    var = np.einsum("si,ij,sj->s", jac, np.asarray(fit.cov_params())[np.ix_(index, index)], jac)
    se = np.where(np.isfinite(var) & (var > 0) & (np.abs(effect / slope) < 2 * np.ptp(w)), np.sqrt(np.abs(var)),
                  np.inf)
    return TrialShifts(-effect / slope, se, slope, n_obs)


METHOD = ("P = lapse_o/2 + (1 - lapse_o) F(slope_o (w - pse_o - shift_s)): each observer's pse, slope, lapse over "
          "all the trials (psychometric.fit_observers), pse_o ~ N(pse, pse_sd^2) and log slope by combine_effects "
          "as mixed_model; each trial's shift from a logistic GLM within observers (an intercept per observer, a "
          "common slope b, an effect g_s per trial: shift_s = -(g_s - mean g) / b, sum 0), its standard error "
          "clustered by observer (delta method; t, n_observers - 1 df); shift_s ~ N(0, stimulus_sd^2) by "
          "combine_effects over trials; the pse interval adds stimulus_sd^2 / n_stimuli to its variance (t, "
          "Welch-Satterthwaite df) (kinencode.stimuli.crossed)")
"""What the report says of the model."""


def crossed_model(observers: psychometric.ObserverFits, shifts: TrialShifts | None, trials: Sequence[str],
                  level: float = 0.95) -> dict[str, Any] | None:
    """The population's PSE and slope over observers and trials (the module docstring's stage 3) and each trial's
    shift of the PSE with its 95 % interval (``stimuli``: ``{trial, shift, shift_se, shift_ci}``). None without
    shifts, with fewer than 2 observers whose fit has an interval or fewer than 2 trials whose shift has one.

    Args:
        observers: Every observer's fit over all the trials (stage 1).
        shifts: The trials' shifts (:func:`trial_shifts`).
        trials: The trials' ids, in the order of ``shifts.shift``.
        level: The population PSE interval's coverage.
    """
    population = psychometric.mixed_model(observers)
    ok = np.zeros(0, bool) if shifts is None else np.isfinite(shifts.shift_se)
    if population is None or shifts is None or ok.sum() < 2:
        return None
    spread = psychometric.random_effects(shifts.shift[ok], shifts.shift_se[ok])
    n_trials = int(ok.sum())
    a, b = population["pse_se"] ** 2, spread["sd"] ** 2 / n_trials
    df = (a + b) ** 2 / (a**2 / (population["n_observers"] - 1) + b**2 / (n_trials - 1))
    se = float(np.sqrt(a + b))
    q = float(student_t.ppf(0.5 + level / 2, df))
    q_shift = float(student_t.ppf(0.975, shifts.n_observers - 1))
    listed = [{"trial": name, "shift": float(v), "shift_se": float(c) if good else None,
               "shift_ci": [float(v - q_shift * c), float(v + q_shift * c)] if good else None}
              for name, v, c, good in zip(trials, shifts.shift, shifts.shift_se, ok)]
    pse = population["pse"]
    return {"pse": pse, "pse_ci": [pse - q * se, pse + q * se], "pse_se": se, "df": float(df),
            "se_observers": float(np.sqrt(a)), "se_stimuli": float(np.sqrt(b)),
            "pse_ci_observers_only": population["pse_ci"], "pse_sd": population["pse_sd"],
            "stimulus_sd": spread["sd"], "slope": population["slope"], "slope_ci": population["slope_ci"],
            "slope_sd_log": population["slope_sd_log"], "n_observers": population["n_observers"],
            "n_left_out": population["n_left_out"], "n_stimuli": n_trials, "n_observers_for_shifts":
            shifts.n_observers, "glm_slope": shifts.slope, "stimuli": listed, "method": METHOD}
