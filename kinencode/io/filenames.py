"""File names from identifiers that come from data (trial ids, participants, methods): never a path, never a clash.

Every writer that builds a file name from data goes through :func:`safe_name`, and joins it to its folder with
:func:`inside`, so that an id such as ``../../../pwn`` can never write outside the output folder. A name that had
to change gets a short hash of the original id, so that two ids that clean up to the same text (``a/b`` and
``a_b``) still get different files; manifests record the original id beside the name.
"""

from __future__ import annotations

import hashlib
import re
import unicodedata
from collections.abc import Iterable
from pathlib import Path

from kinencode.errors import InputError

__all__ = ["inside", "safe_name", "safe_names"]

_ALLOWED = re.compile(r"[^A-Za-z0-9_-]+")
_RESERVED = {"CON", "PRN", "AUX", "NUL", *(f"COM{i}" for i in range(10)), *(f"LPT{i}" for i in range(10))}
"""Names Windows refuses whatever the extension."""


def safe_name(identifier: object, *, limit: int = 80) -> str:
    """A file-name stem from any identifier: ASCII letters, digits, ``-`` and ``_`` only, never empty, at most
    ``limit`` characters; the identifier itself when it already is one, else the cleaned text plus ``-<8 hex>``
    of the original."""
    text = str(identifier)
    ascii_text = unicodedata.normalize("NFKD", text).encode("ascii", "ignore").decode()
    stem = _ALLOWED.sub("_", ascii_text).strip("_-")
    if stem == text and stem and len(stem) <= limit and stem.upper() not in _RESERVED:
        return stem
    digest = hashlib.sha256(text.encode("utf-8", "surrogatepass")).hexdigest()[:8]
    return f"{(stem or 'id')[: max(limit - 9, 1)]}-{digest}"


def safe_names(identifiers: Iterable[object], *, limit: int = 80) -> dict[str, str]:
    """:func:`safe_name` of each distinct identifier; an InputError if two of them would still share a file
    (for example on a case-insensitive file system)."""
    out: dict[str, str] = {}
    seen: dict[str, str] = {}
    for identifier in identifiers:
        key = str(identifier)
        if key in out:
            continue
        name = safe_name(key, limit=limit)
        clash = seen.get(name.lower())
        if clash is not None:
            raise InputError(f"ids {clash!r} and {key!r} would be written to the same file {name!r}; rename one")
        seen[name.lower()] = key
        out[key] = name
    return out


def inside(folder: str | Path, name: str) -> Path:
    """``folder / name``, refused unless it stays directly inside ``folder`` (after resolving links and ``..``)."""
    root = Path(folder).resolve()
    path = (root / name).resolve()
    if path.parent != root:
        raise InputError(f"file name {name!r} would leave the output folder {root}")
    return path
