"""Rates pooled over trials, intervals over people (issue 32): the participant bootstrap covers a rate with
participant effects as often as it says, and the trial-level Wilson interval does not."""

from __future__ import annotations

import numpy as np
from scipy.special import expit, logit

from kinencode.model.evaluate import usable_interval
from kinencode.model.scoring import participant_interval

TRUE_LOGIT, PERSON_SD, PEOPLE = logit(0.7), 1.0, 11


def _true_rate() -> float:
    """The population's rate: the mean of the people's own rates."""
    z = np.random.default_rng(99).normal(TRUE_LOGIT, PERSON_SD, 2_000_000)
    return float(expit(z).mean())


def _study(rng: np.random.Generator) -> tuple[np.ndarray, list[str]]:
    """One simulated study: 11 people, each with their own rate and 15-35 trials."""
    flags, who = [], []
    for k in range(PEOPLE):
        rate = expit(rng.normal(TRUE_LOGIT, PERSON_SD))
        n = int(rng.integers(15, 36))
        flags.append(rng.random(n) < rate)
        who += [f"P{k:02d}"] * n
    return np.concatenate(flags), who


def test_the_participant_bootstrap_covers_a_rate_with_participant_effects():
    truth = _true_rate()
    rng = np.random.default_rng(0)
    covered, wilson, repetitions = 0, 0, 300
    for r in range(repetitions):
        flags, who = _study(rng)
        low, high = participant_interval(flags, who, seed=r, resamples=999)
        covered += low <= truth <= high
        w_low, w_high = usable_interval(int(flags.sum()), len(flags))
        wilson += w_low <= truth <= w_high
    assert 0.90 <= covered / repetitions <= 0.98, covered / repetitions
    assert wilson / repetitions < covered / repetitions - 0.15, (wilson / repetitions, covered / repetitions)


def test_an_interval_over_one_person_says_nothing_is_known_of_others():
    assert participant_interval([True, False, True], ["A", "A", "A"]) == [0.0, 1.0]


def test_people_at_one_rate_give_that_rate():
    assert participant_interval([True, False, True, False], ["A", "A", "B", "B"]) == [0.5, 0.5]
