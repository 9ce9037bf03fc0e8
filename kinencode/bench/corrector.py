"""Benchmarks of the corrector (Sec. IV): training time, and the policy's cost per online sample."""

from __future__ import annotations

import time

import numpy as np

from kinencode import signals
from kinencode.bench.records import Record, record
from kinencode.bundle import Bundle
from kinencode.corrector import CorrectorConfig, train_corrector
from kinencode.online import OnlineAlterer
from kinencode.trials import TrialSet

__all__ = ["bench_corrector", "run"]


def bench_corrector(bundle: Bundle, *, e_des: int = 1, config: CorrectorConfig = CorrectorConfig(),
                    repeats: int = 3, n_trials: int = 20) -> list[Record]:
    """`kinencode bench` records: training time to σ [s], and the policy's added latency per online sample [ms].

    The latency is measured side by side: the same D_¬e trials streamed through the online alterer without and
    with the trained policy, interleaved, ``repeats`` times; the record is the difference of the per-sample medians
    (the policy acts only every ΔT samples, so the detail also gives the median of the decision samples alone and
    of one ``Policy.act`` call).
    """
    not_encoding, encoding = bundle.sets(e_des)
    policy, history = train_corrector(bundle.tables[e_des], not_encoding, encoding, dt=bundle.dt,
                                      encoder=bundle.encoder, config=config, progress=False)
    records = [record("corrector.train_to_sigma", float("nan") if history.seconds_to_sigma is None else
                      history.seconds_to_sigma, "s", episode=history.episode_reached_sigma,
                      episodes_run=len(history.returns), seconds_total=history.seconds, n_envs=config.n_envs)]
    trials = not_encoding[: n_trials]
    lengths = signals.signal_length(trials)
    plain: list[float] = []
    with_policy: list[float] = []
    decisions: list[float] = []
    on = config.online
    for _ in range(repeats):
        for v, n in zip(trials, lengths):
            for corrector, sink in ((None, plain), (policy, with_policy)):
                alterer = OnlineAlterer(bundle.tables[e_des], not_encoding, encoding, dt=bundle.dt, config=on,
                                        corrector=corrector)
                for t in range(int(n)):
                    t_start = time.perf_counter()
                    alterer.push(v[t])
                    elapsed = time.perf_counter() - t_start
                    sink.append(elapsed)
                    if corrector is not None and t + 1 >= on.t0 and (t + 1 - on.t0) % on.delta_t == 0:
                        decisions.append(elapsed)
    act_times = []
    z = np.zeros(3)
    for _ in range(2000):
        t_start = time.perf_counter()
        policy.act(0, z, z, z, z)
        act_times.append(time.perf_counter() - t_start)
    ms = 1e3
    base, withp = float(np.median(plain)) * ms, float(np.median(with_policy)) * ms
    added = withp - base
    records.append(record("corrector.policy_per_sample", added, "ms", baseline="online.per_sample_median",
                          ratio=base / added if added > 0 else None, median_without_ms=base, median_with_ms=withp,
                          n_samples=len(plain), decision_sample_median_ms=float(np.median(decisions)) * ms,
                          act_median_ms=float(np.median(act_times)) * ms,
                          act_p99_ms=float(np.percentile(act_times, 99)) * ms))
    return records


def run(bundle: Bundle, study: TrialSet, repeats: int, quick: bool) -> list[Record]:
    """The ``corrector`` group."""
    import dataclasses

    config = CorrectorConfig()
    return bench_corrector(bundle, config=dataclasses.replace(config, episodes=48, select_every=48) if quick else config,
                           repeats=1 if quick else 3)
