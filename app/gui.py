"""One browser tab: its controls (Trial, Alteration, Avatar, Playback, Readout, Export, Stimuli), its scene and plots.

The controls only change the tab's :class:`~kinencode_app.session.Session`; what they show is read back from the
session's view. Setting a handle's value from here fires its callback with ``event.client`` None; the callbacks
that would loop (the time slider, the trial menu) ignore those.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import viser

from kinencode.errors import InputError
from kinencode.io.filenames import safe_name
from kinencode.robots.registry import ROBOTS
from kinencode_app.export import export_files
from kinencode_app.live import LiveFollower
from kinencode_app.plots import Plots
from kinencode_app.publish import publish as publish_html
from kinencode_app.rendering import plain
from kinencode_app.scene import CAMERA_LOOK_AT, CAMERA_POSITION, Scene
from kinencode_app.session import Computations, Session, View
from kinencode_app.settings import SCHEMES, modes, t0_limit
from kinencode_app.stimuli import StimuliPanel

__all__ = ["ROBOT_LABELS", "SOURCES", "SPEEDS", "Tab"]

_log = logging.getLogger(__name__)

ROBOT_LABELS = {"panda": "Panda", "ur5": "UR5", "xarm7": "xArm7", "avatar": "Human avatar"}
SPEEDS = ("0.25×", "0.5×", "1×", "1.5×", "2×")
SOURCES = ("recorded", "live")
_ALL = "all"


T0_MAX = 60
"""The T0 slider's upper end [samples] for trials long enough."""
_LIVE_VERDICT = "**Live stream**: not judged (the checks and the ranking judge a whole recorded movement)"


def _speed(label: str) -> float:
    return float(label.rstrip("×"))


