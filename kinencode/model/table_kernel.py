"""The compiled inner loop of the w̃ table (:func:`kinencode.model.blending.w_table`): one pass per pair, numba.

For a pair (row i of D_¬e, column j of D_e) the kernel reads the two cached first-layer rows at the blend's duration,
computes the head's logit at every inner grid value from each hidden unit's breakpoint in c (two histograms and
their prefix and suffix sums instead of the (|C|, hidden) blend), and runs the rule of problem (8) from the top of the
grid down, comparing logits with the logit of the threshold (the sigmoid is monotone, so no exp per grid value).

The loops are written for the compiler: the per-unit loop has no branches (it vectorises), and values read from one
array are held in locals before another array is written (numba cannot tell that two arrays do not overlap, so
otherwise it reloads them; that alone doubled the time per pair).

Every comparison that decides a pair is also checked against a margin: a pair where a logit (or a pure score) lies
within the caller's rounding bound of its threshold is flagged ``near``, and the caller decides it by Algorithm 1 run
literally. That is what keeps the table identical to :func:`kinencode.model.blending.literal_table` although the two sum
in different orders.

Compiled on first use and cached on disk (:func:`kinencode._numba.compiled`). The functions release the GIL, so
the caller runs blocks of rows on several threads.
"""

from __future__ import annotations

import numpy as np

from kinencode._numba import compiled

__all__ = ["breakpoint_logits", "decide_rows"]


@compiled
def _units_uniform(z_h, z_r, c, inv_step, w, bins, terms_a, terms_b):
    """Per hidden unit: its histogram bin (``bins``) on a uniform grid, by arithmetic, and its two head terms w·z_r
    and w·delta. One loop of selects without branches, which the compiler vectorises.

    The bin is m, the count of grid values at or below the unit's breakpoint ``−z_r/delta``, for a unit active
    above it (delta > 0), and len(c) + 1 + m for one active at or below it (delta < 0). Near a grid value m may be
    off by one through rounding; the unit's pre-activation is then a rounding error there, which the caller's bound
    covers. A unit with delta = 0 is active everywhere (z_r > 0: m = 0) or nowhere (m = len(c)).
    """
    n_c = len(c)
    top, c0 = float(n_c), c[0]  # read once: the stores below might alias c, as far as the compiler knows
    for h in range(len(w)):
        r = z_r[h]
        d = z_h[h] - r
        m = min(max((-r / (d if d != 0.0 else 1.0) - c0) * inv_step + 1.0, 0.0), top)  # ±inf clamped too
        m = m if d != 0.0 else (0.0 if r > 0.0 else top)
        bins[h] = int(m) + (n_c + 1 if d < 0.0 else 0)
        terms_a[h] = w[h] * r
        terms_b[h] = w[h] * d


@compiled(inline=True)
def _units_sorted(z_h, z_r, c, w, bins, terms_a, terms_b):
    """:func:`_units_uniform` on any ascending grid: m by binary search."""
    n_c = len(c)
    for h in range(len(w)):
        r = z_r[h]
        d = z_h[h] - r
        m = np.searchsorted(c, -r / d, side="right") if d != 0.0 else (0 if r > 0.0 else n_c)
        bins[h] = m + (n_c + 1 if d < 0.0 else 0)
        terms_a[h] = w[h] * r
        terms_b[h] = w[h] * d


