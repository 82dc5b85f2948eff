"""The seeded draws of the random strategy: repeatable, spread out, and a true shuffle."""

from __future__ import annotations

from collections import Counter

from services.planner.draws import Draws


def test_the_same_seed_draws_the_same_and_neighbouring_seeds_differ():
    assert [Draws(7).randrange(1000) for _ in range(3)] == [Draws(7).randrange(1000)] * 3
    a, b = Draws(7), Draws(7)
    assert [a.randrange(100) for _ in range(50)] == [b.randrange(100) for _ in range(50)]
    firsts = {Draws(seed).randrange(1_000_000) for seed in range(200)}
    assert len(firsts) > 190


def test_draws_cover_the_range_evenly():
    d = Draws(1)
    counts = Counter(d.randrange(6) for _ in range(60_000))
    assert set(counts) == set(range(6))
    assert all(9_000 < n < 11_000 for n in counts.values()), counts


def test_shuffle_is_a_permutation_and_every_order_occurs():
    orders = Counter()
    for seed in range(6_000):
        items = ["a", "b", "c"]
        Draws(seed).shuffle(items)
        assert sorted(items) == ["a", "b", "c"]
        orders[tuple(items)] += 1
    assert len(orders) == 6 and all(800 < n < 1_200 for n in orders.values()), orders


def test_no_seed_draws_from_the_system():
    assert len({Draws().randrange(1 << 30) for _ in range(20)}) > 15
