"""`python -m kinencode …` is `kinencode …`."""

from kinencode.cli.main import entrypoint

entrypoint()
