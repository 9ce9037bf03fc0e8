"""Benchmarks of the streaming alterer (Sec. III-C): latency per sample over the validation trials."""

from __future__ import annotations

import time

import numpy as np

from kinencode.alter.registry import online_alterer
from kinencode.bench.records import Record, record
from kinencode.model.bundle import Bundle
from kinencode.model.evaluate import validation_trials
from kinencode.trials import TrialSet

__all__ = ["run"]


def bench_online(bundle: Bundle, study: TrialSet, *, corrector: bool = False, limit: int | None = None) -> list[Record]:
    """Per-sample latency of the streaming alterer over every validation trial (budget: 10 ms at 100 Hz)."""
    trials, _ = validation_trials(bundle, study, 1)
    trials = list(trials)[:limit] if limit else list(trials)
    lat = []
    for trial in trials:
        alterer = online_alterer(bundle, "online_corrector" if corrector else "online", 1, p_start=trial.position[0])
        for v in trial.velocity:
            t = time.perf_counter()
            alterer.push(v)
            lat.append(time.perf_counter() - t)
    ms = 1e3 * np.array(lat)
    detail = dict(samples=len(ms), trials=len(trials), max_ms=float(ms.max()), budget_ms=10.0, corrector=corrector)
    return [record("online.per_sample_median", float(np.median(ms)), "ms", **detail),
            record("online.per_sample_p99", float(np.percentile(ms, 99)), "ms", **detail)]


def bench_online_corrector(bundle: Bundle, study: TrialSet, *, smooth: bool = True, eps_every: int = 10,
                           limit: int | None = None) -> list[Record]:
    """The per-sample path as a user runs it: the alterer with the corrector, and ε̂ of the signal so far.

    ``smooth``: the smooth scheme with its graded corrector, what `kinencode live run` runs by default (records
    ``online.corrector.*``); otherwise the paper's scheme with eq. (16)'s DQN (``online.corrector.paper.*``).

    As in the live path, ε̂ of the altered signal so far is evaluated every ``eps_every`` samples after the sample
    went out (off the latency path); the records time ``push`` alone, every sample and the decision samples (where
    the policy acts) apart, and the detail gives the ε̂ call's own cost.
    """
    prefix = "online.corrector" if smooth else "online.corrector.paper"
    scheme = "smooth" if smooth else "paper"
    method = "online_smooth_corrector" if smooth else "online_corrector"
    if 1 not in bundle.correctors[scheme]:
        return [record(f"{prefix}.per_sample_p99", float("nan"), "ms", skipped=f"the bundle has no {scheme} corrector")]
    trials, _ = validation_trials(bundle, study, 1)
    trials = list(trials)[:limit] if limit else list(trials)
    push, decision, eps_call = [], [], []
    for trial in trials:
        alterer = online_alterer(bundle, method, 1, p_start=trial.position[0])
        on = alterer.config
        for k, v in enumerate(trial.velocity):
            t = time.perf_counter()
            alterer.push(v)
            elapsed = time.perf_counter() - t
            push.append(elapsed)
            if k + 1 >= on.t0 and (k + 1 - on.t0) % on.delta_t == 0:  # push() took a decision for the next sample
                decision.append(elapsed)
            if (k + 1) % eps_every == 0:
                t = time.perf_counter()
                alterer.eps_so_far()
                eps_call.append(time.perf_counter() - t)
    ms, dec, eps = (1e3 * np.array(x) for x in (push, decision, eps_call))
    target = {"target_ms": 0.05} if smooth else {}  # the smooth scheme is what `live run` runs by default
    detail = dict(samples=len(ms), decisions=len(dec), trials=len(trials), scheme=scheme, max_ms=float(ms.max()),
                  eps_every=eps_every, eps_call_median_ms=float(np.median(eps)),
                  eps_call_p99_ms=float(np.percentile(eps, 99)))
    return [record(f"{prefix}.per_sample_median", float(np.median(ms)), "ms", **detail),
            record(f"{prefix}.per_sample_p99", float(np.percentile(ms, 99)), "ms", **detail, **target,
                   times="push() of every sample, the decision samples among them"),
            record(f"{prefix}.decision_p99", float(np.percentile(dec, 99)), "ms", **detail, **target,
                   times="push() of the samples where the corrector decides (T0, then every ΔT) alone")]


def run(bundle: Bundle, study: TrialSet, repeats: int, quick: bool) -> list[Record]:
    """The ``online`` group: without and with the corrector."""
    limit = 10 if quick else None
    return (bench_online(bundle, study, limit=limit) + bench_online_corrector(bundle, study, limit=limit)
            + bench_online_corrector(bundle, study, smooth=False, limit=limit))
