"""The planner: F and the first-target rule pinned by hand, and each method's contract."""

from __future__ import annotations

import itertools
import time

import numpy as np
import pytest

from swarmctl.planner import Problem, Settings, first_target, fitness, randomized_greedy, solve
from swarmctl.planner.construct import nearest_neighbour
from swarmctl.planner.fitness import leg_terms, tour_cost
from swarmctl.planner.ils import Tour
from swarmctl.planner.instances import paper_instance
from swarmctl.planner.lkh import lkh_tour
from swarmctl.planner.refine import neighbour_lists


def two_targets(task_a: float = 1.0, task_b: float = 5.0) -> Problem:
    """A at (300, 400): 500 m from home; B at (300, 0): 300 m; nu = 10 m/s, 0.1 GB/s."""
    return Problem(("A", "B"), np.array([[300.0, 400.0], [300.0, 0.0]]),
                   np.array([task_a, task_b]), theta=0.5, rho=0.5, speed_mps=10.0,
                   rate_gb_per_s=0.1)


def paper(w: int, seed: int) -> Problem:
    inst = paper_instance(w, seed)
    return Problem(tuple(f"T{i}" for i in range(1, w + 1)), inst.east_north_m, inst.task_gb,
                   0.5, 0.5, 20.0, 10.0 / 60)


def test_fitness_by_hand_with_hover() -> None:
    # O->A: 500 m, t_next 50, t_q 0: |dt| 50.  A->B: 400 m, 40 s vs t_q(A) 10 s: 30.
    # B->O: 300 m, 30 s vs t_q(B) 50 s: C8 broken, hover 20 s, |dt| 20.
    # F = 0.5 * 1200 + 0.5 * (50 + 30 + 20) = 650.
    p = two_targets()
    assert fitness(p, [1, 2]) == pytest.approx(650.0)
    legs = leg_terms(p, [1, 2])
    assert legs.hover_s.tolist() == pytest.approx([0.0, 0.0, 20.0])
    assert legs.t_q_s.tolist() == pytest.approx([0.0, 10.0, 50.0])
    # The other way: O->B 30 s: 30; B->A 40 s vs 50 s: hover 10; A->O 50 s vs 10 s: 40.
    assert fitness(p, [2, 1]) == pytest.approx(600.0 + 0.5 * 80.0)
    assert leg_terms(p, [2, 1]).hover_s.tolist() == pytest.approx([0.0, 10.0, 0.0])
    assert tour_cost(p.arc_costs(), [2, 1]) == pytest.approx(640.0)


def test_first_target_is_argmax_task_over_distance() -> None:
    d = two_targets().distances()
    assert first_target(d, np.array([1.0, 5.0])) == 2  # 1/500 < 5/300
    assert first_target(d, np.array([10.0, 5.0])) == 1  # 10/500 = 0.02 > 5/300
    assert first_target(d, np.array([5.0, 3.0])) == 1  # 0.01 = 0.01: tie, file order
    on_home = Problem(("X", "Y"), np.array([[100.0, 0.0], [0.0, 0.0]]), np.array([80.0, 0.5]),
                      0.5, 0.5, 20.0, 1.0)
    assert first_target(on_home.distances(), on_home.task_gb) == 2


def test_nearest_neighbour_follows_the_line() -> None:
    p = Problem(tuple("abcd"), np.array([[30.0, 0], [-5.0, 0], [10.0, 0], [-50.0, 0]]),
                np.zeros(4), 0.5, 0.5, 20.0, 1.0)
    assert nearest_neighbour(p.distances()).tolist() == [2, 3, 1, 4]


def test_randomized_greedy_with_k_at_least_w_is_the_f_greedy() -> None:
    p = paper(12, 3)
    c = p.arc_costs()
    first = first_target(p.distances(), p.task_gb)
    order, cost = randomized_greedy(c, first, k=12, restarts=3, rng=np.random.default_rng(0))
    expect, left = [first], set(range(1, 13)) - {first}
    while left:
        nxt = min(sorted(left), key=lambda q: c[expect[-1], q])
        expect.append(nxt)
        left.remove(nxt)
    assert order.tolist() == expect
    assert cost == pytest.approx(tour_cost(c, order))


def new_tour(p: Problem, nodes: list[int], seed: int = 0) -> Tour:
    """The compiled kernel's tour over a closed node list [0, ..., 0]."""
    return Tour(p.arc_costs(), np.array(nodes[1:-1]), neighbour_lists(p.distances(), 10), seed)


def test_the_kernel_refuses_what_it_would_read_out_of_bounds() -> None:
    """The compiled kernel checks no index, so a tour that is not a permutation of the
    targets, or candidate lists of the wrong shape, are refused before it starts."""
    p = paper(6, 1)
    c, nbrs = p.arc_costs(), neighbour_lists(p.distances(), 4)
    with pytest.raises(ValueError, match="permutation"):
        Tour(c, np.array([1, 2, 3, 4, 5, 5]), nbrs)
    with pytest.raises(ValueError, match="permutation"):
        Tour(c, np.array([1, 2, 3, 4]), nbrs)
    with pytest.raises(ValueError, match="neighbours"):
        Tour(c, np.arange(1, 7), nbrs[:3])
    with pytest.raises(ValueError, match="neighbours"):
        Tour(c, np.arange(1, 7), nbrs + 3)


