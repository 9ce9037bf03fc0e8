"""The app in a real Chromium (Playwright): the page connects, the controls exist, each control changes the readout
to what :func:`kinencode.alter.alteration.alter` computes for those settings, two tabs keep their own state, an export
downloads files the readers load back, and the scene's screenshot shows the arm and the paths."""

from __future__ import annotations

import json
import re
import time

import numpy as np
import pytest
from browser import app, app_data, browser, draws, next_draw, open_page  # noqa: F401  (fixtures)
from conftest import HANG_S

from kinencode import io
from kinencode.alter.online import OnlineConfig
from kinencode.alter.registry import alter

pytestmark = pytest.mark.browser

LABELS = ("Trial", "Participant", "Label", "e_des", "Mode", "Scheme", "c", "Best c", "T0", "ΔT", "Corrector", "Robot",
          "Ghost (human path)", "Play", "Time [s]", "Speed", "Loop", "Readout", "Export")


@pytest.fixture(scope="module")
def page(browser, app, tmp_path_factory):  # noqa: F811
    folder = tmp_path_factory.mktemp("page")
    p, tab = open_page(browser, app, folder)
    yield p, tab
    p.context.close()


def _row(page, label: str):
    """The GUI row holding the control labelled ``label``."""
    return page.locator("label", has_text=re.compile(f"^{re.escape(label)}$")).first.locator("xpath=../../..")


def _set_number(page, label: str, value) -> None:
    box = _row(page, label).locator("input").last
    box.fill(str(value))
    box.press("Enter")


def _choose(page, label: str, option: str) -> None:
    # no_wait_after: a dropdown navigates nowhere, and waiting for "scheduled navigations" stalls a loaded machine
    page.get_by_label(label, exact=True).click(no_wait_after=True)
    page.get_by_role("option", name=option, exact=True).click(no_wait_after=True)


def _disabled(page, label: str) -> bool:
    """Whether the control is disabled as the page shows it: a slider by its thumb (viser leaves a disabled
    slider's number box enabled), anything else by its input."""
    row = _row(page, label)
    thumb = row.locator("[role=slider]")
    if thumb.count():
        return thumb.first.get_attribute("aria-disabled") == "true"
    return row.locator("input").last.is_disabled()


def _expect_readout(page, a) -> None:
    from playwright.sync_api import expect

    readout = page.locator("li", has_text="ε̂ altered:")
    expect(readout).to_have_text(f"ε̂ altered: {a.eps:.3f}", timeout=1000 * HANG_S)
    expect(page.locator("li", has_text="final distance:")).to_have_text(
        f"final distance: {1000 * a.final_distance:.1f} mm", timeout=1000 * HANG_S)
    expect(page.locator("li", has_text="ε̂ original:")).to_have_text(f"ε̂ original: {a.eps_original:.3f}")


def _verdict_text(page) -> str:
    """The verdict line as the page shows it (the first markdown of the panel)."""
    from playwright.sync_api import expect

    line = page.get_by_text(re.compile(r"^(Usable|Not usable) · ")).first
    expect(line).to_be_visible(timeout=1000 * HANG_S)
    return line.inner_text()


def test_a_new_tab_first_shows_a_usable_movement_and_says_so(browser, app, tmp_path):  # noqa: F811
    """The first view of a new tab is usable by the checks (computed here afresh) wherever the opening trial has a
    usable method by the ranking; the verdict line says so, or names every failing check otherwise."""
    from kinencode.model.plausibility import check
    from kinencode.stimuli import human_ranges
    from kinencode.stimuli.rank import trial_rows, usable

    p, tab = open_page(browser, app, tmp_path, name="first-view")
    try:
        comp, s = app.computations, tab.session.settings
        a = alter(comp.bundle, comp.trial(s.trial_id), s.method, e_des=s.e_des, online=OnlineConfig(s.t0, s.delta_t))
        _expect_readout(p, a)
        checks = check(a, human_ranges(comp.study))
        ok = all(c.passed for c in checks) and a.success and a.ends_on_object
        rows = trial_rows(comp.bundle, comp.study, s.trial_id, comp.app_methods(s.e_des), e_des=s.e_des)
        text = _verdict_text(p)
        p.screenshot(path=str(tmp_path / "first-view.png"))
        if any(usable(r) for r in rows):
            assert ok, f"the trial has a usable method, yet the first view ({s.method}) is not usable: {checks}"
            assert text.startswith(f"Usable · {s.method}"), text
        else:
            assert text.startswith(f"Not usable · {s.method}"), text
            assert all(f"{c.name}: FAIL" in text for c in checks if not c.passed), text
    finally:
        p.context.close()


