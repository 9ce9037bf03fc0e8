"""The transport-free core of the live path: causal reach segmentation and per-reach online alteration.

:class:`LiveEngine` takes wrist samples one at a time (position [m] or velocity [m/s], with their time stamps [s])
and returns the altered samples, each with c(t), ε̂ and flags. It holds no thread and no socket, so it is tested and
benchmarked on its own; the transports (:mod:`kinencode.live.transport_lsl`, :mod:`kinencode.live.transport_tcp`)
only feed it.

Rules (documented here once):

* **Segmentation** (:class:`ReachSegmenter`) uses the loaders' speed thresholds (``find_reaches`` in
  :mod:`kinencode.io.mocap`: onset, offset, minimum peak) on the speed ‖v‖ smoothed by a *causal* 2nd-order
  Butterworth low-pass at the loaders' cut-off (the loaders' zero-phase filter needs the future). A reach starts at the
  first sample above ``onset_speed``; it is confirmed once its speed reaches ``min_peak_speed`` and cancelled if it
  falls back to ``onset_speed`` before (a twitch: before T0 the output copied the input anyway). After a reach, the next
  onset waits until the speed has fallen to ``onset_speed`` (or rises to ``min_peak_speed`` again), as the loaders search
  a later onset only after the earlier offset. A confirmed reach ends at the first sample below ``offset_speed`` (inclusive), or, when the speed dips below ``min_peak_speed`` and rises
  above it again first (a grasp then a lift), just before the rise, where a new reach starts (the loaders cut at the
  slowest sample in between, which a stream only knows afterwards). A reach longer than ``max_reach`` samples ends there.
* **Alteration**: each reach gets a fresh :meth:`Bundle.alterer`. After the end, the tail of the online scheme
  (``finish()``: the reference goes on until H = max(len v_r, len v_h)) is emitted one sample per incoming sample,
  pushing zero human velocity, exactly as ``finish`` does. A new onset during a tail cuts the tail short.
* **Between reaches** the output is the human's. So that the avatar does not jump when a reach ends away from the
  person's hand, the difference is carried as an offset that decays linearly to zero over ``settle`` samples.
* **Position input**: v(t−1) = (p(t) − p(t−1))/dt (eq. (1)) is known when p(t) arrives, and the altered position
  p_a(t) depends only on v_a up to t−1, so every position sample is answered at once, with no added delay.
* **Gaps** (dropped samples) are found from the time stamps: k = round(Δt/dt) − 1 missing samples. Up to
  ``max_gap`` of them are filled by linear interpolation of the input (position or velocity) and processed as if
  received (flag ``FILLED``, sequence −1), so the alterer's clock stays on the real one. A longer gap ends the
  running reach as a stall does and restarts the stream (a position jump across it is never read as a velocity).
* **Stall / disconnect** (:meth:`LiveEngine.end_stream`): the running reach is finished at once with ``finish()``,
  its tail emitted in one go with time stamps extrapolated at dt (flags ``TAIL | STALLED``), so a consumer playing by
  time stamps still sees the whole movement.
* **ε̂** of the altered signal so far (a classifier call, milliseconds) is evaluated every ``eps_every`` samples of a
  reach, after the sample that made it due went out (:meth:`LiveEngine.update_eps`), so it never adds latency; the
  channel carries the latest value.
* Non-finite input is counted as malformed and skipped (the next sample then sees a one-sample gap).
"""

from __future__ import annotations

import collections
import dataclasses
import inspect
import logging
import math
import threading
from collections.abc import Sequence
from typing import Any

import numpy as np
import scipy.signal

from kinencode import signals
from kinencode.io.mocap import SMOOTHING_CUTOFF_HZ, TO_METRES, find_reaches
from kinencode.online import OnlineConfig
from kinencode.errors import InputError

__all__ = ["END", "FILLED", "REACH", "STALLED", "TAIL", "LiveConfig", "LiveEngine", "LiveMonitor", "LiveSample",
           "LiveStats", "ReachSegmenter", "segment_reaches"]

log = logging.getLogger("kinencode.live")

_FIND = inspect.signature(find_reaches).parameters
ONSET_SPEED = float(_FIND["onset_speed"].default)
"""[m/s] the loaders' onset threshold (read from :func:`find_reaches` so the two never disagree)."""
OFFSET_SPEED = float(_FIND["offset_speed"].default)
"""[m/s] the loaders' offset threshold."""
MIN_PEAK_SPEED = float(_FIND["min_peak_speed"].default)
"""[m/s] the loaders' minimum peak speed of a reach."""

