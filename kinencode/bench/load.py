"""A load test of the app: many websocket clients that behave like browser tabs, on one server, for a minute.

Each client speaks viser's own protocol (a websocket with the ``viser-v<version>`` subprotocol; server messages
are a 16-byte header and zstd-compressed msgpack, client messages plain msgpack): it sends a camera, as a browser
does once it has drawn (only then is it a client with a tab of its own), learns its GUI from the messages it
receives, then, until the time is up, changes c, steps to other trials and plays. The time of a change is from
sending the control's update to receiving the readout's new content, the message that carries the new result;
rendering is left out (no browser). A change the tab refuses is answered by its notice ("Not applied ...", counted
as ``refused``). Errors are the server's failed frames and callbacks (logged), and the changes that got neither
answer within 10 s (``unanswered_detail`` names each, and whether an answer came later).
"""

from __future__ import annotations

import asyncio
import logging
import random
import time
from typing import Any

import numpy as np

from kinencode.bench.live import rss_mb
from kinencode.bench.records import Record, record
from kinencode.model.bundle import Bundle
from kinencode.trials import TrialSet

__all__ = ["app_load", "run"]

ANSWER_S = 10.0
"""A change with no readout update within this long counts as an error."""


class _Errors(logging.Handler):
    """Counts the server's logged errors (failed callbacks, failed frames) during the test."""

    def __init__(self) -> None:
        super().__init__(logging.ERROR)
        self.count = 0

    def emit(self, record: logging.LogRecord) -> None:
        self.count += 1


def _decode(raw: bytes, zstd: Any, msgpack: Any) -> list[dict[str, Any]]:
    size, compressed = int.from_bytes(raw[:8], "little"), int.from_bytes(raw[8:16], "little")
    return msgpack.decode(zstd.decompress(raw[16:16 + compressed], max_output_size=size))["messages"]


