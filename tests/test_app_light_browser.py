"""The light scene is picked per tab from the WebGL renderer the page reports: headless Chromium renders with
SwiftShader, so its tab switches (with a notice) and still shows the alteration; with auto_light off it stays full."""

from __future__ import annotations

import pytest
from browser import app, app_data, browser, free_port, open_page  # noqa: F401  (fixtures)
from conftest import HANG_S

from kinencode_app.rendering import is_software, plain
from kinencode_app.scene import LIGHT_MAX_FACES


@pytest.mark.parametrize("renderer, software", [
    ("ANGLE (Google, Vulkan 1.3.0 (SwiftShader Device (Subzero) (0x0000C0DE)), SwiftShader driver)", True),
    ("llvmpipe (LLVM 15.0.6, 256 bits)", True),
    ("Microsoft Basic Render Driver", False),  # not in viser's list: a missed switch, never a wrong one
    ("ANGLE (NVIDIA, NVIDIA GeForce RTX 3060 Direct3D11 vs_5_0 ps_5_0, D3D11)", False),
    ("Apple M2", False),
    (None, False),
])
def test_only_a_named_software_renderer_counts_as_software(renderer, software):
    assert is_software(renderer) is software


def test_the_renderer_is_shown_as_plain_text():
    assert plain("SwiftShader <img src=x onerror=alert(1)> `x` **y**" + "z" * 200) == (
        "SwiftShader img srcx onerroralert(1) x y" + "z" * 200)[:120]


@pytest.mark.browser
def test_a_software_rendering_page_switches_to_the_light_scene(browser, app, tmp_path):  # noqa: F811
    from playwright.sync_api import expect

    page, tab = open_page(browser, app, tmp_path)
    try:
        assert tab.scene_picked.wait(HANG_S)  # the server asked the browser for its renderer and chose
        expect(page.get_by_text("Light scene", exact=False).first).to_be_visible(timeout=1000 * HANG_S)
        assert "swiftshader" in tab.renderer.lower()
        assert tab.scene.max_faces == LIGHT_MAX_FACES and tab.scene.robot_name == tab.session.settings.robot
        readout = tab.session.view.readout
        expect(page.locator("li", has_text="ε̂ altered:")).to_have_text(f"ε̂ altered: {readout.eps:.3f}")
    finally:
        page.context.close()


@pytest.mark.browser
def test_without_auto_light_the_page_keeps_the_full_scene(browser, app_data, tmp_path):  # noqa: F811
    from kinencode_app.server import App

    bundle, study = app_data
    full = App(bundle, study, robot="panda", port=free_port(), out_dir=None, auto_light=False)
    try:
        page, tab = open_page(browser, full, tmp_path)
        assert tab.scene_picked.wait(HANG_S)  # chosen without asking the browser
        assert tab.renderer is None and tab.scene.max_faces is None
        assert page.get_by_text("Light scene", exact=False).count() == 0
        page.context.close()
    finally:
        full.stop()
