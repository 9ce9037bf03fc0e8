"""The app as the person feels it, in a real headless Chromium (software WebGL here, as in a VM without a GPU).

Two figures per scene (the full one, and the light one of ``serve --light``):

* ``change_c``: from the first input event of a new c in the page (typing in the slider's number box, or the
  Enter that commits it, stamped by capturing listeners on the document) to the arrival in the page of the
  websocket message that carries the new readout (viser reads its websocket in a worker, which decodes each batch
  and posts it to the page: a listener on that worker, installed before the page's scripts run, stamps the batch
  holding the readout's update when the page receives it). Both are ``performance.now()`` of the page: the figure
  is the page's send, the network, the server's computation and the worker's decoding. The detail adds the time
  until the readout's new text is in the page (a MutationObserver): viser applies the messages it received at its
  next animation frame, so that figure also waits for the WebGL frame being drawn.
* ``fps``: animation frames the page draws per second at 1280×800 (``requestAnimationFrame`` counted over 5 s).
"""

from __future__ import annotations

import re
import shutil
import socket
import statistics
from pathlib import Path
from typing import Any

import numpy as np

from kinencode.bench.records import Record, record
from kinencode.model.bundle import Bundle
from kinencode.trials import TrialSet

__all__ = ["CHROMIUM", "CHROMIUM_ARGS", "measure_page", "run"]

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
                 "--disable-background-networking", "--disable-component-update"]
VIEWPORT = {"width": 1280, "height": 800}

_ARRIVALS = """(() => {
  // Before the page's scripts: every worker the page creates (viser's websocket client is one) reports the
  // message batches it posts, and the one carrying the readout's new text is stamped on arrival.
  window.__kinArrive = [];
  const Native = window.Worker;
  window.Worker = class extends Native {
    constructor(...args) {
      super(...args);
      this.addEventListener('message', (e) => {
        const d = e.data;
        if (!d || d.type !== 'message_batch') return;
        for (const m of d.messages || []) {
          if (m.type === 'GuiUpdateMessage' && JSON.stringify(m.updates || {}).includes('altered:')) {
            window.__kinArrive.push(performance.now());
            return;
          }
        }
      });
    }
  };
})();"""

_WATCH = """() => {
  window.__kin = {enter: [], readout: []};
  const stamp = () => window.__kin.enter.push(performance.now());
  document.addEventListener('input', stamp, true);
  document.addEventListener('keydown', e => { if (e.key === 'Enter') stamp(); }, true);
  const li = [...document.querySelectorAll('li')].find(x => x.textContent.startsWith('ε̂ altered:'));
  new MutationObserver(() => window.__kin.readout.push(performance.now()))
    .observe(li.closest('div'), {subtree: true, characterData: true, childList: true});
}"""

