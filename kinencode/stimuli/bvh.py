"""The avatar's joint trajectory as BVH (Biovision hierarchy), written by bvhio, for Blender, MotionBuilder and engines.

The hierarchy is the avatar's URDF (``human_description``): its revolute joints sharing one origin (the shoulder's
Z, X, Y, the elbow's Z, Y, the wrist's Z, X, ...) form one BVH joint whose rotation channels follow them in the
URDF's order, so the BVH rotation is the URDF's chain of rotations (intrinsic, as BVH reads). A joint whose axis is
a negative URDF axis writes its angle negated. Every joint is written, the locked ones (body, legs, left arm) at
their fixed posture, the right arm's from the IK; one frame per sample, frame time = dt.

Frame: the URDF's own, which is y up: BVH x = the lab's y (forward), y = the lab's z (up), z = the lab's x (to the
person's right), in metres, origin at the lab's (on the table below the start). The root (the pelvis) carries the
avatar's seat as its constant position channels. A leaf's End Site continues its bone by 30 % of its length.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from kinencode.errors import InputError
from kinencode.io.atomic import atomic_path

if TYPE_CHECKING:
    from kinencode.robots.registry import Robot

__all__ = ["BVH_ROBOT", "BvhJointSpec", "bvh_angles", "bvh_skeleton", "check_bvh", "write_bvh"]

BVH_ROBOT = "avatar"
"""The only registered body BVH describes: a humanoid skeleton (the arms are not skeletons of a person)."""

_AXES = "XYZ"


@dataclasses.dataclass(frozen=True)
class BvhJointSpec:
    """One BVH joint: its name, parent (index, −1 for the root), offset [m] and (URDF joint, axis, sign) per channel."""

    name: str
    parent: int
    offset: tuple[float, float, float]
    channels: tuple[tuple[str, str, float], ...]


def check_bvh(robot: str) -> None:
    """Refuse ``--bvh`` for any robot but the avatar, before any work."""
    if robot != BVH_ROBOT:
        raise InputError(f"--bvh writes a human skeleton: it needs --robot {BVH_ROBOT}, not {robot!r} "
                         "(export the arm's joints from joints/*.csv or its motion with --gltf)")


def _axis(model: pin.Model, j: int) -> tuple[str, float]:
    """The URDF axis (X, Y or Z) and its sign of revolute joint j."""
    short = model.joints[j].shortname()
    if short in ("JointModelRX", "JointModelRY", "JointModelRZ"):
        return short[-1], 1.0
    axis = np.asarray(model.joints[j].extract().axis, np.float64) if short == "JointModelRevoluteUnaligned" else None
    if axis is None or np.count_nonzero(np.abs(axis) > 1e-12) != 1:
        raise InputError(f"joint {model.names[j]}: BVH needs revolute joints about a frame axis, got {short}")
    i = int(np.argmax(np.abs(axis)))
    return _AXES[i], float(np.sign(axis[i]))


def bvh_skeleton(robot: Robot) -> list[BvhJointSpec]:
    """The BVH joints of the robot's complete URDF tree, parents before children (the root, index 0, first)."""
    model = robot.full_model
    children = np.bincount(np.asarray(model.parents[1:]), minlength=model.njoints)
    root = next(f.name for f in model.frames if f.parentJoint == 0 and f.type == pin.FrameType.BODY)
    specs = [BvhJointSpec(root, -1, (0.0, 0.0, 0.0), ())]
    group = {0: 0}
    for j in range(1, model.njoints):
        parent, placement = model.parents[j], model.jointPlacements[j]
        letter, sign = _axis(model, j)
        here = group[parent]
        shared = (parent != 0 and children[parent] == 1 and np.allclose(placement.translation, 0.0)
                  and np.allclose(placement.rotation, np.eye(3)) and letter not in {c[1] for c in specs[here].channels})
        if shared:
            s = specs[here]
            specs[here] = dataclasses.replace(s, channels=(*s.channels, (model.names[j], letter, sign)))
            group[j] = here
            continue
        if not np.allclose(placement.rotation, np.eye(3)):
            raise InputError(f"joint {model.names[j]}: BVH offsets cannot rotate, the URDF's origin does")
        name = model.names[j].rsplit("_", 1)[0] if model.names[j][-2:] in ("_X", "_Y", "_Z") else model.names[j]
        if any(s.name == name for s in specs):
            name = model.names[j]
        specs.append(BvhJointSpec(name, here, tuple(placement.translation.tolist()), ((model.names[j], letter, sign),)))
        group[j] = len(specs) - 1
    return specs


def bvh_angles(robot: Robot, q: np.ndarray, specs: list[BvhJointSpec]) -> list[np.ndarray]:
    """Per BVH joint, its channels' angles (T, n_channels) [deg] over postures q (T, nq) [rad] of the moving joints
    (the locked joints at their fixed posture)."""
    full = robot.full_model
    q = np.atleast_2d(np.asarray(q, np.float64))
    q_full = np.tile(robot.q_full, (len(q), 1))
    for i, name in enumerate(robot.joint_names):
        q_full[:, full.joints[full.getJointId(name)].idx_q] = q[:, robot.model.joints[i + 1].idx_q]
    return [np.stack([sign * np.degrees(q_full[:, full.joints[full.getJointId(joint)].idx_q])
                      for joint, _, sign in s.channels], axis=1) if s.channels else np.zeros((len(q), 0))
            for s in specs]


def write_bvh(path: str | Path, robot: Robot, q: np.ndarray, dt: float) -> Path:
    """Write the avatar's joint trajectory q (T, nq) [rad], sampled every dt [s], as BVH (bvhio), atomically."""
    import bvhio
    import glm

    check_bvh(robot.name)
    path = Path(path)
    specs = bvh_skeleton(robot)
    angles = bvh_angles(robot, q, specs)
    base = robot.base_in_lab()
    seat = base.rotation.T @ base.translation  # the lab origin in the URDF's axes: the root's constant position
    joints = []
    for k, s in enumerate(specs):
        joint = bvhio.BvhJoint(s.name, glm.vec3(*s.offset))
        joint.Channels = [f"{a}rotation" for _, a, _ in s.channels]
        if k == 0:
            joint.Channels = ["Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation"]
        position = glm.vec3(*seat) if k == 0 else glm.vec3(*s.offset)
        for row in angles[k]:
            rotation = np.eye(3)
            for (_, axis, _), deg in zip(s.channels, row):
                rotation = rotation @ pin.utils.rotate(axis.lower(), np.radians(deg))
            x, y, z, w = pin.Quaternion(rotation).normalized().coeffs()
            joint.Keyframes.append(bvhio.Pose(position, glm.quat(w, x, y, z)))
        # A leaf's bone goes on in its own direction for 30 % of its length (bvhio's default tip is 1 m up).
        joint.EndSite = glm.vec3(*(0.3 * np.asarray(s.offset)))
        if s.parent >= 0:
            joints[s.parent].Children.append(joint)
        joints.append(joint)
    with atomic_path(path) as tmp:
        bvhio.writeBvh(str(tmp), bvhio.BvhContainer(joints[0], len(q), float(dt)), percision=9)
    return path
