"""Cross-validation by participant (issue 32): every participant tested once, rates pooled over people with
intervals over people, folds cached and never read back stale."""

from __future__ import annotations

import json

import numpy as np
import pytest

from kinencode.errors import InputError
from kinencode.model import crossval
from kinencode.model.crossval import CVConfig, cross_validate, participant_folds


@pytest.fixture(scope="module")
def small_study():
    """Six of the embedded study's participants, every labelled reach of theirs: those whose fear a judge trained on
    the others reads best (test_judge), so that ε̂ trained on three of them still accepts references of each class."""
    from kinencode.defaults import load_study
    from kinencode.trials import TrialSet

    people = {"P008", "P009", "P011", "P012", "P013", "P016"}
    return TrialSet([t for t in load_study().labelled() if t.participant in people], name="small")


@pytest.fixture(scope="module")
def config():
    from kinencode.model.encoder import EncoderConfig

    return CVConfig(k=3, corrector=False, permutations=5, methods=("offline_retimed", "online_smooth"),
                    encoder=EncoderConfig(repetitions=1, patience=300, seed=0))


@pytest.fixture(scope="module")
def cv_run(small_study, config, tmp_path_factory):
    folder = tmp_path_factory.mktemp("cv")
    return folder, cross_validate(small_study, config, e_des=1, folder=folder, progress=False, workers=2)


def test_every_participant_is_in_exactly_one_fold(small_study):
    people = sorted(set(small_study.participants.tolist()))
    for k in (2, 3, 0):
        folds = participant_folds(small_study, k, seed=4)
        assert sorted(p for f in folds for p in f) == people
        assert len(folds) == (len(people) if k == 0 else k)
    assert participant_folds(small_study, 3, seed=4) == participant_folds(small_study, 3, seed=4)


@pytest.mark.parametrize("k", [1, 7, -1])
def test_an_impossible_fold_count_is_refused(small_study, k):
    with pytest.raises(InputError, match="folds over its 6 participants"):
        participant_folds(small_study, k)


def test_the_report_tests_every_participant_once_and_pools_their_trials(cv_run, small_study):
    _, report = cv_run
    people = sorted(set(small_study.participants.tolist()))
    assert sorted(p for f in report["cv"]["folds"] for p in f) == people
    neutral = sum(1 for t in small_study if t.label == 0)
    for name, m in {**report["methods"], **report["baseline"]}.items():
        assert m["n"] == neutral, name  # every neutral trial of every participant altered once
        assert sorted(m["per_participant"]) == people
        pooled = sum(v["usable_rate"] * v["n"] for v in m["per_participant"].values()) / m["n"]
        assert m["usable_rate"] == pytest.approx(pooled)
        assert sum(f["n"] for f in m["per_fold"]) == m["n"]
        for rate in ("usable_rate", "success_rate", "final_position_rate", "plausible_rate", "judge_encodes",
                     "discriminability"):
            low, high = m[f"{rate}_ci"]
            assert low <= m[rate] + 1e-12 and m[rate] <= high + 1e-12, (name, rate)
        assert 0.0 <= m["discriminability"] <= 1.0 and 0.0 < m["discriminability_p"] <= 1.0
    assert "reference_retimed" in report["baseline"] and report["baseline"]["reference_retimed"]["mean_c"] == 0.0
    assert report["unaltered"]["n"] == neutral and report["recorded"]["n"] == len(small_study) - neutral
    assert 0.0 <= report["classifier"]["balanced_accuracy"] <= 1.0
    json.dumps(report)  # the CLI writes it as JSON


def test_a_cached_run_is_read_back_without_training(cv_run, small_study, config, monkeypatch):
    """The fixture's run went through worker processes (one per core); read back here, in this process, nothing is
    trained again and the report is the same."""
    folder, report = cv_run
    import kinencode.model.train as train

    monkeypatch.setattr(train, "train_bundle", lambda *a, **k: pytest.fail("a cached fold was trained again"))
    again = cross_validate(small_study, config, e_des=1, folder=folder, progress=False, workers=1)
    assert again["methods"] == report["methods"] and again["cv"]["folds"] == report["cv"]["folds"]
    assert again["recorded"] == report["recorded"] and "usable_rate" in again["recorded"]


