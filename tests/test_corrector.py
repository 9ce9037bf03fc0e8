"""The corrector (Sec. IV): shaped reward, the environment as the online scheme, the policy, reproducible training."""

import numpy as np
import pytest
import torch
from conftest import stream

from kinencode.alter.online import OnlineAlterer, OnlineConfig
from kinencode.corrector import ALPHAS, CorrectionEnv, CorrectorConfig, Policy, QNetwork, reward, shaping_constants
from kinencode.corrector import train_corrector as _train
from kinencode.corrector.curve import write_training_curve
from kinencode.corrector.dqn import policy_of
from kinencode.corrector.env import N_STATE
from kinencode.model.bundle import Bundle


def train_corrector(bundle, *, e_des=1, **kw):
    """Train on a bundle's own sets, as train_bundle does."""
    ne, en = bundle.sets(e_des)
    return _train(bundle.tables[e_des], ne, en, dt=bundle.dt, encoder=bundle.encoder, **kw)


@pytest.fixture(scope="module")
def toy(toy_sets, toy_study, toy_encoder):
    ne, en, table = toy_sets
    v, lab = toy_study.velocities(120), toy_study.labels
    bundle = Bundle(toy_encoder, {1: table}, v, tuple(toy_study.ids), lab, (), {"config": {"dt": 0.01}}, {1: lab == 1})
    return ne, en, table, bundle


class _Scripted:
    """A corrector that plays a fixed α sequence, one entry per decision instant, and records what it saw."""

    def __init__(self, alphas):
        self.alphas, self.calls = list(alphas), []

    def act(self, t, p_h, p_a, v_h, v_a):
        self.calls.append((t, p_h.copy(), p_a.copy(), v_h.copy(), v_a.copy()))
        return self.alphas[len(self.calls) - 1]


def _run_env(env, trials, actions_at_decisions):
    """Step an env to its end; actions_at_decisions[i] (B,) is taken at the i-th decision instant and held."""
    obs = [env.reset(trials)]
    rewards, terms, v_a, alive = [], [], [], []
    i, action = 0, None
    while True:
        if env.deciding:
            action = actions_at_decisions[i]
            i += 1
        alive.append(env.alive.copy())
        o, r, term, trunc = env.step(action)
        obs.append(o), rewards.append(r), terms.append(term), v_a.append(env.v_a.copy())
        if trunc:
            break
    return np.array(obs), np.array(rewards), np.array(terms), np.array(v_a), np.array(alive)


def test_shaping_constants_match_the_tabulated_values():
    r_in, r_exit = shaping_constants(1e4, 0.99, 168.3, 200)
    assert r_in == pytest.approx(542.7, rel=1e-3)
    assert r_exit == pytest.approx(-2.76e5, rel=5e-3)
    r_in, r_exit = shaping_constants(1e4, 0.99, 100, 200)
    assert r_in == pytest.approx(273.2, rel=1e-3)
    assert r_exit == pytest.approx(-1.02e5, rel=5e-3)


def test_outside_for_k_s_steps_then_inside_for_ever_earns_exactly_sigma():
    gamma, k_s = 0.99, 120
    r_in, r_exit = shaping_constants(1e4, gamma, k_s, 200)
    k = np.arange(k_s, 20_000)
    assert np.sum(gamma ** k * r_in) == pytest.approx(1e4, rel=1e-6)
    # Leaving at any step within k_out undoes everything earned inside: the return falls below σ - σ.
    assert r_exit + r_in * (1 - gamma ** 200) / (1 - gamma) < 0


