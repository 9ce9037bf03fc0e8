"""Where a command's study and bundle come from: a path the user gave, or the embedded defaults.

The embedded defaults are the synthetic study and the bundle trained on it, installed as ``kinencode_assets``
(see assets/PROVENANCE.md). Every front end (the command line, the app, the benchmarks, the live commands) loads
through here, so that they all mean the same thing by "the default".
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

from kinencode import io

if TYPE_CHECKING:  # the bundle brings torch: a command that only reads a study starts without it
    from kinencode.model.bundle import Bundle
    from kinencode.trials import TrialSet

__all__ = ["default_bundle_path", "default_study_path", "load_bundle", "load_study"]


def default_study_path() -> Path:
    """The embedded synthetic study (tidy CSV, gzip)."""
    from kinencode_assets import DEFAULT_STUDY

    return DEFAULT_STUDY


def default_bundle_path() -> Path:
    """The embedded bundle folder, trained on the embedded study."""
    from kinencode_assets import DEFAULT_BUNDLE

    return DEFAULT_BUNDLE


def load_study(data: str | Path | None = None, *, marker: tuple[str, ...] = (), allow_truncated: bool = False,
               **mocap_options: Any) -> TrialSet:
    """The study at ``data`` in any readable format, or the embedded one; ``marker``, ``allow_truncated`` and the
    options (fields of :class:`~kinencode.io.mocap.MocapOptions`) go to mocap readers.

    Options left at None (and ``allow_truncated`` left False) are the reader's defaults, so that a command can pass
    its unset flags through; a study that is no mocap file refuses any other.
    """
    path = Path(data) if data is not None else default_study_path()
    options: dict[str, Any] = {"marker": list(marker) if len(marker) > 1 else marker[0]} if marker else {}
    options.update({k: v for k, v in mocap_options.items() if v is not None})
    if allow_truncated:
        options["allow_truncated"] = True
    return io.read(path, **options)


def load_bundle(bundle: str | Path | None = None) -> Bundle:
    """The bundle folder at ``bundle``, or the embedded one."""
    from kinencode.model.bundle import load_bundle as read_bundle

    return read_bundle(bundle if bundle is not None else default_bundle_path())
