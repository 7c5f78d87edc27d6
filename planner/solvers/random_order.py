"""The paper's random baseline, in its two readings: a uniformly random service order.

- `random_order` (the `random` algorithm): users that can no longer finish in time when
  their turn comes are skipped (not flown to), as for every solver.
- `random_order_all` (`random-all`, a paper-only baseline of `reproduce-paper`): every
  user is flown to in turn, late ones included, so a late user still uses up flying and
  service time. That is eq. (13) read literally: the optimisation is over orders e of
  *all* users, and f_i(e) of eq. (12) counts who finishes by T_i along the full order.

Both draw the same permutation from a seed, so at a seed the two differ only in whether
late users are skipped (`skip_unsatisfiable(p, random_order_all(p, s)) == random_order(p, s)`).
With travel times that obey the triangle inequality (the paper's d / c_U), skipping never
serves fewer users. `random-all` is not offered to plan-mission: a mission plan never
flies to a user it knows it cannot serve.
"""

from __future__ import annotations

import numpy as np

from planner.timing import Problem, skip_unsatisfiable


def random_order_all(problem: Problem, seed: int) -> tuple[int, ...]:
    """A uniformly random permutation of all users (late ones kept: eq. (13) literally)."""
    rng = np.random.default_rng(seed)
    return tuple(int(i) for i in rng.permutation(problem.n_users))


def random_order(problem: Problem, seed: int) -> tuple[int, ...]:
    """The permutation of `random_order_all`, with unsatisfiable users skipped."""
    return skip_unsatisfiable(problem, random_order_all(problem, seed))
