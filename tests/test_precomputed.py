"""The trial menu and ranking a bundle carries for its study (kinencode.stimuli.precomputed): `kinencode rank` adds
them, rank_trials and the app read them instead of computing, the rows are the very ones rank_trials computes, and
another study, a damaged file or a missing one falls back to computing (a damaged one with a warning naming it)."""

from __future__ import annotations

import json
import math
import re

import pytest

from kinencode import io
from kinencode.cli.main import entrypoint
from kinencode.model.bundle import STORED_FILE, load_bundle, save_bundle
from kinencode.stimuli import rank as rank_module
from kinencode.stimuli.precomputed import StoredResultsWarning, stored_results
from kinencode.stimuli.rank import default_methods, rank_trials


def _canon(rows):
    """Every field of every row, NaN as None, the checks field by field (independent of the stored format)."""
    def f(v):
        return None if isinstance(v, float) and math.isnan(v) else v
    return [(r.as_dict(), [tuple(f(getattr(c, k)) for k in ("name", "passed", "value", "low", "high", "unit"))
                           for c in r.checks]) for r in rows]


def _same(got, expected, where="rows") -> None:
    """Field by field: equal, floats to 1e-9 relative (BLAS's thread count moves the last bits of a distance; a stale
    ranking moves them by far more)."""
    if isinstance(expected, float) and isinstance(got, float):
        assert math.isclose(got, expected, rel_tol=1e-9, abs_tol=1e-12), f"{where}: {got!r} != {expected!r}"
    elif isinstance(expected, dict):
        assert isinstance(got, dict) and list(got) == list(expected), f"{where}: keys {list(got)} != {list(expected)}"
        for k in expected:
            _same(got[k], expected[k], f"{where}.{k}")
    elif isinstance(expected, (list, tuple)):
        assert type(got) is type(expected) and len(got) == len(expected), f"{where}: {got!r} != {expected!r}"
        for i, (g, e) in enumerate(zip(got, expected)):
            _same(g, e, f"{where}[{i}]")
    else:
        assert got == expected, f"{where}: {got!r} != {expected!r}"


@pytest.fixture(scope="module")
def ranked(toy_bundle, toy_study, tmp_path_factory):
    """A copy of the toy bundle with the ranking added by `kinencode rank`, and the study as the command read it."""
    root = tmp_path_factory.mktemp("precomputed")
    folder = save_bundle(toy_bundle, root / "bundle")
    data = root / "study.csv"
    io.write(toy_study, data)
    before = load_bundle(folder).fingerprint
    entrypoint(["rank", "--bundle", str(folder), "--data", str(data)])
    return folder, io.read(data), before


def _no_computing(monkeypatch):
    def refuse(*a, **k):
        raise AssertionError("computed although the bundle carries the result")
    monkeypatch.setattr(rank_module, "ranking", refuse)
    monkeypatch.setattr(rank_module, "alter", refuse)


def test_the_stored_rows_are_the_ones_rank_trials_computes(ranked, monkeypatch):
    folder, study, before = ranked
    computed_bundle = load_bundle(folder)
    stored_bundle = load_bundle(folder)
    assert stored_bundle.fingerprint == before  # the models are untouched
    assert stored_bundle.manifest["stored"]["study_fingerprint"] == study.fingerprint()
    expected = {(e, s): rank_trials(computed_bundle, study, e_des=e, sort_by=s, stored=False)
                for e in (1, 0) for s in ("closeness", "c")}
    _no_computing(monkeypatch)
    for (e_des, sort_by), rows in expected.items():
        got = rank_trials(stored_bundle, study, e_des=e_des, sort_by=sort_by)
        assert {r.method for r in got} == set(default_methods(stored_bundle, e_des))
        _same(_canon(got), _canon(rows))
        one = default_methods(stored_bundle, e_des)[:1]
        _same(_canon(rank_trials(stored_bundle, study, e_des=e_des, methods=one, sort_by=sort_by)),
              _canon([r for r in rows if r.method in one]))


def test_the_app_menu_reads_the_stored_summaries(ranked, monkeypatch):
    from kinencode_app.session import Computations

    folder, study, _ = ranked
    computed = Computations(load_bundle(folder), study, stored=False).summaries()
    comp = Computations(load_bundle(folder), study)
    monkeypatch.setattr(Computations, "best", lambda *a, **k: pytest.fail("computed a best c the bundle stores"))
    assert comp.summaries() == computed
    assert all(comp.best_c(s.trial_id, s.e_des) == s.best_c for s in computed)


def test_another_study_is_ranked_as_without_them(ranked):
    folder, study, _ = ranked
    other = study.subset(list(range(40)))
    bundle = load_bundle(folder)
    assert stored_results(bundle, other) is None
    assert stored_results(bundle, study) is not None
    rows = rank_trials(bundle, other, e_des=1, methods=default_methods(bundle, 1)[:1])
    assert {r.trial for r in rows} <= set(other.ids)


