"""A published page in a real Chromium, opened from disk with every network request refused: nothing is
requested, nothing fails, the canvas is drawn, it plays, and the legend names the trial."""

from __future__ import annotations

import io
import time

import numpy as np
import pytest

from browser import app_data, browser  # noqa: F401  (fixtures)
from conftest import HANG_S

pytestmark = pytest.mark.browser


@pytest.fixture(scope="module")
def published(app_data, tmp_path_factory):  # noqa: F811
    from kinencode_app.publish import publish, write_html
    from kinencode_app.session import Computations
    from kinencode_app.settings import Settings

    comp = Computations(*app_data)
    trial_id = comp.first_trial()
    settings = Settings(trial_id, e_des=comp.default_e_des(comp.trial(trial_id)), robot="panda")
    path = tmp_path_factory.mktemp("published") / "demo.html"
    return write_html(publish(comp, settings, compare=True), path), trial_id


# Label text is rasterised into a glyph atlas, so the page's own text measurements are what the legend drew.
_RECORD_TEXT = """
window.__measured = [];
for (const C of [self.CanvasRenderingContext2D, self.OffscreenCanvasRenderingContext2D]) {
  if (!C) continue;
  const measure = C.prototype.measureText;
  C.prototype.measureText = function (text) { window.__measured.push(String(text)); return measure.call(this, text); };
}
"""


def test_the_page_plays_from_disk_with_the_network_refused(browser, published, tmp_path):  # noqa: F811
    from PIL import Image

    path, trial_id = published
    context = browser.new_context(viewport={"width": 1200, "height": 800})
    refused, errors = [], []

    def route(r):
        if r.request.url.startswith("file://"):
            r.continue_()
        else:
            refused.append(r.request.url)
            r.abort()

    context.route("**/*", route)
    context.add_init_script(_RECORD_TEXT)
    page = context.new_page()
    page.on("pageerror", lambda e: errors.append(str(e)))
    try:
        page.goto(path.as_uri())
        page.wait_for_selector("canvas", timeout=1000 * HANG_S)
        page.wait_for_function(f"window.__measured.some(t => t.includes({trial_id!r}))", timeout=1000 * HANG_S)
        page.wait_for_timeout(2000)

        def shot():
            return np.asarray(Image.open(io.BytesIO(page.screenshot())).convert("RGB"), dtype=np.int16)

        # Software WebGL on a loaded 2-core machine can draw under one frame a second: a later screenshot, taken a
        # second apart up to 20 s, must show another frame.
        a, deadline = shot(), time.monotonic() + 20.0
        while True:
            page.wait_for_timeout(1000)
            b = shot()
            if np.abs(a - b).max() > 30 or time.monotonic() > deadline:
                break
        assert refused == [] and errors == []
        assert a.std() > 10, "the canvas is drawn, not blank"
        assert np.abs(a - b).max() > 30, "screenshots a second apart differ within 20 s: it plays"
        assert any(f"trial {trial_id} · online" in t for t in page.evaluate("window.__measured"))
    except AssertionError:
        page.screenshot(path=str(tmp_path / "published.png"))
        raise
    finally:
        context.close()
