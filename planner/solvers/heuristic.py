"""Heuristic for many users: cheapest insertion, then ruin and recreate.

The problem is an orienteering problem with deadlines: one open route from the start,
every user worth one, user j satisfied when it finishes by its deadline. With deadlines
only (no earliest times) the UAV never waits, so inserting a user shifts every later
user by the same time `delta`; the insertion is feasible when the user itself finishes
in time and `delta` fits the least slack (deadline - finish) of the users after it.
Keeping each position's finish time and that suffix minimum makes a feasibility test
O(1), and a schedule update O(route length).

* Candidate lists: a user is tried only next to (just before or just after) its `K`
  nearest users (travel both ways) that are on the route, and at the two ends. For
  U <= K + 1 that is every position.
* Construction: cheapest insertion (least added time) until no user fits.
* Improvement (iterated local search): remove a few users (a string of the route, or a
  user and its nearest routed neighbours), re-insert by noisy cheapest insertion, and
  keep the result when it serves more users, or as many ending no later than a
  threshold that shrinks to zero over the run. The best route seen is returned.

Deterministic for a seed and an iteration count. A stop request (Ctrl-C, or the time
limit) in `control[0]` ends the search after the current iteration with the best route
so far. Memory: the travel matrix ((U+1)^2 float64, the caller's) dominates; the search
itself holds O(U * K) neighbour indices and O(U) route arrays.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from planner.solvers.env import DEADLINE_SLACK_S

NEIGHBOURS = 20  # K: candidate positions per user (2K + 2 insertion points)
_MARGIN_S = 1e-10  # a shift must fit the slack by this much (float noise)
_NOISE = 0.2  # insertion noise, in units of the median nearest-neighbour cost
_THRESHOLD = 0.5  # start of the acceptance threshold, in mean seconds per served user
_BLOCK = 256  # rows per block when ranking neighbours (bounds the temporary memory)


def nearest_users(travel: np.ndarray, k: int | None = None) -> np.ndarray:
    """(U, k) int64: for each user, the k other users nearest both ways, nearest first.

    k defaults to NEIGHBOURS (at most U - 1).
    """
    u = travel.shape[0] - 1
    k = NEIGHBOURS if k is None else k
    k = min(k, max(u - 1, 0))
    out = np.empty((u, k), np.int64)
    if k == 0:
        return out
    inner = travel[1:, 1:]
    for lo in range(0, u, _BLOCK):
        hi = min(u, lo + _BLOCK)
        cost = inner[lo:hi, :] + inner[:, lo:hi].T  # cost[r, x]: user lo+r to x and back
        cost[np.arange(hi - lo), np.arange(lo, hi)] = np.inf
        part = np.argpartition(cost, k - 1, axis=1)[:, :k]
        rank = np.argsort(np.take_along_axis(cost, part, axis=1), axis=1, kind="stable")
        out[lo:hi] = np.take_along_axis(part, rank, axis=1)
    return out


def default_iterations(n_users: int) -> int:
    """Ruin-and-recreate iterations when not told: fewer as each one costs more."""
    return int(min(5_000, max(300, 400_000 // max(n_users, 1))))


@njit(cache=True)
def _schedule(route: np.ndarray, n: int, travel: np.ndarray, service: np.ndarray,
              due: np.ndarray, done: np.ndarray, suf: np.ndarray) -> None:
    """Finish times of the route's users and the suffix minima of their slack."""
    t = 0.0
    pos = 0
    for m in range(n):
        j = route[m]
        t = t + travel[pos, j + 1] + service[j]
        done[m] = t
        pos = j + 1
    s = np.inf
    suf[n] = s
    for m in range(n - 1, -1, -1):
        slack = due[route[m]] - done[m]
        if slack < s:
            s = slack
        suf[m] = s


@njit(cache=True)
def _insert_cost(j: int, p: int, route: np.ndarray, n: int, done: np.ndarray,
                 suf: np.ndarray, travel: np.ndarray, service: np.ndarray,
                 due: np.ndarray) -> float:
    """Time added by serving user j before route position p; inf when infeasible."""
    if p > 0:
        t_prev = done[p - 1]
        a = route[p - 1] + 1
    else:
        t_prev = 0.0
        a = 0
    dj = t_prev + travel[a, j + 1] + service[j]
    if dj > due[j]:
        return np.inf
    if p == n:
        return dj - t_prev
    b = route[p] + 1
    delta = dj + travel[j + 1, b] - (t_prev + travel[a, b])
    if delta > suf[p] - _MARGIN_S:
        return np.inf
    return delta


