"""Results precomputed for one study and kept in the bundle folder (:data:`kinencode.model.bundle.STORED_FILE`), so
that the app starts with its trial menu and Stimuli ranking instead of computing them.

The payload (gzip JSON) holds ``format``, ``study_fingerprint`` (:meth:`kinencode.trials.TrialSet.fingerprint`),
``study_key`` (the same with every trial's metadata, :func:`kinencode._cache.study_key`), ``kinencode_version``,
``code_fingerprint`` (:func:`kinencode._cache.code_fingerprint`: the code that computed it), ``online`` (the
:class:`~kinencode.alter.online.OnlineConfig` the rows were ranked with),
``summaries`` (per study trial, in study order: ``trials``, ``e_des``, ``eps_original``, ``best_c`` and
``final_distance`` [m] of :func:`menu_summaries`) and ``rankings`` (``{"1"|"0": {method: [row, ...]}}``, each row a
:class:`kinencode.stimuli.rank.Row` as :func:`kinencode.stimuli.rank.row_json` writes it, fields named by
``row_fields``), and optionally ``evaluation`` (``{"1"|"0": {method: {usable_rate, discriminability, n, split}}}``,
the readings of :func:`kinencode.model.evaluate.evaluate` on the bundle's test split, see :func:`evaluation_readings`).
:func:`kinencode.stimuli.rank.precompute` makes it; :func:`stored_results` reads it back for a study and trusts it
only when the study (its metadata included), the code that computed it and the row fields match; a damaged file is a
warning naming it, and the results are then computed as without it.
"""

from __future__ import annotations

import threading
import warnings
import weakref
from typing import Any

import numpy as np
from tqdm.auto import tqdm

from kinencode._cache import code_fingerprint, study_key
from kinencode.alter.online import OnlineConfig
from kinencode.alter.registry import alter
from kinencode.model.bundle import Bundle, BundleError, read_stored
from kinencode.trials import Trial, TrialSet

__all__ = ["FORMAT", "SUMMARY_METHOD", "StoredResults", "StoredResultsWarning", "evaluation_readings", "menu_summaries",
           "natural_e_des", "stored_results"]

FORMAT = 1
"""The payload's layout version."""
SUMMARY_METHOD = "offline_exact"
"""The method whose c (problem (8), no fixed c) the trial menu shows as a trial's best c."""


class StoredResultsWarning(UserWarning):
    """A bundle's precomputed results could not be used (missing, corrupt, or of another layout)."""