def test_the_recorded_row_is_the_peoples_own_movements_judged_as_a_methods_are(cv_run, small_study, config):
    """Each fold's record of its test people's recorded fear: within the very ranges the fold judges alterations
    against, and usable when the fold's ε̂ also reads it as fear; a fold cached before the record has no such row."""
    from kinencode.model.bundle import load_bundle
    from kinencode.model.decision import SUCCESS_THRESHOLD
    from kinencode.model.evaluate import judging_ranges, validation_trials
    from kinencode.model.plausibility import check

    folder, report = cv_run
    folds = participant_folds(small_study, config.k, seed=config.seed)
    plausible, usable = [], []
    results = []
    for f, fold in enumerate(folds):
        result = crossval._read_fold(folder / f"fold_{f:02d}", crossval._fold_key(small_study, fold, config))
        results.append(result)
        bundle = load_bundle(folder / f"fold_{f:02d}" / "bundle")
        trials, _ = validation_trials(bundle, small_study, 1)
        ranges = judging_ranges(bundle, small_study, trials, True)
        eps = dict(zip(result.classifier["ids"], result.classifier["eps"]))
        fear = [t for t in small_study.labelled() if t.participant in fold and t.label == 1]
        assert list(result.recorded_plausible[1]) == [t.id for t in fear]
        for t in fear:
            ok = all(c.passed for c in check(t, ranges))
            assert result.recorded_plausible[1][t.id] == ok, t.id
            plausible.append(ok)
            usable.append(ok and eps[t.id] > SUCCESS_THRESHOLD)
    assert report["recorded"]["plausible_rate"] == pytest.approx(np.mean(plausible))
    assert report["recorded"]["usable_rate"] == pytest.approx(np.mean(usable))
    for r in results:
        r.recorded_plausible = None
    old = crossval.pooled_report(small_study, results, config, 1)
    assert "usable_rate" not in old["recorded"]
    assert crossval.cv_table(old)[-1].startswith(f"| their recorded movements that encode (n = {old['recorded']['n']}) "
                                                 "| — | — | — | — |")


def test_a_fold_of_other_settings_or_code_is_not_read_back(cv_run, small_study, config, monkeypatch):
    folder, _ = cv_run
    fold = participant_folds(small_study, config.k, seed=config.seed)[0]
    key = crossval._fold_key(small_study, fold, config)
    assert crossval._read_fold(folder / "fold_00", key) is not None
    monkeypatch.setattr(crossval, "code_fingerprint", lambda: "another version of the code")
    assert crossval._read_fold(folder / "fold_00", crossval._fold_key(small_study, fold, config)) is None
    monkeypatch.undo()
    relabelled = small_study.subset(np.arange(len(small_study)))
    relabelled.trials[0] = relabelled.trials[0].replace(metadata={**relabelled.trials[0].metadata, "phase": "x"})
    assert crossval._fold_key(relabelled, fold, config)["study"] != key["study"]


def test_no_test_participant_sets_a_range(cv_run, small_study, config):
    """The ranges a fold judges plausibility against come from the other participants only, every label."""
    from kinencode.model.bundle import load_bundle
    from kinencode.model.evaluate import judging_ranges, validation_trials
    from kinencode.model.plausibility import HumanRanges

    folder, report = cv_run
    bundle = load_bundle(folder / "fold_00" / "bundle")
    tested = set(report["cv"]["folds"][0])
    assert set(bundle.split["test_participants"]) == tested
    trials, held = validation_trials(bundle, small_study, 1)
    others = small_study.subset([i for i, t in enumerate(small_study) if t.participant not in tested])
    assert judging_ranges(bundle, small_study, trials, held) == HumanRanges.from_trials(others)


def test_the_classifiers_vectorised_interval_is_the_per_resample_one():
    """ε̂'s balanced accuracy and its interval over people from each person's counts are the floats of the figure
    recomputed on every resample's trials (a person of one class included)."""
    from scipy.stats import bootstrap

    rng = np.random.default_rng(5)
    who = np.array([f"P{k}" for k in rng.integers(0, 5, 80)])
    labels = (rng.random(80) < 0.5).astype(int)
    labels[who == "P4"] = 0
    eps = rng.random(80)
    records = [{"labels": labels[:40].tolist(), "eps": eps[:40].tolist(), "participants": who[:40].tolist()},
               {"labels": labels[40:].tolist(), "eps": eps[40:].tolist(), "participants": who[40:].tolist()}]
    said, people = eps > 0.5, sorted(set(who.tolist()))

    def balanced(idx):
        take = np.concatenate([np.flatnonzero(who == people[int(k)]) for k in idx])
        lab, s = labels[take], said[take]
        return 0.5 * (np.mean(s[lab == 1]) + np.mean(~s[lab == 0])) if len(set(lab.tolist())) == 2 else np.nan

    expected = bootstrap((np.arange(len(people)),), balanced, vectorized=False, n_resamples=999, method="percentile",
                         random_state=np.random.default_rng(0)).confidence_interval
    got = crossval._classifier(records)
    assert got["balanced_accuracy"] == balanced(np.arange(len(people)))
    assert got["balanced_accuracy_ci"] == [float(v) for v in expected]
