"""Fixtures for the app tests: the embedded study and bundle, an in-process server on a free port, and Playwright
pages in Debian's Chromium (skipped with a reason when it is missing, failing instead under CI: see ``require``)."""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import shutil
import socket
from collections.abc import Iterator
from pathlib import Path

import pytest
from conftest import require

CHROMIUM = os.environ.get("KINENCODE_CHROMIUM", "/usr/bin/chromium")
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
                 "--disable-background-networking", "--disable-component-update"]


@pytest.fixture(scope="session")
def app_data():
    """(bundle, study): the embedded defaults, or $KINENCODE_TEST_BUNDLE / $KINENCODE_TEST_STUDY when set."""
    from kinencode import io
    from kinencode.model.bundle import load_bundle
    from kinencode_assets import DEFAULT_BUNDLE, DEFAULT_STUDY

    bundle_dir = Path(os.environ.get("KINENCODE_TEST_BUNDLE", DEFAULT_BUNDLE))
    study_path = Path(os.environ.get("KINENCODE_TEST_STUDY", DEFAULT_STUDY))
    require((bundle_dir / "manifest.json").is_file() and study_path.is_file(),
            f"no embedded study and bundle ({study_path}, {bundle_dir}); run `kinencode train` "
            "or set KINENCODE_TEST_BUNDLE and KINENCODE_TEST_STUDY")
    return load_bundle(bundle_dir), io.read(study_path)


def free_port() -> int:
    """A port nobody listens on right now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture(scope="module")
def app(app_data, tmp_path_factory):
    """The app served in-process on 127.0.0.1 and a free port, exports into a temporary folder; stopped after."""
    from kinencode_app.server import App

    bundle, study = app_data
    running = App(bundle, study, robot="panda", port=free_port(), out_dir=tmp_path_factory.mktemp("exports"))
    yield running
    running.stop()


@pytest.fixture(scope="module")
def browser():
    """Debian's Chromium through Playwright."""
    require(shutil.which(CHROMIUM) is not None or Path(CHROMIUM).is_file(),
            f"Chromium not found at {CHROMIUM} (apt-get install chromium; .ci/run does)")
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        require(False, "the playwright Python package is not installed (pip install -e '.[test]')")
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS)
        yield b
        b.close()


COUNT_DRAWS = """
window.__draws = 0;
for (const C of [self.WebGLRenderingContext, self.WebGL2RenderingContext]) {
  if (!C) continue;
  for (const name of ["drawArrays", "drawElements", "drawArraysInstanced", "drawElementsInstanced"]) {
    const draw = C.prototype[name];
    if (draw) C.prototype[name] = function (...args) { window.__draws += 1; return draw.apply(this, args); };
  }
}
"""
"""An init script: ``window.__draws`` counts the page's WebGL draw calls (viser's scene is drawn with them)."""


def draws(page) -> int:
    """The WebGL draw calls the page made so far (a page with :data:`COUNT_DRAWS`)."""
    return int(page.evaluate("window.__draws"))


def next_draw(page, after: int) -> None:
    """Block until the page drew more than ``after`` WebGL calls in all (only a hang reaches the cap)."""
    from conftest import HANG_S

    page.wait_for_function(f"window.__draws > {int(after)}", timeout=1000 * HANG_S)


def open_page(browser, app, tmp_path: Path, *, name: str = "page"):
    """A new tab on the app, waited for until its session exists (the client sent its camera); returns (page, tab)."""
    from conftest import HANG_S

    context = browser.new_context(viewport={"width": 1400, "height": 900}, accept_downloads=True)
    context.add_init_script(COUNT_DRAWS)
    page = context.new_page()
    before = set(app.tabs)
    page.goto(app.url)
    tab = app.wait_for_tab(before, HANG_S)  # the server opens the tab when the client connects
    if tab is None:
        page.screenshot(path=str(tmp_path / f"{name}-no-session.png"))
        raise AssertionError(f"no session appeared for {name} within {HANG_S:.0f} s")
    page.get_by_text("Readout").first.wait_for(timeout=1000 * HANG_S)
    return page, tab


@contextlib.contextmanager
def busy_cores() -> Iterator[None]:
    """A loaded machine: one busy process per core (``os.cpu_count()``) for the duration, stopped after."""
    stop = multiprocessing.Event()
    procs = [multiprocessing.Process(target=_spin, args=(stop,), daemon=True) for _ in range(os.cpu_count() or 1)]
    for p in procs:
        p.start()
    try:
        yield
    finally:
        stop.set()
        for p in procs:
            p.join(timeout=HANG_S_JOIN)


HANG_S_JOIN = 30.0
"""How long a stopped busy process may take to notice (only a hang reaches it)."""


def _spin(stop) -> None:
    while not stop.is_set():
        pass