def evaluation_readings(report: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """Per method of an :func:`kinencode.model.evaluate.evaluate` report, the readings the app shows beside its
    verdict: ``usable_rate``, ``discriminability`` (the judge), ``n`` and ``split``."""
    split = report["dataset"]["split"]
    return {m: {"usable_rate": float(r["usable_rate"]), "discriminability": float(r["discriminability"]),
                "n": int(r["n"]), "split": str(split)} for m, r in report["methods"].items()}


def natural_e_des(trial: Trial) -> int:
    """The direction a trial is altered in by default: remove from one that encodes (label 1), else encode."""
    return 0 if trial.label == 1 else 1


def menu_summaries(bundle: Bundle, study: TrialSet, *, progress: bool = False) -> dict[str, list]:
    """Per study trial (study order): its id, natural e_des, ε̂ of the original, and :data:`SUMMARY_METHOD`'s best c
    and that alteration's final distance [m] (the payload's ``summaries``)."""
    eps = np.asarray(bundle.encoder.predict(study.velocities(bundle.horizon), study.lengths))
    out: dict[str, list] = {"trials": [], "e_des": [], "eps_original": [], "best_c": [], "final_distance": []}
    for t, e in zip(tqdm(study, desc="trial menu", unit="trial", disable=not progress), eps):
        e_des = natural_e_des(t)
        best = alter(bundle, t, SUMMARY_METHOD, e_des=e_des, online=OnlineConfig())
        for k, v in (("trials", t.id), ("e_des", e_des), ("eps_original", float(e)), ("best_c", float(best.c[0])),
                     ("final_distance", float(best.final_distance))):
            out[k].append(v)
    return out


class StoredResults:
    """A bundle's precomputed results for the study they were made from (see the module docstring)."""

    def __init__(self, payload: dict[str, Any], where: str) -> None:
        self.payload = payload
        self.where = where
        """The file they came from (for messages)."""

    @property
    def online(self) -> OnlineConfig:
        """The online settings the rows were ranked with."""
        return OnlineConfig(**self.payload["online"])

    def summaries(self) -> dict[str, tuple[int, float, float, float]]:
        """trial id → (e_des, ε̂ of the original, best c, final distance [m])."""
        s = self.payload["summaries"]
        return {t: (int(e), float(p), float(c), float(d)) for t, e, p, c, d in
                zip(s["trials"], s["e_des"], s["eps_original"], s["best_c"], s["final_distance"])}

    def row_dicts(self, method: str, e_des: int, online: OnlineConfig) -> list[dict[str, Any]] | None:
        """The stored rows of one method and e_des (as written), or None when they are not stored for ``online``."""
        if online != self.online:
            return None
        return self.payload["rankings"].get(str(int(e_des)), {}).get(method)

    def evaluation(self, method: str, e_des: int) -> dict[str, Any] | None:
        """The evaluation's readings of one method and e_des (``usable_rate``, ``discriminability``, ``n`` and
        ``split``, from :func:`kinencode.model.evaluate.evaluate`), or None when the payload holds none."""
        found = self.payload.get("evaluation", {}).get(str(int(e_des)), {}).get(method)
        return None if found is None else dict(found)


_CACHE: dict[int, tuple[weakref.ref, dict[str, StoredResults | None]]] = {}
_LOCK = threading.Lock()


def stored_results(bundle: Bundle, study: TrialSet, *, row_fields: tuple[str, ...] | None = None,
                   fingerprint: str | None = None) -> StoredResults | None:
    """The bundle's precomputed results when they were made from this study (its metadata included) by this very code
    (and, if given, with
    these row fields), else None; read once per bundle. A file the manifest records but that is missing, corrupt
    or of another layout is a :class:`StoredResultsWarning` naming it (then None: the caller computes)."""
    if "stored" not in bundle.manifest and bundle.stored is None:
        return None
    fp = study.fingerprint() if fingerprint is None else fingerprint
    with _LOCK:
        ref, per_bundle = _CACHE.get(id(bundle), (None, None))
        if ref is None or ref() is not bundle:
            per_bundle = {}
            bundle_key = id(bundle)
            _CACHE[bundle_key] = (weakref.ref(bundle, lambda _, k=bundle_key: _CACHE.pop(k, None)), per_bundle)
        if "" not in per_bundle:
            per_bundle[""] = _load(bundle)
        found = per_bundle[""]
    if found is None or found.payload.get("study_fingerprint") != fp:
        return None
    if (found.payload.get("study_key") != study_key(study)
            or found.payload.get("code_fingerprint") != code_fingerprint()):
        return None
    if row_fields is not None and tuple(found.payload.get("row_fields", ())) != tuple(row_fields):
        _warn(f"{found.where}: its rows have other fields than this kinencode's; ranking instead (refresh it with "
              f"`kinencode rank --bundle {bundle.path}`)")
        return None
    return found


def _load(bundle: Bundle) -> StoredResults | None:
    where = str(bundle.path / bundle.manifest.get("stored", {}).get("file", "stored.json.gz")) if bundle.path else \
        "the bundle's precomputed results"
    try:
        payload = read_stored(bundle)
    except BundleError as e:
        _warn(f"{e}; computing the trial menu and the ranking instead")
        return None
    if payload is None:
        return None
    try:
        if payload.get("format") != FORMAT:
            raise ValueError(f"layout {payload.get('format')!r}, this kinencode reads {FORMAT}")
        s = payload["summaries"]
        n = len(s["trials"])
        if any(len(s[k]) != n for k in ("e_des", "eps_original", "best_c", "final_distance")):
            raise ValueError("summaries of unequal lengths")
        if not isinstance(payload["rankings"], dict):
            raise ValueError("rankings is not an object")
        results = StoredResults(payload, where)
        results.online  # noqa: B018  (a bad online record fails here, not later)
    except (KeyError, TypeError, ValueError) as e:
        _warn(f"{where}: corrupt precomputed results ({type(e).__name__}: {e}); computing them instead")
        return None
    return results


def _warn(message: str) -> None:
    warnings.warn(message, StoredResultsWarning, stacklevel=3)
