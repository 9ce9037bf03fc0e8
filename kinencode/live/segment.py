"""Causal reach segmentation of a wrist stream: where a live reach starts and ends.

The loaders' speed thresholds [m/s] (onset, offset, minimum peak; :func:`kinencode.io.mocap.find_reaches`) on the
speed ‖v‖ smoothed by a causal 2nd-order Butterworth low-pass at the loaders' cut-off; a reach is at most
``max_reach`` samples.

The rules (confirmation, cancellation, the next onset, the end): docs/design.md, "Live reach segmentation".
"""

from __future__ import annotations

import enum
import math

import numpy as np
import scipy.signal

from kinencode.io.mocap import SMOOTHING_CUTOFF_HZ
from kinencode.live.config import MIN_PEAK_SPEED, OFFSET_SPEED, ONSET_SPEED, LiveConfig

__all__ = ["Event", "ReachSegmenter", "segment_reaches"]


class Event(enum.Enum):
    """What one sample did to the segmentation (:meth:`ReachSegmenter.update`; None when nothing happened)."""

    ONSET = "onset"
    """A reach starts at this sample."""
    OFFSET = "offset"
    """This sample is the reach's last."""
    CANCEL = "cancel"
    """The reach, never confirmed, ended before this sample."""
    SPLIT = "split"
    """The reach ended before this sample, and a new one starts at it."""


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
            sos = scipy.signal.butter(2, min(smooth_hz, 0.4 * nyquist) / nyquist, output="sos")
            # Plain floats: one sample through scipy.signal.sosfilt cost ~0.2 ms of call overhead on the live path.
            self._sos = [tuple(float(x) for x in section) for section in sos]
            self._zi0 = [tuple(float(x) for x in z) for z in scipy.signal.sosfilt_zi(sos)]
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
        """One sample through the Butterworth sections, started at rest at the first sample's value: the transposed
        direct form II of scipy.signal.sosfilt, in the same order of operations (a test checks equality)."""
        if self._sos is None:
            return s
        if self._zi is None:
            self._zi = [[z0 * s, z1 * s] for z0, z1 in self._zi0]
        x = s
        for (b0, b1, b2, _, a1, a2), z in zip(self._sos, self._zi):
            y = b0 * x + z[0]
            z[0] = b1 * x - a1 * y + z[1]
            z[1] = b2 * x - a2 * y
            x = y
        return abs(x)

    def update(self, v: np.ndarray) -> Event | None:
        """Take velocity sample v [m/s]; return what it did to the segmentation, or None."""
        s = self.speed = self._smooth(math.sqrt(float(v[0]) ** 2 + float(v[1]) ** 2 + float(v[2]) ** 2))
        if not self.moving:
            if not self.armed:  # after an offset: wait for the hand to come to rest, or for a new fast movement
                if s <= self.onset:
                    self.armed = True
                elif s >= self.min_peak:
                    self.moving, self.peak, self.dipped, self.n = True, s, False, 1
                    return Event.ONSET
                return None
            if s > self.onset:
                self.moving, self.peak, self.dipped, self.n = True, s, False, 1
                return Event.ONSET
            return None
        self.n += 1
        if self.peak < self.min_peak:
            self.peak = max(self.peak, s)
            if self.peak < self.min_peak and s <= self.onset:
                self.moving = False
                return Event.CANCEL
            return None
        if s < self.offset or (self.max_reach is not None and self.n >= self.max_reach):
            self.moving = self.armed = False
            return Event.OFFSET
        if s < self.min_peak:
            self.dipped = True
        elif self.dipped:
            self.peak, self.dipped, self.n = s, False, 1
            return Event.SPLIT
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
    cuts: list[tuple[int, int, bool]] = []
    start = None
    for t, v in enumerate(np.asarray(velocity, np.float64)):
        ev = seg.update(v)
        if ev in (Event.CANCEL, Event.SPLIT) and start is not None:
            cuts.append((start, t - 1, ev is Event.CANCEL))
            start = t if ev is Event.SPLIT else None
        elif ev is Event.ONSET:
            start = t
        elif ev is Event.OFFSET and start is not None:
            cuts.append((start, t, False))
            start = None
    if start is not None:
        cuts.append((start, len(velocity) - 1, False))
    return cuts if with_cancelled else [(a, b) for a, b, c in cuts if not c]
