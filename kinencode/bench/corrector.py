"""Benchmarks of the corrector: how long training takes to meet the usable target."""

from __future__ import annotations

import dataclasses

from kinencode.bench.records import Record, record
from kinencode.corrector import CorrectorConfig, train_corrector
from kinencode.model.bundle import Bundle
from kinencode.model.plausibility import HumanRanges
from kinencode.model.train import SMOOTH_TRAINING, USABLE_TARGET, selection_trials
from kinencode.trials import TrialSet

__all__ = ["bench_corrector", "run"]


def bench_corrector(bundle: Bundle, study: TrialSet, *, e_des: int = 1,
                    config: CorrectorConfig | None = None) -> list[Record]:
    """``corrector.train_to_target`` [s]: the smooth corrector trained as the bundle trains it (its snapshots chosen
    on the bundle's select split, on the training trials under the paper's protocol), and the seconds until the
    selected policy first meets the usable target on those trials (NaN: never met).

    It replaces ``corrector.train_to_sigma``: the paper's σ says nothing here, as a random policy's moving average
    already exceeded it on the earlier embedded study. The per-sample cost of a corrected stream is in
    ``online.corrector.*``.
    """
    base = config or dataclasses.replace(CorrectorConfig(), **SMOOTH_TRAINING)
    cfg = dataclasses.replace(base, usable_target=USABLE_TARGET[e_des])
    train_ids = set(bundle.train_ids)  # the training trials' own human ranges, as train_bundle takes them
    ranges = HumanRanges.from_trials(study.subset([k for k, t in enumerate(study) if t.id in train_ids]))
    not_encoding, encoding = bundle.sets(e_des)
    select_trials = (None if bundle.split["protocol"] == "paper"
                     else selection_trials(study, bundle.select_ids, e_des, not_encoding.shape[1]))
    _, history = train_corrector(bundle.tables[e_des], not_encoding, encoding, dt=bundle.dt, encoder=bundle.encoder,
                                 config=cfg, progress=False, smooth=True, ranges=ranges, select_trials=select_trials)
    summary = history.summary()
    seconds = summary["seconds_to_target"]
    return [record("corrector.train_to_target", float("nan") if seconds is None else seconds, "s",
                   usable_target=cfg.usable_target, met=seconds is not None,
                   selected_usable_rate=summary.get("selected_usable_rate"),
                   selected_constant_gain=summary.get("selected_constant_gain"), episodes_run=summary["episodes_run"],
                   seconds_total=summary["seconds"], e_des=e_des)]


def run(bundle: Bundle, study: TrialSet, repeats: int, quick: bool) -> list[Record]:
    """The ``corrector`` group."""
    config = dataclasses.replace(CorrectorConfig(), **SMOOTH_TRAINING)
    return bench_corrector(bundle, study, config=dataclasses.replace(config, episodes=32, select_every=32) if quick
                           else config)
