"""The paper's random baseline: a uniformly random service order.

Users that can no longer finish in time when their turn comes are skipped (not flown
to), as for every solver.
"""

from __future__ import annotations

import numpy as np

from planner.timing import Problem, skip_unsatisfiable


def random_order(problem: Problem, seed: int) -> tuple[int, ...]:
    """A random permutation of the users, with unsatisfiable users skipped."""
    rng = np.random.default_rng(seed)
    return skip_unsatisfiable(problem, [int(i) for i in rng.permutation(problem.n_users)])
