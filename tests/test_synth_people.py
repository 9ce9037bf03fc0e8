"""How much a study's people differ (kinencode/synth/people.py), and the study model's draws whose people differ as
the recordings' do (issue 34, part 3; docs/synth.md §4.8)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from kinencode.errors import InputError
from kinencode.io.tidy_csv import read_csv
from kinencode.synth import model as study_model
from kinencode.synth.people import MEASURES, RECORDED, RECORDINGS_COUPLING, people_figures
from kinencode_assets import DEFAULT_MODEL, DEFAULT_STUDY

ISSUE_EMBEDDED_RAW = 0.738  # issue 34's table: the embedded study, leave one person out, raw features
TRANSFER_TOLERANCE = 0.05  # issue 34: within 0.05 of the recordings' 0.62


@pytest.fixture(scope="module")
def shared():
    return study_model.load(DEFAULT_MODEL)


def test_fear_learned_from_the_embedded_study_s_people_transfers_to_a_new_one_better_than_in_the_recordings():
    """Issue 34's measurement, again: on the embedded study, baseline against CS+ learned from ten people reads the
    eleventh at about 0.74 (the issue's 0.738), where the recordings give 0.62; within a person the classes are
    told apart far better than across people."""
    figures = people_figures(read_csv(DEFAULT_STUDY))
    mean = figures.mean()
    assert len(figures.participants) == 11
    assert abs(mean["raw"] - ISSUE_EMBEDDED_RAW) <= 0.02, mean
    assert mean["raw"] >= RECORDED["raw"] + 0.10
    assert mean["within"] >= mean["raw"] + 0.10
    assert mean["distance"] < mean["raw"]  # its people share one direction of fear: knowing theirs helps less


def test_at_the_recordings_coupling_the_model_s_people_differ_as_the_recordings_people_do(shared):
    """Unselected draws (seeds 0–4) with ρ = RECORDINGS_COUPLING and each group's people matched transfer within
    0.05 of the recordings' 0.62, centred within 0.05 of their 0.67, and keep the within-person separability near
    their 0.98, and how far a reach lies from the person's ordinary ones reads a new person better than the other
    people's direction of fear does. In the same run the embedded coupling (0.9, the draws as the embedded study's)
    does not transfer as the recordings do: its people are too alike, which is what the issue found."""
    def mean_over_seeds(model, match_groups):
        per_seed = [people_figures(study_model.sample(model, seed=s, match_groups=match_groups)).mean()
                    for s in range(5)]
        return {k: float(np.mean([f[k] for f in per_seed])) for k in MEASURES}

    recordings_like = mean_over_seeds(dataclasses.replace(shared, coupling=RECORDINGS_COUPLING), True)
    as_embedded = mean_over_seeds(shared, False)
    assert abs(recordings_like["raw"] - RECORDED["raw"]) <= TRANSFER_TOLERANCE, recordings_like
    assert abs(recordings_like["centred"] - RECORDED["centred"]) <= TRANSFER_TOLERANCE, recordings_like
    assert recordings_like["within"] >= 0.95, recordings_like
    # each person's fear has a direction of its own: how far a reach lies from their ordinary ones reads them better
    assert recordings_like["distance"] >= recordings_like["raw"] + 0.10, recordings_like
    assert as_embedded["raw"] - RECORDED["raw"] > TRANSFER_TOLERANCE, as_embedded


def test_matching_each_group_gives_its_people_the_model_s_covariance_exactly(shared):
    """match_groups: each group's sampled participant effects have the group's between covariance Σ_g along its
    n − 1 leading eigenvectors, and the endpoint offsets the group's between sds; without it the sum of the shared
    and the block's part misses Σ_g by chance."""
    model = dataclasses.replace(shared, coupling=RECORDINGS_COUPLING)
    off = {}
    for match_groups in (True, False):
        effects = study_model.participant_effects(model, 11, np.random.default_rng(3), match_groups=match_groups)
        worst = 0.0
        for name, (shape, ends) in effects.items():
            g = model.groups[name]
            vals, vecs = np.linalg.eigh(g.components.T @ g.between_cov @ g.components)
            lead = vecs[:, np.argsort(vals)[::-1][:10]]
            sample_cov = lead.T @ np.cov(shape.T) @ lead
            target = lead.T @ (g.components.T @ g.between_cov @ g.components) @ lead
            worst = max(worst, float(np.max(np.abs(sample_cov - target)) / np.max(np.abs(target))))
            if match_groups:
                np.testing.assert_allclose(shape.mean(axis=0), 0.0, atol=1e-12)
                np.testing.assert_allclose(np.std(ends, axis=0, ddof=1), g.endpoint.between_sd, rtol=1e-9)
        off[match_groups] = worst
    assert off[True] < 1e-9 and off[False] > 0.05, off


def test_synth_samples_at_a_given_coupling_and_refuses_one_out_of_range(tmp_path, capsys):
    from kinencode.cli.main import entrypoint

    out = tmp_path / "people.csv.gz"
    entrypoint(["synth", "--coupling", str(RECORDINGS_COUPLING), "--match-groups", "--seed", "0", "--out", str(out)])
    model = dataclasses.replace(study_model.load(DEFAULT_MODEL), coupling=RECORDINGS_COUPLING)
    assert read_csv(out).fingerprint() == study_model.sample(model, seed=0, match_groups=True).fingerprint()
    capsys.readouterr()
    for args, message in ((["--coupling", "1.5", "--out", str(tmp_path / "x.csv")],
                           "kinencode synth: error: --coupling must lie in [0, 1], got 1.5"),
                          (["--fit", str(out), "--coupling", "0.8", "--out", str(tmp_path / "m.npz")],
                           "kinencode synth: error: --fit writes a model:"),
                          (["--fit", str(out), "--calibrated", "--out", str(tmp_path / "m.npz")],
                           "kinencode synth: error: --fit writes a model:")):
        with pytest.raises(SystemExit) as exit_:
            entrypoint(["synth", *args])
        assert exit_.value.code == 2 and capsys.readouterr().err.startswith(message)
    assert not (tmp_path / "x.csv").exists() and not (tmp_path / "m.npz").exists()


def test_a_study_without_three_people_of_both_classes_is_refused():
    study = read_csv(DEFAULT_STUDY)
    two = study.subset([i for i, t in enumerate(study) if t.participant in ("P006", "P007")], name="two people")
    with pytest.raises(InputError, match="^two people: 2 participant"):
        people_figures(two)
