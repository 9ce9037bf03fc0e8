"""The settings of the live path, and the loaders' reach thresholds they default to."""

from __future__ import annotations

import dataclasses

from kinencode.alter.online import OnlineConfig
from kinencode.alter.registry import available_methods, online_methods
from kinencode.errors import InputError
from kinencode.io.mocap import MIN_PEAK_SPEED, OFFSET_SPEED, ONSET_SPEED, SMOOTHING_CUTOFF_HZ, TO_METRES

# The loaders' reach thresholds [m/s] (kinencode.io.mocap's, which find_reaches defaults to): re-exported here.
__all__ = ["DEFAULT_METHODS", "MIN_PEAK_SPEED", "OFFSET_SPEED", "ONSET_SPEED", "LiveConfig"]

DEFAULT_METHODS = ("online_smooth_corrector", "online_smooth")
"""What a stream runs when no method is named: the first of these the bundle can run for e_des (the smooth scheme,
with its corrector where the bundle has one)."""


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
    method: str | None = None
    """The online method of :data:`kinencode.alter.registry.METHODS` that alters each reach (its streaming alterer
    and corrector); None: the first of :data:`DEFAULT_METHODS` the bundle can run for e_des."""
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
    """Samples a :class:`~kinencode.live.monitor.LiveMonitor` keeps."""

    def __post_init__(self) -> None:
        if self.kind not in ("position", "velocity"):
            raise InputError(f"kind must be 'position' or 'velocity', got {self.kind!r}")
        if str(self.unit).lower() not in TO_METRES:
            raise InputError(f"unknown unit {self.unit!r} (known: {', '.join(TO_METRES)})")
        if self.e_des not in (0, 1):
            raise InputError(f"e_des must be 0 or 1, got {self.e_des!r}")
        if not 0 < self.onset_speed < self.min_peak_speed:
            raise InputError("need 0 < onset_speed < min_peak_speed")
        if self.method is not None and self.method not in online_methods():
            raise InputError(f"a stream runs an online method ({', '.join(online_methods())}), not {self.method!r}")

    def method_for(self, bundle) -> str:
        """The online method this stream runs with ``bundle``: :attr:`method`, or the first of
        :data:`DEFAULT_METHODS` the bundle can run for e_des."""
        if self.method is not None:
            return self.method
        can = available_methods(bundle, self.e_des)
        return next(m for m in DEFAULT_METHODS if m in can)

    @property
    def scale(self) -> float:
        """Transport unit -> metres."""
        return TO_METRES[str(self.unit).lower()]
