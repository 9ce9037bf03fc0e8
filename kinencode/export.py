"""Export of altered movements: as trials with their per-sample record, ready for the tidy CSV and C3D writers.

:func:`original_trial` gives the unaltered movement in the same form (c = 1 throughout), the control stimulus of a
perception study; :func:`sha256` the checksum a stimulus manifest records per file.
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from kinencode.online import eps_so_far
from kinencode.trials import Trial, TrialSet

if TYPE_CHECKING:
    from kinencode.encoder import Encoder
    from kinencode.alteration import Alteration

__all__ = ["altered_trial", "altered_trial_set", "original_trial", "sha256"]


def altered_trial(a: Alteration, encoder: Encoder | None = None) -> tuple[Trial, dict[str, np.ndarray]]:
    """The altered movement as a :class:`Trial` (label unknown) and its per-sample columns c, α and, with an encoder, ε̂(t)."""
    meta = dict(a.trial.metadata)
    meta.update(source_trial=a.trial.id, method=a.method, e_des=a.e_des, reference_trial=a.reference_id,
                eps_altered=round(a.eps, 6), eps_original=round(a.eps_original, 6))
    trial = Trial(f"{a.trial.id}_{a.method}", a.trial.participant, None, a.trial.dt, a.position, a.velocity, meta)
    extras = {"c": a.c, "alpha_x": a.alpha[:, 0], "alpha_y": a.alpha[:, 1], "alpha_z": a.alpha[:, 2]}
    if encoder is not None:
        extras["eps"] = eps_so_far(encoder, a.velocity)
    return trial, extras


def altered_trial_set(alterations: list[Alteration], encoder: Encoder | None = None) -> tuple[TrialSet, dict[str, dict[str, np.ndarray]]]:
    """Several altered movements as one set, with their per-sample columns keyed by trial id."""
    pairs = [altered_trial(a, encoder) for a in alterations]
    return TrialSet([t for t, _ in pairs], name="altered"), {t.id: ex for t, ex in pairs}


def original_trial(trial: Trial, encoder: Encoder | None = None) -> tuple[Trial, dict[str, np.ndarray]]:
    """The unaltered movement as an export :class:`Trial` (label unknown, method "original") with c(t) = 1 and, with
    an encoder, ε̂(t): the same columns as :func:`altered_trial` gives, α left out."""
    meta = dict(trial.metadata)
    meta.update(source_trial=trial.id, method="original")
    if encoder is not None:
        meta["eps_original"] = round(float(encoder.predict(trial.velocity)), 6)
    out = Trial(f"{trial.id}_original", trial.participant, None, trial.dt, trial.position, trial.velocity, meta)
    extras = {"c": np.ones(trial.n_samples)}
    if encoder is not None:
        extras["eps"] = eps_so_far(encoder, trial.velocity)
    return out, extras


def sha256(path: str | Path) -> str:
    """SHA-256 of a file's bytes, as hex."""
    h = hashlib.sha256()
    with Path(path).open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()
