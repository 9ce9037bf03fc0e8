"""Eq. (7), problem (8) and Algorithm 1, checked against their literal statements."""

import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

from kinencode import signals
from kinencode.errors import InputError
from kinencode.model import blending, decision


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


@pytest.mark.parametrize("grid", [blending.C_GRID, np.sort(np.r_[0.0, 1.0, np.random.default_rng(5).uniform(size=30)])],
                         ids=["uniform", "non-uniform"])
def test_the_breakpoint_head_equals_the_blended_forward_pass(grid):
    """Each hidden unit is active on one side of its breakpoint in c: summing runs equals relu then dot."""
    from kinencode.model import table_kernel as wkernel

    rng = np.random.default_rng(3)
    z_r, delta = rng.normal(size=(40, 200)), rng.normal(size=(40, 200))
    delta[:, :5] = 0.0  # units whose activity does not depend on c
    c = grid[(grid > 0) & (grid < 1)]
    step = blending._uniform_step(c)
    assert (step > 0) == (grid is blending.C_GRID)
    w, b = rng.normal(size=200), 0.3
    brute = np.maximum(z_r[:, None, :] + c[None, :, None] * delta[:, None, :], 0.0) @ w + b
    scratch, bins = np.empty((4, 200)), np.empty(200, np.int64)
    out = np.empty((40, len(c)))
    for p in range(40):
        wkernel.breakpoint_logits(z_r[p] + delta[p], z_r[p], c, 1.0 / step if step else 0.0, w, b, scratch, bins,
                                  out[p])
    np.testing.assert_allclose(out, brute, rtol=1e-12, atol=1e-11)


def test_a_non_uniform_grid_gives_the_literal_table(toy_study, toy_encoder):
    ne, en = _sets(toy_study)
    grid = np.r_[0.0, np.sort(np.random.default_rng(2).uniform(size=12)), 1.0]
    fast = blending.w_table(toy_encoder, ne[:6], en[:5], grid=grid, progress=False)
    np.testing.assert_array_equal(fast.index, blending.literal_table(toy_encoder, ne[:6], en[:5], grid=grid))


@pytest.mark.parametrize("where", ["inner", "end"])
def test_a_pair_on_the_threshold_is_decided_literally(toy_study, toy_encoder, where):
    """The threshold set to a pair's best score over c > 0 (at an inner c, or at c = 1): the pair is accepted
    exactly on it, no rounding bound can vouch for that comparison, so the pair goes to the literal algorithm, and
    the table still equals it."""
    ne, en = _sets(toy_study)
    rows, cols = ne[:8], en[:3]
    grid = blending.C_GRID
    for i, j in np.ndindex(len(rows), len(cols)):
        s = toy_encoder.predict(blending.blend(rows[i][None], cols[j][None], grid))[1:]
        best = int(np.argmax(s))
        if (best < len(s) - 1) == (where == "inner"):
            break
    else:
        pytest.fail(f"no toy pair has its best score at an {where} c")
    threshold = float(s[best])
    table = blending.w_table(toy_encoder, rows, cols, threshold=threshold, progress=False)
    assert table.rechecked >= 1
    np.testing.assert_array_equal(table.index, blending.literal_table(toy_encoder, rows, cols, threshold=threshold))


def test_a_blend_that_ends_early_is_decided_literally(toy_study, toy_encoder):
    """Equal lengths with opposite last samples: the blend at c = 0.5 is zero there, so Algorithm 1 resamples it
    over one sample less than the pair's duration; that pair is left to the literal algorithm."""
    ne, en = _sets(toy_study)
    grid = np.linspace(0.0, 1.0, 5)  # 0.5 exactly
    v_r = en[0]
    n = signals.signal_length(v_r)
    v_h = signals.pad(ne[0][:n], len(v_r))
    v_h[n - 1] = -v_r[n - 1]
    rows, cols = np.stack([v_h, ne[1]]), np.stack([v_r, en[1]])
    lengths = signals.signal_length(rows), signals.signal_length(cols)
    shorten = blending._blends_that_shorten(rows, cols, *lengths, grid[1:-1])
    assert shorten[0, 0] and shorten.sum() == 1
    assert signals.signal_length(blending.blend(v_h, v_r, 0.5)) == n - 1
    table = blending.w_table(toy_encoder, rows, cols, grid=grid, progress=False)
    assert table.rechecked >= 1
    np.testing.assert_array_equal(table.index, blending.literal_table(toy_encoder, rows, cols, grid=grid))


def test_the_table_refuses_a_grid_or_threshold_it_cannot_honour(toy_study, toy_encoder):
    ne, en = _sets(toy_study)
    for kwargs in ({"grid": np.array([0.0, 0.7, 0.3])}, {"grid": np.array([0.0, 1.5])}, {"threshold": 1.0}):
        with pytest.raises(InputError):
            blending.w_table(toy_encoder, ne[:2], en[:2], progress=False, **kwargs)


def test_the_kernel_runs_where_numba_cannot_write_a_cache():
    """A read-only install and home: numba finds no cache directory; the kernel compiles in memory instead."""
    code = """
import tempfile
def refuse(*args, **kwargs):
    raise PermissionError("read-only")
tempfile.TemporaryFile = refuse  # numba probes every cache directory by writing a temporary file there
import warnings
warnings.simplefilter("error")
import numpy as np
from kinencode.model import table_kernel as wkernel
assert type(wkernel.decide_rows._cache).__name__ == "NullCache", "expected no on-disk cache"
c = np.linspace(0, 1, 50)[1:-1]
out = np.empty(len(c))
wkernel.breakpoint_logits(np.ones(4), -np.ones(4), c, 49.0, np.ones(4), 0.0, np.empty((4, 98)), np.empty(4, np.int64),
                          out)
assert np.allclose(out, 4 * np.maximum(-1 + 2 * c, 0)), out
print("ok")
"""
    env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_")}
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300)
    assert done.returncode == 0 and done.stdout.strip() == "ok", done.stderr


