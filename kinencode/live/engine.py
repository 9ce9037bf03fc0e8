"""The transport-free core of the live path: one online alterer per segmented reach, gaps, stalls, the way back.

:class:`LiveEngine` takes wrist samples one at a time (position [m] or velocity [m/s], with time stamps [s]) and
returns the altered samples (:class:`~kinencode.live.sample.LiveSample`), each with c(t), ε̂ and flags (``FILLED``,
``TAIL``, ``STALLED``...); it holds no thread and no socket. A stream's state is one :class:`Mode`.

The rules (segmentation, tails, the offset between reaches, position input, gaps, stalls, ε̂, bad input):
docs/design.md, "The live engine".
"""

from __future__ import annotations

import enum
import logging
import math
from collections.abc import Sequence

import numpy as np

from kinencode import signals
from kinencode.alter.registry import online_alterer
from kinencode.live.config import LiveConfig
from kinencode.live.monitor import LiveMonitor, LiveStats
from kinencode.live.sample import END, FILLED, REACH, STALLED, TAIL, LiveSample
from kinencode.live.segment import Event, ReachSegmenter

__all__ = ["LiveEngine", "Mode", "warn_rate_limited"]

log = logging.getLogger("kinencode.live")


class Mode(enum.Enum):
    """Where a :class:`LiveEngine`'s stream stands."""

    IDLE = "idle"
    """Between reaches: the output is the human's (plus the decaying offset)."""
    REACH = "reach"
    """Inside a reach: each human sample goes through the reach's online alterer."""
    TAIL = "tail"
    """After the person stopped: the alterer's tail goes out, one sample per incoming sample."""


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
        self.method = config.method_for(bundle)  # the registry's online method each reach runs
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
        # The first reach must not wait for the compiled step (kinencode.alter.smooth_step) to be loaded from its cache,
        # or compiled on a fresh install (~5 s): an alterer of this very kind takes one sample now. A corrector the
        # bundle lacks for e_des is the InputError of registry.corrector_for, here, before any input.
        self._new_alterer(self._p_h).push(self._zero)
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
        self.mode = Mode.IDLE
        self.alterer = None
        self._tail_end = 0
        self._eps = math.nan
        self._last_out: LiveSample | None = None

    @property
    def active(self) -> bool:
        """A reach (or its tail) is being emitted."""
        return self.mode is not Mode.IDLE

    # --- input ----------------------------------------------------------------------------------------------------
    def feed(self, value: Sequence[float] | np.ndarray, t: float | None = None) -> list[LiveSample]:
        """Take one input sample (SI: m or m/s, per ``config.kind``) stamped t [s]; return the output samples."""
        self.update_eps()
        v = np.asarray(value, np.float64).reshape(-1)
        if v.shape != (3,) or not np.all(np.isfinite(v)) or (t is not None and not math.isfinite(t)):
            self.stats.malformed += 1
            warn_rate_limited(self.stats.malformed, f"non-finite or wrong-sized sample {value!r} skipped")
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
        if self.mode is not Mode.IDLE:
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
        if event in (Event.CANCEL, Event.SPLIT) and self.mode is Mode.REACH:
            if event is Event.CANCEL:
                self.stats.cancelled += 1
                if self.monitor is not None:
                    self.monitor.cancel_current()
            else:
                self.stats.tails_cut += 1
            if self._last_out is not None:
                self._last_out.flags |= END
            self._close(p_before)
        if event in (Event.ONSET, Event.SPLIT):
            if self.mode is Mode.TAIL:
                self.stats.tails_cut += 1
                if self._last_out is not None:
                    self._last_out.flags |= END
                self._close(p_before)
            self._start(p_before)
        if self.mode is Mode.IDLE:
            out.append(self._idle(t, seq, v, extra))
            return out
        a = self.alterer
        if self.mode is Mode.REACH:
            v_a = a.push(v)
            flags = REACH | extra
            if event is Event.OFFSET:
                ref_len = int(signals.signal_length(self._encoding[a.reference])) if a.reference is not None else 0
                self._tail_end = max(ref_len, a.t)
                self.mode = Mode.TAIL
        else:
            v_a = a.push(self._zero)
            flags = TAIL | extra
        done = self.mode is Mode.TAIL and a.t >= self._tail_end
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

    def _new_alterer(self, p_start: np.ndarray):
        """A fresh alterer of :attr:`method` for a reach starting at p_start [m] (the registry builds it)."""
        return online_alterer(self.bundle, self.method, self.config.e_des, config=self.config.online, p_start=p_start)

    def _start(self, p_start: np.ndarray) -> None:
        self.alterer = self._new_alterer(p_start)
        self.mode = Mode.REACH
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
        self.mode = Mode.IDLE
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
        s = LiveSample(float(t), int(seq), np.array(p, np.float64), np.array(v, np.float64), float(c), float(eps),
                       reach, flags)
        self._last_out = s
        if flags & END and self._pending is not None:
            self._pending_sample = s
        self.stats.samples_out += 1
        if self.monitor is not None:
            self.monitor.add(s, self._p_h.copy())
        return s


def warn_rate_limited(count: int, message: str) -> None:
    """Log the first 10 occurrences, then every 1000th (a flood of bad input never floods the log)."""
    if count <= 10 or count % 1000 == 0:
        log.warning("%s (%d so far)", message, count)
