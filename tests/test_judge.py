"""The independent judge of realism: chance on movements drawn like the recorded ones, near 1 on doctored ones."""

from __future__ import annotations

import numpy as np
import pytest

from kinencode.errors import InputError
from kinencode.model import judge


def _split(study):
    """Two halves with the same mix of classes (the toy study alternates them)."""
    trials = [t.velocity for t in study]
    return [v for k, v in enumerate(trials) if k % 4 < 2], [v for k, v in enumerate(trials) if k % 4 >= 2]


def test_movements_like_the_recorded_ones_are_not_told_apart(toy_study):
    a, b = _split(toy_study)
    assert judge.discriminability(a, b, dt=toy_study.dt) == pytest.approx(0.5, abs=0.2)


def test_a_step_where_a_signal_ends_is_told_apart(toy_study):
    """The step issue 21 found in the offline blends: a velocity that drops by a third at 70 % of the movement."""
    a, b = _split(toy_study)
    stepped = []
    for v in a:
        v = v.copy()
        v[int(0.7 * len(v)):] *= 0.66
        stepped.append(v)
    assert judge.discriminability(stepped, b, dt=toy_study.dt) >= 0.85


def test_its_features_go_beyond_the_encoders_inputs(toy_study):
    f = judge.features([t.velocity for t in toy_study][:3], toy_study.dt)
    assert f.shape == (3, 6 * judge.N_POINTS + 6) and np.all(np.isfinite(f))


def test_repeating_the_folds_steadies_the_figure(toy_study):
    """One cut into folds moves the figure with the shuffle; the mean over REPEATS cuts moves much less."""
    a, b = _split(toy_study)
    once = [judge.discriminability(a, b, dt=toy_study.dt, seed=s, repeats=1) for s in range(8)]
    repeated = [judge.discriminability(a, b, dt=toy_study.dt, seed=s) for s in range(8)]
    assert judge.REPEATS >= 10
    assert np.std(repeated) < 0.6 * np.std(once), (np.std(repeated), np.std(once))


def test_the_judge_refuses_no_repetition(toy_study):
    a, b = _split(toy_study)
    with pytest.raises(InputError, match="repetition"):
        judge.discriminability(a, b, dt=toy_study.dt, repeats=0)