REACH, TAIL, FILLED, END, STALLED = 1, 2, 4, 8, 16
"""Flags of a :class:`LiveSample`: inside a reach; in its tail after the person stopped; synthesised for a dropped
input sample; the last sample of a reach's output; emitted at once because the input stopped."""


@dataclasses.dataclass(frozen=True)
class LiveConfig:
    """Settings of the live path."""

    kind: str = "position"
    """What the input samples are: "position" or "velocity"."""
    unit: str = "m"
    """Length unit of the transport (mm, cm or m; velocities in unit/s). Inside: SI."""
    e_des: int = 1
    """1 adds the information, 0 removes it."""
    online: OnlineConfig = OnlineConfig()
    """T0, ΔT, matching, k_u of the online scheme."""
    corrector: bool | None = None
    """Use the bundle's corrector: None = when the bundle has one."""
    onset_speed: float = ONSET_SPEED
    """[m/s] a reach starts above it."""
    offset_speed: float = OFFSET_SPEED
    """[m/s] a confirmed reach ends below it."""
    min_peak_speed: float = MIN_PEAK_SPEED
    """[m/s] a movement is a reach only once it is this fast."""
    smooth_hz: float | None = SMOOTHING_CUTOFF_HZ
    """Cut-off [Hz] of the causal speed filter (None: raw speed)."""
    max_gap: int = 10
    """Dropped samples filled by interpolation; a longer gap restarts the stream."""
    settle: int = 50
    """Samples over which the output returns to the human after a reach."""
    eps_every: int = 10
    """ε̂ of the altered signal so far is re-evaluated every this many samples of a reach (and at its end)."""
    max_reach: int | None = None
    """A reach is ended after this many samples; default 4 × the bundle's horizon."""
    origin: tuple[float, float, float] = (0.0, 0.0, 0.05)
    """[m] start of the integrated position for velocity input, lab frame (default: 5 cm above the table origin)."""
    monitor_samples: int = 2000
    """Samples a :class:`LiveMonitor` keeps."""

    def __post_init__(self) -> None:
        if self.kind not in ("position", "velocity"):
            raise InputError(f"kind must be 'position' or 'velocity', got {self.kind!r}")
        if str(self.unit).lower() not in TO_METRES:
            raise InputError(f"unknown unit {self.unit!r} (known: {', '.join(TO_METRES)})")
        if self.e_des not in (0, 1):
            raise InputError(f"e_des must be 0 or 1, got {self.e_des!r}")
        if not 0 < self.onset_speed < self.min_peak_speed:
            raise InputError("need 0 < onset_speed < min_peak_speed")

    @property
    def scale(self) -> float:
        """Transport unit -> metres."""
        return TO_METRES[str(self.unit).lower()]


@dataclasses.dataclass(slots=True)
class LiveSample:
    """One altered output sample.

    Attributes:
        t: Time stamp [s] of the input sample it answers (in the input's clock).
        seq: Index of that input sample in its stream (−1 for a filled or stall-flushed one).
        position: Altered wrist position [m], lab frame.
        velocity: Altered wrist velocity [m/s].
        c: Blend weight in force (1 outside reaches).
        eps: ε̂ of the reach's altered signal up to its last evaluation (every ``eps_every`` samples, computed after
            the sample that triggered it went out, so one sample late; NaN outside reaches and before the first).
        reach: Reach number (from 0), −1 between reaches.
        flags: Bits REACH, TAIL, FILLED, END, STALLED. END is on the wire when the end is known at that sample (the
            tail's last sample, a flushed tail); a reach cut short by a new onset or cancelled ends where the reach
            number changes or REACH/TAIL disappear (the monitor's copy gets END afterwards).
    """

    t: float
    seq: int
    position: np.ndarray
    velocity: np.ndarray
    c: float
    eps: float
    reach: int
    flags: int

    def value(self, kind: str) -> np.ndarray:
        """The output in the input's kind [m or m/s]."""
        return self.position if kind == "position" else self.velocity


