"""The bundle's correctors trained side by side (kinencode/corrector/jobs.py, issue 33): the same seed gives the same
correctors float for float on one process and on two; the manifest keeps each stage's seconds; bundles from before
the timings still load."""

from __future__ import annotations

import json

import numpy as np
import pytest

from kinencode.corrector import CorrectorConfig
from kinencode.model.bundle import load_bundle, save_bundle
from kinencode.model.encoder import EncoderConfig
from kinencode.model.train import STAGES, train_bundle

_CFG = CorrectorConfig(episodes=48, select_every=16, n_envs=16, learning_starts=64, batch_size=64, seed=3)


def _train(study, workers):
    bundle, _ = train_bundle(study, encoder_config=EncoderConfig(repetitions=1, max_epochs=40, patience=5, seed=1),
                             progress=False, control=False, corrector=_CFG, smooth_corrector=_CFG, rank=False,
                             workers=workers)
    return bundle


def _weights(policy) -> list[bytes]:
    return [a.tobytes() for w, b in policy.weights for a in (w, b)]


@pytest.fixture(scope="module")
def one_and_two(toy_study):
    return _train(toy_study, 1), _train(toy_study, 2)


def test_the_same_seed_gives_the_same_correctors_on_one_process_and_on_two(one_and_two):
    one, two = one_and_two
    for scheme, e in (("paper", 1), ("smooth", 1), ("smooth", 0)):
        assert _weights(one.correctors[scheme][e]) == _weights(two.correctors[scheme][e]), (scheme, e)
    assert one.corrector_history.returns == two.corrector_history.returns
    assert one.corrector_history.evaluations == two.corrector_history.evaluations
    for e in (1, 0):
        assert one.smooth_histories[e].evaluations == two.smooth_histories[e].evaluations
    drop = ("seconds", "seconds_to_sigma", "seconds_to_target")
    for key in ("corrector", "smooth_corrector"):
        a, b = one.manifest["metrics"][key], two.manifest["metrics"][key]
        if key == "smooth_corrector":
            a, b = a["1"], b["1"]
        assert {k: v for k, v in a.items() if k not in drop} == {k: v for k, v in b.items() if k not in drop}
    # and the three correctors are three different networks: nothing was handed to the wrong slot
    assert len({_weights(one.correctors[s][e])[0] for s, e in (("paper", 1), ("smooth", 1), ("smooth", 0))}) == 3


def test_the_manifest_keeps_each_stages_seconds_and_a_bundle_without_them_loads(one_and_two, tmp_path):
    bundle = one_and_two[1]
    timings = bundle.timings
    # control=False, rank=False: neither the control encoder nor the ranking
    assert list(timings) == ["encoder", "tables", "candidate count", "correctors", "total"]
    assert all(v >= 0 for v in timings.values()) and timings["correctors"] > 0
    # nothing overlaps here: the stages add up to the total
    one_after_another = ("encoder", "tables", "candidate count", "correctors")
    assert sum(timings[k] for k in one_after_another) == pytest.approx(timings["total"], abs=0.05)
    path = save_bundle(bundle, tmp_path / "b")
    assert load_bundle(path).timings == timings
    manifest = json.loads((path / "manifest.json").read_text())
    del manifest["timings"]  # a bundle trained before issue 33
    (path / "manifest.json").write_text(json.dumps(manifest))
    old = load_bundle(path)
    assert old.timings == {}
    np.testing.assert_array_equal(old.correctors["paper"][1].weights[0][0], bundle.correctors["paper"][1].weights[0][0])


def test_a_failing_corrector_is_named(toy_study):
    from kinencode.errors import InputError

    bad = CorrectorConfig(episodes=16, k_out=5)  # no step after T0 = 10: the environment refuses it
    with pytest.raises(InputError, match="^paper corrector e_des=1: k_out = 5 leaves no step after T0"):
        train_bundle(toy_study, encoder_config=EncoderConfig(repetitions=1, max_epochs=5, patience=2, seed=1),
                     progress=False, control=False, corrector=bad, smooth_corrector=_CFG, rank=False, workers=2)


def test_train_prints_one_line_per_stage_with_its_seconds(toy_study, tmp_path, capsys):
    import re

    from kinencode import io
    from kinencode.cli.main import entrypoint

    data = tmp_path / "toy.csv"
    io.write(toy_study, data)
    entrypoint(["train", "--data", str(data), "--out", str(tmp_path / "b"), "--no-corrector", "--no-ranking"])
    lines = capsys.readouterr().out.splitlines()
    timed = dict(re.fullmatch(r"(.+?):\s+([0-9.]+) s", line).groups() for line in lines if line.endswith(" s"))
    manifest = json.loads((tmp_path / "b" / "manifest.json").read_text())
    stages = [s for s in STAGES if s in manifest["timings"]]
    assert stages == ["encoder", "tables", "candidate count", "control encoder"]  # no corrector, no ranking asked
    assert list(timed) == stages + ["save", "total"]
    for stage in stages:
        assert float(timed[stage]) == pytest.approx(manifest["timings"][stage], abs=0.051)
    assert float(timed["total"]) >= manifest["timings"]["total"] - 0.051


def _close(got, expected, where="payload") -> None:
    """Equal, floats to 1e-9 relative (NaN equal to NaN)."""
    if isinstance(expected, float):
        assert isinstance(got, float) and (got == expected or np.isclose(got, expected, rtol=1e-9, atol=1e-12)
                                           or (np.isnan(got) and np.isnan(expected))), f"{where}: {got} != {expected}"
    elif isinstance(expected, dict):
        assert list(got) == list(expected), f"{where}: keys {list(got)} != {list(expected)}"
        for k in expected:
            _close(got[k], expected[k], f"{where}.{k}")
    elif isinstance(expected, list):
        assert len(got) == len(expected), f"{where}: {len(got)} items != {len(expected)}"
        for k, (g, e) in enumerate(zip(got, expected)):
            _close(g, e, f"{where}[{k}]")
    else:
        assert got == expected, f"{where}: {got!r} != {expected!r}"


def test_the_ranking_that_overlaps_the_correctors_is_the_finished_bundles(toy_study):
    """The control encoder and the offline methods' ranking run while the correctors train (issue 33): the bundle's
    ranking is the one computed afterwards from the finished bundle in this process."""
    from kinencode.stimuli.rank import precompute

    config = EncoderConfig(repetitions=2, max_epochs=40, patience=5, seed=1)
    side_by_side, _ = train_bundle(toy_study, encoder_config=config, progress=False, control=True, corrector=_CFG,
                                   smooth_corrector=_CFG, rank=True, workers=2)
    timings = side_by_side.timings
    assert {"control encoder", "offline ranking", "correctors", "ranking"} <= set(timings)
    assert timings["offline ranking"] <= timings["total"] and timings["control encoder"] <= timings["total"]
    again = precompute(side_by_side, toy_study, progress=False, workers=1)
    for key in ("summaries", "rankings"):
        _close(side_by_side.stored[key], again[key], key)
    assert set(again["rankings"]["1"]) > {m for m in again["rankings"]["1"] if m.startswith("offline")}  # online too
