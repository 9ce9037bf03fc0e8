"""The app's session logic without a browser: the cache, independent sessions, readouts equal to the library's
figures, exports that stay in their folder and load back, and a tab driven with the server as its target."""

from __future__ import annotations

import dataclasses
import json
import socket

import numpy as np
import pytest

from kinencode import io, signals
from kinencode.alter.registry import alter
from kinencode.robots.ik import solve_trajectory
from kinencode.alter.online import OnlineConfig
from kinencode.model.plausibility import HumanRanges, check
from kinencode.robots.registry import load_robot
from kinencode.trials import TrialSet
from kinencode_app.export import export_files
from kinencode_app.readout import Readout
from kinencode_app.session import Computations, Session
from kinencode_app.settings import Settings

from browser import app_data  # noqa: F401  (fixture: the embedded study and bundle, or a skip)


@pytest.fixture(scope="module")
def comp(app_data):  # noqa: F811
    bundle, study = app_data
    return Computations(bundle, study)


@pytest.fixture(scope="module")
def trial_id(comp):
    return comp.first_trial()


def test_the_same_settings_hit_the_cache_and_a_new_robot_reuses_the_alteration(comp, trial_id):
    s = Settings(trial_id, mode="online", t0=10, delta_t=7)
    first = comp.view(s)
    misses = comp.cache.misses
    again = comp.view(s)
    assert comp.cache.misses == misses and again.alteration is first.alteration and again.ik is first.ik
    other_robot = comp.view(dataclasses.replace(s, robot="ur5"))
    assert other_robot.alteration is first.alteration
    assert comp.cache.misses == misses + 1  # only the UR5's IK was computed


def test_two_sessions_keep_their_own_settings(comp, trial_id):
    a = Session(comp, Settings(trial_id, mode="offline", c=0.3))
    b = Session(comp, Settings(trial_id, mode="offline", c=0.3))
    a.update(c=0.8)
    assert a.settings.c == 0.8 and b.settings.c == 0.3
    trial = comp.trial(trial_id)
    for session, c in ((a, 0.8), (b, 0.3)):  # each session shows the library's blend at its own c
        expected = alter(comp.bundle, trial, "offline_exact", e_des=session.settings.e_des, c=c)
        assert session.view.alteration.c[0] == pytest.approx(c)
        np.testing.assert_allclose(session.view.alteration.velocity, expected.velocity, rtol=0, atol=1e-12)
        assert session.view.readout.eps == pytest.approx(expected.eps)
    assert not np.allclose(a.view.alteration.velocity, b.view.alteration.velocity)


@pytest.mark.parametrize("settings", [
    {"mode": "offline", "c": 0.42},
    {"mode": "offline", "c": None},
    {"mode": "online", "t0": 12, "delta_t": 5},
    {"mode": "online", "t0": 10, "delta_t": 20, "e_des": 0},
    {"mode": "online", "scheme": "paper"},
    {"mode": "online", "scheme": "smooth", "t0": 12},
    {"mode": "retimed"},
])
def test_readout_equals_the_library(comp, trial_id, settings):
    s = Settings(trial_id, **settings)
    view = comp.view(s)
    trial = comp.trial(trial_id)
    a = alter(comp.bundle, trial, s.method, e_des=s.e_des, online=OnlineConfig(t0=s.t0, delta_t=s.delta_t),
              c=s.c if s.mode == "offline" else None)
    ik = solve_trajectory(load_robot(s.robot), a.position)
    r = view.readout
    ranges = HumanRanges.from_trials(comp.study)  # the study's own human ranges, computed here anew
    assert r == Readout.of(a, ik, ranges)
    assert r.plausible == all(c.passed for c in check(a, ranges))
    assert ("plausible: **yes**" in r.markdown()) == r.plausible
    assert r.eps == pytest.approx(a.eps) and r.eps_original == pytest.approx(a.eps_original)
    assert r.final_distance_mm == pytest.approx(1000 * a.final_distance)
    assert r.distance_to_human == pytest.approx(a.distance_to_human)
    assert r.success == (a.score > 0.5)
    assert r.ik_residual_max_mm == pytest.approx(1000 * ik.residual.max())
    assert r.unreachable_frames == int((~ik.reachable).sum())
    if s.mode == "offline" and s.c is None:
        assert view.best_c == pytest.approx(a.c[0])


def test_the_retimed_mode_shows_a_usable_stimulus(comp, trial_id):
    view = comp.view(Settings(trial_id, mode="retimed"))
    assert view.settings.method == "offline_retimed"
    r = view.readout
    assert r.success and r.plausible and r.final_distance_mm <= 20.0, r.markdown()


@pytest.mark.parametrize("method", ["offline_exact", "offline_retimed", "online", "online_corrector", "online_smooth",
                                    "online_smooth_corrector"])
def test_settings_for_a_method_run_that_method(trial_id, method):
    assert Settings.for_method(trial_id, method, e_des=0).method == method


def test_a_new_trial_resets_c_to_the_best_and_e_des_to_its_direction(comp, trial_id):
    session = Session(comp, Settings(trial_id, mode="offline", c=0.2))
    other = next(t for t in comp.study if t.id != trial_id and t.label == 1)
    view, changed = session.update(trial_id=other.id)
    assert changed and session.settings.c is None and session.settings.e_des == 0
    library = alter(comp.bundle, other, "offline_exact", e_des=0)  # problem (8), not the app's own cached copy
    assert view.alteration.c[0] == pytest.approx(library.c[0])
    np.testing.assert_allclose(view.alteration.velocity, library.velocity, rtol=0, atol=1e-12)


