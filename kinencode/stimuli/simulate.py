"""Simulated observers answering a stimulus set, from stated parameters (equal-variance signal detection, probit).

Observer o has a sensitivity d_o ~ N(d′, d_prime_sd) and a criterion c_o ~ N(criterion, criterion_sd); stimulus s a
strength u_s ~ N(0, stimulus_sd). Observer o says "encodes" to stimulus s with probability

    Φ(x_s d_o / 2 − c_o + u_s),  x_s = +1 for an altered stimulus (the signal), −1 for a control,

independently over answers. Two truths follow. The fixed effect of signal in a probit mixed model with random
observer and stimulus effects is d′ itself (``conditional_d_prime``). An observer's hit and false-alarm rates over
the population of stimuli are Φ((±d_o / 2 − c_o) / √(1 + stimulus_sd²)), so the mean over observers of their d′
(what ``d_prime_mean`` estimates) is d′ / √(1 + stimulus_sd²) (``true_d_prime``). Pooling the counts over observers
whose criteria differ gives less than either.
"""

from __future__ import annotations

import csv
import dataclasses
from collections.abc import Mapping
from pathlib import Path

import numpy as np
from scipy.special import ndtr

from kinencode.errors import InputError
from kinencode.io.atomic import atomic_write
from kinencode.stimuli.readout import Response, StimulusInfo

__all__ = ["PsychometricObservers", "SimulatedObservers", "simulate", "simulate_continuum", "write_responses"]


@dataclasses.dataclass(frozen=True)
class SimulatedObservers:
    """The stated parameters of simulated observers (the module docstring's model; probit units).

    Attributes:
        n: How many observers (ids S01, S02, …).
        d_prime: Mean sensitivity d′ at a typical stimulus.
        d_prime_sd: Standard deviation of the observers' d′.
        criterion: Mean criterion c (positive: conservative, fewer "encodes").
        criterion_sd: Standard deviation of the observers' criteria.
        stimulus_sd: Standard deviation of the stimuli's strengths.
        rt_ms: Median response time [ms] (log-normal, 0.25 log-sd).
    """

    n: int = 24
    d_prime: float = 1.5
    d_prime_sd: float = 0.3
    criterion: float = 0.0
    criterion_sd: float = 0.5
    stimulus_sd: float = 0.3
    rt_ms: float = 900.0

    def __post_init__(self) -> None:
        if self.n < 1:
            raise InputError(f"simulate at least 1 observer, got {self.n}")
        if min(self.d_prime_sd, self.criterion_sd, self.stimulus_sd) < 0 or self.rt_ms <= 0:
            raise InputError("standard deviations must not be negative and rt_ms must be positive")

    @property
    def true_d_prime(self) -> float:
        """The mean over observers of d′ over the population of stimuli: d′ / √(1 + stimulus_sd²)."""
        return self.d_prime / float(np.sqrt(1.0 + self.stimulus_sd**2))


def simulate(stimuli: Mapping[str, StimulusInfo], observers: SimulatedObservers, seed: int = 0) -> tuple[
        list[Response], dict]:
    """Every simulated observer's answer to every test stimulus of the set, and the truth they were drawn from.

    Returns:
        (responses, truth): truth holds the parameters, ``true_d_prime``, ``conditional_d_prime`` and each
        observer's d_o and c_o and each stimulus's u_s.
    """
    test = sorted(s for s, info in stimuli.items() if info.phase == "test")
    if not test:
        raise InputError("the stimulus set has no test stimuli to answer")
    rng = np.random.default_rng(seed)
    o = observers
    d = rng.normal(o.d_prime, o.d_prime_sd, o.n)
    c = rng.normal(o.criterion, o.criterion_sd, o.n)
    u = rng.normal(0.0, o.stimulus_sd, len(test))
    x = np.array([1.0 if stimuli[s].condition == "altered" else -1.0 for s in test])
    p = ndtr(x * d[:, None] / 2 - c[:, None] + u)
    yes = rng.random(p.shape) < p
    rt = o.rt_ms * np.exp(rng.normal(0.0, 0.25, p.shape))
    ids = [f"S{k + 1:02d}" for k in range(o.n)]
    responses = [Response(ids[i], s, int(yes[i, j]), round(float(rt[i, j]), 1)) for i in range(o.n)
                 for j, s in enumerate(test)]
    truth = {"parameters": dataclasses.asdict(o), "seed": seed, "true_d_prime": o.true_d_prime,
             "conditional_d_prime": o.d_prime, "observers": {i: {"d_prime": float(a), "criterion": float(b)}
                                                            for i, a, b in zip(ids, d, c)},
             "stimuli": {s: float(v) for s, v in zip(test, u)}}
    return responses, truth


