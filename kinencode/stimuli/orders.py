"""Each observer's own presentation order, derived from the observer id and the set's seed (so it reproduces).

The set's test stimuli are the n trials in k versions (the original, then each method; for a continuum, each level
of each method), in each display (normal, then each display control). For one observer:

- the Latin-square row is r = :func:`observer_index` mod k (the number of at most 9 digits ending the id, ``S07`` →
  7, else a hash of the id), so observers numbered in turn rotate through the rows;
- display d (normal first) holds k blocks; in its block b, the i-th trial is shown in version (i + b + r) mod k. So
  every block holds each trial once, every trial is shown in every version once per display, and over k observers
  numbered in turn each trial's first showing is in each version once;
- within each block the order is a Fisher–Yates shuffle driven by :func:`order_seed` (FNV-1a of
  ``"<set seed>:<observer>"``), one integer stream (lowbias32 of the seed plus a counter) across the blocks.

The set's browser experiment computes the same order in JavaScript (``experiment/index.html``; the tests check that
the two agree) and records ``order_index`` (1 …) and ``order_seed`` in every answer.
"""

from __future__ import annotations

import dataclasses
import re

__all__ = ["ORDER_RULE", "OBSERVER_ID", "OrderDesign", "Presented", "observer_index", "observer_order",
           "order_seed"]

OBSERVER_ID = re.compile(r"[A-Za-z0-9_-]{1,64}")
"""A valid observer id (the experiment and ``kinencode collect`` refuse others)."""

ORDER_RULE = ("per observer: Latin-square row r = observer_index mod k (observer_index: the number (at most 9 "
              "digits) ending the id, else FNV-1a of the id); in block b of a display, the trial with trial_index i "
              "is shown in version (i + b + r) mod k (version_index); displays in display_index order, k blocks each; "
              "within a block a "
              "Fisher-Yates shuffle seeded by order_seed = FNV-1a('<set seed>:<observer>') "
              "(kinencode.stimuli.orders.observer_order)")
"""How orders are formed, as ``conditions.csv`` and the manifest state it."""

_MASK = 0xFFFFFFFF


def _fnv1a(text: str) -> int:
    h = 0x811C9DC5
    for byte in text.encode("utf-8"):
        h = ((h ^ byte) * 0x01000193) & _MASK
    return h


def _lowbias32(x: int) -> int:
    x &= _MASK
    x ^= x >> 16
    x = (x * 0x7FEB352D) & _MASK
    x ^= x >> 15
    x = (x * 0x846CA68B) & _MASK
    x ^= x >> 16
    return x


def observer_index(observer: str) -> int:
    """The observer's number: the (at most 9) digits ending the id (``S07`` → 7), else FNV-1a of the id (32-bit)."""
    m = re.search(r"(\d{1,9})$", observer)
    return int(m.group(1)) if m else _fnv1a(observer)


def order_seed(seed: int, observer: str) -> int:
    """The seed of the observer's within-block shuffles: FNV-1a (32-bit) of ``"<seed>:<observer>"``."""
    return _fnv1a(f"{int(seed)}:{observer}")


@dataclasses.dataclass(frozen=True)
class OrderDesign:
    """What an order is built from: n trials, k versions, the number of displays (1 + display controls), the seed."""

    n_trials: int
    n_versions: int
    n_displays: int = 1
    seed: int = 0


@dataclasses.dataclass(frozen=True)
class Presented:
    """One place of an observer's order: position (1 …), block (1 …), and the stimulus's indices in the design."""

    order_index: int
    block: int
    trial_index: int
    version_index: int
    display_index: int


def observer_order(design: OrderDesign, observer: str) -> list[Presented]:
    """The observer's test order (the rule of the module docstring)."""
    k, n = design.n_versions, design.n_trials
    row = observer_index(observer) % k
    state = order_seed(design.seed, observer)
    counter = 0
    out: list[Presented] = []
    for d in range(design.n_displays):
        for b in range(k):
            block = [(i, (i + b + row) % k) for i in range(n)]
            for j in range(n - 1, 0, -1):
                counter += 1
                r = _lowbias32(state + counter * 0x9E3779B9) % (j + 1)
                block[j], block[r] = block[r], block[j]
            out.extend(Presented(len(out) + 1, d * k + b + 1, i, v, d) for i, v in block)
    return out
