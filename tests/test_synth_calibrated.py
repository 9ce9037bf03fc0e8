"""sample(..., calibrated=True) (issue 34, part 3): the study model's unselected draws at the recordings' coupling,
each group's people matched, meet the aggregate checks of kinencode.synth.embedded more often (9 or more of seeds
0–9); off by default, and off the draws are the same as before the option existed."""

from __future__ import annotations

import dataclasses

import pytest

from kinencode.synth import embedded
from kinencode.synth import model as study_model
from kinencode.synth.people import RECORDINGS_COUPLING
from kinencode_assets import DEFAULT_MODEL

SEEDS = range(10)


@pytest.fixture(scope="module")
def people_model():
    return dataclasses.replace(study_model.load(DEFAULT_MODEL), coupling=RECORDINGS_COUPLING)


def test_the_default_draws_are_unchanged(people_model):
    """The fingerprints of the ρ 0.8 matched study of seed 0 (docs/person.md's people study) and of the embedded seed's
    study, as drawn before ``calibrated`` existed."""
    assert study_model.sample(people_model, seed=0, match_groups=True, calibrated=False).fingerprint() == (
        "a7ffa5d4f58d781a6ca562d530f096fd28d55137ea8b08c844b39215f10f035f")
    assert study_model.sample(study_model.load(DEFAULT_MODEL), seed=embedded.EMBEDDED_SEED).fingerprint() == (
        "29a3972a808937fa833b4bb189646745cb85d8a26a35ae0e71961981e0338b82")


def test_calibrated_draws_meet_the_checks_in_more_seeds(people_model):
    """Over seeds 0–9 (unselected) at ρ 0.8 with the groups matched: with ``calibrated=True`` (§5's figures and
    the baseline's §5b profile mean and worst-point sds) all 10 met every check of ``embedded.deviations`` when
    measured, 4 without; asserted: 9 or more (issue 34's aim; seed 5's profile sd ratio 1.29 is near the 1.30
    tolerance, and with 6 profile passes instead of 4 seed 7 missed its highest z sd)."""
    met = {flag: sum(not embedded.deviations(study_model.sample(people_model, seed=s, match_groups=True,
                                                                  calibrated=flag)) for s in SEEDS)
           for flag in (False, True)}
    assert met[False] == 4, met
    assert met[True] >= 9, met


def test_synth_calibrated_writes_the_calibrated_draw(people_model, tmp_path):
    from kinencode.cli.main import entrypoint
    from kinencode.io.tidy_csv import read_csv

    out = tmp_path / "calibrated.csv.gz"
    entrypoint(["synth", "--coupling", "0.8", "--match-groups", "--calibrated", "--seed", "3", "--n-participants", "4",
                "--out", str(out)])
    again = study_model.sample(people_model, 4, seed=3, match_groups=True, calibrated=True)
    assert read_csv(out).fingerprint() == again.fingerprint()
    assert again.fingerprint() != study_model.sample(people_model, 4, seed=3, match_groups=True).fingerprint()


@pytest.mark.parametrize("args, message", [
    (["--model", "lab.npz"], "--calibrated aims at the published recordings' figures"),
    (["--n-participants", "2"], "--calibrated needs 3 or more participants")])
def test_synth_calibrated_refuses_another_model_and_too_few_people(tmp_path, capsys, args, message):
    from kinencode.cli.main import entrypoint

    out = tmp_path / "x.csv"
    with pytest.raises(SystemExit) as exit_:
        entrypoint(["synth", "--calibrated", *args, "--out", str(out)])
    assert exit_.value.code == 2 and message in capsys.readouterr().err
    assert not out.exists()


def test_share_conditioning_gives_cs_minus_each_persons_cs_plus_effect(people_model):
    """docs/synth.md §6: CS+ and CS− alternate in the same blocks; with ``share_conditioning`` a person's CS− effect is
    their CS+ one (the endpoint offsets stay each group's), off by default."""
    import numpy as np

    def effects(**kw):
        return study_model.participant_effects(people_model, 11, np.random.default_rng(0), match_groups=True, **kw)

    shared, apart = effects(share_conditioning=True), effects()
    np.testing.assert_array_equal(shared["csminus"][0], shared["csplus"][0])
    np.testing.assert_array_equal(shared["csminus"][1], apart["csminus"][1])
    np.testing.assert_array_equal(shared["csplus"][0], apart["csplus"][0])
    assert np.abs(apart["csminus"][0] - apart["csplus"][0]).max() > 0.01
