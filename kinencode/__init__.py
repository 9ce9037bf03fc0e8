"""kinencode: encode information (e.g. fear) in the kinematics of reach-to-grasp movements.

Implements De Lellis et al., "Data-driven architecture to encode information in the kinematics of robots and
artificial avatars", IEEE Control Systems Letters 8 (2024). The public API is re-exported here; the names that
bring torch or Pinocchio (the bundle, the alterations) load on first use, so that ``import kinencode`` stays light.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from kinencode.errors import InputError
from kinencode.trials import CONTRASTS, Contrast, Trial, TrialSet

# `alter` names a subpackage and the public function. Python binds a package's attribute to a subpackage when the
# subpackage is first imported, which would hide the lazy function below for good; so the subpackage (an empty
# __init__) is imported here, first, and its attribute removed: later imports of it do not bind it again.
importlib.import_module("kinencode.alter")
del globals()["alter"]

__version__ = "0.3.0"  # the one source (pyproject reads it); raised as the outputs change

_LAZY = {
    "load_study": "kinencode.defaults", "load_bundle": "kinencode.defaults",
    "Bundle": "kinencode.model.bundle", "train_bundle": "kinencode.model.train",
    "save_bundle": "kinencode.model.bundle",
    "evaluate": "kinencode.model.evaluate",
    "Alteration": "kinencode.alter.alteration", "altered_trial": "kinencode.alter.alteration",
    "alter": "kinencode.alter.registry", "METHODS": "kinencode.alter.registry", "write": "kinencode.io",
    "one_blas_thread": "kinencode._threads", "LRUCache": "kinencode._cache",
}

if TYPE_CHECKING:
    from kinencode._cache import LRUCache
    from kinencode._threads import one_blas_thread
    from kinencode.alter.alteration import Alteration, altered_trial
    from kinencode.alter.registry import METHODS, alter
    from kinencode.defaults import load_bundle, load_study
    from kinencode.io import write
    from kinencode.model.bundle import Bundle, save_bundle
    from kinencode.model.evaluate import evaluate
    from kinencode.model.train import train_bundle


def __getattr__(name: str) -> Any:
    """The heavy names, imported when first asked for (PEP 562)."""
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'kinencode' has no attribute {name!r}")


__all__ = ["CONTRASTS", "Contrast", "InputError", "Trial", "TrialSet", "__version__", *_LAZY]
