"""Stimuli: the trial ranking, and a whole exported stimulus set that reloads, checks out and plays.

Uses the embedded study and bundle; without the embedded bundle, a dev pair named by KINENCODE_TEST_STUDY and
KINENCODE_TEST_BUNDLE, else the tests are skipped (they fail under CI=true, as do the video tests without ffprobe).
"""

from __future__ import annotations

import csv
import json
import shutil
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import require

from kinencode import stimuli
from kinencode.alter.online import OnlineConfig
from kinencode.io.atomic import sha256
from kinencode.stimuli import export_stimuli, rank_trials, write
from kinencode.stimuli.orders import ORDER_RULE
from kinencode.stimuli.rank import contrast_sets, ranking


def test_ranking_covers_every_not_encoding_trial_by_each_method_and_is_cached(pair):
    bundle, study = pair
    methods = ("online", "offline_exact")
    t = time.perf_counter()
    rows = rank_trials(bundle, study, methods=methods)
    cold = time.perf_counter() - t
    not_encoding = contrast_sets(bundle, study, 1)[1]
    assert len(rows) == 2 * len(not_encoding)
    assert {r.trial for r in rows} == set(not_encoding.ids)
    assert {r.method for r in rows} == set(methods)
    assert len({(r.trial, r.method) for r in rows}) == len(rows)
    t = time.perf_counter()
    again = rank_trials(bundle, study, methods=methods, sort_by="distance", plausible_only=True)
    assert time.perf_counter() - t < 0.1 * cold + 0.05  # sorting and filtering reuse the cached alterations
    assert again and all(r.plausible and not r.failed for r in again)
    assert [r.distance for r in again] == sorted(r.distance for r in again)
    assert [r.score for r in rows] == sorted((r.score for r in rows), reverse=True)


def test_rows_hold_the_figures_and_the_participants_matched_encoding_trial(pair):
    bundle, study = pair
    rows = rank_trials(bundle, study, methods=("offline_exact",))
    labels = {t.id: t.label for t in study}
    people = {t.id: t.participant for t in study}
    for r in rows[:20]:
        assert 0 <= r.eps_before <= 1 and 0 <= r.eps_after <= 1 and 0 <= r.c <= 1
        assert r.duration > 0 and r.peak_speed > 0 and 0 <= r.peak_time <= r.duration
        assert r.plausible == all(c.passed for c in r.checks)
        if r.matched:
            assert people[r.matched] == r.participant and labels[r.matched] == 1
    # The offline blend with the best c says e_des for every trial (problem (8)'s fallback aside).
    assert np.mean([r.success for r in rows]) > 0.9
    one = rows[0].participant
    assert {r.participant for r in rank_trials(bundle, study, methods=("offline_exact",), participants=[one])} == {one}
    with pytest.raises(ValueError, match="cannot sort by"):
        rank_trials(bundle, study, methods=("offline_exact",), sort_by="nonsense")


def test_online_rows_are_checked_at_t0_and_at_every_change_of_c(pair):
    from kinencode.model.plausibility import switching_instants

    bundle, study = pair
    ranked = ranking(bundle, study, ("online",), 1, OnlineConfig())
    a = next(iter(ranked.alterations.values()))
    s = switching_instants(a)
    assert s[0] == a.t0
    assert set(np.flatnonzero(np.diff(a.c)) + 1) <= set(s.tolist())


def _probe(path: Path) -> dict:
    out = subprocess.run(["ffprobe", "-v", "error", "-select_streams", "v:0", "-count_frames", "-show_entries",
                          "stream=codec_name,pix_fmt,nb_read_frames,width,height,r_frame_rate", "-of", "json",
                          str(path)],
                         check=True, capture_output=True, text=True).stdout
    audio = subprocess.run(["ffprobe", "-v", "error", "-select_streams", "a", "-show_entries", "stream=index",
                            "-of", "json", str(path)], check=True, capture_output=True, text=True).stdout
    return {**json.loads(out)["streams"][0], "audio": json.loads(audio).get("streams", [])}