def test_goal_region_bookkeeping_on_a_hand_made_trajectory():
    cfg = CorrectorConfig()
    r_in, r_exit = 100.0, -5000.0
    dist_mm = np.array([50.0, 30.0, 15.0, 15.0, 10.0, 25.0, 10.0, 5.0])
    speed = np.array([1.0, 0.5, 0.5, 0.0, 0.0, 0.0, 0.0, 0.03])  # [m/s]: inside needs the person stopped too
    alpha = ALPHAS[[0, 7, 1, 0, 0, 2, 0, 0]]
    expected_r_c = [0, 0, 0, r_in, r_in, r_exit, r_in, r_in]
    was_inside = np.zeros(1, bool)
    for k in range(len(dist_mm)):
        error = np.array([[0.0, dist_mm[k] / 1e3, 0.0]])
        v_h = np.array([[speed[k], 0.0, 0.0]])
        r, inside, left = reward(error, alpha[k][None], v_h, was_inside, config=cfg, r_in=r_in, r_exit=r_exit)
        base = -cfg.k_r * dist_mm[k] / 1e3 - cfg.k_alpha * alpha[k].max()
        assert r[0] == pytest.approx(base + expected_r_c[k]), k
        assert left[0] == (k == 5)
        was_inside = inside
    # 0.01 per mm and 10 per corrected sample, in SI.
    r, _, _ = reward(np.array([[0.1, 0.0, 0.0]]), ALPHAS[[4]], np.ones((1, 3)), np.zeros(1, bool), config=cfg,
                     r_in=r_in, r_exit=r_exit)
    assert r[0] == pytest.approx(-1.0 - 10.0)


def test_with_alpha_zero_the_corrector_path_is_the_plain_online_stream(toy, toy_study):
    ne, en, table, _ = toy
    trial = toy_study.partition(0)[1][3]
    plain, _ = stream(OnlineAlterer, (ne, en, table), trial.velocity, 150, p_start=trial.position[0])
    zero, _ = stream(OnlineAlterer, (ne, en, table), trial.velocity, 150, corrector=_Scripted([np.zeros(3)] * 100),
                     p_start=trial.position[0])
    np.testing.assert_array_equal(zero, plain)
    # The environment with α ≡ 0 replays the same stream for a D_¬e trial.
    env = CorrectionEnv(table, ne, en, dt=0.01)
    _, _, _, v_a, _ = _run_env(env, [4], [np.zeros(1, int)] * 100)
    plain, _ = stream(OnlineAlterer, (ne, en, table), ne[4], env.t_end)
    np.testing.assert_array_equal(v_a[:, 0], plain[env.config.online.t0:])


@pytest.mark.parametrize("match", ["human", "altered"])
def test_the_environment_gives_the_online_alterers_output_for_the_same_alpha(toy, match):
    ne, en, table, _ = toy
    cfg = CorrectorConfig(online=OnlineConfig(match=match))
    env = CorrectionEnv(table, ne, en, dt=0.01, config=cfg)
    rng = np.random.default_rng(3)
    actions = [rng.integers(0, 8, size=1) for _ in range(40)]
    obs, _, _, v_a, _ = _run_env(env, [6], actions)
    scripted = _Scripted([ALPHAS[a[0]] for a in actions])
    out, alterer = stream(OnlineAlterer, (ne, en, table), ne[6], env.t_end, corrector=scripted, config=cfg.online)
    np.testing.assert_allclose(v_a[:, 0], out[cfg.online.t0:], rtol=0, atol=1e-12)
    # The policy is asked at the same instants with the same state the environment shows the network.
    t_dec = [c[0] for c in scripted.calls]
    assert t_dec == list(range(cfg.online.t0, env.t_end, cfg.online.delta_t))
    policy_view = np.array([np.concatenate([p_h / 0.1, (p_h - p_a) / 0.02, v_h, v_h - v_a_])
                            for _, p_h, p_a, v_h, v_a_ in scripted.calls])
    np.testing.assert_allclose(obs[np.array(t_dec) - cfg.online.t0, 0, :12], policy_view, atol=1e-12)
    # Matching the human buffer, D_¬e[6] projects onto itself at every T_i, so c is set once and never changes;
    # matching the altered buffer, the projection moves and c with it.
    c_after = np.asarray(alterer.c_history)[cfg.online.t0 + 1:]
    if match == "human":
        assert np.all(c_after == c_after[0]) and len(c_after) > cfg.online.delta_t
    else:
        assert np.any(np.diff(c_after) != 0)


