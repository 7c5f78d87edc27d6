"""Solvers on asymmetric travel times (wind), with and without the triangle inequality.

With wind a leg into the wind takes longer than the same leg with it, so
travel_s[a, b] != travel_s[b, a] (row = from, column = to). Two kinds of matrices:

* `wind`: points in a plane, ground speed along the leg under a steady wind
  (u = w_along + sqrt(Va^2 - w_cross^2), capped at the commanded speed) plus a constant
  overhead per leg. These obey the directed triangle inequality.
* `random`: arbitrary non-negative asymmetric matrices, which break it (a detour can be
  faster than the direct leg).

The reference is `_best_count` and `_on_time`, written here from the model alone
(served back to back from the start, t_i = arrival + service <= T_i with a 1 ns slack,
docs/model.md), not with the package's timeline; `satisfied_count` is checked against it.
"""

from __future__ import annotations

import importlib
import itertools
from collections.abc import Sequence
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from planner.solvers import ALGORITHMS, solve
from planner.timing import Problem, satisfied_count

# the module, which `planner.solvers.solve` (the function) hides as an attribute
solve_module = importlib.import_module("planner.solvers.solve")

SLACK_S = 1e-9  # the model's deadline slack (docs/model.md, "Satisfaction")


# ------------------------------------------------------------------ independent reference


def _on_time(p: Problem, order: Sequence[int]) -> list[bool]:
    """Per user of `order`, whether it finishes in time when all are flown to in turn."""
    t, here, out = 0.0, 0, []
    for i in order:
        t = t + float(p.travel_s[here, i + 1]) + float(p.service_s[i])  # from here to i
        out.append(t <= float(p.deadline_s[i]) + SLACK_S)
        here = i + 1
    return out


def _best_count(p: Problem) -> int:
    """Most users served in time: every ordered subset, largest first."""
    for k in range(p.n_users, 0, -1):
        if any(all(_on_time(p, perm)) for perm in itertools.permutations(range(p.n_users), k)):
            return k
    return 0


# ------------------------------------------------------------------------------ instances


def _wind_travel(pts_m: np.ndarray, wind_m_s: float, wind_dir_rad: float,
                 airspeed_m_s: float, commanded_m_s: float, overhead_s: float) -> np.ndarray:
    """Leg times (s), row = from: distance / ground speed + overhead, 0 on the diagonal.

    The UAV holds its track against a steady wind: of its airspeed Va, what cancels the
    crosswind is lost, so the ground speed is w_along + sqrt(Va^2 - w_cross^2), flown
    at most at the commanded speed. Needs wind < Va.
    """
    w = wind_m_s * np.array([np.cos(wind_dir_rad), np.sin(wind_dir_rad)])
    diff = pts_m[None, :, :] - pts_m[:, None, :]  # [a, b] = b - a: the leg a -> b
    dist = np.linalg.norm(diff, axis=2)
    unit = diff / np.where(dist > 0.0, dist, 1.0)[:, :, None]
    along = unit @ w
    cross = unit[:, :, 0] * w[1] - unit[:, :, 1] * w[0]
    ground = np.minimum(along + np.sqrt(airspeed_m_s**2 - cross**2), commanded_m_s)
    travel = dist / ground + overhead_s
    np.fill_diagonal(travel, 0.0)
    return travel


def _wind_problem(seed: int, n: int) -> Problem:
    rng = np.random.default_rng(seed)
    airspeed = rng.uniform(8.0, 20.0)
    travel = _wind_travel(rng.uniform(0.0, 300.0, (n + 1, 2)),
                          rng.uniform(0.2, 0.8) * airspeed, rng.uniform(0.0, 2 * np.pi),
                          airspeed, rng.uniform(0.9, 1.5) * airspeed, rng.uniform(0.0, 3.0))
    service = rng.uniform(0.5, 8.0, n)
    # deadlines from "hardly anyone" to "most users fit"
    deadline = rng.uniform(0.1, 1.0, n) * n * float(np.median(travel[travel > 0]) + 4.0)
    return Problem(tuple(f"u{i}" for i in range(n)), travel, service, deadline, "paper")


def _random_problem(seed: int, n: int) -> Problem:
    """Independent random legs: some near zero, some 10x longer, so detours often win."""
    rng = np.random.default_rng(seed)
    travel = rng.exponential(5.0, (n + 1, n + 1))
    travel[rng.random((n + 1, n + 1)) < 0.25] *= 10.0
    travel[rng.random((n + 1, n + 1)) < 0.1] = 0.0
    np.fill_diagonal(travel, 0.0)
    service = rng.uniform(0.0, 3.0, n)
    deadline = rng.uniform(0.0, 8.0 * n, n)
    return Problem(tuple(f"u{i}" for i in range(n)), travel, service, deadline, "paper")


MAKERS = {"wind": _wind_problem, "random": _random_problem}


def _breaks_triangle(travel: np.ndarray) -> bool:
    via = (travel[:, :, None] + travel[None, :, :]).min(axis=1)  # best one-stop detour
    return bool(np.any(via < travel - 1e-9))


