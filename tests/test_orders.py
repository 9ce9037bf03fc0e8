"""Per-observer orders: each observer's own, reproduced from the id; a Latin square with its blocks' constraints."""

from __future__ import annotations

import collections

import pytest

from kinencode.stimuli.orders import OBSERVER_ID, OrderDesign, observer_index, observer_order, order_seed

DESIGN = OrderDesign(n_trials=8, n_versions=3, n_displays=2, seed=11)


def _stimuli(order):
    return [(p.display_index, p.trial_index, p.version_index) for p in order]


def test_two_observers_orders_differ_and_each_is_reproduced_from_its_id():
    a, b = observer_order(DESIGN, "S01"), observer_order(DESIGN, "S02")
    assert _stimuli(a) != _stimuli(b)
    assert observer_order(DESIGN, "S01") == a and observer_order(OrderDesign(8, 3, 2, 11), "S02") == b
    assert _stimuli(observer_order(OrderDesign(8, 3, 2, 12), "S01")) != _stimuli(a), "the set's seed matters too"
    assert sorted(_stimuli(a)) == sorted(_stimuli(b)), "the same stimuli, each once"
    # Same Latin-square row (1 and 4, mod 3), other ids: the blocks hold the same versions, in other orders.
    c, d = observer_order(DESIGN, "S01"), observer_order(DESIGN, "S04")
    assert ({(p.block, p.trial_index, p.version_index) for p in c}
            == {(p.block, p.trial_index, p.version_index) for p in d})
    assert _stimuli(c) != _stimuli(d)


@pytest.mark.parametrize("observer", ["S01", "S02", "S03", "anna", "x-9_y"])
def test_every_block_holds_each_trial_once_and_every_trial_is_shown_in_every_version_per_display(observer):
    order = observer_order(DESIGN, observer)
    k, n = DESIGN.n_versions, DESIGN.n_trials
    assert [p.order_index for p in order] == list(range(1, n * k * DESIGN.n_displays + 1))
    blocks = collections.defaultdict(list)
    for p in order:
        blocks[p.block].append(p)
    assert sorted(blocks) == list(range(1, k * DESIGN.n_displays + 1))
    for b, ps in blocks.items():
        assert sorted(p.trial_index for p in ps) == list(range(n)) and {p.display_index for p in ps} == {(b - 1) // k}
    for d in range(DESIGN.n_displays):
        for i in range(n):
            versions = sorted(p.version_index for p in order if p.trial_index == i and p.display_index == d)
            assert versions == list(range(k))
    # The blocks come in order: the normal display first, then each display control.
    assert [p.block for p in order] == sorted(p.block for p in order)


def test_observers_numbered_in_turn_see_each_trial_first_in_each_version_equally_often():
    first = collections.Counter()
    for o in range(1, 1 + 2 * DESIGN.n_versions):
        for p in observer_order(DESIGN, f"S{o:02d}"):
            if p.block == 1:
                first[(p.trial_index, p.version_index)] += 1
    assert set(first.values()) == {2} and len(first) == DESIGN.n_trials * DESIGN.n_versions


def test_the_observer_number_seed_and_id_rules():
    assert observer_index("S07") == 7 and observer_index("lab2-obs0123") == 123
    assert observer_index("anna") == observer_index("anna") != observer_index("anne")
    assert observer_index("a" + "1" * 20) == 111_111_111  # at most 9 digits: the same number in JavaScript
    assert order_seed(0, "S01") != order_seed(1, "S01") != order_seed(0, "S02")
    assert 0 <= order_seed(5, "S01") < 2**32
    assert OBSERVER_ID.fullmatch("Obs_01-a") and OBSERVER_ID.fullmatch("x" * 64)
    assert not any(OBSERVER_ID.fullmatch(bad) for bad in ("", "a b", "../x", "é", "x" * 65, "a/b", "a\n"))