def test_two_opt_and_or_opt_deltas_match_recomputed_f() -> None:
    p = paper(15, 4)
    c = p.arc_costs()
    rng = np.random.default_rng(1)
    for _ in range(200):
        nodes = [0, *rng.permutation(np.arange(1, 16)).tolist(), 0]
        tour = new_tour(p, nodes)
        before = tour_cost(c, nodes[1:-1])
        if rng.random() < 0.5:
            i = int(rng.integers(0, 14))
            j = int(rng.integers(i + 2, 16))
            delta = tour.two_opt_delta(i, j)
            tour.two_opt(i, j)
            expect = nodes[: i + 1] + nodes[i + 1 : j + 1][::-1] + nodes[j + 1 :]
        else:
            s = int(rng.integers(1, 14))
            e = min(15, s + int(rng.integers(0, 3)))
            g = int(rng.choice([x for x in range(0, 16) if x > e or x < s - 1]))
            delta = tour.or_opt_delta(s, e, g)
            tour.or_opt(s, e, g)
            seg, rest = nodes[s : e + 1], nodes[:s] + nodes[e + 1 :]
            cut = g + 1 if g < s else g - len(seg) + 1
            expect = rest[:cut] + seg + rest[cut:]
        assert tour.nodes == expect
        assert tour.cost == pytest.approx(tour_cost(c, tour.nodes[1:-1]))
        assert delta == pytest.approx(tour.cost - before)


def test_prefix_sums_stay_exact_over_a_long_run_of_moves() -> None:
    """One tour, many moves in a row: each move shifts the reversal prefix sums on one side of
    its window (the shorter). Every delta must still equal the recomputed change of F, at the
    head, the tail and across both."""
    p = paper(60, 8)
    c = p.arc_costs()
    rng = np.random.default_rng(4)
    tour = new_tour(p, [0, *rng.permutation(np.arange(1, 61)).tolist(), 0], seed=4)
    for _ in range(300):
        before = tour.cost
        kind = int(rng.integers(3))
        if kind == 0:
            i = int(rng.integers(0, 59))
            j = int(rng.integers(i + 2, 61))
            delta = tour.two_opt_delta(i, j)
            tour.two_opt(i, j)
        elif kind == 1:
            i, j, k = sorted(int(x) for x in rng.choice(61, size=3, replace=False))
            flips = (bool(rng.integers(2)), bool(rng.integers(2)))
            delta = tour.swap_delta(i, j, k, *flips)
            tour.swap(i, j, k, *flips)
        else:
            tour.double_bridge()
            delta = tour.cost - before
        assert sorted(tour.nodes[1:-1]) == list(range(1, 61))
        assert tour.cost == pytest.approx(tour_cost(c, tour.nodes[1:-1]))
        assert delta == pytest.approx(tour.cost - before, abs=1e-6)


def test_or3opt_and_kick_by_hand() -> None:
    # Three targets due east at 100, 200, 300 m, no tasks, nu = 10: every leg costs
    # 0.5 * D + 0.5 * D / 10 = 0.55 * D. [3, 1, 2] flies 300 + 200 + 100 + 200 = 800 m: F = 440.
    # Or-3opt moving segment [3] behind [1, 2] gives [1, 2, 3]: 600 m, F = 330.
    p = Problem(tuple("abc"), np.array([[100.0, 0], [200.0, 0], [300.0, 0]]), np.zeros(3),
                0.5, 0.5, 10.0, 1.0)
    tour = new_tour(p, [0, 3, 1, 2, 0])
    assert tour.cost == pytest.approx(440.0)
    assert tour.swap_delta(0, 1, 3) == pytest.approx(-110.0)
    tour.swap(0, 1, 3)
    assert tour.nodes == [0, 1, 2, 3, 0] and tour.cost == pytest.approx(330.0)


def test_swaps_reorder_and_reverse_the_segments_they_name() -> None:
    """B = positions i+1..j and C = j+1..k trade places, each flown backwards if flipped: the
    node list after the move is checked against the same move done on a Python list."""
    p = paper(20, 3)
    rng = np.random.default_rng(7)
    for _ in range(200):
        nodes = [0, *rng.permutation(np.arange(1, 21)).tolist(), 0]
        tour = new_tour(p, nodes)
        i, j, k = sorted(int(x) for x in rng.choice(21, size=3, replace=False))
        flip_b, flip_c = bool(rng.integers(2)), bool(rng.integers(2))
        tour.swap(i, j, k, flip_b, flip_c)
        b, c = nodes[i + 1 : j + 1], nodes[j + 1 : k + 1]
        b, c = b[::-1] if flip_b else b, c[::-1] if flip_c else c
        assert tour.nodes == nodes[: i + 1] + c + b + nodes[k + 1 :]
        assert all(tour.positions[x] == m for m, x in enumerate(tour.nodes[1:-1], start=1))


