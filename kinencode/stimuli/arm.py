"""The whole arm as point-lights: shoulder, elbow, wrist and hand of the avatar, by Pinocchio's forward kinematics.

Johansson's displays and the biological-motion toolboxes put one light on each joint of the limb. Here the lights
are the avatar's (``robot="avatar"``) right arm posed by the IK joint trajectory: the shoulder and the elbow are the
origins of the joints ``right_shoulder_Z`` and ``right_elbow_Z``, the wrist is the end-effector frame
``right_hand`` (the point the IK steers onto the recorded wrist, so it lies within the IK's residual of it), and
the hand is the centre of the hand mesh's bounding box in that frame. All four are rigidly fixed to the arm's links,
so the upper arm's and the forearm's lengths stay constant over a movement.

Files per stimulus (with ``--video point-light-arm``)::

    arm/<stimulus>.csv   t [s], then <point>_x, <point>_y, <point>_z [m] in the lab frame, at the data's rate
    arm/<stimulus>.c3d   the four points as C3D markers SHOULDER, ELBOW, WRIST, HAND [mm] at POINT:RATE = 1/dt
"""

from __future__ import annotations

import csv
import functools
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from kinencode.errors import InputError
from kinencode.io.atomic import atomic_path, atomic_write

if TYPE_CHECKING:
    from kinencode.robots.registry import Robot

__all__ = ["ARM_POINTS", "ARM_ROBOT", "arm_points", "check_arm_robot", "write_arm_c3d", "write_arm_csv"]

ARM_ROBOT = "avatar"
"""The only registered body with a human arm to put the lights on."""

ARM_POINTS = ("shoulder", "elbow", "wrist", "hand")
"""The lights, proximal to distal."""

_JOINTS = {"shoulder": "right_shoulder_Z", "elbow": "right_elbow_Z"}
_HAND_MESH = "right_hand_0"


def check_arm_robot(robot: str, what: str) -> None:
    """Refuse ``what`` (a flag's name, for the message) for a robot other than the avatar."""
    if robot != ARM_ROBOT:
        raise InputError(f"{what} needs the human avatar (its shoulder, elbow and wrist); --robot is {robot!r}, "
                         f"export with --robot {ARM_ROBOT}")


@functools.lru_cache(maxsize=1)
def _hand_offset(robot: Robot) -> np.ndarray:
    """The hand light in the end-effector frame [m]: the centre of the hand mesh's bounding box."""
    import trimesh

    geom = next(g for g in robot.visual_model.geometryObjects if g.name == _HAND_MESH)
    mesh = trimesh.load(geom.meshPath, force="mesh")
    corners = mesh.bounds * np.asarray(geom.meshScale)
    # The mesh is placed in its joint's frame; the end-effector frame hangs off the same joint.
    in_joint = geom.placement.act(corners.mean(axis=0))
    frame = robot.model.frames[robot.ee_frame_id]
    if geom.parentJoint != frame.parentJoint:
        raise RuntimeError(f"the hand mesh hangs off joint {geom.parentJoint}, the end effector off "
                           f"{frame.parentJoint}")
    return frame.placement.actInv(in_joint)


def arm_points(robot: Robot, q: np.ndarray) -> np.ndarray:
    """Lab-frame shoulder, elbow, wrist and hand (T, 4, 3) [m] of postures q (T, nq) [rad] of the avatar."""
    check_arm_robot(robot.name, "the point-light arm")
    model = robot.model
    data = model.createData()
    joints = [model.getJointId(_JOINTS[p]) for p in ARM_POINTS[:2]]
    hand = _hand_offset(robot)
    qs = np.atleast_2d(np.asarray(q, np.float64))
    out = np.empty((len(qs), len(ARM_POINTS), 3))
    for t, qt in enumerate(qs):
        pin.forwardKinematics(model, data, qt)
        ee = pin.updateFramePlacement(model, data, robot.ee_frame_id)
        out[t, 0], out[t, 1] = data.oMi[joints[0]].translation, data.oMi[joints[1]].translation
        out[t, 2], out[t, 3] = ee.translation, ee.act(hand)
    return robot.base_to_lab(out)


def write_arm_csv(points: np.ndarray, dt: float, path: str | Path) -> Path:
    """Write arm points (T, 4, 3) [m] sampled every dt [s] as CSV (``t`` then x, y, z per point), atomically."""
    path = Path(path)
    with atomic_write(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(("t", *(f"{p}_{a}" for p in ARM_POINTS for a in "xyz")))
        for k, row in enumerate(np.asarray(points, np.float64).reshape(len(points), -1)):
            writer.writerow((repr(k * dt), *(repr(float(v)) for v in row)))
    return path


def write_arm_c3d(points: np.ndarray, dt: float, path: str | Path, *, participant: str = "") -> Path:
    """Write arm points (T, 4, 3) [m] as a C3D of four markers [mm] at 1/dt [Hz], atomically (ezc3d)."""
    import ezc3d

    path = Path(path)
    c = ezc3d.c3d()
    prefix = f"{participant}:" if participant else ""
    c["parameters"]["POINT"]["RATE"]["value"] = [1.0 / dt]
    c["parameters"]["POINT"]["LABELS"]["value"] = [prefix + p.upper() for p in ARM_POINTS]
    c["parameters"]["POINT"]["UNITS"]["value"] = ["mm"]
    data = np.ones((4, len(ARM_POINTS), len(points)))
    data[:3] = 1000.0 * np.transpose(np.asarray(points, np.float64), (2, 1, 0))
    c["data"]["points"] = data
    with atomic_path(path) as tmp:
        c.write(str(tmp))
    return path
