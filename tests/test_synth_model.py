"""The study model (kinencode/synth/model.py): fit, sample, save/load, and how close its studies come
(docs/synth.md)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from synth_checks import frechet_distance, model_moments, moments, participant_split_accuracy

from kinencode.errors import InputError
from kinencode.io.tidy_csv import read_csv, write_csv
from kinencode.synth import model as study_model
from kinencode.synth.embedded import EMBEDDED_SEED, deviations, first_seed
from kinencode.synth.generator import make_study
from kinencode_assets import DEFAULT_MODEL, DEFAULT_STUDY

# docs/synth.md: the figures these tests state.
ROUND_TRIP_ACCURACY = 0.60  # participant-split discriminator, a study against a study sampled from its fit
POWER_ACCURACY = 0.80  # the same discriminator must tell the old parametric generator's reaches from the model's
FRECHET_BOUND = 0.30  # embedded study's baseline x moments against the shared model's (see below for the floor)


def _baseline(trials):
    return [t for t in trials if t.metadata["phase"] == "baseline"]


@pytest.fixture(scope="module")
def shared():
    return study_model.load(DEFAULT_MODEL)


@pytest.fixture(scope="module")
def embedded():
    return read_csv(DEFAULT_STUDY)


@pytest.fixture(scope="module")
def large(shared):
    """A study of 33 participants from the embedded model: three times the people, so a participant split has
    enough of them on either side for its accuracy to mean something (11 give ±0.1 between two seeds)."""
    return study_model.sample(shared, 33, seed=10)


@pytest.fixture(scope="module")
def refitted(large):
    return study_model.fit(large)


def test_the_embedded_study_is_sampled_from_the_embedded_model(shared, embedded):
    again = study_model.sample(shared, seed=EMBEDDED_SEED)
    assert ([(t.id, t.participant, t.label, t.dt) for t in embedded]
            == [(t.id, t.participant, t.label, t.dt) for t in again])
    for a, b in zip(embedded, again):
        np.testing.assert_allclose(a.velocity, b.velocity, rtol=0, atol=1e-9, err_msg=a.id)


def test_a_study_sampled_from_a_fit_cannot_be_told_from_the_study(large, shared):
    """Issue 22: fit a sampled study, sample from the fit; a participant-split discriminator on the 20-point
    profiles (raw, and scaled to each trial's peak speed) is at most 0.60 — and the same discriminator tells the old
    parametric generator's reaches from the model's, so it is not blind."""
    # Participants drawn independently on both sides, as new people come: the default, moment-matched draw puts a
    # held-out fold's people opposite the others', and two samples of one model then score 0.26, not 0.5
    # (docs/synth.md §4.1), which would make the bound weaker than it reads.
    free = study_model.sample(shared, 33, seed=10, matched=False)
    again = study_model.sample(study_model.fit(free), 33, seed=11, matched=False)
    for model in ("logistic", "mlp"):
        for peak_scaled in (False, True):
            accuracy = participant_split_accuracy(_baseline(free), _baseline(again), model=model,
                                                  peak_scaled=peak_scaled)
            assert accuracy <= ROUND_TRIP_ACCURACY, f"{model}, peak scaled {peak_scaled}: {accuracy:.3f}"
    old = make_study(0, n_participants=33)
    power = participant_split_accuracy(_baseline(large), _baseline(old), model="logistic", peak_scaled=True)
    assert power >= POWER_ACCURACY, f"the discriminator tells the old generator at only {power:.3f}"


def test_the_embedded_study_is_close_to_the_shared_model_in_frechet_distance(shared, embedded):
    """The baseline reaches' x (50-point profiles per axis and log duration) against the shared model's mean and
    covariance: within FRECHET_BOUND, against the old generator's study (the trivial baseline) far above it."""
    mean, cov = model_moments(shared, "baseline")
    fd = frechet_distance(*moments(study_model.features(_baseline(embedded))), mean, cov)
    old = frechet_distance(*moments(study_model.features(_baseline(make_study(0)))), mean, cov)
    assert fd <= FRECHET_BOUND, f"Fréchet distance {fd:.3f}"
    assert old >= 3 * fd, f"old generator {old:.3f} against {fd:.3f}"


def test_fit_recovers_the_model(shared, refitted):
    """Group means, duration and the total variance of x come back from 33 participants' study."""
    for name, g in shared.groups.items():
        f = refitted.groups[name]
        assert np.max(np.abs(f.mean[:-1] - g.mean[:-1])) < 0.06, name
        assert abs(f.mean[-1] - g.mean[-1]) < 0.08, name
        total = np.trace(g.between_cov) + np.sum(np.var(g.within_quantiles, axis=0))
        refit = np.trace(f.between_cov) + np.sum(np.var(f.within_quantiles, axis=0))
        assert refit == pytest.approx(total, rel=0.35), name
    assert refitted.coupling == pytest.approx(shared.coupling, abs=0.15)


def test_participants_keep_their_effects(large):
    """Between-participant differences survive sampling: a participant's baseline and CS- mean durations correlate,
    and participants differ more than their trials' spread allows by chance."""
    people = sorted(set(large.participants.tolist()))
    def per_person(cls):
        return np.array([np.mean([t.n_samples for t in large if t.participant == p
                                  and (t.metadata["phase"] == "baseline") == (cls == "baseline")
                                  and (cls == "baseline" or t.metadata["condition"] == cls)]) for p in people])
    base, minus = per_person("baseline"), per_person("CS-")
    assert np.corrcoef(base, minus)[0, 1] > 0.5
    spread = np.std([t.n_samples for t in _baseline(large)])
    assert np.std(base) > 2 * spread / np.sqrt(24)


def test_save_and_load_round_trip(refitted, large, tmp_path):
    path = study_model.save(refitted, tmp_path / "model.npz")
    back = study_model.load(path, fingerprint=large.fingerprint())
    assert back.fingerprint == large.fingerprint() and back.coupling == refitted.coupling
    for name, g in refitted.groups.items():
        for field in dataclasses.fields(g):
            a, b = getattr(g, field.name), getattr(back.groups[name], field.name)
            if isinstance(a, study_model.Endpoint):
                np.testing.assert_array_equal(a.mean, b.mean)
            else:
                np.testing.assert_array_equal(a, b)
    assert study_model.sample(back, 2, seed=3).fingerprint() == study_model.sample(refitted, 2, seed=3).fingerprint()


def test_load_checks_version_checksum_and_fingerprint(refitted, tmp_path):
    path = study_model.save(refitted, tmp_path / "model.npz")
    with pytest.raises(InputError, match="fitted to data"):
        study_model.load(path, fingerprint="0" * 64)
    arrays = dict(np.load(path))
    np.savez(tmp_path / "v9.npz", **{**arrays, "format_version": np.array(9)})
    with pytest.raises(InputError, match="format 9"):
        study_model.load(tmp_path / "v9.npz")
    np.savez(tmp_path / "damaged.npz", **{**arrays, "baseline_mean": arrays["baseline_mean"] + 1e-6})
    with pytest.raises(InputError, match="checksum"):
        study_model.load(tmp_path / "damaged.npz")
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(InputError, match="junk.npz"):
        study_model.load(tmp_path / "junk.npz")


def test_the_shared_layout_needs_read_layout(tmp_path, shared):
    from conftest import SHARED_DATA, require

    path = SHARED_DATA / "recordings_model.npz"
    require(path.is_file(), f"{path} is missing")
    with pytest.raises(InputError, match="read_layout"):
        study_model.load(path)
    read = study_model.read_layout(path)
    # The embedded model is the shared file's arrays, with the recordings' endpoints of docs/method.md §5 beside them.
    for name, g in read.groups.items():
        np.testing.assert_array_equal(g.components, shared.groups[name].components)
        np.testing.assert_array_equal(g.between_cov, shared.groups[name].between_cov)
    assert shared.fingerprint == read.fingerprint


def test_too_few_trials_is_an_input_error(embedded):
    mine = [i for i, t in enumerate(embedded) if t.participant == "P006"]
    plus = [i for i in mine if embedded[i].metadata.get("condition") == "CS+"]
    few = embedded.subset([i for i in mine if embedded[i].metadata["phase"] == "baseline"] + plus[:5])
    with pytest.raises(InputError, match="5 CS\\+ trial"):
        study_model.fit(few)
    unlabelled = few.subset([0]).trials[0].replace(metadata={})
    with pytest.raises(InputError, match=unlabelled.id):
        study_model.fit(few.concat(type(few)([unlabelled])))


def test_a_small_study_fits_with_shrinkage_and_samples(embedded):
    """One participant, a dozen trials per group: fewer components than 30, no between part, a regular copula."""
    one = embedded.subset([i for i, t in enumerate(embedded) if t.participant == "P007"])
    fitted = study_model.fit(one)
    for g in fitted.groups.values():
        k = len(g.components)
        assert k < 30 and np.all(g.between_cov == 0.0)
        assert np.linalg.eigvalsh(g.within_corr).min() > 0.0
    study = study_model.sample(fitted, 2, seed=0)
    assert len(study) > 0 and all(np.all(np.isfinite(t.velocity)) for t in study)


def test_same_seed_same_bytes(shared, tmp_path):
    a, b = tmp_path / "a.csv.gz", tmp_path / "b.csv.gz"
    write_csv(study_model.sample(shared, 2, seed=5), a)
    write_csv(study_model.sample(shared, 2, seed=5), b)
    assert a.read_bytes() == b.read_bytes()
    assert study_model.sample(shared, 2, seed=6).fingerprint() != study_model.sample(shared, 2, seed=5).fingerprint()


def test_sampled_reaches_end_where_the_model_says(shared):
    """Endpoints are drawn from the groups' endpoint statistics and the profiles conditioned on them: the net
    displacements' sd is §5's (the unconditioned model spreads y over ±52 mm)."""
    study = study_model.sample(shared, 33, seed=12)
    net = np.stack([t.position[-1] - t.position[0] for t in _baseline(study)])
    end = shared.groups["baseline"].endpoint
    np.testing.assert_allclose(net.std(axis=0), np.hypot(end.between_sd, end.within_sd), rtol=0.3)
    np.testing.assert_allclose(net.mean(axis=0), end.mean, atol=0.012)


@pytest.mark.slow
def test_the_embedded_seed_is_the_first_that_shows_the_recordings(shared):
    """kinencode/synth/embedded.py: the embedded study is not a seed picked by hand (about 40 s)."""
    seed, missed = first_seed(lambda s: study_model.sample(shared, seed=s), range(EMBEDDED_SEED + 1))
    assert seed == EMBEDDED_SEED and len(missed) == EMBEDDED_SEED


def test_an_unselected_study_of_33_participants_shows_the_recordings(large):
    """The model's own figures, on a sample no choice has seen: §5's means, §5b's mean profile and smoothness at the
    tolerances the embedded study meets (kinencode/synth/embedded.py). Its sds are not claimed here: unselected
    studies miss some of them (this one the profile sd ratio, 0.87–1.31; 11-participant seeds miss e.g. baseline net z
    sd 23 mm against 17 (seed 5), CS+ samples sd 18 against 27 (seed 3): docs/synth.md)."""
    off = [d for d in deviations(large) if " sd " not in d and "sd ratio" not in d]
    assert off == []
