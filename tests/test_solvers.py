"""Solvers: exact against brute force, learners feasible and deterministic."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.examples import paper_scenario
from planner.solvers import ALGORITHMS, solve
from planner.solvers.literal import learn_literal
from planner.timing import Problem, build_problem, satisfied_count, skip_unsatisfiable, timeline


def _random_problem(seed: int, n: int, endurance: float = 25.0) -> Problem:
    sc = paper_scenario(n, seed, endurance_s=endurance, origin=None)
    return build_problem(sc)


def _brute_force(p: Problem) -> int:
    """Best over all permutations, each served with late users skipped."""
    return max(
        len(skip_unsatisfiable(p, perm)) for perm in itertools.permutations(range(p.n_users))
    )


@pytest.mark.parametrize("seed", range(12))
def test_exact_equals_brute_force(seed: int) -> None:
    n = 5 + seed % 3
    p = _random_problem(seed, n, endurance=10.0 + 3 * seed)
    sol = solve(p, "exact")
    assert len(sol.order) == _brute_force(p)
    assert all(v.satisfied for v in timeline(p, sol.order))


def test_exact_hand_computed_instance() -> None:
    # three users on a line; only two fit: start-0-1 takes 1+1 + 1+1 = 4 s <= 4 s deadline
    travel = np.array([[0, 1, 2, 3], [1, 0, 1, 2], [2, 1, 0, 1], [3, 2, 1, 0]], float)
    p = Problem(("a", "b", "c"), travel, np.ones(3), np.array([4.0, 4.0, 4.0]))
    assert solve(p, "exact").order == (0, 1)
    assert satisfied_count(p, (0, 1, 2)) == 2


def _long_endurance_problems(count: int) -> list[Problem]:
    """Paper instances at U = 20, T = 70 s: most take the search past its pause."""
    return [build_problem(paper_scenario(20, 500 + k, endurance_s=70.0, origin=None))
            for k in range(count)]


def test_exact_pause_for_the_heuristic_changes_no_optimum(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The incumbent taken at the pause only prunes; without the pause, the same counts."""
    from planner.solvers import exact

    problems = _long_endurance_problems(6)
    with_pause = [exact.exact_order(p.travel_s, p.service_s, p.deadline_s) for p in problems]
    monkeypatch.setattr(exact, "EASY_NODES", -1)  # never pause: greedy incumbent only
    without = [exact.exact_order(p.travel_s, p.service_s, p.deadline_s) for p in problems]
    assert [len(o) for o in with_pause] == [len(o) for o in without]
    for p, o in zip(problems, with_pause, strict=True):
        assert satisfied_count(p, o) == len(o)


def test_exact_on_two_threads_at_once_as_on_one() -> None:
    """Each thread has its own dominance table and search state (the kernel drops the GIL)."""
    from concurrent.futures import ThreadPoolExecutor

    from planner.solvers.exact import exact_order

    problems = _long_endurance_problems(6)
    alone = [exact_order(p.travel_s, p.service_s, p.deadline_s) for p in problems]
    with ThreadPoolExecutor(2) as pool:
        both = list(pool.map(lambda p: exact_order(p.travel_s, p.service_s, p.deadline_s),
                             problems))
    assert both == alone


def test_exact_stop_request_returns_a_feasible_order_at_the_first_look() -> None:
    from planner.solvers.exact import _CHECK_EVERY, exact_order

    p = build_problem(paper_scenario(24, 19, endurance_s=70.0, origin=None))
    control = np.array([1, 0], np.int64)  # stop asked before the start
    order = exact_order(p.travel_s, p.service_s, p.deadline_s, control)
    assert control[1] == _CHECK_EVERY  # nodes taken: it stopped at its first look
    assert satisfied_count(p, order) == len(order)


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 10_000),
    n=st.integers(1, 12),
    algorithm=st.sampled_from(sorted(ALGORITHMS)),
    endurance=st.floats(5.0, 80.0),
)
def test_every_solver_returns_a_feasible_order_of_distinct_users(
    seed: int, n: int, algorithm: str, endurance: float
) -> None:
    p = _random_problem(seed, n, endurance)
    sol = solve(p, algorithm, seed=seed, episodes=200)
    assert len(set(sol.order)) == len(sol.order)
    assert all(0 <= i < n for i in sol.order)
    assert all(v.satisfied for v in timeline(p, sol.order))
    assert len(sol.order) <= len(solve(p, "exact").order)


