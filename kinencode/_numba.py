"""``compiled``: numba's ``njit`` as kinencode's kernels use it (:mod:`kinencode.model.table_kernel`,
:mod:`kinencode.alter.smooth_step`).

Compiled on first use and cached on disk (``cache=True``); where no cache directory is writable (a read-only
install and home), numba refuses to cache at decoration time, and the function is compiled in memory once per
process instead. Kernels release the GIL and follow numpy's error model (x / 0 gives inf, with no exception check
in the loop).
"""

from __future__ import annotations

from numba import njit

__all__ = ["compiled"]


def compiled(fn=None, *, inline: bool = False):
    """``njit`` with an on-disk cache where one can be written, else in memory. ``inline``: a small helper, inlined
    by numba itself into its callers."""
    if fn is None:
        return lambda f: compiled(f, inline=inline)
    options = {"nogil": True, "error_model": "numpy", "inline": "always" if inline else "never"}
    try:
        return njit(cache=True, **options)(fn)
    except RuntimeError:
        return njit(cache=False, **options)(fn)
