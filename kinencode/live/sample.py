"""One altered output sample of the live path, and its flag bits (they go on the wire as one integer)."""

from __future__ import annotations

import dataclasses

import numpy as np

__all__ = ["END", "FILLED", "REACH", "STALLED", "TAIL", "LiveSample"]

REACH, TAIL, FILLED, END, STALLED = 1, 2, 4, 8, 16
"""Flags of a :class:`LiveSample`: inside a reach; in its tail after the person stopped; synthesised for a dropped
input sample; the last sample of a reach's output; emitted at once because the input stopped."""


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
