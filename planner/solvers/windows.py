"""Solvers for the orienteering terms of issue 23: priorities, release times and a
mission time limit (an orienteering problem with time windows, OPTW).

The paper's problem (unit priorities, no release times, no limit) never comes here: it
keeps its own kernels (`exact`, `heuristic`) unchanged. With the new terms:

* Timing: a user reached before its release time is served from then on (the UAV
  hovers), done = max(arrive, release) + service; the user counts when done <= its
  deadline and the mission could still end by the limit from it (done + end_s <= limit,
  the prefix rule of `timing.skip_unsatisfiable`). Done times are non-decreasing in the
  arrival time, so arriving earlier is still never worse: the (set, last user) state
  with the earliest finish dominates the others, release times or not.
* `exact_window_order`: the dynamic programme over (set, last user) keeping that
  earliest finish, every state reached (no bound: a sum of legs and services is no
  bound on elapsed time once the UAV may wait, and a count is no bound on a weighted
  objective, so none of `exact`'s bounds is reused). The answer maximises the summed
  priority. Memory 2^U * U floats: at most MAX_USERS users.
* `window_heuristic_order`: cheapest insertion (time added over priority squared, the
  ratio of Vansteenwegen et al.'s ILS for the OPTW) then ruin and recreate. Each
  insertion is tested in O(1) with each position's wait and "max shift" (the largest
  delay of its arrival that keeps it and every user after it in time and within the
  limit: wait + min(own slack, next max shift)), as in that ILS. Routes compare by
  summed priority, then by when the mission ends. A threshold acceptance (up to 5 % of the
  best value less, or as much value ending up to 1 % later, both shrinking over
  cycles of CYCLE iterations that each restart from the best route) diversifies. The
  recreate puts the users its ruin removed back only after every other user that fits
  (every HOLD_EVERY-th iteration; 1: all): by the ratio, a user of high priority next
  to the start is always put back first, and the two cheaper users that fit only in
  its stead (r110: 16 out, 9 + 8 in) never got in.
* The turn term (`timing.Problem.turn_s`: a leg's time depends on the heading change at
  the user it leaves): the programme's states become (set, last, the node before it),
  at most MAX_USERS_TURN users; the heuristic times the route after an insertion again
  instead of reading max shifts (the turns at the new user's neighbours change). Both
  then plan on the legs the timeline flies. Without it nothing changes.
* `prove_window_order`: branch and bound for any number of users, to prove an optimum
  (bench/bench_optw.py --prove). Depth first from the start, children best bound first,
  from an incumbent (the heuristic's route); the bound of a route extended by user k is
  its value plus `_relaxation`'s f[k, arrival]: the most a route that may serve users
  more than once can still collect from k on, by a backward programme over a time grid
  (0.1 s: the legs of the OPTW files are tenths) whose arrivals are rounded down, so it
  is optimistic on any data. It relies on arriving earlier never being worse, which
  holds with release times (done = max(arrive, release) + service is non-decreasing).
  Where windows are tight a route cannot come back to a user in time, the relaxation
  is nearly elementary and the search short; where they are wide it is weak.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from planner.solvers.env import DEADLINE_SLACK_S, turn_extra

MAX_USERS = 18  # 2^18 sets * 18 last users * 8 bytes = 38 MB of finish times
# with a turn term the states are (set, last, the node before it): 2^15 * 15 * 16 * 10 B
MAX_USERS_TURN = 15
CYCLE = 2000  # ruin-and-recreate iterations per acceptance cycle
_ACCEPT = 0.05  # the threshold at a cycle's start, as a fraction of the best value
# (one profit is 10-40 of ~300 on the Solomon sets: 1 % never accepted a worse route)
_ACCEPT_END = 0.01  # and for as much value ending later, as a fraction of the end time
_MARGIN_S = 1e-10
_MAX_REMOVE = 20  # users a ruin removes, at most
HOLD_EVERY = 1  # every HOLD_EVERY-th ruin's users are re-inserted after the others
# (r110, 60 000 iterations, seeds 1-8: 1 reached 284 on 8, 2 on 2, 3 on 1 of them)
_CHECK_EVERY = 1 << 14  # DP sets between two looks at the control array


@njit(cache=True)
def _turn(nodes: np.ndarray, half: float, b: int, a: int, c: int) -> float:
    """`env.turn_extra` of the leg a -> c come from b, and 0 without a turn (`half` 0:
    `nodes` is then a dummy that must not be read)."""
    return 0.0 if half == 0.0 else turn_extra(b, a, c, nodes, half)


@njit(cache=True, nogil=True)
def _stop_asked(mask: int, control: np.ndarray) -> bool:
    """Every _CHECK_EVERY sets: the sets done to control[1], and whether a non-zero
    control[0] asks the programme to stop."""
    if mask % _CHECK_EVERY != 0:
        return False
    control[1] = mask
    return bool(control[0] != 0)


@njit(cache=True, nogil=True)
def _set_values(prio: np.ndarray, full: int) -> np.ndarray:
    """The summed priority of every set of users (bit masks below `full`)."""
    value = np.zeros(full)
    for mask in range(1, full):
        low = mask & -mask
        b = 0
        while (1 << b) != low:
            b += 1
        value[mask] = value[mask ^ low] + prio[b]
    return value


@njit(cache=True, nogil=True)
def _dp_turn(travel: np.ndarray, service: np.ndarray, due: np.ndarray, release: np.ndarray,
             prio: np.ndarray, end: np.ndarray, limit: float, nodes: np.ndarray,
             half: float, control: np.ndarray) -> np.ndarray:
    """`_dp` with the turn term: the states are (set, last, the node before last), each
    keeping its earliest finish (the next leg's turn depends on where the UAV came from;
    arriving earlier is still never worse), and each its predecessor's node before."""
    u = service.shape[0]
    full = 1 << u
    best_t = np.full((full, u, u + 1), np.inf)
    back = np.full((full, u, u + 1), -1, np.int16)
    value = _set_values(prio, full)
    for j in range(u):  # straight from the start: no turn
        d = max(travel[0, j + 1], release[j]) + service[j]
        if d <= due[j] and d + end[j + 1] <= limit:
            best_t[1 << j, j, 0] = d
    best_mask, best_last, best_prev, best_v = 0, -1, -1, 0.0
    for mask in range(1, full):
        if _stop_asked(mask, control):
            break
        for last in range(u):
            if not mask & (1 << last):
                continue
            for prev in range(u + 1):
                t = best_t[mask, last, prev]
                if t == np.inf:
                    continue
                if value[mask] > best_v:
                    best_mask, best_last, best_prev, best_v = mask, last, prev, value[mask]
                for j in range(u):
                    if mask & (1 << j):
                        continue
                    d = max(t + travel[last + 1, j + 1]
                            + _turn(nodes, half, prev, last + 1, j + 1), release[j]) + service[j]
                    if d <= due[j] and d + end[j + 1] <= limit:
                        nm = mask | (1 << j)
                        if d < best_t[nm, j, last + 1]:
                            best_t[nm, j, last + 1] = d
                            back[nm, j, last + 1] = prev
    order = np.empty(u, np.int64)
    n = 0
    mask, last, prev = best_mask, best_last, best_prev
    while last >= 0:  # walk back along the stored predecessors
        order[n] = last
        n += 1
        pp = back[mask, last, prev]
        mask ^= 1 << last
        last, prev = prev - 1, pp
    return order[:n][::-1].copy()


