"""The solvers with the turn term (timing.Problem.turn_s): the exact search is the optimum
of the legs the timeline flies (brute force over the orders), the heuristic's orders are
feasible there, and without a turn nothing changes."""

from __future__ import annotations

import dataclasses
import itertools
from pathlib import Path

import numpy as np
import pytest

from planner.solvers.exact import exact_order, turn_terms
from planner.solvers.heuristic import heuristic_order
from planner.solvers.learners import LearnerConfig, run_learner
from planner.solvers.solve import solve
from planner.timing import (
    DEADLINE_SLACK_S,
    ENERGY_SLACK_WH,
    Problem,
    served_value,
    skip_unsatisfiable,
    timeline,
)

DATA = Path(__file__).parent / "data"


def _random_problem(seed: int, energy: bool = False) -> Problem:
    """5-7 users within 60-150 m of the start, legs slowed or sped up by a wind
    (asymmetric) plus an overhead, a turn of 0.5-2 s, and deadlines tight enough that
    turns decide: on even seeds just after the finish of the straightest (least summed
    turn) of 20 random orders, on odd ones 0.7-1.1 times the finish of a random order
    (both flown with their turns)."""
    rng = np.random.default_rng(seed)
    u = int(rng.integers(5, 8))
    box = rng.uniform(60.0, 150.0)
    nodes = rng.uniform(-box, box, (u + 1, 2))
    nodes[0] = 0.0
    delta = nodes[None, :, :] - nodes[:, None, :]  # [from, to]
    dist = np.hypot(delta[..., 0], delta[..., 1])
    unit = delta / np.where(dist > 0, dist, 1.0)[..., None]
    speed = rng.uniform(6.0, 10.0)
    wind = rng.uniform(-2.5, 2.5, 2)
    travel = dist / (speed + unit @ wind) + rng.uniform(1.0, 3.0, dist.shape)
    np.fill_diagonal(travel, 0.0)
    service = rng.uniform(1.0, 6.0, u)
    turn_s = float(rng.uniform(0.5, 2.0))
    p = Problem(ids=tuple(f"u{i}" for i in range(u)), travel_s=travel, service_s=service,
                deadline_s=np.full(u, 1e6), turn_s=turn_s, nodes_en_m=nodes)

    def turns(order: list[int]) -> float:
        at = [0, *(i + 1 for i in order)]
        return sum(p.turn_extra_s(a, b, c) for a, b, c in zip(at, at[1:], at[2:],
                                                              strict=False))

    orders = [[int(i) for i in rng.permutation(u)] for _ in range(20 if seed % 2 == 0 else 1)]
    done = np.empty(u)
    for v in timeline(p, min(orders, key=turns)):
        done[v.index] = v.done_s
    if seed % 2 == 0:
        deadline = done + rng.uniform(0.0, 0.2, u) * turn_s
    else:
        deadline = done * rng.uniform(0.7, 1.1, u)
    if not energy:
        return dataclasses.replace(p, deadline_s=deadline)
    hover_w = rng.uniform(250.0, 350.0, u + 1)
    ew = travel * 320.0 / 3600.0
    ew[:, 1:] += service * hover_w[1:] / 3600.0
    ew[0, 0] = 0.5
    budget = float(ew[0, 1:].mean() + ew[1:, 0].mean() + 0.6 * u * ew[1:, 1:].mean())
    return dataclasses.replace(p, deadline_s=np.maximum(deadline, done), energy_wh=ew,
                               energy_budget_wh=budget, hover_w=hover_w)