class _FakeTab:
    """One websocket client behaving like a browser tab of the app."""

    def __init__(self, url: str, seed: int, *, samples_rss: bool = False) -> None:
        self.url, self.rng, self.samples_rss = url, random.Random(seed), samples_rss
        self.uuids: dict[str, str] = {}
        self.trial_options: list[str] = []
        self.markdowns: set[str] = set()
        self.readout: str | None = None
        self.readout_changed = asyncio.Event()
        self.change_ms: list[float] = []
        self.trial_ms: list[float] = []
        self.unanswered = 0
        self.unanswered_detail: list[dict[str, Any]] = []
        """Per unanswered change: what was sent, the c the client believed shown, and whether a late answer came."""
        self.dropped = False
        self.refused = 0
        self.trial: str | None = None
        self.c: float | None = None
        self.mode: str | None = None
        """The Mode shown (the tab opens on its trial's most usable method, which may be offline already)."""
        self.rss_at: float | None = None
        """When this client samples the process's RSS, once warmed up (a quarter of the way)."""
        self.rss_warm = float("nan")

    def _handle(self, m: dict[str, Any]) -> None:
        kind, props = m["type"], m.get("props", {})
        if kind in ("GuiSliderMessage", "GuiDropdownMessage", "GuiButtonMessage") and props.get("label"):
            self.uuids.setdefault(f"{kind}:{props['label']}", m["uuid"])
            # A control's first value travels in the message itself, not in its props: read there, or a client that
            # sends the value the server already holds waits for an answer viser never asks the app for.
            value = m.get("value", props.get("value"))
            if kind == "GuiDropdownMessage" and props["label"] == "Trial":
                self.trial_options = list(props.get("options", ()))
                self.trial = value  # the tab's own first trial: never "changed" to
            if kind == "GuiSliderMessage" and props["label"] == "c":
                self.c = value
            if kind == "GuiDropdownMessage" and props["label"] == "Mode":
                self.mode = value
        elif kind == "GuiMarkdownMessage":
            self.markdowns.add(m["uuid"])
        elif kind == "GuiUpdateMessage":
            updates = m.get("updates", {})
            if "options" in updates and m["uuid"] == self.uuids.get("GuiDropdownMessage:Trial"):
                self.trial_options = list(updates["options"])
            if "value" in updates and m["uuid"] == self.uuids.get("GuiSliderMessage:c"):
                self.c = updates["value"]  # the server moved c (to a new trial's best): a change must differ from it
            if "value" in updates and m["uuid"] == self.uuids.get("GuiDropdownMessage:Mode"):
                self.mode = updates["value"]
            content = updates.get("_markdown")  # a markdown's text travels as its "_markdown" property
            if isinstance(content, str) and m["uuid"] in self.markdowns and "ε̂ altered" in content:
                self.readout = m["uuid"]
                self.readout_changed.set()
            elif isinstance(content, str) and m["uuid"] in self.markdowns and content.startswith("**Not applied"):
                self.refused += 1  # the tab is told why its change was not applied: an answer, counted apart
                self.readout_changed.set()

    async def _receive(self, ws: Any) -> None:
        import msgspec
        import zstandard

        zstd = zstandard.ZstdDecompressor()
        async for raw in ws:
            for m in _decode(raw, zstd, msgspec.msgpack):
                self._handle(m)

    async def _send(self, ws: Any, uuid: str, value: Any) -> None:
        import msgspec

        await ws.send(msgspec.msgpack.encode({"type": "GuiUpdateMessage", "uuid": uuid, "updates": {"value": value}}))

    async def _timed(self, ws: Any, uuid: str, value: Any, sink: list[float]) -> None:
        self.readout_changed.clear()
        start = time.perf_counter()
        await self._send(ws, uuid, value)
        try:
            await asyncio.wait_for(self.readout_changed.wait(), ANSWER_S)
            sink.append(1e3 * (time.perf_counter() - start))
        except asyncio.TimeoutError:
            self.unanswered += 1
            control = next((k for k, u in self.uuids.items() if u == uuid), uuid)
            late = await _answered_within(self.readout_changed, 3 * ANSWER_S)
            self.unanswered_detail.append({"control": control, "value": value, "late_answer_s": None if late is None
                                           else late + ANSWER_S})

    async def run(self, seconds: float, version: str) -> None:
        import msgspec
        import websockets

        async with websockets.connect(self.url, subprotocols=[f"viser-v{version}"], max_size=None) as ws:
            receiver = asyncio.ensure_future(self._receive(ws))
            camera = {"type": "ViewerCameraMessage", "wxyz": [1.0, 0.0, 0.0, 0.0], "position": [1.2, -0.6, 0.9],
                      "fov": 0.9, "near": 0.01, "far": 100.0, "image_height": 800, "image_width": 1280,
                      "look_at": [0.0, 0.3, 0.0], "up_direction": [0.0, 0.0, 1.0]}
            await ws.send(msgspec.msgpack.encode(camera))
            deadline = time.monotonic() + 60.0
            while self.readout is None and time.monotonic() < deadline:  # the tab is built and drawn
                await asyncio.sleep(0.05)
            if self.readout is None:
                self.unanswered += 1
                receiver.cancel()
                return
            if self.mode != "offline":  # a browser sends no change for the value a menu already shows
                await self._timed(ws, self.uuids["GuiDropdownMessage:Mode"], "offline", self.change_ms)
            end = time.monotonic() + seconds
            if self.samples_rss:
                self.rss_at = time.monotonic() + seconds / 4
            step = 0
            while time.monotonic() < end and not receiver.done():
                step += 1
                if step % 10 == 0 and len(self.trial_options) > 1:  # a new trial now and then (never the same one)
                    option = self.rng.choice([o for o in self.trial_options if o != self.trial])
                    self.trial = option
                    await self._timed(ws, self.uuids["GuiDropdownMessage:Trial"], option, self.trial_ms)
                elif step % 10 == 5:  # play (or pause) for a while
                    await self._send(ws, self.uuids["GuiButtonMessage:Play"], True)
                else:  # a new c (never the last one: an unchanged readout is not sent again)
                    c = round(self.rng.uniform(0.02, 0.98), 2)
                    while c == self.c:
                        c = round(self.rng.uniform(0.02, 0.98), 2)
                    self.c = c
                    await self._timed(ws, self.uuids["GuiSliderMessage:c"], c, self.change_ms)
                if self.rss_at is not None and time.monotonic() >= self.rss_at:
                    self.rss_at, self.rss_warm = None, rss_mb()
                await asyncio.sleep(self.rng.uniform(0.2, 0.6))  # a person's pace between two changes
            self.dropped = receiver.done()
            receiver.cancel()