@pytest.mark.parametrize("damage", ["edit", "truncate", "delete"])
def test_a_damaged_file_is_a_warning_naming_it_and_the_ranking_is_computed(ranked, tmp_path, damage):
    folder, study, _ = ranked
    copy = save_bundle(load_bundle(folder), tmp_path / "copy")  # a loaded bundle saved elsewhere keeps them
    assert stored_results(load_bundle(copy), study) is not None
    f = copy / STORED_FILE
    if damage == "edit":
        data = bytearray(f.read_bytes())
        data[len(data) // 2] ^= 0xFF
        f.write_bytes(bytes(data))
    elif damage == "truncate":
        f.write_bytes(f.read_bytes()[:100])
    else:
        f.unlink()
    bundle = load_bundle(copy)  # the models still load
    one = default_methods(bundle, 1)[:1]
    with pytest.warns(StoredResultsWarning, match=re.escape(str(f))):
        rows = rank_trials(bundle, study, e_des=1, methods=one)
    assert _canon(rows) == _canon(rank_trials(load_bundle(folder), study, e_des=1, methods=one, stored=False))


def test_a_stored_payload_that_is_valid_json_but_wrong_is_refused(ranked, tmp_path):
    import gzip
    import hashlib

    folder, study, _ = ranked
    copy = save_bundle(load_bundle(folder), tmp_path / "copy")
    f = copy / STORED_FILE
    payload = json.loads(gzip.decompress(f.read_bytes()))
    del payload["summaries"]["best_c"]
    data = gzip.compress(json.dumps(payload).encode())
    f.write_bytes(data)
    manifest = json.loads((copy / "manifest.json").read_text())
    manifest["stored"]["sha256"] = hashlib.sha256(data).hexdigest()
    (copy / "manifest.json").write_text(json.dumps(manifest))
    with pytest.warns(StoredResultsWarning, match="corrupt"):
        assert stored_results(load_bundle(copy), study) is None


def test_the_embedded_bundles_stored_results_are_what_this_code_computes(monkeypatch):
    """The shipped ranking is not stale: the embedded bundle's stored trial menu, and its stored rows of
    `offline_retimed` (the README's and export's method), are what this kinencode computes now. When this fails,
    refresh them: `kinencode rank --bundle assets/bundle`."""
    import numpy as np

    from kinencode.defaults import load_bundle as load_embedded
    from kinencode.defaults import load_study
    from kinencode.stimuli.precomputed import menu_summaries

    bundle, study = load_embedded(), load_study()
    stored = stored_results(bundle, study)
    assert stored is not None, "the embedded bundle carries no stored results for the embedded study"
    menu = menu_summaries(bundle, study)
    got = stored.summaries()
    assert list(got) == menu["trials"]
    np.testing.assert_allclose([got[t][1:] for t in menu["trials"]],
                               np.c_[menu["eps_original"], menu["best_c"], menu["final_distance"]], rtol=0, atol=1e-9)
    assert [got[t][0] for t in menu["trials"]] == menu["e_des"]
    computed = rank_trials(bundle, study, methods=["offline_retimed"], e_des=1, sort_by="closeness", stored=False)
    _no_computing(monkeypatch)
    _same(_canon(rank_trials(bundle, study, methods=["offline_retimed"], e_des=1, sort_by="closeness")),
          _canon(computed))


def test_an_export_chooses_from_the_stored_rows_and_alters_only_the_trials_it_writes(ranked, toy_bundle, tmp_path,
                                                                                      monkeypatch):
    """`kinencode export` without named methods or trials on a bundle that stores its study's ranking: the method and
    the trials come from the stored rows, and only the written trials are altered; the set is the one computing
    everything gives."""
    from kinencode.stimuli import export_stimuli
    from kinencode.stimuli import select as select_module

    folder, study, _ = ranked
    options = dict(n=3, video="none", experiment=None, progress=False)
    expected = json.loads((export_stimuli(toy_bundle, study, tmp_path / "computed", **options)
                           / "manifest.json").read_text())
    altered, alter = [], select_module.alter

    def counted(bundle, trial, method, **kw):
        altered.append((trial.id, method))
        return alter(bundle, trial, method, **kw)

    monkeypatch.setattr(rank_module, "ranking", lambda *a, **k: pytest.fail("ranked although the bundle stores it"))
    monkeypatch.setattr(select_module, "alter", counted)
    got = json.loads((export_stimuli(load_bundle(folder), study, tmp_path / "stored", **options)
                      / "manifest.json").read_text())
    written = {(s["trial"], s["method"]) for s in got["stimuli"] if s["method"] != "original"}
    assert len(written) >= options["n"]
    assert set(altered) == written and len(altered) == len(written), "altered only what the set holds, once each"
    assert got["selection"] == expected["selection"]
    _same(got["stimuli"], expected["stimuli"])
