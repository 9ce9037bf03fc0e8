"""The app's session logic without a browser: the cache, independent sessions, readouts equal to the library's
figures, exports that stay in their folder and load back, and a tab driven with the server as its target."""

from __future__ import annotations

import dataclasses
import json
import socket
import time

import numpy as np
import pytest
from browser import app_data, busy_cores  # noqa: F401  (fixture: the embedded study and bundle, or a skip)

from kinencode import io, signals
from kinencode.alter.alteration import DELTA_POS
from kinencode.alter.online import OnlineConfig
from kinencode.alter.registry import alter
from kinencode.model.plausibility import HumanRanges, check
from kinencode.robots.ik import solve_trajectory
from kinencode.robots.registry import load_robot
from kinencode.stimuli import human_ranges
from kinencode.stimuli.precomputed import stored_results
from kinencode.stimuli.rank import rank_trials, trial_rows, usable
from kinencode.trials import TrialSet
from kinencode_app.export import export_files
from kinencode_app.gui import Tab
from kinencode_app.readout import Readout
from kinencode_app.session import Computations, Session
from kinencode_app.settings import Settings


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
        tab.toggle_play()
        wall, start = tab.anchor
        tab.tick(sync_gui=True, now=wall + 0.1)
        assert tab.time == pytest.approx(start + 0.1)
        assert tab.time_slider.value == pytest.approx(round(tab.time, 2))
        # Ticks missed (a loaded machine) do not hold the movement back: the next one shows the wall clock's frame.
        tab.tick(sync_gui=False, now=wall + 0.5)
        assert tab.time == pytest.approx(start + 0.5) and tab.shown[1] == tab.frame == int(round(tab.time / a.trial.dt))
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
        t_b = b.shown[0]
        for _ in range(5):
            player.step()
        assert player.errors >= 1 and not a.playing
        assert b.playing and b.shown[0] > t_b, "the other tab was drawn on"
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


def _fresh_checks(comp, s):
    """The alteration of settings and its plausibility checks, computed here afresh (not through the app)."""
    a = alter(comp.bundle, comp.trial(s.trial_id), s.method, e_des=s.e_des,
              online=OnlineConfig(t0=s.t0, delta_t=s.delta_t))
    return a, check(a, human_ranges(comp.study))


def test_a_trial_opens_on_its_most_usable_method_by_the_ranking(comp, trial_id):
    """The opening method is the ranking's first row for the trial, the stored rows and rows computed afresh agree,
    and the verdict is :func:`usable` of that row."""
    e_des = comp.default_e_des(comp.trial(trial_id))
    methods = comp.app_methods(e_des)
    stored = trial_rows(comp.bundle, comp.study, trial_id, methods, e_des=e_des)
    fresh = trial_rows(comp.bundle, comp.study, trial_id, methods, e_des=e_des, stored=False)
    assert [r.method for r in stored] == [r.method for r in fresh]
    assert [usable(r) for r in stored] == [usable(r) for r in fresh]
    s = comp.opening(trial_id)
    assert s.method == stored[0].method and s.e_des == e_des
    view = Session(comp, s).view
    a, checks = _fresh_checks(comp, s)
    by_checks = all(c.passed for c in checks) and a.success and a.final_distance <= DELTA_POS
    assert view.verdict.usable == by_checks == usable(stored[0])
    if any(usable(r) for r in stored):
        assert by_checks, "the trial has a usable method: it opens on one"


def test_the_verdict_names_each_failing_check_with_its_figure_and_the_human_range(comp, trial_id):
    s = Settings(trial_id, e_des=comp.default_e_des(comp.trial(trial_id)), mode="online", scheme="paper")
    view = Session(comp, s).view
    a, checks = _fresh_checks(comp, s)
    failing = [c for c in checks if not c.passed]
    assert failing, "the paper's scheme fails some check on this trial (its usable rate is 0 on the test split)"
    text = view.verdict.markdown()
    assert text.startswith("**Not usable** · `online`")
    for c in failing:
        assert f"{c.name}: FAIL ({c.value:.4g}" in text and f"human {c.low:.4g}–{c.high:.4g}" in text, c.name
    for c in checks:
        if c.passed:
            assert f"{c.name}: FAIL" not in text
    assert ("encodes: FAIL" in text) == (not a.success)
    assert ("end point: FAIL" in text) == (a.final_distance > DELTA_POS)


def test_a_trial_without_a_usable_method_opens_with_the_failing_checks_named(comp):
    """Wherever no method the app shows is usable for a trial, its first view says which checks fail."""
    e_des = 1
    rows = rank_trials(comp.bundle, comp.study, methods=comp.app_methods(e_des), e_des=e_des)
    by_trial: dict[str, list] = {}
    for r in rows:
        by_trial.setdefault(r.trial, []).append(r)
    hopeless = sorted(t for t, rs in by_trial.items() if not any(usable(r) for r in rs))
    if not hopeless:
        pytest.skip("every trial has a usable method in this study")
    s = comp.opening(hopeless[0])
    view = Session(comp, s).view
    a, checks = _fresh_checks(comp, s)
    assert not view.verdict.usable
    text = view.verdict.markdown()
    assert text.startswith("**Not usable**")
    assert all(c.name + ": FAIL" in text for c in checks if not c.passed)


def test_the_evaluation_readings_are_shown_where_the_bundle_stores_them(comp, trial_id):
    s = comp.opening(trial_id)
    judged = stored_results(comp.bundle, comp.study).evaluation(s.method, s.e_des)
    if judged is None:
        pytest.skip("this bundle stores no evaluation (kinencode rank --bundle adds it)")
    text = Session(comp, s).view.verdict.markdown()
    assert f"usable in {judged['usable_rate']:.3f} of trials" in text
    assert f"discriminability {judged['discriminability']:.3f}" in text and f"n = {judged['n']}" in text


def test_playback_shows_the_frame_of_the_wall_clock_on_a_loaded_machine(comp, trial_id):
    """With every core busy, the frame the player last drew is the frame of the wall-clock time since Play within
    100 ms (the median over instants sampled for 6 s, six loops of the movement), and it does not fall behind from
    loop to loop: the frame comes from elapsed time, so a late tick is never carried into the next loop (a sum of
    ticks restarted at each loop falls further behind with each)."""
    import threading

    import viser

    from kinencode_app.server import Player

    server = viser.ViserServer(host="127.0.0.1", port=_free_port(), verbose=False)
    player = None
    try:
        tab = Tab(server, comp, robot="panda")
        view = tab.session.view
        period = view.n_frames * view.dt
        player = Player({1: tab}, threading.Lock())
        with busy_cores():
            player.start()
            tab.toggle_play()
            wall, start = tab.anchor
            lags = []
            for k in range(1, 61):  # sampled at wall-clock instants: 60 samples over 6 s
                time.sleep(max(0.0, wall + 0.1 * k - time.perf_counter()))
                now = time.perf_counter()
                _, frame = tab.shown
                expected = ((now - wall) + start) % period
                lags.append(min(abs(frame * view.dt - expected), period - abs(frame * view.dt - expected)))
        figures = (f"lag median {1000 * np.median(lags):.0f} ms, 90th percentile {1000 * np.percentile(lags, 90):.0f} "
                   f"ms, first second {1000 * np.median(lags[:10]):.0f} ms, last {1000 * np.median(lags[-10:]):.0f} ms")
        assert np.median(lags) <= 0.1, figures
        assert np.median(lags[-10:]) <= np.median(lags[:10]) + 0.05, f"it falls behind: {figures}"
    finally:
        if player is not None:
            player.stop()
        server.stop()
