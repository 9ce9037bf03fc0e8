"""The live source of a tab: one shared :class:`~kinencode.live.LiveSession` per server and a follower per tab.

The app only reads the session's :class:`~kinencode.live.LiveMonitor`: a tab in live mode shows the current
reach (or the last finished one) and moves its arm to the newest altered wrist position, solving the IK
(:func:`kinencode.robots.ik.solve_trajectory`, warm-started) for the frames that arrived since its last redraw.
"""

from __future__ import annotations

import threading
import time
from typing import Any

import numpy as np

from kinencode.live import LiveConfig, LiveSession
from kinencode.robots.ik import solve_trajectory
from kinencode.robots.registry import load_robot

__all__ = ["LIVE_PERIOD_S", "LiveFollower", "LiveFrame", "start_live"]

LIVE_PERIOD_S = 0.05
"""A live tab redraws at most 20 times a second (and only when the monitor's version changed)."""


def start_live(bundle, port: int, *, host: str = "127.0.0.1", config: LiveConfig | None = None,
               out_port: int = 0) -> LiveSession:
    """The server's live session: TCP line input on host:port (mm positions), TCP output on a free port, no IK."""
    config = config or LiveConfig(kind="position", unit="mm")
    return LiveSession(bundle, config, source="tcp", sink="tcp", robot=None, host=host, port=port,
                       out_port=out_port).start()


class LiveFrame:
    """What a live tab shows: the monitor snapshot it drew, the arm's joint trajectory tail and the counters."""

    def __init__(self, snapshot: dict[str, Any], q: np.ndarray | None, target: np.ndarray | None,
                 stats: dict[str, int]) -> None:
        self.snapshot = snapshot
        self.q = q
        self.target = target
        self.stats = stats

    @property
    def human(self) -> np.ndarray:
        return self.snapshot["human_position"]

    @property
    def altered(self) -> np.ndarray:
        return self.snapshot["position"]

    @property
    def empty(self) -> bool:
        return len(self.snapshot["t"]) == 0

    def markdown(self) -> str:
        """The Readout folder in live mode."""
        s, st = self.snapshot, self.stats
        if self.empty:
            head = ["- waiting for a reach on the live stream"]
        else:
            head = [f"- reach **{int(s['reach'])}** · {len(s['t'])} samples shown",
                    f"- c: **{float(s['c'][-1]):.3f}**",
                    f"- ε̂ altered so far: **{float(s['eps'][-1]):.3f}**"]
        return "\n".join(head + [
            f"- samples in / out: {st.get('samples_in', 0)} / {st.get('samples_out', 0)}",
            f"- reaches: {st.get('reaches', 0)} (cancelled {st.get('cancelled', 0)})",
            f"- malformed lines: {st.get('malformed', 0)}",
            f"- connections: {st.get('connections', 0)} · errors: {st.get('errors', 0)}",
        ])


class LiveFollower:
    """One tab's view of the live monitor: redraws only on a new monitor version, IK only for new frames."""

    def __init__(self, session: LiveSession) -> None:
        self.session = session
        self.version = -1
        self.drawn_at = 0.0
        self.frame: LiveFrame | None = None
        self._robot_name: str | None = None
        self._robot = None
        self._reach = None
        self._last_t: float | None = None
        self.q: np.ndarray | None = None
        self.target: np.ndarray | None = None
        self.draws = 0
        """Frames handed out so far."""
        self.solved = 0
        """IK frames solved for the shown reach (each sample once)."""
        self._followed = threading.Condition()

    def reset(self) -> None:
        """Draw again on the next poll (a new robot, or the tab came back to live)."""
        self.version = -1

    def poll(self, robot: str, *, force: bool = False) -> LiveFrame | None:
        """A new frame to draw when the monitor changed (at most every :data:`LIVE_PERIOD_S`), else None."""
        now = time.perf_counter()
        monitor = self.session.monitor
        if not force and (monitor.version == self.version or now - self.drawn_at < LIVE_PERIOD_S):
            return None
        snap = monitor.snapshot("current")
        if len(snap["t"]) == 0:
            last = monitor.snapshot("last")
            if len(last["t"]):
                snap = last | {"version": snap["version"]}
        if robot != self._robot_name:
            self._robot, self._robot_name = load_robot(robot), robot
            self.q, self._reach, self._last_t = None, None, None
        if snap["reach"] != self._reach:
            self._reach, self._last_t, self.solved = snap["reach"], None, 0  # a new reach: from its start, warm arm
        t = snap["t"]
        new = np.arange(len(t)) if self._last_t is None else np.flatnonzero(t > self._last_t)
        if len(new):
            targets = snap["position"][new]
            res = solve_trajectory(self._robot, targets, q0=self.q, first_iters=100 if self.q is None else 10)
            self.q, self.target, self._last_t = res.q[-1], targets[-1], float(t[new[-1]])
            self.solved += len(new)
        self.draws += 1
        self.frame = LiveFrame(snap, self.q, self.target, self.session.stats.as_dict())
        with self._followed:
            self.version, self.drawn_at = int(snap["version"]), now
            self._followed.notify_all()
        return self.frame

    def wait_for_version(self, version: int, timeout: float | None = None) -> bool:
        """Block until a frame of the monitor's ``version`` or a later one was handed out (or ``timeout`` [s])."""
        with self._followed:
            return self._followed.wait_for(lambda: self.version >= version, timeout)