@njit(cache=True, nogil=True)
def _dp(travel: np.ndarray, service: np.ndarray, due: np.ndarray, release: np.ndarray,
        prio: np.ndarray, end: np.ndarray, limit: float,
        control: np.ndarray) -> np.ndarray:
    """The best order (user indices) by the (set, last) programme; see the module."""
    u = service.shape[0]
    full = 1 << u
    best_t = np.full((full, max(u, 1)), np.inf)
    value = _set_values(prio, full)
    for j in range(u):  # straight from the start
        d = max(travel[0, j + 1], release[j]) + service[j]
        if d <= due[j] and d + end[j + 1] <= limit:
            best_t[1 << j, j] = d
    best_mask, best_last, best_v = 0, -1, 0.0
    for mask in range(1, full):
        if _stop_asked(mask, control):
            break
        for last in range(u):
            t = best_t[mask, last]
            if t == np.inf:
                continue
            if value[mask] > best_v:
                best_mask, best_last, best_v = mask, last, value[mask]
            for j in range(u):
                if mask & (1 << j):
                    continue
                d = max(t + travel[last + 1, j + 1], release[j]) + service[j]
                if d <= due[j] and d + end[j + 1] <= limit:
                    nm = mask | (1 << j)
                    if d < best_t[nm, j]:
                        best_t[nm, j] = d
    order = np.empty(u, np.int64)
    n = 0
    mask, last = best_mask, best_last
    while last >= 0:  # walk back: a predecessor state whose step gives this finish
        order[n] = last
        n += 1
        prev = mask ^ (1 << last)
        t = best_t[mask, last]
        nxt = -1
        if prev != 0:
            for p in range(u):
                tp = best_t[prev, p]
                if tp < np.inf and (max(tp + travel[p + 1, last + 1], release[last])
                                    + service[last]) == t:
                    nxt = p
                    break
        mask, last = prev, nxt
    return order[:n][::-1].copy()


