"""The paper's validation: the report's schema, its definitions, and determinism."""

import json

import numpy as np
import pytest

from kinencode import signals
from kinencode.alter.alteration import DELTA_POS
from kinencode.alter.registry import alter
from kinencode.model.evaluate import evaluate, format_markdown, format_report
from kinencode.model.plausibility import CHECKS


def test_report_follows_the_design_schema(toy_bundle, toy_study):
    r = evaluate(toy_bundle, toy_study, progress=False)
    assert set(r["dataset"]) >= {"n_train", "n_validation", "contrast", "split", "n_select", "n_test"}
    assert r["dataset"]["split"] == "test"
    # Each toy participant moves in one class only: no one's altered movement can be told from their own recorded
    # encoding movements, so the identity-balanced judge says NaN rather than compare different people.
    assert np.isnan(r["unaltered"]["discriminability"])
    assert np.isnan(r["recorded"]["judge_encodes"]) and r["recorded"]["n"] == 0
    assert 0.0 <= r["unaltered"]["judge_encodes"] <= 1.0
    assert np.isnan(r["identity_baseline"])  # split by trial: every toy participant is tested, no "other people"
    base = r["baseline"]["reference_retimed"]
    assert base["mean_c"] == 0.0 and 0.0 <= base["usable_rate"] <= 1.0
    assert set(r["classifier"]) == {"accuracy_encoding", "accuracy_not_encoding", "clipped_accuracy_encoding",
                                    "clipped_accuracy_not_encoding", "undecided_rate"}
    # Without correctors, the methods needing one are left out (not borrowed, not failed).
    assert set(r["methods"]) == {"offline_exact", "offline_table", "offline_retimed", "online", "online_smooth",
                                 "person_shift"}
    for m in r["methods"].values():
        rates = ("success_rate", "success_rate_clipped", "final_position_rate", "plausible_rate", "usable_rate")
        assert set(m) == {*rates, *(f"{k}_ci" for k in rates), "usable_interval", "mean_final_distance_m", "mean_c",
                          "n", "discriminability", "discriminability_ci", "discriminability_p",
                          "discriminability_chance",
                          "judge_encodes", "judge_encodes_uncentred", "failing_checks", "steps"}
        for low, high in (m["usable_interval"], m["usable_rate_ci"]):
            assert 0.0 <= low <= m["usable_rate"] <= high <= 1.0
        assert np.isnan(m["discriminability"]) and np.isnan(m["discriminability_p"])
        assert 0.0 <= m["judge_encodes"] <= 1.0
        assert set(m["failing_checks"]) == set(CHECKS)
        assert all(0.0 <= m[k] <= 1.0 for k in ("success_rate", "success_rate_clipped", "final_position_rate",
                                                 "plausible_rate", "usable_rate", "mean_c"))
        assert m["success_rate_clipped"] <= m["success_rate"]
        assert m["usable_rate"] <= min(m["success_rate"], m["final_position_rate"], m["plausible_rate"])
    assert "offline_exact" in format_report(r) and "usable" in format_report(r)
    table = format_markdown(r)
    retimed = r["methods"]["offline_retimed"]
    low, high = retimed["usable_rate_ci"]
    assert f"| **{retimed['usable_rate']:.3f}** ({low:.2f}–{high:.2f}) |" in table and "unaltered" in table


def test_usable_is_encodes_and_ends_and_plausible_at_once(toy_bundle, toy_study):
    """usable_rate counts the trials meeting all three, with ranges from the study's trials outside the test split
    (the toy study is split by trial: its test trials are what is held out)."""
    from kinencode.model.evaluate import plausible, validation_trials
    from kinencode.model.plausibility import HumanRanges

    r = evaluate(toy_bundle, toy_study, progress=False, methods=("online", "online_smooth"))
    test = set(toy_bundle.validation_ids)
    ranges = HumanRanges.from_trials(toy_study.subset([i for i, t in enumerate(toy_study) if t.id not in test]))
    trials, _ = validation_trials(toy_bundle, toy_study)
    for method in ("online", "online_smooth"):
        alts = [alter(toy_bundle, t, method) for t in trials]
        ok = [plausible(a, ranges) for a in alts]
        usable = [a.success and a.ends_on_object and p for a, p in zip(alts, ok)]
        assert r["methods"][method]["plausible_rate"] == pytest.approx(np.mean(ok))
        assert r["methods"][method]["usable_rate"] == pytest.approx(np.mean(usable))