_FPS = """(ms) => new Promise(resolve => {
  let n = 0; const t0 = performance.now();
  function tick(t) { n++; if (t - t0 < ms) requestAnimationFrame(tick); else resolve(n * 1000 / (t - t0)); }
  requestAnimationFrame(tick);
})"""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def measure_page(bundle: Bundle, study: TrialSet, *, light: bool, n_changes: int = 20,
                 fps_seconds: float = 5.0) -> dict[str, Any]:
    """One app (full or light scene) in one Chromium page: change-c times [ms] and frames per second."""
    from playwright.sync_api import sync_playwright

    from kinencode_app.server import App

    # The full scene stays full in this software-rendering Chromium: it is the figure to compare against.
    app = App(bundle, study, robot="panda", port=_free_port(), out_dir=None, light=light, auto_light=False)
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS)
            context = browser.new_context(viewport=VIEWPORT)
            context.add_init_script(_ARRIVALS)
            page = context.new_page()
            page.goto(app.url)
            page.locator("li", has_text="ε̂ altered:").first.wait_for(timeout=120_000)
            page.wait_for_timeout(2000)  # the first frames compile shaders: not what is measured
            fps = float(page.evaluate(_FPS, int(1000 * fps_seconds)))
            page.get_by_label("Mode", exact=True).click()
            page.get_by_role("option", name="offline", exact=True).click()
            page.locator("li", has_text="ε̂ altered:").first.wait_for()
            page.wait_for_timeout(1000)
            page.evaluate(_WATCH)
            row = page.locator("label", has_text=re.compile(r"^c$")).first.locator("xpath=../../..")
            box = row.locator("input").last  # the slider's number box
            rng = np.random.default_rng(0)
            values = rng.permutation(np.round(np.linspace(0.05, 0.95, 91), 2))[:n_changes]
            latencies, shown = [], []
            for c in values:
                marks = page.evaluate("() => [window.__kin.enter.length, window.__kin.readout.length, "
                                      "window.__kinArrive.length]")
                box.fill(f"{c:.2f}")
                box.press("Enter")
                page.wait_for_function(f"() => window.__kin.readout.length > {marks[1]} && "
                                       f"window.__kinArrive.length > {marks[2]}", timeout=30_000)
                page.wait_for_timeout(150)  # the readout's last mutation of this change
                enter, readout, arrive = page.evaluate("() => [window.__kin.enter, window.__kin.readout, "
                                                       "window.__kinArrive]")
                start = enter[marks[0]]  # the first input event of this change
                latencies.append(min(t for t in arrive[marks[2]:] if t >= start) - start)
                shown.append(min(t for t in readout[marks[1]:] if t >= start) - start)
            browser.close()
    finally:
        app.stop()
    return {"fps": fps, "change_c_ms": latencies, "readout_shown_ms": shown, "light": light}


def run(bundle: Bundle, study: TrialSet, repeats: int, quick: bool) -> list[Record]:
    """The ``browser`` group: ``app.browser.change_c_p95``, ``app.browser.fps`` and ``app.browser.fps_light``."""
    if shutil.which(CHROMIUM) is None and not Path(CHROMIUM).is_file():
        return [record("app.browser.change_c_p95", float("nan"), "ms", skipped=f"no Chromium at {CHROMIUM}")]
    n = 3 if quick else 20
    light = measure_page(bundle, study, light=True, n_changes=n, fps_seconds=1.0 if quick else 5.0)
    common = {"viewport": f"{VIEWPORT['width']}x{VIEWPORT['height']}", "renderer": "headless Chromium, SwiftShader"}

    def stats(ms: list[float]) -> dict[str, float]:
        return {"median_ms": statistics.median(ms), "p95_ms": float(np.percentile(ms, 95)), "n": len(ms)}

    if quick:  # a check that the page runs: the scene serve gives this browser only (the full one takes ~25 s more)
        return [record("app.browser.change_c_p95", stats(light["change_c_ms"])["p95_ms"], "ms", **common,
                       **stats(light["change_c_ms"]), scene="light", quick=True, target_ms=50.0),
                record("app.browser.fps_light", light["fps"], "frames/s", **common, quick=True, target=15.0)]
    full = measure_page(bundle, study, light=False, n_changes=n, fps_seconds=5.0)
    return [
        # The value is the scene `kinencode serve` gives this browser: it reports software WebGL, so the light one.
        record("app.browser.change_c_p95", stats(light["change_c_ms"])["p95_ms"], "ms", **common,
               **stats(light["change_c_ms"]), scene="light (picked for a software-rendering browser)",
               full_scene=stats(full["change_c_ms"]), target_ms=50.0,
               readout_shown=stats(full["readout_shown_ms"]), readout_shown_light=stats(light["readout_shown_ms"]),
               what="first input event of a new c -> arrival in the page of the message carrying the new readout "
                    "(send, network, server, decoding); readout_shown: until its text is in the page (next frame)"),
        record("app.browser.fps", full["fps"], "frames/s", **common, what="requestAnimationFrame rate, full scene"),
        record("app.browser.fps_light", light["fps"], "frames/s", **common, baseline="app.browser.fps",
               ratio=light["fps"] / full["fps"], target=15.0,
               what="requestAnimationFrame rate, light scene (serve --light)"),
    ]