def exact_window_order(travel: np.ndarray, service: np.ndarray, deadline: np.ndarray,
                       release: np.ndarray, priority: np.ndarray, end: np.ndarray,
                       limit_s: float, control: np.ndarray | None = None, *,
                       nodes: np.ndarray | None = None, turn_s: float = 0.0,
                       ) -> tuple[int, ...]:
    """An order of greatest summed priority (every user in it in time, the mission
    ending by `limit_s`), with the turn term of `timing.Problem` when `turn_s` > 0 (at
    the positions `nodes`, (U+1, 2)). ValueError above MAX_USERS users (MAX_USERS_TURN
    with a turn)."""
    u = service.shape[0]
    turn = turn_s > 0.0 and nodes is not None
    cap = MAX_USERS_TURN if turn else MAX_USERS
    if u > cap:
        raise ValueError(f"the exact search with priorities, release times or a mission "
                         f"time limit takes at most {cap} users"
                         f"{' with a turn term' if turn else ''}, got {u}; use the "
                         "heuristic")
    if u == 0:
        return ()
    if control is None:
        control = np.zeros(2, np.int64)
    args = (np.ascontiguousarray(travel, np.float64), np.asarray(service, np.float64),
            np.asarray(deadline, np.float64) + DEADLINE_SLACK_S,
            np.asarray(release, np.float64), np.asarray(priority, np.float64),
            np.asarray(end, np.float64), float(limit_s) + DEADLINE_SLACK_S)
    if turn:
        assert nodes is not None
        order = _dp_turn(*args, np.ascontiguousarray(nodes, np.float64), 0.5 * turn_s,
                         control)
    else:
        order = _dp(*args, control)
    return tuple(int(i) for i in order)


@njit(cache=True)
def _times(route: np.ndarray, n: int, pb: tuple, arr: np.ndarray, wait: np.ndarray,
           done: np.ndarray, ms: np.ndarray) -> None:
    """Arrival, wait and finish of each position and its max shift (module docstring)."""
    travel, service, due, release, _prio, end, limit, nodes, half = pb
    t = 0.0
    pos = 0
    before = 0
    for m in range(n):
        j = route[m]
        a = t + travel[pos, j + 1] + _turn(nodes, half, before, pos, j + 1)
        before = pos
        w = max(0.0, release[j] - a)
        arr[m] = a
        wait[m] = w
        t = a + w + service[j]
        done[m] = t
        pos = j + 1
    nxt = np.inf
    ms[n] = nxt
    for m in range(n - 1, -1, -1):
        j = route[m]
        slack = min(due[j] - done[m], limit - done[m] - end[j + 1], nxt)
        ms[m] = wait[m] + slack
        nxt = ms[m]


@njit(cache=True)
def _insert_cost(j: int, p: int, route: np.ndarray, n: int, pb: tuple, arr: np.ndarray,
                 done: np.ndarray, ms: np.ndarray) -> float:
    """Time added by serving j before position p (the delay of the next arrival, or at
    the end the delay of the mission's end); inf when infeasible. With a turn term the
    max shift no longer holds (inserting j changes the turns at its neighbours): the
    route after it is timed again, until it meets its old finish."""
    travel, service, due, release, _prio, end, limit, _nodes, half = pb
    if half > 0.0:
        return _insert_cost_turn(j, p, route, n, pb, arr, done)
    a = route[p - 1] + 1 if p > 0 else 0
    t = done[p - 1] if p > 0 else 0.0
    dj = max(t + travel[a, j + 1], release[j]) + service[j]
    if dj > due[j] or dj + end[j + 1] > limit:
        return np.inf
    if p == n:
        return dj + end[j + 1] - (t + end[a])
    delta = dj + travel[j + 1, route[p] + 1] - arr[p]
    if delta > ms[p] - _MARGIN_S:
        return np.inf
    return delta


