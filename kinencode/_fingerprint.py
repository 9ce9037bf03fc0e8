"""Keys of stored results that cannot go stale: the code that computes them and the study with its metadata.

:func:`code_fingerprint` is a SHA-256 of every source file of the installed ``kinencode`` package that computes
results (read once per process), so a result stored by one version of the code is never served by another. :func:`study_key` extends
:meth:`kinencode.trials.TrialSet.fingerprint` (ids, labels, samples) with every trial's metadata, since the phase and
the condition define the contrasts.
"""

from __future__ import annotations

import functools
import hashlib
import json
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from kinencode.trials import TrialSet

__all__ = ["code_fingerprint", "study_key"]


NOT_COMPUTING = ("cli", "bench")
"""Sub-packages that compute no stored result (the command line, the benchmarks): left out of the fingerprint."""


@functools.lru_cache(maxsize=1)
def code_fingerprint() -> str:
    """SHA-256 of the package's ``.py`` files outside :data:`NOT_COMPUTING` (paths and contents, sorted)."""
    root = Path(__file__).resolve().parent
    h = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        if path.relative_to(root).parts[0] in NOT_COMPUTING:
            continue
        h.update(path.relative_to(root).as_posix().encode() + b"\0")
        h.update(path.read_bytes() + b"\0")
    return h.hexdigest()


def study_key(study: TrialSet) -> str:
    """SHA-256 of the study's fingerprint and every trial's metadata."""
    h = hashlib.sha256(study.fingerprint().encode())
    for t in study:
        h.update(json.dumps(t.metadata, sort_keys=True, default=str).encode())
    return h.hexdigest()
