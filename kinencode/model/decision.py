"""When ε̂ says e_des: the score of a classifier output for the information asked, and the threshold of its decision.

Light on purpose (numpy only): whatever judges an alteration's success reads these without loading a model.
"""

from __future__ import annotations

import numpy as np

__all__ = ["SUCCESS_THRESHOLD", "score"]

SUCCESS_THRESHOLD = 0.5
"""ε̂ above this says "encodes": the classifier's decision, and the success criterion of every alteration
(:func:`score` of its ε̂ above it; the paper's clipping would be 0.9)."""


def score(eps: np.ndarray, e_des: int) -> np.ndarray:
    """How strongly a classifier output says e_des: ε̂ for e_des = 1, 1 − ε̂ for e_des = 0 (removing the information
    mirrors adding it)."""
    return eps if e_des == 1 else 1.0 - eps
