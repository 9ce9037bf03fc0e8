"""The motion formats of a stimulus set (issue 36, parts 3 and 4): the whole arm as point-lights, animated glTF, BVH.

One set is exported from the embedded study and bundle (a named trial, the original and one alteration, the avatar,
the point-light arm with every display control, --gltf and --bvh), then each file is read back by another library
than the one that wrote it where there is one, and held against Pinocchio's forward kinematics of the IK joints.
"""

from __future__ import annotations

import csv
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from conftest import require

from kinencode.errors import InputError
from kinencode.robots.registry import load_robot
from kinencode.stimuli import export_stimuli, write
from kinencode.stimuli.arm import ARM_POINTS
from kinencode.stimuli.bvh import bvh_angles, bvh_skeleton
from kinencode.stimuli.gltf import GLTF_FROM_LAB
from kinencode.stimuli.video import Camera

ROOT = Path(__file__).resolve().parents[1]
VALIDATOR = ROOT / "node_modules" / "gltf-validator"


@pytest.fixture(scope="module")
def exported(pair, tmp_path_factory):
    require(shutil.which("ffmpeg") is not None or _has_imageio_ffmpeg(), "no ffmpeg to encode the videos")
    bundle, study = pair
    trial = next(t for t in study if t.label == 0)
    out = export_stimuli(bundle, study, tmp_path_factory.mktemp("motion") / "set", trial_ids=[trial.id],
                         methods=("offline_exact",), robot="avatar", video="point-light-arm", fps=25,
                         size=(320, 240), controls=tuple(write.CONTROLS), experiment=None, gltf=True, bvh=True,
                         progress=False)
    manifest = json.loads((out / "manifest.json").read_text())
    normal = [s for s in manifest["stimuli"] if s["display"] == "normal"]
    assert [s["method"] for s in normal] == ["original", "offline_exact"]
    return out, manifest, normal, trial


@pytest.fixture(scope="module")
def arm_glbs(exported, tmp_path_factory):
    """The altered stimulus's movement on each robot arm, as a .glb of its own: (robot, path, q, dt) each."""
    from kinencode.robots.ik import solve_trajectory
    from kinencode.stimuli.gltf import write_glb

    out, _, normal, trial = exported
    wrist = _positions(out / normal[1]["files"]["csv"])
    folder = tmp_path_factory.mktemp("arms")
    made = []
    for name in ("panda", "ur5", "xarm7"):
        robot = load_robot(name)
        q = solve_trajectory(robot, wrist).q
        path = write_glb(folder / f"{name}.glb", robot, q, normal[1]["dt"], wrist=wrist, human=trial.position,
                         altered=True)
        made.append((name, path, q, normal[1]["dt"]))
    return made


def _has_imageio_ffmpeg() -> bool:
    try:
        import imageio_ffmpeg

        return Path(imageio_ffmpeg.get_ffmpeg_exe()).is_file()
    except Exception:
        return False