def test_export_never_leaves_the_folder_and_loads_back(comp, trial_id, tmp_path):
    trial = comp.trial(trial_id)
    hostile = TrialSet([trial.replace(id="../../outside/../../x")], name="hostile")
    c = Computations(comp.bundle, hostile)
    view = c.view(Settings(hostile[0].id, mode="online"))
    out = tmp_path / "exports"
    paths = export_files(view, c.bundle, hostile, out)
    assert len(paths) == 4
    assert all(p.parent == out.resolve() for p in paths)
    assert sorted(p.name for p in out.iterdir()) == sorted(p.name for p in paths)
    assert [p for p in tmp_path.rglob("*") if p.is_file() and p.parent != out.resolve()] == []
    csv = next(p for p in paths if p.suffix == ".csv" and not p.name.endswith("_joints.csv"))
    back = io.read(csv)
    assert len(back) == 1
    np.testing.assert_allclose(back[0].position, view.alteration.position, atol=1e-6)
    c3d = io.read(next(p for p in paths if p.suffix == ".c3d"))
    n = len(c3d[0].position)
    # The C3D reader cuts the reach at the offset speed (40 mm/s): it keeps every sample up to the terminal instant.
    assert n >= signals.terminal_instant(view.alteration.velocity, 0.040) > 0.5 * len(view.alteration.position)
    np.testing.assert_allclose(c3d[0].position, view.alteration.position[:n], atol=1e-4)
    sidecar = json.loads(next(p for p in paths if p.suffix == ".json").read_text())
    assert sidecar["bundle_fingerprint"] == comp.bundle.fingerprint
    assert sidecar["readout"]["eps"] == pytest.approx(view.readout.eps)
    assert sidecar["settings"]["method"] == view.settings.method == "online_smooth"  # the app's default scheme
    assert sidecar["readout"]["plausible"] == view.readout.plausible


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_a_tab_driven_without_a_browser_shows_the_library_readout(comp, trial_id, tmp_path):
    import viser

    from kinencode_app.gui import Tab

    server = viser.ViserServer(host="127.0.0.1", port=_free_port(), verbose=False)
    try:
        tab = Tab(server, comp, robot="panda", out_dir=tmp_path)
        tab.change(mode="offline", c=0.55)
        a = alter(comp.bundle, comp.trial(trial_id), "offline_exact", e_des=tab.session.settings.e_des, c=0.55)
        assert f"ε̂ altered: **{a.eps:.3f}**" in tab.readout.content
        assert f"final distance: {1000 * a.final_distance:.1f} mm" in tab.readout.content
        tab.playing = True
        before = tab.time
        tab.tick(0.1, sync_gui=True)
        assert tab.time == pytest.approx(before + 0.1)
        assert tab.time_slider.value == pytest.approx(round(tab.time, 2))
    finally:
        server.stop()


def test_an_impossible_t0_in_one_tab_is_refused_there_and_the_other_tab_plays_on(comp, trial_id):
    """Issue: a T0 past a trial's end used to be stored, then the shared player raised and stopped every tab."""
    import viser

    from kinencode_app.gui import T0_MAX, Tab
    from kinencode_app.server import Player

    short = min(comp.study, key=lambda t: t.n_samples)
    assert short.n_samples < T0_MAX, "the study needs a trial shorter than the slider's range for this test"
    server = viser.ViserServer(host="127.0.0.1", port=_free_port(), verbose=False)
    try:
        a, b = Tab(server, comp, robot="panda", prefix="/a"), Tab(server, comp, robot="panda", prefix="/b")
        a.change(trial_id=short.id, mode="online")
        assert a.t0.max == short.n_samples  # the slider's range follows the trial
        before = a.session.settings
        a.change(t0=short.n_samples + 1)
        assert a.session.settings == before, "a refused setting must not be stored"
        assert f"trial {short.id}" in a.notice.content and "T0" in a.notice.content
        assert a.t0.value == before.t0 and b.notice.content == ""

        player = Player({1: a, 2: b}, __import__("threading").Lock())
        a.playing = b.playing = True
        a.tick = lambda *args, **kw: (_ for _ in ()).throw(RuntimeError("this tab is broken"))  # any failure
        t_b = b.time
        for _ in range(5):
            player.step(0.02)
        assert player.errors >= 1 and not a.playing
        assert b.playing and b.time == pytest.approx(t_b + 5 * 0.02)
    finally:
        server.stop()


def test_a_new_trial_brings_t0_within_its_length(comp):
    session = Session(comp, Settings(max(comp.study, key=lambda t: t.n_samples).id, t0=60))
    short = min(comp.study, key=lambda t: t.n_samples)
    view, changed = session.update(trial_id=short.id)
    assert changed and session.settings.t0 <= short.n_samples and view.settings == session.settings


def test_websocket_clients_that_behave_like_tabs_get_every_change_answered(app_data):  # noqa: F811
    """The load test's clients, three for a few seconds: every change of c or trial gets its new readout, no errors."""
    from kinencode.bench.load import app_load

    bundle, study = app_data
    load, errors = app_load(bundle, study, tabs=3, seconds=6)
    assert errors["value"] == 0, errors["detail"]
    assert load["detail"]["changes"] >= 3 * 5 and all(np.isfinite(load["detail"]["per_tab_p95_ms"]))
