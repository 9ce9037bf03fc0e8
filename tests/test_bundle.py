"""The bundle: a versioned folder that round-trips, and fails loudly when it cannot be trusted."""

import json

import numpy as np
import pytest

from kinencode import Trial, TrialSet
from kinencode.model.bundle import BundleError, load_bundle, save_bundle, train_bundle


def test_round_trip_predicts_and_alters_the_same(toy_bundle, toy_study, tmp_path):
    path = save_bundle(toy_bundle, tmp_path / "b")
    back = load_bundle(path)
    v = toy_study.velocities()
    np.testing.assert_array_equal(back.encoder.predict(v), toy_bundle.encoder.predict(v))
    for e in (1, 0):
        np.testing.assert_array_equal(back.tables[e].index, toy_bundle.tables[e].index)
    manifest = json.loads((path / "manifest.json").read_text())
    for key in ("format_version", "kinencode_version", "config", "dataset", "metrics", "created_at", "files"):
        assert key in manifest
    assert manifest["dataset"]["fingerprint"] == toy_study.fingerprint()
    assert back.fingerprint == toy_bundle.fingerprint


def test_a_bundle_from_another_version_is_refused(toy_bundle, tmp_path):
    path = save_bundle(toy_bundle, tmp_path / "b")
    m = json.loads((path / "manifest.json").read_text())
    m["format_version"] = 99
    (path / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(BundleError, match="format version 99"):
        load_bundle(path)


@pytest.mark.parametrize("victim", ["encoder.npz", "tables.npz", "train.npz"])
def test_a_corrupt_file_is_named(toy_bundle, tmp_path, victim):
    path = save_bundle(toy_bundle, tmp_path / "b")
    data = (path / victim).read_bytes()
    (path / victim).write_bytes(data[: len(data) // 2])
    with pytest.raises(BundleError, match=victim):
        load_bundle(path)


def test_not_a_bundle(tmp_path):
    with pytest.raises(BundleError, match="no manifest.json"):
        load_bundle(tmp_path)


def test_saving_over_a_bundle_replaces_it_whole_or_not_at_all(toy_bundle, tmp_path, monkeypatch):
    path = save_bundle(toy_bundle, tmp_path / "b")
    before = {p.name: p.read_bytes() for p in path.iterdir()}

    def crash(*a, **k):
        raise RuntimeError("power cut")

    monkeypatch.setattr(np, "savez_compressed", crash)
    with pytest.raises(RuntimeError):
        save_bundle(toy_bundle, path)
    assert {p.name: p.read_bytes() for p in path.iterdir()} == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b"]


def test_a_study_with_one_class_only_is_a_clear_error():
    rng = np.random.default_rng(0)
    one = TrialSet([Trial.from_velocity(f"t{i}", "P", 1, 0.01, rng.normal(size=(30, 3))) for i in range(10)], name="onlyfear")
    with pytest.raises(ValueError, match="onlyfear: the set has only class 1"):
        train_bundle(one, progress=False)


def test_saving_never_deletes_a_folder_that_is_not_a_bundle(toy_bundle, tmp_path, monkeypatch):
    other = tmp_path / "notes"
    other.mkdir()
    (other / "precious.txt").write_text("keep me")
    with pytest.raises(BundleError, match="not a kinencode bundle"):
        save_bundle(toy_bundle, other)
    assert (other / "precious.txt").read_text() == "keep me"
    monkeypatch.chdir(tmp_path / "notes")
    (tmp_path / "notes" / "precious.txt").unlink()
    with pytest.raises(ValueError, match="current folder"):
        save_bundle(toy_bundle, ".")