def test_the_vectorised_environment_gives_the_transitions_of_one_episode_alone(toy):
    ne, en, table, _ = toy
    env = CorrectionEnv(table, ne, en, dt=0.01)
    rng = np.random.default_rng(5)
    trials = np.array([2, 9, 2, 17])
    actions = [rng.integers(0, 8, size=4) for _ in range(40)]
    batch = _run_env(env, trials, actions)
    for b, trial in enumerate(trials):
        alone = _run_env(CorrectionEnv(table, ne, en, dt=0.01), [trial], [a[b:b + 1] for a in actions])
        for got, want in zip(batch, alone):
            np.testing.assert_array_equal(got[:, b], want[:, 0])


def test_an_episode_ends_on_leaving_the_goal_region(toy):
    ne, en, table, _ = toy
    env = CorrectionEnv(table, ne, en, dt=0.01)
    # Correct on every axis until inside, then stop correcting: the reference's remaining motion carries the altered
    # wrist out of the region in some episodes, and that step ends them with r_exit.
    env.reset(np.arange(len(ne)))
    seen_inside = np.zeros(len(ne), bool)
    ended_at = np.full(len(ne), -1)
    rewards = []
    while env.t < env.t_end:
        was_alive = env.alive.copy()
        _, r, term, _ = env.step(np.where(seen_inside, 0, 7))
        rewards.append(r)
        seen_inside |= env.inside
        ended_at[was_alive & term] = len(rewards) - 1
    rewards = np.array(rewards)
    ended = np.flatnonzero(ended_at >= 0)
    assert len(ended) > 0 and seen_inside.all()
    for b in ended:
        assert rewards[ended_at[b], b] < env.r_exit / 2
        assert np.all(rewards[ended_at[b] + 1:, b] == 0.0)
        assert not env.alive[b]
    assert np.all(env.alive[ended_at < 0])


def test_policy_matches_the_network_and_survives_a_save_load_round_trip(tmp_path):
    torch.manual_seed(0)
    net = QNetwork()
    policy = policy_of(net, k_s=150.0, config=CorrectorConfig())
    x = np.random.default_rng(0).normal(size=(50, 13))
    with torch.no_grad():
        want = net(torch.from_numpy(x.astype(np.float32))).double().numpy()
    np.testing.assert_allclose(policy.q_values(x), want, rtol=1e-5, atol=1e-5)
    path = policy.save(tmp_path / "corrector.npz")
    loaded = Policy.load(path)
    np.testing.assert_array_equal(loaded.q_values(x), policy.q_values(x))
    assert (loaded.k_s, loaded.position_scale, loaded.error_scale, loaded.velocity_scale, loaded.k_out) == \
        (150.0, 0.1, 0.02, 1.0, 200)
    p = np.array([0.01, 0.3, 0.05])
    a = loaded.act(10, p, p * 0.9, np.ones(3), np.ones(3))
    assert a.shape == (3,) and set(a.tolist()) <= {0.0, 1.0}


def test_a_policy_file_with_wrong_shapes_is_a_value_error_naming_it(tmp_path):
    torch.manual_seed(0)
    policy = policy_of(QNetwork(), k_s=150.0, config=CorrectorConfig())
    policy.save(tmp_path / "good.npz")
    d = dict(np.load(tmp_path / "good.npz"))
    d["w1"] = d["w1"][:, :64]
    np.savez(tmp_path / "bad.npz", **d)
    with pytest.raises(ValueError, match=r"bad\.npz.*w1 has shape \(128, 64\)"):
        Policy.load(tmp_path / "bad.npz")
    (tmp_path / "junk.npz").write_text("not a zip")
    with pytest.raises(ValueError, match=r"junk\.npz"):
        Policy.load(tmp_path / "junk.npz")