def test_or3opt_kicks_and_undo_keep_f_and_positions_exact() -> None:
    """Or-3opt with and without reversed segments, kicks (some reversed) and their undo keep
    the running F equal to F recomputed from scratch."""
    p = paper(30, 4)
    c = p.arc_costs()
    rng = np.random.default_rng(2)
    for trial in range(100):
        nodes = [0, *rng.permutation(np.arange(1, 31)).tolist(), 0]
        tour = new_tour(p, nodes, seed=trial)
        before = tour.cost
        tour.mark()
        i, j, k = sorted(int(x) for x in rng.choice(31, size=3, replace=False))
        flips = (bool(rng.integers(2)), bool(rng.integers(2)))
        delta = tour.swap_delta(i, j, k, *flips)
        tour.swap(i, j, k, *flips)
        assert tour.cost == pytest.approx(tour_cost(c, tour.nodes[1:-1]))
        assert delta == pytest.approx(tour.cost - before)
        touched = tour.double_bridge()
        assert sorted(tour.nodes[1:-1]) == list(range(1, 31)) and len(touched) == 8
        assert tour.cost == pytest.approx(tour_cost(c, tour.nodes[1:-1]))
        tour.undo()
        assert tour.nodes == nodes and tour.cost == before
        assert all(tour.positions[x] == m for m, x in enumerate(tour.nodes[1:-1], start=1))


def test_kicks_follow_the_seed() -> None:
    """The same seed flies the same kicks; another seed other kicks."""
    p = paper(40, 5)
    nodes = [0, *range(1, 41), 0]
    runs = []
    for seed in (11, 11, 12):
        tour = new_tour(p, nodes, seed)
        runs.append([tour.double_bridge() for _ in range(5)])
    assert runs[0] == runs[1] != runs[2]


def brute_force(p: Problem) -> float:
    c = p.arc_costs()
    return min(tour_cost(c, perm) for perm in itertools.permutations(range(1, p.size + 1)))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_small_instances_reach_the_optimum(seed: int) -> None:
    p = paper(7, seed)
    best = brute_force(p)
    assert fitness(p, solve(p, Settings())) == pytest.approx(best)
    assert fitness(p, solve(p, Settings(method="reference", time_limit_s=0.2))) == \
        pytest.approx(best, rel=1e-6)


def test_methods_return_permutations_and_are_deterministic() -> None:
    p = paper(40, 9)
    for s in (Settings(method="greedy"), Settings(refine=False), Settings(seed=5)):
        a, b = solve(p, s), solve(p, s)
        assert sorted(a.tolist()) == list(range(1, 41))
        assert a.tolist() == b.tolist()


def test_refinement_never_raises_f_and_beats_greedy_at_w50() -> None:
    p = paper(50, 2)
    alg1 = fitness(p, solve(p, Settings(refine=False)))
    refined = fitness(p, solve(p, Settings()))
    greedy = fitness(p, solve(p, Settings(method="greedy")))
    assert refined <= alg1
    assert refined < 0.95 * greedy


def test_alg1_first_stop_is_the_first_target_rule() -> None:
    p = paper(30, 6)
    order = solve(p, Settings(refine=False))
    assert order[0] == first_target(p.distances(), p.task_gb)


@pytest.mark.parametrize(("w", "seed"), [(15, 5501), (25, 5502), (40, 5503)])
def test_default_is_within_half_a_percent_of_lkh3_on_held_out_instances(w: int,
                                                                         seed: int) -> None:
    """Issue 18. Seeds 5501-5503 are held out: the search was tuned on seeds 1000-1009 and
    4000-4299, and docs/planner.md reports on seeds from 81784, 479961, 810536 and 909724 on."""
    p = paper(w, seed)
    c = p.arc_costs()
    lkh = tour_cost(c, lkh_tour(c, runs=10))
    assert tour_cost(c, solve(p, Settings())) <= 1.005 * lkh


def test_independent_runs_leave_a_funnel_that_one_long_run_stays_in() -> None:
    """Round 4 of docs/planner.md: on tuning instance 4217 (W = 50) one run of 10,000 kicks
    stays 0.68 % above LKH-3, while the default's 16 runs of 200 kicks reach it."""
    p = paper(50, 4217)
    c = p.arc_costs()
    lkh = tour_cost(c, lkh_tour(c, runs=10))
    assert tour_cost(c, solve(p, Settings(runs=1, kicks=10_000))) > 1.005 * lkh
    assert tour_cost(c, solve(p, Settings())) <= 1.0001 * lkh


def test_best_keeps_its_budget_and_is_no_worse_than_the_default() -> None:
    """Issue 18: `best` replays the default's runs first, then runs on until time_limit_s."""
    p = paper(30, 5504)
    default = fitness(p, solve(p, Settings()))
    t0 = time.perf_counter()
    order = solve(p, Settings(method="best", time_limit_s=1.5))
    elapsed = time.perf_counter() - t0
    assert sorted(order.tolist()) == list(range(1, 31))
    assert fitness(p, order) <= default + 1e-9
    assert 1.5 <= elapsed < 2.5