@pytest.mark.parametrize("algorithm", sorted(ALGORITHMS))
def test_same_seed_same_plan(algorithm: str) -> None:
    p = _random_problem(3, 14, 40.0)
    a = solve(p, algorithm, seed=7, episodes=500)
    b = solve(p, algorithm, seed=7, episodes=500)
    assert a.order == b.order


def test_default_double_q_close_to_optimum_on_paper_scenarios() -> None:
    """A small-sample version of the benchmark target (bench/ has the real one)."""
    got, best = 0, 0
    for seed in range(10):
        p = build_problem(paper_scenario(20, 1000 + seed, origin=None))
        got += len(solve(p, "double-q", seed=seed).order)
        best += len(solve(p, "exact").order)
    assert got >= 0.95 * best


def test_learners_record_convergence_traces() -> None:
    p = _random_problem(1, 10, 40.0)
    sol = solve(p, "double-q-paper", seed=1, episodes=300)
    assert sol.qa_trace is not None and sol.qb_trace is not None
    assert sol.qa_trace.shape == (300,) and sol.qb_trace.shape == (300,)
    assert sol.qa_trace[-1] > 0 and sol.qb_trace[-1] > 0


def test_unknown_algorithm_is_a_clear_error() -> None:
    with pytest.raises(ValueError, match="unknown algorithm 'dqn'"):
        solve(_random_problem(1, 3), "dqn")


def _metric_problem(seed: int, n: int, climb: bool = False, common: bool = False) -> Problem:
    """Random points in a square (start included), per-user services and deadlines.

    `climb`: each point gets an altitude and a leg costs more going up than down (times
    asymmetric, still obeying the triangle inequality). `common`: one deadline for all,
    as in the paper, long enough that most users fit (the long-endurance case).
    """
    rng = np.random.default_rng(seed)
    pts = rng.uniform(0.0, 100.0, (n + 1, 2))
    travel = np.linalg.norm(pts[:, None, :] - pts[None, :, :], axis=2) / 10.0
    if climb:
        z = rng.uniform(0.0, 50.0, n + 1)
        travel += np.maximum(z[None, :] - z[:, None], 0.0) / 5.0
    service = rng.uniform(0.5, 5.0, n)
    deadline = np.full(n, rng.uniform(3.0, 6.0) * n) if common else rng.uniform(5.0, 40.0, n)
    return Problem(tuple(f"u{i}" for i in range(n)), travel, service, deadline, "paper")


def _dp_optimum(p: Problem) -> int:
    """Most users satisfiable, by a plain dynamic programme over (served set, last)."""
    n = p.n_users
    done: dict[tuple[int, int], float] = {(0, -1): 0.0}
    best = 0
    for size in range(n):
        layer: dict[tuple[int, int], float] = {}
        for (mask, last), t in done.items():
            for j in range(n):
                if mask >> j & 1:
                    continue
                d = t + p.travel_s[last + 1, j + 1] + p.service_s[j]
                key = (mask | 1 << j, j)
                if d <= p.deadline_s[j] and d < layer.get(key, np.inf):
                    layer[key] = d
        if not layer:
            break
        best, done = size + 1, layer
    return best


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 100_000), n=st.integers(1, 7), climb=st.booleans(),
       common=st.booleans())
def test_exact_equals_brute_force_with_own_deadlines(seed: int, n: int, climb: bool,
                                                     common: bool) -> None:
    p = _metric_problem(seed, n, climb, common)
    sol = solve(p, "exact")
    assert len(sol.order) == _brute_force(p)
    assert all(v.satisfied for v in timeline(p, sol.order))


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 100_000), n=st.integers(8, 11), climb=st.booleans())
def test_exact_equals_a_plain_dynamic_programme_when_most_users_fit(
    seed: int, n: int, climb: bool
) -> None:
    """Long paths under one deadline, where the bound's degree part prunes most."""
    p = _metric_problem(seed, n, climb, common=True)
    sol = solve(p, "exact")
    assert len(sol.order) == _dp_optimum(p)
    assert all(v.satisfied for v in timeline(p, sol.order))


def test_dp_optimum_hand_computed() -> None:
    # the instance of test_exact_hand_computed_instance: two of the three fit
    travel = np.array([[0, 1, 2, 3], [1, 0, 1, 2], [2, 1, 0, 1], [3, 2, 1, 0]], float)
    p = Problem(("a", "b", "c"), travel, np.ones(3), np.array([4.0, 4.0, 4.0]))
    assert _dp_optimum(p) == 2
    assert _dp_optimum(Problem(("a", "b", "c"), travel, np.ones(3), np.full(3, 6.0))) == 3