@njit(cache=True)
def _best_position(j: int, route: np.ndarray, n: int, posof: np.ndarray, done: np.ndarray,
                   suf: np.ndarray, travel: np.ndarray, service: np.ndarray,
                   due: np.ndarray, nbr: np.ndarray, min_in: np.ndarray
                   ) -> tuple[float, int]:
    """User j's cheapest candidate insertion (cost, position); position -1 when none.

    Only positions in a window can be feasible (triangle inequality): before p_hi the
    UAV can still reach j and finish it in time, from p_lo on the users after it have
    the slack to wait for j's service. Outside it nothing is evaluated.
    """
    latest = due[j] - service[j] - min_in[j]  # the latest start of the leg to j
    if latest < 0.0:
        return np.inf, -1
    p_hi = np.searchsorted(done[:n], latest, side="right")
    p_lo = np.searchsorted(suf[:n + 1], service[j] + _MARGIN_S, side="left")
    if p_lo > p_hi:
        return np.inf, -1
    best, where = np.inf, -1
    for p in (p_lo, p_hi):
        c = _insert_cost(j, p, route, n, done, suf, travel, service, due)
        if c < best:
            best, where = c, p
    for k in range(nbr.shape[1]):
        px = posof[nbr[j, k]]
        if px < 0:
            continue
        for p in (px, px + 1):
            if p_lo <= p <= p_hi:
                c = _insert_cost(j, p, route, n, done, suf, travel, service, due)
                if c < best:
                    best, where = c, p
    return best, where


@njit(cache=True)
def _recreate(route: np.ndarray, n: int, posof: np.ndarray, done: np.ndarray,
              suf: np.ndarray, travel: np.ndarray, service: np.ndarray, due: np.ndarray,
              nbr: np.ndarray, min_in: np.ndarray, alive: np.ndarray, dead: np.ndarray,
              noise: float) -> int:
    """Insert users, cheapest (plus noise) first, until none fits; the new length.

    A user with no feasible candidate position is not tried again in this call: more
    users on the route only delay the others (triangle inequality).
    """
    u = service.shape[0]
    for j in range(u):
        dead[j] = not alive[j]
    while True:
        best, bj, bp = np.inf, -1, -1
        for j in range(u):
            if dead[j] or posof[j] >= 0:
                continue
            c, p = _best_position(j, route, n, posof, done, suf, travel, service, due, nbr,
                                  min_in)
            if p < 0:
                dead[j] = True
                continue
            if noise > 0.0:
                c += noise * np.random.random()
            if c < best:
                best, bj, bp = c, j, p
        if bj < 0:
            return n
        for m in range(n, bp, -1):
            route[m] = route[m - 1]
            posof[route[m]] = m
        route[bp] = bj
        posof[bj] = bp
        n += 1
        _schedule(route, n, travel, service, due, done, suf)


@njit(cache=True)
def _ruin(route: np.ndarray, n: int, posof: np.ndarray, nbr: np.ndarray,
          max_remove: int, gone: np.ndarray) -> int:
    """Remove a string of the route or a user and its routed neighbours; the new length."""
    q = 1 + np.random.randint(min(max_remove, n))
    c = route[np.random.randint(n)]
    for m in range(n):
        gone[m] = False
    if np.random.random() < 0.5:
        first = max(0, min(posof[c] - np.random.randint(q), n - q))
        for m in range(first, first + q):
            gone[m] = True
    else:
        gone[posof[c]] = True
        taken = 1
        for k in range(nbr.shape[1]):
            if taken >= q:
                break
            px = posof[nbr[c, k]]
            if px >= 0 and not gone[px]:
                gone[px] = True
                taken += 1
    kept = 0
    for m in range(n):
        j = route[m]
        if gone[m]:
            posof[j] = -1
        else:
            route[kept] = j
            posof[j] = kept
            kept += 1
    return kept


@njit(cache=True)
def _restore(route: np.ndarray, n: int, posof: np.ndarray, src: np.ndarray,
             src_n: int) -> int:
    """Make the working route a copy of `src`; its length."""
    for m in range(n):
        posof[route[m]] = -1
    for m in range(src_n):
        route[m] = src[m]
        posof[src[m]] = m
    return src_n


