"""Service-order solvers behind one interface: `solve(problem, algorithm, ...)`."""

from planner.solvers.solve import ALGORITHMS, Solution, default_episodes, default_epsilon, solve

__all__ = ["ALGORITHMS", "Solution", "default_episodes", "default_epsilon", "solve"]
