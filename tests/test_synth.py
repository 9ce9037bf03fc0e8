"""The synthetic study matches the original's design and aggregate figures (PAPER_NOTES §5) and is reproducible."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from kinencode import signals
from kinencode.encoder import EncoderConfig, train_encoder
from kinencode.io.tidy_csv import read_csv, write_csv
from kinencode.synth import make_study, study_statistics
from kinencode_assets import DEFAULT_STUDY

# PAPER_NOTES §5, the original recordings: (mean, sd) over trials per class.
ORIGINAL = {
    "baseline": {"samples": (98.9, 20.3), "peak_speed": (942, 175), "peak_time": (0.44, 0.07), "net_x": (-70, 20),
                 "net_y": (384, 20), "net_z": (54, 17), "highest_z": (88, 32)},
    "CS+": {"samples": (91.5, 26.7), "peak_speed": (1016, 199), "peak_time": (0.44, 0.06), "net_x": (-71, 17),
            "net_y": (392, 19), "net_z": (62, 19), "highest_z": (84, 34)},
    "CS-": {"samples": (88.6, 18.4), "peak_speed": (1006, 174), "peak_time": (0.45, 0.06), "net_x": (-76, 16),
            "net_y": (390, 19), "net_z": (59, 18), "highest_z": (85, 34)},
}
MEAN_TOLERANCE = 0.15
SD_TOLERANCE = 0.30
COUNTS = {"baseline": 261, "CS+": 197, "CS-": 191}
# Separability with the paper's classifier protocol (random 70/30, 5 repetitions, accuracy at 0.5): allowed ranges
# around the original's 0.92, 0.64 and 0.86.
SEPARABILITY = {"cs+_vs_baseline": (0.85, 0.95), "cs+_vs_cs-": (0.55, 0.72), "cs-_vs_baseline": (0.78, 0.92)}


@pytest.fixture(scope="module")
def study():
    return make_study(0)


@pytest.fixture(scope="module")
def stats(study):
    return study_statistics(study)


@pytest.mark.parametrize("cls", list(ORIGINAL))
def test_statistics_match_the_original(stats, cls):
    row = stats[cls]
    for name, (mean, sd) in ORIGINAL[cls].items():
        assert row[f"{name}_mean"] == pytest.approx(mean, rel=MEAN_TOLERANCE), f"{cls} {name} mean"
        assert row[f"{name}_sd"] == pytest.approx(sd, rel=SD_TOLERANCE), f"{cls} {name} sd"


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


def test_same_seed_same_bytes(tmp_path):
    a, b = tmp_path / "a.csv.gz", tmp_path / "b.csv.gz"
    write_csv(make_study(0), a)
    write_csv(make_study(0), b)
    assert a.read_bytes() == b.read_bytes()
    assert make_study(1).fingerprint() != make_study(0).fingerprint()


def test_embedded_study_is_make_study_0(study):
    assert read_csv(DEFAULT_STUDY).fingerprint() == study.fingerprint()


@pytest.mark.slow
def test_separabilities_match_the_original(study):
    # The paper's protocol as it is (about a minute on one thread): a faster early stopping drops CS+ vs CS- below range.
    torch.set_num_threads(1)
    config = EncoderConfig()
    for contrast, (low, high) in SEPARABILITY.items():
        _, report = train_encoder(study.with_contrast(contrast), config, progress=False)
        assert low <= report.mean_accuracy <= high, f"{contrast}: {report.mean_accuracy:.3f}"
