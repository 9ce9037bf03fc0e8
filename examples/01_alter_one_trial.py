"""Alter one trial and save it.

Loads the embedded study and bundle, alters one trial so that the classifier ε̂ reads the information in it
(e_des = 1: add fear; e_des = 0: remove it), prints what ε̂ and the endpoint say, and writes the altered movement
twice: as a tidy CSV with its per-sample c(t) and ε̂(t) columns, and as a C3D.

    python examples/01_alter_one_trial.py --out altered/
    python examples/01_alter_one_trial.py --trial P006_T003 --method online_smooth_corrector
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

import tyro

import kinencode

Method = Literal[tuple(kinencode.METHODS)]  # type: ignore[valid-type]  # the registry's names


def main(out: Path = Path("altered"), trial: str | None = None, method: Method = "offline_retimed",
         e_des: Literal[0, 1] = 1) -> None:
    """Alter one trial of the embedded study and write it as CSV and C3D.

    Args:
        out: the folder to write into (created if missing).
        trial: the trial id (default: the first trial labelled as not encoding e_des).
        method: the alteration method (kinencode.METHODS; `kinencode evaluate` compares them).
        e_des: 1 adds the information, 0 removes it.
    """
    study = kinencode.load_study()  # the embedded synthetic study (a path reads your own, any supported format)
    bundle = kinencode.load_bundle()  # the embedded bundle: ε̂, the w̃ tables, the correctors
    person = study.by_id(trial) if trial else next(t for t in study if t.label == 1 - e_des)

    a = kinencode.alter(bundle, person, method, e_des=e_des)
    print(f"{person.id} by {method}: ε̂ {a.eps_original:.3f} -> {a.eps:.3f} "
          f"({'says' if a.success else 'does not say'} e_des={e_des}); mean c {a.mean_c:.3f}; "
          f"final distance {1000 * a.final_distance:.1f} mm ({'within' if a.ends_on_object else 'beyond'} 20 mm)")

    altered, columns = kinencode.altered_trial(a, bundle.encoder)  # the movement as a Trial, plus c(t), ε̂(t), α(t)
    trials = kinencode.TrialSet([altered], name="altered")
    out.mkdir(parents=True, exist_ok=True)
    for suffix in (".csv", ".c3d"):
        path = kinencode.write(trials, out / f"{altered.id}{suffix}", extras={altered.id: columns})
        print(f"wrote {path}")


if __name__ == "__main__":
    tyro.cli(main)
