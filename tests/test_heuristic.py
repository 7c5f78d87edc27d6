"""The heuristic solver and double-q's large-U path: feasible, deterministic, near exact."""

from __future__ import annotations

import dataclasses
import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.examples import paper_scenario
from planner.solvers import solve
from planner.solvers.heuristic import candidate_users, heuristic_order, nearest_users
from planner.solvers.solve import LARGE_USERS, SUBPROBLEM_USERS
from planner.timing import Problem, build_problem, skip_unsatisfiable, timeline


def _metric_problem(seed: int, n: int, horizon_s: float = 40.0) -> Problem:
    """Random points in a square (start included), per-user services and deadlines."""
    rng = np.random.default_rng(seed)
    pts = rng.uniform(0.0, 100.0, (n + 1, 2))
    travel = np.linalg.norm(pts[:, None, :] - pts[None, :, :], axis=2) / 10.0
    service = rng.uniform(0.5, 5.0, n)
    deadline = rng.uniform(0.0, horizon_s, n)
    return Problem(tuple(f"u{i}" for i in range(n)), travel, service, deadline, "paper")


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 100_000), n=st.integers(0, 60),
       horizon=st.floats(1.0, 200.0))
def test_every_order_is_feasible_under_the_timeline(seed: int, n: int, horizon: float) -> None:
    p = _metric_problem(seed, n, horizon)
    order = solve(p, "heuristic", seed=seed, episodes=50).order
    assert len(set(order)) == len(order)
    assert all(v.satisfied for v in timeline(p, order))
    assert skip_unsatisfiable(p, order) == order


def _cheapest_insertion(p: Problem) -> list[int]:
    """Plain cheapest insertion, every user at every position each step, checked with
    `timing.timeline`: the least increase of the route's end, lowest user first."""
    route: list[int] = []
    end = 0.0
    while True:
        best: tuple[float, int, int] | None = None
        for j in range(p.n_users):
            if j in route:
                continue
            for pos in range(len(route) + 1):
                visits = timeline(p, [*route[:pos], j, *route[pos:]])
                if all(v.satisfied for v in visits):
                    cand = (visits[-1].done_s - end, j, pos)
                    if best is None or cand < best:
                        best = cand
        if best is None:
            return route
        route.insert(best[2], best[1])
        end += best[0]


@pytest.mark.parametrize("seed", range(12))
def test_construction_is_plain_cheapest_insertion(seed: int) -> None:
    """The lazy greedy (heap of cached costs) picks what rescanning everything picks,
    where the candidate lists hold every position (U <= 21)."""
    p = _metric_problem(100 + seed, 6 + seed, 20.0 + 5.0 * seed)
    got = heuristic_order(p.travel_s, p.service_s, p.deadline_s, seed, iterations=0)
    assert list(got) == _cheapest_insertion(p)


def test_meets_the_exact_optimum_on_most_small_instances() -> None:
    """U = 12..20, own deadlines: the optimum on at least 29 of 30, within 1 % in total."""
    hits, got, best = 0, 0, 0
    for seed in range(30):
        p = _metric_problem(seed, 12 + seed % 9, 60.0)
        h = len(solve(p, "heuristic", seed=seed).order)
        e = len(solve(p, "exact").order)
        assert h <= e
        hits += h == e
        got, best = got + h, best + e
    assert hits >= 29
    assert got >= 0.99 * best


def test_paper_scenarios_within_one_percent_of_exact() -> None:
    got, best = 0, 0
    for seed in range(10):
        p = build_problem(paper_scenario(20, 1000 + seed, origin=None))
        got += len(solve(p, "heuristic", seed=seed).order)
        best += len(solve(p, "exact").order)
    assert got >= 0.99 * best


def test_same_seed_same_order_and_seeds_matter_only_through_the_search() -> None:
    p = _metric_problem(5, 300, 150.0)
    a = solve(p, "heuristic", seed=3)
    b = solve(p, "heuristic", seed=3)
    assert a.order == b.order
    assert a.method == b.method == f"heuristic ({a.episodes} iterations)"


def test_time_limit_stops_a_long_search_with_a_feasible_order() -> None:
    """A behaviour, not a speed target: 10^7 iterations would take hours."""
    p = _metric_problem(2, 400, 300.0)
    t0 = time.perf_counter()
    sol = solve(p, "heuristic", seed=1, episodes=10_000_000, time_limit_s=0.5)
    assert time.perf_counter() - t0 < 10.0
    assert sol.stopped_by_time_limit and "stopped by the time limit" in sol.method
    assert sol.order and all(v.satisfied for v in timeline(p, sol.order))


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan")])
def test_time_limit_must_be_positive(bad: float) -> None:
    with pytest.raises(ValueError, match="time_limit_s"):
        solve(_metric_problem(1, 3), "heuristic", time_limit_s=bad)