@njit(cache=True)
def _insert_cost_turn(j: int, p: int, route: np.ndarray, n: int, pb: tuple,
                      arr: np.ndarray, done: np.ndarray) -> float:
    """`_insert_cost` with the turn term, by timing the route after j again."""
    travel, service, due, release, _prio, end, limit, nodes, half = pb
    a = route[p - 1] + 1 if p > 0 else 0
    b = route[p - 2] + 1 if p > 1 else 0
    t = done[p - 1] if p > 0 else 0.0
    dj = max(t + travel[a, j + 1] + _turn(nodes, half, b, a, j + 1), release[j]) + service[j]
    if dj > due[j] or dj + end[j + 1] > limit:
        return np.inf
    if p == n:
        return dj + end[j + 1] - (t + end[a])
    before, at, tt = a, j + 1, dj
    delta = 0.0
    for m in range(p, n):
        k = route[m]
        arrive = tt + travel[at, k + 1] + _turn(nodes, half, before, at, k + 1)
        if m == p:
            delta = arrive - arr[p]
        d = max(arrive, release[k]) + service[k]
        if d > due[k] or d + end[k + 1] > limit:
            return np.inf
        if m > p and d <= done[m]:
            break  # the turns after here are the old route's: it stays in time
        before, at, tt = at, k + 1, d
    return delta


@njit(cache=True)
def _recreate(route: np.ndarray, n: int, inroute: np.ndarray, pb: tuple,
              arr: np.ndarray, wait: np.ndarray, done: np.ndarray, ms: np.ndarray,
              noise: float, jitter: np.ndarray, held: np.ndarray) -> int:
    """Insert the best (time added / priority^2, plus noise) user and position, again and
    again until none fits; the new length. Users marked in `held` (those the ruin just
    removed, or none) wait until no other user fits: otherwise a user of high priority
    next to its old place is always put back first, and a pair of cheaper users that
    fit only in its stead never is. `held` is cleared."""
    prio = pb[4]
    u = prio.shape[0]
    for j in range(u):
        jitter[j] = 1.0 + noise * np.random.random() if noise > 0.0 else 1.0
    holding = False
    for j in range(u):
        holding = holding or held[j]
    while True:
        best, bj, bp = np.inf, -1, -1
        for j in range(u):
            if inroute[j] or (holding and held[j]):
                continue
            w = jitter[j] / (prio[j] * prio[j])
            for p in range(n + 1):
                c = _insert_cost(j, p, route, n, pb, arr, done, ms)
                if c < np.inf:
                    s = (c if c > 0.0 else c / jitter[j] / jitter[j]) * w
                    if s < best:
                        best, bj, bp = s, j, p
        if bj < 0:
            if holding:
                holding = False
                held[:] = False
                continue
            return n
        for m in range(n, bp, -1):
            route[m] = route[m - 1]
        route[bp] = bj
        inroute[bj] = True
        n += 1
        _times(route, n, pb, arr, wait, done, ms)


@njit(cache=True)
def _ruin_and_clean(route: np.ndarray, n: int, inroute: np.ndarray, pb: tuple,
                    held: np.ndarray, hold: bool) -> int:
    """Remove a random string or random users, then drop (in route order) any user the
    shortcut made late (legs need not obey the triangle inequality); the new length.
    With `hold`, the removed users are marked in `held` (see `_recreate`)."""
    travel, service, due, release, _prio, end, limit, nodes, half = pb
    q = 1 + np.random.randint(min(n, _MAX_REMOVE))
    gone = np.zeros(n, np.bool_)
    if np.random.random() < 0.5:
        first = np.random.randint(n - q + 1)
        gone[first:first + q] = True
    else:
        for _ in range(q):
            gone[np.random.randint(n)] = True
    kept = 0
    t = 0.0
    pos = 0
    before = 0
    for m in range(n):
        j = route[m]
        if not gone[m]:
            d = max(t + travel[pos, j + 1] + _turn(nodes, half, before, pos, j + 1),
                    release[j]) + service[j]
            if d <= due[j] and d + end[j + 1] <= limit:
                route[kept] = j
                kept += 1
                t, before, pos = d, pos, j + 1
                continue
        inroute[j] = False
        if hold and gone[m]:
            held[j] = True
    return kept


