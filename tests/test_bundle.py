"""The bundle: a versioned folder that round-trips, and fails loudly when it cannot be trusted."""

import json

import numpy as np
import pytest

from kinencode import Trial, TrialSet
from kinencode.model.bundle import BundleError, load_bundle, save_bundle
from kinencode.model.train import train_bundle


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
    one = TrialSet([Trial.from_velocity(f"t{i}", "P", 1, 0.01, rng.normal(size=(30, 3))) for i in range(10)],
                   name="onlyfear")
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


def _six_people(study: TrialSet) -> TrialSet:
    """The toy study's trials spread over 6 participants (both classes each): three splits by participant."""
    return TrialSet([Trial.from_velocity(t.id, f"P{(k // 2) % 6}", t.label, t.dt, t.velocity, tuple(t.position[0]),
                                         **t.metadata) for k, t in enumerate(study)], name="six")


def _replaced(study: TrialSet, ids: set[str], seed: int) -> TrialSet:
    """The same study with the trials ``ids`` replaced by other movements (same id, participant and label)."""
    rng = np.random.default_rng(seed)
    out = []
    for t in study:
        v = (t.velocity * rng.uniform(0.6, 1.5) + rng.normal(scale=0.02, size=t.velocity.shape) if t.id in ids
             else t.velocity)
        out.append(Trial.from_velocity(t.id, t.participant, t.label, t.dt, v, tuple(t.position[0]), **t.metadata))
    return TrialSet(out, name=study.name)


def test_what_the_select_split_chooses_never_sees_a_test_trial(toy_study):
    """Issue 21: three splits by participant; replacing every test trial changes nothing that was chosen (the
    encoder's stopping and kept run, offline_retimed's candidate count, the ranges its candidates are held to),
    while replacing the select trials moves the figures the choices are made from."""
    from kinencode.alter.retime import SELECTION_PERCENTILES
    from kinencode.model.encoder import EncoderConfig

    study = _six_people(toy_study)
    cfg = EncoderConfig(repetitions=2, max_epochs=80, patience=10, seed=1)

    def fit(s):
        return train_bundle(s, encoder_config=cfg, progress=False, control=False, reference_threshold=0.0,
                            rank=False)[0]

    base = fit(study)
    sp = base.split
    assert sp["protocol"] == "participant" and sp["n_test"] > 0 and sp["n_select"] > 0
    people = {k: set(sp[f"{k}_participants"]) for k in ("train", "select", "test")}
    assert not (people["train"] & people["select"]) and not (people["train"] | people["select"]) & people["test"]
    test, select = set(base.validation_ids), set(base.select_ids)
    assert not (test & select) and not (test | select) & set(base.train_ids)

    same = fit(_replaced(study, test, 1))
    for k, v in base.encoder.state_dict().items():
        np.testing.assert_array_equal(same.encoder.state_dict()[k], v, err_msg=k)
    assert same.manifest["metrics"]["classifier_select"] == base.manifest["metrics"]["classifier_select"]
    assert same.manifest["config"]["retimed_candidates"] == base.manifest["config"]["retimed_candidates"]
    assert same.manifest["metrics"]["selection"] == base.manifest["metrics"]["selection"]
    assert same.training_ranges(SELECTION_PERCENTILES) == base.training_ranges(SELECTION_PERCENTILES)

    # The choices are made on the select split: replacing its trials moves the figures they are made from.
    moved = fit(_replaced(study, select, 2))
    assert moved.manifest["metrics"]["classifier_select"] != base.manifest["metrics"]["classifier_select"]


def test_the_paper_split_is_kept_reproducible(toy_study):
    from kinencode.model.encoder import EncoderConfig

    b, _ = train_bundle(toy_study, encoder_config=EncoderConfig(repetitions=1, max_epochs=20, patience=5, seed=1),
                        progress=False, control=False, split="paper", rank=False)
    assert b.split["protocol"] == "paper" and b.select_ids == b.validation_ids
    assert b.manifest["config"]["retimed_candidates"] == 40


def test_the_correctors_snapshots_are_chosen_on_the_select_split_and_never_see_a_test_trial(toy_study):
    """Issue 21: every corrector (the paper's and both smooth ones) is trained on the training trials and its snapshot
    chosen on the select split's trials; replacing every test trial leaves their weights as they were, and the
    manifest says where each snapshot was chosen."""
    from kinencode.corrector import CorrectorConfig
    from kinencode.model.encoder import EncoderConfig

    study = _six_people(toy_study)
    short = CorrectorConfig(seed=1, episodes=48, select_every=16, learning_starts=256, batch_size=256)

    def fit(s):
        return train_bundle(s, encoder_config=EncoderConfig(repetitions=1, max_epochs=60, patience=10, seed=1),
                            progress=False, control=False, reference_threshold=0.0, rank=False, corrector=short,
                            smooth_corrector=short)[0]

    base = fit(study)
    metrics = base.manifest["metrics"]
    assert metrics["corrector"]["selected_on"] == "select"
    assert {metrics["smooth_corrector"][e]["selected_on"] for e in ("0", "1")} == {"select"}
    same = fit(_replaced(study, set(base.validation_ids), 1))
    for scheme, by_e in base.correctors.items():
        for e, policy in by_e.items():
            got = same.correctors[scheme][e]
            for name, value in vars(policy).items():
                if isinstance(value, np.ndarray):
                    np.testing.assert_array_equal(getattr(got, name), value, err_msg=f"{scheme} {e} {name}")
    assert same.manifest["metrics"]["corrector"] == {**metrics["corrector"], "seconds": same.manifest["metrics"]
                                                     ["corrector"]["seconds"], "seconds_to_sigma": same.manifest[
                                                     "metrics"]["corrector"]["seconds_to_sigma"]}


def test_the_snapshot_is_chosen_on_the_trials_given_to_choose_not_on_the_training_ones(toy_bundle):
    """The same training (same seed, same training trials) chosen on two different sets of trials: the training runs
    alike, the figures the choice is made from differ, and they are the given trials' (one figure per trial)."""
    from kinencode.corrector import CorrectorConfig, train_corrector

    not_encoding, encoding = toy_bundle.sets(1)
    cfg = CorrectorConfig(seed=2, episodes=48, select_every=16, learning_starts=256, batch_size=256)
    rng = np.random.default_rng(3)
    other = not_encoding[:5] * rng.uniform(0.6, 1.4, size=(5, 1, 1))
    runs = [train_corrector(toy_bundle.tables[1], not_encoding, encoding, dt=toy_bundle.dt, encoder=toy_bundle.encoder,
                            config=cfg, progress=False, select_trials=s)[1] for s in (None, other)]
    assert runs[0].returns == runs[1].returns
    assert [runs[0].summary()["selected_on"], runs[1].summary()["selected_on"]] == ["training", "select"]
    assert [e["constraint_rate"] for e in runs[0].evaluations] != [e["constraint_rate"] for e in runs[1].evaluations]
    assert all(abs(e["constraint_rate"] * 5 - round(e["constraint_rate"] * 5)) < 1e-9 for e in runs[1].evaluations)