@dataclasses.dataclass
class LiveStats:
    """Counters of a live session (read them any time; ints only, so reads are atomic)."""

    samples_in: int = 0
    samples_out: int = 0
    malformed: int = 0
    gaps: int = 0
    filled: int = 0
    gap_restarts: int = 0
    reaches: int = 0
    cancelled: int = 0
    tails_cut: int = 0
    stalls: int = 0
    out_dropped: int = 0
    ik_dropped: int = 0
    ik_unreachable: int = 0
    connections: int = 0
    errors: int = 0

    def as_dict(self) -> dict[str, int]:
        """The counters as a plain dict."""
        return dataclasses.asdict(self)


class LiveMonitor:
    """Thread-safe view of a live session for a GUI: the latest reach's samples and the counters.

    The engine calls :meth:`add`; a reader calls :meth:`snapshot` from any thread. Memory is bounded by
    ``max_samples`` per kept reach.
    """

    def __init__(self, max_samples: int = 2000) -> None:
        self._lock = threading.Lock()
        self._max = max_samples
        self._current: collections.deque = collections.deque(maxlen=max_samples)
        self._last: list = []
        self._reach = -1
        self.version = 0
        self.stats: LiveStats | None = None
        self.latest: LiveSample | None = None

    def add(self, sample: LiveSample, human_position: np.ndarray) -> None:
        """Record one output sample with the human position [m] it answers."""
        with self._lock:
            if sample.reach >= 0 and sample.reach != self._reach:
                if self._current:
                    self._last = list(self._current)
                self._current.clear()
                self._reach = sample.reach
            if sample.reach >= 0:
                self._current.append((sample, human_position))
            self.latest = sample
            self.version += 1

    def snapshot(self, which: str = "current") -> dict[str, Any]:
        """Arrays of the latest ("current") or the last finished ("last") reach: t, human/altered position, c, eps, flags."""
        with self._lock:
            rows = list(self._current) if which == "current" else list(self._last)
            version = self.version
        if not rows:
            z = np.zeros((0, 3))
            return {"reach": -1, "t": np.zeros(0), "human_position": z, "position": z, "velocity": z, "c": np.zeros(0),
                    "eps": np.zeros(0), "flags": np.zeros(0, int), "version": version}
        s = [r[0] for r in rows]
        return {"reach": s[-1].reach, "t": np.array([x.t for x in s]), "human_position": np.array([r[1] for r in rows]),
                "position": np.array([x.position for x in s]), "velocity": np.array([x.velocity for x in s]),
                "c": np.array([x.c for x in s]), "eps": np.array([x.eps for x in s]),
                "flags": np.array([x.flags for x in s]), "version": version}


class ReachSegmenter:
    """Causal onset/offset detection on the wrist speed (the module doc gives the rule); one ``update`` per sample."""

    def __init__(self, dt: float, *, onset_speed: float = ONSET_SPEED, offset_speed: float = OFFSET_SPEED,
                 min_peak_speed: float = MIN_PEAK_SPEED, smooth_hz: float | None = SMOOTHING_CUTOFF_HZ,
                 max_reach: int | None = None) -> None:
        self.dt, self.onset, self.offset, self.min_peak = dt, onset_speed, offset_speed, min_peak_speed
        self.max_reach = max_reach
        nyquist = 0.5 / dt
        self._sos = None
        if smooth_hz:
            self._sos = scipy.signal.butter(2, min(smooth_hz, 0.4 * nyquist) / nyquist, output="sos")
            self._zi0 = scipy.signal.sosfilt_zi(self._sos)
        self.reset()

    def reset(self) -> None:
        """Forget the past (a new stream)."""
        self.moving = False
        self.armed = True
        self.peak = 0.0
        self.dipped = False
        self.n = 0
        self.speed = 0.0
        self._zi = None

    def _smooth(self, s: float) -> float:
        if self._sos is None:
            return s
        if self._zi is None:
            self._zi = self._zi0 * s
        y, self._zi = scipy.signal.sosfilt(self._sos, [s], zi=self._zi)
        return abs(float(y[0]))

    def update(self, v: np.ndarray) -> str | None:
        """Take velocity sample v [m/s]; return "onset", "offset" (this sample is the last), "cancel" / "split" (the
        reach ended before this sample; with "split" a new one starts at it) or None."""
        s = self.speed = self._smooth(math.sqrt(float(v[0]) ** 2 + float(v[1]) ** 2 + float(v[2]) ** 2))
        if not self.moving:
            if not self.armed:  # after an offset: wait for the hand to come to rest, or for a new fast movement
                if s <= self.onset:
                    self.armed = True
                elif s >= self.min_peak:
                    self.moving, self.peak, self.dipped, self.n = True, s, False, 1
                    return "onset"
                return None
            if s > self.onset:
                self.moving, self.peak, self.dipped, self.n = True, s, False, 1
                return "onset"
            return None
        self.n += 1
        if self.peak < self.min_peak:
            self.peak = max(self.peak, s)
            if self.peak < self.min_peak and s <= self.onset:
                self.moving = False
                return "cancel"
            return None
        if s < self.offset or (self.max_reach is not None and self.n >= self.max_reach):
            self.moving = self.armed = False
            return "offset"
        if s < self.min_peak:
            self.dipped = True
        elif self.dipped:
            self.peak, self.dipped, self.n = s, False, 1
            return "split"
        self.peak = max(self.peak, s)
        return None