def _dense_scores(encoder, ne, en, i, j, grid, e_des):
    """Scores (pairs, |C|) of pairs (ne[i], en[j]) by a dense float64 forward pass, independent of the kernel: the
    first-layer rows of both signals over the pair's duration (Encoder.features, one duration at a time), blended
    at every inner c, ReLU, the head; the ends are the pure signals' own scores."""
    len_ne, len_en = signals.signal_length(ne), signals.signal_length(en)
    d = np.maximum(len_ne[i], len_en[j])
    z_h, z_r = np.empty((len(i), encoder.config.hidden)), np.empty((len(i), encoder.config.hidden))
    for dur in np.unique(d):
        at = np.flatnonzero(d == dur)
        z_h[at] = encoder.first_layer(encoder.features(ne[i[at]], np.full(len(at), dur)))
        z_r[at] = encoder.first_layer(encoder.features(en[j[at]], np.full(len(at), dur)))
    inner = (grid > 0) & (grid < 1)
    c = grid[inner][None, :, None]
    w, b = encoder.head
    scores = np.empty((len(i), len(grid)))
    scores[:, inner] = decision.score(encoder.from_first_layer(c * z_h[:, None] + (1 - c) * z_r[:, None]), e_des)
    scores[:, grid == 0] = decision.score(encoder.predict(en[j]), e_des)[:, None]
    scores[:, grid == 1] = decision.score(encoder.predict(ne[i]), e_des)[:, None]
    return scores


@pytest.mark.parametrize("e_des", [1, 0])
def test_the_full_study_table_equals_a_dense_float64_evaluation_and_the_literal_algorithm(e_des):
    """The embedded study's whole table (both e_des: 44 460 pairs) against the rule applied to a dense float64
    evaluation of every pair over C, batched; 300 random pairs against Algorithm 1 run literally; and the table
    stored in the embedded bundle."""
    from kinencode.defaults import load_bundle

    bundle = load_bundle(None)
    enc, (ne, en) = bundle.encoder, bundle.sets(e_des)
    table = blending.w_table(enc, ne, en, e_des=e_des, progress=False)
    ii, jj = (a.ravel() for a in np.meshgrid(np.arange(len(ne)), np.arange(len(en)), indexing="ij"))
    for start in range(0, len(ii), 2000):
        i, j = ii[start:start + 2000], jj[start:start + 2000]
        scores = _dense_scores(enc, ne, en, i, j, blending.C_GRID, e_des)
        np.testing.assert_array_equal(table.index[i, j], blending.choose(scores, scores[:, 0], 0.9))
        np.testing.assert_array_equal(table.fallback[i, j], ~(scores >= 0.9).any(axis=-1))
    rng = np.random.default_rng(11 + e_des)
    pick = rng.choice(len(ii), 150, replace=False)
    for i, j in zip(ii[pick], jj[pick]):
        assert table.index[i, j] == blending.literal_table(enc, ne[i:i + 1], en[j:j + 1], e_des=e_des)[0, 0], (i, j)
    np.testing.assert_array_equal(table.index, bundle.tables[e_des].index)
    assert len(np.unique(table.index)) > 10, "a table of few values checks little"


def test_the_kernel_logits_lie_well_within_the_rounding_bound_of_the_literal_ones():
    """The margin that sends a pair to the literal algorithm rests on a bound of how far the kernel's logit and the
    literal forward pass of the blended signal can differ: on 200 pairs of the study the largest difference is
    orders of magnitude below it."""
    from kinencode.defaults import load_bundle
    from kinencode.model import table_kernel as wkernel

    bundle = load_bundle(None)
    enc, (ne, en) = bundle.encoder, bundle.sets(1)
    all_v = np.concatenate([ne, en])
    lengths = signals.signal_length(all_v)
    need = blending._rows_needed(lengths[:len(ne)], lengths[len(ne):], 200)
    with ThreadPoolExecutor(2) as pool:
        z, pos = blending._first_layer_rows(enc, all_v, need, pool)
    bound = blending._logit_error_bound(enc, all_v, np.flatnonzero(pos.max(axis=0) >= 0), len(blending.C_GRID))
    c = blending.C_GRID[1:-1]
    w, b = enc.head
    rng = np.random.default_rng(4)
    worst = 0.0
    for i, j in zip(rng.integers(len(ne), size=200), rng.integers(len(en), size=200)):
        d = max(lengths[i], lengths[len(ne) + j])
        ours = np.empty(len(c))
        wkernel.breakpoint_logits(z[pos[i, d]], z[pos[len(ne) + j, d]], c, 1.0 / blending._uniform_step(c), w, b,
                                  np.empty((4, 200)), np.empty(200, np.int64), ours)
        blends = blending.blend(ne[i][None], en[j][None], c)
        literal = np.maximum(enc.first_layer(enc.features(blends)), 0.0) @ w + b
        worst = max(worst, float(np.abs(ours - literal).max()))
    assert 0.0 < worst < bound / 100, (worst, bound)