def _brute(p: Problem) -> int:
    """The most users any order serves, each in time (and within the budget's prefix
    rule), the others not flown to: depth first over every such order, on
    `Problem.leg_s` and `Problem.turn_extra_wh` themselves."""
    n = p.n_users
    leg = np.zeros((n + 1, n + 1, n + 1))
    ewh = np.zeros((n + 1, n + 1, n + 1))
    for b, a, c in itertools.product(range(n + 1), repeat=3):
        leg[b, a, c] = p.leg_s(b, a, c)
        if p.energy_wh is not None:
            ewh[b, a, c] = float(p.energy_wh[a, c]) + p.turn_extra_wh(b, a, c)
    budget = p.energy_budget_wh + ENERGY_SLACK_WH
    best = 0

    def go(mask: int, t: float, e: float, before: int, pos: int, count: int) -> None:
        nonlocal best
        best = max(best, count)
        for j in range(n):
            if (mask >> j) & 1:
                continue
            done = t + leg[before, pos, j + 1] + float(p.service_s[j])
            if done > float(p.deadline_s[j]) + DEADLINE_SLACK_S:
                continue
            spent = e
            if p.energy_bound:
                assert p.energy_wh is not None
                spent = e + ewh[before, pos, j + 1]
                if spent + float(p.energy_wh[j + 1, 0]) > budget:
                    continue
            go(mask | (1 << j), done, spent, pos, j + 1, count + 1)

    go(0, 0.0, 0.0, 0, 0, 0)
    return best


def _reproducer() -> Problem:
    """docs/wind.md's case: 6 users, the arducopter profile (turn 0.9 s) in a 6 m/s wind
    from the north with 2 m/s gusts, its wind-limited legs' allowance: brute force
    serves all 6, the solvers searching on the mean legs 5."""
    d = np.load(DATA / "turn_reproducer.npz")
    u = d["service_s"].shape[0]
    return Problem(ids=tuple(f"u{i + 1}" for i in range(u)), travel_s=d["travel_s"],
                   service_s=d["service_s"], deadline_s=d["deadline_s"], turn_s=0.9,
                   nodes_en_m=d["nodes_en_m"])


def test_the_search_reads_the_timelines_turns() -> None:
    p = _random_problem(3, energy=True)
    (extra, _, eextra, _, _), _ = turn_terms(p.nodes_en_m, p.turn_s, p.travel_s,
                                            p.energy_wh, p.hover_w)
    n = p.n_users + 1
    for b, a, c in itertools.product(range(n), repeat=3):
        if a in (b, c) or b == c:
            continue  # never flown
        assert extra[b, a, c] == pytest.approx(p.turn_extra_s(b, a, c), abs=1e-12)
        assert eextra[b, a, c] == pytest.approx(p.turn_extra_wh(b, a, c), abs=1e-15)


def test_the_reproducer_serves_all_six() -> None:
    p = _reproducer()
    brute = max(served_value(p, list(o)) for o in itertools.permutations(range(6)))
    assert brute == 6 == _brute(p)
    for algorithm in ("exact", "heuristic", "double-q"):
        order = solve(p, algorithm, seed=1).order
        assert served_value(p, order) == 6, algorithm
    # on the mean legs the optimum is 5: the turns are what serve the sixth
    assert _brute(dataclasses.replace(p, turn_s=0.0)) == 5


SEEDS = range(60)


def test_exact_is_the_brute_force_optimum_with_turns() -> None:
    mattered = 0
    for seed in SEEDS:
        p = _random_problem(seed)
        best = _brute(p)
        order = exact_order(p.travel_s, p.service_s, p.deadline_s, nodes=p.nodes_en_m,
                            turn_s=p.turn_s)
        assert skip_unsatisfiable(p, order) == order, seed
        assert len(order) == best, seed
        assert len(solve(p, "exact").order) == best, seed
        # what searching on the mean legs gave: its order, the users the turn makes late
        # dropped
        mean = skip_unsatisfiable(p, exact_order(p.travel_s, p.service_s, p.deadline_s))
        mattered += len(mean) < best
    assert mattered >= len(SEEDS) // 5  # the instances are ones where the turns decide


def test_exact_is_the_brute_force_optimum_with_turns_and_energy() -> None:
    binding = 0
    for seed in range(100, 130):
        p = _random_problem(seed, energy=True)
        best = _brute(p)
        order = solve(p, "exact").order
        assert skip_unsatisfiable(p, order) == order, seed
        assert len(order) == best, seed
        binding += _brute(dataclasses.replace(p, energy_budget_wh=np.inf)) > best
    assert binding >= 3  # the budget binds on some


def test_the_heuristic_is_feasible_with_turns_and_mostly_optimal() -> None:
    hits = 0
    for seed in SEEDS:
        p = _random_problem(seed)
        order = heuristic_order(p.travel_s, p.service_s, p.deadline_s, 0, 200,
                                nodes=p.nodes_en_m, turn_s=p.turn_s)
        assert skip_unsatisfiable(p, order) == order, seed
        hits += len(order) == _brute(p)
    assert hits >= 0.8 * len(SEEDS)  # 178 of 200 seeds at 200 iterations, 192 at 10 000


