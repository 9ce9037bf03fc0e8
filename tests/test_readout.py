"""Readout: simulated observers of known sensitivity are read back with d′ in its interval; every input form reads."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import norm

from kinencode.cli.main import entrypoint
from kinencode.errors import InputError
from kinencode.stimuli.readout import Response, d_prime, read_responses, read_set, readout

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
    with (folder / "conditions.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    (folder / "manifest.json").write_text(json.dumps({"kind": "kinencode-stimuli",
                                                      "experiment": {"config": {"encodes_key": "f"}}}))
    return folder


def _simulate(n_observers: int, hit: float, fa: float, seed: int = 0) -> list[Response]:
    rng = np.random.default_rng(seed)
    out = []
    for o in range(n_observers):
        for i in range(N_STIM):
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
    assert {"hit_rate", "false_alarm_rate", "d_prime", "d_prime_ci", "criterion"} <= set(report["methods"]["online"])
    assert {"slope", "ci"} <= set(report["eps_slope"]) and isinstance(report["stimuli"], list)
    for name in ("psychometric.png", "d_prime.png", "observer_d_prime.png"):
        assert (tmp_path / "fig" / name).read_bytes()[:4] == b"\x89PNG"
    assert "d′" in capsys.readouterr().out
    (tmp_path / "bad.csv").write_text("observer,stimulus,response,rt_ms\nA,nope,1,800\n")
    with pytest.raises(SystemExit) as e:
        entrypoint(["readout", "--stimuli", str(folder), "--responses", str(tmp_path / "bad.csv")])
    assert e.value.code == 2