@pytest.mark.parametrize("kind", sorted(MAKERS))
def test_instances_are_asymmetric_and_only_random_ones_break_the_triangle(kind: str) -> None:
    """The test data are what the module docstring says they are."""
    problems = [MAKERS[kind](seed, 6) for seed in range(30)]
    assert all(not np.allclose(p.travel_s, p.travel_s.T) for p in problems)
    # the return home (column 0) differs from the way out (row 0)
    assert all(not np.allclose(p.travel_s[0, 1:], p.travel_s[1:, 0]) for p in problems)
    broken = [_breaks_triangle(p.travel_s) for p in problems]
    assert all(broken) if kind == "random" else not any(broken)
    optima = {_best_count(p) for p in problems}
    assert len(optima) >= 3  # neither all served nor none: the deadlines bite


def test_reference_hand_computed() -> None:
    # start -> a: 1 s, a -> b: 2 s, but b -> a 9 s; services 1 s, deadlines 5 s:
    # (a, b) ends at 1+1 = 2 and 2+2+1 = 5 (in time); (b, a) at 3+1 = 4, 4+9+1 = 14 (late)
    travel = np.array([[0, 1, 3], [7, 0, 2], [7, 9, 0]], float)
    p = Problem(("a", "b"), travel, np.ones(2), np.full(2, 5.0))
    assert _on_time(p, (0, 1)) == [True, True]
    assert _on_time(p, (1, 0)) == [True, False]
    assert _best_count(p) == 2
    assert solve(p, "exact").order == (0, 1)


def test_exact_finds_an_order_that_only_a_detour_makes_possible() -> None:
    """Users b and c are the only ones reachable straight from the start; d only through
    c (start -> d 100 s, start -> c -> d 2.5 s). Services 1 s, deadlines 10 s: (b, c, d)
    ends at 2, 8 and 9.5 s, three users. Every greedy start serves two ((b, a), (c, d)),
    and a bound over the users reachable straight from here allowed no more than those
    two, so the search stopped at 2; the bound over the shortest legs allows the three."""
    x = 100.0
    travel = np.array([
        [0, x, 1, 2, x],  # start
        [0, 0, x, x, x],  # a
        [0, 1, 0, 5, x],  # b
        [0, x, 1, 0, 0.5],  # c
        [0, x, x, x, 0],  # d
    ])
    p = Problem(("a", "b", "c", "d"), travel, np.ones(4), np.full(4, 10.0))
    assert _best_count(p) == 3
    order = solve(p, "exact").order
    assert len(order) == 3 and all(_on_time(p, order))


@pytest.mark.parametrize("kind", sorted(MAKERS))
@pytest.mark.parametrize("seed", range(40))
def test_exact_equals_brute_force(kind: str, seed: int) -> None:
    p = MAKERS[kind](seed, 3 + seed % 5)  # U = 3..7
    order = solve(p, "exact").order
    assert len(set(order)) == len(order)
    assert all(_on_time(p, order))
    assert len(order) == _best_count(p)


@pytest.mark.parametrize("algorithm", sorted(ALGORITHMS))
@pytest.mark.parametrize("kind", sorted(MAKERS))
def test_every_solver_returns_an_order_served_in_time(algorithm: str, kind: str) -> None:
    """Feasible under the independent timeline, counted as `satisfied_count` counts it,
    never above the optimum."""
    for seed in range(12):
        p = MAKERS[kind](100 + seed, 3 + seed % 5)
        order = solve(p, algorithm, seed=seed, episodes=200).order
        assert len(set(order)) == len(order) and all(0 <= i < p.n_users for i in order)
        assert all(_on_time(p, order)), (seed, order)
        assert satisfied_count(p, order) == len(order)
        assert len(order) <= _best_count(p)