def _joints(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Times (T,) [s] and joint angles (T, nq) [rad] of a joints CSV."""
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return data[:, 0], data[:, 1:]


def _positions(path: Path) -> np.ndarray:
    """The x, y, z columns (T, 3) [m] of a stimulus's tidy CSV."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    return np.array([[float(r[a]) for a in "xyz"] for r in rows])


# ---- glTF -------------------------------------------------------------------------------------------------------

def test_every_glb_passes_the_khronos_validator_without_errors_or_warnings(exported, arm_glbs):
    out, manifest, normal, _ = exported
    node = shutil.which("node")
    require(node is not None and (VALIDATOR / "package.json").is_file(),
            "node or node_modules/gltf-validator is missing (npm ci installs it; .ci/run does)")
    glbs = sorted({s["files"]["gltf"] for s in manifest["stimuli"]})
    assert len(glbs) == len(normal) == 2 and all((out / g).is_file() for g in glbs)
    glbs += [str(path) for _, path, _, _ in arm_glbs]
    script = ("const v = require(process.argv[1]); const fs = require('fs');"
              "(async () => { const r = []; for (const p of process.argv.slice(2)) {"
              " const x = await v.validateBytes(new Uint8Array(fs.readFileSync(p)), {maxIssues: 0});"
              " r.push({path: p, issues: x.issues}); } console.log(JSON.stringify(r)); })()"
              ".catch(e => { console.error(String(e)); process.exit(1); });")
    run = subprocess.run([node, "-e", script, str(VALIDATOR), *(str(out / g) for g in glbs)], capture_output=True,
                         text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    reports = json.loads(run.stdout)
    assert len(reports) == len(glbs)
    for r in reports:
        issues = r["issues"]
        bad = [m for m in issues["messages"] if m["severity"] <= 1]
        assert issues["numErrors"] == 0 and issues["numWarnings"] == 0, (r["path"], bad)


def _gltf(path: Path):
    """The glTF of a .glb read by pygltflib, and a reader of its accessors as float64 arrays."""
    import pygltflib

    g = pygltflib.GLTF2().load(str(path))
    blob = g.binary_blob()
    width = {"SCALAR": 1, "VEC3": 3, "VEC4": 4}

    def accessor(i: int) -> np.ndarray:
        a = g.accessors[i]
        view = g.bufferViews[a.bufferView]
        dtype = {pygltflib.FLOAT: np.float32, pygltflib.UNSIGNED_INT: np.uint32}[a.componentType]
        k = width[a.type]
        values = np.frombuffer(blob, dtype, a.count * k, view.byteOffset + (a.byteOffset or 0)).astype(np.float64)
        return values if k == 1 else values.reshape(a.count, k)

    return g, accessor


def _fk(robot, q: np.ndarray) -> list[pin.SE3]:
    """Lab-frame placements of every moving joint of robot at posture q, straight from Pinocchio."""
    data = robot.model.createData()
    pin.forwardKinematics(robot.model, data, q)
    return [robot.base_in_lab() * data.oMi[j] for j in range(1, robot.model.njoints)]


def test_glb_link_poses_match_forward_kinematics_and_the_animation_lasts_the_movement(exported, arm_glbs):
    out, manifest, normal, _ = exported
    cases = [("avatar", out / s["files"]["gltf"], _joints(out / s["files"]["joints"])[1], s["dt"]) for s in normal]
    for name, path, q, dt in cases + arm_glbs:
        robot = load_robot(name)
        g, accessor = _gltf(path)
        names = [n.name for n in g.nodes]
        lab = g.nodes[names.index("lab")]
        root = np.array(pin.Quaternion(np.array(lab.rotation)).matrix())
        np.testing.assert_allclose(root, GLTF_FROM_LAB, atol=1e-12)
        (animation,) = g.animations
        channels = {(g.nodes[c.target.node].name, c.target.path): animation.samplers[c.sampler]
                    for c in animation.channels}
        links = list(robot.joint_names)
        assert {(n, p) for n in links for p in ("translation", "rotation")} <= set(channels)
        times = accessor(channels[(links[0], "translation")].input)
        # One keyframe per sample: the animation runs from the first sample to the last, (T - 1) dt.
        assert len(times) == len(q) > 1
        assert abs(times[-1] - (len(q) - 1) * dt) < 1e-5 and times[0] == 0.0
        assert abs(g.accessors[channels[(links[0], "translation")].input].max[0] - times[-1]) < 1e-9
        frames = np.linspace(0, len(q) - 1, 5).round().astype(int)
        for k in frames:
            fk = _fk(robot, q[k])
            for j, joint in enumerate(links):
                t = accessor(channels[(joint, "translation")].output)[k]
                r = pin.Quaternion(accessor(channels[(joint, "rotation")].output)[k]).normalized().matrix()
                # The node's pose seen in glTF's world (through the lab node) is FK's, turned to y up.
                np.testing.assert_allclose(root @ t, GLTF_FROM_LAB @ fk[j].translation, atol=1e-4)
                np.testing.assert_allclose(root @ r, GLTF_FROM_LAB @ fk[j].rotation, atol=1e-4)


def test_glb_carries_the_wrist_and_both_paths_and_its_hand_link_is_on_the_wrist(exported):
    out, manifest, normal, trial = exported
    for s in normal:
        g, accessor = _gltf(out / s["files"]["gltf"])
        names = [n.name for n in g.nodes]
        wrist = _positions(out / s["files"]["csv"])
        human = accessor(g.meshes[g.nodes[names.index("human_wrist_path")].mesh].primitives[0].attributes.POSITION)
        np.testing.assert_allclose(human, trial.position, atol=1e-6)
        assert ("altered_wrist_path" in names) == (s["method"] != "original")
        if s["method"] != "original":
            mesh = g.meshes[g.nodes[names.index("altered_wrist_path")].mesh]
            np.testing.assert_allclose(accessor(mesh.primitives[0].attributes.POSITION), wrist, atol=1e-6)
        (animation,) = g.animations
        by = {(g.nodes[c.target.node].name, c.target.path): animation.samplers[c.sampler] for c in animation.channels}
        np.testing.assert_allclose(accessor(by[("wrist", "translation")].output), wrist, atol=1e-6)
        # The last link carries the hand, whose frame the IK steers onto the wrist: within the IK's residual.
        hand = accessor(by[("right_wrist_X", "translation")].output)
        gap = np.linalg.norm(hand - wrist, axis=1)
        assert gap.max() <= s["ik"]["max_residual_m"] + 1e-6
        mesh = g.meshes[g.nodes[names.index("right_wrist_X")].mesh]
        assert len(mesh.primitives) == 1 and g.accessors[mesh.primitives[0].indices].count > 1000


# ---- BVH --------------------------------------------------------------------------------------------------------

def _order(channels: list[str]) -> str:
    """bvhio's Euler order of a joint: its rotation channels, then the missing axes as its writer appends them."""
    order = "".join(c[0] for c in channels if c.endswith("rotation"))
    return order + "".join(a for a in "ZXY" if a not in order)


def test_bvh_reads_back_with_the_frame_count_frame_time_and_joint_angles(exported):
    import bvhio

    out, manifest, normal, _ = exported
    robot = load_robot("avatar")
    specs = bvh_skeleton(robot)
    for s in normal:
        path = out / s["files"]["bvh"]
        _, q = _joints(out / s["files"]["joints"])
        bvh = bvhio.readAsBvh(str(path))
        assert bvh.FrameCount == s["n_samples"] == len(q)
        assert bvh.FrameTime == s["dt"]
        joints = {j.Name: j for j, _, _ in bvh.Root.layout()}
        assert list(joints) == [sp.name for sp in specs]
        expected = bvh_angles(robot, q, specs)
        moving = {name for sp in specs for name, _, _ in sp.channels} & set(robot.joint_names)
        assert moving == set(robot.joint_names)
        for sp, want in zip(specs[1:], expected[1:]):
            j = joints[sp.name]
            assert [c[0] for c in j.Channels] == [a for _, a, _ in sp.channels]
            order = _order(j.Channels)
            got = np.array([[getattr(kf.getEuler(order, extrinsic=False), c[0].lower()) for c in j.Channels]
                            for kf in j.Keyframes])
            np.testing.assert_allclose(got, want, atol=0.01, err_msg=sp.name)
        # The arm's angles are the joints file's own, in degrees, signed by each URDF axis.
        arm = {sp.name: w for sp, w in zip(specs, expected)}
        np.testing.assert_allclose(arm["right_elbow"][:, 0], np.degrees(q[:, robot.joint_names.index("right_elbow_Z")]))


def test_bvh_skeleton_puts_the_wrist_where_forward_kinematics_does(exported):
    import bvhio

    out, manifest, normal, _ = exported
    robot = load_robot("avatar")
    s = normal[1]
    _, q = _joints(out / s["files"]["joints"])
    root = bvhio.readAsHierarchy(str(out / s["files"]["bvh"]))
    wrist = next(j for j, _, _ in root.layout() if j.Name == "right_wrist")
    base = robot.base_in_lab()
    for k in np.linspace(0, len(q) - 1, 5).round().astype(int):
        root.loadPose(int(k))
        p = np.array(wrist.PositionWorld)
        # BVH's frame is the URDF's axes at the lab origin: p_bvh = R_baseᵀ p_lab.
        np.testing.assert_allclose(p, base.rotation.T @ robot.fk(q[k]), atol=1e-4)


# ---- the point-light arm ----------------------------------------------------------------------------------------

def _arm(path: Path) -> np.ndarray:
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return data[:, 1:].reshape(len(data), len(ARM_POINTS), 3)


def test_point_light_arm_keeps_its_bone_lengths_and_its_wrist_is_the_iks(exported):
    import ezc3d

    out, manifest, normal, _ = exported
    robot = load_robot("avatar")
    for s in normal:
        pts = _arm(out / s["files"]["arm_csv"])
        assert len(pts) == s["n_samples"]
        upper = np.linalg.norm(pts[:, 1] - pts[:, 0], axis=1)
        fore = np.linalg.norm(pts[:, 2] - pts[:, 1], axis=1)
        assert np.ptp(upper) < 1e-3 and np.ptp(fore) < 1e-3
        assert 0.2 < upper.mean() < 0.4 and 0.2 < fore.mean() < 0.4
        _, q = _joints(out / s["files"]["joints"])
        np.testing.assert_allclose(pts[:, 2], robot.fk(q), atol=1e-9)
        target = _positions(out / s["files"]["csv"])
        assert np.linalg.norm(pts[:, 2] - target, axis=1).max() <= s["ik"]["max_residual_m"] + 1e-9
        c = ezc3d.c3d(str(out / s["files"]["arm_c3d"]))
        labels = [lb.split(":")[-1] for lb in c["parameters"]["POINT"]["LABELS"]["value"]]
        assert labels == ["SHOULDER", "ELBOW", "WRIST", "HAND"]
        assert c["parameters"]["POINT"]["UNITS"]["value"] == ["mm"]
        assert abs(c["parameters"]["POINT"]["RATE"]["value"][0] - 1 / s["dt"]) < 1e-3
        np.testing.assert_allclose(c["data"]["points"][:3].transpose(2, 1, 0) / 1000, pts, atol=1e-5)


def _frames(path: Path) -> np.ndarray:
    import imageio_ffmpeg

    gen = imageio_ffmpeg.read_frames(str(path))
    meta = next(gen)
    w, h = meta["size"]
    return np.stack([np.frombuffer(f, np.uint8).reshape(h, w, 3) for f in gen]).astype(float)


def test_point_light_arm_video_draws_the_four_points_and_its_controls(exported):
    out, manifest, normal, _ = exported
    s = normal[0]
    stims = {x["stimulus"]: x for x in manifest["stimuli"]}
    assert {stims[f"{s['stimulus']}_{d}"]["display"] for d in write.CONTROLS} == set(write.CONTROLS)
    video = {d: _frames(out / stims[s["stimulus"] + ("" if d == "normal" else f"_{d}")]["files"]["video"])
             for d in ("normal", "inverted", "reversed", "scrambled")}
    normal_v = video["normal"]
    assert len(normal_v) == s["n_frames"]
    # Each of the four lights is a white dot where the camera sees its point (the background is black or faint).
    camera = Camera(**{k: tuple(v) if isinstance(v, list) else v for k, v in manifest["video"]["camera"].items()})
    first = _arm(out / s["files"]["arm_csv"])[0]
    px = camera.project(first)[0]
    for (x, y), name in zip(px, ARM_POINTS):
        assert 0 <= x < camera.width and 0 <= y < camera.height, name
        assert normal_v[0, int(y), int(x)].min() > 200, name
    assert np.abs(video["inverted"] - normal_v[:, ::-1]).mean() < 2.0
    assert np.abs(video["reversed"][0] - normal_v[-1]).mean() < np.abs(video["reversed"][0] - normal_v[0]).mean()
    assert video["scrambled"].shape == normal_v.shape and np.abs(video["scrambled"] - normal_v).mean() > 0.5


# ---- bad input --------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("options, message", [
    ({"robot": "panda", "bvh": True}, "--bvh"),
    ({"robot": "ur5", "video": "point-light-arm"}, "point-light-arm"),
])
def test_avatar_only_formats_with_another_robot_are_refused_before_any_work(pair, tmp_path, options, message):
    bundle, study = pair
    with pytest.raises(InputError, match=message) as err:
        export_stimuli(bundle, study, tmp_path / "set", n=1, methods=("offline_exact",), progress=False, **options)
    assert "avatar" in str(err.value)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("args, message", [
    (["--robot", "panda", "--bvh"], "--bvh"),
    (["--robot", "xarm7", "--video", "point-light-arm"], "--video point-light-arm"),
])
def test_cli_refuses_them_in_one_line_before_loading_anything_and_writes_nothing(tmp_path, args, message):
    code = ("import sys\nfrom kinencode.cli.main import entrypoint\ntry:\n    entrypoint(sys.argv[1:])\n"
            "except SystemExit as e:\n    print(e.code, 'torch' in sys.modules)\n")
    run = subprocess.run([sys.executable, "-c", code, "export", *args, "--out", str(tmp_path / "set")],
                         capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert run.stdout.split() == ["2", "False"], (run.stdout, run.stderr)  # the models (torch) never loaded
    lines = [ln for ln in run.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and message in lines[0] and "avatar" in lines[0] and "Traceback" not in run.stderr
    assert list(tmp_path.iterdir()) == []
