"""The goal-directed smooth stream (kinencode.alter.goal) and its judge (kinencode.alter.goal_eval): causal, the
reference and its rate chosen at T0 to end at the goal, c = 0 is the retimed reference alone, goals learned only
from earlier trials, every sample judged."""

import numpy as np
import pytest
from conftest import stream

from kinencode import Trial
from kinencode.alter.goal import RATES, GoalAlterer, GoalConfig, retimed_references
from kinencode.alter.goal_eval import endpoint, judge, learned_goals, run_goal
from kinencode.alter.retime import retime
from kinencode.alter.smooth import ramp, rest_plan
from kinencode.errors import InputError
from kinencode.model.plausibility import HumanRanges


@pytest.fixture(scope="module")
def setup(toy_sets):
    return toy_sets


def _stream(setup, velocity, goal, n=160, config=GoalConfig()):
    return stream(GoalAlterer, setup, velocity, n, goal=goal, p_start=np.zeros(3), goal_config=config)


def test_the_stream_uses_no_future_sample(setup, toy_study):
    person = toy_study[0].velocity
    goal = person.sum(axis=0) * 0.01
    out, _ = _stream(setup, person, goal)
    for t in (5, 10, 31, 60):
        changed = person.copy()
        changed[t:] += np.random.default_rng(t).normal(scale=0.3, size=changed[t:].shape)
        other, _ = _stream(setup, changed, goal)
        np.testing.assert_array_equal(other[:t], out[:t])
        if t < 10:  # the pass-through shows the change at once: the comparison above is not vacuous
            assert not np.allclose(other[t:], out[t:])


def test_before_t0_the_output_is_the_person_and_the_goal_acts_from_t0_on(setup, toy_study):
    person = toy_study[0].velocity
    goal = person.sum(axis=0) * 0.01
    out, a = _stream(setup, person, goal)
    t0 = a.config.t0
    np.testing.assert_array_equal(out[:t0], person[:t0])
    elsewhere, _ = _stream(setup, person, goal + np.array([0.05, -0.04, 0.0]))
    np.testing.assert_array_equal(elsewhere[:t0], out[:t0])
    assert not np.allclose(elsewhere[t0:], out[t0:])


def test_the_reference_and_its_rate_are_chosen_at_t0_to_end_at_the_goal(setup, toy_study):
    ne, en, _ = setup
    person = toy_study[0].velocity
    goal = person.sum(axis=0) * 0.01
    config = GoalConfig(tolerance=0.0)
    _, a = _stream(setup, person, goal, config=config)
    t0 = a.config.t0
    _, d, _, _ = retimed_references(en, 0.01, ne.shape[1])
    still_to_go = goal - person[:t0].sum(axis=0) * 0.01
    miss = np.linalg.norm(d[:, :, t0] - still_to_go, axis=-1)
    # tolerance 0 (no ranges given, every reference allowed): the pair whose displacement from T0 on is nearest.
    assert (a.reference, a.rate_index) == np.unravel_index(np.argmin(miss), miss.shape)
    # With a tolerance, the pair nearest to the person's first T0 samples among those within it.
    loose = GoalConfig(tolerance=0.03)
    _, b = _stream(setup, person, goal, config=loose)
    assert miss[b.reference, b.rate_index] <= 0.03


def test_c_zero_is_the_retimed_reference_alone_after_the_ramp(setup, toy_study):
    ne, en, _ = setup
    person = toy_study[1].velocity
    out, a = _stream(setup, person, person.sum(axis=0) * 0.01, config=GoalConfig(c=0.0, late_gain=0.0))
    v, _, _, _ = retimed_references(en, 0.01, ne.shape[1])
    after = a.config.t0 + a.config.delta_t
    n = min(len(out), v.shape[2])
    np.testing.assert_allclose(out[after:n], v[a.reference, a.rate_index, after:n], atol=1e-15)


def test_the_first_ramp_leaves_the_person_over_first_ramp_delta_t(setup, toy_study):
    person = toy_study[1].velocity
    _, a = _stream(setup, person, person.sum(axis=0) * 0.01, config=GoalConfig(c=0.0, late_gain=0.0, first_ramp=2))
    t0, length = a.config.t0, 2 * a.config.delta_t
    expected = [ramp(1.0, 0.0, k, length) for k in range(length + 1)]
    np.testing.assert_allclose(a.c_history[t0: t0 + length + 1], expected, atol=1e-15)


