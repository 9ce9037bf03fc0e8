"""A view's files: tidy CSV, C3D, joint CSV and a JSON sidecar, written into the app's output folder only."""

from __future__ import annotations

import dataclasses
import hashlib
import json
from pathlib import Path

from kinencode import io
from kinencode.alter.alteration import altered_trial_set
from kinencode.io.filenames import inside, safe_name
from kinencode.model import blending
from kinencode.model.bundle import Bundle
from kinencode.robots.ik import write_joint_csv
from kinencode.trials import TrialSet
from kinencode_app.session import View

__all__ = ["export_files"]


def export_files(view: View, bundle: Bundle, study: TrialSet, out_dir: Path) -> list[Path]:
    """The view's tidy CSV (with c(t), ε̂(t)), C3D, joint CSV and JSON sidecar, written into ``out_dir`` only.

    File names are built here from the sanitised trial id, the method and a hash of the settings; nothing in
    them comes from the browser.
    """
    s, a = view.settings, view.alteration
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    settings = dataclasses.asdict(s) | {"method": s.method,
                                        "c_used": float(a.c[-1]) if s.entry.timing == "offline" else None}
    digest = hashlib.sha256(json.dumps(settings, sort_keys=True).encode()).hexdigest()[:8]
    stem = f"{safe_name(s.trial_id)}_{s.method}_{digest}"
    trials, extras = altered_trial_set([a], bundle.encoder)
    csv_path = io.write(trials, inside(out_dir, f"{stem}.csv"), extras=extras)
    c3d_path = io.write(trials, inside(out_dir, f"{stem}.c3d"), extras=extras)
    joints = write_joint_csv(view.ik, a.trial.dt, inside(out_dir, f"{stem}_{safe_name(s.robot)}_joints.csv"))
    sidecar = {
        "settings": settings,
        "trial": s.trial_id,
        "reference_trial": a.reference_id,
        "bundle_fingerprint": bundle.fingerprint,
        "study_fingerprint": study.fingerprint(),
        "readout": view.readout.as_dict(),
        "best_c": view.best_c,
        "c_grid_size": len(blending.C_GRID),
        "files": [p.name for p in (csv_path, c3d_path, joints)],
    }
    json_path = inside(out_dir, f"{stem}.json")
    json_path.write_text(json.dumps(sidecar, indent=2, sort_keys=True) + "\n")
    return [csv_path, c3d_path, joints, json_path]
