"""Heuristic for many users: cheapest insertion, then ruin and recreate.

The problem is an orienteering problem with deadlines: one open route from the start,
every user worth one, user j satisfied when it finishes by its deadline. With deadlines
only (no earliest times) the UAV never waits, so inserting a user shifts every later
user by the same time `delta`; the insertion is feasible when the user itself finishes
in time and `delta` fits the least slack (deadline - finish) of the users after it.
Keeping each position's finish time and that suffix minimum makes a feasibility test
O(1), and a schedule update O(route length).

* Candidate lists: a user is tried only next to (just before or just after) its `K`
  nearest users (travel both ways) that are on the route, and at the two edges of the
  window of positions that can be feasible at all. For U <= K + 1 that is every
  position. The legs between a user and its neighbours are kept with the lists, so most
  candidates are ruled out, or costed, without reading the matrix.
* Construction: cheapest insertion (least added time) until no user fits, as a lazy
  greedy: a heap of cached costs, which an insertion can only make lower bounds, so
  only the user on top and those next to the change are evaluated again (`_recreate`).
  O(U K log U) instead of O(U^2 K).
* Improvement (iterated local search): remove a few users (a string of the route, or a
  user and its nearest routed neighbours), re-insert by noisy cheapest insertion (the
  noise wider every other iteration), and keep the result when it serves more users,
  or as many ending no later than a threshold that shrinks to zero over a cycle
  (`CYCLE` iterations, more for long routes). Cycles start in turn from the best
  route and from a fresh construction around a user drawn at random: where deadlines
  are tight and few of many users fit, the best routes lie in different regions and
  share no user, which small ruins of one route never reach. The best route seen is
  returned; the schedule does not depend on the iteration count, so a longer run never
  returns a worse one. An iteration costs O(U) evaluations (the unrouted users, once
  each) plus O(log U) per insertion.

* Energy budget (optional): the same O(1) test for the budget's prefix rule, with the
  energy spent after each position and the suffix minima of what is left after ending
  the mission there (`_energy_delta`); routes serving as many users compare by the
  mission's energy. Each iteration costs insertions by a mix of time and energy drawn
  anew (energy as seconds at the typical user's rate): by time alone, a search where
  the battery binds keeps users that are cheap to reach but costly to serve or to fly
  to against the wind, and misses the fitting route of one user more.

Deterministic for a seed and an iteration count. A stop request (Ctrl-C, or the time
limit) in `control[0]` ends the search after the current iteration with the best route
so far. Memory: the travel matrix ((U+1)^2 float64, the caller's) dominates; the search
itself holds O(U * K) neighbour indices and legs (4 arrays of U x K, 3.2 MB at
U = 5000) and O(U) route arrays and heap.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from planner.solvers.env import DEADLINE_SLACK_S, ENERGY_SLACK_WH, turn_extra

NEIGHBOURS = 20  # K: candidate positions per user (2K + 2 insertion points)
_MARGIN_S = 1e-10  # a shift must fit the slack by this much (float noise)
_MARGIN_WH = 1e-10  # the same for energy
_NOISE = 0.2  # insertion noise, in units of the median nearest-neighbour cost, and
_NOISE_WIDE = 1.0  # every other iteration this (diversifies: small U reach the optimum)
_THRESHOLD = 0.5  # start of the acceptance threshold, in mean seconds per served user
# Iterations per cycle: CYCLE, or _CYCLE_PER_USER per user of the best route when more
# (a long route takes more ruins to work through). Each cycle shrinks the threshold from
# _THRESHOLD to 0 and starts from the best route (even cycles) or from a fresh
# construction around a user drawn at random (odd ones). The schedule is the cycles',
# never the run's: the first N iterations are the same whatever the total, so more
# iterations (a longer time limit) never return a worse route, and a long run keeps
# exploring instead of freezing.
CYCLE = 200
_CYCLE_PER_USER = 2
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
        # cost[r, x]: user lo+r to x plus x back to lo+r (row = from): the sum of both
        # directions, so the lists do not depend on which way the wind blows
        cost = inner[lo:hi, :] + inner[:, lo:hi].T
        cost[np.arange(hi - lo), np.arange(lo, hi)] = np.inf
        part = np.argpartition(cost, k - 1, axis=1)[:, :k]
        rank = np.argsort(np.take_along_axis(cost, part, axis=1), axis=1, kind="stable")
        out[lo:hi] = np.take_along_axis(part, rank, axis=1)
    return out


def default_iterations(n_users: int) -> int:
    """Ruin-and-recreate iterations when not told: fewer as each one costs more.

    An iteration costs about O(U) (every unrouted user is evaluated once), so 10^6 / U
    of them take about the same time at every size (~0.25 s on the bench machine),
    within 500..10 000.
    """
    return int(min(10_000, max(500, 1_000_000 // max(n_users, 1))))


@njit(cache=True)
def _schedule(route: np.ndarray, leg: np.ndarray, n: int, service: np.ndarray,
              due: np.ndarray, done: np.ndarray, suf: np.ndarray, start: int,
              es: tuple | None, ebud: float) -> None:
    """Finish times of the route's users from position `start` on (those before it are
    unchanged) and the suffix minima of their slack.

    `leg[m]` is the travel time to route[m] from the stop before it, so this never reads
    the matrix (a cache miss a read at large U); the sums are those of `timing.timeline`.
    With a budget (`es` not None), the same for energy (`es`, see `search`): the energy
    spent after each user, read from the matrix, and the suffix minima of the energy
    left after ending the mission there.
    """
    t = done[start - 1] if start > 0 else 0.0
    for m in range(start, n):
        t = t + leg[m] + service[route[m]]
        done[m] = t
    s = np.inf
    suf[n] = s
    for m in range(n - 1, -1, -1):
        slack = due[route[m]] - done[m]
        if slack < s:
            s = slack
        suf[m] = s
    if es is not None:
        _schedule_energy(n, start, es, ebud)


@njit(cache=True)
def _schedule_energy(n: int, start: int, es: tuple, ebud: float) -> None:
    """`_schedule`'s energy part: energy spent after each position from `start` on, and
    the suffix minima of what is left after ending the mission there."""
    energy, ecum, esuf, eend, route = es[0], es[1], es[2], es[3], es[4]
    e = ecum[start - 1] if start > 0 else 0.0
    for m in range(start, n):
        e += energy[route[m - 1] + 1 if m > 0 else 0, route[m] + 1]
        ecum[m] = e
    s = np.inf
    esuf[n] = s
    for m in range(n - 1, -1, -1):
        slack = ebud - ecum[m] - eend[route[m]]
        if slack < s:
            s = slack
        esuf[m] = s


@njit(cache=True)
def _shift(j: int, p: int, t_in: float, t_out: float, leg: np.ndarray, n: int,
           done: np.ndarray, suf: np.ndarray, service: np.ndarray,
           due: np.ndarray) -> float:
    """Time added by serving user j before route position p, given the legs into it
    (t_in) and out of it (t_out, unused at the end); inf when infeasible (in time; the
    budget is `_energy_delta`'s)."""
    t_prev = done[p - 1] if p > 0 else 0.0
    dj = t_prev + t_in + service[j]
    if dj > due[j]:
        return np.inf
    if p == n:
        delta = dj - t_prev
    else:
        delta = dj + t_out - (t_prev + leg[p])
        if delta > suf[p] - _MARGIN_S:
            return np.inf
    return delta


@njit(cache=True, inline="always")
def _energy_delta(j: int, p: int, n: int, es: tuple, ebud: float) -> float:
    """Energy added to the mission (its ending included) by serving user j before route
    position p; inf when that breaks the budget's prefix rule, for j or for a user after
    it: O(1) with `_schedule`'s energy spent and suffix minima, the energy legs read from
    the matrix.

    Its own function, called by the callers of `_shift` (through `_with_energy`) and
    inlined into them: passing the energy arrays down to `_shift` costs reference
    counting on every call."""
    energy, ecum, esuf, eend, route = es[0], es[1], es[2], es[3], es[4]
    a = route[p - 1] + 1 if p > 0 else 0
    e_prev = ecum[p - 1] if p > 0 else 0.0
    e_in = energy[a, j + 1]
    if e_prev + e_in + eend[j] > ebud:
        return np.inf
    if p == n:  # the mission now ends from j
        return e_in + eend[j] - (eend[route[n - 1]] if n > 0 else energy[0, 0])
    d_e = e_in + energy[j + 1, route[p] + 1] - (ecum[p] - e_prev)
    if d_e > esuf[p] - _MARGIN_WH:
        return np.inf
    return d_e


@njit(cache=True, inline="always")
def _with_energy(c: float, j: int, p: int, n: int, es: tuple, ebud: float,
                 best: float, tw: float, ew: float) -> float:
    """The insertion cost `c` (time added) with the budget: inf when it breaks, else
    tw c + ew (energy added) (`ew` in s per Wh, `es[5]` read once by the caller). A cost
    of time alone that cannot beat `best` is returned unchecked (the caller drops it)."""
    if c == np.inf:
        return c
    if ew == 0.0:
        if c >= best:
            return c
        return c if _energy_delta(j, p, n, es, ebud) < np.inf else np.inf
    d_e = _energy_delta(j, p, n, es, ebud)
    if d_e == np.inf:
        return d_e
    return tw * c + ew * d_e


@njit(cache=True)
def _insert_cost(j: int, p: int, route: np.ndarray, leg: np.ndarray, n: int,
                 done: np.ndarray, suf: np.ndarray, travel: np.ndarray,
                 service: np.ndarray, due: np.ndarray, tt: tuple | None) -> float:
    """Time added by serving user j before route position p; inf when infeasible."""
    if tt is not None:
        return _insert_cost_turn(j, p, route, leg, n, done, suf, travel, service, due,
                                 tt[0], tt[1])
    a = route[p - 1] + 1 if p > 0 else 0
    t_out = travel[j + 1, route[p] + 1] if p < n else 0.0
    return _shift(j, p, travel[a, j + 1], t_out, leg, n, done, suf, service, due)


@njit(cache=True)
def _insert_cost_turn(j: int, p: int, route: np.ndarray, leg: np.ndarray, n: int,
                      done: np.ndarray, suf: np.ndarray, travel: np.ndarray,
                      service: np.ndarray, due: np.ndarray, nodes: np.ndarray,
                      half: float) -> float:
    """`_insert_cost` with the turn term (`env.turn_extra`): the legs into j and out of
    it take their turns, and the leg after the next user b changes too (b is now reached
    from j), so b and the users after it shift by different times: b's must fit its own
    slack, the rest's (the time added, returned) the least slack after b."""
    a = route[p - 1] + 1 if p > 0 else 0
    z = route[p - 2] + 1 if p > 1 else 0
    t_prev = done[p - 1] if p > 0 else 0.0
    dj = t_prev + travel[a, j + 1] + turn_extra(z, a, j + 1, nodes, half) + service[j]
    if dj > due[j]:
        return np.inf
    if p == n:
        return dj - t_prev
    b = route[p] + 1
    d_b = dj + travel[j + 1, b] + turn_extra(a, j + 1, b, nodes, half) - (t_prev + leg[p])
    if p + 1 == n:
        return d_b if d_b <= suf[p] - _MARGIN_S else np.inf
    if d_b > due[b - 1] - done[p] - _MARGIN_S:
        return np.inf
    c = route[p + 1] + 1
    d_c = d_b + travel[b, c] + turn_extra(j + 1, b, c, nodes, half) - leg[p + 1]
    if d_c > suf[p + 1] - _MARGIN_S:
        return np.inf
    return d_c


@njit(cache=True)
def _relegs(route: np.ndarray, leg: np.ndarray, lo: int, hi: int, travel: np.ndarray,
            tt: tuple) -> None:
    """leg[m] for m in lo..hi - 1 from the route, with the turn term (`tt` = (nodes,
    turn_s / 2)): the leg into route[m] takes the turn at the stop before it."""
    for m in range(lo, hi):
        at = route[m - 1] + 1 if m > 0 else 0
        before = route[m - 2] + 1 if m > 1 else 0
        leg[m] = travel[at, route[m] + 1] + turn_extra(before, at, route[m] + 1, tt[0],
                                                        tt[1])


@njit(cache=True)
def _best_position(j: int, route: np.ndarray, leg: np.ndarray, n: int, posof: np.ndarray,
                   done: np.ndarray, suf: np.ndarray, pb: tuple, es: tuple | None,
                   ebud: float, tt: tuple | None) -> tuple[float, int]:
    """User j's cheapest candidate insertion (cost, position); position -1 when none.

    Only positions in a window are tried: before p_hi the UAV can still reach j and
    finish it in time (any legs), from p_lo on the users after it have the slack to wait
    for j's service (a delay of at least that under the triangle inequality; without it
    a position before p_lo may be feasible and is missed, never an infeasible one taken:
    `_shift` checks every candidate). Next to a neighbour x, one leg is x's (kept with
    the candidate lists) and the other at least j's shortest one, which rules most
    positions out without reading the matrix. Legs are directed: x's leg is nbr_out
    (j -> x) when j goes just before x, nbr_in (x -> j) just after.

    With the turn term (`tt` = (nodes, turn_s / 2), None: none), `min_in` already allows
    for it, the window and the neighbour tests are widened by 2 turn_s (the turns
    before and after j, and the one at the next user, can take back up to that), and
    every candidate is costed by `_insert_cost_turn`.
    """
    travel, service, due, min_in, min_out, nbr, nbr_in, nbr_out = pb
    tw, ew = (es[5][0], es[5][1]) if es is not None else (1.0, 0.0)
    relax = 4.0 * tt[1] if tt is not None else 0.0
    s = service[j]
    latest = due[j] - s - min_in[j]  # the latest start of the leg to j
    if latest < 0.0:
        return np.inf, -1
    p_hi = np.searchsorted(done[:n], latest, side="right")
    p_lo = np.searchsorted(suf[:n + 1], s - relax + _MARGIN_S, side="left")
    if p_lo > p_hi:
        return np.inf, -1
    best, where = np.inf, -1
    for p in (p_lo, p_hi):
        c = _insert_cost(j, p, route, leg, n, done, suf, travel, service, due, tt)
        if es is not None:
            c = _with_energy(c, j, p, n, es, ebud, best, tw, ew)
        if c < best:
            best, where = c, p
    for k in range(nbr.shape[1]):
        px = posof[nbr[j, k]]
        if px < 0:
            continue
        p = px  # just before x: the leg out is known
        if p_lo <= p <= p_hi and (s + min_in[j] + nbr_out[j, k] - leg[p] - relax
                                  <= suf[p] - _MARGIN_S):
            if tt is not None:
                c = _insert_cost(j, p, route, leg, n, done, suf, travel, service, due, tt)
            else:
                t_in = travel[route[p - 1] + 1 if p > 0 else 0, j + 1]
                c = _shift(j, p, t_in, nbr_out[j, k], leg, n, done, suf, service, due)
            if es is not None:
                c = _with_energy(c, j, p, n, es, ebud, best, tw, ew)
            if c < best:
                best, where = c, p
        p = px + 1  # just after x: the leg in is known
        if p_lo <= p <= p_hi and (p == n or s + nbr_in[j, k] + min_out[j] - leg[p]
                                  - relax <= suf[p] - _MARGIN_S):
            if tt is not None:
                c = _insert_cost(j, p, route, leg, n, done, suf, travel, service, due, tt)
            else:
                t_out = travel[j + 1, route[p] + 1] if p < n else 0.0
                c = _shift(j, p, nbr_in[j, k], t_out, leg, n, done, suf, service, due)
            if es is not None:
                c = _with_energy(c, j, p, n, es, ebud, best, tw, ew)
            if c < best:
                best, where = c, p
    return best, where


@njit(cache=True)
def _reverse(nbr: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Reverse candidate lists (CSR): the users j with x in nbr[j] are
    idx[ptr[x]:ptr[x + 1]], in increasing j."""
    u, k = nbr.shape
    ptr = np.zeros(u + 1, np.int64)
    for j in range(u):
        for c in range(k):
            ptr[nbr[j, c] + 1] += 1
    for x in range(u):
        ptr[x + 1] += ptr[x]
    fill = ptr[:-1].copy()
    idx = np.empty(u * k, np.int64)
    for j in range(u):
        for c in range(k):
            x = nbr[j, c]
            idx[fill[x]] = j
            fill[x] += 1
    return ptr, idx


@njit(cache=True)
def _push(heap: tuple, key: float, j: int, ver: np.ndarray, dead: np.ndarray) -> None:
    """Add (key, j) to the binary min-heap (ties: the lower j first); entries whose
    user has a newer one (or is done) are dropped when the arrays are full."""
    hkey, hj, hver, size = heap
    if size[0] == hkey.shape[0]:  # compact: keep the live entries only, then re-heap
        m = 0
        for i in range(size[0]):
            if hver[i] == ver[hj[i]] and not dead[hj[i]]:
                hkey[m], hj[m], hver[m] = hkey[i], hj[i], hver[i]
                m += 1
        size[0] = m
        for i in range(m // 2 - 1, -1, -1):
            _sift_down(hkey, hj, hver, m, i)
    i = size[0]
    size[0] += 1
    while i > 0:
        up = (i - 1) // 2
        if hkey[up] < key or (hkey[up] == key and hj[up] < j):
            break
        hkey[i], hj[i], hver[i] = hkey[up], hj[up], hver[up]
        i = up
    hkey[i], hj[i], hver[i] = key, j, ver[j]


@njit(cache=True)
def _sift_down(hkey: np.ndarray, hj: np.ndarray, hver: np.ndarray, size: int,
               i: int) -> None:
    """Restore the heap order below entry i."""
    key, j, v = hkey[i], hj[i], hver[i]
    while True:
        c = 2 * i + 1
        if c >= size:
            break
        if c + 1 < size and (hkey[c + 1] < hkey[c]
                             or (hkey[c + 1] == hkey[c] and hj[c + 1] < hj[c])):
            c += 1
        if key < hkey[c] or (key == hkey[c] and j < hj[c]):
            break
        hkey[i], hj[i], hver[i] = hkey[c], hj[c], hver[c]
        i = c
    hkey[i], hj[i], hver[i] = key, j, v


@njit(cache=True)
def _pop(heap: tuple) -> tuple[int, int]:
    """Remove the least entry: (user, its version)."""
    hkey, hj, hver, size = heap
    j, v = hj[0], hver[0]
    size[0] -= 1
    m = size[0]
    if m > 0:
        hkey[0], hj[0], hver[0] = hkey[m], hj[m], hver[m]
        _sift_down(hkey, hj, hver, m, 0)
    return j, v


@njit(cache=True)
def _recreate(route: np.ndarray, leg: np.ndarray, n: int, posof: np.ndarray,
              done: np.ndarray, suf: np.ndarray, pb: tuple, alive: np.ndarray,
              noise: float, rev: tuple, cache: tuple, heap: tuple, es: tuple | None,
              ebud: float, tt: tuple | None) -> int:
    """Insert users, cheapest (plus a noise drawn once per user) first, until none fits;
    the new length.

    Lazy greedy over a heap of each user's cheapest insertion cost. An insertion only
    delays users and shrinks slack, so every other position keeps its cost (leg in +
    hold + leg out - leg skipped) and can only lose its feasibility: a cached cost stays
    a lower bound of the user's best among its old candidates. The new candidates, either
    side of the inserted user, are costed at once for the users with it or one of its two
    neighbours in their candidate lists. So only the user on top is evaluated again in
    full (which also moves its window's edges); it is inserted when it still costs no
    more than the next key, else it goes back with its new cost.
    A user with no feasible candidate position is not tried again in this call: more
    users on the route only delay the others (triangle inequality; without it a user may
    be missed, but every insertion is checked in full, so the route stays feasible).
    """
    travel, service, due = pb[0], pb[1], pb[2]
    rev_ptr, rev_idx = rev
    cost, jitter, ver, dead = cache
    tw, ew = (es[5][0], es[5][1]) if es is not None else (1.0, 0.0)
    u = service.shape[0]
    heap[3][0] = 0
    for j in range(u):
        dead[j] = not alive[j] or posof[j] >= 0
        ver[j] += 1
        if dead[j]:
            continue
        jitter[j] = noise * np.random.random() if noise > 0.0 else 0.0
        c, p = _best_position(j, route, leg, n, posof, done, suf, pb, es, ebud, tt)
        if p < 0:
            dead[j] = True
            continue
        cost[j] = c
        _push(heap, c + jitter[j], j, ver, dead)
    while True:
        bj, bp = -1, -1
        while heap[3][0] > 0:
            j, v = _pop(heap)
            if dead[j] or v != ver[j]:
                continue
            c, p = _best_position(j, route, leg, n, posof, done, suf, pb, es, ebud, tt)
            if p < 0:
                dead[j] = True
                continue
            if heap[3][0] == 0 or c + jitter[j] <= heap[0][0]:
                bj, bp = j, p
                break
            cost[j] = c
            ver[j] += 1
            _push(heap, c + jitter[j], j, ver, dead)
        if bj < 0:
            return n
        a = route[bp - 1] if bp > 0 else -1
        b = route[bp] if bp < n else -1
        for m in range(n, bp, -1):
            route[m] = route[m - 1]
            leg[m] = leg[m - 1]
            posof[route[m]] = m
        route[bp] = bj
        posof[bj] = bp
        dead[bj] = True
        n += 1
        if tt is not None:  # the legs into bj, b and the user after b take new turns
            _relegs(route, leg, bp, min(bp + 3, n), travel, tt)
        else:
            leg[bp] = travel[a + 1, bj + 1]
            if b >= 0:
                leg[bp + 1] = travel[bj + 1, b + 1]
        _schedule(route, leg, n, service, due, done, suf, bp, es, ebud)
        for x in (bj, a, b):
            if x < 0:
                continue
            for r in range(rev_ptr[x], rev_ptr[x + 1]):
                j = rev_idx[r]
                if dead[j]:
                    continue
                for q in (bp, bp + 1):  # the two new positions, either side of bj
                    c = _insert_cost(j, q, route, leg, n, done, suf, travel, service, due,
                                     tt)
                    if es is not None:
                        c = _with_energy(c, j, q, n, es, ebud, cost[j], tw, ew)
                    if c < cost[j]:
                        cost[j] = c
                        ver[j] += 1
                        _push(heap, c + jitter[j], j, ver, dead)


@njit(cache=True)
def _ruin(route: np.ndarray, leg: np.ndarray, n: int, posof: np.ndarray, nbr: np.ndarray,
          travel: np.ndarray, max_remove: int, gone: np.ndarray, tt: tuple | None) -> int:
    """Remove a string of the route or a user and its routed neighbours; the new length.
    With the turn term (`tt`), every leg is computed again (a turn moves with the stop
    before it)."""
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
            if m > 0 and gone[m - 1]:  # a new leg, from the last stop kept
                leg[kept] = travel[route[kept - 1] + 1 if kept > 0 else 0, j + 1]
            else:
                leg[kept] = leg[m]
            route[kept] = j
            posof[j] = kept
            kept += 1
    if tt is not None:
        _relegs(route, leg, 0, kept, travel, tt)
    return kept


@njit(cache=True)
def _drop_late(route: np.ndarray, leg: np.ndarray, n: int, posof: np.ndarray,
               travel: np.ndarray, service: np.ndarray, due: np.ndarray, es: tuple | None,
               ebud: float, tt: tuple | None = None) -> int:
    """Drop, in route order, the users that finish late (or break the budget's prefix
    rule); the new length.

    A ruin replaces a removed stretch by one direct leg. Under the triangle inequality
    that leg is never longer, so nothing is dropped; with wind or overheads a detour can
    beat the direct leg, the users after the stretch finish later, and without this the
    route would count users it does not serve in time. Energy legs need not obey the
    inequality either (hover energy is folded into the arrival).
    """
    t = 0.0
    e = 0.0
    kept = 0
    for m in range(n):
        j = route[m]
        prev = route[kept - 1] + 1 if kept > 0 else 0  # the last stop kept (row = from)
        if tt is not None:  # the leg's turn, at the last stop kept, from the one before
            before = route[kept - 2] + 1 if kept > 1 else 0
            lg = travel[prev, j + 1] + turn_extra(before, prev, j + 1, tt[0], tt[1])
        else:
            lg = leg[m] if kept == m else travel[prev, j + 1]
        d = t + lg + service[j]
        if d > due[j]:
            posof[j] = -1
            continue
        if es is not None:
            if e + es[0][prev, j + 1] + es[3][j] > ebud:
                posof[j] = -1
                continue
            e += es[0][prev, j + 1]
        route[kept] = j
        leg[kept] = lg
        posof[j] = kept
        kept += 1
        t = d
    return kept


@njit(cache=True)
def _restore(route: np.ndarray, leg: np.ndarray, n: int, posof: np.ndarray,
             src: np.ndarray, src_leg: np.ndarray, src_n: int) -> int:
    """Make the working route (and its legs) a copy of `src`; its length."""
    for m in range(n):
        posof[route[m]] = -1
    for m in range(src_n):
        route[m] = src[m]
        leg[m] = src_leg[m]
        posof[src[m]] = m
    return src_n


@njit(cache=True)
def _fresh_start(r: int, route: np.ndarray, leg: np.ndarray, n: int, posof: np.ndarray,
                 done: np.ndarray, suf: np.ndarray, pb: tuple, alive: np.ndarray,
                 rev: tuple, cache: tuple, heap: tuple, es: tuple | None,
                 ebud: float, tt: tuple | None) -> int:
    """Replace the working route by a cheapest insertion around user r (served first,
    by time added alone, as the first construction); its length.

    Where few users fit (tight deadlines, many users), the best routes of different
    regions share no user, and ruins of a few users around one route never reach
    another region: a restart there does.
    """
    travel, service, due = pb[0], pb[1], pb[2]
    for m in range(n):
        posof[route[m]] = -1
    route[0] = r
    leg[0] = travel[0, r + 1]
    posof[r] = 0
    if es is not None:
        es[5][0] = 1.0
        es[5][1] = 0.0
    _schedule(route, leg, 1, service, due, done, suf, 0, es, ebud)
    return _recreate(route, leg, 1, posof, done, suf, pb, alive, 0.0, rev, cache, heap,
                     es, ebud, tt)


@njit(cache=True)
def _route_end(n: int, done: np.ndarray, es: tuple | None) -> float:
    """What the acceptance compares between routes serving as many users: the finish
    time, or with a budget the mission's energy (its ending included)."""
    if es is not None:
        return es[1][n - 1] + es[3][es[4][n - 1]] if n > 0 else es[0][0, 0]
    return done[n - 1] if n > 0 else 0.0


@njit(cache=True, nogil=True)
def search(travel: np.ndarray, service: np.ndarray, deadline: np.ndarray,
           nbr: np.ndarray, iterations: int, seed: int, control: np.ndarray,
           es: tuple | None, ebud: float, route: np.ndarray,
           tt: tuple | None = None) -> np.ndarray:
    """The best route found (user indices in service order).

    `control` (int64, 2): the iterations done go to control[1]; a non-zero control[0]
    ends the search after the current iteration, with the best route so far.
    With a budget (`es` = `energy_state(energy, route)`, `ebud` the budget plus slack,
    Wh; None: none, and numba compiles a search without any energy code), every
    insertion keeps the prefix rule, checked in O(1) like the deadlines (`_shift`), and
    of two routes serving as many users the one spending less energy is preferred (the
    acceptance's time is then energy). `route` (int64, U + 1) is the working route.
    With the turn term (`tt` = (nodes (U+1, 2), turn_s / 2), `env.turn_extra`; None:
    none, compiled without it), every leg of the route takes its turn and every
    insertion is checked with them (`_insert_cost_turn`); the energy legs do not.
    """
    u = service.shape[0]
    k = nbr.shape[1]
    np.random.seed(seed)
    due = deadline + DEADLINE_SLACK_S
    min_in = np.full(u, np.inf)  # each user's shortest leg in (from the start too)
    min_out = np.full(u, np.inf)  # and out (to users: the return home is never flown)
    half = tt[1] if tt is not None else 0.0  # a turn takes at most this off a leg
    for a in range(u + 1):
        for j in range(u):
            if a != j + 1:
                m_in = travel[a, j + 1] - (half if a > 0 else 0.0)
                if m_in < min_in[j]:
                    min_in[j] = m_in
                if a > 0 and travel[j + 1, a] < min_out[j]:
                    min_out[j] = travel[j + 1, a]
    nbr_in = np.empty((u, k))  # the legs between each user and its neighbours
    nbr_out = np.empty((u, k))
    for j in range(u):
        for c in range(k):
            nbr_in[j, c] = travel[nbr[j, c] + 1, j + 1]
            nbr_out[j, c] = travel[j + 1, nbr[j, c] + 1]
    pb = (travel, service, due, min_in, min_out, nbr, nbr_in, nbr_out)
    # users that can be served at all: straight from the start (with a detour faster than
    # that leg, a user out of it might still fit; it is left out, a loss, not an error)
    alive = np.empty(u, np.bool_)
    for j in range(u):
        alive[j] = travel[0, j + 1] + service[j] <= due[j]
        if es is not None:
            alive[j] = alive[j] and es[0][0, j + 1] + es[3][j] <= ebud
    leg = np.empty(u + 1)
    posof = -np.ones(u, np.int64)
    done = np.empty(u + 1)
    suf = np.empty(u + 2)
    gone = np.empty(u + 1, np.bool_)
    rev = _reverse(nbr)
    cache = (np.empty(u), np.zeros(u), np.zeros(u, np.int64), np.empty(u, np.bool_))
    cap = 4 * u + 16
    heap = (np.empty(cap), np.empty(cap, np.int64), np.empty(cap, np.int64),
            np.zeros(1, np.int64))
    # the noise's scale: a typical cost of serving a user next to its nearest neighbour
    scale = 0.0
    if k > 0 and u > 0:
        near = np.empty(u)
        for j in range(u):
            near[j] = nbr_in[j, 0] + service[j]
        scale = np.median(near)
    rate = 0.0  # seconds per Wh: the same typical cost in energy, to mix the two
    if es is not None and k > 0 and u > 0:
        near_e = np.empty(u)
        for j in range(u):
            near_e[j] = es[0][nbr[j, 0] + 1, j + 1]
        typical_e = np.median(near_e)
        if typical_e > 0.0:
            rate = scale / typical_e
    _schedule(route, leg, 0, service, due, done, suf, 0, es, ebud)
    n = _recreate(route, leg, 0, posof, done, suf, pb, alive, 0.0, rev, cache, heap, es,
                  ebud, tt)
    best_n, best_end = n, _route_end(n, done, es)
    cur_n, cur_end = best_n, best_end
    cur = np.empty(u + 1, np.int64)
    cur_leg = np.empty(u + 1)
    cur[:n] = route[:n]
    cur_leg[:n] = leg[:n]
    best = cur.copy()
    best_leg = cur_leg.copy()
    starts = np.nonzero(alive)[0]  # the users a fresh start may begin with
    c0, clen, cyc = 0, max(CYCLE, int(_CYCLE_PER_USER * best_n)), 0
    control[1] = 0
    for it in range(iterations):
        if control[0] != 0 or cur_n == 0:
            break
        if it - c0 == clen:  # a new cycle: from the best, or from elsewhere
            c0, clen, cyc = it, max(CYCLE, int(_CYCLE_PER_USER * best_n)), cyc + 1
            if cyc % 2 == 1:
                r = starts[np.random.randint(starts.shape[0])]
                n = _fresh_start(r, route, leg, n, posof, done, suf, pb, alive, rev,
                                 cache, heap, es, ebud, tt)
                cur[:n] = route[:n]
                cur_leg[:n] = leg[:n]
                cur_n, cur_end = n, _route_end(n, done, es)
            else:
                n = _restore(route, leg, n, posof, best, best_leg, best_n)
                _schedule(route, leg, n, service, due, done, suf, 0, es, ebud)
                cur[:n] = route[:n]
                cur_leg[:n] = leg[:n]
                cur_n, cur_end = best_n, best_end
        n = _ruin(route, leg, n, posof, nbr, travel, 10, gone, tt)
        n = _drop_late(route, leg, n, posof, travel, service, due, es, ebud, tt)
        _schedule(route, leg, n, service, due, done, suf, 0, es, ebud)
        noise = (_NOISE if it % 2 == 0 else _NOISE_WIDE) * scale
        if es is not None:  # the insertion cost: time, energy or a mix, drawn anew
            w = np.random.random()
            es[5][0] = 1.0 - w
            es[5][1] = w * rate
        n = _recreate(route, leg, n, posof, done, suf, pb, alive, noise, rev, cache, heap,
                      es, ebud, tt)
        end = _route_end(n, done, es)
        phase = 1.0 - (it - c0) / clen  # of the cycle, not of the run (see CYCLE)
        threshold = _THRESHOLD * phase * cur_end / max(cur_n, 1)
        if n > cur_n or (n == cur_n and end <= cur_end + threshold):
            cur[:n] = route[:n]
            cur_leg[:n] = leg[:n]
            cur_n, cur_end = n, end
            if n > best_n or (n == best_n and end < best_end):
                best[:n] = route[:n]
                best_leg[:n] = leg[:n]
                best_n, best_end = n, end
        else:
            n = _restore(route, leg, n, posof, cur, cur_leg, cur_n)
            _schedule(route, leg, n, service, due, done, suf, 0, es, ebud)
        control[1] = it + 1
    return best[:best_n].copy()


def candidate_users(travel: np.ndarray, service: np.ndarray, deadline: np.ndarray,
                    order: tuple[int, ...], nbr: np.ndarray, limit: int,
                    energy: np.ndarray | None = None,
                    budget_wh: float = np.inf) -> np.ndarray:
    """The users of `order`, then their nearest neighbours (nearest first, round robin)
    that can be served at all (in time and, with `energy` and a finite `budget_wh`,
    within the budget straight from the start), up to `limit` users in all (sorted
    indices)."""
    can = travel[0, 1:] + service <= deadline + DEADLINE_SLACK_S
    if energy is not None and np.isfinite(budget_wh):
        can &= energy[0, 1:] + energy[1:, 0] <= budget_wh + ENERGY_SLACK_WH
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


def energy_state(energy: np.ndarray, route: np.ndarray) -> tuple[np.ndarray, ...]:
    """The search's energy arrays: the matrix, the energy spent after each route
    position, the suffix minima of what is left after ending the mission there, each
    user's ending, the route they are for (`search`'s own) and the insertion cost's
    weights of time and energy (s per s, s per Wh; `search` draws them).

    Built here, not in the kernel: numba cannot compile a variable that is a tuple in one
    branch and None in the other, and with None (no budget) it drops every energy branch,
    so no helper pays for passing arrays it does not use.
    """
    energy = np.ascontiguousarray(energy, dtype=np.float64)
    u = energy.shape[0] - 1
    return (energy, np.empty(u + 1), np.empty(u + 2), np.ascontiguousarray(energy[1:, 0]),
            route, np.array([1.0, 0.0]))


def heuristic_order(travel: np.ndarray, service: np.ndarray, deadline: np.ndarray,
                    seed: int, iterations: int | None = None,
                    control: np.ndarray | None = None,
                    nbr: np.ndarray | None = None, *, energy: np.ndarray | None = None,
                    budget_wh: float = np.inf, nodes: np.ndarray | None = None,
                    turn_s: float = 0.0) -> tuple[int, ...]:
    """Service order by insertion and ruin and recreate; see the module docstring.

    `nbr` is `nearest_users(travel)` when the caller has it already. With `energy`
    ((U+1, U+1) Wh, `timing.Problem.energy_wh`) and a finite `budget_wh`, the order keeps
    the budget's prefix rule (`timing.skip_unsatisfiable` keeps all of it). With
    `turn_s` > 0 and `nodes` ((U+1, 2), `timing.Problem.nodes_en_m`), every leg takes
    the turn term (`timing.Problem.leg_s`), so the order's times are the timeline's; its
    energy does not take the turn's (the caller's `skip_unsatisfiable` does).
    """
    u = service.shape[0]
    if u == 0:
        return ()
    if control is None:
        control = np.zeros(2, np.int64)
    if nbr is None:
        nbr = nearest_users(travel)
    its = default_iterations(u) if iterations is None else iterations
    route = np.empty(u + 1, np.int64)
    ebud = np.inf
    es = None
    if energy is not None and np.isfinite(budget_wh):
        ebud = float(budget_wh) + ENERGY_SLACK_WH
        es = energy_state(energy, route)
    tt = None
    if turn_s > 0.0 and nodes is not None:
        tt = (np.ascontiguousarray(nodes, dtype=np.float64), 0.5 * float(turn_s))
    order = search(travel, service, deadline, nbr, its, int(seed) % (2**31 - 1), control,
                   es, ebud, route, tt)
    return tuple(int(i) for i in order)
