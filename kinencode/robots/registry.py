"""Robot and avatar registry: the URDFs of example-robot-data placed in the lab frame.

One :class:`RobotSpec` per robot holds typed constants only (URDF path, moving joints, end-effector frame, home
posture, placement); :func:`load_robot` builds the Pinocchio models from it. The lab frame is docs/design.md's: z up,
y forward (the reach direction), x lateral (to the person's right), origin on the table below the start position.
Each robot stands where the study's workspace (the start and both cubes, wrist 5–15 cm above the table) lies well
inside its reach, away from singularities and joint limits.
"""

from __future__ import annotations

import dataclasses
import functools
import importlib.metadata
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from kinencode.errors import InputError

if TYPE_CHECKING:  # Pinocchio is imported where a model is built: the command line reads ROBOTS' names without it
    import pinocchio as pin

__all__ = ["ROBOTS", "Robot", "RobotSpec", "erd_root", "load_robot", "robot_names"]


@dataclasses.dataclass(frozen=True)
class RobotSpec:
    """A robot's description: where its URDF lies, what moves, what follows the wrist, where it stands.

    Attributes:
        name: Registry key.
        urdf: URDF path relative to example-robot-data's ``robots`` folder.
        joints: Names of the joints the IK moves; every other joint is locked at ``locked`` (default 0).
        ee_frame: The frame that follows the wrist path.
        q_home: Home posture of ``joints`` [rad], end effector mid-workspace: the IK's first guess and its
            null-space target.
        lab_in_base: The lab frame expressed in the robot's base (URDF root) frame: p_base = lab_in_base * p_lab;
            a ``pin.SE3`` or its 4x4 homogeneous matrix (rows), as the registry writes it.
        locked: Posture [rad] of locked joints that are not at 0, as (joint name, value) pairs.
        description: One line for menus.
    """

    name: str
    urdf: str
    joints: tuple[str, ...]
    ee_frame: str
    q_home: tuple[float, ...]
    lab_in_base: pin.SE3 | tuple[tuple[float, ...], ...]
    locked: tuple[tuple[str, float], ...] = ()
    description: str = ""


def _base_in_lab(xyz: tuple[float, float, float], rotation: np.ndarray) -> tuple[tuple[float, ...], ...]:
    """The lab frame in the base frame (4x4 homogeneous, rows), from the base's position [m] and orientation in the
    lab: the inverse of (rotation, xyz)."""
    r = np.asarray(rotation, dtype=np.float64)
    m = np.eye(4)
    m[:3, :3], m[:3, 3] = r.T, -r.T @ np.asarray(xyz, dtype=np.float64)
    return tuple(tuple(float(v) for v in row) for row in m)


