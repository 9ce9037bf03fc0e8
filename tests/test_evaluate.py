"""The paper's validation: the report's schema, its definitions, and determinism."""

import json

import numpy as np
import pytest

from kinencode import signals
from kinencode.alter.alteration import DELTA_POS
from kinencode.alter.registry import alter
from kinencode.model.evaluate import evaluate, format_report


def test_report_follows_the_design_schema(toy_bundle, toy_study):
    r = evaluate(toy_bundle, toy_study, progress=False)
    assert set(r["dataset"]) >= {"n_train", "n_validation", "contrast"}
    assert set(r["classifier"]) == {"accuracy_encoding", "accuracy_not_encoding", "clipped_accuracy_encoding",
                                    "clipped_accuracy_not_encoding", "undecided_rate"}
    # Without correctors, the methods needing one are left out (not borrowed, not failed).
    assert set(r["methods"]) == {"offline_exact", "offline_table", "offline_retimed", "online", "online_smooth"}
    for m in r["methods"].values():
        assert set(m) == {"success_rate", "success_rate_clipped", "final_position_rate", "plausible_rate", "usable_rate",
                          "mean_final_distance_m", "mean_c", "n"}
        assert all(0.0 <= m[k] <= 1.0 for k in ("success_rate", "success_rate_clipped", "final_position_rate",
                                                 "plausible_rate", "usable_rate", "mean_c"))
        assert m["success_rate_clipped"] <= m["success_rate"]
        assert m["usable_rate"] <= min(m["success_rate"], m["final_position_rate"], m["plausible_rate"])
    assert "offline_exact" in format_report(r) and "usable" in format_report(r)


def test_usable_is_encodes_and_ends_and_plausible_at_once(toy_bundle, toy_study):
    """usable_rate counts the trials meeting all three, with ranges from every trial of the study."""
    from kinencode.model.evaluate import plausible, validation_trials
    from kinencode.model.plausibility import HumanRanges

    r = evaluate(toy_bundle, toy_study, progress=False, methods=("online", "online_smooth"))
    ranges = HumanRanges.from_trials(toy_study)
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
    """Problem (8) scanned literally, one classifier call per c from 1 down (the reference implementation's rule):
    the first c with ε̂ ≥ 0.9, else the first with ε̂ ≥ 0.9 × ε̂(v_r); signals zero-padded to the longer one."""
    h = max(len(v_h), len(v_r))
    v_h = np.concatenate([v_h, np.zeros((h - len(v_h), 3))])
    v_r = np.concatenate([v_r, np.zeros((h - len(v_r), 3))])
    grid = np.linspace(0.0, 1.0, 50)
    eps = {c: float(encoder.predict((c * v_h + (1 - c) * v_r)[None])[0]) for c in grid[::-1]}
    for bar in (0.9, 0.9 * eps[grid[0]]):
        for c in grid[::-1]:
            if eps[c] >= bar:
                return float(c), eps[c]
    raise AssertionError("unreachable: c = 0 meets 0.9 × the pure reference's own score")


def test_offline_exact_is_the_blend_at_the_best_c(toy_bundle, toy_study):
    trial = next(t for t in toy_study if t.label == 0)
    a = alter(toy_bundle, trial, "offline_exact")
    ne, en = toy_bundle.sets(1)
    h = toy_bundle.horizon
    v_h = toy_bundle.pad(trial.velocity)
    j, _ = signals.proj(v_h, en)
    c, eps = _literal_best_c(toy_bundle.encoder, trial.velocity, en[j])
    assert a.c[0] == pytest.approx(c, abs=1e-12) and a.eps == pytest.approx(eps, abs=1e-6)
    # The final position is judged at H = max(len v_h, len v_r), from the person's start.
    horizon = max(trial.n_samples, int(signals.signal_length(en[j])))
    assert len(a.velocity) == horizon
    p_a = trial.position[0] + trial.dt * np.sum(a.velocity[:-1], axis=0)
    p_h = trial.position[0] + trial.dt * np.sum(a.human_velocity[:-1], axis=0)
    assert a.final_distance == pytest.approx(np.linalg.norm(p_a - p_h))
    assert a.distance_to_human == pytest.approx(abs(1 - c) * signals.dist(a.human_velocity, a.reference_velocity))
    assert DELTA_POS == 0.020


def test_unknown_method_and_missing_corrector_are_clear(toy_bundle, toy_study):
    with pytest.raises(ValueError, match="unknown method 'magic'"):
        alter(toy_bundle, toy_study[0], "magic")
    for method in ("online_corrector", "online_smooth_corrector"):
        with pytest.raises(ValueError, match=f"{method} needs a corrector trained for e_des=1"):
            alter(toy_bundle, toy_study[0], method)
