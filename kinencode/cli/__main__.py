"""`python -m kinencode.cli …` is `kinencode …`."""

from kinencode.cli.main import entrypoint

entrypoint()