@settings(max_examples=80, deadline=None)
@given(seed=st.integers(0, 100_000), n=st.integers(2, 7), climb=st.booleans(),
       common=st.booleans(), data=st.data())
def test_remaining_bound_never_below_what_can_still_be_done(
    seed: int, n: int, climb: bool, common: bool, data: st.DataObject
) -> None:
    """The exact search prunes with this bound: it must be admissible from any state."""
    from planner.solvers.exact import predecessors, remaining_bound, successors

    p = _metric_problem(seed, n, climb, common)
    prefix = data.draw(st.permutations(range(n)))[: data.draw(st.integers(0, n - 1))]
    served = list(skip_unsatisfiable(p, prefix))
    t = timeline(p, served)[-1].done_s if served else 0.0
    pos = served[-1] + 1 if served else 0
    rest = [i for i in range(n) if i not in served]
    best = 0
    for perm in itertools.permutations(rest):
        clock, here, k = t, pos, 0
        for i in perm:
            done = clock + p.travel_s[here, i + 1] + p.service_s[i]
            if done <= p.deadline_s[i]:
                clock, here, k = done, i + 1, k + 1
        best = max(best, k)
    mask = sum(1 << i for i in served)
    bound = remaining_bound(mask, t, pos, p.travel_s, p.service_s, p.deadline_s,
                            predecessors(p.travel_s), successors(p.travel_s),
                            np.empty(n, np.bool_), np.empty((4, n)))
    assert bound >= best - 1e-9


@pytest.mark.parametrize("two_tables", [False, True])
def test_literal_kernel_one_user_hand_computed(two_tables: bool) -> None:
    """One user, always served: every episode is one step with reward r = 1 and no next
    state, so the updated table's Q(s0, 0) goes x -> (1 - alpha) x + alpha r = (x + 1) / 2
    and the other table keeps its value (Q-learning has one table: Q^B stays 0)."""
    travel = np.array([[0.0, 1.0], [1.0, 0.0]])
    order, best, qa, qb, ret = learn_literal(
        travel, np.ones(1), np.array([10.0]), 6, two_tables, 0.5, 0.8, 0.5, 3, 7
    )
    assert list(order) == [0] and best == 1
    assert ret.tolist() == [1.0] * 6
    if not two_tables:
        assert qa.tolist() == [0.5, 0.75, 0.875, 0.9375, 0.96875, 0.984375]
        assert qb.tolist() == [0.0] * 6
        return
    prev = (0.0, 0.0)
    for a, b in zip(qa, qb, strict=True):
        # exactly one table moved, by the update rule; the other is unchanged
        assert (a, b) in (((prev[0] + 1) / 2, prev[1]), (prev[0], (prev[1] + 1) / 2))
        prev = (a, b)
    assert 0 < qa[-1] < 1 and 0 < qb[-1] < 1


@pytest.mark.parametrize("algorithm", ["q-learning-paper", "double-q-paper"])
def test_literal_learner_skips_a_user_that_cannot_finish(algorithm: str) -> None:
    """User 1 needs 2 s but is due at 0.5 s: picking it skips it (not flown to, reward
    unchanged), so every episode satisfies exactly user 0. The paper's reward is the count
    so far: Q({0}, 1) -> 1 (the skip still earns 1) and Q(s0, 0) -> 1 + gamma * 1 = 1.8,
    above Q(s0, 1) -> 0 + gamma * Q({1}, 0) = 0.8; both tables reach the same values."""
    travel = np.array([[0.0, 1.0, 1.0], [1.0, 0.0, 1.0], [1.0, 1.0, 0.0]])
    p = Problem(("a", "b"), travel, np.ones(2), np.array([10.0, 0.5]))
    sol = solve(p, algorithm, seed=5, episodes=400)
    assert sol.order == (0,)
    assert sol.return_trace is not None and sol.return_trace.tolist() == [1.0] * 400
    assert sol.qa_trace is not None and sol.qb_trace is not None
    assert sol.qa_trace[-1] == pytest.approx(1.8, abs=1e-9)
    assert sol.qb_trace[-1] == (pytest.approx(1.8, abs=1e-9) if algorithm == "double-q-paper"
                                else 0.0)
