"""`kinencode serve`: the viser server, one :class:`~kinencode_app.gui.Tab` per browser tab, and the player.

The player is one thread for all tabs: every 20 ms it moves each playing tab's scene to the frame of the wall-clock
time since that tab started playing (50 pose updates a second, under the browser's ~60; a late tick shows the right
frame, never a frame behind); the time slider and the plots' cursor follow at a tenth of that.
"""

from __future__ import annotations

import logging
import threading
import time
from pathlib import Path

import viser

from kinencode import one_blas_thread
from kinencode.live import LiveConfig, LiveSession
from kinencode.model.bundle import Bundle
from kinencode.trials import TrialSet
from kinencode_app.gui import Tab
from kinencode_app.live import start_live
from kinencode_app.rendering import is_software, probe_renderer
from kinencode_app.scene import LIGHT_MAX_FACES, light_lighting, preload
from kinencode_app.session import Computations
from kinencode_app.stimuli import ranker_for

_log = logging.getLogger(__name__)

__all__ = ["App", "LIGHT_MAX_FACES", "Player", "serve"]

FRAME_S = 0.02
"""Playback period [s]: 50 pose updates a second."""
GUI_EVERY = 10
"""The time slider and plot cursor move every 10th playback frame (5 a second)."""


class Player:
    """Draws every playing tab at 50 Hz on one thread; each tab takes its frame from the wall clock."""

    def __init__(self, tabs: dict[int, Tab], lock: threading.Lock) -> None:
        self.tabs, self.lock = tabs, lock
        self.frames = 0
        self.late = 0
        self.errors = 0
        """Ticks that raised; that tab was paused, the others went on."""
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="kinencode-player", daemon=True)

    def start(self) -> None:
        """Start the thread."""
        self._thread.start()

    def stop(self) -> None:
        """Stop the thread and wait for it."""
        self._stop.set()
        self._thread.join(timeout=2.0)

    def step(self) -> None:
        """One playback frame for every tab."""
        with self.lock:
            tabs = list(self.tabs.items())
        sync = self.frames % GUI_EVERY == 0
        for key, tab in tabs:
            try:
                tab.tick(sync_gui=sync)
            except Exception:  # noqa: BLE001 - one tab's failure must never stop the others' playback
                with self.lock:
                    closed = key not in self.tabs
                if closed:  # its browser tab went away during the frame: nothing is wrong
                    continue
                self.errors += 1
                if tab.playing:
                    tab.toggle_play()
                _log.exception("playback of one tab failed; it is paused, the other tabs play on")
        self.frames += 1

    def _run(self) -> None:
        deadline = time.perf_counter() + FRAME_S
        while not self._stop.is_set():
            start = time.perf_counter()
            self.step()
            took = time.perf_counter() - start
            deadline += FRAME_S
            wait = deadline - time.perf_counter()
            if wait <= 0:
                # Overrun: rest as long as the frame took (at most a period) rather than draw again at once, so the
                # tabs' changes get the interpreter at least half the time; the next frame is the wall clock's anyway.
                self.late += 1
                wait = min(took, FRAME_S)
                deadline = time.perf_counter() + wait
            self._stop.wait(wait)