def test_the_same_run_twice_gives_the_same_json(toy_bundle, toy_study):
    a = json.dumps(evaluate(toy_bundle, toy_study, progress=False), sort_keys=True)
    b = json.dumps(evaluate(toy_bundle, toy_study, progress=False), sort_keys=True)
    assert a == b


def test_only_held_out_trials_that_do_not_encode_are_altered(toy_bundle, toy_study):
    r = evaluate(toy_bundle, toy_study, progress=False, methods=("online",))
    held = set(toy_bundle.validation_ids)
    n = sum(1 for t in toy_study if t.id in held and t.label == 0)
    assert r["dataset"]["held_out"] and r["methods"]["online"]["n"] == n > 0


def _literal_best_c(encoder, v_h: np.ndarray, v_r: np.ndarray) -> tuple[float, float]:
    """Problem (8) scanned literally on the normalised-time blend, one classifier call per c from 1 down: the first
    c with ε̂ ≥ 0.9, else the first with ε̂ ≥ 0.9 × ε̂(v_r)."""
    grid = np.linspace(0.0, 1.0, 50)
    eps = {}
    for c in grid[::-1]:
        n = max(2, int(np.rint(c * len(v_h) + (1 - c) * len(v_r))))
        a, b = (signals.resample(x, n, kind="cubic") for x in (v_h, v_r))
        eps[c] = float(encoder.predict((c * a + (1 - c) * b)[None])[0])
    for bar in (0.9, 0.9 * eps[grid[0]]):
        for c in grid[::-1]:
            if eps[c] >= bar:
                return float(c), eps[c]
    raise AssertionError("unreachable: c = 0 meets 0.9 × the pure reference's own score")


def test_offline_exact_is_the_normalised_time_blend_at_the_best_c(toy_bundle, toy_study):
    trial = next(t for t in toy_study if t.label == 0)
    a = alter(toy_bundle, trial, "offline_exact")
    ne, en = toy_bundle.sets(1)
    v_h = toy_bundle.pad(trial.velocity)
    j, _ = signals.proj(v_h, en)
    v_r = en[j, : int(signals.signal_length(en[j]))]
    c, eps = _literal_best_c(toy_bundle.encoder, trial.velocity, v_r)
    assert a.c[0] == pytest.approx(c, abs=1e-12) and a.eps == pytest.approx(eps, abs=1e-6)
    # Both signals end together: the blend lasts round(c·L_h + (1−c)·L_r) samples, within the horizon.
    n = max(2, int(np.rint(c * trial.n_samples + (1 - c) * len(v_r))))
    assert int(signals.signal_length(a.velocity)) == n
    horizon = max(trial.n_samples, len(v_r))
    assert len(a.velocity) == horizon
    p_a = trial.position[0] + trial.dt * np.sum(a.velocity[:-1], axis=0)
    p_h = trial.position[0] + trial.dt * np.sum(a.human_velocity[:-1], axis=0)
    assert a.final_distance == pytest.approx(np.linalg.norm(p_a - p_h))
    # Lemma 1 on the normalised time axis: dist(ṽ_h, ṽ_a) = |1 − c|·dist(ṽ_h, ṽ_r).
    h_n, r_n = (signals.resample(x, n, kind="cubic") for x in (trial.velocity, v_r))
    assert signals.dist(h_n, a.velocity[:n]) == pytest.approx(abs(1 - c) * signals.dist(h_n, r_n))
    assert DELTA_POS == 0.020


def test_unknown_method_and_missing_corrector_are_clear(toy_bundle, toy_study):
    with pytest.raises(ValueError, match="unknown method 'magic'"):
        alter(toy_bundle, toy_study[0], "magic")
    for method in ("online_corrector", "online_smooth_corrector"):
        with pytest.raises(ValueError, match=f"{method} needs a corrector trained for e_des=1"):
            alter(toy_bundle, toy_study[0], method)


@pytest.mark.parametrize("usable, n", [(0, 36), (45, 47), (47, 47), (17, 36)])
def test_the_usable_interval_is_wilsons(usable, n):
    """The 95 % interval of a usable rate is Wilson's score interval, written out here from its formula."""
    from kinencode.model.evaluate import usable_interval

    z, p = 1.959963984540054, usable / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    assert usable_interval(usable, n) == pytest.approx([centre - half, centre + half], abs=1e-12)
