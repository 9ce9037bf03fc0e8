"""The README's reproduction rows on the embedded study, under the paper's protocol: `python docs/paper_row.py`.

For each seed, ε̂ and both w̃ tables are trained as `kinencode train --split paper --seed S --no-control --no-ranking`
trains them (5 random 70/30 splits by trial, the best on its own validation trials kept); then the paper's DQN
corrector (Sec. IV, e_des = 1) is trained on the training trials once per model-selection rule
(`CorrectorConfig.select_by`; `constraint` is the default that `kinencode train` uses), and `online` and
`online_corrector` are scored on the protocol's held-out trials that do not encode, as `kinencode evaluate` scores
them. Prints the Markdown table the README quotes; nothing is typed by hand.

`--split auto` does the same under kinencode's own protocol (docs/method.md §1c), as `kinencode train --seed S`
trains a bundle: each rule's corrector is selected on the select split and scored on the test split
(docs/corrector.md quotes that table).
"""

from __future__ import annotations

import dataclasses
from typing import Literal

import tyro

from kinencode.corrector import CorrectorConfig, train_corrector
from kinencode.defaults import load_study
from kinencode.model.encoder import EncoderConfig
from kinencode.model.evaluate import evaluate
from kinencode.model.train import train_bundle


def _cell(m: dict) -> str:
    return (f"{m['success_rate']:.3f} / {m['success_rate_clipped']:.3f} / {m['final_position_rate']:.3f} / "
            f"{1000 * m['mean_final_distance_m']:.1f} mm")


def main(seeds: tuple[int, ...] = (0, 1, 2), rules: tuple[str, ...] = ("constraint", "joint"),
         split: Literal["paper", "auto"] = "paper") -> None:
    """Train and score the paper's system for each seed and selection rule; print the Markdown table.

    Args:
        seeds: training seeds (the splits, ε̂ and the corrector).
        rules: the corrector's model-selection rules to compare (CorrectorConfig.select_by).
        split: paper: the paper's protocol (the README's rows); auto: kinencode's three splits, the corrector
            selected on the select split and scored on the test split.
    """
    study = load_study()
    rows = ["| seed | corrector selected by | online: encodes (ε̂ > 0.5) / clipped (ε̂ > 0.9) / final ≤ 20 mm / mean "
            "final distance | + corrector: the same | n |", "|---|---|---|---|---|"]
    for seed in seeds:
        bundle = None
        if split == "paper":
            bundle, _ = train_bundle(study, encoder_config=EncoderConfig(seed=seed), control=False, corrector=None,
                                     split="paper", rank=False, progress=False)
            online = evaluate(bundle, study, e_des=1, methods=("online",), progress=False, baseline=False)
        for rule in rules:
            config = dataclasses.replace(CorrectorConfig(seed=seed), select_by=rule)
            if split == "paper":
                bundle.correctors["paper"][1], _ = train_corrector(bundle.tables[1], *bundle.sets(1), dt=bundle.dt,
                                                                   encoder=bundle.encoder, config=config,
                                                                   progress=False)
            else:  # as `kinencode train --seed S`: the snapshot chosen on the select split
                bundle, _ = train_bundle(study, encoder_config=EncoderConfig(seed=seed), control=False,
                                         corrector=config, rank=False, progress=False)
                online = evaluate(bundle, study, e_des=1, methods=("online",), progress=False, baseline=False)
            corrected = evaluate(bundle, study, e_des=1, methods=("online_corrector",), progress=False, baseline=False)
            m = corrected["methods"]["online_corrector"]
            rows.append(f"| {seed} | `{rule}` | {_cell(online['methods']['online'])} | {_cell(m)} | {m['n']} |")
            print(rows[-1], flush=True)
    print("\n".join(rows))


if __name__ == "__main__":
    tyro.cli(main)
