"""The lab's geometry in the lab frame (docs/design.md: z up, y forward, x lateral, origin on the table below the
start).

The reach-to-grasp of the original study: the wrist starts resting above the table and reaches one of two cubes,
about 0.4 m forward (docs/method.md §5: net displacement -70, 384, 54 mm on average).
"""

from __future__ import annotations

import numpy as np

__all__ = ["CUBE_COLOURS", "CUBE_POSITIONS", "CUBE_SIZE", "START_POSITION", "TABLE_SIZE"]

START_POSITION = np.array([0.0, 0.0, 0.05])
"""Wrist position at rest before the reach [m]: 5 cm above the table (the hand lies flat)."""

CUBE_SIZE = 0.05
"""Edge of each cube [m]."""

CUBE_POSITIONS: dict[str, np.ndarray] = {
    "blue": np.array([-0.10, 0.39, CUBE_SIZE / 2]),
    "yellow": np.array([-0.04, 0.39, CUBE_SIZE / 2]),
}
"""Centres of the two cubes [m]; the wrist ends about 8 cm above and 0.5 cm before a cube's centre when grasping."""

CUBE_COLOURS: dict[str, tuple[int, int, int]] = {"blue": (40, 90, 220), "yellow": (235, 200, 30)}

TABLE_SIZE = np.array([0.9, 0.7])
"""Table top (x, y) extent [m], centred at (x=-0.05, y=0.25)."""
TABLE_CENTRE = np.array([-0.05, 0.25, 0.0])