@njit(cache=True)
def _score(route: np.ndarray, n: int, pb: tuple, done: np.ndarray) -> tuple[float, float]:
    """(summed priority, when the mission ends)."""
    prio, end = pb[4], pb[5]
    v = 0.0
    for m in range(n):
        v += prio[route[m]]
    e = done[n - 1] + end[route[n - 1] + 1] if n > 0 else end[0]
    return v, e


@njit(cache=True, nogil=True)
def window_search(travel: np.ndarray, service: np.ndarray, due: np.ndarray,
                  release: np.ndarray, prio: np.ndarray, end: np.ndarray, limit: float,
                  iterations: int, seed: int, control: np.ndarray,
                  nodes: np.ndarray, half: float) -> np.ndarray:
    """The best route found. `due` and `limit` include the slack. `control` as in
    `heuristic.search`: the iterations done to control[1]; non-zero control[0] stops.
    `half` > 0: the turn term (half the turn time, at the positions `nodes`)."""
    u = service.shape[0]
    np.random.seed(seed)
    pb = (travel, service, due, release, prio, end, limit, nodes, half)
    route = np.empty(u + 1, np.int64)
    inroute = np.zeros(u, np.bool_)
    arr = np.empty(u + 1)
    wait = np.empty(u + 1)
    done = np.empty(u + 1)
    ms = np.empty(u + 2)
    jitter = np.ones(u)
    _times(route, 0, pb, arr, wait, done, ms)
    held = np.zeros(u, np.bool_)
    n = _recreate(route, 0, inroute, pb, arr, wait, done, ms, 0.0, jitter, held)
    best = route[:n].copy()
    best_v, best_e = _score(route, n, pb, done)
    cur = best.copy()
    cur_v, cur_e = best_v, best_e
    control[1] = 0
    for it in range(iterations):
        if control[0] != 0 or n == 0:
            break
        if it % CYCLE == 0 and it > 0:  # a new cycle restarts from the best route
            cur = best.copy()
            cur_v, cur_e = best_v, best_e
            inroute[:] = False
            n = cur.shape[0]
            route[:n] = cur
            for m in range(n):
                inroute[cur[m]] = True
        n = _ruin_and_clean(route, n, inroute, pb, held, it % HOLD_EVERY == HOLD_EVERY - 1)
        _times(route, n, pb, arr, wait, done, ms)
        noise = 0.2 if it % 2 == 0 else 1.0
        n = _recreate(route, n, inroute, pb, arr, wait, done, ms, noise, jitter, held)
        v, e = _score(route, n, pb, done)
        phase = 1.0 - (it % CYCLE) / CYCLE
        thr = _ACCEPT * best_v * phase
        thr_e = _ACCEPT_END * cur_e * phase
        if (v > cur_v or (v == cur_v and e <= cur_e + thr_e)
                or (thr > 0.0 and v >= cur_v - thr)):
            cur = route[:n].copy()
            cur_v, cur_e = v, e
            if v > best_v or (v == best_v and e < best_e):
                best = cur.copy()
                best_v, best_e = v, e
        else:  # back to the current route
            for m in range(n):
                inroute[route[m]] = False
            n = cur.shape[0]
            route[:n] = cur
            for m in range(n):
                inroute[cur[m]] = True
        control[1] = it + 1
    return best


def window_heuristic_order(travel: np.ndarray, service: np.ndarray, deadline: np.ndarray,
                           release: np.ndarray, priority: np.ndarray, end: np.ndarray,
                           limit_s: float, seed: int, iterations: int,
                           control: np.ndarray | None = None, *,
                           nodes: np.ndarray | None = None, turn_s: float = 0.0,
                           ) -> tuple[int, ...]:
    """A service order by insertion and ruin and recreate (module docstring), with the
    turn term of `timing.Problem` when `turn_s` > 0 (at the positions `nodes`)."""
    u = service.shape[0]
    if u == 0:
        return ()
    if control is None:
        control = np.zeros(2, np.int64)
    turn = turn_s > 0.0 and nodes is not None
    where = np.zeros((1, 2)) if not turn else np.ascontiguousarray(nodes, np.float64)
    order = window_search(np.ascontiguousarray(travel, np.float64),
                          np.asarray(service, np.float64),
                          np.asarray(deadline, np.float64) + DEADLINE_SLACK_S,
                          np.asarray(release, np.float64), np.asarray(priority, np.float64),
                          np.asarray(end, np.float64), float(limit_s) + DEADLINE_SLACK_S,
                          int(iterations), int(seed) % (2**31 - 1), control,
                          where, 0.5 * turn_s if turn else 0.0)
    return tuple(int(i) for i in order)

