"""The smooth online scheme: continuous at every switching instant, causal, replayed exactly by its environment,
and a corrector trained for one e_des is never used for the other."""

import numpy as np
import pytest
from conftest import stream

from kinencode.alter.online import OnlineConfig
from kinencode.alter.registry import alter, online_alterer
from kinencode.alter.smooth import REST_CURVATURE, REST_STOP, SmoothAlterer, come_to_rest, min_jerk, rest_plan
from kinencode.corrector import GAINS, CorrectorConfig, SmoothCorrectionEnv
from kinencode.errors import InputError


class _Scripted:
    """A gain corrector playing a fixed sequence of levels, one per decision instant."""

    def __init__(self, gains):
        self.gains, self.calls = list(gains), []

    def act(self, t, p_h, p_a, v_h, v_a, c, gain, reference_length, predicted_error):
        self.calls.append(t)
        return self.gains[len(self.calls) - 1]


def test_the_minimum_jerk_ramp_is_flat_at_both_ends():
    tau = np.array([0.0, 1e-4, 1 - 1e-4, 1.0])
    np.testing.assert_allclose(min_jerk(tau), [0.0, 0.0, 1.0, 1.0], atol=1e-10)
    assert np.all(np.diff(min_jerk(np.linspace(0, 1, 101))) >= 0)


def test_a_recording_that_ends_turning_comes_to_rest_without_an_acceleration_jump():
    # The end of a reach as the embedded study records it (select split, e_des = 1): still at 70 mm/s, and turning,
    # its velocity changing by 54 mm/s a sample. A rest that starts flat jumps by that change over dt, 5.4 m/s².
    dt = 0.01
    last = np.array([0.0605, 0.0286, 0.0191])
    change = np.array([0.0277, -0.0391, 0.0260])
    k = np.arange(-8, 1)[:, None]
    recording = last + k * change + 0.5 * k * (k + 1) * np.array([0.0, 0.002, -0.001])  # a smooth, curving end
    n = len(recording)
    rested = come_to_rest(recording, 0, dt)
    _, length = rest_plan(recording[-1], recording[-2], dt)
    assert len(rested) == n + length and np.all(rested[-1] == 0.0)
    jumps = np.linalg.norm(np.diff(rested, 2, axis=0), axis=1) / dt
    human = np.max(jumps[: n - 2])
    # At the last recorded sample the jump is at most what the rest stops at once, plus the recording's own curvature;
    # within the rest, the quintic's bound.
    assert jumps[n - 2] <= REST_STOP + human + 1e-9
    assert np.max(jumps[n - 1:]) <= REST_CURVATURE + 1e-9
    flat = np.vstack([recording, np.repeat(recording[-1:], 2, axis=0)])  # a rest that starts flat, its first samples
    assert np.linalg.norm(np.diff(flat, 2, axis=0)[n - 2]) / dt > 5.0
    # A recording that ends slowing down along its direction has no overshoot to stop: its speed falls to rest.
    slowing = np.outer(np.linspace(0.3, 0.04, 20), [0.2, 0.97, 0.1])
    speed = np.linalg.norm(come_to_rest(slowing, 0, dt), axis=1)
    assert np.all(np.diff(speed[19:]) <= 1e-12)


def test_c_and_the_gain_are_continuous_and_change_only_along_ramps(toy_sets, toy_study):
    """At T0, at every change of c and when the correction engages, c(t) and g(t) move by less than one full
    ramp's steepest step; they never jump from one value to the next."""
    trial = toy_study.partition(1)[1][5]
    gains = [0.0, 1.5, 0.0, 1.0, 1.5, 0.25] + [0.5] * 20
    out, a = stream(SmoothAlterer, toy_sets, trial.velocity, 130, corrector=_Scripted(gains))
    c, g = np.array(a.c_history), np.array(a.alpha_history)[:, 0]
    dT = a.config.delta_t
    steepest = 1.875 / dT  # max of s'(τ)/ΔT: the largest per-sample change of a unit ramp
    assert np.max(np.abs(np.diff(c))) <= steepest * 1.0 + 1e-12
    assert np.max(np.abs(np.diff(g))) <= steepest * GAINS.max() + 1e-12
    assert np.any(np.diff(c) != 0) and np.any(np.diff(g) != 0)
    # Before T0 the output is the person's, exactly; the first altered sample is still theirs (the ramp starts at 1).
    np.testing.assert_array_equal(out[: a.config.t0 + 1], trial.velocity[: a.config.t0 + 1])


