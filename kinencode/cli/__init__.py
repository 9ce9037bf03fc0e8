"""The ``kinencode`` command line: tyro subcommands over the library (:mod:`kinencode.cli.main`,
:mod:`kinencode.cli.live`)."""

from kinencode.cli.main import COMMANDS, entrypoint

__all__ = ["COMMANDS", "entrypoint"]