def test_double_q_above_large_users_is_never_worse_than_the_heuristic() -> None:
    p = build_problem(paper_scenario(LARGE_USERS + 50, 4, origin=None), "paper")
    dq = solve(p, "double-q", seed=4)
    h = solve(p, "heuristic", seed=4)
    assert len(dq.order) >= len(h.order)
    assert dq.method.startswith("heuristic (") and "then double-q on" in dq.method
    assert all(v.satisfied for v in timeline(p, dq.order))


def test_double_q_at_small_u_is_the_learner() -> None:
    p = build_problem(paper_scenario(10, 4, origin=None), "paper")
    assert solve(p, "double-q", seed=4).method == "double-q (3000 episodes)"


def test_nearest_users_against_a_direct_sort() -> None:
    p = _metric_problem(9, 700)  # more rows than one block
    nbr = nearest_users(p.travel_s, 5)
    both = p.travel_s[1:, 1:] + p.travel_s[1:, 1:].T
    np.fill_diagonal(both, np.inf)
    for j in (0, 255, 256, 699):
        assert np.allclose(both[j, nbr[j]], np.sort(both[j])[:5])
        assert j not in nbr[j]


def test_candidate_users_start_with_the_order_and_stay_servable() -> None:
    p = _metric_problem(4, 200, 60.0)
    order = solve(p, "heuristic", seed=0).order
    nbr = nearest_users(p.travel_s)
    sub = candidate_users(p.travel_s, p.service_s, p.deadline_s, order, nbr,
                          SUBPROBLEM_USERS)
    assert len(sub) == len(set(sub.tolist())) <= SUBPROBLEM_USERS
    assert set(order) <= set(sub.tolist())
    assert np.all(p.travel_s[0, sub + 1] + p.service_s[sub] <= p.deadline_s[sub] + 1e-9)


def _two_regions() -> Problem:
    """12 users on a line east of the start, 1 s apart (the nearest at 1 s), and 15
    users packed 12 s to the west (0.01 s apart); each hold 0.5 s, every deadline 20 s.

    By hand: the western 15 fit (done at 12 + 15 x 0.5 + 14 x 0.01 = 19.64 s), the east
    holds only 12, and any mix is worse (one eastern user first puts the UAV in the west
    at 14.5 s, room for 10 more; the west first leaves no time to fly east). Cheapest
    insertion starts east (1.5 s against 12.5 s added) and fills it; no ruin of a few
    users can move the route west.
    """
    east = [(1.0 + i, 0.0) for i in range(12)]
    west = [(-12.0 - 0.01 * i, 0.0) for i in range(15)]
    pts = np.array([(0.0, 0.0), *east, *west])
    travel = np.linalg.norm(pts[:, None, :] - pts[None, :, :], axis=2)
    n = len(east) + len(west)
    return Problem(tuple(f"u{i}" for i in range(n)), travel, np.full(n, 0.5),
                   np.full(n, 20.0), "paper")


def test_a_restart_elsewhere_reaches_the_better_region() -> None:
    p = _two_regions()
    west = tuple(range(12, 27))
    assert skip_unsatisfiable(p, west) == west  # the hand optimum is feasible
    for seed in (0, 1, 2):
        order = solve(p, "heuristic", seed=seed, episodes=2000).order
        assert skip_unsatisfiable(p, order) == order
        assert len(order) == 15 and set(order) == set(west)


def _end_s(p: Problem, order: tuple[int, ...]) -> float:
    return timeline(p, order)[-1].done_s if order else 0.0


@pytest.mark.parametrize("seed", [1, 4, 8])
def test_more_iterations_never_return_a_worse_route(seed: int) -> None:
    # the schedule is the cycle's, not the run's: a longer run (or time limit) only
    # adds iterations to the same ones, so (served, earliest end) never gets worse
    p = build_problem(paper_scenario(150, seed), "paper")
    p = dataclasses.replace(p, deadline_s=np.full(p.n_users, 40.0))
    nbr = nearest_users(p.travel_s)
    last = (-1, 0.0)
    for its in (0, 150, 400, 700, 1200, 2500):
        order = heuristic_order(p.travel_s, p.service_s, p.deadline_s, seed, its, None, nbr)
        assert skip_unsatisfiable(p, order) == order
        now = (len(order), -_end_s(p, order))
        assert now >= last, f"{its} iterations: {now} after {last}"
        last = now