PROVE_STEP_S = 0.1  # the relaxation's time grid (the OPTW files' legs are tenths)
_PROVE_MAX_STEPS = 50_000  # grid points at most: the step grows for longer missions
_PROVE_EPS = 1e-6  # the relaxation's slack on deadlines and the limit (looser: a bound)


@njit(cache=True, nogil=True)
def _relaxation(travel: np.ndarray, service: np.ndarray, due: np.ndarray,
                release: np.ndarray, prio: np.ndarray, end: np.ndarray, limit: float,
                step: float) -> np.ndarray:
    """f[j, g] (U, G + 1): at least the priority any route can still collect (j's
    included) when it reaches user j at time g * step or later and serves it next.

    A route that may visit a user more than once (the state-space relaxation of the
    OPTW's elementary routes), computed backwards over a time grid whose points are
    never later than the real times (arrivals are rounded down to the grid: only
    optimistic), so it is an upper bound whatever the data; on data in multiples of the
    step it is the relaxation's exact value. Valid with release times because a later
    arrival is never better (done = max(arrive, release) + service is non-decreasing).
    -inf where j can no longer be served in time (or the mission not end by the limit).
    Needs service + shortest leg out >= step for every user (see `prove_window_order`).
    """
    u = service.shape[0]
    g_max = int(np.floor(limit / step)) + 1
    f = np.full((u, g_max + 1), -np.inf)
    for g in range(g_max, -1, -1):
        for j in range(u):
            tau = max(g * step, np.floor(release[j] / step) * step)
            done = tau + service[j]
            if done > due[j] + _PROVE_EPS or done + end[j + 1] > limit + _PROVE_EPS:
                continue
            best = 0.0
            for k in range(u):
                if k == j:
                    continue
                gk = int(np.floor((done + travel[j + 1, k + 1]) / step))
                if gk <= g:  # cannot happen with the step's precondition; stay safe
                    gk = g + 1
                if gk <= g_max and f[k, gk] > best:
                    best = f[k, gk]
            f[j, g] = prio[j] + best
    return f


@njit(cache=True, nogil=True)
def _branch_and_bound(travel: np.ndarray, service: np.ndarray, due: np.ndarray,
                      release: np.ndarray, prio: np.ndarray, end: np.ndarray,
                      limit: float, f: np.ndarray, step: float, incumbent: np.ndarray,
                      control: np.ndarray) -> tuple[np.ndarray, bool]:
    """Depth-first search over routes from the start, children tried best bound first,
    a child expanded only when its value plus `f` at its arrival beats the best route
    so far (`incumbent` to begin with). (best route, True when the search finished)."""
    u = service.shape[0]
    g_max = f.shape[1] - 1
    best_v = 0.0
    for m in range(incumbent.shape[0]):
        best_v += prio[incumbent[m]]
    best = incumbent.copy()
    tol = 1e-9 * max(1.0, best_v)
    visited = np.zeros(u, np.bool_)
    path = np.empty(u + 1, np.int64)
    t_at = np.empty(u + 1)  # finish time of the route of depth d (d = 0: the start)
    v_at = np.empty(u + 1)
    cand = np.empty((u + 1, u), np.int64)
    ncand = np.zeros(u + 1, np.int64)
    nxt = np.zeros(u + 1, np.int64)
    bnd = np.empty(u)
    t_at[0] = 0.0
    v_at[0] = 0.0
    d = 0
    nodes = 0
    expand = True
    while d >= 0:
        if expand:  # list the children of the route of depth d, best bound first
            nodes += 1
            if nodes % 4096 == 0:
                control[1] = nodes
                if control[0] != 0:
                    return best, False
            last = path[d - 1] + 1 if d > 0 else 0
            t, v = t_at[d], v_at[d]
            c = 0
            for k in range(u):
                if visited[k]:
                    continue
                a = t + travel[last, k + 1]
                done = max(a, release[k]) + service[k]
                if done > due[k] or done + end[k + 1] > limit:
                    continue
                gk = int(np.floor(a / step))
                b = v + (f[k, gk] if gk <= g_max else prio[k])
                if b > best_v + tol:
                    bnd[k] = b
                    i = c  # insertion sort, highest bound first
                    while i > 0 and bnd[cand[d, i - 1]] < b:
                        cand[d, i] = cand[d, i - 1]
                        i -= 1
                    cand[d, i] = k
                    c += 1
            ncand[d] = c
            nxt[d] = 0
            expand = False
        if nxt[d] < ncand[d]:
            k = cand[d, nxt[d]]
            nxt[d] += 1
            last = path[d - 1] + 1 if d > 0 else 0
            a = t_at[d] + travel[last, k + 1]
            v = v_at[d] + prio[k]
            gk = int(np.floor(a / step))
            if v_at[d] + (f[k, gk] if gk <= g_max else prio[k]) <= best_v + tol:
                continue  # the incumbent improved since the list was made
            path[d] = k
            visited[k] = True
            t_at[d + 1] = max(a, release[k]) + service[k]
            v_at[d + 1] = v
            if v > best_v + tol:
                best_v = v
                tol = 1e-9 * max(1.0, best_v)
                best = path[:d + 1].copy()
            d += 1
            expand = True
        else:  # back up
            d -= 1
            if d >= 0:
                visited[path[d]] = False
    control[1] = nodes
    return best, True