def _yaw(angle: float) -> np.ndarray:
    """Rotation about the lab's z (up) axis [rad]."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


# The arms stand on the table behind the start, facing forward (their base x axis along the lab's y axis), the way
# the person sits: the reach then runs radially away from the base through the middle of the arm's workspace.
_FACING_FORWARD = _yaw(np.pi / 2)

# human.urdf is y-up with x forward and z to the right: its (x, y, z) are the lab's (y, z, x).
_HUMAN_TO_LAB = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])

_RIGHT_ARM = ("right_shoulder_Z", "right_shoulder_X", "right_shoulder_Y", "right_elbow_Z", "right_elbow_Y",
              "right_wrist_Z", "right_wrist_X")

ROBOTS: dict[str, RobotSpec] = {
    spec.name: spec
    for spec in (
        RobotSpec(
            name="panda",
            urdf="panda_description/urdf/panda.urdf",
            joints=tuple(f"panda_joint{i}" for i in range(1, 8)),
            ee_frame="panda_hand_tcp",
            q_home=(0.11, 0.29, -0.1, -2.34, 0.05, 2.56, 0.78),
            lab_in_base=_base_in_lab((-0.05, -0.30, 0.0), _FACING_FORWARD),
            locked=(("panda_finger_joint1", 0.04), ("panda_finger_joint2", 0.04)),
            description="Franka Emika Panda (7 DoF); the tool centre point follows the wrist",
        ),
        RobotSpec(
            name="ur5",
            urdf="ur_description/urdf/ur5_robot.urdf",
            joints=("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint",
                    "wrist_3_joint"),
            ee_frame="tool0",
            q_home=(-0.21, -1.22, 2.03, -2.16, -1.63, 0.0),
            lab_in_base=_base_in_lab((-0.05, -0.30, 0.0), _FACING_FORWARD),
            description="Universal Robots UR5 (6 DoF); the tool flange follows the wrist",
        ),
        RobotSpec(
            name="xarm7",
            urdf="xarm_description/urdf/xarm7.urdf",
            joints=tuple(f"joint{i}" for i in range(1, 8)),
            ee_frame="link_eef",
            q_home=(0.0, 0.52, 0.0, 0.99, 0.0, 1.08, 0.0),
            lab_in_base=_base_in_lab((-0.05, -0.22, 0.0), _FACING_FORWARD),
            description="UFactory xArm7 (7 DoF); the end-effector flange follows the wrist",
        ),
        RobotSpec(
            name="avatar",
            urdf="human_description/robots/human.urdf",
            joints=_RIGHT_ARM,
            ee_frame="right_hand",
            q_home=(0.48, -0.49, 0.26, 1.75, 0.0, 0.0, 0.0),
            # Seated behind the table, pelvis 2 cm below the table top, leaning 30° forward; the left forearm
            # rests on it.
            lab_in_base=_base_in_lab((-0.09, -0.17, -0.02), _HUMAN_TO_LAB),
            locked=(
                ("middle_lumbar_Z", 0.35), ("middle_thoracic_Z", 0.17), ("middle_cervical_Z", -0.3),
                ("right_hip_Z", 1.57), ("left_hip_Z", 1.57), ("right_knee_Z", 1.57), ("left_knee_Z", 1.57),
                ("right_ankle_Z", 0.0), ("left_ankle_Z", 0.0),
                ("left_shoulder_Z", 0.7), ("left_elbow_Z", 1.5),
            ),
            description="Human avatar (36-DoF body, right arm moving), seated at the table",
        ),
    )
}
"""The registry, keyed by name."""


def robot_names() -> list[str]:
    """Names of the registered robots."""
    return list(ROBOTS)


@functools.lru_cache(maxsize=1)
def erd_root() -> Path:
    """example-robot-data's ``robots`` folder, found from the installed distribution's files."""
    try:
        files = importlib.metadata.distribution("example-robot-data").files or []
    except importlib.metadata.PackageNotFoundError as err:
        raise RuntimeError("example-robot-data is not installed: pip install example-robot-data") from err
    for f in files:
        parts = Path(f).parts
        if "example-robot-data" in parts and parts[-1].endswith(".urdf"):
            i = parts.index("example-robot-data")
            if len(parts) > i + 1 and parts[i + 1] == "robots":
                return Path(f.locate()).parents[len(parts) - i - 3].resolve()
    raise RuntimeError("example-robot-data is installed but ships no robots/ folder of URDFs")


def _mesh_files(urdf: Path, package_dir: Path) -> list[Path]:
    """Every mesh file a URDF refers to, resolved (package:// against ``package_dir``, else against the URDF)."""
    import xml.etree.ElementTree as ET

    paths = []
    for mesh in ET.parse(urdf).getroot().iter("mesh"):
        name = mesh.get("filename", "")
        if name.startswith("package://"):
            paths.append(package_dir / name[len("package://"):])
        elif name.startswith("file://"):
            paths.append(Path(name[len("file://"):]))
        elif name:
            paths.append(urdf.parent / name)
    return paths


@dataclasses.dataclass(eq=False)
class Robot:
    """A loaded robot: the reduced Pinocchio model (moving joints only), its data, visuals and placement.

    Attributes:
        spec: The description it was built from.
        model: Reduced kinematic model; its configuration is the moving joints in ``joint_names`` order.
        data: A data buffer for ``model``, for the caller's own computations (fk and the IK use their own).
        visual_model: Visual geometry of the reduced model (meshes resolved).
        collision_model: Collision geometry of the reduced model.
        ee_frame_id: Index of the end-effector frame in ``model``.
        q_home: Home posture (nq,) [rad].
        lab_in_base: The lab frame in the base frame.
        joint_names: Names of the moving joints, in configuration order.
        full_model: The URDF's complete model, before locking.
        q_full: The complete model's configuration holding the locked posture.
    """

    spec: RobotSpec
    model: pin.Model
    data: pin.Data
    visual_model: pin.GeometryModel
    collision_model: pin.GeometryModel
    ee_frame_id: int
    q_home: np.ndarray
    lab_in_base: pin.SE3
    joint_names: tuple[str, ...]
    full_model: pin.Model
    q_full: np.ndarray

    @property
    def name(self) -> str:
        """Registry name."""
        return self.spec.name

    @property
    def lower(self) -> np.ndarray:
        """Lower joint limits (nq,) [rad]."""
        return self.model.lowerPositionLimit

    @property
    def upper(self) -> np.ndarray:
        """Upper joint limits (nq,) [rad]."""
        return self.model.upperPositionLimit

    def lab_to_base(self, points: np.ndarray) -> np.ndarray:
        """Lab-frame points (..., 3) [m] expressed in the base frame."""
        p = np.asarray(points, dtype=np.float64)
        return p @ self.lab_in_base.rotation.T + self.lab_in_base.translation

    def base_to_lab(self, points: np.ndarray) -> np.ndarray:
        """Base-frame points (..., 3) [m] expressed in the lab frame."""
        p = np.asarray(points, dtype=np.float64)
        return (p - self.lab_in_base.translation) @ self.lab_in_base.rotation

    def fk(self, q: np.ndarray) -> np.ndarray:
        """Lab-frame end-effector position(s) [m] of posture(s) q: (nq,) -> (3,), (T, nq) -> (T, 3)."""
        import pinocchio as pin

        q = np.asarray(q, dtype=np.float64)
        qs = np.atleast_2d(q)
        data = self.model.createData()
        out = np.empty((len(qs), 3))
        for i, qi in enumerate(qs):
            pin.forwardKinematics(self.model, data, qi)
            out[i] = pin.updateFramePlacement(self.model, data, self.ee_frame_id).translation
        out = self.base_to_lab(out)
        return out[0] if q.ndim == 1 else out

    def base_in_lab(self) -> pin.SE3:
        """The base (URDF root) frame's placement in the lab, for drawing the model in the lab scene."""
        return self.lab_in_base.inverse()


def _se3(placement: pin.SE3 | tuple[tuple[float, ...], ...]) -> pin.SE3:
    """A spec's placement as a ``pin.SE3`` (a copy)."""
    import pinocchio as pin

    return pin.SE3(placement) if isinstance(placement, pin.SE3) else pin.SE3(np.array(placement, dtype=np.float64))


@functools.cache
def load_robot(name: str) -> Robot:
    """Build (once per process) the reduced model, data and geometry of a registered robot."""
    import pinocchio as pin

    if name not in ROBOTS:
        raise InputError(f"unknown robot {name!r}; registered robots: {', '.join(ROBOTS)}")
    spec = ROBOTS[name]
    root = erd_root()
    package_dir = root.parents[1]  # ".../share": package://example-robot-data/robots/... resolves against it
    urdf = root / spec.urdf
    if not urdf.is_file():
        raise FileNotFoundError(f"robot {name!r}: URDF {urdf} does not exist")
    missing = [str(p) for p in _mesh_files(urdf, package_dir) if not p.is_file()]
    if missing:
        raise FileNotFoundError(f"robot {name!r}: {len(missing)} mesh file(s) of {urdf.name} missing, e.g. "
                                f"{missing[0]}")
    full, collision, visual = pin.buildModelsFromUrdf(str(urdf), package_dirs=[str(package_dir)])

    unknown = [j for j in spec.joints + tuple(j for j, _ in spec.locked) if not full.existJointName(j)]
    if unknown:
        raise InputError(f"robot {name!r}: joints {unknown} are not in {urdf.name}")
    if not full.existFrame(spec.ee_frame):
        raise InputError(f"robot {name!r}: frame {spec.ee_frame!r} is not in {urdf.name}")
    if len(spec.q_home) != len(spec.joints):
        raise InputError(f"robot {name!r}: q_home has {len(spec.q_home)} values for {len(spec.joints)} joints")

    q_full = pin.neutral(full)
    for joint, value in spec.locked:
        q_full[full.joints[full.getJointId(joint)].idx_q] = value
    moving = set(spec.joints)
    to_lock = [j for j in range(1, full.njoints) if full.names[j] not in moving]
    model, (visual_model, collision_model) = pin.buildReducedModel(full, [visual, collision], to_lock, q_full)

    q_home = np.empty(model.nq)
    for joint, value in zip(spec.joints, spec.q_home):
        q_home[model.joints[model.getJointId(joint)].idx_q] = value
    if np.any(q_home < model.lowerPositionLimit) or np.any(q_home > model.upperPositionLimit):
        raise InputError(f"robot {name!r}: q_home is outside the joint limits")
    joint_names = tuple(model.names[j] for j in range(1, model.njoints))
    return Robot(spec=spec, model=model, data=model.createData(), visual_model=visual_model,
                 collision_model=collision_model, ee_frame_id=model.getFrameId(spec.ee_frame), q_home=q_home,
                 lab_in_base=_se3(spec.lab_in_base), joint_names=joint_names, full_model=full, q_full=q_full)
