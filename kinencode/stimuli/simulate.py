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
    ids, responses = _responses(yes, test, o.rt_ms, rng)
    truth = {"parameters": dataclasses.asdict(o), "seed": seed, "true_d_prime": o.true_d_prime,
             "conditional_d_prime": o.d_prime, "observers": {i: {"d_prime": float(a), "criterion": float(b)}
                                                            for i, a, b in zip(ids, d, c)},
             "stimuli": {s: float(v) for s, v in zip(test, u)}}
    return responses, truth


def _responses(yes: np.ndarray, stimuli: list[str], rt_ms: float, rng: np.random.Generator) -> tuple[
        list[str], list[Response]]:
    """The observers' ids (S01, S02, …) and their answers ``yes`` (observers × stimuli), each with a response
    time drawn log-normal about ``rt_ms`` (0.25 log-sd)."""
    rt = rt_ms * np.exp(rng.normal(0.0, 0.25, yes.shape))
    ids = [f"S{k + 1:02d}" for k in range(len(yes))]
    return ids, [Response(ids[i], s, int(yes[i, j]), round(float(rt[i, j]), 1)) for i in range(len(yes))
                 for j, s in enumerate(stimuli)]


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
    """Simulated observers of a continuum (:mod:`kinencode.stimuli.crossed`'s model): observer o has
    PSE_o ~ N(pse, pse_sd²), slope β_o = slope · exp(N(0, slope_sd²)) [1 / weight], the same lapse rate; stimulus
    (trial) s shifts every observer's PSE by v_s ~ N(0, stimulus_sd²); each answer is "encodes" with
    P(w) = λ/2 + (1 − λ) F(β_o (w − PSE_o − v_s)), independently.

    Attributes:
        n: How many observers (S01, S02, …).
        pse: The population's PSE at a typical stimulus, in weight units.
        pse_sd: The spread of the observers' PSEs.
        slope: The population's (median) slope.
        slope_sd: The spread of the observers' log slopes.
        lapse: The lapse rate λ (every observer).
        link: "logit" or "probit" (F).
        rt_ms: Median response time [ms] (log-normal, 0.25 log-sd).
        stimulus_sd: The spread of the stimuli's shifts of the PSE (0: every trial alike).
    """

    n: int = 20
    pse: float = 0.5
    pse_sd: float = 0.1
    slope: float = 8.0
    slope_sd: float = 0.2
    lapse: float = 0.02
    link: str = "logit"
    rt_ms: float = 900.0
    stimulus_sd: float = 0.0

    def __post_init__(self) -> None:
        from kinencode.stimuli.psychometric import LAPSE_MAX

        if self.n < 1:
            raise InputError(f"simulate at least 1 observer, got {self.n}")
        if self.slope <= 0 or min(self.pse_sd, self.slope_sd, self.stimulus_sd) < 0:
            raise InputError("the slope must be positive and the standard deviations not negative")
        if not 0 <= self.lapse <= LAPSE_MAX:
            raise InputError(f"the lapse rate must be in [0, {LAPSE_MAX}], got {self.lapse}")
        if self.link not in ("logit", "probit"):
            raise InputError(f"link must be logit or probit, got {self.link!r}")

    def draw(self, weights: np.ndarray, repeats: np.ndarray | int, rng: np.random.Generator,
             studies: int = 1) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``studies`` studies at once, stimuli alike (``stimulus_sd`` must be 0; :meth:`draw_crossed` shifts
        them): each observer's PSE and slope (studies, n) and "encodes" counts (studies, n, L) out of ``repeats``
        answers at each weight."""
        if self.stimulus_sd:
            raise InputError("draw has no stimuli to shift; draw_crossed simulates stimulus_sd")
        pse, slope, _, yes = self.draw_crossed(weights, None, repeats, rng, studies)
        return pse, slope, yes

    def draw_crossed(self, weights: np.ndarray, stimulus: np.ndarray | None, repeats: np.ndarray | int,
                     rng: np.random.Generator, studies: int = 1) -> tuple[
            np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``studies`` studies at once: each observer's PSE and slope (studies, n), each stimulus's shift
        (studies, S) and "encodes" counts (studies, n, L) out of ``repeats`` answers at each of the L ``weights``,
        column j shown in stimulus ``stimulus[j]`` (an index in 0 … S − 1; None: no stimuli, no shifts)."""
        from kinencode.stimuli.psychometric import probability

        pse = rng.normal(self.pse, self.pse_sd, (studies, self.n))
        slope = self.slope * np.exp(rng.normal(0.0, self.slope_sd, (studies, self.n)))
        w = np.asarray(weights, float)
        shift = np.zeros((studies, 0))
        if stimulus is not None:
            shift = rng.normal(0.0, self.stimulus_sd, (studies, int(np.max(stimulus)) + 1))
            w = w - shift[:, None, np.asarray(stimulus)]
        p = probability(w, pse[..., None], slope[..., None], self.lapse, self.link)
        return pse, slope, shift, rng.binomial(np.broadcast_to(repeats, p.shape), p)


def simulate_continuum(stimuli: Mapping[str, StimulusInfo], observers: PsychometricObservers,
                       seed: int = 0) -> tuple[list[Response], dict]:
    """Every simulated observer's answer to every test stimulus of a continuum, and the truth they were drawn from
    (each stimulus's shift is its trial's; with ``stimulus_sd`` 0 none is drawn).

    Raises:
        InputError: the set is not a continuum (no test stimulus has a level's weight).
    """
    test = sorted(s for s, i in stimuli.items() if i.phase == "test" and np.isfinite(i.weight))
    if not test:
        raise InputError("the stimulus set is not a continuum (export it with --levels K)")
    rng = np.random.default_rng(seed)
    weights = np.array([stimuli[s].weight for s in test])
    trials = sorted({stimuli[s].trial for s in test})
    index = np.array([trials.index(stimuli[s].trial) for s in test]) if observers.stimulus_sd else None
    pse, slope, shift, yes = observers.draw_crossed(weights, index, 1, rng)
    ids, responses = _responses(yes[0], test, observers.rt_ms, rng)
    truth = {"parameters": dataclasses.asdict(observers), "seed": seed, "pse": observers.pse,
             "slope": observers.slope, "lapse": observers.lapse, "stimulus_sd": observers.stimulus_sd,
             "observers": {i: {"pse": float(a), "slope": float(b)} for i, a, b in zip(ids, pse[0], slope[0])},
             "stimuli": {t: float(v) for t, v in zip(trials, shift[0])} if index is not None else {}}
    return responses, truth