def test_retimed_references_are_played_rate_times_as_long_then_brought_to_rest(setup):
    ne, en, _ = setup
    _, d, _, lengths = retimed_references(en, 0.01, ne.shape[1])
    own = np.array([int(np.flatnonzero(np.any(x != 0, axis=1)).max()) + 1 for x in en])
    played = np.round(RATES[None] * own[:, None]).astype(int)
    # Each retimed reference comes to rest as rest_plan says from its own last two samples (the last rest sample is 0).
    rest = np.array([[rest_plan(*retime(x, float(rate))[[n - 1, n - 2]], 0.01)[1] for rate, n in zip(RATES, row)]
                     for x, row in zip(en, played)])
    np.testing.assert_array_equal(lengths, played + rest - 1)
    # The reach scales with the rate: displacement ∝ ρ within 3 % on every reference.
    ratio = np.linalg.norm(d[:, :, 0], axis=-1) / np.linalg.norm(d[:, [list(RATES).index(1.0)], 0], axis=-1)
    np.testing.assert_allclose(ratio, RATES[None].repeat(len(en), 0), rtol=0.03)


def test_a_bad_goal_is_one_clear_error(setup):
    ne, en, table = setup
    with pytest.raises(InputError, match="goal"):
        GoalAlterer(table, ne, en, dt=0.01, goal=np.array([0.1, np.nan, 0.0]), p_start=np.zeros(3))
    with pytest.raises(InputError, match="goal"):
        GoalAlterer(table, ne, en, dt=0.01, goal=np.zeros(2), p_start=np.zeros(3))


def _session(ends):
    """A participant's reaches in trial order, each ending at ``ends[i]`` (straight, 50 samples)."""
    out = []
    for i, e in enumerate(ends):
        v = np.tile(np.asarray(e) / 0.5, (50, 1))
        out.append(Trial.from_velocity(f"P_T{i}", "P", 0, 0.01, v, trial_number=i + 1, target="a" if i % 2 else "b"))
    return out


def test_a_goal_is_the_mean_of_the_last_k_endpoints_and_never_reads_a_later_trial():
    rng = np.random.default_rng(0)
    ends = rng.normal(scale=0.1, size=(8, 3))
    trials = _session(ends)
    goals = learned_goals(reversed(trials), k=3)  # the order of the list does not matter, trial_number does
    assert [goals[t.id] is None for t in trials] == [True] * 3 + [False] * 5
    for i in range(3, 8):
        np.testing.assert_allclose(goals[trials[i].id], np.mean([endpoint(t) for t in trials[i - 3: i]], axis=0))
    changed = _session(np.vstack([ends[:5], rng.normal(size=(3, 3))]))
    again = learned_goals(changed, k=3)
    for t in trials[:6]:  # trial 5's goal reads trials 2-4; trials 5-7 changed
        assert (goals[t.id] is None and again[t.id] is None) or np.array_equal(goals[t.id], again[t.id])
    by_target = learned_goals(trials, k=2, by_target=True)
    np.testing.assert_allclose(by_target["P_T5"], np.mean([endpoint(trials[1]), endpoint(trials[3])], axis=0))


def test_judge_takes_the_jumps_at_every_sample(toy_study, toy_encoder):
    trial = toy_study[0]
    ranges = HumanRanges.from_trials(toy_study)
    assert "velocity_jump" not in judge(trial.velocity, trial, toy_encoder, 1, ranges)["failed"]
    kinked = trial.velocity.copy()
    kinked[len(kinked) // 3:] *= 1.15  # one step a third of the way in, no switching instant recorded anywhere
    assert "velocity_jump" in judge(kinked, trial, toy_encoder, 1, ranges)["failed"]


def test_with_the_exact_goal_the_stream_ends_on_the_object():
    """The oracle bound's 'ends' on held-out trials of the embedded study (20 of them): ≥ 0.9 within δ_pos."""
    from kinencode.defaults import load_bundle, load_study
    from kinencode.model.evaluate import validation_trials

    bundle, study = load_bundle(), load_study()
    trials, held_out = validation_trials(bundle, study, 1)
    assert held_out
    ranges = HumanRanges.from_trials(study)
    ends = [judge(run_goal(bundle, t, endpoint(t)).velocity, t, bundle.encoder, 1, ranges)["ends"]
            for t in list(trials)[:20]]
    assert np.mean(ends) >= 0.9
