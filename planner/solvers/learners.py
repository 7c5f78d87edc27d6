"""Learner front ends: double Q (ours and the paper's literal variant) and Q-learning."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.solvers.literal import learn_literal_controlled
from planner.solvers.tabular import learn
from planner.timing import ENERGY_SLACK_WH, Problem

_NO_ENERGY = np.zeros((1, 1))


@dataclass(frozen=True)
class LearnerConfig:
    """Hyper-parameters of a tabular learner (defaults: Table I)."""

    episodes: int
    alpha: float = 0.5
    gamma: float = 0.8
    epsilon: float = 0.5
    two_tables: bool = True
    literal: bool = False

    def __post_init__(self) -> None:
        if self.episodes < 1:
            raise ValueError("episodes must be >= 1")
        if not 0 < self.alpha <= 1:
            raise ValueError("alpha must be in (0, 1]")
        if not 0 <= self.gamma < 1:
            raise ValueError("gamma must be in [0, 1)")
        if not 0 <= self.epsilon <= 1:
            raise ValueError("epsilon must be in [0, 1]")


@dataclass(frozen=True)
class LearnerResult:
    order: tuple[int, ...]
    qa_trace: np.ndarray  # max_a Q^A(s0, a) after each episode
    qb_trace: np.ndarray  # max_a Q^B(s0, a) after each episode
    # users satisfied in each training episode; in our double-q an episode stops at a
    # dominated state, so this falls during training and is not the plan's count
    return_trace: np.ndarray


def _capacity(problem: Problem, episodes: int) -> int:
    """Hash-table size: a power of two above 1.5x the most (state, action) pairs updated."""
    # no episode serves more users than fit before the last deadline
    fits = np.cumsum(np.sort(problem.service_s)) <= problem.deadline_s.max() + 1e-9
    steps = max(1, int(fits.sum()))
    need = int(1.5 * episodes * steps) + 64
    return 1 << max(10, need.bit_length())


def run_learner(problem: Problem, config: LearnerConfig, seed: int,
                control: np.ndarray | None = None) -> LearnerResult:
    """Train on the problem and return the service order it settles on.

    `control` (int64, 2; None: not watched) is the kernels' link to a watching thread:
    episodes done in control[1]; setting control[0] stops the training, and the result is
    then meaningless (an empty order).
    """
    if problem.n_users == 0:
        empty = np.zeros(config.episodes)
        return LearnerResult((), empty, empty, empty)
    if control is None:
        control = np.zeros(2, np.int64)
    seed = int(seed) % (2**31 - 1)
    args = (problem.travel_s, problem.service_s, problem.deadline_s, config.episodes,
            config.two_tables, config.alpha, config.gamma, config.epsilon)
    energy, ebud = _NO_ENERGY, np.inf  # without a budget: the kernels never read energy
    if problem.energy_bound:
        assert problem.energy_wh is not None
        energy, ebud = problem.energy_wh, problem.energy_budget_wh + ENERGY_SLACK_WH
    turn = problem.turn_s > 0.0 and problem.nodes_en_m is not None
    if config.literal:  # every episode visits at most U new states after the first
        lit = (*args, seed, config.episodes * problem.n_users + 1, control, energy, ebud)
        if turn:
            out = learn_literal_controlled(*lit, problem.nodes_en_m, 0.5 * problem.turn_s)
        else:  # (written out: numba compiles the kernel without the turn for None)
            out = learn_literal_controlled(*lit, None, 0.0)
    else:  # epsilon decays linearly to 0 over the first 30 % of the episodes
        rest = (0.0, max(1, int(0.3 * config.episodes)), seed,
                _capacity(problem, config.episodes), control, energy, ebud)
        if turn:
            out = learn(*args, *rest, problem.nodes_en_m, 0.5 * problem.turn_s)
        else:  # (written out: numba compiles the kernel without the turn for None)
            out = learn(*args, *rest, None, 0.0)
    order, _, qa, qb, ret = out
    return LearnerResult(tuple(int(i) for i in order), qa, qb, ret)