def test_training_is_deterministic_with_a_seed(toy, tmp_path):
    _, _, _, bundle = toy
    cfg = CorrectorConfig(episodes=16, n_envs=8, batch_size=128, learning_starts=128, seed=4, average_window=8,
                          k_out=60, sigma_patience=4, stop_at_sigma=False)
    p1, h1 = train_corrector(bundle, config=cfg, progress=False)
    p2, h2 = train_corrector(bundle, config=cfg, progress=False)
    for (w1, b1), (w2, b2) in zip(p1.weights, p2.weights):
        np.testing.assert_array_equal(w1, w2)
        np.testing.assert_array_equal(b1, b2)
    assert h1.returns == h2.returns and len(h1.returns) == 16
    assert h1.epsilons[0] == 1.0 and h1.epsilons[-1] == pytest.approx(0.995 ** 15)
    p3, _ = train_corrector(bundle, config=CorrectorConfig(**{**cfg.__dict__, "seed": 5}), progress=False)
    assert not np.array_equal(p3.weights[0][0], p1.weights[0][0])
    csv_path, png_path = write_training_curve(h1, tmp_path)
    rows = csv_path.read_text().splitlines()
    assert rows[0] == "episode,discounted_return,moving_average,epsilon" and len(rows) == 17
    assert png_path.stat().st_size > 0


def _run_decisions(env, trials, actions_at_decisions):
    """Step an env by decisions to its end: the semi-MDP transitions (ξ, a, R, ξ', γ^m, terminated) stacked (D, B)."""
    obs = env.reset(trials)
    out = {k: [] for k in ("obs", "action", "ret", "next_obs", "discount", "terminated", "alive", "v_a")}
    for action in actions_at_decisions:
        alive = env.alive.copy()
        nxt, ret, discount, term, trunc = env.step_decision(action)
        for k, v in zip(out, (obs, action, ret, nxt, discount, term, alive, env.v_a.copy())):
            out[k].append(v)
        obs = nxt
        if trunc:
            break
    return {k: np.array(v) for k, v in out.items()}


def test_a_decision_step_is_the_discounted_sum_of_the_held_samples(toy):
    ne, en, table, _ = toy
    cfg = CorrectorConfig()
    rng = np.random.default_rng(7)
    trials = np.arange(len(ne))
    actions = [rng.integers(0, 8, size=len(ne)) for _ in range(40)]
    per_sample = _run_env(CorrectionEnv(table, ne, en, dt=0.01), trials, actions)
    obs_s, r_s, term_s = per_sample[0], per_sample[1], per_sample[2]
    dec = _run_decisions(CorrectionEnv(table, ne, en, dt=0.01), trials, actions)
    t0, dT, gamma = cfg.online.t0, cfg.online.delta_t, cfg.gamma
    env = CorrectionEnv(table, ne, en, dt=0.01)
    starts = list(range(0, env.t_end - t0, dT))
    assert len(dec["ret"]) == len(starts)
    for i, k in enumerate(starts):
        m = min(dT, env.t_end - t0 - k)
        np.testing.assert_allclose(dec["ret"][i], (gamma ** np.arange(m)) @ r_s[k:k + m], rtol=1e-12, atol=1e-9)
        np.testing.assert_array_equal(dec["obs"][i], obs_s[k])
        np.testing.assert_array_equal(dec["next_obs"][i], obs_s[k + m])
        np.testing.assert_allclose(dec["discount"][i], gamma ** m)
        np.testing.assert_array_equal(dec["terminated"][i], term_s[k + m - 1])
    assert dec["discount"][-1][0] == pytest.approx(gamma ** 8)  # the last decision is cut by the time limit
    # An episode that ended inside a held interval is terminated there, with r_exit in its R, and 0 afterwards.
    ended = dec["alive"] & dec["terminated"]
    if ended.any():
        assert np.all(dec["ret"][ended] < env.r_exit / 2)
        later = np.cumsum(ended, axis=0) > ended
        assert np.all(dec["ret"][later & ~dec["alive"]] == 0.0)
    with pytest.raises(RuntimeError, match="decision"):
        env.reset([0])
        env.step(np.zeros(1, int))
        env.step_decision(np.zeros(1, int))


