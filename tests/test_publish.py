"""A published page without a browser: its recorded frames are the app's IK of the alterer's path, the meshes are
sent once and each frame only moves them, the file stays under 15 MB, and the CLI, the stimulus export and the
app's Publish button write it."""

from __future__ import annotations

import json
import re
import socket

import numpy as np
import pinocchio as pin
import pytest
from browser import app_data  # noqa: F401  (fixture: the embedded study and bundle, or a skip)

from kinencode.alter.online import OnlineConfig
from kinencode.alter.registry import alter
from kinencode.robots.ik import solve_trajectory
from kinencode.robots.registry import load_robot
from kinencode_app.publish import frames_of, publish
from kinencode_app.session import Computations
from kinencode_app.settings import Settings

MAX_BYTES = 15_000_000


@pytest.fixture(scope="module")
def comp(app_data):  # noqa: F811
    bundle, study = app_data
    return Computations(bundle, study)


@pytest.fixture(scope="module")
def settings(comp):
    trial_id = comp.first_trial()
    return Settings(trial_id, e_des=comp.default_e_des(comp.trial(trial_id)), robot="panda")


@pytest.fixture(scope="module")
def compare_page(comp, settings):
    return publish(comp, settings, compare=True)


def _frames(page: str, dt: float) -> dict[int, dict[str, dict]]:
    """Recorded frame index -> node name -> its pose once the frame has played (viser sends only what changed)."""
    state: dict[str, dict] = {}
    out: dict[int, dict[str, dict]] = {}
    for t, m in frames_of(page):
        if "name" not in m:
            continue
        if "props" in m:  # a node is created at the identity unless its creation says otherwise
            state[m["name"]] = {"position": [0.0, 0.0, 0.0], "wxyz": [1.0, 0.0, 0.0, 0.0]}
        pose = {k: v for k, v in {**m.get("props", {}), **m}.items() if k in ("position", "wxyz")}
        if pose:
            state.setdefault(m["name"], {}).update(pose)
            out[int(round(t / dt))] = {name: dict(p) for name, p in state.items()}
    return out


def _placements(robot_name: str, q: np.ndarray) -> dict[str, pin.SE3]:
    """Each visual part's placement in the robot's base frame at q (Pinocchio's FK, computed here afresh)."""
    robot = load_robot(robot_name)
    data, geom_data = robot.model.createData(), pin.GeometryData(robot.visual_model)
    pin.forwardKinematics(robot.model, data, q)
    pin.updateGeometryPlacements(robot.model, data, robot.visual_model, geom_data)
    return {g.name: geom_data.oMg[i] for i, g in enumerate(robot.visual_model.geometryObjects)}


def _assert_arm_at(frame: dict[str, dict], root: str, robot_name: str, q: np.ndarray) -> None:
    for name, placement in _placements(robot_name, q).items():
        node = frame[f"{root}/visual/{name}"]
        np.testing.assert_allclose(node["position"], placement.translation, atol=1e-6)
        wxyz = pin.Quaternion(placement.rotation).coeffs()[[3, 0, 1, 2]]
        assert abs(abs(float(np.dot(node["wxyz"], wxyz))) - 1.0) < 1e-6, name


