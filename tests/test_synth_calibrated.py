"""sample(..., calibrated=True) and fear_carriers (issue 34, part 3): the study model's unselected draws at the
recordings' coupling, each group's people matched, meet the aggregate checks of kinencode.synth.embedded more often;
with one fear carrier in 9 or more of 10 seeds, on seeds no choice looked at too; off by default, and off the draws are
the same as before the options existed."""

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
    """Over seeds 0–9 (unselected) at ρ 0.8 with the groups matched: 4 draws meet every check of
    ``embedded.deviations``; with ``calibrated=True`` (§5's figures and the baseline's §5b profile mean and worst-point
    sds) more do (8 when measured, 7 or more asserted: seed 4's CS+ peak speed sd and seed 5's profile sd ratio 1.33
    miss), and with
    CS+'s extra duration spread on one person (``fear_carriers=1``) 9 or more (10 when measured: docs/synth.md §4.9;
    the calibration's present form was developed on seeds 10–29, and the test on fresh seeds is below)."""
    recipes = {"matched": {}, "calibrated": {"calibrated": True},
               "one fear carrier": {"calibrated": True, "fear_carriers": 1}}
    met = {name: sum(not embedded.deviations(study_model.sample(people_model, seed=s, match_groups=True, **kw))
                     for s in SEEDS) for name, kw in recipes.items()}
    assert met["matched"] == 4, met
    assert met["calibrated"] >= 7, met  # measured 8: one seed of slack
    assert met["one fear carrier"] >= 9, met


FRESH_SEEDS = range(30, 50)
"""Seeds no choice of the calibration or the carrier looked at (docs/synth.md §4.10; they were developed on 0–29)."""


@pytest.mark.slow
def test_one_fear_carrier_meets_the_checks_in_9_of_10_fresh_seeds(people_model):
    """Issue 34's bar for the model the embedded study is to be drawn from: its draws meet every aggregate check in at
    least 9 of 10 seeds, so that the embedded one is not a selection. Asserted on seeds no choice looked at: 18 or
    more of the 20 draws of seeds 30–49 at ρ 0.8, each group's people matched, calibrated, one fear carrier (a seed
    that draws no study counts as a miss)."""
    from kinencode.errors import InputError

    def meets(seed: int) -> bool:
        try:
            study = study_model.sample(people_model, seed=seed, match_groups=True, calibrated=True, fear_carriers=1)
        except InputError:
            return False
        return not embedded.deviations(study)

    met = [seed for seed in FRESH_SEEDS if meets(seed)]
    assert len(met) >= 18, sorted(set(FRESH_SEEDS) - set(met))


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


def test_one_fear_carrier_keeps_cs_minus_and_slows_one_person_along_their_path(people_model):
    """docs/synth.md §6: with ``fear_carriers=1`` every participant's CS+ effect is their calibrated CS− one but one
    person's: the person whose drawn CS+ effect lengthens their reach most. Their CS+ reach is their CS− reach made
    slower along the same path (the log duration alone moves): the duration grows and the peak speed falls in the
    same ratio, the path's net x, net z and highest z and the reach's end velocity stay, and CS+'s duration sd over
    the people is the calibration's aim, which the CS− effects alone fall short of."""
    import numpy as np

    def effects(**kw):
        return study_model.participant_effects(people_model, 11, np.random.default_rng(0), match_groups=True,
                                               calibrated=True, **kw)

    carried, calibrated = effects(fear_carriers=1), effects()
    drawn = study_model.participant_effects(people_model, 11, np.random.default_rng(0), match_groups=True)
    np.testing.assert_array_equal(carried["csminus"][0], calibrated["csminus"][0])
    plus_effects, minus_effects = carried["csplus"][0], carried["csminus"][0]
    moved = np.flatnonzero(np.abs(plus_effects - minus_effects).max(axis=1) > 0)
    assert len(moved) == 1
    p = moved[0]
    np.testing.assert_array_equal(plus_effects[p, :-1], minus_effects[p, :-1])
    assert plus_effects[p, -1] > minus_effects[p, -1]
    keep, forward, _, aims, figures = study_model._figure_aims(people_model, "csplus")
    names = [study_model.CALIBRATED_FIGURES[j] for j in keep]
    plus, minus = figures(plus_effects), figures(minus_effects)
    # the carrier is the person whose drawn CS+ effect (calibration draws no random number) lengthens the reach most
    lengthens = figures(drawn["csplus"][0])[:, names.index("samples")] - minus[:, names.index("samples")]
    assert p == np.argmax(lengthens) and np.sort(lengthens)[-1] > np.sort(lengthens)[-2]
    # the profile spans the duration less one sample (kinencode.synth.model._reach_figures)
    ratio = (plus[p, names.index("samples")] - 1.0) / (minus[p, names.index("samples")] - 1.0)
    assert ratio > 1.2
    np.testing.assert_allclose(plus[p, names.index("peak_speed")], minus[p, names.index("peak_speed")] / ratio,
                               rtol=1e-9)
    path = [names.index(f) for f in ("net_x", "net_z", "highest_z")]
    np.testing.assert_allclose(plus[p, path], minus[p, path], rtol=1e-9)
    mean = people_model.groups["csplus"].mean
    np.testing.assert_allclose(study_model._reach_end(people_model, mean + plus_effects[p], forward),
                               study_model._reach_end(people_model, mean + minus_effects[p], forward) / ratio,
                               rtol=1e-9, atol=1e-12)
    i = names.index("samples")
    np.testing.assert_allclose(plus[:, i].std(ddof=1), aims[i], rtol=1e-6)
    assert minus[:, i].std(ddof=1) < 0.8 * aims[i]


