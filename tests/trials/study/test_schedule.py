"""Seeded, counterbalanced trial orders."""

import itertools

import pytest

from assistlab.trials.study.schedule import condition_order, trial_seed, williams_square


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 6])
def test_williams_square_is_latin_and_balanced(n):
    rows = williams_square(n)
    assert len(rows) == (2 * n if n % 2 and n > 1 else n)
    for row in rows:
        assert sorted(row) == list(range(n))
    for c in range(n):                       # each condition once per position per n rows
        for pos in range(n):
            assert sum(row[pos] == c for row in rows) == len(rows) // n
    if n > 1:                                # every ordered pair adjacent equally often
        counts = {pair: 0 for pair in itertools.permutations(range(n), 2)}
        for row in rows:
            for a, b in zip(row, row[1:]):
                counts[(a, b)] += 1
        assert len(set(counts.values())) == 1


def test_orders_cover_every_condition_each_repetition():
    for order in ("sequential", "random", "latin-square"):
        seq = condition_order(4, 3, order, study_seed=7, participant=1)
        assert len(seq) == 12
        for r in range(3):
            assert sorted(c for c, rep in seq if rep == r) == [0, 1, 2, 3]


def test_random_order_is_seeded_and_differs_between_participants():
    a = condition_order(5, 2, "random", 7, 0)
    assert a == condition_order(5, 2, "random", 7, 0)
    # each on its own: another participant (same study seed) and another study seed (same
    # participant) both get another order; 5! ** 2 orders make a chance match ~1e-4
    assert a != condition_order(5, 2, "random", 7, 1)
    assert a != condition_order(5, 2, "random", 8, 0)
    # and the participants of one study do not share an order
    orders = [tuple(condition_order(5, 2, "random", 7, p)) for p in range(6)]
    assert len(set(orders)) == 6


def test_latin_square_counterbalances_first_condition_across_participants():
    firsts = [condition_order(4, 1, "latin-square", 0, p)[0][0] for p in range(4)]
    assert sorted(firsts) == [0, 1, 2, 3]


def test_trial_seed_is_a_pure_function_of_its_place():
    assert trial_seed(7, 0, "evaluation", 3) == trial_seed(7, 0, "evaluation", 3)
    seeds = {trial_seed(7, p, ph, i) for p in range(3) for ph in ("acquisition", "evaluation") for i in range(5)}
    assert len(seeds) == 30