@pytest.fixture(scope="module")
def exported(pair, tmp_path_factory):
    bundle, study = pair
    out = tmp_path_factory.mktemp("stim") / "set"
    return export_stimuli(bundle, study, out, n=5, methods=("offline_retimed",), fps=50, seed=1, progress=False)


@pytest.fixture(scope="module")
def ffprobe() -> str:
    """The path of ffprobe: skipped when it is not installed, a failure under CI=true."""
    path = shutil.which("ffprobe")
    require(path is not None, "ffprobe is not installed (apt-get install ffmpeg; .ci/run does)")
    return path


needs_ffprobe = pytest.mark.usefixtures("ffprobe")


@needs_ffprobe
def test_export_writes_every_file_and_each_reloads(exported, pair):
    import c3d

    from kinencode.io import read_csv
    from kinencode.io.c3d import read_c3d, read_c3d_analogs

    _, study = pair
    manifest = json.loads((exported / "manifest.json").read_text())
    assert manifest["kind"] == "kinencode-stimuli" and len(manifest["trials"]) == 5
    stims = manifest["stimuli"]
    test = [s for s in stims if s["phase"] == "test"]
    assert len(test) == 10 and {s["method"] for s in test} == {"original", "offline_retimed"}
    practice = [s for s in stims if s["phase"] == "practice"]  # other trials, one version each (issue 23)
    assert len(practice) == 2 and {s["method"] for s in practice} == {"original", "offline_retimed"}
    assert not {s["trial"] for s in practice} & set(manifest["trials"])
    for s in stims:
        files = s["files"]
        assert set(files) == {"csv", "c3d", "joints", "video"}
        tr = read_csv(exported / files["csv"])[0]
        assert tr.n_samples == s["n_samples"]
        with open(exported / files["csv"]) as f:
            header = next(csv.reader(f))
        assert {"x", "y", "z", "vx", "vy", "vz", "c", "eps"} <= set(header)
        if s["method"] == "original":
            orig = study.by_id(s["trial"])
            np.testing.assert_array_equal(tr.position, orig.position)
        rate, analogs = read_c3d_analogs(exported / files["c3d"])
        assert rate == pytest.approx(1 / tr.dt) and {"c", "eps"} <= set(analogs)
        np.testing.assert_allclose(analogs["c"], np.loadtxt(exported / files["csv"], delimiter=",", skiprows=1,
                                                            usecols=header.index("c")))
        with open(exported / files["c3d"], "rb") as f:
            reader = c3d.Reader(f)
            pts = np.array([p[:, :3] for _, p, _ in reader.read_frames()])[:, 0]
        np.testing.assert_allclose(pts / 1000.0, tr.position, atol=2e-5)
        joints = np.loadtxt(exported / files["joints"], delimiter=",", skiprows=1)
        assert joints.shape[0] == tr.n_samples and np.all(np.isfinite(joints))
        info = _probe(exported / files["video"])
        assert info["codec_name"] == "h264" and info["pix_fmt"] == "yuv420p" and info["r_frame_rate"] == "50/1"
        assert int(info["nb_read_frames"]) == round(tr.n_samples * tr.dt * 50) == s["n_frames"]
        assert info["width"] % 2 == 0 and info["height"] % 2 == 0 and info["audio"] == []
    for s in stims:  # kinencode's own C3D reader opens every file too (it cuts the reach by speed)
        assert len(read_c3d(exported / s["files"]["c3d"])) >= 1


