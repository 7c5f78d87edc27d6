"""Service-order solvers behind one interface: `solve(problem, algorithm, ...)`."""

from planner.solvers import env, exact, heuristic, kernel_cache, literal, tabular, windows
from planner.solvers.solve import ALGORITHMS, Solution, default_episodes, default_epsilon, solve

# the modules with numba kernels, checked before any kernel's first call (kernel_cache)
KERNEL_MODULES = (env, exact, heuristic, literal, tabular, windows)
kernel_cache.refresh(KERNEL_MODULES)

__all__ = ["ALGORITHMS", "KERNEL_MODULES", "Solution", "default_episodes", "default_epsilon",
           "solve"]
