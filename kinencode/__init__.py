"""kinencode: encode information (e.g. fear) in the kinematics of reach-to-grasp movements.

Implements De Lellis et al., "Data-driven architecture to encode information in the kinematics of robots and
artificial avatars", IEEE Control Systems Letters 8 (2024).
"""

from kinencode.trials import CONTRASTS, Contrast, Trial, TrialSet

__version__ = "0.1.0"

__all__ = ["CONTRASTS", "Contrast", "Trial", "TrialSet", "__version__"]