@pytest.mark.parametrize("kind", sorted(MAKERS))
def test_double_q_sub_problem_keeps_the_legs_directions(
    kind: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Above LARGE_USERS users double-q learns on a slice of the matrix: its legs must be
    the full problem's legs between the same points, the same way round."""
    real = solve_module.solve
    seen: list[Problem] = []

    def spy(problem: Problem, *args: Any, **kwargs: Any) -> Any:
        seen.append(problem)
        return real(problem, *args, **kwargs)

    p = MAKERS[kind](7, solve_module.LARGE_USERS + 10)
    monkeypatch.setattr(solve_module, "solve", spy)
    order = real(p, "double-q", seed=1, episodes=30).order
    assert all(_on_time(p, order)) and satisfied_count(p, order) == len(order)
    (sub,) = seen
    idx = np.array([0] + [p.ids.index(i) + 1 for i in sub.ids])  # sub position -> full
    assert np.array_equal(sub.travel_s, p.travel_s[idx[:, None], idx[None, :]])
    assert not np.array_equal(sub.travel_s, sub.travel_s.T)


def test_heuristic_route_stays_in_time_when_a_ruin_lengthens_a_leg() -> None:
    """Removing b from (b, a) leaves the leg start -> a, 100 s instead of 1 + 1 + 1: a is
    now late and goes too (with straight legs a removal never delays anyone)."""
    from planner.solvers.heuristic import _drop_late

    travel = np.array([[0, 100, 1], [0, 0, 1], [0, 1, 0]], float)  # a = 0, b = 1
    route = np.array([0, -1, -1])  # (a) after b was removed; its leg from the start
    leg = np.array([100.0, 0.0, 0.0])
    posof = np.array([0, -1])
    due = np.full(2, 5.0)
    none = (np.zeros((1, 1)), np.empty(1), np.empty(1), np.empty(1), route)  # no energy
    assert _drop_late(route, leg, 1, posof, travel, np.ones(2), due, none, np.inf) == 0
    assert posof.tolist() == [-1, -1]
    route, leg, posof = np.array([1, 0, -1]), np.array([1.0, 1.0, 0.0]), np.array([1, 0])
    none = (*none[:4], route)
    assert _drop_late(route, leg, 2, posof, travel, np.ones(2), due, none,
                      np.inf) == 2  # (b, a): 2, 4 s
    assert route[:2].tolist() == [1, 0] and posof.tolist() == [1, 0]


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 100_000), n=st.integers(2, 40), kind=st.sampled_from(sorted(MAKERS)))
def test_heuristic_kernel_counts_only_users_served_in_time(seed: int, n: int,
                                                           kind: str) -> None:
    """The raw search result (before `solve` filters it): every user in it is on time."""
    from planner.solvers.heuristic import heuristic_order

    p = MAKERS[kind](seed, n)
    order = heuristic_order(p.travel_s, p.service_s, p.deadline_s, seed, 100)
    assert all(_on_time(p, order))


# --------------------------------------------------------------------- property tests


@st.composite
def _any_problem(draw: st.DrawFn) -> Problem:
    """Any non-negative legs (asymmetric, the triangle inequality as it falls)."""
    n = draw(st.integers(1, 6))
    legs = st.floats(0.0, 30.0, allow_nan=False, allow_infinity=False)
    travel = draw(hnp.arrays(np.float64, (n + 1, n + 1), elements=legs))
    np.fill_diagonal(travel, 0.0)
    service = draw(hnp.arrays(np.float64, n, elements=st.floats(0.0, 5.0)))
    deadline = draw(hnp.arrays(np.float64, n, elements=st.floats(0.0, 60.0)))
    return Problem(tuple(f"u{i}" for i in range(n)), travel, service, deadline, "paper")


@settings(max_examples=150, deadline=None)
@given(p=_any_problem())
def test_exact_is_optimal_on_any_asymmetric_legs(p: Problem) -> None:
    order = solve(p, "exact").order
    assert all(_on_time(p, order))
    assert len(order) == _best_count(p)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 7),
       wind=st.floats(0.0, 0.95), cap=st.floats(0.5, 2.0), overhead=st.floats(0.0, 5.0))
def test_exact_is_optimal_under_any_steady_wind(seed: int, n: int, wind: float, cap: float,
                                                overhead: float) -> None:
    rng = np.random.default_rng(seed)
    airspeed = 12.0
    travel = _wind_travel(rng.uniform(0.0, 300.0, (n + 1, 2)), wind * airspeed,
                          rng.uniform(0.0, 2 * np.pi), airspeed, cap * airspeed, overhead)
    p = Problem(tuple(f"u{i}" for i in range(n)), travel, rng.uniform(0.5, 8.0, n),
                rng.uniform(0.0, 30.0 * n, n), "paper")
    order = solve(p, "exact").order
    assert all(_on_time(p, order))
    assert len(order) == _best_count(p)


@settings(max_examples=80, deadline=None)
@given(p=_any_problem(), data=st.data())
def test_remaining_bound_on_shortest_legs_is_admissible(p: Problem,
                                                        data: st.DataObject) -> None:
    """The exact search prunes with this bound from any state, on any legs."""
    from planner.solvers.exact import predecessors, remaining_bound, shortest_legs, successors

    n = p.n_users
    prefix = data.draw(st.permutations(range(n)))[: data.draw(st.integers(0, n - 1))]
    served: list[int] = []
    for i in prefix:  # a state the search can reach: a prefix of users served in time
        if all(_on_time(p, [*served, i])):
            served.append(i)
    t = 0.0
    here = 0
    for i in served:
        t, here = t + p.travel_s[here, i + 1] + p.service_s[i], i + 1
    rest = [i for i in range(n) if i not in served]
    best = 0
    for k in range(len(rest), 0, -1):
        if any(all(_on_time(p, [*served, *perm]))
               for perm in itertools.permutations(rest, k)):
            best = k
            break
    legs = shortest_legs(p.travel_s)
    assert np.all(legs <= p.travel_s)
    mask = sum(1 << i for i in served)
    bound = remaining_bound(mask, t, here, legs, p.service_s, p.deadline_s,
                            predecessors(legs), successors(legs), np.empty(n, np.bool_),
                            np.empty((4, n)))
    assert bound >= best