def test_no_step_in_velocity_or_acceleration_at_the_switching_instants(toy_sets, toy_study):
    """The paper's stream steps at T0 and at changes of c; at those instants and at its own (where c and the gain
    start their ramps) the smooth one's second difference stays within the person's own largest."""
    from kinencode.alter.online import OnlineAlterer

    ne, en, table = toy_sets
    worst_smooth, worst_paper, worst_human = 0.0, 0.0, 0.0
    for trial in toy_study.partition(1)[1][:10]:
        smooth, a = stream(SmoothAlterer, toy_sets, trial.velocity, trial.n_samples,
                           corrector=_Scripted([0.0, 1.0, 1.5, 0.5] * 10))
        paper = OnlineAlterer(table, ne, en, dt=0.01)
        p = np.array([paper.push(x) for x in trial.velocity])
        switches = np.flatnonzero(np.diff(paper.c_history) != 0) + 1
        switches = switches[(switches >= 1) & (switches < trial.n_samples - 1)]
        d2 = lambda v, s: np.linalg.norm(v[s + 1] - 2 * v[s] + v[s - 1], axis=-1)  # noqa: E731
        worst_paper = max(worst_paper, d2(p, switches).max(initial=0.0))
        # The smooth stream's own switching instants: T0 + iΔT, where c and g start their ramps.
        decisions = np.arange(a.config.t0, trial.n_samples - 1, a.config.delta_t)
        worst_smooth = max(worst_smooth, d2(smooth, np.union1d(switches, decisions)).max())
        worst_human = max(worst_human, d2(trial.velocity, np.arange(1, trial.n_samples - 1)).max())
    assert worst_smooth <= worst_human < worst_paper


def test_the_smooth_stream_is_causal(toy_sets, toy_study):
    trial = toy_study.partition(1)[1][5]
    gains = [0.0, 1.5, 1.0, 0.25] * 10
    full, _ = stream(SmoothAlterer, toy_sets, trial.velocity, 120, corrector=_Scripted(gains))
    changed = trial.velocity.copy()
    changed[30:] *= 3.0
    other, _ = stream(SmoothAlterer, toy_sets, changed, 120, corrector=_Scripted(gains))
    np.testing.assert_array_equal(other[:30], full[:30])
    for t in (1, 10, 11, 31, 60):
        cut, _ = stream(SmoothAlterer, toy_sets, trial.velocity[:t], t, corrector=_Scripted(gains))
        np.testing.assert_array_equal(cut, full[:t])


@pytest.mark.parametrize("match", ["human", "altered"])
def test_the_environment_gives_the_smooth_alterers_output_for_the_same_gains(toy_sets, match):
    ne, en, table = toy_sets
    cfg = CorrectorConfig(online=OnlineConfig(match=match))
    env = SmoothCorrectionEnv(table, ne, en, dt=0.01, config=cfg)
    rng = np.random.default_rng(3)
    actions = rng.integers(0, len(GAINS), size=40)
    trials = np.array([6, 2])
    env.reset(trials)
    i, v_a = 0, []
    while True:
        a = None
        if env.deciding:
            a = np.array([actions[i], actions[i]])
            i += 1
        _, _, _, truncated = env.step(a)
        v_a.append(env.v_a.copy())
        if truncated:
            break
    for b, trial in enumerate(trials):
        scripted = _Scripted(GAINS[actions])
        out, alterer = stream(SmoothAlterer, toy_sets, ne[trial], env.t_end, corrector=scripted, config=cfg.online)
        np.testing.assert_allclose(np.array(v_a)[:, b], out[cfg.online.t0:], rtol=0, atol=1e-12)
        assert scripted.calls == list(range(cfg.online.t0, env.t_end, cfg.online.delta_t))


def test_a_corrector_for_one_e_des_is_never_used_for_the_other(toy_bundle, toy_study):
    """A bundle with a smooth corrector for e_des = 1 only refuses online_smooth_corrector for e_des = 0."""
    import dataclasses

    used = []

    class _Tagged:
        def act(self, *args):
            used.append(1)
            return 1.0

    bundle = dataclasses.replace(toy_bundle, correctors={"paper": {}, "smooth": {1: _Tagged()}})
    trial = toy_study.partition(1)[1][0]
    alter(bundle, trial, "online_smooth_corrector", e_des=1)
    assert used
    used.clear()
    encoding_trial = toy_study.partition(1)[0][0]
    with pytest.raises(InputError, match="e_des=0"):
        alter(bundle, encoding_trial, "online_smooth_corrector", e_des=0)
    with pytest.raises(InputError, match="e_des=0"):
        online_alterer(bundle, "online_smooth_corrector", 0)
    assert not used
    # The paper's corrector is trained for e_des = 1 only: e_des = 0 says so instead of borrowing it.
    paper = dataclasses.replace(toy_bundle, correctors={"paper": {1: _Tagged()}, "smooth": {}})
    with pytest.raises(InputError, match="e_des=0"):
        alter(paper, encoding_trial, "online_corrector", e_des=0)
    assert not used


