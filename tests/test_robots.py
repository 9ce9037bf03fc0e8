"""The registry: every robot loads, stands so that the study's workspace is inside its reach, fails clearly."""

from __future__ import annotations

from xml.etree import ElementTree

import numpy as np
import pinocchio as pin
import pytest

from kinencode import lab
from kinencode.robots import registry as robots
from kinencode.robots.ik import solve_trajectory

NAMES = robots.robot_names()

# The study's workspace: the table region the wrist visits, with margin [m].
WORKSPACE_LOW = np.array([-0.25, -0.10, 0.0])
WORKSPACE_HIGH = np.array([0.15, 0.50, 0.30])


def study_points() -> dict[str, np.ndarray]:
    """The start, the grasp point above each cube, and each of them 10 cm higher (lab frame) [m]."""
    points = {"start": lab.START_POSITION}
    for cube, centre in lab.CUBE_POSITIONS.items():
        points[f"grasp {cube}"] = centre + np.array([0.0, -0.005, 0.08])
    points.update({f"{k} +10 cm": p + np.array([0.0, 0.0, 0.10]) for k, p in list(points.items())})
    return points


def test_registry_has_the_arms_and_the_avatar():
    assert {"panda", "ur5", "xarm7", "avatar"} <= set(NAMES)
    assert all(isinstance(spec, robots.RobotSpec) for spec in robots.ROBOTS.values())


@pytest.mark.parametrize("name", NAMES)
def test_robot_loads_with_its_moving_joints_and_visuals(name):
    robot = robots.load_robot(name)
    spec = robots.ROBOTS[name]
    assert robot.joint_names == spec.joints
    assert robot.model.nq == len(spec.joints) == len(robot.q_home)
    assert robot.model.frames[robot.ee_frame_id].name == spec.ee_frame
    # Reducing the model to its moving joints keeps every visual and collision element of the URDF (the avatar's
    # URDF has no collision elements), each attached to a joint of the reduced model.
    urdf = ElementTree.parse(robots.erd_root() / spec.urdf).getroot()
    assert robot.visual_model.ngeoms == len(urdf.findall("link/visual")) > 0
    assert robot.collision_model.ngeoms == len(urdf.findall("link/collision"))
    for geometry in (*robot.visual_model.geometryObjects, *robot.collision_model.geometryObjects):
        assert 0 <= geometry.parentJoint < robot.model.njoints, geometry.name
    assert np.all(robot.q_home >= robot.lower) and np.all(robot.q_home <= robot.upper)
    assert robots.load_robot(name) is robot, "loading is cached per process"


@pytest.mark.parametrize("name", NAMES)
def test_home_end_effector_is_in_the_workspace(name):
    robot = robots.load_robot(name)
    ee = robot.fk(robot.q_home)
    assert np.all(ee >= WORKSPACE_LOW) and np.all(ee <= WORKSPACE_HIGH), ee


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("point", list(study_points()))
def test_study_points_are_reachable_within_a_millimetre(name, point):
    robot = robots.load_robot(name)
    target = study_points()[point]
    result = solve_trajectory(robot, target[None], first_iters=200)
    assert result.residual[0] <= 1e-3, f"{name} misses {point} by {result.residual[0] * 1e3:.2f} mm"
    assert result.limit_hits[0] == 0, f"{name} reaches {point} only at a joint limit"
    q = result.q[0]
    assert np.all(q >= robot.lower) and np.all(q <= robot.upper)


@pytest.mark.parametrize("name", NAMES)
def test_study_points_are_away_from_singularities(name):
    robot = robots.load_robot(name)
    for point, target in study_points().items():
        q = solve_trajectory(robot, target[None], first_iters=200).q[0]
        J = pin.computeFrameJacobian(robot.model, robot.data, q, robot.ee_frame_id, pin.LOCAL_WORLD_ALIGNED)[:3]
        # σ_min [m/rad]: the wrist moves at least this far per radian in its worst direction.
        assert np.linalg.svd(J, compute_uv=False).min() > 0.05, f"{name} near a singularity at {point}"


@pytest.mark.parametrize("name", NAMES)
def test_fk_and_placement_agree(name):
    robot = robots.load_robot(name)
    pin.framesForwardKinematics(robot.model, robot.data, robot.q_home)
    in_base = robot.data.oMf[robot.ee_frame_id].translation
    assert np.allclose(robot.lab_to_base(robot.fk(robot.q_home)), in_base)
    assert np.allclose(robot.base_in_lab().act(in_base), robot.fk(robot.q_home))


def test_avatar_is_upright_in_the_lab():
    """human.urdf is y-up: placed in the lab, its head is above its pelvis and above the table."""
    avatar = robots.load_robot("avatar")
    full, data = avatar.full_model, avatar.full_model.createData()
    pin.framesForwardKinematics(full, data, avatar.q_full)
    where = {n: avatar.base_to_lab(data.oMf[full.getFrameId(n)].translation)
             for n in ("middle_pelvis", "middle_head", "right_foot")}
    assert where["middle_head"][2] > where["middle_pelvis"][2] + 0.3 > where["right_foot"][2] + 0.3
    assert where["middle_head"][2] > 0.3, "the head is well above the table top"
    assert where["middle_pelvis"][1] < lab.START_POSITION[1], "the person sits behind the start"


def test_unknown_robot_lists_the_names():
    with pytest.raises(ValueError, match="panda"):
        robots.load_robot("nao")


def test_missing_mesh_is_a_clear_error(tmp_path, monkeypatch):
    root = tmp_path / "share" / "example-robot-data" / "robots"
    (root / "toy_description" / "urdf").mkdir(parents=True)
    (root / "toy_description" / "urdf" / "toy.urdf").write_text(
        '<robot name="toy"><link name="base"><visual><geometry>'
        '<mesh filename="package://example-robot-data/robots/toy_description/meshes/base.dae"/>'
        "</geometry></visual></link></robot>"
    )
    toy = robots.RobotSpec(name="toy", urdf="toy_description/urdf/toy.urdf", joints=(), ee_frame="base",
                           q_home=(), lab_in_base=pin.SE3.Identity())
    monkeypatch.setattr(robots, "erd_root", lambda: root)
    monkeypatch.setitem(robots.ROBOTS, "toy", toy)
    robots.load_robot.cache_clear()
    try:
        with pytest.raises(FileNotFoundError, match="mesh"):
            robots.load_robot("toy")
        monkeypatch.setitem(robots.ROBOTS, "toy", robots.RobotSpec(**{**toy.__dict__, "urdf": "nowhere/toy.urdf"}))
        with pytest.raises(FileNotFoundError, match="URDF"):
            robots.load_robot("toy")
    finally:
        robots.load_robot.cache_clear()


def test_example_robot_data_root_is_found_from_the_installed_files():
    root = robots.erd_root()
    assert root.name == "robots" and root.parent.name == "example-robot-data"
    assert (root / robots.ROBOTS["panda"].urdf).is_file()
