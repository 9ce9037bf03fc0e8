"""The embedded study (sampled from the study model of the recordings, assets/PROVENANCE.md) matches the original's
design and aggregate figures (docs/method.md §5, §5b); the old parametric generator stays reproducible."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from kinencode import signals
from kinencode.io.tidy_csv import read_csv, write_csv
from kinencode.model.encoder import EncoderConfig, train_encoder
from kinencode.synth import embedded
from kinencode.synth.embedded import (
    JERK_TOLERANCE,
    JUMP_TOLERANCE,
    MEAN_TOLERANCE,
    PROFILE_MEAN_TOLERANCE,
    PROFILE_SD_FLOOR,
    PROFILE_SD_TOLERANCE,
    SD_TOLERANCE,
)
from kinencode.synth.generator import (
    RECORDED_PROFILE_MEAN,
    RECORDED_PROFILE_SD,
    RECORDED_SMOOTHNESS,
    RECORDED_STATISTICS,
    baseline_profile,
    make_study,
    study_statistics,
)
from kinencode_assets import DEFAULT_STUDY

# docs/method.md §5, the original recordings: (mean, sd) over trials per class.
ORIGINAL = RECORDED_STATISTICS
COUNTS = {"baseline": 261, "CS+": 197, "CS-": 191}
# Separability with the paper's classifier protocol (random 70/30, 5 repetitions, accuracy at 0.5): allowed ranges
# around the original's 0.92, 0.64 and 0.86.
SEPARABILITY = {"cs+_vs_baseline": (0.85, 0.95), "cs+_vs_cs-": (0.55, 0.72), "cs-_vs_baseline": (0.78, 0.92)}


@pytest.fixture(scope="module")
def study():
    return read_csv(DEFAULT_STUDY)


@pytest.fixture(scope="module")
def stats(study):
    return study_statistics(study)


@pytest.mark.parametrize("cls", list(ORIGINAL))
def test_statistics_match_the_original(stats, cls):
    row = stats[cls]
    for name, (mean, sd) in ORIGINAL[cls].items():
        assert row[f"{name}_mean"] == pytest.approx(mean, rel=MEAN_TOLERANCE), f"{cls} {name} mean"
        assert row[f"{name}_sd"] == pytest.approx(sd, rel=SD_TOLERANCE), f"{cls} {name} sd"


def test_the_mean_profile_has_the_recorded_shape(study):
    # Outwards first, inwards, a small outward correction at the end; an early lift, a slow descent (§5b).
    mean, _ = baseline_profile(study)
    deviation = np.abs(mean - RECORDED_PROFILE_MEAN)
    for axis, name in enumerate("xyz"):
        worst = int(np.argmax(deviation[:, axis]))
        assert deviation[worst, axis] <= PROFILE_MEAN_TOLERANCE, (
            f"v_{name} at point {worst + 1}: {mean[worst, axis]:.3f}")
    assert np.all(mean[:4, 0] > 0) and mean[-1, 0] > 0 and mean[9, 0] < 0
    assert int(np.argmax(mean[:, 2])) + 1 in (5, 6, 7) and np.all(mean[11:19, 2] < 0)


def test_trial_to_trial_variability_is_the_recorded_one(study):
    _, sd = baseline_profile(study)
    where = RECORDED_PROFILE_SD >= PROFILE_SD_FLOOR
    ratio = sd[where] / RECORDED_PROFILE_SD[where]
    assert np.all(np.abs(ratio - 1.0) <= PROFILE_SD_TOLERANCE), f"sd ratios {np.round(ratio, 2)}"


@pytest.fixture(scope="module")
def smoothness(study):
    return embedded.smoothness(study)


@pytest.mark.parametrize("percentile", sorted(JERK_TOLERANCE))
def test_normalised_jerk_is_the_recorded_one(smoothness, percentile):
    # The recordings carry filtered tremor and marker noise: smoother than this is smoother than people are.
    recorded = dict(zip((1, 50, 99), RECORDED_SMOOTHNESS["normalised_jerk"]))[percentile]
    measured = np.percentile(smoothness["normalised_jerk"], percentile)
    assert measured == pytest.approx(recorded, rel=JERK_TOLERANCE[percentile])


@pytest.mark.parametrize("name", ["acceleration_jump", "velocity_jump"])
def test_sample_to_sample_jumps_are_the_recorded_ones(smoothness, name):
    assert np.median(smoothness[name]) == pytest.approx(RECORDED_SMOOTHNESS[name][1], rel=JUMP_TOLERANCE)


def test_speed_profiles_are_single_peaked(stats):
    for cls in ORIGINAL:
        assert stats[cls]["single_peaked"] >= 0.95


def test_counts_and_design(study):
    classes = {cls: [t for t in study if (t.metadata["phase"] == "baseline") == (cls == "baseline")
                     and (cls == "baseline" or t.metadata["condition"] == cls)] for cls in COUNTS}
    assert {cls: len(ts) for cls, ts in classes.items()} == COUNTS
    assert {t.label for t in classes["baseline"]} == {0}
    assert {t.label for t in classes["CS+"]} == {1}
    assert {t.label for t in classes["CS-"]} == {None}
    assert sorted(set(study.participants.tolist())) == [f"P{i:03d}" for i in range(6, 17)]
    assert {t.metadata["trial_number"] for t in classes["baseline"]} <= set(range(1, 25))
    assert {t.metadata["trial_number"] for t in classes["CS+"] + classes["CS-"]} <= set(range(61, 97))
    assert {t.metadata["phase"] for t in classes["CS+"]} == {"association", "extinction"}
    # The CS+ cube is the participant's feared colour, and the colours are counterbalanced.
    feared = {t.participant: t.metadata["target"] for t in classes["CS+"]}
    assert all(t.metadata["target"] == feared[t.participant] for t in classes["CS+"])
    assert all(t.metadata["target"] != feared[t.participant] for t in classes["CS-"])
    assert set(feared.values()) == {"blue", "yellow"}


def test_recordings_start_and_end_in_motion(study):
    speeds = [np.linalg.norm(t.velocity, axis=1) for t in study]
    assert all(0.024 < s[0] < 0.1 and 0.040 < s[-1] < 0.12 for s in speeds)
    # eq. (1) holds between the stored positions and velocities.
    t = study[0]
    np.testing.assert_allclose(signals.integrate(t.velocity, t.position[0], t.dt), t.position, atol=1e-12)


def test_no_two_trials_share_their_first_samples(study):
    signals.check_assumption_1(study.velocities(), 3, ids=study.ids)


def test_the_old_generator_gives_the_same_bytes_for_the_same_seed(tmp_path):
    a, b = tmp_path / "a.csv.gz", tmp_path / "b.csv.gz"
    write_csv(make_study(0), a)
    write_csv(make_study(0), b)
    assert a.read_bytes() == b.read_bytes()
    assert make_study(1).fingerprint() != make_study(0).fingerprint()


@pytest.mark.slow
def test_separabilities_match_the_original(study):
    # The paper's protocol as it is (about a minute on one thread): a faster early stopping drops CS+ vs CS-
    # below range.
    torch.set_num_threads(1)
    config = EncoderConfig()
    for contrast, (low, high) in SEPARABILITY.items():
        _, report = train_encoder(study.with_contrast(contrast), config, progress=False)
        assert low <= report.mean_accuracy <= high, f"{contrast}: {report.mean_accuracy:.3f}"
