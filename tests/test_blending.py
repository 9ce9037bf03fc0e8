"""Eq. (7), problem (8) and Algorithm 1, checked against their literal statements."""

import numpy as np
import pytest

from kinencode import blending, signals


def _sets(study, horizon=120):
    v = study.velocities(horizon)
    lab = study.labels
    return v[lab == 0], v[lab == 1]


def test_lemma_1_on_real_blends(toy_study):
    ne, en = _sets(toy_study)
    for c in (0.0, 0.3, 0.77, 1.0):
        va = blending.blend(ne[0], en[0], c)
        assert signals.dist(ne[0], va) == pytest.approx(abs(1 - c) * signals.dist(ne[0], en[0]))


def test_vectorised_table_equals_algorithm_1_run_literally(toy_study, toy_encoder):
    ne, en = _sets(toy_study)
    ne, en = ne[:7], en[:6]
    for e_des, (rows, cols) in ((1, (ne, en)), (0, (en, ne))):
        fast = blending.w_table(toy_encoder, rows, cols, e_des=e_des, progress=False, batch_pairs=9)
        slow = blending.literal_table(toy_encoder, rows, cols, e_des=e_des)
        np.testing.assert_array_equal(fast.index, slow)
        assert len(np.unique(fast.index)) > 1, "a table with a single value checks nothing"


def test_best_c_is_the_largest_c_the_clipped_classifier_accepts(toy_study, toy_encoder):
    ne, en = _sets(toy_study)
    checked = 0
    for i in range(6):
        c, eps = blending.best_c(toy_encoder, ne[i], en[i])
        grid = blending.C_GRID
        scores = toy_encoder.predict(blending.blend(ne[i][None], en[i][None], grid))
        k = int(np.flatnonzero(grid == c)[0])
        assert eps == pytest.approx(scores[k])
        if (scores >= 0.9).any():
            assert scores[k] >= 0.9 and np.all(scores[k + 1:] < 0.9)
            checked += 1
        else:  # the reference implementation's fallback: relative to the pure reference's own score
            assert scores[k] >= 0.9 * scores[0] and np.all(scores[k + 1:] < 0.9 * scores[0])
    assert checked >= 3


def test_removing_the_information_mirrors_adding_it(toy_study, toy_encoder):
    ne, en = _sets(toy_study)
    c, eps = blending.best_c(toy_encoder, en[0], ne[0], e_des=0)
    assert eps <= 0.1 or eps <= 1 - 0.9 * (1 - toy_encoder.predict(ne[0]))
    assert toy_encoder.predict(en[0]) > 0.5 and c < 1.0


def test_w_hat_reads_the_table_at_the_projections(toy_study, toy_encoder):
    ne, en = _sets(toy_study)
    table = blending.w_table(toy_encoder, ne, en, progress=False)
    v_h = ne[3] * 1.01
    c, i, j = blending.w_hat(table, ne, en, v_h)
    assert i == 3 and j == signals.proj(v_h, en)[0]
    assert c == blending.C_GRID[table.index[3, j]]


def test_the_breakpoint_head_equals_the_blended_forward_pass():
    """Each hidden unit is active on one side of its breakpoint in c: summing runs equals relu then dot."""
    rng = np.random.default_rng(3)
    z_r, delta = rng.normal(size=(40, 200)), rng.normal(size=(40, 200))
    delta[:, :5] = 0.0  # units whose activity does not depend on c
    c = blending.C_GRID[1:-1]
    w, b = rng.normal(size=200), 0.3
    brute = np.maximum(z_r[:, None, :] + c[None, :, None] * delta[:, None, :], 0.0) @ w + b
    np.testing.assert_allclose(blending._head_on_grid(z_r, delta, c, w, b), brute, rtol=1e-12, atol=1e-11)
