"""The one error class for bad input, so that a user's mistake and a bug in kinencode never look the same; and the
warning for input read with a loss the user asked to accept."""

from __future__ import annotations

__all__ = ["InputError", "InputWarning"]


class InputError(ValueError):
    """Input kinencode cannot take: a file, trial, flag, setting or stream packet; the message names it.

    The command line prints the message on one line and exits with status 2; any other exception is a bug
    (status 1, "internal error" and the traceback). It subclasses ValueError so that callers who caught the
    ValueError of earlier versions still do.
    """


class InputWarning(UserWarning):
    """Input read with a loss the user asked to accept (e.g. the frames a truncated recording lacks); the message
    names the file and what was lost. The command line prints it on one line."""