class App:
    """A running app: the viser server, the shared computations and one tab per connected client."""

    def __init__(self, bundle: Bundle, study: TrialSet, *, robot: str = "panda", host: str = "127.0.0.1",
                 port: int = 8080, out_dir: Path | None = None, live_port: int | None = None,
                 live_config: LiveConfig | None = None, light: bool = False, auto_light: bool = True,
                 stored: bool = True) -> None:
        one_blas_thread.acquire()  # the app's products are small and come from many threads (kinencode._threads)
        # stored: the trial menu and the ranking the bundle carries for this study, when it does (False computes them)
        self.computations = Computations(bundle, study, stored=stored)
        self.computations.summaries()
        self.ranker = ranker_for(self.computations)
        """The study's ranking for the tabs' Stimuli panels, computed on a background thread from the start."""
        self.ranker.start(1)
        self.robot = robot
        preload(robot, LIGHT_MAX_FACES if light else None)  # before any tab: the first tabs need not load the meshes
        self.out_dir = None if out_dir is None else Path(out_dir).resolve()
        self.tabs: dict[int, Tab] = {}
        self._lock = threading.Lock()
        self._tab_opened = threading.Condition(self._lock)
        self.live: LiveSession | None = None
        """The live session all tabs share (TCP line input on 127.0.0.1:live_port), when a live port is given."""
        if live_port is not None:
            self.live = start_live(bundle, int(live_port), config=live_config)
        try:
            self.server = viser.ViserServer(host=host, port=port, label="kinencode", verbose=False)
        except BaseException:
            if self.live is not None:
                self.live.stop()
            one_blas_thread.release()
            raise
        self.server.scene.set_up_direction("+z")
        self.light = light
        """The light scene for browsers without GPU acceleration: decimated meshes, no shadows, no environment map."""
        if light:
            light_lighting(self.server.scene)
        self.auto_light = auto_light and not light
        """Each tab asks its browser for its WebGL renderer and switches to the light scene when it is software."""
        self.server.on_client_connect(self._connect)
        self.server.on_client_disconnect(self._disconnect)
        self.player = Player(self.tabs, self._lock)
        self.player.start()

    @property
    def url(self) -> str:
        """The real address (the port may have moved to the next free one)."""
        host = self.server.get_host()
        return f"http://{'127.0.0.1' if host in ('0.0.0.0', '') else host}:{self.server.get_port()}"

    def open_tab(self, target, key: int) -> Tab:
        """A tab drawing into ``target`` (a client, or the server itself), advanced by the player under ``key``."""
        tab = Tab(target, self.computations, robot=self.robot, out_dir=self.out_dir, live=self.live,
                  max_faces=LIGHT_MAX_FACES if self.light else None)
        with self._lock:
            self.tabs[key] = tab
            self._tab_opened.notify_all()
        return tab

    def wait_for_tab(self, known: set[int], timeout: float | None = None) -> Tab | None:
        """The first tab opened under a key not in ``known`` (a client that connected), waiting up to ``timeout``
        [s] for one; None if none did."""
        with self._tab_opened:
            self._tab_opened.wait_for(lambda: set(self.tabs) - known, timeout)
            new = sorted(set(self.tabs) - known)
            return self.tabs[new[0]] if new else None

    def _connect(self, client: viser.ClientHandle) -> None:
        tab = self.open_tab(client, client.client_id)
        tab.camera(client)
        if self.auto_light:
            # Off the connect callback: the answer comes back through the client's messages.
            threading.Thread(target=self._pick_scene, args=(client, tab), name="kinencode-renderer",
                             daemon=True).start()
        else:
            tab.scene_picked.set()

    def _pick_scene(self, client: viser.ClientHandle, tab: Tab) -> None:
        """Switch the client's tab to the light scene when its browser renders WebGL in software."""
        try:
            renderer = probe_renderer(client)
            tab.renderer = renderer
            with self._lock:
                open_still = self.tabs.get(client.client_id) is tab
            if open_still and is_software(renderer):
                tab.use_light_scene(renderer)
        finally:
            tab.scene_picked.set()

    def _disconnect(self, client: viser.ClientHandle) -> None:
        with self._lock:
            self.tabs.pop(client.client_id, None)

    def stop(self) -> None:
        """Stop the player, the live session and the server."""
        self.player.stop()
        if self.live is not None:
            self.live.stop()
        self.server.stop()
        one_blas_thread.release()


def serve(*, data: Path | None = None, bundle: Path | None = None, robot: str = "panda", host: str = "127.0.0.1",
          port: int = 8080, out_dir: Path | None = Path("kinencode-exports"), live_port: int | None = None,
          light: bool = False, auto_light: bool = True, allow_truncated: bool = False) -> None:
    """Load the study and bundle (default: the embedded ones), start the app, print its URL and serve until Ctrl-C.

    With ``live_port``, the app also listens on 127.0.0.1:live_port for a TCP wrist stream
    (``X=<mm> Y=<mm> Z=<mm>; <delta_t s>`` per line) and every tab can show it (Trial → Source → live).
    """
    from kinencode.defaults import load_bundle, load_study

    b = load_bundle(bundle)
    study = load_study(data, allow_truncated=allow_truncated)
    print(f"kinencode: preparing {len(study)} trials of {study.name or data or 'the embedded study'} "
          f"(bundle {b.fingerprint})", flush=True)
    app = App(b, study, robot=robot, host=host, port=port, out_dir=out_dir, live_port=live_port, light=light,
              auto_light=auto_light)
    print(f"kinencode: serving on {app.url}  (exports go to {app.out_dir}; Ctrl-C stops)", flush=True)
    if app.live is not None:
        print(f"kinencode: live TCP input on 127.0.0.1:{app.live.ports['input']} (mm positions; altered stream "
              f"out on port {app.live.ports['output']})", flush=True)
    try:
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        pass
    finally:
        app.stop()