def segment_reaches(velocity: np.ndarray, dt: float, config: LiveConfig = LiveConfig(),
                    horizon: int | None = None, *, with_cancelled: bool = False) -> list[tuple[int, int]]:
    """The live cuts of a recorded velocity signal (T, 3) [m/s]: (first, last) sample pairs, inclusive.

    Runs :class:`ReachSegmenter` over the signal as the live path would (so an offline check can alter the same
    samples); a reach still open at the end is cut at the last sample. With ``with_cancelled`` the candidates that
    were cancelled (they too got an alterer and a reach number live) are included, as (first, last, True) triples,
    the others as (first, last, False).
    """
    max_reach = config.max_reach or (4 * horizon if horizon else None)
    seg = ReachSegmenter(dt, onset_speed=config.onset_speed, offset_speed=config.offset_speed,
                         min_peak_speed=config.min_peak_speed, smooth_hz=config.smooth_hz, max_reach=max_reach)
    cuts: list[tuple[int, int]] = []
    start = None
    for t, v in enumerate(np.asarray(velocity, np.float64)):
        ev = seg.update(v)
        if ev in ("cancel", "split") and start is not None:
            cuts.append((start, t - 1, ev == "cancel"))
            start = t if ev == "split" else None
        elif ev == "onset":
            start = t
        elif ev == "offset" and start is not None:
            cuts.append((start, t, False))
            start = None
    if start is not None:
        cuts.append((start, len(velocity) - 1, False))
    return cuts if with_cancelled else [(a, b) for a, b, c in cuts if not c]