def test_manifest_checksums_match_and_conditions_name_every_stimulus(exported):
    manifest = json.loads((exported / "manifest.json").read_text())
    on_disk = {p.relative_to(exported).as_posix() for p in exported.rglob("*") if p.is_file()} - {"manifest.json"}
    assert set(manifest["files"]) == on_disk
    for rel, digest in manifest["files"].items():
        assert sha256(exported / rel) == digest, rel
    assert manifest["bundle"]["fingerprint"] and manifest["settings"]["seed"] == 1
    with open(exported / "conditions.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == len(manifest["stimuli"])
    assert sorted(r["stimulus"] for r in rows) == sorted(s["stimulus"] for s in manifest["stimuli"])
    phases = [r["phase"] for r in rows]
    assert phases == ["practice"] * 2 + ["test"] * 10, "practice rows first"
    test = [r for r in rows if r["phase"] == "test"]
    assert sorted((int(r["trial_index"]), int(r["version_index"])) for r in test) == [(i, v) for i in range(5)
                                                                                       for v in range(2)]
    assert {r["order_rule"] for r in test} == {ORDER_RULE} and {r["display_index"] for r in test} == {"0"}
    c = manifest["counterbalancing"]
    assert (c["n_trials"], c["n_versions"], c["n_displays"], c["seed"]) == (5, 2, 1, 1) and c["rule"] == ORDER_RULE
    for r in rows:
        for col in ("video", "csv", "c3d", "joints"):
            assert not Path(r[col]).is_absolute() and (exported / r[col]).is_file()
        assert r["condition"] == ("control" if r["method"] == "original" else "altered")
        assert r["eps_before"] and r["eps_after"]


@needs_ffprobe
def test_named_trial_with_a_robot_video(pair, tmp_path):
    bundle, study = pair
    trial = next(t for t in study if t.label == 1)  # any trial can be named, even one that already encodes
    out = export_stimuli(bundle, study, tmp_path / "robot", trial_ids=[trial.id], methods=("offline_exact",),
                         robot="panda", video="robot", view="side", fps=30, progress=False)
    manifest = json.loads((out / "manifest.json").read_text())
    phases = [s["phase"] for s in manifest["stimuli"]]
    assert manifest["trials"] == [trial.id] and phases == ["test"] * 2 + ["practice"] * 2
    info = _probe(out / manifest["stimuli"][1]["files"]["video"])
    assert info["codec_name"] == "h264" and info["r_frame_rate"] == "30/1"


def test_a_failure_midway_leaves_no_partial_folder(pair, tmp_path, monkeypatch):
    bundle, study = pair
    calls = []
    real = write.render_video

    def flaky(*args, **kwargs):
        calls.append(1)
        if len(calls) == 2:
            raise RuntimeError("disk full")
        return real(*args, **kwargs)

    monkeypatch.setattr(write, "render_video", flaky)
    with pytest.raises(RuntimeError, match="disk full"):
        export_stimuli(bundle, study, tmp_path / "set", n=1, methods=("offline_table",), progress=False)
    assert len(calls) == 2
    assert list(tmp_path.iterdir()) == []


def test_export_refuses_to_replace_a_folder_that_is_not_a_stimulus_set(pair, tmp_path):
    bundle, study = pair
    precious = tmp_path / "thesis"
    precious.mkdir()
    (precious / "chapter1.tex").write_text("...")
    with pytest.raises(ValueError, match="not a kinencode stimulus folder"):
        export_stimuli(bundle, study, precious, n=1, video="none", progress=False)
    assert (precious / "chapter1.tex").read_text() == "..."


def test_camera_projects_its_target_to_the_image_centre_and_refuses_odd_sizes():
    from kinencode.stimuli.video import VIEWS, Camera, camera_for

    for name in VIEWS:
        for kind in ("point-light", "robot"):
            cam = camera_for(name, kind, (320, 240))
            px, depth = cam.project(np.array(cam.target))
            np.testing.assert_allclose(px, [160, 120], atol=1e-9)
            assert depth > 0
    with pytest.raises(ValueError, match="even"):
        Camera(eye=(0, 1, 0), target=(0, 0, 0), width=321, height=240)


def test_closeness_ranks_usable_rows_first_then_the_closest(pair):
    bundle, study = pair
    rows = rank_trials(bundle, study, methods=("offline_exact",), sort_by="closeness")
    ok = [stimuli.usable(r) for r in rows]
    assert any(ok) and ok == sorted(ok, reverse=True)
    good = [r for r in rows if stimuli.usable(r)]
    assert all(r.success and r.plausible and r.final_distance <= 0.020 for r in good)
    assert [r.distance for r in good] == sorted(r.distance for r in good)


def test_default_export_picks_usable_held_out_stimuli_close_to_the_original(pair, tmp_path):
    """With no methods named, the best available one; with candidates that encode, are plausible and end within
    δ_pos, the chosen trials are such, held out when there are enough, one per participant, and their c is not
    identically 0 (the stimulus is the person's movement blended, not another person's)."""
    bundle, study = pair
    n = 4
    out = export_stimuli(bundle, study, tmp_path / "set", n=n, video="none", progress=False)
    manifest = json.loads((out / "manifest.json").read_text())
    sel = manifest["selection"]
    methods = sel["methods"]
    assert methods == manifest["settings"]["methods"] and len(methods) == 1
    # The candidate giving the most usable stimuli, of those the bundle can run for e_des = 1.
    from kinencode.alter.registry import available_methods
    from kinencode.stimuli.select import BEST_CANDIDATES

    candidates = [m for m in BEST_CANDIDATES if m in available_methods(bundle, 1)]
    counts = {m: sum(stimuli.usable(r) for r in rank_trials(bundle, study, methods=(m,))) for m in candidates}
    assert methods[0] in candidates and counts[methods[0]] == max(counts.values()), (methods, counts)
    assert methods[0] in sel["methods_rule"]
    assert sel["sort_by"] == "closeness" and sel["rule"] == stimuli.SELECTION_RULE
    ranking = rank_trials(bundle, study, methods=methods, sort_by="closeness")
    usable_ids = [r.trial for r in ranking if stimuli.usable(r)]
    assert len(usable_ids) >= n, f"the study gives only {len(usable_ids)} usable candidates by {methods}"
    chosen = sel["chosen"]
    assert [c["trial"] for c in chosen] == manifest["trials"] and len(chosen) == n
    assert all(c["usable"] for c in chosen)
    # Held-out trials first, within the spread over participants: by participant split the held-out trials are a
    # few people's (the test split's), so each of them gives its held-out trials up to the per-person cap.
    held_people = {r.participant for r in ranking if stimuli.usable(r) and r.held_out}
    assert sum(c["held_out"] for c in chosen) >= min(n, len(held_people))
    assert len({c["participant"] for c in chosen}) == min(n, len({r.participant for r in ranking}))
    with open(out / "conditions.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    altered = [r for r in rows if r["condition"] == "altered"]
    assert len(altered) == n
    # Clear stimuli (issue 17): the controls are clear non-encoders, the altered ones clear encoders.
    controls = [float(r["eps_after"]) for r in rows if r["condition"] == "control"]
    assert len(controls) == n and max(controls) < stimuli.CONTROL_MAX, controls
    assert min(float(r["eps_after"]) for r in altered) > stimuli.ALTERED_MIN
    for r in altered:
        assert r["success"] == "1" and r["plausible"] == "1" and float(r["final_distance"]) <= 0.020
        assert float(r["c"]) > 0
        with open(out / r["csv"]) as f:
            header = next(csv.reader(f))
        c = np.loadtxt(out / r["csv"], delimiter=",", skiprows=1, usecols=header.index("c"))
        t0 = manifest["settings"]["online"]["t0"] if methods[0].startswith("online") else 0
        assert np.any(c[t0:] > 0), r["stimulus"]


@pytest.mark.parametrize("hostile", ["../../../pwn", "/tmp/abs", "a\\..\\..\\b", ".."])
def test_a_study_with_hostile_trial_ids_cannot_write_outside_out(pair, tmp_path, hostile):
    """Trial ids are data: an id naming a path writes inside --out under a cleaned name, the manifest keeps the id."""
    from kinencode.trials import TrialSet

    bundle, study = pair
    victim = next(t for t in study if t.label == 0)
    evil = TrialSet([victim.replace(id=hostile) if t.id == victim.id else t for t in study], name="hostile")
    box = tmp_path / "box"
    out = box / "deep" / "stimuli"
    out.parent.mkdir(parents=True)
    export_stimuli(bundle, evil, out, trial_ids=[hostile], methods=("offline_exact",), video="none", progress=False)
    written = [p for p in tmp_path.rglob("*") if p.is_file()]
    assert written and all(p.resolve().is_relative_to(out.resolve()) for p in written), written
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["trials"] == [hostile]
    assert {s["trial"] for s in manifest["stimuli"]} == {hostile}
    for s in manifest["stimuli"]:
        assert all(not Path(f).is_absolute() and ".." not in Path(f).parts for f in s["files"].values())


def test_too_few_clear_trials_is_an_error_that_names_the_thresholds_and_flags_relax_them(pair, tmp_path):
    from kinencode.stimuli.select import Clarity, choose

    bundle, study = pair
    methods = ("offline_exact",)
    with pytest.raises(ValueError, match=r"only \d+ of \d+ candidate trials qualify as clear stimuli for n = 500.*"
                                         r"control eps < 0.1 excludes \d+"):
        export_stimuli(bundle, study, tmp_path / "set", n=500, methods=methods, video="none", progress=False)
    assert not (tmp_path / "set").exists()
    strict = choose(bundle, study, (), 1, methods, 1, OnlineConfig())[3]
    relaxed = choose(bundle, study, (), 1, methods, 1, OnlineConfig(), Clarity(control_max=0.5, altered_min=0.6))[3]
    assert strict["clarity"] == {"control_max": 0.1, "altered_min": 0.9}
    assert relaxed["qualifying_candidates"] > strict["qualifying_candidates"] > 0
    assert strict["excluded_by"]["control eps < 0.1"] > relaxed["excluded_by"].get("control eps < 0.5", 0)
    with pytest.raises(ValueError, match="control_max"):
        Clarity(control_max=0)


def _frames(path: Path) -> np.ndarray:
    import imageio_ffmpeg

    gen = imageio_ffmpeg.read_frames(str(path))
    meta = next(gen)
    w, h = meta["size"]
    return np.stack([np.frombuffer(f, np.uint8).reshape(h, w, 3) for f in gen]).astype(float)


@needs_ffprobe
def test_display_controls_are_inverted_reversed_duration_matched_and_scrambled_videos(pair, tmp_path):
    bundle, study = pair
    trial = next(t for t in study if t.label == 0)
    out = export_stimuli(bundle, study, tmp_path / "set", trial_ids=[trial.id], methods=("offline_exact",),
                         video="robot", robot="panda", fps=20, size=(160, 120), controls=tuple(write.CONTROLS),
                         experiment=None, progress=False)
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["controls"] == write.CONTROLS
    with open(out / "conditions.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 2 * 5 and [int(r["display_index"]) for r in rows] == [0, 0, 1, 1, 2, 2, 3, 3, 4, 4]
    assert manifest["counterbalancing"]["displays"] == ["normal", *write.CONTROLS]
    by = {(r["method"], r["display"]): r for r in rows}
    assert {d for _, d in by} == {"normal", *write.CONTROLS}
    sid = f"{trial.id}_original"
    assert by[("original", "inverted")]["stimulus"] == f"{sid}_inverted"
    assert by[("original", "inverted")]["eps_after"] == by[("original", "normal")]["eps_after"]
    video = {d: _frames(out / by[("original", d)]["video"]) for d in ("normal", *write.CONTROLS)}
    normal = video["normal"]
    assert np.abs(video["inverted"] - normal[:, ::-1]).mean() < 2.0
    assert np.abs(video["inverted"] - normal).mean() > 4 * np.abs(video["inverted"] - normal[:, ::-1]).mean()
    assert len(video["reversed"]) == len(normal)
    assert np.abs(video["reversed"][0] - normal[-1]).mean() < np.abs(video["reversed"][0] - normal[0]).mean()
    stims = {s["stimulus"]: s for s in manifest["stimuli"]}
    median = np.median([stims[f"{trial.id}_{m}"]["n_samples"] * stims[f"{trial.id}_{m}"]["dt"]
                        for m in ("original", "offline_exact")])
    assert len(video["duration_matched"]) == round(median * 20) == stims[f"{sid}_duration_matched"]["n_frames"]
    assert video["scrambled"].shape == normal.shape and np.abs(video["scrambled"] - normal).mean() > 1.0
    assert stims[f"{sid}_scrambled"]["display"] == "scrambled" and stims[sid]["display"] == "normal"
    with pytest.raises(ValueError, match="stick figure"):
        export_stimuli(bundle, study, tmp_path / "x", trial_ids=[trial.id], methods=("offline_exact",),
                       controls=("scrambled",), progress=False)


# Continua (issue 36): K graded stimuli per trial, from the original to the method's movement and past it.


def test_a_continuum_writes_every_level_of_every_trial_with_its_weight_eps_checks_and_ends_on_object(pair, tmp_path):
    from kinencode.stimuli.continuum import BEYOND_MAX, DESIGN
    from kinencode.stimuli.orders import OrderDesign, observer_order

    bundle, study = pair
    k = 7  # weights 0, 0.25, ..., 1.5: level 4 is the method's movement
    out = export_stimuli(bundle, study, tmp_path / "set", n=2, methods=("offline_exact",), levels=k, beyond=True,
                         video="none", progress=False)
    manifest = json.loads((out / "manifest.json").read_text())
    cont = manifest["continuum"]
    weights = np.linspace(0, BEYOND_MAX, k)
    assert [lv["weight"] for lv in cont["levels"]] == pytest.approx(weights.tolist())
    assert cont["design"] == {"offline_exact": DESIGN["offline_exact"]} and cont["beyond"] is True
    test = [s for s in manifest["stimuli"] if s["phase"] == "test"]
    assert len(test) == 2 * k  # failing levels are kept, not dropped
    rows = {r["stimulus"]: r for r in csv.DictReader(open(out / "conditions.csv", newline=""))}
    for s in test:
        c = s["continuum"]
        assert c["level"] == s["level"] and c["weight"] == pytest.approx(weights[s["level"]])
        assert c["eps"] == s["figures"]["eps_after"] and len(c["checks"]) == len(s["checks"]) > 0
        assert c["ends_on_object"] == (s["figures"]["final_distance"] <= 0.020)
        failed = [ch["name"] for ch in c["checks"] if not ch["passed"]]
        assert c["fails"] == failed + ([] if c["ends_on_object"] else ["ends_on_object"])
        assert c["passes"] == (not c["fails"])
        assert float(rows[s["stimulus"]]["weight"]) == pytest.approx(s["weight"])
        assert (out / s["files"]["csv"]).is_file()
    for t in manifest["trials"]:
        mine = sorted((s for s in test if s["trial"] == t), key=lambda s: s["level"])
        assert [s["level"] for s in mine] == list(range(k))
        assert mine[0]["method"] == "original" and mine[0]["condition"] == "control"
        # Level 0 is the person's own movement; the level at weight 1 is the method's movement exactly.
        chosen = next(c for c in manifest["selection"]["chosen"] if c["trial"] == t)
        at_one = next(s for s in mine if s["weight"] == pytest.approx(1.0))
        assert at_one["figures"]["eps_after"] == pytest.approx(chosen["methods"]["offline_exact"]["score"])
        # ε̂ rises from the original towards the method's movement (the blend weight is the method's own c).
        eps = [s["figures"]["eps_after"] for s in mine if s["weight"] <= 1.0]
        assert eps[0] < 0.1 and eps[-1] > 0.9 and eps == sorted(eps)
    judged = [lv["judge_discriminability"] for lv in cont["per_level"]]
    assert len(judged) == k and all(0.0 <= j <= 1.0 for j in judged)
    # Every observer sees every level of every trial once, in an order of their own.
    design = OrderDesign(**{f: manifest["counterbalancing"][f] for f in ("n_trials", "n_versions", "n_displays",
                                                                         "seed")})
    assert design.n_versions == k
    for observer in ("S01", "S02"):
        order = observer_order(design, observer)
        assert sorted((p.trial_index, p.version_index) for p in order) == [(i, j) for i in range(2) for j in range(k)]
    assert [p.version_index for p in observer_order(design, "S01")] != [p.version_index for p in
                                                                        observer_order(design, "S02")]


def test_online_levels_morph_the_velocity_and_level_one_is_the_methods_movement(pair):
    from kinencode.alter.registry import alter
    from kinencode.stimuli.continuum import level_alteration

    bundle, study = pair
    trial = next(t for t in study if t.label == 0)
    base = alter(bundle, trial, "online", e_des=1)
    half = level_alteration(bundle, base, 0.5)
    v_h = np.zeros_like(base.velocity)
    v_h[: trial.n_samples] = trial.velocity
    np.testing.assert_allclose(half.velocity, v_h + 0.5 * (base.velocity - v_h), atol=1e-12)
    np.testing.assert_allclose(half.position, half.human_position + 0.5 * (base.position - base.human_position),
                               atol=1e-9)
    np.testing.assert_allclose(level_alteration(bundle, base, 1.0).velocity, base.velocity, atol=1e-12)


@pytest.mark.parametrize("args, message", [
    (["--levels", "1"], "at least 2"),
    (["--levels", "0"], "at least 2"),
    (["--levels", "5", "--beyond", "--methods", "online_smooth"], "online_smooth has none"),
    (["--beyond", "--methods", "offline_exact"], "give --levels"),
])
def test_bad_levels_are_one_clear_error_before_any_work_and_nothing_is_written(tmp_path, capsys, args, message):
    from kinencode.cli.main import entrypoint

    out = tmp_path / "set"
    t = time.perf_counter()
    with pytest.raises(SystemExit) as e:
        entrypoint(["export", "--out", str(out), "--video", "none", *args])
    assert e.value.code == 2 and message in capsys.readouterr().err
    assert time.perf_counter() - t < 5  # refused before the study or the bundle is loaded
    assert list(tmp_path.iterdir()) == []


def test_practice_stimuli_obey_the_tests_thresholds(pair):
    """Issue 36: `export --n 4` could pick as practice a "control" that ε̂ scores 0.946. Practice trials now pass the
    test's thresholds: a clear control (ε̂ < 0.1) and, by every method, a clear encoder, plausible, on the object."""
    from kinencode.stimuli.select import Clarity, best_methods, choose, practice_trials

    bundle, study = pair
    online = OnlineConfig()
    methods, _ = best_methods(bundle, study, 4, 1, online)
    trials, rows, _, _ = choose(bundle, study, (), 4, methods, 1, online)
    chosen = [t.id for t in trials]
    others = {t for t, _ in rows} - set(chosen)
    unclear = [t for t in others if rows[(t, methods[0])].eps_before >= 0.1]
    assert unclear, "the study has no unclear control to be wrongly picked: the test would prove nothing"
    practice = practice_trials(rows, chosen, methods, 6)
    assert len(practice) == 6 and not set(practice) & set(chosen)
    for t in practice:
        assert rows[(t, methods[0])].eps_before < 0.1
        for m in methods:
            r = rows[(t, m)]
            assert r.score > 0.9 and r.plausible and r.final_distance <= 0.020
    with pytest.raises(ValueError, match="pass the test's thresholds"):
        practice_trials(rows, chosen, methods, len(others))
    relaxed = Clarity(control_max=1.0, altered_min=0.0)  # the thresholds are the caller's: relaxed, more pass
    assert len(practice_trials(rows, chosen, methods, len(practice) + 1, relaxed)) == len(practice) + 1