def window_bound(travel: np.ndarray, service: np.ndarray, deadline: np.ndarray,
                 release: np.ndarray, priority: np.ndarray, end: np.ndarray,
                 limit_s: float) -> tuple[np.ndarray, float, float]:
    """The relaxation `_relaxation` on the problem's data, its time step and the upper
    bound it gives on any route's summed priority."""
    u = service.shape[0]
    travel = np.ascontiguousarray(travel, np.float64)
    service = np.asarray(service, np.float64)
    limit = float(limit_s) + DEADLINE_SLACK_S
    step = max(PROVE_STEP_S, limit / _PROVE_MAX_STEPS)
    inner = travel[1:, 1:] + np.where(np.eye(u, dtype=bool), np.inf, 0.0)
    shortest = float(np.min(service + inner.min(axis=1))) if u > 1 else np.inf
    if not shortest >= step:
        raise ValueError(f"the bound's time step {step:g} s is longer than a user's "
                         f"service and shortest leg ({shortest:g} s)")
    f = _relaxation(travel, service, np.asarray(deadline, np.float64) + DEADLINE_SLACK_S,
                    np.asarray(release, np.float64), np.asarray(priority, np.float64),
                    np.asarray(end, np.float64), limit, step)
    top = 0.0
    for k in range(u):
        g = int(np.floor(travel[0, k + 1] / step))
        if g < f.shape[1]:
            top = max(top, float(f[k, g]))
    return f, step, top


def prove_window_order(travel: np.ndarray, service: np.ndarray, deadline: np.ndarray,
                       release: np.ndarray, priority: np.ndarray, end: np.ndarray,
                       limit_s: float, incumbent: tuple[int, ...] = (),
                       control: np.ndarray | None = None
                       ) -> tuple[tuple[int, ...], bool, float]:
    """Branch and bound for any number of users: (best order, proven optimal, the
    relaxation's upper bound on the optimum).

    Starts from `incumbent` (a feasible order, e.g. the heuristic's) and prunes by the
    relaxation of `_relaxation`. The search ends when it has tried every route the
    bound cannot rule out (proven: no order is worth more), or, unproven, when
    control[0] is set (a time limit). The relaxation is weak where windows are wide
    (a route may come back to a user), so there the search rarely ends.
    """
    if control is None:
        control = np.zeros(2, np.int64)
    if service.shape[0] == 0:
        return (), True, 0.0
    f, step, top = window_bound(travel, service, deadline, release, priority, end,
                                limit_s)
    order, done = _branch_and_bound(
        np.ascontiguousarray(travel, np.float64), np.asarray(service, np.float64),
        np.asarray(deadline, np.float64) + DEADLINE_SLACK_S,
        np.asarray(release, np.float64), np.asarray(priority, np.float64),
        np.asarray(end, np.float64), float(limit_s) + DEADLINE_SLACK_S, f, step,
        np.asarray(incumbent, np.int64), control)
    return tuple(int(i) for i in order), bool(done), top
