"""Can the select split choose the paper's corrector? Every snapshot of one DQN run, scored on both splits:
`python docs/snapshot_spread.py [--bundle B]` (docs/corrector.md, "What the select split can choose").

The paper's corrector (Sec. IV, e_des = 1) is retrained as `kinencode train` trains the bundle's (its manifest's
settings and seed, the same training and select trials); every candidate the model selection scores (the greedy
network every `select_every` episodes) is kept through `train_corrector`'s `on_snapshot`, and then scored on the test
split as `kinencode evaluate` scores `online_corrector`. The test split chooses nothing here: the script reports which
snapshot each selection rule keeps (by the figures the training's selection computed), what each snapshot gives on
both splits as `kinencode evaluate` scores it (the same figures on both), and how many snapshots meet the paper's
trade-off (within 20 mm ≥ 0.85 and encodes ≥ 0.5, issue 22) on either split. It stops if the retrained run does not
keep the bundle's own snapshot. Prints Markdown; nothing is typed by hand. About 8 minutes per bundle on 2 cores.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import tyro

from kinencode.alter.online import OnlineConfig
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
    stored = dict(b.manifest["config"]["corrector"])
    online = OnlineConfig(**stored.pop("online"))
    config = dataclasses.replace(CorrectorConfig(**stored), online=online, select_by="joint")  # joint: ε̂ on select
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
        row = {"episode": ev["episode"], "chose_by": ev}
        for split in ("select", "test"):  # the same figures on both splits: evaluate's
            m = evaluate(b, study, e_des=1, methods=("online_corrector",), progress=False, baseline=False,
                         split=split)["methods"]["online_corrector"]
            row[split] = (m["final_position_rate"], m["success_rate"], m["n"])
        rows.append(row)
    rules = {"constraint": lambda r: (r["chose_by"]["constraint_rate"], r["chose_by"]["return"]),
             "joint": lambda r: (r["chose_by"]["joint_rate"], r["chose_by"]["return"]),
             "constrained": lambda r: _constrained_key(r["chose_by"], config.constraint_level)}
    kept = max(rows, key=rules[b.manifest["config"]["corrector"]["select_by"]])["episode"]
    if kept != b.manifest["metrics"]["corrector"]["selected_episode"]:
        raise SystemExit(f"the retrained run kept episode {kept}, the bundle's corrector episode "
                         f"{b.manifest['metrics']['corrector']['selected_episode']}: not the bundle's run")
    print(f"*{'the embedded bundle' if bundle is None else bundle} (seed {config.seed}): {len(rows)} snapshots of one "
          f"DQN run (the bundle's kept episode {kept} among them), each scored as `kinencode evaluate` scores "
          f"`online_corrector`, on the select split's {rows[0]['select'][2]} trials that do not encode and on the test "
          f"split's {rows[0]['test'][2]}.*\n")
    print("| rule | kept snapshot (episode) | select: within 20 mm / encodes | test: within 20 mm / encodes |")
    print("|---|---|---|---|")
    for name, key in rules.items():
        r = max(rows, key=key)
        print(f"| `{name}` | {r['episode']} | {r['select'][0]:.3f} / {r['select'][1]:.3f} "
              f"| {r['test'][0]:.3f} / {r['test'][1]:.3f} |")

    def meets(r: dict, split: str) -> bool:
        return r[split][0] >= WITHIN and r[split][1] >= ENCODES

    on_select = {r["episode"] for r in rows if meets(r, "select")}
    on_test = {r["episode"] for r in rows if meets(r, "test")}
    a = np.array([[*r["select"][:2], *r["test"][:2]] for r in rows])
    print(f"\nSnapshots meeting both ({WITHIN} within 20 mm, {ENCODES} encoding): {len(on_select)} of {len(rows)} "
          f"on the select split, {len(on_test)} on the test split, {len(on_select & on_test)} on both. "
          f"Correlation over snapshots, select against test: within 20 mm {np.corrcoef(a[:, 0], a[:, 2])[0, 1]:.2f}, "
          f"encodes {np.corrcoef(a[:, 1], a[:, 3])[0, 1]:.2f}.")
    if on_test:
        w = [r["select"][0] for r in rows if r["episode"] in on_test]
        e = [r["select"][1] for r in rows if r["episode"] in on_test]
        print(f"The {len(on_test)} that meet it on the test split end within 20 mm in {min(w):.3f}–{max(w):.3f} of "
              f"the select split's trials and encode in {min(e):.3f}–{max(e):.3f}.")

if __name__ == "__main__":
    tyro.cli(main)