def test_the_vectorised_decision_steps_give_the_transitions_of_one_episode_alone(toy):
    ne, en, table, _ = toy
    rng = np.random.default_rng(11)
    trials = np.array([3, 8, 3, 15])
    actions = [rng.integers(0, 8, size=4) for _ in range(40)]
    batch = _run_decisions(CorrectionEnv(table, ne, en, dt=0.01), trials, actions)
    for b, trial in enumerate(trials):
        alone = _run_decisions(CorrectionEnv(table, ne, en, dt=0.01), [trial], [a[b:b + 1] for a in actions])
        for key in batch:
            np.testing.assert_array_equal(batch[key][:, b], alone[key][:, 0], err_msg=key)


def test_decision_steps_give_the_online_alterers_output_for_the_same_alpha(toy):
    ne, en, table, _ = toy
    env = CorrectionEnv(table, ne, en, dt=0.01)
    rng = np.random.default_rng(13)
    actions = [rng.integers(0, 8, size=1) for _ in range(40)]
    v_a = []
    env.reset([5])
    for a in actions:
        while True:
            _, _, _, trunc = env.step(a)
            v_a.append(env.v_a[0].copy())
            if trunc or env.deciding:
                break
        if trunc:
            break
    scripted = _Scripted([ALPHAS[a[0]] for a in actions])
    out, _ = stream(OnlineAlterer, (ne, en, table), ne[5], env.t_end, corrector=scripted)
    np.testing.assert_allclose(np.array(v_a), out[env.config.online.t0:], rtol=0, atol=1e-12)
    dec = _run_decisions(CorrectionEnv(table, ne, en, dt=0.01), [5], actions)
    np.testing.assert_allclose(dec["v_a"][:, 0], out[np.minimum(np.arange(1, len(dec["v_a"]) + 1) * 10 + 9,
                                                                  env.t_end - 1)], rtol=0, atol=1e-12)


def test_model_selection_keeps_the_best_greedy_policy_on_training_trials(toy):
    _, _, _, bundle = toy
    cfg = CorrectorConfig(episodes=32, n_envs=8, batch_size=64, learning_starts=64, seed=2, average_window=8,
                          k_out=60, stop_at_sigma=False, select_every=8)
    policy, hist = train_corrector(bundle, config=cfg, progress=False)
    assert [e["episode"] for e in hist.evaluations] == [8, 16, 24, 32]
    best = max(hist.evaluations, key=lambda e: (e["constraint_rate"], e["return"]))
    assert hist.selected_episode == best["episode"]
    s = hist.summary()
    import json
    json.dumps(s)
    assert s["episodes_run"] == 32 and s["selected_episode"] == best["episode"]
    assert {"episode_reached_sigma", "seconds_to_sigma", "final_moving_average", "k_s", "r_in", "r_exit",
            "seconds"} <= set(s)


def test_every_scored_snapshot_is_handed_out_and_the_kept_policy_is_one_of_them(toy):
    """on_snapshot sees every candidate the selection scores, with its figures, in order; the policy returned is the
    kept one's (the same Q-values), and the callback changes nothing of the training."""
    _, _, _, bundle = toy
    cfg = CorrectorConfig(episodes=32, n_envs=8, batch_size=64, learning_starts=64, seed=2, average_window=8,
                          k_out=60, stop_at_sigma=False, select_every=8)
    seen = []
    policy, hist = train_corrector(bundle, config=cfg, progress=False, on_snapshot=lambda p, ev: seen.append((p, ev)))
    assert [ev for _, ev in seen] == hist.evaluations
    kept = seen[hist.selected_index][0]
    x = np.random.default_rng(0).normal(size=(16, N_STATE))
    assert np.array_equal(kept.q_values(x), policy.q_values(x))
    assert any(not np.array_equal(p.q_values(x), policy.q_values(x)) for p, _ in seen), "the snapshots differ"
    plain, plain_hist = train_corrector(bundle, config=cfg, progress=False)
    assert np.array_equal(plain.q_values(x), policy.q_values(x)) and plain_hist.evaluations == hist.evaluations


