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
    tolerance, and with 6 profile passes instead of 4 seed 7 missed its highest z sd). With CS+'s extra spread on
    one person (``fear_carriers=1``) 9 met them when measured (seed 5's profile sd ratio
    reached 1.32; the form of ``fear_carriers`` was chosen on these seeds: on seeds 10–29, docs/synth.md §4.10, it
    meets them in 13 of 20 and `calibrated` alone in 16);
    asserted: 9 or more."""
    recipes = {"matched": {}, "calibrated": {"calibrated": True},
               "one fear carrier": {"calibrated": True, "fear_carriers": 1}}
    met = {name: sum(not embedded.deviations(study_model.sample(people_model, seed=s, match_groups=True, **kw))
                     for s in SEEDS) for name, kw in recipes.items()}
    assert met["matched"] == 4, met
    assert met["calibrated"] >= 9, met
    assert met["one fear carrier"] >= 9, met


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


def test_one_fear_carrier_keeps_cs_minus_and_moves_the_slowest_under_threat(people_model):
    """docs/synth.md §6: with ``fear_carriers=1`` every participant's CS+ effect is their calibrated CS− one but one
    person's, whose CS+ reach is longer and slower than their CS− effect would make it, and the CS+ figures' sds over
    the people are the calibration's aims (which the CS− effects alone fall short of in duration)."""
    import numpy as np

    def effects(**kw):
        return study_model.participant_effects(people_model, 11, np.random.default_rng(0), match_groups=True,
                                               calibrated=True, **kw)

    carried, calibrated = effects(fear_carriers=1), effects()
    drawn = study_model.participant_effects(people_model, 11, np.random.default_rng(0), match_groups=True)
    np.testing.assert_array_equal(carried["csminus"][0], calibrated["csminus"][0])
    moved = np.flatnonzero(np.abs(carried["csplus"][0] - carried["csminus"][0]).max(axis=1) > 0)
    assert len(moved) == 1
    keep, _, _, aims, figures = study_model._figure_aims(people_model, "csplus")
    names = [study_model.CALIBRATED_FIGURES[j] for j in keep]
    plus, minus = figures(carried["csplus"][0]), figures(carried["csminus"][0])
    p = moved[0]
    # the carrier is the person whose drawn CS+ effect (calibration draws no random number) lengthens the reach most
    lengthens = figures(drawn["csplus"][0])[:, names.index("samples")] - minus[:, names.index("samples")]
    assert p == np.argmax(lengthens) and np.sort(lengthens)[-1] > np.sort(lengthens)[-2]
    assert plus[p, names.index("samples")] > minus[p, names.index("samples")] + 20
    assert plus[p, names.index("peak_speed")] < minus[p, names.index("peak_speed")]
    np.testing.assert_allclose(plus.std(axis=0, ddof=1), aims, rtol=0.01)
    assert minus[:, names.index("samples")].std(ddof=1) < 0.8 * aims[names.index("samples")]


@pytest.mark.parametrize("people, kw, message", [
    (4, {"fear_carriers": 1}, "it needs calibrated"),
    (4, {"calibrated": True, "fear_carriers": 4}, "between 1 and 3"),
    (4, {"calibrated": True, "fear_carriers": -1}, "0 or more"),
    (2, {"calibrated": True, "fear_carriers": 1}, "3 or more participants"),
    (4, {"calibrated": True, "fear_carriers": 1, "share_conditioning": True}, "not both")])
def test_fear_carriers_refuse_what_they_cannot_honour(people_model, people, kw, message):
    """Every carrier alike moves no spread (the step would grow without end); share_conditioning would undo it."""
    from kinencode.errors import InputError

    with pytest.raises(InputError, match=message):
        study_model.sample(people_model, people, seed=0, **kw)


@pytest.mark.parametrize("args, message", [(["--fear-carriers", "1"], "add --calibrated"),
                                           (["--calibrated", "--fear-carriers", "11"], "between 1 and 10"),
                                           (["--calibrated", "--fear-carriers", "1", "--n-trials", "100"],
                                            "3 or more participants")])
def test_synth_fear_carriers_refusals_are_one_clear_error(tmp_path, capsys, args, message):
    from kinencode.cli.main import entrypoint

    with pytest.raises(SystemExit) as exit_:
        entrypoint(["synth", *args, "--out", str(tmp_path / "x.csv")])
    assert exit_.value.code == 2 and message in capsys.readouterr().err


@pytest.mark.slow
def test_one_fear_carrier_draws_a_study_that_meets_every_check_of_the_paper_at_seed_0(people_model):
    """The first seed of the draw the embedded study would take (docs/synth.md §6: ρ 0.8, each group's people
    matched, calibrated, one fear carrier) meets every aggregate check, the paper's three random-split
    separabilities in tests/test_synth.py's ranges (the protocol as that test runs it: measured 0.949 / 0.665 /
    0.916; CS+ against baseline is 0.001 inside its range, so another torch or BLAS build could tip it) and the
    recordings' transfer of the class difference to a new person within 0.05 (measured 0.647)."""
    import torch
    from test_synth import SEPARABILITY

    from kinencode.model.encoder import EncoderConfig, train_encoder
    from kinencode.synth.people import RECORDED, people_figures

    study = study_model.sample(people_model, seed=0, match_groups=True, calibrated=True, fear_carriers=1)
    assert embedded.deviations(study) == []
    assert abs(people_figures(study).mean()["raw"] - RECORDED["raw"]) <= 0.05
    torch.set_num_threads(1)
    for contrast, (low, high) in SEPARABILITY.items():
        _, report = train_encoder(study.with_contrast(contrast), EncoderConfig(), progress=False)
        assert low <= report.mean_accuracy <= high, f"{contrast}: {report.mean_accuracy:.3f}"