@njit(cache=True, nogil=True)
def search(travel: np.ndarray, service: np.ndarray, deadline: np.ndarray,
           nbr: np.ndarray, iterations: int, seed: int, control: np.ndarray) -> np.ndarray:
    """The best route found (user indices in service order).

    `control` (int64, 2): the iterations done go to control[1]; a non-zero control[0]
    ends the search after the current iteration, with the best route so far.
    """
    u = service.shape[0]
    np.random.seed(seed)
    due = deadline + DEADLINE_SLACK_S
    alive = np.empty(u, np.bool_)
    min_in = np.full(u, np.inf)  # each user's shortest inbound leg
    for a in range(u + 1):
        for j in range(u):
            if a != j + 1 and travel[a, j + 1] < min_in[j]:
                min_in[j] = travel[a, j + 1]
    for j in range(u):
        alive[j] = travel[0, j + 1] + service[j] <= due[j]
    route = np.empty(u + 1, np.int64)
    posof = -np.ones(u, np.int64)
    done = np.empty(u + 1)
    suf = np.empty(u + 2)
    dead = np.empty(u, np.bool_)
    gone = np.empty(u + 1, np.bool_)
    # the noise's scale: a typical cost of serving a user next to its nearest neighbour
    scale = 0.0
    if nbr.shape[1] > 0 and u > 0:
        near = np.empty(u)
        for j in range(u):
            near[j] = travel[nbr[j, 0] + 1, j + 1] + service[j]
        scale = np.median(near)
    _schedule(route, 0, travel, service, due, done, suf)
    n = _recreate(route, 0, posof, done, suf, travel, service, due, nbr, min_in, alive,
                  dead, 0.0)
    best_n, best_end = n, done[n - 1] if n > 0 else 0.0
    cur_n, cur_end = best_n, best_end
    cur = np.empty(u + 1, np.int64)
    cur[:n] = route[:n]
    best = cur.copy()
    control[1] = 0
    for it in range(iterations):
        if control[0] != 0 or cur_n == 0:
            break
        n = _ruin(route, n, posof, nbr, 10, gone)
        _schedule(route, n, travel, service, due, done, suf)
        n = _recreate(route, n, posof, done, suf, travel, service, due, nbr, min_in, alive,
                      dead, _NOISE * scale)
        end = done[n - 1] if n > 0 else 0.0
        threshold = _THRESHOLD * (1.0 - it / iterations) * cur_end / max(cur_n, 1)
        if n > cur_n or (n == cur_n and end <= cur_end + threshold):
            cur[:n] = route[:n]
            cur_n, cur_end = n, end
            if n > best_n or (n == best_n and end < best_end):
                best[:n] = route[:n]
                best_n, best_end = n, end
        else:
            n = _restore(route, n, posof, cur, cur_n)
            _schedule(route, n, travel, service, due, done, suf)
        control[1] = it + 1
    return best[:best_n].copy()


def candidate_users(travel: np.ndarray, service: np.ndarray, deadline: np.ndarray,
                    order: tuple[int, ...], nbr: np.ndarray, limit: int) -> np.ndarray:
    """The users of `order`, then their nearest neighbours (nearest first, round robin)
    that can be served at all, up to `limit` users in all (sorted indices)."""
    can = travel[0, 1:] + service <= deadline + DEADLINE_SLACK_S
    chosen = list(dict.fromkeys(order))[:limit]
    seen = set(chosen)
    for k in range(nbr.shape[1]):
        for j in order:
            x = int(nbr[j, k])
            if len(chosen) >= limit:
                return np.array(sorted(chosen), np.int64)
            if x not in seen and can[x]:
                seen.add(x)
                chosen.append(x)
    return np.array(sorted(chosen), np.int64)


def heuristic_order(travel: np.ndarray, service: np.ndarray, deadline: np.ndarray,
                    seed: int, iterations: int | None = None,
                    control: np.ndarray | None = None,
                    nbr: np.ndarray | None = None) -> tuple[int, ...]:
    """Service order by insertion and ruin and recreate; see the module docstring.

    `nbr` is `nearest_users(travel)` when the caller has it already.
    """
    u = service.shape[0]
    if u == 0:
        return ()
    if control is None:
        control = np.zeros(2, np.int64)
    if nbr is None:
        nbr = nearest_users(travel)
    its = default_iterations(u) if iterations is None else iterations
    order = search(travel, service, deadline, nbr, its, int(seed) % (2**31 - 1), control)
    return tuple(int(i) for i in order)