@compiled
def breakpoint_logits(z_h, z_r, c, inv_step, w, b, scratch, bins, out):
    """Logits ``b + w·relu(z_r + c_g·(z_h − z_r))`` of one pair at every grid value c_g (ascending), into ``out``.

    A hidden unit's pre-activation is linear in c, so it is active on one side of its breakpoint: above it (grid
    indices ≥ m) when delta > 0, at or below it (indices < m) when delta < 0. Its terms go into bin m of the "above"
    histogram or of the "below" one; a prefix sum over the first and a suffix sum over the second give every grid
    value's logit: O(hidden + |C|). ``scratch`` is (4, max(hidden, 2·len(c) + 2)) floats, ``bins`` one int per unit.
    """
    n_c = len(c)
    terms_a, terms_b, hist_a, hist_b = scratch[0], scratch[1], scratch[2], scratch[3]
    if inv_step > 0.0:
        _units_uniform(z_h, z_r, c, inv_step, w, bins, terms_a, terms_b)
    else:
        _units_sorted(z_h, z_r, c, w, bins, terms_a, terms_b)
    hist_a[: 2 * n_c + 2] = 0.0
    hist_b[: 2 * n_c + 2] = 0.0
    for h in range(len(w)):
        m, a, s = bins[h], terms_a[h], terms_b[h]  # loaded once: the histogram's stores might alias them
        hist_a[m] += a
        hist_b[m] += s
    # Below: a unit in bin m is active at the indices g < m, so index g sums the bins above g (a suffix sum).
    below_a, below_b = 0.0, 0.0
    for g in range(n_c - 1, -1, -1):
        below_a += hist_a[n_c + 2 + g]
        below_b += hist_b[n_c + 2 + g]
        out[g] = below_a + c[g] * below_b
    above_a, above_b = b, 0.0
    for g in range(n_c):
        above_a += hist_a[g]
        above_b += hist_b[g]
        out[g] += above_a + c[g] * above_b


@compiled(inline=True)
def _scan(y, lo, s_lo, s_hi, has_hi, rule):
    """The largest grid index the threshold accepts, or −1, and whether a deciding comparison was within its margin.

    ``rule`` is (t, logit(t), margin in logit, margin in score). Grid index lo + k holds the inner logit y[k]; index 0
    is the reference (score ``s_lo``) when lo = 1, the last index the human (score ``s_hi``) when ``has_hi``.
    The comparisons are those of Algorithm 1, from the top down, ending at the first accepted value.
    """
    t, logit_t, margin_x, margin_s = rule[0], rule[1], rule[2], rule[3]
    near = False
    if has_hi:
        near = abs(s_hi - t) <= margin_s
        if s_hi >= t:
            return lo + len(y), near
    for k in range(len(y) - 1, -1, -1):
        near |= abs(y[k] - logit_t) <= margin_x
        if y[k] >= logit_t:
            return lo + k, near
    if lo == 1:
        near |= abs(s_lo - t) <= margin_s
        if s_lo >= t:
            return 0, near
    return -1, near


@compiled
def decide_rows(row_start, row_stop, z, pos, lengths, n_rows, s_pure, c, inv_step, lo, has_hi, w, b, rules,
                index, fallback, near):
    """Decide every pair of table rows row_start … row_stop − 1 into ``index``, ``fallback`` and ``near`` (N_ne, N_e).

    ``z`` holds the cached first-layer rows and ``pos[s, d]`` the row of signal s (rows of D_¬e first, then the
    columns of D_e) at duration d; ``lengths`` and ``s_pure`` are every signal's length and pure score; ``w``, ``b``
    the head, negated for e_des = 0 so that a larger logit always means a higher score; ``c`` the inner grid values
    (``inv_step`` > 0 if uniform) at grid indices lo …; ``rules[0]`` the threshold's (t, logit, margins),
    ``rules[1 + j]`` those of column j's relative threshold (the fallback, t = threshold · its pure score).
    """
    n_cols = index.shape[1]
    hidden = len(w)
    scratch = np.empty((4, max(hidden, 2 * len(c) + 2)))
    bins = np.empty(hidden, dtype=np.int64)
    y = np.empty(len(c))
    for i in range(row_start, row_stop):
        for j in range(n_cols):
            col = n_rows + j
            d = max(lengths[i], lengths[col])
            breakpoint_logits(z[pos[i, d]], z[pos[col, d]], c, inv_step, w, b, scratch, bins, y)
            k, nr = _scan(y, lo, s_pure[col], s_pure[i], has_hi, rules[0])
            fb = k < 0
            if fb:
                k, nr_fb = _scan(y, lo, s_pure[col], s_pure[i], has_hi, rules[1 + j])
                nr |= nr_fb
            index[i, j] = max(k, 0)  # c = 0 is the reference itself: the fallback accepts at least index 0
            fallback[i, j] = fb
            near[i, j] = nr