def test_without_a_turn_nothing_changes() -> None:
    for seed in range(10):
        p = dataclasses.replace(_random_problem(seed), turn_s=0.0)
        best = _brute(p)
        plain = exact_order(p.travel_s, p.service_s, p.deadline_s)
        assert exact_order(p.travel_s, p.service_s, p.deadline_s, nodes=p.nodes_en_m,
                           turn_s=0.0) == plain
        assert len(plain) == best
        assert solve(p, "exact").order == plain
        h = heuristic_order(p.travel_s, p.service_s, p.deadline_s, 0, 200)
        assert solve(p, "heuristic", episodes=200).order == h


def test_double_q_learns_on_the_turns() -> None:
    hits, seeds = 0, range(20)
    for seed in seeds:
        p = _random_problem(seed)
        order = run_learner(p, LearnerConfig(episodes=1500, epsilon=0.1), seed).order
        assert skip_unsatisfiable(p, order) == order, seed  # masked on the legs flown
        hits += len(order) == _brute(p)
    assert hits >= 0.8 * len(seeds)  # 100 of 100 seeds at the default episodes


@pytest.mark.parametrize("two_tables", [True, False])
def test_the_papers_literal_learners_fly_the_turns(two_tables: bool) -> None:
    # the reproducer's sixth user is served only on the legs with their turns; on the
    # mean legs the kernel sees it late and skips it, whatever it learns
    p = _reproducer()
    cfg = LearnerConfig(episodes=3000, epsilon=0.5, two_tables=two_tables, literal=True)
    served = []
    for seed in range(10):
        order = run_learner(p, cfg, seed).order
        assert skip_unsatisfiable(p, order) == order, seed  # its own skips are the timeline's
        served.append(served_value(p, list(order)))
    assert max(served) == 6  # 6 on one seed of 10 in each table set, at 3000 episodes
    assert all(len(run_learner(dataclasses.replace(p, turn_s=0.0), cfg, s).order) <= 5
               for s in range(10))
    for seed in range(20):
        q = _random_problem(seed)
        order = run_learner(q, cfg, seed).order
        assert skip_unsatisfiable(q, order) == order, seed


def _brute_value(p: Problem) -> float:
    """The most summed priority any order serves (its users in time, the others not
    flown to), over every ordered subset, on the timeline itself (its turns)."""
    best = 0.0
    for k in range(1, p.n_users + 1):
        for order in itertools.permutations(range(p.n_users), k):
            best = max(best, served_value(p, list(order)))
    return best


@pytest.mark.parametrize("seed", range(12))
def test_the_orienteering_solvers_plan_on_the_turns_flown(seed: int) -> None:
    """With priorities (issue 23) the windows programmes carry the turn: the exact one
    finds the optimum of the timeline (brute force over ordered subsets), and no user of
    either's order is late there (nothing for skip_unsatisfiable to drop). On the mean
    legs they missed it: on seeds 0-39 of these, the exact one reached the optimum on
    24 (433 of 452 summed priority)."""
    from planner.solvers.windows import exact_window_order, window_heuristic_order

    rng = np.random.default_rng(100 + seed)
    base = _random_problem(seed)
    u = base.n_users
    p = dataclasses.replace(base, priority=rng.choice([1.0, 2.0, 3.0], u),
                            release_s=np.zeros(u))
    assert p.end_s is not None and p.release_s is not None and p.priority is not None
    args = (p.travel_s, p.service_s, p.deadline_s, p.release_s, p.priority, p.end_s,
            p.mission_time_limit_s)
    turn = {"nodes": p.nodes_en_m, "turn_s": p.turn_s}
    exact = exact_window_order(*args, **turn)
    heur = window_heuristic_order(*args, 1, 2000, **turn)
    for order in (exact, heur):
        assert skip_unsatisfiable(p, order) == order
    assert served_value(p, list(exact)) == _brute_value(p)
    assert served_value(p, list(solve(p, "exact", seed=1).order)) == _brute_value(p)
    assert served_value(p, list(heur)) <= _brute_value(p)