def test_a_bundle_trains_saves_and_loads_one_smooth_corrector_per_e_des(toy_study, tmp_path):
    """corrector_e… files per e_des round-trip; a bundle of the earlier layout (no smooth corrector) still loads and
    says clearly that online_smooth_corrector needs one."""
    import shutil

    from kinencode.model.bundle import load_bundle, save_bundle
    from kinencode.model.encoder import EncoderConfig
    from kinencode.model.train import train_bundle

    cfg = CorrectorConfig(episodes=32, select_every=16, n_envs=16, learning_starts=64, batch_size=64)
    bundle, _ = train_bundle(toy_study, encoder_config=EncoderConfig(repetitions=1, max_epochs=40, patience=5, seed=1),
                             progress=False, control=False, corrector=cfg, smooth_corrector=cfg, rank=False)
    assert set(bundle.correctors["smooth"]) == {0, 1} and set(bundle.correctors["paper"]) == {1}
    for e in (0, 1):
        summary = bundle.manifest["metrics"]["smooth_corrector"][str(e)]
        assert summary["selected_usable_rate"] is not None and "seconds_to_target" in summary
    save_bundle(bundle, tmp_path / "b")
    loaded = load_bundle(tmp_path / "b")
    trial = toy_study.partition(1)[1][0]
    for e in (0, 1):
        t = toy_study.partition(e)[1][0]
        np.testing.assert_array_equal(alter(loaded, t, "online_smooth_corrector", e_des=e).velocity,
                                      alter(bundle, t, "online_smooth_corrector", e_des=e).velocity)
    # The earlier layout: no smooth_corrector_e*.npz (the manifest lists the files it has).
    import json

    old = tmp_path / "old"
    shutil.copytree(tmp_path / "b", old)
    manifest = json.loads((old / "manifest.json").read_text())
    for e in (0, 1):
        (old / f"smooth_corrector_e{e}.npz").unlink()
        del manifest["files"][f"smooth_corrector_e{e}.npz"]
    (old / "manifest.json").write_text(json.dumps(manifest))
    earlier = load_bundle(old)
    assert earlier.correctors["smooth"] == {} and set(earlier.correctors["paper"]) == {1}
    alter(earlier, trial, "online_corrector")
    with pytest.raises(InputError, match="online_smooth_corrector needs a corrector trained for e_des=1"):
        alter(earlier, trial, "online_smooth_corrector")


def test_the_policys_state_of_one_stream_is_the_environments_state():
    from kinencode.corrector import N_SMOOTH_STATE, SmoothPolicy, smooth_state

    rng = np.random.default_rng(0)
    h = 8
    weights = [(rng.normal(size=(h, N_SMOOTH_STATE)), rng.normal(size=h)),
               (rng.normal(size=(h, h)), rng.normal(size=h)),
               (rng.normal(size=(len(GAINS), h)), rng.normal(size=len(GAINS)))]
    cfg = CorrectorConfig()
    policy = SmoothPolicy(weights, k_s=150.0, position_scale=cfg.position_scale, error_scale=cfg.error_scale,
                          velocity_scale=cfg.velocity_scale, k_out=cfg.k_out)
    for _ in range(20):
        p_h, p_a, v_h, v_a, pred = (rng.normal(scale=0.1, size=3) for _ in range(5))
        t, c, g, n = int(rng.integers(10, 190)), float(rng.random()), float(rng.random()), int(rng.integers(50, 150))
        expected = smooth_state(t, p_h, p_a, v_h, v_a, c, g, n, pred, 150.0, config=cfg)
        np.testing.assert_allclose(policy.state(t, p_h, p_a, v_h, v_a, c, g, n, pred), expected, rtol=1e-12)
        assert policy.act(t, p_h, p_a, v_h, v_a, c, g, n, pred) == GAINS[np.argmax(policy.q_values(expected))]


class _AskedFromPython:
    """The same policy, asked from Python at each decision (no ``as_arrays``): NumPy's forward pass decides."""

    def __init__(self, policy):
        self.policy = policy

    def act(self, *args):
        return self.policy.act(*args)


def test_the_compiled_step_decides_as_the_policys_numpy_forward_pass(toy_sets, toy_study):
    from kinencode.corrector import N_SMOOTH_STATE, SmoothPolicy

    rng = np.random.default_rng(5)
    h = 32
    weights = [(rng.normal(size=(h, N_SMOOTH_STATE)), rng.normal(size=h)),
               (rng.normal(size=(h, h)) / 4, rng.normal(size=h)),
               (rng.normal(size=(len(GAINS), h)), rng.normal(size=len(GAINS)))]
    cfg = CorrectorConfig()
    policy = SmoothPolicy(weights, k_s=150.0, position_scale=cfg.position_scale, error_scale=cfg.error_scale,
                          velocity_scale=cfg.velocity_scale, k_out=cfg.k_out)
    ne = toy_sets[0]
    levels = set()
    for trial in (0, 3, 7, 11):
        inside, a = stream(SmoothAlterer, toy_sets, ne[trial], 150, corrector=policy)
        asked, b = stream(SmoothAlterer, toy_sets, ne[trial], 150, corrector=_AskedFromPython(policy))
        np.testing.assert_array_equal(np.array(a.alpha_history), np.array(b.alpha_history))
        np.testing.assert_array_equal(inside, asked)
        on = a.config
        levels |= set(np.array(a.alpha_history)[on.t0 + on.delta_t:: on.delta_t, 0])  # where each ramp has ended
    assert levels <= set(GAINS) and len(levels) >= 2  # the policy's choices were compared, not one constant
