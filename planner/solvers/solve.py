"""One entry point for every solver: problem in, ordered list of served users out."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from planner.solvers.exact import exact_order
from planner.solvers.learners import LearnerConfig, run_learner
from planner.solvers.random_order import random_order
from planner.timing import Problem, skip_unsatisfiable

ALGORITHMS: dict[str, str] = {
    "double-q": "double Q-learning, our default (Markov state, masking, optimism, best episode)",
    "double-q-paper": "double Q-learning as the paper writes it (Algorithm 1, Table I)",
    "q-learning": "single-table Q-learning with the same states, actions and rewards as double-q",
    "q-learning-paper": "single-table Q-learning with the paper's states and rewards",
    "random": "the paper's random order (unsatisfiable users skipped)",
    "exact": "the true optimum by branch and bound over (served set, last user) (U <= 24)",
}


def default_episodes(algorithm: str, n_users: int) -> int:
    """Episodes when the scenario does not say: enough for the benchmark targets."""
    if algorithm.endswith("-paper"):
        return 1000  # the paper's iterations to convergence at U = 20 (fig. 6)
    return min(6000, max(500, 300 * n_users))  # 6000 at U = 20: ~0.3 s per plan


def default_epsilon(algorithm: str) -> float:
    """Exploration rate when the scenario does not say.

    Table I's 0.5 for the paper's variants (constant). Ours starts lower and decays to 0:
    its optimistic initial values already make the greedy policy explore, and a high
    epsilon mostly wastes episodes (0.5 costs about 0.5 % of the optimum in the bench).
    """
    return 0.5 if algorithm.endswith("-paper") else 0.1


@dataclass(frozen=True)
class Solution:
    """A service order (user indices; every user in it finishes in time) and how it came."""

    order: tuple[int, ...]
    algorithm: str
    seed: int
    episodes: int | None
    elapsed_s: float
    qa_trace: np.ndarray | None = None
    qb_trace: np.ndarray | None = None
    return_trace: np.ndarray | None = None


def solve(
    problem: Problem,
    algorithm: str = "double-q",
    *,
    seed: int = 0,
    episodes: int | None = None,
    alpha: float = 0.5,
    gamma: float = 0.8,
    epsilon: float | None = None,
) -> Solution:
    """Plan a service order. Deterministic for a given seed. Raises ValueError on bad names."""
    if algorithm not in ALGORITHMS:
        raise ValueError(f"unknown algorithm {algorithm!r}; choose one of {', '.join(ALGORITHMS)}")
    t0 = time.perf_counter()
    if algorithm == "exact":
        order = exact_order(problem.travel_s, problem.service_s, problem.deadline_s)
        return Solution(order, algorithm, seed, None, time.perf_counter() - t0)
    if algorithm == "random":
        return Solution(
            random_order(problem, seed), algorithm, seed, None, time.perf_counter() - t0
        )
    n_ep = episodes or default_episodes(algorithm, problem.n_users)
    cfg = LearnerConfig(
        episodes=n_ep,
        alpha=alpha,
        gamma=gamma,
        epsilon=default_epsilon(algorithm) if epsilon is None else epsilon,
        two_tables=algorithm.startswith("double-q"),
        literal=algorithm.endswith("-paper"),
    )
    res = run_learner(problem, cfg, seed)
    order = skip_unsatisfiable(problem, res.order)
    return Solution(
        order,
        algorithm,
        seed,
        n_ep,
        time.perf_counter() - t0,
        res.qa_trace,
        res.qb_trace,
        res.return_trace,
    )
