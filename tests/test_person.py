"""The person encoder and person_shift (issue 34): ε̂ reading a movement against the person's own neutral reaches,
for a person it never saw given a few of them; an alteration that keeps the person's movement and its endpoint."""

from __future__ import annotations

import json

import numpy as np
import pytest

from kinencode.alter import shift
from kinencode.alter.registry import METHODS, alter, available_methods
from kinencode.model.crossval import CVConfig, cross_validate


@pytest.fixture(scope="module")
def small_study():
    """Six of the embedded study's participants, 15 labelled reaches of each class each."""
    from kinencode.defaults import load_study
    from kinencode.trials import TrialSet

    study = load_study().labelled()
    people = sorted(set(study.participants.tolist()))[:6]
    kept = []
    for p in people:
        for label in (0, 1):
            kept += [t for t in study if t.participant == p and t.label == label][:15]
    return TrialSet(kept, name="small")


@pytest.fixture(scope="module")
def cv_person(small_study, tmp_path_factory):
    from kinencode.model.encoder import EncoderConfig

    config = CVConfig(k=3, corrector=False, permutations=5, encoder_kind="person",
                      encoder=EncoderConfig(repetitions=1, max_epochs=200, patience=30, seed=0))
    folder = tmp_path_factory.mktemp("cv_person")
    return cross_validate(small_study, config, e_des=1, folder=folder, progress=False)


def test_the_shift_keeps_the_endpoint_exactly():
    from kinencode.defaults import load_bundle, load_study

    bundle, study = load_bundle(), load_study()
    for e_des in (1, 0):
        for t in [t for t in study if t.label == 1 - e_des][:5]:
            a = alter(bundle, t, "person_shift", e_des=e_des)
            assert a.final_distance < 1e-9, (t.id, a.final_distance)
            for g in (0.5, 2.0):
                v = shift.shift_velocity(t.velocity, shift.population_shift(bundle, e_des), g)
                np.testing.assert_allclose(v.sum(axis=0), t.velocity.sum(axis=0), atol=1e-12)


def test_every_knob_keeps_the_endpoint_and_the_warp_moves_the_peak_and_keeps_both_ends():
    from kinencode.defaults import load_bundle, load_study

    bundle, study = load_bundle(), load_study()
    t = next(t for t in study if t.label == 0)
    v = t.velocity[: t.n_samples]
    difference = shift.population_shift(bundle, 1)
    for g, h, a in [(0.0, -1.0, 0.4), (2.5, 0.0, -0.4), (5.0, 3.0, 0.2), (1.0, -0.5, 0.0)]:
        out = shift.shift_velocity(v, difference, g, duration_gain=h, warp=a)
        np.testing.assert_allclose(out.sum(axis=0), v.sum(axis=0), atol=1e-12)
    # h moves the duration the population's way (λ's sign) for h > 0 and against it for h < 0; 0 keeps it
    lam = difference.log_duration
    assert abs(lam) * len(v) > 1  # one unit of h moves it by more than a sample
    longer = {h: len(shift.shift_velocity(v, difference, 0.0, duration_gain=h)) - len(v) for h in (-1.0, 0.0, 3.0)}
    assert longer[0.0] == 0 and np.sign(longer[3.0]) == np.sign(lam) == -np.sign(longer[-1.0]), (lam, longer)
    speed = {a: np.linalg.norm(shift.shift_velocity(v, difference, 0.0, duration_gain=0.0, warp=a), axis=1)
             for a in (-0.4, 0.0, 0.4)}
    peaks = {a: int(np.argmax(s)) for a, s in speed.items()}
    assert peaks[0.4] < peaks[0.0] < peaks[-0.4], peaks  # a > 0 reads the person's time ahead: an earlier peak
    # at the ends the warped time runs at 1 ± a, so the movement starts and ends at rest as the person's does
    for a, s in speed.items():
        assert s[0] <= 1.5 * speed[0.0][0] + 1e-3 and s[-1] <= 1.5 * speed[0.0][-1] + 1e-3, a


