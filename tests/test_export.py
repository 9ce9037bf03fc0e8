"""Export helpers: the original movement as a control stimulus, in the same form as an altered one."""

from __future__ import annotations

import hashlib

import numpy as np

from kinencode.alter.alteration import original_trial
from kinencode.io import read_csv, write_csv
from kinencode.io.atomic import sha256


def test_original_trial_keeps_the_samples_with_c_one_and_eps_so_far(toy_study, toy_encoder, tmp_path):
    trial = toy_study[0]
    stim, extras = original_trial(trial, toy_encoder)
    assert stim.id == f"{trial.id}_original" and stim.label is None
    assert stim.metadata["method"] == "original" and stim.metadata["source_trial"] == trial.id
    np.testing.assert_array_equal(stim.velocity, trial.velocity)
    np.testing.assert_array_equal(extras["c"], np.ones(trial.n_samples))
    # ε̂(t) at the last sample is ε̂ of the whole movement.
    assert abs(extras["eps"][-1] - float(toy_encoder.predict(trial.velocity))) < 1e-9
    path = write_csv([stim], tmp_path / "o.csv", extras={stim.id: extras})
    back = read_csv(path)[0]
    np.testing.assert_array_equal(back.position, trial.position)
    np.testing.assert_array_equal(back.velocity, trial.velocity)


def test_sha256_is_the_files_digest(tmp_path):
    p = tmp_path / "x.bin"
    p.write_bytes(b"kinencode" * 1000)
    assert sha256(p) == hashlib.sha256(b"kinencode" * 1000).hexdigest()
