"""Read a C3D of your own.

kinencode reads the wrist of a motion-capture file by marker name, takes the units from the file, fills short gaps,
cuts the reach at the original recordings' speed thresholds and turns it into the lab frame (z up, y along the
reach, start 5 cm above the table). This example shows each step on a C3D file:

- with ``--c3d PATH``, your own file (e.g. ``/work/shared/data/vicon_box_reach.c3d``, a Vicon recording whose wrist
  marker is ``Daphnee:WRIST``: ``--marker WRIST`` finds it with or without the subject prefix);
- without it, a file it writes itself with ezc3d, as a mocap system would: three markers with a subject prefix, in
  millimetres, at 100 Hz, the reach along the file's x axis, still before and after, with a gap of 4 frames.

It prints what the reader found, writes the reach as a tidy CSV and alters it with the embedded bundle.

    python examples/02_read_your_c3d.py --out c3d/
    python examples/02_read_your_c3d.py --c3d /work/shared/data/vicon_box_reach.c3d --out c3d/
"""

from __future__ import annotations

from pathlib import Path

import ezc3d
import numpy as np
import tyro

import kinencode

RATE = 100.0
"""The written file's frame rate [Hz]."""


def write_demo_c3d(path: Path, seed: int = 0) -> Path:
    """A C3D as a mocap system writes it: markers ``Subject:WRIST``, ``Subject:ELBOW``, ``Subject:SHOULDER`` [mm]."""
    rng = np.random.default_rng(seed)
    n = 220  # 2.2 s: 0.6 s still, a 0.9 s reach, then still
    s = np.clip((np.arange(n) / RATE - 0.6) / 0.9, 0.0, 1.0)
    prog = 10 * s**3 - 15 * s**4 + 6 * s**5  # minimum jerk
    forward, lateral, rise, lift = 385.0 * prog, 70.0 * prog, 55.0 * prog, 40.0 * np.sin(np.pi * prog)
    wrist = np.array([200.0, -150.0, 800.0]) + np.stack([forward, lateral, rise + lift], axis=1)  # along the file's x
    wrist += rng.normal(scale=0.05, size=wrist.shape)  # marker noise [mm]
    elbow = wrist + np.array([-250.0, -60.0, -40.0])
    shoulder = np.tile([0.0, -200.0, 1150.0], (n, 1))
    points = np.ones((4, 3, n))
    points[:3] = np.stack([wrist, elbow, shoulder]).transpose(2, 0, 1)
    points[:3, 0, 85:89] = np.nan  # the wrist marker occluded for 4 frames, early in the reach

    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [RATE]
    c["parameters"]["POINT"]["LABELS"]["value"] = ["Subject:WRIST", "Subject:ELBOW", "Subject:SHOULDER"]
    c["parameters"]["POINT"]["UNITS"]["value"] = ["mm"]
    c["data"]["points"] = points
    c.write(str(path))
    return path


def main(out: Path = Path("c3d"), c3d: Path | None = None, marker: tuple[str, ...] = ("WRIST",),
         alter: bool = True) -> None:
    """Read the wrist's reach from a C3D, write it as a tidy CSV and alter it.

    Args:
        out: the folder to write into (created if missing).
        c3d: your C3D file (default: one this example writes into --out).
        marker: the wrist marker, with or without the subject prefix; several names give their centroid.
        alter: also alter the reach with the embedded bundle (offline_retimed, e_des = 1).
    """
    out.mkdir(parents=True, exist_ok=True)
    path = c3d if c3d is not None else write_demo_c3d(out / "demo_reach.c3d")
    reaches = kinencode.load_study(path, marker=marker)  # one trial per reach the file holds
    for t in reaches:
        m = t.metadata
        span = 1000 * np.linalg.norm(t.position[-1] - t.position[0])
        print(f"{path.name}: reach {t.id}: {t.n_samples} samples at {1 / t.dt:g} Hz from frame "
              f"{m.get('first_frame')}, marker {m.get('marker')}, peak speed {float(m['peak_speed']):.2f} m/s, "
              f"{m.get('frame')} frame (up {m.get('up')}); it ends {span:.0f} mm from its start")
    csv = kinencode.write(reaches, out / f"{path.stem}.csv")
    print(f"wrote {csv}")
    if not alter:
        return
    bundle = kinencode.load_bundle()
    a = kinencode.alter(bundle, reaches[0], "offline_retimed", e_des=1)
    altered, columns = kinencode.altered_trial(a, bundle.encoder)
    done = kinencode.write(kinencode.TrialSet([altered], name="altered"), out / f"{path.stem}_altered.csv",
                           extras={altered.id: columns})
    print(f"altered {reaches[0].id}: ε̂ {a.eps_original:.3f} -> {a.eps:.3f}, mean c {a.mean_c:.3f}, final distance "
          f"{1000 * a.final_distance:.1f} mm ({'within' if a.ends_on_object else 'beyond'} 20 mm); wrote {done}")


if __name__ == "__main__":
    tyro.cli(main)