class Tab:
    """A session with its GUI, scene and plots in one client (or any target with ``gui``/``scene``/``atomic``)."""

    def __init__(self, target: Any, computations: Computations, *, robot: str = "panda", out_dir: Path | None = None,
                 prefix: str = "/kinencode", live: Any = None, max_faces: int | None = None) -> None:
        self.target = target
        self.live = None if live is None else LiveFollower(live)
        """The follower of the server's live session (None: the app serves recorded trials only)."""
        self.source = "recorded"
        self.computations = computations
        self.out_dir = out_dir
        comp = computations
        # The trial's most usable method by the ranking (stored where the bundle has it), not a fixed mode.
        self.session = Session(comp, comp.opening(comp.first_trial(), robot=robot))
        self._playing = False
        self.speed = 1.0
        self.loop = True
        self.time = 0.0
        """The playback time [s] last drawn."""
        self.anchor = (time.perf_counter(), 0.0)
        """(wall clock [s], playback time [s]) when playback last started, was moved or changed speed: the time
        shown is the anchor's plus the wall-clock time since, never a sum of the player's ticks."""
        self.shown: tuple[float, int] = (time.perf_counter(), 0)
        """(wall clock [s], frame) of the last frame the scene was moved to."""
        self.last_draw_s = 0.0
        self.scene_drawn_at = 0.0
        self.renderer: str | None = None
        """The WebGL renderer its browser reported (None: not asked, or unknown)."""
        self.scene_picked = threading.Event()
        """Set once the server has chosen this tab's scene (full or light) for its browser."""
        self._lock = threading.RLock()
        self._summaries = {s.trial_id: s for s in comp.summaries()}
        self.scene = Scene(target, prefix=prefix, max_faces=max_faces)
        self._build_gui()
        self.refresh()

    # -- GUI -------------------------------------------------------------------------------------------------
    def _build_gui(self) -> None:
        gui = self.target.gui
        gui.configure_theme(control_width="large", show_share_button=False)
        gui.set_panel_label("kinencode")
        gui.main_panel.dock_right()
        self.verdict = gui.add_markdown("")
        """The verdict line: whether the movement on screen is usable, and what fails (first in the panel)."""
        with gui.add_folder("Trial"):
            buttons = self._build_trial(gui)
        with gui.add_folder("Alteration"):
            self._build_alteration(gui)
        with gui.add_folder("Avatar"):
            s = self.session.settings
            self.robot = gui.add_dropdown("Robot", tuple(ROBOT_LABELS[n] for n in ROBOTS),
                                          initial_value=ROBOT_LABELS[s.robot])
            self.ghost = gui.add_checkbox("Ghost (human path)", s.ghost)
            self.scene_note = gui.add_markdown("")
            """Which scene this tab draws, when it is not the full one."""
        with gui.add_folder("Playback"):
            self.play = gui.add_button("Play", icon=viser.Icon.PLAYER_PLAY)
            self.time_slider = gui.add_slider("Time [s]", 0.0, 1.0, 0.01, 0.0)
            self.speed_dd = gui.add_dropdown("Speed", SPEEDS, initial_value="1×")
            self.loop_cb = gui.add_checkbox("Loop", True)
        with gui.add_folder("Readout"):
            self.notice = gui.add_markdown("")
            """A setting this tab's trial cannot take (or a change that failed), said here and only in this tab."""
            self.readout = gui.add_markdown("")
        with gui.add_folder("Export", expand_by_default=False):
            self._build_export(gui)
        self.stimuli = StimuliPanel(self.target, self.computations, lambda: self.session.settings.trial_id,
                                    out_dir=self.out_dir)
        panel = gui.add_panel()
        with panel.add_tab("Signals (Fig. 6)"):
            self.plots = Plots(gui)
        panel.float(x=15, y=-15, width=680, height=330)
        self._wire(buttons)

    def _build_trial(self, gui: Any) -> Any:
        """The Trial folder's controls; returns the step buttons."""
        participants = sorted({t.participant for t in self.computations.study})
        self.source_dd = gui.add_dropdown(
            "Source", SOURCES, initial_value="recorded", disabled=self.live is None,
            hint="A recorded study trial, or the live TCP stream" if self.live is not None
            else "The server was started without a live port")
        self.participant = gui.add_dropdown("Participant", (_ALL, *participants), initial_value=_ALL)
        self.label = gui.add_dropdown("Label", (_ALL, "1 (encodes)", "0 (does not)"), initial_value=_ALL)
        self.trial = gui.add_dropdown("Trial", self._options(),
                                      initial_value=self._summaries[self.session.settings.trial_id].option)
        return gui.add_button_group("Step", ("◀ previous", "next ▶"))

    def _build_alteration(self, gui: Any) -> None:
        """The Alteration folder's controls, set to the session's settings."""
        s, comp = self.session.settings, self.computations
        m = s.entry
        self.e_des = gui.add_dropdown("e_des", ("encode (1)", "remove (0)"),
                                      initial_value="encode (1)" if s.e_des == 1 else "remove (0)")
        self.mode = gui.add_dropdown("Mode", modes(), initial_value=s.mode,
                                     hint="online: a stream (Sec. III-C); offline: problem (8) at c; retimed: "
                                          "the blend retimed to end where the person ends")
        self.scheme = gui.add_dropdown("Scheme", SCHEMES, initial_value=s.scheme, disabled=not s.offers_scheme,
                                       hint="smooth: no kink at T0, at a change of c or when the correction "
                                            "engages; paper: Sec. III-C as published")
        self.c = gui.add_slider("c", 0.0, 1.0, 0.01, round(comp.best_c(s.trial_id, s.e_des), 2),
                                disabled=not m.takes_c, hint="Blend weight of eq. (7) (offline mode)")
        self.best = gui.add_button("Best c", disabled=not m.takes_c, hint="Jump to problem (8)'s c")
        self.t0 = gui.add_slider("T0", 1, T0_MAX, 1, s.t0, disabled=m.timing != "online", hint="samples")
        self.delta_t = gui.add_slider("ΔT", 1, 40, 1, s.delta_t, disabled=m.timing != "online", hint="samples")
        note = None if comp.has_corrector else "This bundle has no corrector (trained with --no-corrector)"
        self.corrector = gui.add_checkbox(
            "Corrector", s.corrector,
            disabled=not s.offers_corrector or not comp.corrector_available(s.scheme, s.e_des),
            hint=note or "The scheme's corrector (online mode): the paper's DQN of Sec. IV, or the smooth "
                         "scheme's graded one; offered only where the bundle has one for this e_des")

    def _build_export(self, gui: Any) -> None:
        """The Export folder's controls."""
        self.export_btn = gui.add_button("Download CSV, C3D, joints, JSON", icon=viser.Icon.DOWNLOAD,
                                         disabled=self.out_dir is None)
        self.export_note = gui.add_markdown("Files are also kept in the server's output folder."
                                            if self.out_dir is not None else "Export is off (no output folder).")
        self.publish_btn = gui.add_button("Publish (one HTML file)", icon=viser.Icon.WORLD_UPLOAD,
                                          hint="This trial and these settings as one HTML page that plays "
                                               "offline, without a server")

    def _wire(self, buttons: Any) -> None:
        """Every control's callback, each answered: a failure is logged and told in this tab (:meth:`_answered`)."""
        on = self._answered
        self.source_dd.on_update(on(lambda e: self.set_source(self.source_dd.value)))
        self.participant.on_update(on(lambda e: self._refilter()))
        self.label.on_update(on(lambda e: self._refilter()))
        self.trial.on_update(on(self._on_trial))
        buttons.on_click(on(lambda e: self._step(-1 if "previous" in e.target.value else 1)))
        self.e_des.on_update(on(lambda e: self.change(e_des=1 if "1" in self.e_des.value else 0, c=None)))
        self.mode.on_update(on(lambda e: self.change(mode=self.mode.value)))
        self.scheme.on_update(on(lambda e: self.change(scheme=self.scheme.value)))
        self.c.on_update(on(self._on_c))
        self.best.on_click(on(lambda e: self._jump_best()))
        self.t0.on_update(on(lambda e: self.change(t0=int(self.t0.value))))
        self.delta_t.on_update(on(lambda e: self.change(delta_t=int(self.delta_t.value))))
        self.corrector.on_update(on(lambda e: self.change(corrector=bool(self.corrector.value))))
        self.robot.on_update(on(lambda e: self.change(
            robot={v: k for k, v in ROBOT_LABELS.items()}[self.robot.value])))
        self.ghost.on_update(on(lambda e: self.change(ghost=bool(self.ghost.value))))
        self.play.on_click(on(lambda e: self.toggle_play()))
        self.time_slider.on_update(on(self._on_time))
        self.speed_dd.on_update(on(lambda e: self.set_speed(_speed(self.speed_dd.value))))
        self.loop_cb.on_update(on(lambda e: setattr(self, "loop", bool(self.loop_cb.value))))
        self.export_btn.on_click(on(lambda e: self.export()))
        self.publish_btn.on_click(on(lambda e: self.publish()))

    def _answered(self, fn: Callable[[Any], Any]) -> Callable[[Any], None]:
        """``fn`` as a callback whose failure is never silent: logged (the server's log) and told in this tab."""
        def callback(event: Any) -> None:
            try:
                fn(event)
            except Exception as e:  # noqa: BLE001 - the tab is told; the server logs it and serves on
                _log.exception("a change in one tab failed")
                with self._lock:
                    self.notice.content = f"**Not applied** (an error in the app, logged): {plain(str(e))}"
                    self._show_settings()
        return callback

    def _options(self) -> tuple[str, ...]:
        p, lab = self.participant.value, self.label.value
        keep = [s for s in self._summaries.values()
                if (p == _ALL or s.participant == p) and (lab == _ALL or str(s.label) == lab[0])]
        return tuple(s.option for s in keep) or ("(no trial matches the filter)",)

    def _id_of(self, option: str) -> str | None:
        trial_id = option.split(" · ", 1)[0]
        return trial_id if trial_id in self._summaries else None

    def _refilter(self) -> None:
        options = self._options()
        current = self.trial.value
        self.trial.options = options
        if current in options:
            self.trial.value = current
        elif self._id_of(options[0]):
            self.trial.value = options[0]

    def _on_trial(self, event: viser.GuiEvent) -> None:
        trial_id = self._id_of(self.trial.value)
        if trial_id is not None and trial_id != self.session.settings.trial_id:
            self.change(trial_id=trial_id)

    def _step(self, delta: int) -> None:
        options = [o for o in self.trial.options if self._id_of(o)]
        if not options:
            return
        i = options.index(self.trial.value) if self.trial.value in options else -1
        self.trial.value = options[(i + delta) % len(options)]

    def _on_c(self, event: viser.GuiEvent) -> None:
        if event.client is None:
            return
        self.change(c=float(self.c.value))

    def _jump_best(self) -> None:
        self.change(c=None)

    def _on_time(self, event: viser.GuiEvent) -> None:
        if event.client is None:
            return
        with self._lock:
            self.time = float(self.time_slider.value)
            self.anchor = (time.perf_counter(), self.time)
            self.draw_frame(plots=True)

    def set_speed(self, speed: float) -> None:
        """Play at ``speed`` times the recording's pace from the time shown now."""
        with self._lock:
            self.anchor = (time.perf_counter(), self.playback_time())
            self.speed = float(speed)

    # -- state -> page ---------------------------------------------------------------------------------------
    def change(self, **changes: Any) -> View:
        """Apply setting changes to the session and redraw what they changed.

        A setting the trial cannot take is refused with a notice in this tab; the controls go back to the settings
        still in force, and nothing else (other tabs, the player) is affected.
        """
        with self._lock:
            try:
                view, changed = self.session.update(**changes)
            except InputError as e:
                self.notice.content = f"**Not applied:** {e}"
                self._show_settings()
                return self.session.view
            self.notice.content = ""
            if changed:
                self.refresh()
            return view

    def _show_settings(self) -> None:
        """Put the controls whose values a refused change may have moved back to the session's settings."""
        s = self.session.settings
        self.t0.value, self.delta_t.value = s.t0, s.delta_t
        self.scheme.value, self.corrector.value = s.scheme, s.corrector

    def refresh(self) -> None:
        """Recompute (cached) and redraw the whole tab for the current settings: the controls, the readout and the
        scene in one batch, then the plots."""
        with self._lock:
            view = self.session.view
            self.time = min(self.time, view.dt * (view.n_frames - 1))
            self.anchor = (time.perf_counter(), self.time)
            # One batch: the page applies the controls, readout and scene together, and the server's event loop is
            # woken once instead of once per message (each wake-up takes the GIL away from this thread).
            with self.target.atomic():
                self._show_controls(view)
                if self.live_mode:
                    self.live.reset()
                    self.draw_live(force=True)
                    return
                self.verdict.content = view.verdict.markdown()
                self.readout.content = view.readout.markdown()
                self.scene.show(view, self.frame)
            self.scene_drawn_at = time.perf_counter()
            # The plots follow the scene: ε̂(t) of every prefix is the slowest figure to compute.
            curves = self.computations.curves(view)
            with self.target.atomic():
                self.plots.show(view, curves, self.time)

    def _show_controls(self, view: View) -> None:
        """Enable the controls the view's mode takes and bound the sliders by its trial."""
        s = view.settings
        m = s.entry
        if m.takes_c and s.c is None:  # before enabling c, so that nothing typed into it is then overwritten
            self.c.value = round(view.best_c, 2)
        self.c.disabled = self.best.disabled = not m.takes_c
        self.t0.disabled = self.delta_t.disabled = m.timing != "online"
        self.scheme.disabled = not s.offers_scheme
        # A corrector is offered only where the bundle has the scheme's own for this e_des (never borrowed).
        self.corrector.disabled = (not s.offers_corrector
                                   or not self.computations.corrector_available(s.scheme, s.e_des))
        self.c.marks = ((round(view.best_c, 2), "best"),)
        self.time_slider.max = round(view.dt * (view.n_frames - 1), 2)
        if self.t0.value != s.t0:  # a new trial may have brought T0 within its length
            self.t0.value = s.t0
        self.t0.max = min(T0_MAX, t0_limit(view.alteration.trial))  # the slider offers only what the trial takes

    def use_light_scene(self, renderer: str) -> None:
        """Draw this tab's scene light (simplified meshes, no shadows), saying why: its browser renders in software."""
        with self._lock:
            self.scene.lighten()
            self.scene_note.content = (f"**Light scene** (simplified meshes, no shadows): this browser renders WebGL "
                                       f"in software ({plain(renderer)}).")
            self.refresh()

    @property
    def live_mode(self) -> bool:
        """Whether the tab shows the live stream."""
        return self.live is not None and self.source == "live"

    def set_source(self, source: str) -> None:
        """Show a recorded trial ("recorded") or the live stream ("live"; only when the server has one)."""
        if source not in SOURCES:
            raise InputError(f"source must be one of {SOURCES}, got {source!r}")
        if source == "live" and self.live is None:
            raise InputError("this server has no live stream (start it with live_port)")
        with self._lock:
            if source == self.source:
                return
            self.source = source
            if self.source_dd.value != source:
                self.source_dd.value = source
            if self.playing:
                self.toggle_play()
            self.play.disabled = self.time_slider.disabled = source == "live"
            self.refresh()

    def draw_live(self, *, force: bool = False) -> bool:
        """Redraw the live reach when the monitor changed (≤ 20 Hz); returns whether it drew."""
        with self._lock:
            frame = self.live.poll(self.session.settings.robot, force=force)
            if frame is None:
                return False
            with self.target.atomic():
                self.verdict.content = _LIVE_VERDICT
                self.readout.content = frame.markdown()
                self.scene.show_live(self.session.settings.robot, frame.human, frame.altered, frame.q)
            self.scene_drawn_at = time.perf_counter()
            return True

    @property
    def frame(self) -> int:
        """The sample shown at the playback time."""
        view = self.session.view
        return int(round(self.time / view.dt))

    def draw_frame(self, *, plots: bool = False) -> None:
        """Move the scene (and, when asked, the plot cursor) to the playback time."""
        t = time.perf_counter()
        frame = self.frame
        self.scene.pose(frame)
        self.shown = (t, frame)
        if plots:
            self.plots.cursor(self.time)
        self.last_draw_s = time.perf_counter() - t

    @property
    def playing(self) -> bool:
        """Whether the tab plays (from the time shown when it started)."""
        return self._playing

    @playing.setter
    def playing(self, value: bool) -> None:
        with self._lock:
            if value and not self._playing:
                self.anchor = (time.perf_counter(), self.time)
            self._playing = bool(value)

    def toggle_play(self) -> None:
        """Play or pause."""
        with self._lock:
            self.playing = not self.playing
            self.play.label = "Pause" if self.playing else "Play"
            self.play.icon = viser.Icon.PLAYER_PAUSE if self.playing else viser.Icon.PLAYER_PLAY

    def playback_time(self, now: float | None = None) -> float:
        """The playback time [s] at wall-clock ``now`` (default: now): the anchor's time plus the wall-clock time
        since it, times the speed; looped over the movement's frames, or held at its end."""
        if not self.playing:
            return self.time
        wall, start = self.anchor
        t = start + ((time.perf_counter() if now is None else now) - wall) * self.speed
        view = self.session.view
        if self.loop:
            return float(t % (view.n_frames * view.dt))  # each frame shown for one sampling time, then again
        return float(min(t, self.end_time))

    def tick(self, *, sync_gui: bool, now: float | None = None) -> None:
        """Draw the frame of the wall-clock time (:meth:`playback_time`); called by the server's player."""
        with self._lock:
            if self.live_mode:
                self.draw_live()
                return
            if not self.playing:
                return
            self.time = self.playback_time(now)
            if not self.loop and self.time >= self.end_time:
                self.toggle_play()
            self.draw_frame(plots=sync_gui)
            if sync_gui:
                self.time_slider.value = round(min(self.time, self.end_time), 2)

    def export(self) -> list[Path]:
        """Write the current alteration into the output folder and offer each file as a download."""
        if self.out_dir is None:
            return []
        comp = self.computations
        paths = export_files(self.session.view, comp.bundle, comp.study, self.out_dir)
        for p in paths:
            self.target.send_file_download(p.name, p.read_bytes(), save_immediately=True)
        self.export_note.content = "Downloaded: " + ", ".join(f"`{p.name}`" for p in paths)
        return paths

    def publish(self) -> str:
        """Offer the current trial and settings as one self-contained HTML page (see :mod:`kinencode_app.publish`)."""
        settings = self.session.settings
        self.publish_btn.disabled = True
        try:
            page = publish_html(self.computations, settings)
        finally:
            self.publish_btn.disabled = False
        name = f"{safe_name(settings.trial_id)}_{settings.method}.html"
        self.target.send_file_download(name, page.encode("utf-8"), save_immediately=True)
        self.export_note.content = f"Published: `{name}`"
        return name

    def camera(self, client: viser.ClientHandle) -> None:
        """The initial view: the arm, the table and both cubes."""
        client.camera.up_direction = (0.0, 0.0, 1.0)
        client.camera.position = CAMERA_POSITION
        client.camera.look_at = CAMERA_LOOK_AT

    @property
    def end_time(self) -> float:
        """Duration of the shown movement [s]."""
        view = self.session.view
        return view.dt * (view.n_frames - 1)

