"""Shared fixtures: a small two-class study of reaches, an encoder and a bundle trained on it (real training, kept
short), its sets and w̃ table; ``pair``, the embedded bundle and study; :func:`stream`, a human movement pushed
through an alterer; and :func:`require`, the one way a test says what it needs from the machine."""

from __future__ import annotations

import os
from pathlib import Path

if os.environ.get("PYTEST_XDIST_WORKER"):
    # One thread per worker (make test runs one worker per core): BLAS's, OpenMP's and torch's pools in every worker
    # otherwise take every core each, and the workers slow each other down (the fit round trip of test_synth_model
    # ran 4.8x slower on 2 cores with 2 workers). Set before numpy and torch load; the command-line tests' child
    # processes inherit it.
    for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(_var, "1")

import numpy as np
import pytest

from kinencode import Trial, TrialSet

IN_CI = os.environ.get("CI", "").lower() == "true"
"""Under CI every test must run: a missing recording, browser or tool is a failure there, not a skip."""

HANG_S = 900.0
"""The cap on a wait for background work that signals its end (an event, a condition, a future): long enough that
only a hang reaches it on a loaded machine; a test never waits a fixed time instead."""

_REPO = Path(__file__).resolve().parents[1]
SHARED_DATA = next((d for d in (_REPO.parent / "shared" / "data", Path("/work/shared/data")) if d.is_dir()),
                   _REPO.parent / "shared" / "data")
"""The shared real recordings (../shared/data beside the repository, else /work/shared/data)."""


def require(condition: bool, reason: str) -> None:
    """Go on if ``condition`` holds; else skip the calling test with ``reason``, or fail it under CI=true."""
    if condition:
        return
    if IN_CI:
        pytest.fail(f"{reason} (CI=true: this test must run, not skip)", pytrace=False)
    pytest.skip(reason)


def reach(rng: np.random.Generator, n: int, peak: float, dt: float = 0.01) -> np.ndarray:
    """A bell-shaped (minimum-jerk) reach of n samples whose speed peaks near ``peak`` [m/s], forward and up."""
    s = np.linspace(0, 1, n)
    profile = 30 * s**2 * (1 - s) ** 2
    direction = np.array([-0.18, 0.97, 0.14]) + rng.normal(scale=0.03, size=3)
    v = profile[:, None] * direction * peak / 1.875
    v += rng.normal(scale=0.004, size=v.shape)
    return v


@pytest.fixture(scope="session")
def toy_study() -> TrialSet:
    """60 reaches: class 1 faster and a little shorter than class 0, durations overlapping, 4 participants."""
    rng = np.random.default_rng(7)
    trials = []
    for i in range(60):
        label = i % 2
        n = int(rng.integers(60, 95)) if label else int(rng.integers(70, 105))
        peak = rng.normal(1.1, 0.08) if label else rng.normal(0.85, 0.08)
        trials.append(Trial.from_velocity(f"T{i:02d}", f"P{i % 4}", label, 0.01, reach(rng, n, peak), (0.0, 0.0, 0.05),
                                          phase="baseline" if label == 0 else "association",
                                          condition="" if label == 0 else "CS+"))
    return TrialSet(trials, name="toy")


@pytest.fixture(scope="session")
def toy_encoder(toy_study):
    from kinencode.model.encoder import EncoderConfig, train_encoder

    enc, report = train_encoder(toy_study, EncoderConfig(repetitions=1, max_epochs=80, patience=10, seed=1),
                                progress=False)
    return enc


@pytest.fixture(scope="session")
def toy_bundle(toy_study):
    """A real bundle (ε̂ + both tables) trained on the toy study, without the corrector or a stored ranking."""
    from kinencode.model.encoder import EncoderConfig
    from kinencode.model.train import train_bundle

    bundle, _ = train_bundle(toy_study, encoder_config=EncoderConfig(repetitions=1, max_epochs=80, patience=10, seed=1),
                             progress=False, control=False, rank=False)
    return bundle


@pytest.fixture(scope="session")
def toy_sets(toy_study, toy_encoder):
    """(D_¬e, D_e, w̃ table) of the toy study for e_des = 1, padded to 120 samples."""
    from kinencode.model import blending

    v = toy_study.velocities(120)
    lab = toy_study.labels
    ne, en = v[lab == 0], v[lab == 1]
    return ne, en, blending.w_table(toy_encoder, ne, en, progress=False)


@pytest.fixture(scope="module")
def pair():
    """(bundle, study): the embedded ones (assets/); without the embedded bundle, the dev pair named by
    KINENCODE_TEST_STUDY and KINENCODE_TEST_BUNDLE, else the test is skipped (failed under CI=true)."""
    study_path, bundle_path = _REPO / "assets" / "study.csv.gz", _REPO / "assets" / "bundle"
    if not (bundle_path / "manifest.json").is_file():
        study_path = Path(os.environ.get("KINENCODE_TEST_STUDY", "/nonexistent"))
        bundle_path = Path(os.environ.get("KINENCODE_TEST_BUNDLE", "/nonexistent"))
        require(study_path.is_file() and (bundle_path / "manifest.json").is_file(),
                "the embedded bundle (assets/bundle) is absent and no KINENCODE_TEST_STUDY/_BUNDLE dev pair is set")
    from kinencode.io import read
    from kinencode.model.bundle import load_bundle

    return load_bundle(bundle_path), read(study_path)


def stream(kind, sets, velocity: np.ndarray, n: int | None = None, **options):
    """Push a human velocity, zero-padded or cut to ``n`` samples (default: its length), through a fresh alterer
    ``kind(table, D_¬e, D_e, dt=0.01, **options)`` on ``sets`` = (D_¬e, D_e, table); (outputs (n, 3), the alterer)."""
    ne, en, table = sets
    a = kind(table, ne, en, dt=0.01, **options)
    n = len(velocity) if n is None else n
    padded = np.zeros((n, 3))
    padded[: min(n, len(velocity))] = velocity[:n]
    return np.array([a.push(x) for x in padded]), a


def pytest_collection_modifyitems(config, items):
    """The files that hold a slow test (training) run first, the others in their order: with one file per worker
    (``make test``), a long file started last is what every other worker ends up waiting for."""
    slow_files = {item.path for item in items if item.get_closest_marker("slow")}
    items.sort(key=lambda item: item.path not in slow_files)
