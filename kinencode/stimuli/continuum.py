"""Graded continua: K movements per trial from the person's own (level 0, weight 0) to a method's altered movement
(weight 1) and, with ``beyond``, past it, at evenly spaced weights w.

How a level is made depends on the method (:data:`DESIGN`, recorded in the manifest):

- ``offline_exact``, ``offline_table`` (eq. (7) blends): the method's own blend weight moves,
  c_w = 1 − w (1 − c*), c* the c the method chose, with the same reference v_r; w > 1 extrapolates
  (c_w < c*, below 0 for w > 1 / (1 − c*)): the blend goes past the method's movement, away from the person's.
- ``offline_retimed``: the same for c, and the duration factor alike, s_w = 1 + w (s* − 1), with the reference the
  method kept; w = 1 is the method's movement exactly.
- the online methods: v(w) = v_h + w (v_a − v_h) sample by sample (so the positions are the same mix). They choose
  c(t) causally and have no single weight to extrapolate, so ``beyond`` is refused for them.

Every level is scored as the method's movements are (ε̂, the plausibility checks, ends on the object); a level
that fails one is kept and marked (:func:`level_record`).
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING, Any

import numpy as np

from kinencode import signals
from kinencode.alter import retime
from kinencode.alter.alteration import Alteration
from kinencode.errors import InputError
from kinencode.model import blending

if TYPE_CHECKING:
    from kinencode.model.bundle import Bundle
    from kinencode.stimuli.rank import Row

__all__ = ["BEYOND_MAX", "DESIGN", "WEIGHTED", "Level", "check_levels", "design_of", "level_alteration",
           "level_record", "level_weights", "levels_of"]

BEYOND_MAX = 1.5
"""The largest weight with ``beyond``: half as far again past the method's movement."""

WEIGHTED = ("offline_exact", "offline_table", "offline_retimed")
"""The methods with a blend weight of their own, which ``beyond`` extrapolates."""

DESIGN = {
    "offline_exact": "eq. (7) blend at c_w = 1 - w (1 - c*), c* the method's c, the same reference v_r",
    "offline_table": "eq. (7) blend at c_w = 1 - w (1 - c*), c* the method's c (the w-tilde table's), the same v_r",
    "offline_retimed": "blend at c_w = 1 - w (1 - c*) with the kept reference, retimed by s_w = 1 + w (s* - 1)",
    "online": "v(w) = v_h + w (v_a - v_h) sample by sample (no single weight: no extrapolation)",
}
"""How each method's levels are made (the online methods all share the ``online`` entry)."""


@dataclasses.dataclass(frozen=True)
class Level:
    """One level of a continuum: its index (0 …) and weight w (0 = the person's movement, 1 = the method's)."""

    level: int
    weight: float

    def version(self, method: str) -> str:
        """The version name of the method at this level (``original`` at level 0)."""
        return "original" if self.level == 0 else f"{method}_L{self.level}"


def level_weights(k: int, beyond: bool = False) -> np.ndarray:
    """K evenly spaced weights from 0 to 1, or to :data:`BEYOND_MAX` with ``beyond``."""
    return np.linspace(0.0, BEYOND_MAX if beyond else 1.0, int(k))


def levels_of(k: int, beyond: bool = False) -> tuple[Level, ...]:
    """The K levels (:func:`level_weights`)."""
    return tuple(Level(i, float(w)) for i, w in enumerate(level_weights(k, beyond)))


def design_of(method: str) -> str:
    """How the method's levels are made (:data:`DESIGN`)."""
    return DESIGN.get(method, DESIGN["online"])


def check_levels(levels: int | None, beyond: bool, methods: tuple[str, ...]) -> None:
    """Refuse a continuum that cannot be made (one :class:`InputError`): fewer than 2 levels, ``beyond`` without
    levels, or ``beyond`` for a method without a weight of its own."""
    if levels is None:
        if beyond:
            raise InputError("--beyond extends a continuum; give --levels K too")
        return
    if levels < 2:
        raise InputError(f"--levels must be at least 2 (the original and the altered movement), got {levels}")
    unweighted = [m for m in methods if m not in WEIGHTED]
    if beyond and unweighted:
        raise InputError(f"--beyond extrapolates a method's blend weight; {', '.join(unweighted)} "
                         f"{'has' if len(unweighted) == 1 else 'have'} none (methods with one: {', '.join(WEIGHTED)})")


