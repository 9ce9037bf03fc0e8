"""Readout: simulated observers of known sensitivity are read back with d′ in its interval; the mean of per-observer
d′ recovers the truth where pooling is biased, and its interval covers it at about its nominal rate; c has its sign;
every input form reads, practice answers never count."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import norm

from kinencode.cli.main import entrypoint
from kinencode.errors import InputError
from kinencode.stimuli.readout import Response, StimulusInfo, d_prime, read_responses, read_set, readout
from kinencode.stimuli.sdt import crossed_mean, observer_sdt
from kinencode.stimuli.simulate import SimulatedObservers, simulate

N_STIM = 10


def _fake_set(folder: Path, n: int = N_STIM) -> Path:
    """A stimulus set as readout sees it: n controls (ε̂ 0.01-0.09) and n altered by "online" (ε̂ 0.91-0.99)."""
    folder.mkdir(parents=True, exist_ok=True)
    rows = []
    for i in range(n):
        eps0 = 0.01 + 0.08 * i / (n - 1)
        rows.append({"stimulus": f"T{i}_original", "condition": "control", "method": "original", "display": "normal",
                     "eps_before": eps0, "eps_after": eps0})
        rows.append({"stimulus": f"T{i}_online", "condition": "altered", "method": "online", "display": "normal",
                     "eps_before": eps0, "eps_after": 0.91 + 0.08 * i / (n - 1)})
    for r in rows:
        r["phase"] = "test"
    rows.append({"stimulus": "P0_online", "condition": "altered", "method": "online", "display": "normal",
                 "eps_before": 0.05, "eps_after": 0.95, "phase": "practice"})
    with (folder / "conditions.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    (folder / "manifest.json").write_text(json.dumps({"kind": "kinencode-stimuli",
                                                      "experiment": {"config": {"encodes_key": "f"}}}))
    return folder


def _simulate(n_observers: int, hit: float, fa: float, seed: int = 0, n: int = N_STIM) -> list[Response]:
    rng = np.random.default_rng(seed)
    out = []
    for o in range(n_observers):
        for i in range(n):
            for sid, p in ((f"T{i}_online", hit), (f"T{i}_original", fa)):
                out.append(Response(f"obs{o:02d}", sid, int(rng.random() < p), float(rng.normal(900, 150))))
    return out


def test_d_prime_and_criterion_are_the_log_linear_corrected_z_differences():
    d, c = d_prime(np.array(8), np.array(10), np.array(2), np.array(10))
    h, f = 8.5 / 11, 2.5 / 11
    assert d == pytest.approx(norm.ppf(h) - norm.ppf(f)) and c == pytest.approx(-(norm.ppf(h) + norm.ppf(f)) / 2)
    d, _ = d_prime(np.array(10), np.array(10), np.array(0), np.array(10))  # perfect: finite, thanks to the correction
    assert np.isfinite(d) and d == pytest.approx(2 * norm.ppf(10.5 / 11))


def test_simulated_observers_with_hit_0_8_and_false_alarms_0_2_give_d_prime_1_68_within_its_interval(tmp_path):
    info, _ = read_set(_fake_set(tmp_path / "set"))
    true = norm.ppf(0.8) - norm.ppf(0.2)
    assert true == pytest.approx(1.683, abs=1e-3)
    report = readout(info, _simulate(40, 0.8, 0.2), n_boot=2000, seed=1)
    m = report["methods"]["online"]
    lo, hi = m["d_prime_ci"]
    print(f"d' = {m['d_prime']:.3f}, 95 % CI [{lo:.3f}, {hi:.3f}], true {true:.3f}; hit {m['hit_rate']:.3f}, "
          f"FA {m['false_alarm_rate']:.3f}, c {m['criterion']:.3f}")
    assert lo < true < hi, f"d' = {m['d_prime']:.3f}, CI [{lo:.3f}, {hi:.3f}] misses the true {true:.3f}"
    assert abs(m["d_prime"] - true) < 0.25 and hi - lo < 0.8
    assert m["hit_rate"] == pytest.approx(0.8, abs=0.05) and m["false_alarm_rate"] == pytest.approx(0.2, abs=0.05)
    assert abs(m["criterion"]) < 0.15 and m["criterion_ci"][0] < 0 < m["criterion_ci"][1]
    assert report["n_observers"] == 40 and report["n_responses"] == 40 * 2 * N_STIM
    assert len(report["observers"]) == 40 and all("online" in o for o in report["observers"].values())
    # The observers' answers follow ε̂ (altered stimuli have the high ε̂): the slope is positive, its interval too.
    assert report["eps_slope"]["slope"] > 0 and report["eps_slope"]["ci"][0] > 0
    s = {r["stimulus"]: r for r in report["stimuli"]}
    assert s["T0_online"]["n"] == 40 and 0 <= s["T0_online"]["p_encodes"] <= 1
    assert s["T0_online"]["eps_after"] == pytest.approx(0.91) and s["T0_online"]["rt_median_ms"] > 0


def test_observers_at_chance_give_an_interval_around_zero(tmp_path):
    info, _ = read_set(_fake_set(tmp_path / "set"))
    m = readout(info, _simulate(30, 0.5, 0.5, seed=2), n_boot=1000)["methods"]["online"]
    assert m["d_prime_ci"][0] < 0 < m["d_prime_ci"][1]


def test_every_input_form_reads_and_unknown_stimuli_are_errors(tmp_path):
    folder = _fake_set(tmp_path / "set")
    info, _ = read_set(folder)
    tidy = tmp_path / "tidy.csv"
    tidy.write_text("observer,stimulus,response,rt_ms\nA,T0_online,1,812\nA,T0_original,0,\n")
    psychopy = tmp_path / "psychopy.csv"  # Builder's trial-by-trial file of a loop over conditions.csv
    psychopy.write_text("stimulus,condition,trials.thisN,start.keys,key_resp.keys,key_resp.rt,participant,session\n"
                        ",,,space,,,B,001\n"
                        "T1_online,altered,0,,f,0.734,B,001\n"
                        "T1_original,control,1,,j,1.2,B,001\n")
    experiment = tmp_path / "exp.csv"
    experiment.write_text("task,phase,stimulus_id,encodes,rt,observer,confidence\n"
                          "choice,practice,T2_online,1,500,C,\nconfidence,practice,T2_online,,,C,2\n"
                          "choice,test,T2_online,1,640,C,\nconfidence,test,T2_online,,,C,4\n")
    got = read_responses([tidy, psychopy, experiment], info, encodes_key="f")
    assert _same(got), got
    bad = tmp_path / "bad.csv"
    bad.write_text("observer,stimulus,response,rt_ms\nA,T99_online,1,800\n")
    with pytest.raises(InputError, match="row 2: stimulus 'T99_online' is not in the stimulus set"):
        read_responses([bad], info)
    with pytest.raises(InputError, match="encodes-key"):
        read_responses([psychopy], info)


def _same(got: list[Response]) -> bool:
    """The five test responses of the three files (practice left out), NaN equal to NaN."""
    want = [("A", "T0_online", 1, 812.0, np.nan), ("A", "T0_original", 0, np.nan, np.nan),
            ("B", "T1_online", 1, 734.0, np.nan), ("B", "T1_original", 0, 1200.0, np.nan),
            ("C", "T2_online", 1, 640.0, 4.0)]
    return all(g.observer == w[0] and g.stimulus == w[1] and g.response == w[2]
               and np.allclose([g.rt_ms, g.confidence], w[3:], equal_nan=True) for g, w in zip(got, want, strict=True))


def test_the_command_writes_the_json_contract_and_the_figures(tmp_path, capsys):
    folder = _fake_set(tmp_path / "set")
    responses = tmp_path / "r.csv"
    with responses.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["observer", "stimulus", "response", "rt_ms"])
        w.writerows((r.observer, r.stimulus, r.response, f"{r.rt_ms:.0f}") for r in _simulate(12, 0.8, 0.2))
    entrypoint(["readout", "--stimuli", str(folder), "--responses", str(responses), "--json", str(tmp_path / "o.json"),
                "--figures", str(tmp_path / "fig"), "--n-boot", "500"])
    report = json.loads((tmp_path / "o.json").read_text())
    assert {"n_observers", "n_responses", "stimuli", "methods", "eps_slope"} <= set(report)
    m = report["methods"]["online"]
    assert {"hit_rate", "false_alarm_rate", "d_prime", "d_prime_ci", "criterion"} <= set(m)  # pooled, as before
    assert {"per_observer", "d_prime_mean", "d_prime_mean_ci", "mixed_model"} <= set(m)  # DESIGN.md's study keys
    assert {"estimate", "ci", "method"} == set(m["mixed_model"]) and len(m["mixed_model"]["ci"]) == 2
    assert [set(o) for o in m["per_observer"]] == [{"observer", "hit_rate", "false_alarm_rate", "d_prime",
                                                    "criterion", "n"}] * 12
    assert {"slope", "ci"} <= set(report["eps_slope"]) and isinstance(report["stimuli"], list)
    s = report["eps_slope"]
    assert len(s["per_observer"]) == 12 and s["slope_mean_ci"][0] < s["slope_mean"] < s["slope_mean_ci"][1]
    assert s["slope_mean_ci"][0] > 0 and s["mixed_model"]["estimate"] > 0 and "pooled" in report["pooled"]
    for name in ("psychometric.png", "d_prime.png", "observer_d_prime.png"):
        assert (tmp_path / "fig" / name).read_bytes()[:4] == b"\x89PNG"
    assert "d′" in capsys.readouterr().out
    (tmp_path / "bad.csv").write_text("observer,stimulus,response,rt_ms\nA,nope,1,800\n")
    with pytest.raises(SystemExit) as e:
        entrypoint(["readout", "--stimuli", str(folder), "--responses", str(tmp_path / "bad.csv")])
    assert e.value.code == 2


def _stimuli(n: int) -> dict[str, StimulusInfo]:
    """n controls and n altered stimuli (one method), as read_set gives them."""
    out = {}
    for i in range(n):
        out[f"T{i:02d}_original"] = StimulusInfo(f"T{i:02d}_original", "control", "original", "normal", 0.05, 0.05)
        out[f"T{i:02d}_online"] = StimulusInfo(f"T{i:02d}_online", "altered", "online", "normal", 0.05, 0.95)
    return out


@pytest.mark.parametrize("hit, fa", [(0.9, 0.4), (0.6, 0.1)])
def test_criterion_has_the_sign_of_the_bias_with_asymmetric_rates(tmp_path, hit, fa):
    """c = −(z(H) + z(F)) / 2: liberal observers (many "encodes", H 0.9, F 0.4) have c < 0, conservative ones
    (H 0.6, F 0.1) c > 0, by the same amount here; a sign error in c flips both."""
    info, _ = read_set(_fake_set(tmp_path / "set", n=40))
    true_c = -(norm.ppf(hit) + norm.ppf(fa)) / 2
    assert abs(true_c) == pytest.approx(0.514, abs=1e-3)
    m = readout(info, _simulate(40, hit, fa, seed=5, n=40), n_boot=500, mixed=False)["methods"]["online"]
    print(f"H {hit}, F {fa}: true c {true_c:+.3f}; pooled c {m['criterion']:+.3f} {m['criterion_ci']}, mean c "
          f"{m['criterion_mean']:+.3f} {m['criterion_mean_ci']}")
    for c, ci in ((m["criterion"], m["criterion_ci"]), (m["criterion_mean"], m["criterion_mean_ci"])):
        assert np.sign(c) == np.sign(true_c) and abs(c - true_c) < 0.12 and ci[0] < c < ci[1]
        assert np.sign(ci[0]) == np.sign(ci[1]) == np.sign(true_c)
    assert m["criterion_ci"][0] < true_c < m["criterion_ci"][1]
    per = m["per_observer"]
    assert np.mean([np.sign(o["criterion"]) == np.sign(true_c) for o in per]) > 0.8
    o = per[0]  # each observer's c and d′ from their own log-linear rates
    assert o["criterion"] == pytest.approx(-(norm.ppf(o["hit_rate"]) + norm.ppf(o["false_alarm_rate"])) / 2)
    assert o["d_prime"] == pytest.approx(norm.ppf(o["hit_rate"]) - norm.ppf(o["false_alarm_rate"]))
    assert o["n"] == 2 * 40


def test_per_observer_mean_recovers_the_true_d_prime_where_pooling_is_biased():
    """Observers whose criteria differ (sd 0.8) and stimuli of different strengths: pooling the counts pulls d′
    toward 0 (its interval excludes the truth); the mean of per-observer d′ and the mixed model recover it."""
    obs = SimulatedObservers(n=30, d_prime=1.5, d_prime_sd=0.2, criterion_sd=0.8, stimulus_sd=0.2)
    responses, truth = simulate(_stimuli(40), obs, seed=1)
    m = readout(_stimuli(40), responses, n_boot=1000, seed=0)["methods"]["online"]
    true = truth["true_d_prime"]
    print(f"true mean d' {true:.3f}: per-observer mean {m['d_prime_mean']:.3f} {m['d_prime_mean_ci']}, pooled "
          f"{m['d_prime']:.3f} {m['d_prime_ci']}; mixed model {m['mixed_model']['estimate']:.3f} "
          f"{m['mixed_model']['ci']} (its truth: d' at a typical stimulus, {truth['conditional_d_prime']})")
    lo, hi = m["d_prime_mean_ci"]
    assert lo < true < hi and abs(m["d_prime_mean"] - true) < 0.15
    assert m["d_prime"] < true - 0.2 and m["d_prime_ci"][1] < true, "pooling over criteria is biased toward 0"
    assert abs(m["mixed_model"]["estimate"] - truth["conditional_d_prime"]) < 0.25
    assert m["mixed_model"]["method"].startswith("statsmodels BinomialBayesMixedGLM")
    assert len(m["per_observer"]) == 30 and m["d_prime_mean"] == pytest.approx(
        np.mean([o["d_prime"] for o in m["per_observer"]]))


def test_the_mean_d_prime_interval_covers_the_truth_at_about_95_percent_in_200_simulated_studies():
    """24 observers, 12 trials in 2 versions (12 signal, 12 noise stimuli), criteria and stimulus strengths that
    vary: the interval crossed over observers and stimuli covers the true mean d′ in 0.90-0.98 of 200 studies; the
    t interval over observers alone (the stimuli taken as fixed) covers it less often (docs/perception_study.md: other
    designs, and the log-linear rule's bias that lowers the coverage with fewer stimuli)."""
    stimuli = _stimuli(12)
    sids = sorted(stimuli)
    signal = np.array([stimuli[s].condition == "altered" for s in sids])
    obs = SimulatedObservers(n=24, d_prime=1.5, d_prime_sd=0.3, criterion_sd=0.5, stimulus_sd=0.3)
    crossed = observers_only = 0
    for k in range(200):
        responses, truth = simulate(stimuli, obs, seed=1000 + k)
        y = np.array([r.response for r in sorted(responses, key=lambda r: (r.observer, r.stimulus))], float)
        y = y.reshape(obs.n, len(sids))
        ci = crossed_mean(y, lambda m: observer_sdt(m, signal)[0])["ci"]
        crossed += ci[0] < truth["true_d_prime"] < ci[1]
        d = observer_sdt(y, signal)[0]
        half = float(student_t_ppf(0.975, obs.n - 1)) * d.std(ddof=1) / np.sqrt(obs.n)
        observers_only += abs(d.mean() - truth["true_d_prime"]) < half
    print(f"coverage of the mean d' 95 % CI in 200 studies: crossed {crossed / 200:.3f}, "
          f"over observers only {observers_only / 200:.3f}")
    assert 0.90 <= crossed / 200 <= 0.98
    assert observers_only < crossed


def student_t_ppf(q: float, df: int) -> float:
    from scipy.stats import t

    return t.ppf(q, df)


def test_a_practice_stimulus_answered_in_the_test_is_an_error_and_practice_rows_are_skipped(tmp_path):
    info, _ = read_set(_fake_set(tmp_path / "set"))
    assert info["P0_online"].phase == "practice" and info["T0_online"].phase == "test"
    bad = tmp_path / "bad.csv"
    bad.write_text("observer,stimulus,response,rt_ms\nA,T0_online,1,800\nA,P0_online,1,700\n")
    with pytest.raises(InputError, match="row 3: stimulus 'P0_online' is a practice stimulus"):
        read_responses([bad], info)
    exp = tmp_path / "exp.csv"
    exp.write_text("task,phase,stimulus_id,encodes,rt,observer\nchoice,practice,P0_online,1,500,C\n"
                   "choice,test,P0_online,1,640,C\n")
    with pytest.raises(InputError, match="row 3: .*practice stimulus"):
        read_responses([exp], info)
    fine = tmp_path / "fine.csv"
    fine.write_text("task,phase,stimulus_id,encodes,rt,observer\nchoice,practice,P0_online,1,500,C\n"
                    "choice,test,T0_online,1,640,C\n")
    assert [r.stimulus for r in read_responses([fine], info)] == ["T0_online"]
    twice = [Response("A", "T0_online", 1), Response("A", "T0_online", 0), Response("A", "T0_original", 0)]
    with pytest.raises(InputError, match="answered stimulus 'T0_online' twice"):
        readout(info, twice, n_boot=100, mixed=False)


def test_the_report_does_not_depend_on_the_order_of_the_answers(tmp_path):
    info, _ = read_set(_fake_set(tmp_path / "set"))
    answers = _simulate(6, 0.8, 0.3, seed=3)
    shuffled = [answers[i] for i in np.random.default_rng(0).permutation(len(answers))]
    assert readout(info, answers, n_boot=200, mixed=False) == readout(info, shuffled, n_boot=200, mixed=False)


def test_simulate_and_plan_from_the_command_line(tmp_path, capsys):
    folder = _fake_set(tmp_path / "set")
    sim, truth = tmp_path / "sim.csv", tmp_path / "truth.json"
    entrypoint(["readout", "--stimuli", str(folder), "--simulate", "--out", str(sim), "--observers", "10",
                "--d-prime", "2", "--criterion-sd", "0.4", "--json", str(truth), "--seed", "4"])
    t = json.loads(truth.read_text())
    assert t["parameters"]["n"] == 10 and t["conditional_d_prime"] == 2.0
    info, _ = read_set(folder)
    answers = read_responses([sim], info)
    assert len(answers) == 10 * 2 * N_STIM and {r.observer for r in answers} == {f"S{k:02d}" for k in range(1, 11)}
    assert "P0_online" not in {r.stimulus for r in answers}  # practice is not answered
    plan_json = tmp_path / "plan.json"
    entrypoint(["readout", "--stimuli", str(folder), "--responses", str(sim), "--plan", "--target-ci", "0.9",
                "--json", str(plan_json), "--figures", str(tmp_path / "fig")])
    p = json.loads(plan_json.read_text())["methods"]["online"]
    widths = p["ci_width_median"]
    print(dict(zip(p["n_observers"], widths)), "needed", p["needed"])
    assert widths[0] > widths[-1] and all(a >= b - 0.05 for a, b in zip(widths, widths[1:]))
    assert p["needed"] is not None and widths[p["n_observers"].index(p["needed"])] <= 0.9
    k = p["n_observers"].index(p["needed"])
    assert k == 0 or widths[k - 1] > 0.9
    assert (tmp_path / "fig" / "plan.png").read_bytes()[:4] == b"\x89PNG"
    assert "observers for a mean-d′ 95 % CI" in capsys.readouterr().out


# Continua: psychometric functions per observer (PSE, slope, lapse) and over observers.

LEVELS = np.linspace(0.0, 1.0, 7)


def _continuum_set(folder: Path, n_trials: int = 20, weights: np.ndarray = LEVELS) -> Path:
    """A continuum as readout sees it: n trials, each at every weight (level 0 the control)."""
    folder.mkdir(parents=True, exist_ok=True)
    rows = []
    for i in range(n_trials):
        for k, w in enumerate(weights):
            rows.append({"stimulus": f"T{i}_L{k}", "trial": f"T{i}", "condition": "control" if k == 0 else "altered",
                         "method": "original" if k == 0 else "offline_exact", "display": "normal", "phase": "test",
                         "eps_before": 0.05, "eps_after": 0.05 + 0.9 * w / weights[-1], "level": k, "weight": w})
    with (folder / "conditions.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    (folder / "manifest.json").write_text(json.dumps({"kind": "kinencode-stimuli"}))
    return folder


def _fits_part(fits, part: slice):
    from dataclasses import fields

    from kinencode.stimuli.psychometric import ObserverFits

    return ObserverFits(*(getattr(fits, f.name)[part] for f in fields(fits)))


def test_psychometric_pse_intervals_cover_the_truth_in_0_90_to_0_98_of_200_simulated_studies():
    """The issue's claim: 20 simulated observers at known PSE and slope (7 levels, 20 answers per level and observer,
    lapse 2 %); over 200 studies the per-observer PSE intervals cover each observer's PSE, and the population
    model's interval the population's PSE, in 0.90-0.98 of the cases. The 4,000 observers are fitted at once.
    Measured (seeds 11 / 12 / 13): per observer 0.938 / - / -, population 0.905 / 0.96 / 0.965 (a plain t interval
    over the observers' PSEs: 0.91 / 0.965 / 0.965)."""
    from kinencode.stimuli.psychometric import fit_observers, mixed_model
    from kinencode.stimuli.simulate import PsychometricObservers

    studies, n_obs, repeats = 200, 20, 20
    truth = PsychometricObservers(n=n_obs, pse=0.45, pse_sd=0.1, slope=8.0, slope_sd=0.2, lapse=0.02)
    pse, _, yes = truth.draw(LEVELS, repeats, np.random.default_rng(12), studies=studies)
    fits = fit_observers(LEVELS, yes.reshape(-1, len(LEVELS)), np.full((studies * n_obs, len(LEVELS)), repeats))
    # An observer whose answers jump from none to all between two levels has no finite slope (measured: 2 of 4,000).
    assert fits.converged.mean() > 0.99
    per_observer = np.mean((fits.pse_ci[:, 0] <= pse.ravel()) & (pse.ravel() <= fits.pse_ci[:, 1]))
    models = [mixed_model(_fits_part(fits, slice(s * n_obs, (s + 1) * n_obs))) for s in range(studies)]
    population = np.mean([m["pse_ci"][0] <= truth.pse <= m["pse_ci"][1] for m in models])
    slopes = np.mean([m["slope_ci"][0] <= truth.slope <= m["slope_ci"][1] for m in models])
    print(f"coverage: per observer {per_observer:.3f}, population PSE {population:.3f}, slope {slopes:.3f}")
    assert 0.90 <= per_observer <= 0.98
    assert 0.90 <= population <= 0.98
    assert abs(np.median([m["pse"] for m in models]) - truth.pse) < 0.01


def _crossed_studies(stimulus_sd: float, seed: int, studies: int = 200, n_obs: int = 20, n_trials: int = 20):
    """Simulated studies of a continuum (every level of every trial once per observer), each read by the model over
    observers and trials: (truth, the trials' true shifts (studies, trials), the models)."""
    from kinencode.stimuli.crossed import crossed_model, trial_shifts
    from kinencode.stimuli.psychometric import fit_observers
    from kinencode.stimuli.simulate import PsychometricObservers

    truth = PsychometricObservers(n=n_obs, pse=0.45, pse_sd=0.1, slope=8.0, slope_sd=0.2, lapse=0.02,
                                  stimulus_sd=stimulus_sd)
    trial = np.repeat(np.arange(n_trials), len(LEVELS))
    _, _, shift, yes = truth.draw_crossed(np.tile(LEVELS, n_trials), trial, 1, np.random.default_rng(seed), studies)
    yes = yes.reshape(studies, n_obs, n_trials, len(LEVELS))
    n = np.ones_like(yes)
    fits = fit_observers(LEVELS, yes.sum(2).reshape(-1, len(LEVELS)), n.sum(2).reshape(-1, len(LEVELS)))
    names = [f"T{k}" for k in range(n_trials)]
    return truth, shift, [crossed_model(_fits_part(fits, slice(j * n_obs, (j + 1) * n_obs)),
                                        trial_shifts(LEVELS, yes[j], n[j]), names) for j in range(studies)]


def _covers(interval, value) -> bool:
    return interval[0] <= value <= interval[1]


def test_with_trials_that_shift_the_pse_its_interval_over_observers_and_trials_covers_the_truth():
    """Issue 36's model over observers and stimuli (kinencode.stimuli.crossed): 200 simulated studies of 20 observers
    and 20 trials (7 levels, each level of each trial once per observer, lapse 2 %), each trial shifting every
    observer's PSE alike, the shifts drawn with sd 0.1 (weight units). The population PSE interval counting the
    trials covers the truth in 0.90-0.98 of the studies, and the observers-only interval (mixed_model, the trials
    taken as fixed) less often; each trial's shift interval covers its true shift (from the study's mean trial) in
    0.90-0.98 of the 4,000 cases; the median over the studies of the trials' estimated sd is within 10 % of 0.1.
    Measured (seeds 12 / 11 / 13): crossed 0.930 / 0.965 / 0.965, observers only 0.865 / 0.885 / 0.845, shifts 0.956
    / 0.947 / 0.954, median sd 0.0982 / 0.0970 / 0.0969; 13 s of CPU. With 5 trials (seed 12): 0.920, 0.700, 0.957,
    0.0910."""
    truth, shift, models = _crossed_studies(0.1, seed=12)
    assert all(m is not None for m in models)
    crossed = np.mean([_covers(m["pse_ci"], truth.pse) for m in models])
    observers_only = np.mean([_covers(m["pse_ci_observers_only"], truth.pse) for m in models])
    centred = shift - shift.mean(1, keepdims=True)
    trials = np.mean([_covers(t["shift_ci"], c) for m, row in zip(models, centred) for t, c in zip(m["stimuli"], row)])
    sd = float(np.median([m["stimulus_sd"] for m in models]))
    print(f"coverage of the PSE: over observers and trials {crossed:.3f}, observers only {observers_only:.3f}; "
          f"of the trials' shifts {trials:.3f}; median trials' sd {sd:.4f} (truth 0.1)")
    assert 0.90 <= crossed <= 0.98
    assert observers_only < crossed
    assert 0.90 <= trials <= 0.98
    assert abs(sd - 0.1) < 0.01


def test_with_trials_alike_the_interval_over_observers_and_trials_still_covers_the_truth():
    """The same with no trial effects (the simulation's default): the interval over observers and trials covers the
    population's PSE in 0.90-0.98 of 200 studies, and the trials' sd estimated stays near 0 (median below 0.02).
    Measured (seed 12): 0.955, the observers-only interval 0.955; median sd 0.0086 (5 trials: 0.915, 0.910,
    0.0102)."""
    truth, _, models = _crossed_studies(0.0, seed=12)
    crossed = np.mean([_covers(m["pse_ci"], truth.pse) for m in models])
    sd = float(np.median([m["stimulus_sd"] for m in models]))
    print(f"coverage of the PSE with trials alike: {crossed:.3f}; median trials' sd {sd:.4f}")
    assert 0.90 <= crossed <= 0.98
    assert sd < 0.02


def test_simulated_trial_shifts_are_read_back_from_the_command_line(tmp_path, capsys):
    """--stimulus-pse-sd shifts each trial's levels alike for every observer; the readout's crossed_model gives each
    trial's shift near its truth (from the mean trial) and prints the part over observers and trials."""
    folder = _continuum_set(tmp_path / "set", n_trials=12)
    sim, truth = tmp_path / "sim.csv", tmp_path / "truth.json"
    entrypoint(["readout", "--stimuli", str(folder), "--simulate", "--observers", "30", "--stimulus-pse-sd", "0.15",
                "--out", str(sim), "--json", str(truth), "--seed", "5"])
    t = json.loads(truth.read_text())
    assert t["stimulus_sd"] == 0.15 and sorted(t["stimuli"]) == sorted(f"T{i}" for i in range(12))
    report = tmp_path / "r.json"
    entrypoint(["readout", "--stimuli", str(folder), "--responses", str(sim), "--json", str(report), "--n-boot", "200"])
    cm = json.loads(report.read_text())["psychometric"]["methods"]["offline_exact"]["crossed_model"]
    assert cm["n_stimuli"] == 12 and cm["n_observers"] == 30
    true = np.array([t["stimuli"][s["trial"]] for s in cm["stimuli"]])
    got = np.array([s["shift"] for s in cm["stimuli"]])
    assert np.corrcoef(true, got)[0, 1] > 0.9
    assert np.max(np.abs(got - (true - true.mean()))) < 0.1
    assert cm["pse_ci"][1] - cm["pse_ci"][0] > cm["pse_ci_observers_only"][1] - cm["pse_ci_observers_only"][0]
    assert "offline_exact over observers and trials" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        entrypoint(["readout", "--stimuli", str(folder), "--plan", "--stimulus-pse-sd", "0.1"])
    assert "--plan simulates observers only" in capsys.readouterr().err


def test_the_batched_fit_is_scipys_maximum_likelihood_observer_by_observer():
    """The side-by-side Newton fit finds each observer's maximum: scipy.optimize.minimize (L-BFGS-B, one observer at
    a time) reaches no higher likelihood from the batched fit's own start, nor from the batched fit's answer, where
    it stays (the same PSE)."""
    from scipy import optimize

    from kinencode.stimuli import psychometric as P
    from kinencode.stimuli.simulate import PsychometricObservers

    for link in ("logit", "probit"):
        obs = PsychometricObservers(n=8, lapse=0.04, link=link)
        _, _, yes = obs.draw(LEVELS, 15, np.random.default_rng(3))
        yes = yes[0].astype(float)
        n = np.full_like(yes, 15.0)
        fits = P.fit_observers(LEVELS, yes, n, link=link)
        start = P._start(LEVELS, yes, n)
        for o in range(len(yes)):
            def nll(th, o=o, yes=yes, n=n, link=link):
                f, g = P._nll_grad(th[None], LEVELS, yes[o:o + 1], n[o:o + 1], link)
                return float(f[0]), g[0]

            ref = optimize.minimize(nll, start[o], jac=True, method="L-BFGS-B",
                                    bounds=[(-2, 3), (np.log(1e-2), np.log(1e3)), (-12, 12)])
            ours = np.array([fits.pse[o], np.log(fits.slope[o]), P.special.logit(fits.lapse[o] / P.LAPSE_MAX)])
            assert nll(ours)[0] <= ref.fun + 1e-6
            polish = optimize.minimize(nll, ours, jac=True, method="L-BFGS-B",
                                       bounds=[(-2, 3), (np.log(1e-2), np.log(1e3)), (-12, 12)])
            assert polish.fun >= nll(ours)[0] - 1e-6 and abs(polish.x[0] - fits.pse[o]) < 1e-3


def test_a_continuum_simulated_then_read_from_the_command_line_reports_pse_slope_and_lapse(tmp_path, capsys):
    folder = _continuum_set(tmp_path / "set")
    sim, truth = tmp_path / "sim.csv", tmp_path / "truth.json"
    entrypoint(["readout", "--stimuli", str(folder), "--simulate", "--levels", "7", "--observers", "20", "--pse",
                "0.4", "--slope", "9", "--lapse", "0.03", "--out", str(sim), "--json", str(truth), "--seed", "2"])
    t = json.loads(truth.read_text())
    assert t["pse"] == 0.4 and t["slope"] == 9.0 and len(t["observers"]) == 20
    report = tmp_path / "r.json"
    entrypoint(["readout", "--stimuli", str(folder), "--responses", str(sim), "--json", str(report),
                "--n-boot", "200"])
    p = json.loads(report.read_text())["psychometric"]
    m = p["methods"]["offline_exact"]
    assert m["weights"] == pytest.approx(LEVELS.tolist()) and m["n_answers"] == [20 * 20] * 7
    listed = m["per_observer"]
    assert len(listed) == 20 and {"observer", "pse", "pse_ci", "slope", "slope_ci", "lapse", "lapse_ci", "n"} <= set(
        listed[0])
    # Every observer read back near its own truth (20 answers per level), and the population near the stated one.
    errors = [abs(o["pse"] - t["observers"][o["observer"]]["pse"]) for o in listed]
    assert np.median(errors) < 0.05
    mm = m["mixed_model"]
    assert {"pse", "pse_ci", "slope", "slope_ci", "pse_sd", "method"} <= set(mm)
    assert mm["pse_ci"][0] < 0.4 < mm["pse_ci"][1] and mm["slope_ci"][0] < 9 < mm["slope_ci"][1]
    assert "continuum: PSE" in capsys.readouterr().out


def test_readout_refuses_levels_below_two_or_other_than_the_sets(tmp_path, capsys):
    folder = _continuum_set(tmp_path / "set", n_trials=2)
    for levels, message in (("1", "at least 2"), ("5", "has 7 levels")):
        with pytest.raises(SystemExit) as e:
            entrypoint(["readout", "--stimuli", str(folder), "--simulate", "--levels", levels,
                        "--out", str(tmp_path / "s.csv")])
        assert e.value.code == 2
        assert message in capsys.readouterr().err
        assert not (tmp_path / "s.csv").exists()
    with pytest.raises(InputError, match="not a continuum"):
        from kinencode.stimuli.simulate import PsychometricObservers, simulate_continuum

        simulate_continuum(read_set(_fake_set(tmp_path / "two"))[0], PsychometricObservers())


def test_plan_for_a_continuum_narrows_with_observers_and_answers_per_level(tmp_path, capsys):
    from kinencode.stimuli.plan import plan_continuum
    from kinencode.stimuli.simulate import PsychometricObservers

    result = plan_continuum(PsychometricObservers(), LEVELS, 0.1, draws=12, grid=(4, 8, 16), repeats=(5, 20),
                            progress=False)
    w5, w20 = result["ci_width_median"]["5"], result["ci_width_median"]["20"]
    assert w5[0] > w5[-1] and w20[0] > w20[-1] and all(a > b for a, b in zip(w5, w20))
    need = result["needed"]["20"]
    assert need is None or w20[result["n_observers"].index(need)] <= 0.1
    out = tmp_path / "plan.json"
    entrypoint(["readout", "--stimuli", str(_continuum_set(tmp_path / "set", n_trials=2)), "--plan",
                "--target-ci", "0.15", "--draws", "4", "--json", str(out)])
    assert json.loads(out.read_text())["target_ci"] == 0.15
    assert "answers per level" in capsys.readouterr().out
