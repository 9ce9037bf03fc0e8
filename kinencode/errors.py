"""The one error class for bad input, so that a user's mistake and a bug in kinencode never look the same."""

from __future__ import annotations

__all__ = ["InputError"]


class InputError(ValueError):
    """Input kinencode cannot take: a file, trial, flag, setting or stream packet; the message names it.

    The command line prints the message on one line and exits with status 2; any other exception is a bug
    (status 1, "internal error" and the traceback). It subclasses ValueError so that callers who caught the
    ValueError of earlier versions still do.
    """