def test_the_verdict_line_names_each_failing_check_of_the_movement_shown(page, app):  # noqa: F811
    from kinencode.model.plausibility import check
    from kinencode.stimuli import human_ranges

    p, tab = page
    comp = app.computations
    _choose(p, "Mode", "online")
    _choose(p, "Scheme", "paper")  # as published: usable in none of the test trials
    s = tab.session.settings
    a = alter(comp.bundle, comp.trial(s.trial_id), "online", e_des=s.e_des, online=OnlineConfig(s.t0, s.delta_t))
    _expect_readout(p, a)
    failing = [c for c in check(a, human_ranges(comp.study)) if not c.passed]
    assert failing
    text = _verdict_text(p)
    assert text.startswith("Not usable · online"), text
    for c in failing:
        assert f"{c.name}: FAIL ({c.value:.4g}" in text and f"human {c.low:.4g}–{c.high:.4g}" in text, (c, text)
    _choose(p, "Scheme", "smooth")


def test_the_page_connects_and_shows_every_control(page, app):  # noqa: F811
    p, tab = page
    assert tab.session.settings.trial_id in app.computations.study.ids
    for label in LABELS:
        assert p.get_by_text(label, exact=True).count() >= 1, f"no control labelled {label!r}"
    assert p.get_by_text("c(t), the correction α(t) or gain, and ε̂(t) of the signal so far").count() == 1


def test_choosing_another_trial_shows_its_alteration(page, app):  # noqa: F811
    p, tab = page
    comp = app.computations
    current = tab.session.settings.trial_id
    other = next(s for s in comp.summaries() if s.trial_id != current and s.label == 0)
    method = tab.session.settings.method  # another trial keeps the mode, scheme and corrector
    _choose(p, "Trial", other.option)
    a = alter(comp.bundle, comp.trial(other.trial_id), method, e_des=1, online=OnlineConfig(10, 10))
    _expect_readout(p, a)
    assert tab.session.settings.trial_id == other.trial_id


def test_moving_c_offline_shows_the_blend_at_that_c(page, app):  # noqa: F811
    p, tab = page
    comp = app.computations
    _choose(p, "Mode", "offline")
    trial = comp.trial(tab.session.settings.trial_id)
    _expect_readout(p, alter(comp.bundle, trial, "offline_exact", e_des=1))  # offline starts at the best c
    _set_number(p, "c", 0.37)
    _expect_readout(p, alter(comp.bundle, trial, "offline_exact", e_des=1, c=0.37))
    p.get_by_role("button", name="Best c").click()
    _expect_readout(p, alter(comp.bundle, trial, "offline_exact", e_des=1))


def test_online_with_another_delta_t_shows_the_stream_for_it(page, app):  # noqa: F811
    p, tab = page
    comp = app.computations
    _choose(p, "Mode", "online")
    _set_number(p, "ΔT", 5)
    trial = comp.trial(tab.session.settings.trial_id)
    _expect_readout(p, alter(comp.bundle, trial, "online_smooth", e_des=1, online=OnlineConfig(t0=10, delta_t=5)))
    _choose(p, "Scheme", "paper")  # the paper's scheme, as published, is still one choice away
    _expect_readout(p, alter(comp.bundle, trial, "online", e_des=1, online=OnlineConfig(t0=10, delta_t=5)))
    _choose(p, "Scheme", "smooth")


def test_the_retimed_mode_shows_the_retimed_stimulus_and_disables_what_it_does_not_use(page, app):  # noqa: F811
    p, tab = page
    comp = app.computations
    _choose(p, "Mode", "retimed")
    trial = comp.trial(tab.session.settings.trial_id)
    _expect_readout(p, alter(comp.bundle, trial, "offline_retimed", e_des=1))
    for label in ("c", "T0", "ΔT", "Scheme", "Corrector"):
        assert _disabled(p, label), label
    _choose(p, "Mode", "online")
    _expect_readout(p, alter(comp.bundle, trial, "online_smooth", e_des=1, online=OnlineConfig(t0=10, delta_t=5)))


def test_the_corrector_toggle_shows_the_corrected_stream(page, app):  # noqa: F811
    p, tab = page
    comp = app.computations
    box = p.get_by_label("Corrector", exact=True)
    s = tab.session.settings
    if not comp.corrector_available(s.scheme, s.e_des):
        assert box.is_disabled()
        pytest.skip(f"the bundle has no {s.scheme} corrector for e_des={s.e_des}: the toggle is disabled, "
                    "as it should be")
    box.check()
    trial = comp.trial(s.trial_id)
    _expect_readout(p, alter(comp.bundle, trial, "online_smooth_corrector", e_des=1,
                             online=OnlineConfig(t0=10, delta_t=5)))
    box.uncheck()
    _expect_readout(p, alter(comp.bundle, trial, "online_smooth", e_des=1, online=OnlineConfig(t0=10, delta_t=5)))


