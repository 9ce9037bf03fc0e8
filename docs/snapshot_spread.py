"""Can the select split choose the paper's corrector? Every snapshot of one DQN run, scored on both splits:
`python docs/snapshot_spread.py [--bundle B]` (docs/corrector.md, "What the select split can choose").

The paper's corrector (Sec. IV, e_des = 1) is retrained as `kinencode train` trains the bundle's (its manifest's
settings and seed, the same training and select trials); every candidate the model selection scores (the greedy
network every `select_every` episodes) is kept through `train_corrector`'s `on_snapshot`, and then scored on the test
split as `kinencode evaluate` scores `online_corrector`. The test split chooses nothing here: the script reports which
snapshot each selection rule keeps on the select split, what that snapshot gives on the test split, and how many
snapshots would meet the paper's trade-off (within 20 mm ≥ 0.85 and encodes ≥ 0.5, issue 22) on either split.
Prints Markdown; nothing is typed by hand. About 5 minutes per bundle on 2 cores.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import tyro

from kinencode.corrector import CorrectorConfig, train_corrector
from kinencode.corrector.dqn import _constrained_key
from kinencode.defaults import load_bundle, load_study
from kinencode.model.evaluate import evaluate
from kinencode.model.train import selection_trials
from kinencode.trials import CONTRASTS

WITHIN, ENCODES = 0.85, 0.5
"""The paper's trade-off as issue 22 states it: ends within 20 mm in at least 0.85, encodes in at least 0.5."""


def main(bundle: Path | None = None) -> None:
    """Retrain the bundle's paper corrector, keep every snapshot, score each on both splits; print the tables.

    Args:
        bundle: the bundle folder (default: the embedded one), trained by `kinencode train` on the embedded study.
    """
    b, study = load_bundle(bundle), load_study()
    data = study.with_contrast(b.contrast) if b.contrast in CONTRASTS else study.labelled()
    stored = {k: v for k, v in b.manifest["config"]["corrector"].items() if k != "online"}
    config = dataclasses.replace(CorrectorConfig(**stored), select_by="joint")  # "joint" scores ε̂ on select too
    snapshots: list[tuple[object, dict]] = []
    not_encoding, encoding = b.sets(1)
    choosing = selection_trials(data, b.select_ids, 1, b.horizon)
    if choosing is None:
        raise SystemExit("the bundle has no select split (trained with --split paper): nothing chose its corrector")
    train_corrector(b.tables[1], not_encoding, encoding, dt=b.dt, encoder=b.encoder, config=config, progress=True,
                    select_trials=choosing, on_snapshot=lambda policy, ev: snapshots.append((policy, ev)))
    rows = []
    for policy, ev in snapshots:
        b.correctors["paper"][1] = policy
        test = evaluate(b, study, e_des=1, methods=("online_corrector",), progress=False,
                        baseline=False)["methods"]["online_corrector"]
        rows.append({"episode": ev["episode"], "select": ev, "test_within": test["final_position_rate"],
                     "test_encodes": test["success_rate"], "n_test": test["n"]})
    rules = {"constraint": lambda r: (r["select"]["constraint_rate"], r["select"]["return"]),
             "joint": lambda r: (r["select"]["joint_rate"], r["select"]["return"]),
             "constrained": lambda r: _constrained_key(r["select"], config.constraint_level)}
    print(f"*{'the embedded bundle' if bundle is None else bundle} (seed {config.seed}): {len(rows)} snapshots of one "
          f"DQN run, scored on the select split's {len(choosing)} trials that do not encode and on the test split's "
          f"{rows[0]['n_test']}.*\n")
    print("| rule | kept snapshot (episode) | select: within 20 mm / encodes | test: within 20 mm / encodes |")
    print("|---|---|---|---|")
    for name, key in rules.items():
        r = max(rows, key=key)
        print(f"| `{name}` | {r['episode']} | {r['select']['constraint_rate']:.3f} / {r['select']['success_rate']:.3f} "
              f"| {r['test_within']:.3f} / {r['test_encodes']:.3f} |")
    meets_select = [r for r in rows if r["select"]["constraint_rate"] >= WITHIN and r["select"]["success_rate"] >= ENCODES]
    meets_test = [r for r in rows if r["test_within"] >= WITHIN and r["test_encodes"] >= ENCODES]
    a = np.array([[r["select"]["constraint_rate"], r["select"]["success_rate"], r["test_within"], r["test_encodes"]]
                  for r in rows])
    print(f"\nSnapshots meeting both ({WITHIN} within 20 mm, {ENCODES} encoding): {len(meets_select)} of {len(rows)} "
          f"on the select split, {len(meets_test)} on the test split, "
          f"{sum(1 for r in meets_test if r in meets_select)} on both. "
          f"Correlation over snapshots, select against test: within 20 mm {np.corrcoef(a[:, 0], a[:, 2])[0, 1]:.2f}, "
          f"encodes {np.corrcoef(a[:, 1], a[:, 3])[0, 1]:.2f}.")
    if meets_test:
        w = [r["select"]["constraint_rate"] for r in meets_test]
        e = [r["select"]["success_rate"] for r in meets_test]
        print(f"The {len(meets_test)} that meet it on the test split end within 20 mm in {min(w):.3f}–{max(w):.3f} of "
              f"the select split's trials and encode in {min(e):.3f}–{max(e):.3f}.")


if __name__ == "__main__":
    tyro.cli(main)