def level_alteration(bundle: Bundle, base: Alteration, weight: float) -> Alteration:
    """The method's movement ``base`` moved to weight w along its continuum (the module docstring). ε̂ is that of the
    whole movement at every level (an online method's own ε̂ cuts v_a to its reference's length, which would score
    level 0, the person's movement, differently from the original)."""
    if base.method in WEIGHTED:
        if weight == 1.0:
            return base
        return _scored(bundle, base, _blend_level(bundle, base, weight), 1.0 - weight * (1.0 - float(base.c[0])))
    v_h = signals.pad(base.trial.velocity, len(base.velocity))
    return _scored(bundle, base, v_h + weight * (base.velocity - v_h), 1.0 - weight * (1.0 - base.c),
                   alpha=weight * base.alpha)


def _blend_level(bundle: Bundle, base: Alteration, weight: float) -> np.ndarray:
    """The offline methods' level: eq. (7) at c_w (and, retimed, the duration factor s_w), unpadded (T, 3)."""
    v_h = np.asarray(base.trial.velocity, np.float64)
    _, en = bundle.sets(base.e_des)
    v_r = en[base.reference_index]
    c_star = float(base.c[0])
    c_w = 1.0 - weight * (1.0 - c_star)
    blends, lengths = blending.blend_normalised(v_h, v_r, c_w)
    v_b = blends[0, : int(lengths[0])]
    if base.method != "offline_retimed":
        return v_b
    star, star_len = blending.blend_normalised(v_h, v_r, c_star)
    s_star = retime.duration_factor(star[0, : int(star_len[0])], v_h)
    return retime.retime(v_b, 1.0 + weight * (s_star - 1.0))


def _scored(bundle: Bundle, base: Alteration, v: np.ndarray, c: float | np.ndarray, *,
            alpha: np.ndarray | None = None) -> Alteration:
    """An Alteration of velocity v built as the method builds its own: the common horizon, positions from the
    person's start, c(t) (a constant for the offline methods), ε̂ of the whole movement, the final distance."""
    trial = base.trial
    h = max(len(v), trial.n_samples, int(signals.signal_length(base.reference_velocity)))
    v_a, v_h, v_r = (signals.pad(x, h) for x in (v, trial.velocity, base.reference_velocity[:h]))
    p0 = trial.position[0]
    p_a, p_h, p_r = (signals.integrate(x, p0, trial.dt) for x in (v_a, v_h, v_r))
    eps = float(bundle.encoder.predict(v_a))
    c_h = np.full(h, float(c)) if np.ndim(c) == 0 else signals.pad(c, h)
    a = np.zeros((h, 3)) if alpha is None else signals.pad(alpha, h)
    return dataclasses.replace(base, velocity=v_a, position=p_a, human_velocity=v_h, human_position=p_h,
                               reference_velocity=v_r, reference_position=p_r, c=c_h, alpha=a, eps=eps,
                               final_distance=float(np.linalg.norm(p_h[-1] - p_a[-1])))


def level_record(level: Level, row: Row) -> dict[str, Any]:
    """A level's manifest record: its level and weight, ε̂, the checks, ends-on-object, and what it fails."""
    from kinencode.alter.alteration import DELTA_POS

    ends = bool(row.final_distance <= DELTA_POS)
    fails = [*row.failed, *(() if ends else ("ends_on_object",))]
    return {"level": level.level, "weight": level.weight, "eps": row.eps_after, "score": row.score,
            "plausible": row.plausible, "ends_on_object": ends, "final_distance_m": row.final_distance,
            "checks": [dataclasses.asdict(ch) for ch in row.checks], "passes": not fails, "fails": fails}