def test_two_pages_keep_independent_state(page, browser, app, tmp_path):  # noqa: F811
    p1, tab1 = page
    before = tab1.session.settings
    text_before = p1.locator("li", has_text="ε̂ altered:").inner_text()
    p2, tab2 = open_page(browser, app, tmp_path, name="second")
    try:
        assert tab2 is not tab1 and tab2.session is not tab1.session
        comp = app.computations
        trial2 = comp.trial(tab2.session.settings.trial_id)
        _choose(p2, "Mode", "offline")
        # switching to offline moves c to the best c: wait for that reply before typing, or it overwrites the 0.8
        _expect_readout(p2, alter(comp.bundle, trial2, "offline_exact", e_des=tab2.session.settings.e_des))
        _set_number(p2, "c", 0.8)
        _expect_readout(p2, alter(comp.bundle, trial2, "offline_exact", e_des=tab2.session.settings.e_des, c=0.8))
        assert tab1.session.settings == before
        assert p1.locator("li", has_text="ε̂ altered:").inner_text() == text_before
    finally:
        p2.context.close()


def test_export_downloads_files_that_load_back(page, app, tmp_path):  # noqa: F811
    p, tab = page
    p.get_by_text("Export", exact=True).click()
    downloads = []
    p.on("download", lambda d: downloads.append(d))
    p.get_by_role("button", name=re.compile("Download CSV")).click()
    if len(downloads) < 4:  # events are delivered while Playwright waits: the ones before arrived in click()
        p.wait_for_event("download", predicate=lambda _: len(downloads) >= 4, timeout=1000 * HANG_S)
    names = sorted(d.suggested_filename for d in downloads)
    assert len(names) == 4, names
    saved = {}
    for d in downloads:
        path = tmp_path / d.suggested_filename
        d.save_as(path)
        saved[path.name] = path
    view = tab.session.view
    csv = next(v for k, v in saved.items() if k.endswith(".csv") and not k.endswith("_joints.csv"))
    back = io.read(csv)
    np.testing.assert_allclose(back[0].position, view.alteration.position, atol=1e-6)
    c3d = io.read(next(v for k, v in saved.items() if k.endswith(".c3d")))
    n = len(c3d[0].position)
    np.testing.assert_allclose(c3d[0].position, view.alteration.position[:n], atol=1e-4)
    joints = next(v for k, v in saved.items() if k.endswith("_joints.csv")).read_text().splitlines()
    assert joints[0].startswith("t,") and len(joints) == 1 + len(view.ik.q)
    sidecar = json.loads(next(v for k, v in saved.items() if k.endswith(".json")).read_text())
    assert sidecar["bundle_fingerprint"] == app.computations.bundle.fingerprint
    assert sidecar["readout"]["eps"] == pytest.approx(view.readout.eps)
    # The export wrote exactly the downloaded files into the app's folder, byte for byte, and nothing else.
    assert sorted(f.name for f in app.out_dir.iterdir()) == names
    assert all((app.out_dir / name).read_bytes() == path.read_bytes() for name, path in saved.items())


def test_the_scene_screenshot_shows_the_arm_and_paths(page, tmp_path):
    from PIL import Image

    p, tab = page
    shot = tmp_path / "scene.png"

    def counts():
        """The scene region's blue (altered path), red (human path) and grey (arm) pixels in a new screenshot."""
        p.screenshot(path=str(shot))
        img = np.asarray(Image.open(shot).convert("RGB")).astype(int)
        scene = img[: int(0.6 * img.shape[0]), : int(0.7 * img.shape[1])]  # left of the panel, above the plots
        r, g, b = scene[..., 0], scene[..., 1], scene[..., 2]
        blue = (b > 170) & (r < 90) & (g < 140)
        red = (r > 170) & (g < 90) & (b < 90)
        grey = (abs(r - g) < 8) & (abs(g - b) < 8) & (r > 120) & (r < 235)
        return scene, blue, red, grey

    # The page draws the scene when its WebGL gets to it (software here, slow under load): a new screenshot after
    # each new drawing of the page, until the paths and the arm are there (only a hang reaches HANG_S).
    deadline = time.monotonic() + HANG_S
    drawn = draws(p)
    scene, blue, red, grey = counts()
    while not (blue.sum() > 150 and red.sum() > 50 and grey.sum() > 2000) and time.monotonic() < deadline:
        next_draw(p, drawn)
        drawn = draws(p)
        scene, blue, red, grey = counts()
    assert scene.std() > 10, f"blank scene ({shot})"
    assert blue.sum() > 150, f"altered path not visible ({blue.sum()} blue pixels, {shot})"
    assert red.sum() > 50, f"human path not visible ({red.sum()} red pixels, {shot})"
    assert grey.sum() > 2000, f"arm not visible ({grey.sum()} grey pixels, {shot})"
