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


def test_the_person_encoder_reads_a_new_person_from_a_few_neutral_reaches_better_than_chance(cv_person):
    curve = cv_person["classifier"]["by_neutral_reaches"]
    assert [row["k"] for row in curve] == list(range(1, len(curve) + 1))
    assert len(curve) >= 10
    for row in curve[1:]:  # two neutral reaches or more of a person it never saw
        assert row["balanced_accuracy"] > 0.55, row
    # with all their other neutral reaches it reads them better than the population ε̂ of the same folds
    assert cv_person["classifier"]["balanced_accuracy"] > cv_person["classifier_population"]["balanced_accuracy"]