def test_the_smooth_correctors_constant_gain_candidates_are_handed_out_too(toy, toy_study):
    from kinencode.corrector.smooth_env import GAINS
    from kinencode.model.plausibility import HumanRanges

    _, _, _, bundle = toy
    cfg = CorrectorConfig(episodes=16, n_envs=8, batch_size=64, learning_starts=64, seed=2, average_window=8,
                          k_out=60, stop_at_sigma=False, select_every=8)
    seen = []
    _, hist = train_corrector(bundle, config=cfg, progress=False, smooth=True,
                              ranges=HumanRanges.from_trials(toy_study), on_snapshot=lambda p, ev: seen.append(ev))
    assert seen == hist.evaluations
    assert [ev.get("constant_gain") for ev in seen[: len(GAINS)]] == list(GAINS), "the constant policies come first"
    assert len(seen) == len(GAINS) + 2, "then the network at episodes 8 and 16"


def test_constrained_selection_keeps_the_best_encoder_among_the_snapshots_that_meet_the_level(toy):
    """Problem (15) as a selection: encoding is maximised subject to the terminal condition's rate; when no snapshot
    meets the level, the best constraint rate is kept."""
    from kinencode.corrector.dqn import _constrained_key

    snapshots = [{"constraint_rate": 0.95, "success_rate": 0.40, "return": 3.0},
                 {"constraint_rate": 0.88, "success_rate": 0.60, "return": 1.0},
                 {"constraint_rate": 0.70, "success_rate": 0.90, "return": 2.0}]
    def kept(level):
        return max(range(3), key=lambda k: _constrained_key(snapshots[k], level))
    assert kept(0.85) == 1  # the best encoder of the two that end within δ_pos often enough
    assert kept(0.90) == 0  # only one meets 0.90
    assert kept(0.0) == 2  # every snapshot meets the level: the best encoder
    assert kept(0.99) == 0  # none meets it: the best constraint rate
    # Trained: with a level no snapshot meets, the selection is the constraint rule's, and the encoder scored them.
    _, _, _, bundle = toy
    cfg = CorrectorConfig(episodes=32, n_envs=8, batch_size=64, learning_starts=64, seed=2, average_window=8,
                          k_out=60, stop_at_sigma=False, select_every=8, select_by="constrained",
                          constraint_level=1.01)
    _, hist = train_corrector(bundle, config=cfg, progress=False)
    assert all("success_rate" in e for e in hist.evaluations)
    best = max(hist.evaluations, key=lambda e: (e["constraint_rate"], e["return"]))
    assert hist.selected_episode == best["episode"]


@pytest.mark.slow
def test_on_the_default_study_the_corrector_brings_more_endpoints_within_delta_pos(tmp_path):
    """Sec. IV's claim, under the paper's protocol (``split="paper"``: its 70/30 split by trial), on the held-out
    trials that do not encode: final positions within 20 mm. (Measured: 0.239 without, 0.648 with. Split by
    participant, as the embedded bundle is, the same corrector reaches 0.146 against 0.042: the claim is the paper's,
    on the paper's protocol, and evaluate reports the other.)"""
    from kinencode.alter.methods import alter_online
    from kinencode.model.train import train_bundle
    from kinencode.synth.generator import make_study

    torch.set_num_threads(1)
    study = make_study(0)
    bundle, _ = train_bundle(study, control=False, progress=False, rank=False, split="paper")
    # σ is not asserted: a random policy's moving average met it on the earlier study, and the DQN need not on this
    # one; the claim is the endpoint rate itself, on trials training never saw.
    policy, _ = train_corrector(bundle, progress=False)
    ne, en = bundle.sets(1)
    trials = [t for t in (study.by_id(i) for i in bundle.validation_ids) if t.label == 0]

    def final_rate(corrector):
        ok = [np.linalg.norm((a := alter_online(t, bundle.tables[1], ne, en, corrector=corrector)).position[-1]
                             - a.human_position[-1]) <= 0.02 for t in trials]
        return float(np.mean(ok))

    without, with_policy = final_rate(None), final_rate(policy)
    assert with_policy >= max(2 * without, 0.4), (without, with_policy)