def test_the_knobs_are_taken_smallest_change_first_within_human_ranges():
    from kinencode.defaults import load_study
    from kinencode.model.plausibility import HumanRanges, check

    study = load_study()
    ranges = HumanRanges.from_trials(study)
    t = next(t for t in study if all(c.passed for c in check(t, ranges)))
    plausible = t.velocity[: t.n_samples]
    implausible = shift.retime_exact(plausible, len(plausible) // 3)  # three times as fast: out of every range
    assert not all(c.passed for c in check(implausible, ranges, dt=t.dt))
    cands = [implausible, plausible]
    choose = shift._choose
    assert choose(cands, np.array([0.95, 0.95]), 0.9, ranges, t.dt) == 1  # at the threshold and within the ranges
    assert choose(cands, np.array([0.95, 0.7]), 0.9, ranges, t.dt) == 1  # within the ranges beats the threshold
    assert choose(cands, np.array([0.95, 0.5]), 0.9, ranges, t.dt) == 0  # below the floor: the threshold's
    assert choose(cands, np.array([0.5, 0.3]), 0.9, ranges, t.dt) == 0  # nothing scores: the best scoring
    assert choose([plausible, plausible], np.array([0.95, 0.95]), 0.9, ranges, t.dt) == 0  # the smaller change
    # at the threshold but outside the ranges, both: the one failing fewer checks, though it comes later
    slightly = shift.retime_exact(plausible, int(len(plausible) * 2.0))  # twice as slow: fewer checks fail
    fails = [sum(not c.passed for c in check(x, ranges, dt=t.dt)) for x in (implausible, slightly)]
    assert 0 < fails[1] < fails[0], fails
    assert choose([implausible, slightly], np.array([0.95, 0.95]), 0.9, ranges, t.dt) == 1
    assert shift._KNOBS[0] == (0.0, 0.0, 0.0) and shift.change(0.0, 0.0, 0.0) == 0.0
    assert shift.change(1.0, 0.0, 0.0) < shift.change(2.0, 0.0, 0.0) and shift.change(0.0, 0.0, -0.1) > 0


def test_the_candidates_built_once_are_shift_velocitys_own():
    """:func:`shift._candidates` shares each retiming and difference between knobs: it gives shift_velocity's arrays."""
    from kinencode.defaults import load_bundle, load_study

    bundle, study = load_bundle(), load_study()
    t = next(t for t in study if t.label == 0)
    path = shift.Displacement(t.velocity[: t.n_samples])
    difference = shift.population_shift(bundle, 1)
    knobs = shift._KNOBS[::17]
    for (g, h, a), got in zip(knobs, shift._candidates(path, difference, knobs)):
        np.testing.assert_array_equal(got, shift.shift_velocity(path, difference, g, duration_gain=h, warp=a))


def test_a_zero_gain_is_the_persons_own_movement():
    from kinencode.defaults import load_bundle, load_study

    bundle, study = load_bundle(), load_study()
    t = study[0]
    v = shift.shift_velocity(t.velocity, shift.population_shift(bundle, 1), 0.0)
    np.testing.assert_allclose(v, t.velocity, atol=1e-12)


def test_person_shift_is_an_offline_registry_entry_evaluate_runs():
    from kinencode.defaults import load_bundle

    assert METHODS["person_shift"].timing == "offline" and not METHODS["person_shift"].trivial
    assert "person_shift" in available_methods(load_bundle(), 1)


def test_the_cross_validated_report_carries_both_encoders(cv_person, small_study):
    report = cv_person
    assert report["classifier"]["encoder"] == "person"
    assert report["classifier_population"]["encoder"] == "population"
    for key in ("classifier", "classifier_population"):
        low, high = report[key]["balanced_accuracy_ci"]
        assert low <= report[key]["balanced_accuracy"] <= high
    neutral = sum(1 for t in small_study if t.label == 0)
    assert report["methods"]["person_shift"]["n"] == neutral
    assert 0.0 <= report["methods"]["person_shift"]["usable_rate"] <= 1.0
    json.dumps(report)


def test_the_recorded_row_scores_the_peoples_own_movements_as_a_methods_are(cv_person, small_study):
    rec, c = cv_person["recorded"], cv_person["classifier"]
    assert rec["n"] == sum(1 for t in small_study if t.label == 1)
    # usable needs the fold's ε̂ to call them fear too: never above either share
    assert rec["usable_rate"] <= rec["plausible_rate"] <= 1.0
    assert rec["usable_rate"] <= c["accuracy_encoding"] + 1e-12
    assert rec["usable_rate_ci"][0] <= rec["usable_rate"] <= rec["usable_rate_ci"][1]


def test_the_person_encoder_reads_a_new_person_from_a_few_neutral_reaches_better_than_chance(cv_person):
    curve = cv_person["classifier"]["by_neutral_reaches"]
    assert [row["k"] for row in curve] == list(range(1, len(curve) + 1))
    assert len(curve) >= 10
    for row in curve[1:]:  # two neutral reaches or more of a person it never saw
        assert row["balanced_accuracy"] > 0.55, row
    # with all their other neutral reaches it reads them better than the population ε̂ of the same folds
    assert cv_person["classifier"]["balanced_accuracy"] > cv_person["classifier_population"]["balanced_accuracy"]


@pytest.fixture(scope="module")
def toy_person_bundle(toy_study):
    """A real bundle trained with the person encoder on the toy study."""
    from kinencode.model.encoder import EncoderConfig
    from kinencode.model.train import train_bundle

    bundle, _ = train_bundle(toy_study, encoder_config=EncoderConfig(repetitions=1, max_epochs=80, patience=10, seed=1),
                             progress=False, control=False, rank=False, encoder_kind="person")
    return bundle


def test_the_person_reading_is_the_centred_network_on_the_persons_offset(toy_person_bundle, toy_study):
    from kinencode.model.person import neutral_mask

    person = toy_person_bundle.person
    mine = toy_study.subset(toy_study.participants == "P0")
    neutral = mine.subset(neutral_mask(mine))
    assert len(neutral) == int((mine.labels == 0).sum()) > 0
    reading = toy_person_bundle.for_person(neutral.velocities(), neutral.lengths).encoder
    feats = person.centred.features(mine.velocities(), mine.lengths)
    offset = person.centred.features(neutral.velocities(), neutral.lengths).mean(axis=0)
    c = person.centred
    np.testing.assert_allclose(reading.predict(mine.velocities(), mine.lengths),
                               c.from_first_layer(c.first_layer(feats - offset)), atol=1e-12)
    assert toy_person_bundle.encoder_kind == "person"


def test_a_person_bundle_says_which_encoder_judged_and_loads_back(toy_person_bundle, toy_bundle, tmp_path):
    from kinencode.model.bundle import load_bundle, save_bundle

    save_bundle(toy_person_bundle, tmp_path / "person")
    back = load_bundle(tmp_path / "person")
    assert back.manifest["config"]["encoder_kind"] == "person" and back.person is not None
    assert back.train_participants == toy_person_bundle.train_participants
    v = toy_person_bundle.train_velocities[:5]
    for p in ("P0", "P3", "unseen"):
        np.testing.assert_allclose(back.for_person(participant=p).encoder.predict(v),
                                   toy_person_bundle.for_person(participant=p).encoder.predict(v), atol=1e-12)
    assert toy_bundle.encoder_kind == "population" and toy_bundle.person is None
    assert toy_bundle.for_person(v) is toy_bundle


def test_person_shift_reaches_evaluate_with_either_encoder(toy_person_bundle, toy_bundle, toy_study):
    from kinencode.model.evaluate import evaluate

    for bundle in (toy_bundle, toy_person_bundle):
        report = evaluate(bundle, toy_study, methods=("person_shift",), progress=False, baseline=False,
                          permutations=5)
        m = report["methods"]["person_shift"]
        assert m["n"] == report["dataset"]["n_evaluated"] > 0
        assert m["final_position_rate"] == 1.0  # the endpoint is kept exactly, whatever g
        assert 0.0 <= m["mean_c"] <= shift.GAINS[-1]


def test_person_shift_reaches_alter_on_the_command_line(tmp_path):
    from kinencode.cli.main import entrypoint
    from kinencode.defaults import load_study
    from kinencode.io import read

    study = load_study()
    trial = next(t for t in study if t.label == 0)
    out = tmp_path / "shifted.csv"
    entrypoint(["alter", "--method", "person_shift", "--trial", trial.id, "--out", str(out)])
    altered = read(out)
    assert len(altered) == 1
    a = altered[0]
    assert a.metadata["method"] == "person_shift" and a.metadata["source_trial"] == trial.id
    end = trial.position[0] + trial.velocity.sum(axis=0) * trial.dt
    np.testing.assert_allclose(a.position[0] + a.velocity.sum(axis=0) * a.dt, end, atol=1e-5)


def test_the_sign_flipped_copies_flip_each_person_s_features_one_way_per_copy():
    """The person encoder's training copies (kinencode.model.encoder._sign_flipped): the originals first, then each
    copy with every feature's sign flipped at random, the same flips for all of one person's trials and others for
    another person's; the labels follow; the same seed gives the same copies; no copy, the trials unchanged."""
    from kinencode.model.encoder import _sign_flipped

    rng = np.random.default_rng(0)
    x, y = rng.standard_normal((12, 60)), rng.integers(0, 2, 12).astype(float)
    who = np.array(["P1"] * 5 + ["P2"] * 7)
    big, labels = _sign_flipped(x, y, who, 3, seed=7)
    assert big.shape == (48, 60) and np.array_equal(labels, np.tile(y, 4))
    np.testing.assert_array_equal(big[:12], x)
    signs = []
    for copy in range(1, 4):
        ratio = big[12 * copy: 12 * (copy + 1)] / x
        assert np.all(np.isin(ratio, [-1.0, 1.0]))
        for person in ("P1", "P2"):
            mine = ratio[who == person]
            assert np.all(mine == mine[0])  # one sign per feature for all of a person's trials
            signs.append(mine[0])
    assert not all(np.array_equal(signs[0], s) for s in signs[1:])  # the flips differ between people and copies
    again, _ = _sign_flipped(x, y, who, 3, seed=7)
    np.testing.assert_array_equal(again, big)
    same, same_y = _sign_flipped(x, y, who, 0, seed=7)
    assert same is x and same_y is y