def test_calibration_keeps_how_each_persons_conditioning_reaches_end(people_model):
    """docs/synth.md §6: calibrating CS+ and CS− moves a person's figures, not the velocity at their reach's end (a
    move that did made a person's reaches not stop: seed 22 with CS−'s highest z aimed at §5's sd)."""
    import numpy as np

    rng = np.random.default_rng(22)
    drawn = study_model.participant_effects(people_model, 11, np.random.default_rng(22), match_groups=True)
    calibrated = study_model.participant_effects(people_model, 11, rng, match_groups=True, calibrated=True)
    for name in ("csplus", "csminus"):
        forward = study_model._figure_aims(people_model, name)[1]
        mean = people_model.groups[name].mean
        ends = [np.stack([study_model._reach_end(people_model, mean + e, forward) for e in effects[name][0]])
                for effects in (drawn, calibrated)]
        np.testing.assert_allclose(ends[1], ends[0], atol=2e-3)  # m/s; END_SPEED_LIMIT is 0.1
        # and the calibration did move them: CS+'s and CS−'s highest z sd, far below its aim as drawn, reaches it
        *_, aims, figures = study_model._figure_aims(people_model, name)
        before, after = (figures(effects[name][0])[:, -1].std(ddof=1) for effects in (drawn, calibrated))
        assert abs(after - aims[-1]) < 0.1 * aims[-1] < abs(before - aims[-1]), (name, before, after, aims[-1])


def test_seeds_whose_reaches_did_not_stop_draw_a_study(people_model):
    """Seeds 14 and 16 drew no study with the first form of the carrier (its figures moved one by one: a CS+ reach
    still moving at its end), seed 22 none with CS−'s highest z aimed at §5 before the calibration held the end
    velocity (docs/synth.md §6); now each draws one (``sample`` raises when a reach does not stop)."""
    for seed in (14, 16, 22):
        study = study_model.sample(people_model, seed=seed, match_groups=True, calibrated=True, fear_carriers=1)
        assert len(study) > 600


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
def test_one_fear_carrier_draws_a_study_that_meets_the_checks_and_the_cs_plus_separabilities_at_seed_0(people_model):
    """The first seed of the draw the embedded study would take (docs/synth.md §6: ρ 0.8, each group's people
    matched, calibrated, one fear carrier) meets every aggregate check, the recordings' transfer of the class
    difference to a new person within 0.05 (measured 0.643), and the paper's two CS+ random-split separabilities in
    tests/test_synth.py's ranges (the protocol as that test runs it: CS+ against baseline 0.944, CS+ against CS−
    0.635, the one `calibrated` alone misses). CS− against baseline is above its range (0.936 against 0.92), as in 7
    of seeds 0–9 (docs/synth.md §6: not yet explained): it is not asserted."""
    import torch
    from test_synth import SEPARABILITY

    from kinencode.model.encoder import EncoderConfig, train_encoder
    from kinencode.synth.people import RECORDED, people_figures

    study = study_model.sample(people_model, seed=0, match_groups=True, calibrated=True, fear_carriers=1)
    assert embedded.deviations(study) == []
    assert abs(people_figures(study).mean()["raw"] - RECORDED["raw"]) <= 0.05
    torch.set_num_threads(1)
    for contrast in ("cs+_vs_baseline", "cs+_vs_cs-"):
        low, high = SEPARABILITY[contrast]
        _, report = train_encoder(study.with_contrast(contrast), EncoderConfig(), progress=False)
        assert low <= report.mean_accuracy <= high, f"{contrast}: {report.mean_accuracy:.3f}"