def test_the_recorded_frames_hold_the_joint_angles_of_the_alterer_and_the_ik(comp, settings, compare_page):
    """For a few frames, each arm's parts sit where FK of the IK of the alterer's path puts them: the altered arm
    on the alterer's output, the original arm on the person's path, in sync."""
    a = alter(comp.bundle, comp.trial(settings.trial_id), settings.method, e_des=settings.e_des,
              online=OnlineConfig(t0=settings.t0, delta_t=settings.delta_t))
    robot = load_robot("panda")
    altered, human = solve_trajectory(robot, a.position), solve_trajectory(robot, a.human_position)
    frames = _frames(compare_page, a.trial.dt)
    n = len(a.position)
    assert max(frames) == n - 1, "one recorded frame per sample, at the sampling time"
    for k in (1, n // 3, 2 * n // 3, n - 1):
        _assert_arm_at(frames[k], "/altered/robot", "panda", altered.q[k])
        _assert_arm_at(frames[k], "/original/robot", "panda", human.q[k])
        # 1 µm, as for the arm's parts: the page carries float32 poses, and a change below that may not be sent.
        np.testing.assert_allclose(frames[k]["/altered/marker_altered"]["position"], a.position[k], atol=1e-6)
        np.testing.assert_allclose(frames[k]["/original/marker_human"]["position"], a.human_position[k], atol=1e-6)
    assert not np.allclose(altered.q[n // 3], altered.q[2 * n // 3]), "the arm moves between the frames checked"


def test_meshes_are_sent_once_and_each_frame_only_moves_them(comp, settings, compare_page):
    messages = frames_of(compare_page)
    meshes = [m for t, m in messages if m["type"] == "GlbMessage"]
    parts = len(load_robot("panda").visual_model.geometryObjects)
    assert len(meshes) == 2 * parts, "each arm's parts once"
    assert all(t == 0.0 for t, m in messages if m["type"] == "GlbMessage")
    later = {m["type"] for t, m in messages if t > 0.0}
    assert later <= {"SetPositionMessage", "SetOrientationMessage"}, later
    assert len(compare_page.encode()) <= MAX_BYTES


def test_the_legend_names_the_trial_method_c_and_eps_before_and_after(comp, settings, compare_page):
    view = comp.view(settings)
    a = view.alteration
    labels = {m["name"]: m["props"]["text"] for _, m in frames_of(compare_page) if m["type"] == "LabelMessage"}
    text = labels["/altered/legend"]
    assert f"trial {settings.trial_id} · {settings.method}" in text
    assert f"mean c = {a.mean_c:.2f}" in text
    assert f"ε̂ {a.eps_original:.2f} → {a.eps:.2f}" in text
    assert f"final distance {1000 * a.final_distance:.1f} mm" in text
    assert f"trial {settings.trial_id} · original" in labels["/original/legend"]


def test_publish_on_the_embedded_default_writes_one_file_under_15_mb(tmp_path, capsys):
    from kinencode.cli.main import entrypoint

    out = tmp_path / "demo.html"
    entrypoint(["publish", "--out", str(out)])
    assert out.is_file() and out.stat().st_size <= MAX_BYTES
    said = capsys.readouterr().out
    assert said.startswith(f"wrote {out}") and "http://" not in said, "one line, without the recording server's banner"
    page = out.read_text()
    assert "__VISER_EMBED_DATA__" in page
    assert not re.search(r"<script[^>]+src=|<link[^>]+href=\"http", page), "nothing loaded from elsewhere"


def test_publish_refuses_an_unknown_trial_with_one_line_and_writes_nothing(tmp_path, capsys):
    from kinencode.cli.main import entrypoint

    out = tmp_path / "demo.html"
    with pytest.raises(SystemExit) as exit_:
        entrypoint(["publish", "--out", str(out), "--trial", "no-such-trial"])
    assert exit_.value.code == 2
    assert "no trial 'no-such-trial'" in capsys.readouterr().err
    assert not out.exists()


def test_export_html_adds_a_page_per_stimulus_and_an_index_linking_them(comp, tmp_path):
    from kinencode.stimuli import export_stimuli
    from kinencode_app.publish import stimulus_html

    out = export_stimuli(comp.bundle, comp.study, tmp_path / "set", n=1, methods=("offline_retimed",), video="none",
                         html=stimulus_html, progress=False)
    manifest = json.loads((out / "manifest.json").read_text())
    pages = [s["files"]["html"] for s in manifest["stimuli"]]
    assert len(pages) == 2 and all((out / p).is_file() for p in pages)
    index = (out / "index.html").read_text()
    assert all(f'href="{p}"' in index for p in pages)
    assert all(p in manifest["files"] for p in pages + ["index.html"]), "the pages are in the checksummed list"
    original = next(s for s in manifest["stimuli"] if s["method"] == "original")
    labels = [m["props"]["text"] for _, m in frames_of((out / original["files"]["html"]).read_text())
              if m["type"] == "LabelMessage"]
    assert any(f"trial {original['trial']} · original" in t for t in labels)


def test_the_publish_button_offers_the_tabs_trial_and_settings_as_one_page(comp):
    import viser

    from kinencode_app.gui import Tab

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    server = viser.ViserServer(host="127.0.0.1", port=port, verbose=False)
    sent = []
    server.send_file_download = lambda name, content, **_: sent.append((name, content))
    try:
        tab = Tab(server, comp, robot="panda")
        tab.change(mode="offline", c=0.4)
        name = tab.publish()
    finally:
        server.stop()
    assert [n for n, _ in sent] == [name] and name.endswith("_offline_exact.html")
    labels = [m["props"]["text"] for _, m in frames_of(sent[0][1].decode()) if m["type"] == "LabelMessage"]
    assert any(f"trial {tab.session.settings.trial_id} · offline_exact" in t and "c = 0.40" in t for t in labels)
