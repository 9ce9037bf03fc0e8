"""The app's live source without a browser: a study trial replayed over TCP to an App started with a live port,
a tab switched to live shows the monitor's reach (paths, arm on the newest altered wrist position, counters)."""

from __future__ import annotations

import socket

import numpy as np
import pytest
from conftest import HANG_S

from kinencode.defaults import load_bundle, load_study
from kinencode.live import replay, replay_signal
from kinencode.robots.registry import load_robot


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def live_app():
    from kinencode_app.server import App

    bundle, study = load_bundle(None), load_study(None)
    app = App(bundle, study, robot="panda", port=_free_port(), out_dir=None, live_port=_free_port())
    yield app
    app.stop()


def test_a_live_tab_shows_the_monitors_reach_and_moves_the_arm(live_app):
    import pinocchio as pin

    from kinencode_app.scene import _segments

    app = live_app
    assert app.live is not None and app.live.ports["input"] > 0
    tab = app.open_tab(app.server, key=-1)
    assert tab.source == "recorded" and not tab.source_dd.disabled
    tab.source_dd.value = "live"  # as the Source control would
    assert tab.live_mode and "waiting for a reach" in tab.readout.content
    assert "reference" not in tab.scene._paths

    trial = app.computations.trial(app.computations.first_trial())
    values, dt = replay_signal([trial], "position", rest_s=0.5)
    replay(values, dt, transport="tcp", unit="mm", port=app.live.ports["input"], speed=4.0)

    monitor, stats = app.live.monitor, app.live.stats
    assert stats.wait_for(lambda: stats.samples_out >= len(values) and stats.reaches >= 1, HANG_S)
    assert tab.live.wait_for_version(monitor.version, HANG_S)  # the player thread redrew the last change
    with tab._lock:
        snap = monitor.snapshot("current")
        frame = tab.live.frame
        assert len(snap["t"]) > 10 and stats.malformed == 0
        # The scene's paths are the monitor's reach: human red, altered blue.
        np.testing.assert_array_equal(frame.altered, snap["position"])
        np.testing.assert_array_equal(frame.human, snap["human_position"])
        np.testing.assert_allclose(tab.scene._paths["altered"].points, _segments(snap["position"]))
        np.testing.assert_allclose(tab.scene._paths["human"].points, _segments(snap["human_position"]))
        # Redrawn as samples arrived; the IK solved each sample of the reach once (warm-started, new frames only).
        assert tab.live.draws >= 3 and tab.live.solved == len(snap["t"])
        # The arm follows the newest altered wrist position.
        np.testing.assert_array_equal(tab.live.target, snap["position"][-1])
        robot = load_robot("panda")
        assert np.linalg.norm(robot.fk(tab.live.q) - snap["position"][-1]) < 0.01
        drawn = tab.scene._robot.data  # the drawing's kinematics, set by its last display(q)
        data = robot.model.createData()
        pin.forwardKinematics(robot.model, data, tab.live.q)
        for i in range(1, robot.model.njoints):
            np.testing.assert_allclose(drawn.oMi[i].homogeneous, data.oMi[i].homogeneous, atol=1e-12)
        # The readout shows c, ε̂ and the stream's counters.
        text = tab.readout.content
        assert f"c: **{snap['c'][-1]:.3f}**" in text and f"ε̂ altered so far: **{snap['eps'][-1]:.3f}**" in text
        assert f"samples in / out: {stats.samples_in} / {stats.samples_out}" in text
        assert f"reaches: {stats.reaches}" in text and "malformed lines: 0" in text

    # Back to recorded: the recorded view is drawn again, with its reference path.
    tab.set_source("recorded")
    assert not tab.live_mode and "reference" in tab.scene._paths and "ε̂ altered:" in tab.readout.content