def write_responses(responses: list[Response], path: str | Path) -> Path:
    """Write responses as the tidy form readout reads: observer, stimulus, response, rt_ms (atomically)."""
    path = Path(path)
    with atomic_write(path) as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(["observer", "stimulus", "response", "rt_ms"])
        w.writerows((r.observer, r.stimulus, r.response, repr(r.rt_ms)) for r in responses)
    return path


@dataclasses.dataclass(frozen=True)
class PsychometricObservers:
    """Simulated observers of a continuum (:mod:`kinencode.stimuli.psychometric`'s model): observer o has
    PSE_o ~ N(pse, pse_sd²), slope β_o = slope · exp(N(0, slope_sd²)) [1 / weight], the same lapse rate; each answer
    is "encodes" with P(w) = λ/2 + (1 − λ) F(β_o (w − PSE_o)), independently.

    Attributes:
        n: How many observers (S01, S02, …).
        pse: The population's PSE, in weight units.
        pse_sd: The spread of the observers' PSEs.
        slope: The population's (median) slope.
        slope_sd: The spread of the observers' log slopes.
        lapse: The lapse rate λ (every observer).
        link: "logit" or "probit" (F).
        rt_ms: Median response time [ms] (log-normal, 0.25 log-sd).
    """

    n: int = 20
    pse: float = 0.5
    pse_sd: float = 0.1
    slope: float = 8.0
    slope_sd: float = 0.2
    lapse: float = 0.02
    link: str = "logit"
    rt_ms: float = 900.0

    def __post_init__(self) -> None:
        from kinencode.stimuli.psychometric import LAPSE_MAX

        if self.n < 1:
            raise InputError(f"simulate at least 1 observer, got {self.n}")
        if self.slope <= 0 or min(self.pse_sd, self.slope_sd) < 0:
            raise InputError("the slope must be positive and the standard deviations not negative")
        if not 0 <= self.lapse <= LAPSE_MAX:
            raise InputError(f"the lapse rate must be in [0, {LAPSE_MAX}], got {self.lapse}")
        if self.link not in ("logit", "probit"):
            raise InputError(f"link must be logit or probit, got {self.link!r}")

    def draw(self, weights: np.ndarray, repeats: np.ndarray | int, rng: np.random.Generator,
             studies: int = 1) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``studies`` studies at once: each observer's PSE and slope (studies, n) and "encodes" counts
        (studies, n, L) out of ``repeats`` answers at each weight."""
        from kinencode.stimuli.psychometric import probability

        pse = rng.normal(self.pse, self.pse_sd, (studies, self.n))
        slope = self.slope * np.exp(rng.normal(0.0, self.slope_sd, (studies, self.n)))
        p = probability(np.asarray(weights, float), pse[..., None], slope[..., None], self.lapse, self.link)
        return pse, slope, rng.binomial(np.broadcast_to(repeats, p.shape), p)


def simulate_continuum(stimuli: Mapping[str, StimulusInfo], observers: PsychometricObservers,
                       seed: int = 0) -> tuple[list[Response], dict]:
    """Every simulated observer's answer to every test stimulus of a continuum, and the truth they were drawn from.

    Raises:
        InputError: the set is not a continuum (no test stimulus has a level's weight).
    """
    test = sorted(s for s, i in stimuli.items() if i.phase == "test" and np.isfinite(i.weight))
    if not test:
        raise InputError("the stimulus set is not a continuum (export it with --levels K)")
    rng = np.random.default_rng(seed)
    weights = np.array([stimuli[s].weight for s in test])
    pse, slope, yes = observers.draw(weights, 1, rng)
    rt = observers.rt_ms * np.exp(rng.normal(0.0, 0.25, yes.shape[1:]))
    ids = [f"S{k + 1:02d}" for k in range(observers.n)]
    responses = [Response(ids[i], s, int(yes[0, i, j]), round(float(rt[i, j]), 1)) for i in range(observers.n)
                 for j, s in enumerate(test)]
    truth = {"parameters": dataclasses.asdict(observers), "seed": seed, "pse": observers.pse,
             "slope": observers.slope, "lapse": observers.lapse,
             "observers": {i: {"pse": float(a), "slope": float(b)} for i, a, b in zip(ids, pse[0], slope[0])}}
    return responses, truth
