"""ε̂ (paper Sec. III-A): the forward pass splits exactly, the first layer is affine, training is reproducible."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from kinencode.model.encoder import Encoder, EncoderConfig, accuracy_report, train_encoder
from kinencode.trials import Trial, TrialSet

FAST = EncoderConfig(max_epochs=40, patience=5, repetitions=2, seed=3)


def _bell(n: int, peak: float, rng: np.random.Generator) -> np.ndarray:
    s = np.linspace(0.0, 1.0, n)
    speed = peak * np.sin(np.pi * s) ** 2 + 0.02
    direction = np.array([-0.2, 1.0, 0.15]) + 0.02 * rng.standard_normal(3)
    return speed[:, None] * direction[None, :] / np.linalg.norm(direction)


def toy_set(n_per_class: int = 40, seed: int = 0) -> TrialSet:
    """Slow long reaches (label 0) against fast short ones (label 1): separable by duration and speed."""
    rng = np.random.default_rng(seed)
    trials = []
    for i in range(2 * n_per_class):
        label = i % 2
        n = int(rng.integers(60, 75)) if label else int(rng.integers(95, 115))
        peak = rng.normal(1.2 if label else 0.8, 0.05)
        trials.append(Trial.from_velocity(f"t{i:03d}", f"P{(i // 2) % 4}", label, 0.01, _bell(n, peak, rng)))
    return TrialSet(trials, name="toy")


@pytest.fixture(scope="module")
def trained() -> tuple[Encoder, object, TrialSet]:
    torch.set_num_threads(1)
    data = toy_set()
    enc, report = train_encoder(data, FAST, progress=False)
    return enc, report, data


def test_same_seed_same_weights_and_report(trained):
    enc, report, data = trained
    enc2, report2 = train_encoder(data, FAST, progress=False)
    for k, v in enc.state_dict().items():
        np.testing.assert_array_equal(v, enc2.state_dict()[k])
    assert report == report2


def test_the_repetitions_give_the_same_network_on_one_process_and_on_two(trained, monkeypatch):
    """Issue 33: the repetitions train side by side, one process per core, and no result depends on how many."""
    enc, report, data = trained  # trained with the default worker count (two repetitions: two processes)
    monkeypatch.setenv("KINENCODE_WORKERS", "1")
    enc1, report1 = train_encoder(data, FAST, progress=False)
    for k, v in enc.state_dict().items():
        np.testing.assert_array_equal(v, enc1.state_dict()[k])
    assert report == report1


def test_split_forward_pass_equals_predict(trained):
    enc, _, data = trained
    v = data.velocities()
    np.testing.assert_allclose(enc.from_first_layer(enc.first_layer(enc.features(v))), enc.predict(v), rtol=0,
                               atol=1e-12)
    single = enc.predict(data[0].velocity)
    assert isinstance(single, float)
    assert single == pytest.approx(enc.predict(v[:1])[0], abs=1e-12)


def test_first_layer_is_affine(trained):
    enc, _, data = trained
    f = enc.features(data.velocities())
    f1, f2 = f[:10], f[10:20]
    for c in (0.0, 0.3, 0.77, 1.0):
        np.testing.assert_allclose(enc.first_layer(c * f1 + (1 - c) * f2),
                                   c * enc.first_layer(f1) + (1 - c) * enc.first_layer(f2), atol=1e-9)


def test_features_are_60_resampled_values(trained):
    enc, _, data = trained
    f = enc.features(data.velocities())
    assert f.shape == (len(data), 60)
    # Axis by axis: the first 20 are x, the next 20 y; resampling over the own duration keeps both ends.
    v0 = data[0].velocity
    assert f[0, 0] == pytest.approx(v0[0, 0])
    assert f[0, 19] == pytest.approx(v0[-1, 0])
    assert f[0, 20] == pytest.approx(v0[0, 1])


def test_separable_toy_set_is_classified(trained):
    enc, report, data = trained
    assert report.accuracy_encoding >= 0.95 and report.accuracy_not_encoding >= 0.95
    scores = accuracy_report(enc, data)
    assert scores["accuracy_encoding"] >= 0.95 and scores["accuracy_not_encoding"] >= 0.95
    assert scores["undecided_rate"] <= 0.2
    assert report.n_train + report.n_validation == len(data)
    assert not set(report.train_ids) & set(report.validation_ids)
    assert len(report.repetitions) == FAST.repetitions
    assert len(report.train_loss) == len(report.val_loss) >= 1


def test_state_dict_round_trip_predicts_the_same(trained):
    enc, _, data = trained
    d = {k: v.copy() for k, v in enc.state_dict().items()}
    again = Encoder.from_state_dict(d, enc.config)
    v = data.velocities()
    np.testing.assert_array_equal(again.predict(v), enc.predict(v))
    d["first.bias"] = d["first.bias"][:10]
    with pytest.raises(ValueError, match="first.bias"):
        Encoder.from_state_dict(d, enc.config)


def test_one_class_set_is_refused():
    data = toy_set()
    only_fear = data.subset(data.labels == 1, name="fear only")
    with pytest.raises(ValueError, match=r"fear only.*only class 1"):
        train_encoder(only_fear, FAST, progress=False)


def test_by_participant_split_holds_out_whole_people():
    torch.set_num_threads(1)
    data = toy_set()
    _, report = train_encoder(data, EncoderConfig(max_epochs=5, patience=2, repetitions=1, split="participant"),
                              progress=False)
    people = {t.id: t.participant for t in data}
    assert not {people[i] for i in report.train_ids} & {people[i] for i in report.validation_ids}
