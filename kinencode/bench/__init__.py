"""`kinencode bench`: speed figures of the hot paths, measured side by side in one run, medians over repeats.

One module per group, each with the same entry point ``run(bundle, study, repeats, quick) -> list[Record]``, and one
record builder (:func:`kinencode.bench.records.record`). The machines are shared and noisy: trust ratios over
absolute figures. Benchmarks call the library and the app; nothing in the library imports them.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable

from kinencode.bench.records import Record, record
from kinencode.defaults import load_bundle, load_study
from kinencode.errors import InputError
from kinencode.model.bundle import Bundle
from kinencode.trials import TrialSet

__all__ = ["GROUPS", "ON_REQUEST", "Record", "format_records", "record", "run_benchmarks"]

GROUPS = ("table", "online", "encoder", "ik", "corrector", "stimuli", "live", "app", "load", "browser", "scale",
          "collect", "train")
"""The groups a plain ``kinencode bench`` runs, in order; group ``g`` is ``kinencode.bench.<g>.run``."""

ON_REQUEST = ("soak",)
"""Groups run only when named with ``--only``: ``soak`` runs the live chain for ``soak_minutes`` (an hour)."""


def _group(name: str) -> Callable[[Bundle, TrialSet, int, bool], list[Record]]:
    return importlib.import_module(f"kinencode.bench.{name}").run


def run_benchmarks(only: tuple[str, ...] = (), *, repeats: int = 5, progress: bool = True,
                   soak_minutes: float = 60.0, quick: bool = False) -> list[Record]:
    """Run the benchmark groups (those of :data:`GROUPS`, or those named in ``only``) on the embedded defaults.

    ``quick`` runs every group on less (fewer trials, samples, tabs, episodes, repeats): under 2 minutes, for a
    check that everything runs, not for the figures."""
    from tqdm.auto import tqdm

    unknown = [g for g in only if g not in GROUPS + ON_REQUEST]
    if unknown:
        raise InputError(f"unknown benchmark group(s) {', '.join(unknown)}; groups: {', '.join(GROUPS + ON_REQUEST)}")
    bundle, study = load_bundle(None), load_study(None)
    out: list[Record] = []
    for name in tqdm(list(only) or list(GROUPS), desc="bench", unit="group", disable=not progress):
        if name == "soak":
            from kinencode.bench.live import soak_records

            out.extend(soak_records(bundle, study, minutes=soak_minutes))
        else:
            out.extend(_group(name)(bundle, study, 1 if quick else repeats, quick))
    return out


def format_records(records: list[Record]) -> str:
    """A readable table of benchmark records."""
    lines = [f"{'name':<30}{'value':>14} {'unit':<10}{'baseline':<28}{'ratio':>9}"]
    for r in records:
        ratio = "" if r["ratio"] is None else f"{r['ratio']:.1f}×"
        lines.append(f"{r['name']:<30}{r['value']:>14.4g} {r['unit']:<10}{r['baseline'] or '':<28}{ratio:>9}")
    return "\n".join(lines)
