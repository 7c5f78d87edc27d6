"""Priorities, release times and a mission time limit (issue 23): the timeline by hand,
the solvers against a brute force over every ordered subset of users."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from planner.solvers.solve import ALGORITHMS, ORIENTEERING_ALGORITHMS, solve
from planner.timing import (
    Problem,
    mission_end_s,
    satisfied_count,
    served_value,
    skip_unsatisfiable,
    timeline,
    within_time_limit,
)


def _line(**kw: object) -> Problem:
    # start 0, users at 10 s and 20 s along a line (symmetric legs), service 1 s each
    travel = np.array([[0.0, 10.0, 20.0], [10.0, 0.0, 10.0], [20.0, 10.0, 0.0]])
    return Problem(("a", "b"), travel, np.array([1.0, 1.0]), np.array([100.0, 100.0]),
                   **kw)  # type: ignore[arg-type]


def test_defaults_are_the_papers_problem() -> None:
    p = _line()
    assert not p.orienteering
    assert list(p.priority) == [1.0, 1.0] and list(p.release_s) == [0.0, 0.0]
    assert list(p.end_s) == [0.0, 10.0, 20.0]  # the flight back to the start
    assert served_value(p, (0, 1)) == satisfied_count(p, (0, 1)) == 2


def test_timeline_waits_until_release_by_hand() -> None:
    p = _line(release_s=np.array([15.0, 0.0]))
    a, b = timeline(p, (0, 1))
    assert (a.arrive_s, a.wait_s, a.done_s) == (10.0, 5.0, 16.0)  # hovers 10 -> 15
    assert (b.depart_s, b.arrive_s, b.wait_s, b.done_s) == (16.0, 26.0, 0.0, 27.0)
    assert mission_end_s(p, (0, 1)) == 47.0  # 27 + 20 back home


def test_mission_time_limit_skips_users_it_cannot_bring_home() -> None:
    # a then b ends at 22 + 20 = 42 (a done at 11, b at 22); a alone at 11 + 10 = 21
    p = _line(mission_time_limit_s=40.0)
    assert p.orienteering
    assert not within_time_limit(p, (0, 1)) and served_value(p, (0, 1)) == 0.0
    assert skip_unsatisfiable(p, (0, 1)) == (0,)
    assert skip_unsatisfiable(_line(mission_time_limit_s=42.0), (0, 1)) == (0, 1)


def test_priorities_weight_the_objective() -> None:
    p = _line(priority=np.array([1.0, 3.5]), mission_time_limit_s=42.0)
    assert served_value(p, (1,)) == 3.5
    assert served_value(p, (0, 1)) == 4.5


@pytest.mark.parametrize(("kw", "match"), [
    ({"priority": np.array([1.0, 0.0])}, "priority"),
    ({"priority": np.array([1.0])}, "priority and release_s"),
    ({"release_s": np.array([-1.0, 0.0])}, "release_s"),
    ({"mission_time_limit_s": math.nan}, "mission_time_limit_s"),
    ({"mission_time_limit_s": -1.0}, "mission_time_limit_s"),
    ({"end_s": np.zeros(2)}, "end_s"),
])
def test_bad_terms_raise(kw: dict[str, object], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        _line(**kw)


def _random_problem(rng: np.random.Generator, u: int) -> Problem:
    """Asymmetric legs (a wind-like skew, not metric), priorities, release times, a limit."""
    xy = rng.uniform(0, 100, (u + 1, 2))
    d = np.linalg.norm(xy[:, None] - xy[None], axis=2) / 5.0
    travel = d * rng.uniform(0.7, 1.3, d.shape)
    np.fill_diagonal(travel, 0.0)
    service = rng.uniform(1.0, 8.0, u)
    release = np.where(rng.random(u) < 0.6, rng.uniform(0, 60, u), 0.0)
    deadline = release + service + rng.uniform(5.0, 60.0, u)
    prio = rng.integers(1, 6, u).astype(float)
    limit = float(rng.uniform(40.0, 120.0))
    return Problem(tuple(f"u{i}" for i in range(u)), travel, service, deadline,
                   priority=prio, release_s=release, mission_time_limit_s=limit)


def _brute_force(p: Problem) -> float:
    """The best summed priority over every ordered subset flown as it is."""
    best = 0.0
    users = range(p.n_users)
    for k in range(1, p.n_users + 1):
        for order in itertools.permutations(users, k):
            if skip_unsatisfiable(p, order) == order:
                best = max(best, served_value(p, order))
    return best


@pytest.mark.parametrize("seed", range(12))
def test_exact_and_heuristic_meet_the_brute_force(seed: int) -> None:
    rng = np.random.default_rng(seed)
    p = _random_problem(rng, 5 + seed % 3)
    best = _brute_force(p)
    assert best > 0.0  # the instance is not trivial
    for algorithm in ("exact", "heuristic"):
        order = solve(p, algorithm, seed=seed).order
        assert skip_unsatisfiable(p, order) == order  # every user in it served in time
        assert served_value(p, order) == pytest.approx(best), algorithm


def test_random_keeps_only_users_in_time() -> None:
    p = _random_problem(np.random.default_rng(3), 7)
    order = solve(p, "random", seed=1).order
    assert skip_unsatisfiable(p, order) == order


def test_waiting_for_a_release_can_pay() -> None:
    """b opens at 30 s: the best plan serves a, then waits at b (the paper's problem
    would serve b first, at 21 s, and lose a)."""
    travel = np.array([[0.0, 10.0, 20.0], [10.0, 0.0, 10.0], [20.0, 10.0, 0.0]])
    p = Problem(("a", "b"), travel, np.array([1.0, 1.0]), np.array([12.0, 40.0]),
                release_s=np.array([0.0, 30.0]))
    sol = solve(p, "exact")
    assert sol.order == (0, 1)
    assert timeline(p, sol.order)[1].wait_s == pytest.approx(9.0)
    assert served_value(p, solve(p, "heuristic").order) == 2.0


@pytest.mark.parametrize("algorithm", sorted(set(ALGORITHMS) - set(ORIENTEERING_ALGORITHMS)))
def test_other_solvers_refuse_the_new_terms(algorithm: str) -> None:
    with pytest.raises(ValueError, match="use exact, heuristic, random"):
        solve(_line(priority=np.array([2.0, 1.0])), algorithm)


def test_exact_refuses_too_many_users() -> None:
    u = 19
    p = Problem(tuple(map(str, range(u))), np.ones((u + 1, u + 1)), np.ones(u),
                np.full(u, 100.0), mission_time_limit_s=50.0)
    with pytest.raises(ValueError, match="at most 18 users"):
        solve(p, "exact")
