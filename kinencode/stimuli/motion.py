"""The motion files of a stimulus beside its video: the point-light arm's points, an animated glTF, a BVH.

:func:`check_motion` refuses what cannot be written before anything is loaded; :func:`write_motion` writes one
stimulus's files into the stimulus folder being built and returns them (relative paths, with ``/``)::

    arm/<stimulus>.csv, arm/<stimulus>.c3d   with video "point-light-arm": :mod:`kinencode.stimuli.arm`
    gltf/<stimulus>.glb                      with gltf: :mod:`kinencode.stimuli.gltf`
    bvh/<stimulus>.bvh                       with bvh (the avatar only): :mod:`kinencode.stimuli.bvh`
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from kinencode.stimuli.arm import arm_points, check_arm_robot, write_arm_c3d, write_arm_csv
from kinencode.stimuli.bvh import check_bvh, write_bvh

if TYPE_CHECKING:
    from kinencode.robots.ik import IKResult
    from kinencode.robots.registry import Robot
    from kinencode.trials import Trial

__all__ = ["check_motion", "write_motion"]


def check_motion(robot: str, video: str, *, bvh: bool = False) -> None:
    """Refuse a point-light arm or a BVH for a robot that is not the avatar (one InputError each)."""
    if video == "point-light-arm":
        check_arm_robot(robot, "--video point-light-arm")
    if bvh:
        check_bvh(robot)


def write_motion(folder: Path, sid: str, stim: Trial, ik: IKResult, robot: Robot, *, human: np.ndarray,
                 altered: bool, video: str, gltf: bool = False, bvh: bool = False) -> dict[str, str]:
    """Write the motion files of stimulus ``sid`` (movement ``stim``, its IK ``ik``) into ``folder``; ``human`` is
    the person's recorded wrist path (T_h, 3) [m], ``altered`` whether ``stim`` is an alteration."""
    files: dict[str, str] = {}
    if video == "point-light-arm":
        points = arm_points(robot, ik.q)
        files["arm_csv"], files["arm_c3d"] = f"arm/{sid}.csv", f"arm/{sid}.c3d"
        _mkdirs(folder, files.values())
        write_arm_csv(points, stim.dt, folder / files["arm_csv"])
        write_arm_c3d(points, stim.dt, folder / files["arm_c3d"], participant=stim.participant or "")
    if gltf:
        from kinencode.stimuli.gltf import write_glb  # pygltflib takes 0.4 s to import: only when asked for

        files["gltf"] = f"gltf/{sid}.glb"
        _mkdirs(folder, [files["gltf"]])
        write_glb(folder / files["gltf"], robot, ik.q, stim.dt, wrist=stim.position, human=human, altered=altered)
    if bvh:
        files["bvh"] = f"bvh/{sid}.bvh"
        _mkdirs(folder, [files["bvh"]])
        write_bvh(folder / files["bvh"], robot, ik.q, stim.dt)
    return files


def _mkdirs(folder: Path, files: Iterable[str]) -> None:
    """Create the sub-folders of relative file paths under ``folder``."""
    for f in files:
        (folder / f).parent.mkdir(parents=True, exist_ok=True)
