"""The original study's design (docs/method.md §5): participants, trial numbers, blocks, classes and counts.

Each participant does 24 baseline trials (trial numbers 1–24, 12 per cube in random order) and 36 conditioning
trials (61–96) in two blocks of 18: the last block of the association phase (61–78, ``phase="association"``,
``subphase=3``) and the first of the extinction phase (79–96, ``phase="extinction"``, ``subphase=1``), each with 9
CS+ and 9 CS− trials in random order. The CS+ cube is the participant's feared colour (counterbalanced: even
participants fear blue, odd ones yellow). Labels follow the paper's contrast: CS+ 1, baseline 0, CS− None.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from kinencode import lab
from kinencode.trials import Trial

__all__ = ["CLASSES", "GROUP_OF_CLASS", "PER_PARTICIPANT", "class_of", "class_of_metadata", "feared_colour",
           "keep_counts",
           "label_of", "participant_name", "schedule"]

CLASSES = ("baseline", "CS+", "CS-")
"""The study's three classes of trials."""
GROUP_OF_CLASS = {"baseline": "baseline", "CS+": "csplus", "CS-": "csminus"}
"""The class's group name in a study model's file (``<group>_mean``, ...)."""
PER_PARTICIPANT = {"baseline": 24, "CS+": 18, "CS-": 18}
"""Trials each participant does per class."""

_BASELINE_NUMBERS = np.arange(1, 25)
_BLOCKS = (("association", 3, np.arange(61, 79)), ("extinction", 1, np.arange(79, 97)))


def participant_name(i: int) -> str:
    """The i-th participant's name (0 -> P006, as the original's P006–P016)."""
    return f"P{6 + i:03d}"


def feared_colour(i: int) -> str:
    """The i-th participant's CS+ cube colour (counterbalanced)."""
    colours = sorted(lab.CUBE_POSITIONS)
    return colours[i % len(colours)]


def schedule(feared: str, rng: np.random.Generator) -> list[dict[str, Any]]:
    """One participant's trials in order: metadata only (trial_number, phase, subphase, condition, target)."""
    colours = sorted(lab.CUBE_POSITIONS)
    other = next(c for c in colours if c != feared)
    rows: list[dict[str, Any]] = []
    targets = rng.permutation(np.repeat(colours, len(_BASELINE_NUMBERS) // 2))
    for n, target in zip(_BASELINE_NUMBERS, targets):
        rows.append(dict(trial_number=int(n), phase="baseline", subphase=1, condition="", target=str(target)))
    for phase, subphase, numbers in _BLOCKS:
        cs = rng.permutation(np.repeat(["CS+", "CS-"], len(numbers) // 2))
        for n, c in zip(numbers, cs):
            rows.append(dict(trial_number=int(n), phase=phase, subphase=subphase, condition=str(c),
                             target=feared if c == "CS+" else other))
    return rows


def class_of_metadata(meta: dict[str, Any]) -> str:
    """"baseline", "CS+" or "CS-" (or the condition as written) from a trial's phase/condition metadata."""
    if str(meta.get("phase", "")).lower() == "baseline":
        return "baseline"
    return str(meta.get("condition", "")).upper()


def class_of(t: Trial) -> str:
    """The trial's class from its metadata (see :func:`class_of_metadata`)."""
    return class_of_metadata(t.metadata)


def label_of(meta: dict[str, Any]) -> int | None:
    """The paper's label of a scheduled trial: CS+ 1, baseline 0, CS− None."""
    cls = class_of_metadata(meta)
    return 0 if cls == "baseline" else (1 if cls == "CS+" else None)


def keep_counts(classes: np.ndarray, counts: dict[str, int], rng: np.random.Generator) -> np.ndarray:
    """A mask keeping ``counts[cls]`` trials of each class, dropped at random (the original's counts)."""
    keep = np.ones(len(classes), dtype=bool)
    for cls, count in counts.items():
        idx = np.flatnonzero(classes == cls)
        keep[rng.choice(idx, size=len(idx) - count, replace=False)] = False
    return keep