class LiveEngine:
    """Wrist samples in, altered samples out, one reach after another (the module doc gives the rules).

    Args:
        bundle: the trained bundle (its dt is the stream's nominal sampling time).
        config: the live settings.
        monitor: optional :class:`LiveMonitor` updated with every output sample.
        stats: counters to update (a fresh :class:`LiveStats` by default).
    """

    def __init__(self, bundle, config: LiveConfig = LiveConfig(), *, monitor: LiveMonitor | None = None,
                 stats: LiveStats | None = None) -> None:
        self.bundle, self.config, self.monitor = bundle, config, monitor
        self.stats = stats or LiveStats()
        self.dt = float(bundle.dt)
        self.corrector = (bundle.corrector is not None) if config.corrector is None else bool(config.corrector)
        if self.corrector and bundle.corrector is None:
            raise InputError("the bundle has no corrector policy (trained with --no-corrector)")
        self._encoding = bundle.sets(config.e_des)[1]
        self.max_reach = config.max_reach or 4 * bundle.horizon
        self.segmenter = ReachSegmenter(self.dt, onset_speed=config.onset_speed, offset_speed=config.offset_speed,
                                        min_peak_speed=config.min_peak_speed, smooth_hz=config.smooth_hz,
                                        max_reach=self.max_reach)
        self._zero = np.zeros(3)
        self._p_h = np.asarray(config.origin, np.float64).copy()
        self._off = np.zeros(3)
        self._off_step = np.zeros(3)
        self._off_left = 0
        self._n_reach = 0
        self._pending = None
        self._pending_final = False
        self._pending_sample: LiveSample | None = None
        self.last_eps = math.nan
        self.new_stream()

    # --- stream state -------------------------------------------------------------------------------------------
    def new_stream(self) -> None:
        """Start a new input stream (a new connection): sequence numbers from 0, no previous sample."""
        self.seq = 0
        self._last_t: float | None = None
        self._last_value: np.ndarray | None = None
        self._restart()

    def _restart(self) -> None:
        self._p_prev: np.ndarray | None = None
        self.segmenter.reset()
        self.mode = "idle"
        self.alterer = None
        self._tail_end = 0
        self._eps = math.nan
        self._last_out: LiveSample | None = None

    @property
    def active(self) -> bool:
        """A reach (or its tail) is being emitted."""
        return self.mode != "idle"

    # --- input ----------------------------------------------------------------------------------------------------
    def feed(self, value: Sequence[float] | np.ndarray, t: float | None = None) -> list[LiveSample]:
        """Take one input sample (SI: m or m/s, per ``config.kind``) stamped t [s]; return the output samples."""
        self.update_eps()
        v = np.asarray(value, np.float64).reshape(-1)
        if v.shape != (3,) or not np.all(np.isfinite(v)) or (t is not None and not math.isfinite(t)):
            self.stats.malformed += 1
            _warn_rate_limited(self.stats.malformed, f"non-finite or wrong-sized sample {value!r} skipped")
            return []
        self.stats.samples_in += 1
        out: list[LiveSample] = []
        if t is None:
            t = (self._last_t + self.dt) if self._last_t is not None else 0.0
        if self._last_t is not None:
            steps = int(round((t - self._last_t) / self.dt))
            if steps >= 2:
                missing = steps - 1
                self.stats.gaps += 1
                if missing <= self.config.max_gap:
                    self.stats.filled += missing
                    t0, v0 = self._last_t, self._last_value
                    for k in range(1, steps):
                        f = k / steps
                        out += self._step(v0 + f * (v - v0), t0 + f * (t - t0), -1, FILLED)
                else:
                    self.stats.gap_restarts += 1
                    log.warning("gap of %d samples in the input (more than max_gap=%d): stream restarted",
                                missing, self.config.max_gap)
                    out += self.end_stream("gap")
        out += self._step(v, t, self.seq, 0)
        self.seq += 1
        self._last_t, self._last_value = t, v
        return out

    def end_stream(self, reason: str = "stalled") -> list[LiveSample]:
        """The input stopped (stall, disconnect, long gap): finish the running reach at once and restart."""
        out: list[LiveSample] = []
        if self.mode != "idle":
            self.stats.stalls += 1
            log.info("input %s during reach %d: its tail is emitted at once", reason, self._n_reach - 1)
            a = self.alterer
            t = self._last_t if self._last_t is not None else 0.0
            p = a.p_a.copy()
            tail = a.finish()
            for k, v_a in enumerate(tail):
                p = p + self.dt * v_a
                last = k == len(tail) - 1
                out.append(self._emit(t + (k + 1) * self.dt, -1, p, v_a, a.c_history[len(a.c_history) - len(tail) + k],
                                      self._eps_now(a, force=last), TAIL | STALLED | (END if last else 0)))
            if not len(tail) and self._last_out is not None:
                self._last_out.flags |= END
            self._close(self._p_h)
        self._restart()
        self._last_t = None
        self._last_value = None
        return out

    # --- one sample -----------------------------------------------------------------------------------------------
    def _step(self, value: np.ndarray, t: float, seq: int, extra: int) -> list[LiveSample]:
        dt = self.dt
        if self.config.kind == "position":
            if self._p_prev is None:
                self._p_prev = value
                self._p_h = value
                return [self._idle(t, seq, self._zero, extra)]
            v = (value - self._p_prev) / dt
            p_before, p_after = self._p_prev, value
            self._p_prev = value
        else:
            v = value
            p_before = self._p_h
            p_after = self._p_h + dt * v
        self._p_h = p_after
        event = self.segmenter.update(v)
        out: list[LiveSample] = []
        if event in ("cancel", "split") and self.mode == "reach":
            if event == "cancel":
                self.stats.cancelled += 1
            else:
                self.stats.tails_cut += 1
            if self._last_out is not None:
                self._last_out.flags |= END
            self._close(p_before)
        if event in ("onset", "split"):
            if self.mode == "tail":
                self.stats.tails_cut += 1
                if self._last_out is not None:
                    self._last_out.flags |= END
                self._close(p_before)
            self._start(p_before)
        if self.mode == "idle":
            out.append(self._idle(t, seq, v, extra))
            return out
        a = self.alterer
        if self.mode == "reach":
            v_a = a.push(v)
            flags = REACH | extra
            if event == "offset":
                ref_len = int(signals.signal_length(self._encoding[a.reference])) if a.reference is not None else 0
                self._tail_end = max(ref_len, a.t)
                self.mode = "tail"
        else:
            v_a = a.push(self._zero)
            flags = TAIL | extra
        done = self.mode == "tail" and a.t >= self._tail_end
        if done:
            flags |= END
        out.append(self._emit(t, seq, a.p_a, v_a, a.c_history[-1], self._eps_now(a, force=done), flags))
        if done:
            self._close(p_after)
        return out

    def _eps_now(self, a, force: bool = False) -> float:
        """The ε̂ to report now (the last evaluation's); schedules an evaluation when one is due."""
        if force or a.t % self.config.eps_every == 0 or a.t == 1:
            self._pending = a
            self._pending_final = force
        return self._eps

    def update_eps(self) -> None:
        """Evaluate a due ε̂ (a classifier call, milliseconds): the session calls it after the sample went out, so it
        is off the latency path; :meth:`feed` calls it first if nobody did. The END sample of a reach, already sent,
        gets its final ε̂ afterwards (seen by the monitor and in ``last_eps``)."""
        a = self._pending
        if a is None:
            return
        self._pending = None
        try:
            e = a.eps_so_far()
        except ValueError:  # e.g. a signal that is still all zeros has no length to resample: ε̂ undefined
            e = math.nan
        if self._pending_final and self._pending_sample is not None:
            self._pending_sample.eps = e
        self._pending_sample = None
        if self.alterer is a:
            self._eps = e
        self.last_eps = e

    def _start(self, p_start: np.ndarray) -> None:
        self.alterer = self.bundle.alterer(self.config.e_des, config=self.config.online, corrector=self.corrector,
                                           p_start=p_start)
        self.mode = "reach"
        self._eps = math.nan
        self._reach_id = self._n_reach
        self._n_reach += 1
        self.stats.reaches += 1

    def _close(self, p_human: np.ndarray) -> None:
        """Back to the human: carry the last output's distance to the hand, decaying over ``settle`` samples."""
        last = self._last_out
        if last is not None and self.config.settle > 0:
            self._off = last.position - p_human
            self._off_left = self.config.settle
            self._off_step = self._off / self.config.settle
        else:
            self._off = np.zeros(3)
            self._off_left = 0
        self.mode = "idle"
        self.alterer = None
        self._eps = math.nan

    def _offset(self) -> tuple[np.ndarray, np.ndarray]:
        """The carried offset [m] for this sample and its rate [m/s]; advances the decay by one sample."""
        if self._off_left <= 0:
            return self._zero, self._zero
        self._off_left -= 1
        if self._off_left == 0:
            self._off = np.zeros(3)
        else:
            self._off = self._off - self._off_step
        return self._off, -self._off_step / self.dt

    def _idle(self, t: float, seq: int, v: np.ndarray, extra: int) -> LiveSample:
        off, off_v = self._offset()
        return self._emit(t, seq, self._p_h + off, v + off_v, 1.0, math.nan, extra, offset=False)

    def _emit(self, t: float, seq: int, p: np.ndarray, v: np.ndarray, c: float, eps: float, flags: int,
              *, offset: bool = True) -> LiveSample:
        if offset:
            off, off_v = self._offset()
            p, v = p + off, v + off_v
        reach = self._reach_id if flags & (REACH | TAIL) else -1
        s = LiveSample(float(t), int(seq), np.array(p, np.float64), np.array(v, np.float64), float(c), float(eps), reach, flags)
        self._last_out = s
        if flags & END and self._pending is not None:
            self._pending_sample = s
        self.stats.samples_out += 1
        if self.monitor is not None:
            self.monitor.add(s, self._p_h.copy())
        return s


def _warn_rate_limited(count: int, message: str) -> None:
    """Log the first 10 occurrences, then every 1000th (a flood of bad input never floods the log)."""
    if count <= 10 or count % 1000 == 0:
        log.warning("%s (%d so far)", message, count)
