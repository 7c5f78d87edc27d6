"""The service-order environment as pure, compiled functions (Gymnasium's functional shape).

State: the set of users already handled, the UAV's position index (0 = start, i + 1 =
user i) and the clock. Action: the next user to serve. The transition is deterministic:
fly, then serve. A user is *feasible* when it can still be finished before its deadline.

The learners never see the model except through these functions, and the Q-tables see
only a hashed state key (`state_key`), so the same code serves any number of users.
"""

from __future__ import annotations

import numpy as np
from numba import njit

DEADLINE_SLACK_S = 1e-9  # same value as planner.timing.DEADLINE_SLACK_S
ENERGY_SLACK_WH = 1e-9  # same value as planner.timing.ENERGY_SLACK_WH


@njit(cache=True)
def arrival_done(t: float, pos: int, a: int, travel: np.ndarray, service: np.ndarray) -> float:
    """Completion time of user `a` when leaving position `pos` at time `t`."""
    return t + travel[pos, a + 1] + service[a]


@njit(cache=True)
def feasible_actions(
    handled: np.ndarray,
    t: float,
    pos: int,
    travel: np.ndarray,
    service: np.ndarray,
    deadline: np.ndarray,
    out: np.ndarray,
) -> int:
    """Write the unhandled users that can finish by their deadline into `out`; return how many."""
    n = 0
    for j in range(service.shape[0]):
        if (
            not handled[j]
            and arrival_done(t, pos, j, travel, service) <= deadline[j] + DEADLINE_SLACK_S
        ):
            out[n] = j
            n += 1
    return n


@njit(cache=True)
def random_keys(n: int, seed: int) -> np.ndarray:
    """`n` pseudo-random non-zero 64-bit keys (Zobrist hashing of states and actions)."""
    np.random.seed(seed)
    keys = np.empty(n, np.int64)
    for i in range(n):
        k = np.int64(0)
        while k == 0:
            k = (
                (np.int64(np.random.randint(0, 2**31)) << 33)
                ^ (np.int64(np.random.randint(0, 2**31)) << 11)
                ^ np.int64(np.random.randint(0, 2**31))
            )
        keys[i] = k
    return keys


@njit(cache=True, inline="always")
def turn_cos(before: int, at: int, to: int, nodes: np.ndarray) -> float:
    """cos of the heading change at node `at` (0 the start, i + 1 user i) between the
    track from `before` and the one to `to`, `nodes` (U+1, 2) their horizontal
    positions; NaN when there is no turn term there (at the start, or a track of length
    0): `timing.Problem._turn_cos` in compiled form."""
    if at == 0:
        return np.nan
    ax = nodes[at, 0] - nodes[before, 0]
    ay = nodes[at, 1] - nodes[before, 1]
    bx = nodes[to, 0] - nodes[at, 0]
    by = nodes[to, 1] - nodes[at, 1]
    la = np.hypot(ax, ay)
    lb = np.hypot(bx, by)
    if la == 0.0 or lb == 0.0:
        return np.nan
    return (ax * bx + ay * by) / (la * lb)


@njit(cache=True, inline="always")
def turn_extra(before: int, at: int, to: int, nodes: np.ndarray, half: float) -> float:
    """What the leg from `at` to `to` takes beyond the travel matrix, come to `at` from
    `before` (`half` = turn_s / 2): `timing.Problem.turn_extra_s`."""
    c = turn_cos(before, at, to, nodes)
    return 0.0 if np.isnan(c) else -half * c


@njit(cache=True, inline="always")
def turn_done(t: float, before: int, pos: int, a: int, travel: np.ndarray,
              service: np.ndarray, nodes: np.ndarray | None, half: float) -> float:
    """`arrival_done` with the turn term at `pos` (come to it from `before`); without
    nodes (None: no turn term, numba compiles the branch away) `arrival_done` itself."""
    done = t + travel[pos, a + 1] + service[a]
    if nodes is not None:
        done += turn_extra(before, pos, a + 1, nodes, half)
    return done


@njit(cache=True)
def turn_cosines(nodes: np.ndarray) -> np.ndarray:
    """(U+1, U+1, U+1): out[before, at, to] = `turn_cos(before, at, to, nodes)`."""
    n = nodes.shape[0]
    out = np.empty((n, n, n))
    for b in range(n):
        for a in range(n):
            for c in range(n):
                out[b, a, c] = turn_cos(b, a, c, nodes)
    return out
