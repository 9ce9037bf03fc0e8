"""The live Fig. 6 under the scene: v_x, v_y, v_z of the three signals, c(t) and ε̂(t) so far, with a time cursor.

uPlot cannot be told where its cursor is from the server, so the playback time is a series of its own: a vertical
segment drawn through three samples inserted at that time (the other series are interpolated there), on fixed y
ranges so the segment's ends fall outside the plot and are clipped.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import viser.uplot

from kinencode import signals
from kinencode_app.scene import COLOURS
from kinencode_app.session import View

__all__ = ["Plots"]

_CURSOR = "#444444"


def _rgb(name: str) -> str:
    r, g, b = COLOURS[name]
    return f"rgb({r},{g},{b})"


def _series(t: np.ndarray, curves: list[np.ndarray], lo: float, hi: float, at: float) -> tuple[np.ndarray, ...]:
    """x and the curves with three samples inserted at ``at``, plus the cursor series (off-range except there)."""
    i = int(np.searchsorted(t, at))
    x = np.insert(t, i, [at, at, at])
    out = [x]
    for y in curves:
        out.append(np.insert(y, i, [np.interp(at, t, y)] * 3))
    span = hi - lo
    cursor = np.full(len(x), lo - span)
    cursor[i + 1] = hi + span
    out.append(cursor)
    return tuple(np.asarray(a, np.float64) for a in out)


def _range(*curves: np.ndarray) -> tuple[float, float]:
    lo = float(min(np.min(c) for c in curves))
    hi = float(max(np.max(c) for c in curves))
    pad = 0.08 * max(hi - lo, 1e-3)
    return lo - pad, hi + pad


class Plots:
    """The uPlot charts of one tab (created in the GUI container that is current when constructed)."""

    def __init__(self, gui: Any) -> None:
        self._view: View | None = None
        self._ranges: dict[str, tuple[float, float]] = {}
        empty = (np.zeros(2), np.zeros(2))
        self.handles: dict[str, Any] = {}
        signal_series = [viser.uplot.Series(label=n, stroke=_rgb(n), width=2)
                         for n in ("human", "reference", "altered")]
        for key, title, series in (
            ("c", "c(t), the correction α(t) or gain, and ε̂(t) of the signal so far", [
                viser.uplot.Series(label="c", stroke="rgb(120,60,170)", width=2),
                viser.uplot.Series(label="α / gain", stroke="rgb(230,140,20)", width=2),
                viser.uplot.Series(label="ε̂ altered", stroke=_rgb("altered"), width=2, dash=[6, 3]),
                viser.uplot.Series(label="ε̂ human", stroke=_rgb("human"), width=2, dash=[6, 3])]),
            ("vy", "v_y [m/s] (forward)", signal_series),
            ("vx", "v_x [m/s] (lateral)", signal_series),
            ("vz", "v_z [m/s] (up)", signal_series),
        ):
            all_series = (viser.uplot.Series(label="t [s]"), *series,
                          viser.uplot.Series(label="now", stroke=_CURSOR, width=1))
            self.handles[key] = gui.add_uplot(
                data=empty + tuple(np.zeros(2) for _ in range(len(all_series) - 2)), series=all_series, title=title,
                scales={"x": viser.uplot.Scale(time=False, auto=True), "y": viser.uplot.Scale(range=(0.0, 1.0))},
                legend=viser.uplot.Legend(show=True), height=130, aspect=3.0)

    def show(self, view: View, eps: tuple[np.ndarray, np.ndarray], at: float) -> None:
        """New signals (a new view and its ε̂(t) curves, altered and human) with the cursor at ``at`` [s]."""
        self._view = view
        a = view.alteration
        n = view.n_frames
        curves = self._curves(view, eps)
        for key, cs in curves.items():
            lo, hi = (-0.05, max(1.05, 1.05 * float(max(np.max(c) for c in cs)))) if key == "c" else _range(*cs)
            self._ranges[key] = (lo, hi)
            self.handles[key].scales = {"x": viser.uplot.Scale(time=False, auto=True),
                                        "y": viser.uplot.Scale(range=(lo, hi))}
        self._t = a.trial.dt * np.arange(n)
        self._curves_cache = curves
        self.cursor(at)

    def _curves(self, view: View, eps: tuple[np.ndarray, np.ndarray]) -> dict[str, list[np.ndarray]]:
        a = view.alteration
        n = view.n_frames
        h, r = signals.pad(a.human_velocity, n), signals.pad(a.reference_velocity, n)
        # The correction: eq. (16)'s α (largest over the axes) or the smooth scheme's gain, which is the same on each.
        correction = np.max(np.asarray(a.alpha, np.float64).reshape(n, -1), axis=1)
        out = {"c": [a.c.astype(np.float64), correction, signals.pad(eps[0], n), signals.pad(eps[1], n)]}
        for axis, key in enumerate(("vx", "vy", "vz")):
            out[key] = [h[:, axis], r[:, axis], a.velocity[:, axis]]
        return out

    def cursor(self, at: float) -> None:
        """Move the time cursor to ``at`` [s]."""
        if self._view is None:
            return
        for key, cs in self._curves_cache.items():
            lo, hi = self._ranges[key]
            self.handles[key].data = _series(self._t, cs, lo, hi, at)
