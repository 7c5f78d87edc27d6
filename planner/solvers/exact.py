"""Exact optimum by dynamic programming over (set of served users, last served user).

For each pair the DP keeps the earliest completion time. Serving only satisfied users, an
earlier completion never hurts (deadlines are upper bounds), so the DP is exact: the
answer is a largest satisfiable set (and, when the DP finds it rather than the greedy
start, the order of it finishing earliest).

Subsets are visited in increasing numeric order (a subset before its supersets) over dense
(2^U, U) tables. A state whose admissible bound (`users_bound`) cannot reach the best count
known (a multi-start greedy order to begin with) is not expanded: branch and bound, which
loses no optimum; when the greedy order already meets the bound, it is returned at once.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from planner.solvers.env import DEADLINE_SLACK_S
from planner.solvers.tabular import min_inbound, users_bound

MAX_USERS = 24  # dense tables: 9 bytes * 2^U * U (189 MB at 20, 3.6 GB at 24)


@njit(cache=True)
def _greedy_from(travel: np.ndarray, service: np.ndarray, deadline: np.ndarray,
                 first: int) -> np.ndarray:
    """Serve `first`, then again and again the feasible user that finishes soonest."""
    u = service.shape[0]
    handled = np.zeros(u, np.bool_)
    order = np.empty(u, np.int64)
    done = travel[0, first + 1] + service[first]
    if done > deadline[first] + DEADLINE_SLACK_S:
        return order[:0]
    handled[first] = True
    order[0] = first
    t, pos, k = done, first + 1, 1
    while True:
        best, pick = np.inf, -1
        for j in range(u):
            d = t + travel[pos, j + 1] + service[j]
            if not handled[j] and d <= deadline[j] + DEADLINE_SLACK_S and d < best:
                best, pick = d, j
        if pick < 0:
            return order[:k]
        handled[pick] = True
        order[k] = pick
        k += 1
        t, pos = best, pick + 1


@njit(cache=True)
def _greedy(travel: np.ndarray, service: np.ndarray, deadline: np.ndarray) -> np.ndarray:
    """The best of the greedy orders, one per first user: a quick lower bound."""
    best = np.empty(0, np.int64)
    for first in range(service.shape[0]):
        order = _greedy_from(travel, service, deadline, first)
        if order.shape[0] > best.shape[0]:
            best = order
    return best


@njit(cache=True)
def _popcount(x: int) -> int:
    c = 0
    while x:
        x &= x - 1
        c += 1
    return c


@njit(cache=True)
def _dp(travel: np.ndarray, service: np.ndarray, deadline: np.ndarray, best_t: np.ndarray,
        parent: np.ndarray) -> np.ndarray:
    """The DP over dense (2^U, U) tables `best_t` (completion times) and `parent`."""
    u = service.shape[0]
    greedy = _greedy(travel, service, deadline)
    lower = greedy.shape[0]
    cost = min_inbound(travel, service)
    by_cost = np.argsort(cost)
    handled = np.zeros(u, np.bool_)
    if lower == u or lower >= users_bound(handled, 0.0, 0, travel, service, deadline, cost,
                                          by_cost):
        return greedy  # provably optimal already: every user, or the bound is reached
    n = 1 << u
    best_t[:n, :u] = np.inf
    for j in range(u):
        tj = travel[0, j + 1] + service[j]
        if tj <= deadline[j] + DEADLINE_SLACK_S:
            best_t[1 << j, j] = tj
    top_count, top_mask, top_last, top_time = 0, 0, -1, np.inf
    for mask in range(1, n):  # a subset always comes before its supersets
        count = -1
        for last in range(u):
            t = best_t[mask, last]
            if t == np.inf:
                continue
            if count < 0:
                count = _popcount(mask)
                for j in range(u):
                    handled[j] = (mask >> j) & 1
            if count > top_count or (count == top_count and t < top_time):
                top_count, top_mask, top_last, top_time = count, mask, last, t
            # branch and bound: a state that cannot beat the greedy order nor reach the
            # best count so far is not expanded (the bound is admissible: every state on
            # an optimal path reaches the optimum, so none is lost)
            if count + users_bound(handled, t, last + 1, travel, service, deadline, cost,
                                   by_cost) < max(top_count, lower + 1):
                continue
            for j in range(u):
                if handled[j]:
                    continue
                nt = t + travel[last + 1, j + 1] + service[j]
                nm = mask | (1 << j)
                if nt <= deadline[j] + DEADLINE_SLACK_S and nt < best_t[nm, j]:
                    best_t[nm, j] = nt
                    parent[nm, j] = last
    if top_count <= lower:
        return greedy  # nothing beats the greedy order: it is optimal
    order = np.empty(top_count, np.int64)
    mask, last = top_mask, top_last
    for k in range(top_count - 1, -1, -1):
        order[k] = last
        prev = parent[mask, last]
        mask ^= 1 << last
        last = prev
    return order


_TABLES: dict[int, tuple[np.ndarray, np.ndarray]] = {}


def _tables(u: int) -> tuple[np.ndarray, np.ndarray]:
    """The DP tables for U users, kept between calls.

    Fresh pages of a large allocation cost more than the DP itself (0.5 s for the
    190 MB at U = 20 on the reference machine); refilling kept tables costs ~30 ms.
    """
    if u not in _TABLES:
        _TABLES.clear()
        _TABLES[u] = (np.empty((1 << u, u)), np.empty((1 << u, u), np.int8))
    return _TABLES[u]


def exact_order(travel: np.ndarray, service: np.ndarray, deadline: np.ndarray) -> tuple[int, ...]:
    """Optimal service order (user indices); every user in it is satisfied.

    Raises ValueError above MAX_USERS users; time and memory grow quickly with U (fine
    to about U = 20 at the paper's settings, see bench/bench_solvers.py).
    """
    if service.shape[0] == 0:
        return ()
    u = service.shape[0]
    if u > MAX_USERS:
        raise ValueError(f"the exact solver is limited to {MAX_USERS} users (memory 9 * 2^U * U)")
    return tuple(int(i) for i in _dp(travel, service, deadline, *_tables(u)))