async def _answered_within(event: asyncio.Event, seconds: float) -> float | None:
    """Seconds until ``event`` is set, or None if it is not within ``seconds``."""
    t = time.perf_counter()
    try:
        await asyncio.wait_for(event.wait(), seconds)
    except asyncio.TimeoutError:
        return None
    return time.perf_counter() - t


def app_load(bundle: Bundle, study: TrialSet, *, tabs: int = 20, seconds: float = 60.0) -> list[Record]:
    """``app.load.change_c_p95`` [ms] over ``tabs`` concurrent clients changing c, stepping trials and playing for
    ``seconds``, and ``app.load.errors``; the detail has each tab's p95, the new-trial p95 and RSS [MB]."""
    import viser

    from kinencode_app.server import App

    errors = _Errors()
    logging.getLogger().addHandler(errors)
    # auto_light off: these clients are not browsers, there is no WebGL renderer to ask them about.
    app = App(bundle, study, robot="panda", host="127.0.0.1", port=_free_port(), out_dir=None, auto_light=False)
    try:
        url = f"ws://127.0.0.1:{app.server.get_port()}"
        rss_start = rss_mb()
        clients = [_FakeTab(url, seed, samples_rss=seed == 0) for seed in range(tabs)]

        async def all_tabs() -> None:
            await asyncio.gather(*(c.run(seconds, viser.__version__) for c in clients))

        t = time.perf_counter()
        asyncio.run(all_tabs())
        wall = time.perf_counter() - t
        rss_end = rss_mb()
        player_errors = app.player.errors
    finally:
        app.stop()
        logging.getLogger().removeHandler(errors)
    changes = np.concatenate([c.change_ms for c in clients if c.change_ms] or [np.full(1, np.nan)])
    new_trial = np.concatenate([c.trial_ms for c in clients if c.trial_ms] or [np.full(1, np.nan)])
    per_tab = [float(np.percentile(c.change_ms, 95)) if c.change_ms else float("nan") for c in clients]
    n_errors = errors.count + player_errors + sum(c.unanswered for c in clients) + sum(c.dropped for c in clients)
    common = dict(tabs=tabs, seconds=seconds, wall_s=wall, rss_start_mb=rss_start, rss_end_mb=rss_end,
                  rss_warm_mb=clients[0].rss_warm, rss_growth_after_warm_up_mb=rss_end - clients[0].rss_warm,
                  what="websocket clients speaking viser's protocol: send a change, receive the new readout")
    return [
        record("app.load.change_c_p95", float(np.nanpercentile(changes, 95)), "ms", **common,
               changes=int(np.isfinite(changes).sum()), median_ms=float(np.nanmedian(changes)),
               per_tab_p95_ms=per_tab, worst_tab_p95_ms=float(np.nanmax(per_tab)),
               new_trial_p95_ms=float(np.nanpercentile(new_trial, 95)), new_trials=int(np.isfinite(new_trial).sum())),
        record("app.load.errors", n_errors, "errors", **common, logged=errors.count, player=player_errors,
               unanswered=sum(c.unanswered for c in clients),
               unanswered_detail=[d for c in clients for d in c.unanswered_detail],
               refused=sum(c.refused for c in clients), dropped_connections=sum(c.dropped for c in clients)),
    ]


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def run(bundle: Bundle, study: TrialSet, repeats: int, quick: bool) -> list[Record]:
    """The ``load`` group: 20 tabs for 60 s."""
    return app_load(bundle, study, tabs=5 if quick else 20, seconds=10.0 if quick else 60.0)
