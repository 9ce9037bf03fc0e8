"""A toy online method for the registry tests: the paper's stream with c held at 0.5 from T0 on.

A module of its own so that a `kinencode live run` process can import it and register the entry before the CLI
reads the registry.
"""

from __future__ import annotations

import numpy as np

from kinencode.alter.online import OnlineAlterer
from kinencode.alter.registry import METHODS, Method

TOY_C = 0.5
"""The toy stream's c from T0 on."""


class HalfAlterer(OnlineAlterer):
    """The paper's stream (Sec. III-C) with c = 0.5 at every decision, whatever the w̃ table says."""

    def _decide(self, v_h: np.ndarray, v_a: np.ndarray) -> None:
        super()._decide(v_h, v_a)
        if self.t >= self.config.t0:
            self.c = TOY_C


TOY_ONLINE = Method("toy_half_stream", "online", "kinencode.alter.methods:run_online", alterer=HalfAlterer,
                    summary="the stream at c = 0.5 from T0 on")


def register() -> None:
    """Add :data:`TOY_ONLINE` to the registry (a test removes it after)."""
    METHODS[TOY_ONLINE.name] = TOY_ONLINE
