"""Exact optimum by depth-first branch and bound over (served set, last served user).

A search node is a set of satisfied users, the last of them and the time it finishes.
Two rules keep the search small and exact:

* Dominance: of two nodes with the same set and last user, the one finishing later can
  do nothing the earlier one cannot (deadlines are upper bounds), so it is dropped. A
  hash table keeps the earliest finish seen per (set, last): the dynamic programme's
  rule, applied lazily to the nodes the search reaches.
* Bound: a node whose admissible bound on users still to come (`remaining_bound`: the
  smaller of an inbound-leg and a degree count) cannot beat the best order found is
  not expanded. The search starts from a multi-start greedy order and tries the user
  finishing soonest first, so good orders come early and the bound prunes hard; a
  search still running after EASY_NODES nodes pauses to take the heuristic's order as
  its incumbent when that is better, then resumes. It stops at once when an order
  meets the root's bound.

The answer is a largest satisfiable set, in an order that serves all of it in time.
Legs may be asymmetric (wind: travel[a, b] != travel[b, a]; row = from, column = to) and
need not obey the triangle inequality: the search reads the real legs, the bound their
shortest-path closure (`shortest_legs`), which does obey it, so that "cannot finish in
time now" still means "never can" there.

With an energy budget (`Problem.energy_wh`, issue 22) a node also carries its energy
spent, a user is served only when the UAV can still end the mission from it, dominance
asks for no later *and* no more energy, and the bound also drops users the energy
matrix's shortest-path closure cannot reach within the budget and caps the count by the
energy left (`remaining_bound_energy`). docs/model.md says why both stay valid.
"""

from __future__ import annotations

import threading
from typing import Any

import numpy as np
from numba import njit

from planner.solvers.env import DEADLINE_SLACK_S, ENERGY_SLACK_WH, turn_cosines
from planner.solvers.heuristic import heuristic_order

MAX_USERS = 24  # (set, last) keys are packed into one integer: 2^24 sets * 32
_SAME_TIME = 1e-12
_SAME_ENERGY = 1e-12  # Wh
_HASH_MULT = np.uint64(0x9E3779B97F4A7C15)  # Fibonacci hashing
_KEY_SPAN = float(1 << 29)  # (set, last) keys: 24 bits of set, 5 of last user
_MAX_GEN = 1 << 23  # generation * 2^29 + key stays exact in a float64 (2^53)
_CHECK_EVERY = 4096  # nodes between two looks at the control array (well under 10 ms)
# A search that takes more than EASY_NODES nodes goes on from the heuristic's order
# (INCUMBENT_ITERATIONS of ruin and recreate): at U = 20, T = 40-90 s that order meets
# the optimum on ~95 % of the paper's instances in ~1 ms, the greedy order on ~15 %.
EASY_NODES = 10_000
INCUMBENT_ITERATIONS = 50


@njit(cache=True)
def _greedy_from(travel: np.ndarray, service: np.ndarray, deadline: np.ndarray,
                 first: int, energy: np.ndarray | None, ebud: float,
                 tt: tuple | None) -> np.ndarray:
    """Serve `first`, then again and again the feasible user that finishes soonest.

    With a budget (`energy` not None; `ebud` the budget plus slack, Wh), a user is
    feasible only when the
    UAV can still end the mission from it (the prefix rule of `timing.skip_unsatisfiable`).
    With the turn term (`tt` = `turn_terms(...)`, None without), each leg takes it.
    """
    u = service.shape[0]
    handled = np.zeros(u, np.bool_)
    order = np.empty(u, np.int64)
    done = travel[0, first + 1] + service[first]
    if done > deadline[first] + DEADLINE_SLACK_S:
        return order[:0]
    e = 0.0
    if energy is not None:
        e = energy[0, first + 1]
        if e + energy[first + 1, 0] > ebud:
            return order[:0]
    handled[first] = True
    order[0] = first
    t, pos, prev, k = done, first + 1, 0, 1
    while True:
        best, pick, e_pick = np.inf, -1, 0.0
        for j in range(u):
            if handled[j]:
                continue
            d = t + travel[pos, j + 1] + service[j]
            if tt is not None:
                d += tt[0][prev, pos, j + 1]
            if d <= deadline[j] + DEADLINE_SLACK_S and d < best:
                # nested, not `and`: numba drops a branch on `is None` of an argument
                # only when it is the whole condition
                if energy is not None:
                    s = e + energy[pos, j + 1]
                    if tt is not None:
                        s += tt[2][prev, pos, j + 1]
                    if s + energy[j + 1, 0] > ebud:
                        continue
                    e_pick = s
                best, pick = d, j
        if pick < 0:
            return order[:k]
        handled[pick] = True
        order[k] = pick
        k += 1
        if energy is not None:
            e = e_pick
        t, prev, pos = best, pos, pick + 1


@njit(cache=True)
def _greedy(travel: np.ndarray, service: np.ndarray, deadline: np.ndarray,
            energy: np.ndarray | None, ebud: float, tt: tuple | None) -> np.ndarray:
    """The best of the greedy orders, one per first user: a quick lower bound."""
    best = np.empty(0, np.int64)
    for first in range(service.shape[0]):
        order = _greedy_from(travel, service, deadline, first, energy, ebud, tt)
        if order.shape[0] > best.shape[0]:
            best = order
    return best


@njit(cache=True)
def _rank(values: np.ndarray, out: np.ndarray) -> None:
    """out[:n] = the indices of values[:n] (n = len(out)) by increasing value, ties by
    index: an insertion sort, faster than np.argsort at these sizes (U <= 24)."""
    for a in range(out.shape[0]):
        k = a
        while k > 0 and values[out[k - 1]] > values[a]:
            out[k] = out[k - 1]
            k -= 1
        out[k] = a


@njit(cache=True)
def shortest_legs(travel: np.ndarray) -> np.ndarray:
    """Least travel time from each position to each other one, through any others.

    Floyd-Warshall over (U+1, U+1), row = from. No real leg is shorter, and this matrix
    obeys the (directed) triangle inequality even when `travel` does not: a leg that a
    detour beats (wind, overheads) would otherwise let a user infeasible now become
    feasible later, and a bound that counts only the users feasible now would not be
    admissible. Equal to `travel` when it obeys the inequality.
    """
    n = travel.shape[0]
    out = travel.copy()
    for k in range(n):
        for i in range(n):
            via = out[i, k]
            for j in range(n):
                if via + out[k, j] < out[i, j]:
                    out[i, j] = via + out[k, j]
    return out


@njit(cache=True)
def predecessors(travel: np.ndarray) -> np.ndarray:
    """Row j: the positions (0 = start, i + 1 = user i) sorted by their leg to user j."""
    u = travel.shape[0] - 1
    out = np.empty((u, u), np.int64)
    for j in range(u):
        col = travel[:, j + 1].copy()
        col[j + 1] = np.inf  # not its own predecessor: ranked last, left out
        full = np.empty(u + 1, np.int64)
        _rank(col, full)
        out[j] = full[:u]
    return out


@njit(cache=True)
def successors(travel: np.ndarray) -> np.ndarray:
    """Row j: the other users sorted by their leg from user j (the start excluded)."""
    u = travel.shape[0] - 1
    out = np.empty((u, max(u, 1)), np.int64)
    for j in range(u):
        row = travel[j + 1, 1:].copy()
        row[j] = np.inf  # not its own successor: ranked last, left out
        _rank(row, out[j, :u])
    return out[:, :max(u - 1, 0)]


@njit(cache=True)
def remaining_bound(mask: int, t: float, pos: int, legs: np.ndarray, service: np.ndarray,
                    deadline: np.ndarray, preds: np.ndarray, succs: np.ndarray,
                    feas: np.ndarray, scratch: np.ndarray, need: int = 0) -> int:
    """`remaining_bound_energy` without an energy budget."""
    return remaining_bound_energy(mask, t, pos, legs, service, deadline, preds, succs, feas,
                                  scratch, need, 0.0, None, np.inf)


@njit(cache=True)
def remaining_bound_energy(mask: int, t: float, pos: int, legs: np.ndarray,
                           service: np.ndarray, deadline: np.ndarray, preds: np.ndarray,
                           succs: np.ndarray, feas: np.ndarray, scratch: np.ndarray,
                           need: int, e: float, eb: tuple | None, ebud: float) -> int:
    """Admissible bound on how many more users can be satisfied after (mask, pos, t).

    `legs` must obey the triangle inequality (pass `shortest_legs(travel)`, and `preds`
    and `succs` ranked on it): then only users feasible now (set F) can still be served,
    all by the latest deadline among them. Two lower bounds on the time a path from here
    through m of them takes; the bound is the largest m that fits under both:

    * inbound: each user costs its service plus its cheapest inbound leg from here or
      from another user of F (`preds`), the first leg its real length;
    * degree: each leg is split half to either end. A user inside the path has two
      distinct neighbours on it, so it costs its service plus half its cheapest
      in-and-out pair (in from here or F, out to F: `succs`); the last user only half
      its cheapest inbound leg, here half its shortest leg to F. Stronger than the
      inbound bound where users have two close neighbours (long paths).

    Legs are directed: legs[i, j + 1] is the leg from position i into user j, so inbound
    costs read columns and outbound costs rows.

    Energy (`eb` = `energy_terms(energy)`, None without a budget; `ebud` the budget plus
    slack, Wh; `e` spent so far): `elegs` is the shortest-path closure of the energy
    matrix (`shortest_legs(energy)`, `epreds` ranked on it), `eend[j]` the real energy of
    ending the mission from user j. Energy spent only
    grows, so user j can still be served only if e + elegs[pos, j + 1] + eend[j] fits the
    budget: F keeps only those (the time bounds above hold on any F that contains every
    user a path can still serve). And a path through m users of F spends at least, per
    user, its cheapest inbound leg (from here or F, `epreds`), the first leg its real
    closure length, plus the cheapest ending in F: the bound is also at most the largest
    m that fits the energy left.

    The caller prunes below `need`: when the inbound bound is already below it, the
    degree bound is not computed. `feas` (bool, U) and `scratch` (float, 4 x U) are
    scratch arrays.
    """
    u = service.shape[0]
    latest = -np.inf
    f = 0
    out_here = np.inf
    for j in range(u):
        leg = legs[pos, j + 1]
        feas[j] = not (mask >> j) & 1 and t + leg + service[j] <= deadline[j] + DEADLINE_SLACK_S
        if eb is not None:  # noqa: SIM102 (see _greedy_from)
            if feas[j]:
                feas[j] = e + eb[1][pos, j + 1] + eb[2][j] <= ebud
        if feas[j]:
            latest = max(latest, deadline[j])
            out_here = min(out_here, leg)
            f += 1
    if f <= 1:
        return f  # no user, or at most the one
    cap = f  # the energy bound (f without a budget)
    if eb is not None:
        cap = _energy_count(f, pos, e, eb, ebud, feas, scratch[0])
        if cap < need or cap == 1:
            return cap
    budget = latest - t + DEADLINE_SLACK_S
    cost = scratch[0]  # inbound: service + cheapest inbound leg, ascending
    in_min = scratch[1]  # per user: its cheapest inbound leg
    first = np.inf
    a = 0
    for j in range(u):
        if not feas[j]:
            continue
        m = legs[pos, j + 1]
        for i in preds[j]:  # the nearest position that can still precede j
            if i == pos:
                break
            if i > 0 and feas[i - 1]:
                m = legs[i, j + 1]
                break
        in_min[j] = m
        first = min(first, legs[pos, j + 1] - m)
        c = m + service[j]
        k = a  # insertion sort: cost[:a + 1] ascending
        while k > 0 and cost[k - 1] > c:
            cost[k] = cost[k - 1]
            k -= 1
        cost[k] = c
        a += 1
    n_in = f
    acc = first
    for a in range(f):
        if acc + cost[a] > budget:
            n_in = a
            break
        acc += cost[a]
    if n_in < need or n_in <= 1:
        return min(cap, max(1, n_in))
    c_mid = scratch[0]  # degree: service + half the cheapest pair, ascending
    c_last = scratch[2]  # the same users' cost as the last one (same order)
    a = 0
    for j in range(u):
        if not feas[j]:
            continue
        in1, in2, from1 = np.inf, np.inf, -1
        for i in preds[j]:  # the two nearest positions that can still precede j
            if i == pos or (i > 0 and feas[i - 1]):
                if from1 < 0:
                    in1, from1 = legs[i, j + 1], i
                else:
                    in2 = legs[i, j + 1]
                    break
        out1, out2, to1 = np.inf, np.inf, -1
        for i in succs[j]:  # the two nearest users of F that can follow j
            if feas[i]:
                if to1 < 0:
                    out1, to1 = legs[j + 1, i + 1], i + 1
                else:
                    out2 = legs[j + 1, i + 1]
                    break
        pair = in1 + out1 if from1 != to1 else min(in1 + out2, in2 + out1)
        c = service[j] + 0.5 * pair
        k = a
        while k > 0 and c_mid[k - 1] > c:
            c_mid[k] = c_mid[k - 1]
            c_last[k] = c_last[k - 1]
            k -= 1
        c_mid[k] = c
        c_last[k] = service[j] + 0.5 * in_min[j]
        a += 1
    # the cheapest m: min over the last user l of c_last[l] + the m - 1 cheapest c_mid
    # of the others (ranks < m - 1 when l ranks at or after m - 1, else ranks < m but l)
    tail = scratch[3]  # tail[r]: min of c_last over ranks >= r
    tail[f - 1] = c_last[f - 1]
    for r in range(f - 2, -1, -1):
        tail[r] = min(tail[r + 1], c_last[r])
    head = np.inf  # min of c_last - c_mid over ranks < m - 1
    acc = 0.5 * out_here  # here's half of the first leg, then the m - 1 cheapest c_mid
    for m in range(1, n_in + 1):
        if min(acc + tail[m - 1], acc + c_mid[m - 1] + head) > budget:
            return min(cap, max(1, m - 1))
        head = min(head, c_last[m - 1] - c_mid[m - 1])
        acc += c_mid[m - 1]
    return min(cap, n_in)


@njit(cache=True)
def _energy_count(f: int, pos: int, e: float, eb: tuple, ebud: float, feas: np.ndarray,
                  ecost: np.ndarray) -> int:
    """The most users of F (`feas`, f of them) a path from `pos` can serve with the energy
    left: each costs at least its cheapest inbound closure leg from here or F (the first
    its real closure leg from here), the last one adds the cheapest ending in F."""
    elegs, eend, epreds = eb[1], eb[2], eb[3]
    end_min, first_e, a = np.inf, np.inf, 0
    for j in range(feas.shape[0]):
        if not feas[j]:
            continue
        end_min = min(end_min, eend[j])
        m = elegs[pos, j + 1]
        for i in epreds[j]:  # the nearest position that can still precede j
            if i == pos:
                break
            if i > 0 and feas[i - 1]:
                m = elegs[i, j + 1]
                break
        first_e = min(first_e, elegs[pos, j + 1] - m)
        k = a  # insertion sort: ecost[:a + 1] ascending
        while k > 0 and ecost[k - 1] > m:
            ecost[k] = ecost[k - 1]
            k -= 1
        ecost[k] = m
        a += 1
    left = ebud - e
    acc = end_min + first_e
    for a in range(f):
        if acc + ecost[a] > left:
            return max(1, a)
        acc += ecost[a]
    return f


@njit(cache=True)
def _children(mask: int, t: float, pos: int, prev: int, travel: np.ndarray,
              service: np.ndarray, deadline: np.ndarray, users: np.ndarray,
              done: np.ndarray, e: float, ec: tuple | None, ebud: float,
              tt: tuple | None) -> int:
    """The users that can be served next and when they would finish, soonest first.

    Only the next step is filtered: a user too late now is tried again below (after a
    detour it may not be, when legs break the triangle inequality). With a budget
    (`ec` = (energy matrix, spent), None without one), a user is also left out when the
    UAV could not end the mission from it; `spent` gets the energy spent after each
    (`e`: before). With the turn term (`tt`), the leg out of `pos` takes it, come to
    `pos` from `prev`.
    """
    n = 0
    for j in range(service.shape[0]):
        if (mask >> j) & 1:
            continue
        d = t + travel[pos, j + 1] + service[j]
        if tt is not None:
            d += tt[0][prev, pos, j + 1]
        if d > deadline[j] + DEADLINE_SLACK_S:
            continue
        s = 0.0
        if ec is not None:
            s = e + ec[0][pos, j + 1]
            if tt is not None:
                s += tt[2][prev, pos, j + 1]
            if s + ec[0][j + 1, 0] > ebud:
                continue
        k = n
        while k > 0 and done[k - 1] > d:
            done[k] = done[k - 1]
            users[k] = users[k - 1]
            if ec is not None:
                ec[1][k] = ec[1][k - 1]
            k -= 1
        done[k] = d
        users[k] = j
        if ec is not None:
            ec[1][k] = s
        n += 1
    return n


@njit(cache=True)
def _satisfied(order: np.ndarray, travel: np.ndarray, service: np.ndarray,
               deadline: np.ndarray, energy: np.ndarray | None, ebud: float,
               tt: tuple | None) -> np.ndarray:
    """The users of `order` that finish in time (and within the budget, the prefix rule)
    when the others are skipped: `timing.skip_unsatisfiable`."""
    kept = np.empty(order.shape[0], np.int64)
    n, t, prev, pos, e = 0, 0.0, 0, 0, 0.0
    for j in order:
        d = t + travel[pos, j + 1] + service[j]
        if tt is not None:
            d += tt[0][prev, pos, j + 1]
        if d <= deadline[j] + DEADLINE_SLACK_S:
            if energy is not None:
                s = e + energy[pos, j + 1]
                if tt is not None:
                    s += tt[2][prev, pos, j + 1]
                if s + energy[j + 1, 0] > ebud:
                    continue
                e = s
            kept[n] = j
            n += 1
            t, prev, pos = d, pos, j + 1
    return kept[:n]


_PROVEN, _PAUSED, _STOPPED = 0, 1, 2  # what `_search` returns


@njit(cache=True, nogil=True)
def _search(travel: np.ndarray, service: np.ndarray, deadline: np.ndarray,
            eb: tuple | None, ebud: float, tt: tuple | None,
            incumbent: np.ndarray, pause_at: int, table: np.ndarray, gen: int, bits: int,
            control: np.ndarray, ints: np.ndarray, best: np.ndarray, users: np.ndarray,
            done: np.ndarray, n_child: np.ndarray, next_child: np.ndarray,
            node_mask: np.ndarray, path: np.ndarray, spent: np.ndarray) -> int:
    """Branch and bound from the better of `incumbent` and the greedy order.

    Returns _PROVEN when best[:ints[3]] is optimal, _PAUSED after `pause_at` nodes
    (negative: never), _STOPPED when asked to (below). A paused search resumes where it
    left off when called again with the same state (`_Table.new_state`: ints .. path), table
    and generation, and a possibly better `incumbent`: a higher incumbent only prunes
    more, so the nodes already behind it stay valid.

    `control` (int64, 2) lets another thread watch and stop the search: every
    `_CHECK_EVERY` nodes (and at the end) it writes the nodes taken so far to control[1],
    and it returns at once when control[0] is set.

    `table` is the dominance hash table. A slot holds (generation * 2^29 + key, earliest
    finish time), one cache line per probe; the key packs (set, last) in 29 bits and all
    of it is exact in a float64. Slots of earlier generations (calls) read as empty, so
    the table is reused without clearing. When it is 70 % full, new nodes are no longer
    recorded: the search stays exact, only slower.

    With an energy budget (`eb` = `energy_terms(energy)`, `ebud` the budget plus slack,
    Wh; None: no budget, and numba compiles a search without any energy code), a node
    is also its energy spent (`spent`, per child), a child must leave enough to end the
    mission, and the table keeps (earliest finish, energy then) per (set, last) in a
    third column: a node is dominated only when a node reached before is no later *and*
    spent no more. Keeping the last node that was not dominated (not every
    Pareto-optimal one) only prunes less. The bound adds the energy terms of
    `remaining_bound_energy`.

    With the turn term (`tt` = `turn_terms(...)`; None: none, compiled without it), the
    leg out of a node depends on the node before it: children take their real legs
    (`tt[0]`), the bound reads the shortest-path closure of each leg's least time over
    every node it could come from (`tt[4]`), and the table also keeps the previous node
    of the node it holds (last column): a node is dominated by one of the same (set,
    last) reached from another previous node only when it is no earlier than that one
    plus the most its next leg can gain by the other turn (`tt[1]`; with energy the same
    for the energy, `tt[3]`).
    """
    u = service.shape[0]
    # the bound reads the shortest legs (admissible without the triangle inequality), the
    # search itself the real ones; the same for energy
    if tt is not None:  # noqa: SIM108 (a whole `if` on None: numba drops the branch)
        legs = shortest_legs(tt[4])
    else:
        legs = shortest_legs(travel)
    preds = predecessors(legs)
    succs = np.empty((0, 0), np.int64)
    feas = np.empty(u, np.bool_)
    scratch = np.empty((4, u))
    if ints[0] == -2:  # a new search
        # (each call written out: numba drops the branch a None argument rules out, and
        # a variable that is None in one branch and a tuple in the other cannot compile)
        if eb is not None:
            greedy = _greedy(travel, service, deadline, eb[0], ebud, tt)
        else:
            greedy = _greedy(travel, service, deadline, None, ebud, tt)
        ints[3] = greedy.shape[0]
        best[:ints[3]] = greedy
        # the inbound bound alone first (need > U): often enough to prove the greedy
        ints[4] = remaining_bound_energy(0, 0.0, 0, legs, service, deadline, preds, succs,
                                         feas, scratch, u + 1, 0.0, eb, ebud)
        if ints[4] > ints[3]:
            succs = successors(legs)
            ints[4] = remaining_bound_energy(0, 0.0, 0, legs, service, deadline, preds,
                                             succs, feas, scratch, 0, 0.0, eb, ebud)
        if eb is not None:
            n_child[0] = _children(0, 0.0, 0, 0, travel, service, deadline, users[0],
                                   done[0], 0.0, (eb[0], spent[0]), ebud, tt)
        else:
            n_child[0] = _children(0, 0.0, 0, 0, travel, service, deadline, users[0],
                                   done[0], 0.0, None, ebud, tt)
        next_child[0] = 0
        node_mask[0] = 0
        ints[0] = 0
    if incumbent.shape[0] > ints[3]:
        ints[3] = incumbent.shape[0]
        best[:ints[3]] = incumbent
    d, nodes, stored, best_n, ceiling = ints[0], ints[1], ints[2], ints[3], ints[4]
    if best_n >= ceiling:
        return _PROVEN  # the bound is reached
    if succs.shape[0] == 0:
        succs = successors(legs)
    cap = table.shape[0]
    base = float(gen) * _KEY_SPAN
    shift = np.uint64(64 - bits)
    limit = cap * 7 // 10
    pcol = table.shape[1] - 1  # with the turn term: the previous node's column
    status = _PROVEN
    while d >= 0:
        nodes += 1
        if nodes % _CHECK_EVERY == 0:
            control[1] = nodes
            if control[0] != 0:
                status = _STOPPED
                break
        if nodes == pause_at:
            status = _PAUSED
            break
        if next_child[d] == n_child[d]:
            d -= 1
            continue
        k = next_child[d]
        next_child[d] += 1
        j = users[d, k]
        t = done[d, k]
        e = 0.0
        if eb is not None:
            e = spent[d, k]
        mask = node_mask[d] | (1 << j)
        prev = path[d - 1] + 1 if d > 0 else 0  # the node before j (0: the start)
        key = (mask << 5) | j
        tagged = base + key
        slot = np.int64((np.uint64(key) * _HASH_MULT) >> shift)
        while table[slot, 0] >= base and table[slot, 0] != tagged:
            slot = (slot + 1) & (cap - 1)
        if table[slot, 0] == tagged:
            gain, egain = 0.0, 0.0  # what the stored node's next leg may lose to ours
            if tt is not None:
                other = np.int64(table[slot, pcol])
                gain = tt[1][j + 1, other, prev]
                if eb is not None:
                    egain = tt[3][j + 1, other, prev]
            if eb is not None:
                if (table[slot, 1] + gain <= t + _SAME_TIME
                        and table[slot, 2] + egain <= e + _SAME_ENERGY):
                    continue  # dominated: reached before, no later, with no more spent
                table[slot, 2] = e
            elif table[slot, 1] + gain <= t + _SAME_TIME:
                continue  # dominated: reached before, no later
            table[slot, 1] = t
            if tt is not None:
                table[slot, pcol] = prev
        elif stored < limit:
            table[slot, 0] = tagged
            table[slot, 1] = t
            if eb is not None:
                table[slot, 2] = e
            if tt is not None:
                table[slot, pcol] = prev
            stored += 1
        path[d] = j
        count = d + 1
        if count > best_n:
            best_n = count
            best[:count] = path[:count]
            if best_n >= ceiling:
                break
        if count == u:
            continue
        more = remaining_bound_energy(mask, t, j + 1, legs, service, deadline, preds, succs,
                                      feas, scratch, best_n + 1 - count, e, eb, ebud)
        if count + more < best_n + 1:
            continue  # cannot beat the best order found
        d += 1
        node_mask[d] = mask
        next_child[d] = 0
        if eb is not None:
            n_child[d] = _children(mask, t, j + 1, prev, travel, service, deadline,
                                   users[d], done[d], e, (eb[0], spent[d]), ebud, tt)
        else:
            n_child[d] = _children(mask, t, j + 1, prev, travel, service, deadline,
                                   users[d], done[d], e, None, ebud, tt)
    ints[0], ints[1], ints[2], ints[3] = d, nodes, stored, best_n
    control[1] = nodes
    return status


def energy_terms(energy: np.ndarray,
                 least: np.ndarray | None = None) -> tuple[np.ndarray, ...]:
    """What the search and its bound read of an energy matrix: the matrix, its
    shortest-path closure, each user's ending, and the closure's predecessor ranking.
    `least`: the least energy of each leg when it depends on more than the matrix (the
    turn term, `turn_terms`); the closure is then that of `least`."""
    energy = np.ascontiguousarray(energy, dtype=np.float64)
    elegs = shortest_legs(energy if least is None
                          else np.ascontiguousarray(least, dtype=np.float64))
    return energy, elegs, np.ascontiguousarray(energy[1:, 0]), predecessors(elegs)


@njit(cache=True)
def _most_gain(extra: np.ndarray) -> np.ndarray:
    """out[at, a, b]: the most the leg out of `at` into a user can take more, come to `at`
    from node a, than come from node b (`extra[before, at, to]`: a turn term)."""
    n = extra.shape[0]
    out = np.zeros((n, n, n))
    for at in range(1, n):
        for a in range(n):
            for b in range(n):
                most = -np.inf
                for c in range(1, n):
                    if c != at:
                        most = max(most, extra[a, at, c] - extra[b, at, c])
                if most > -np.inf:
                    out[at, a, b] = most
    return out


@njit(cache=True)
def _least_leg(matrix: np.ndarray, extra: np.ndarray) -> np.ndarray:
    """out[at, to]: matrix[at, to] plus the least `extra[before, at, to]` over the nodes
    it can come from (not `at` or `to`; from the start there is no extra)."""
    n = matrix.shape[0]
    out = matrix.copy()
    for at in range(1, n):
        for to in range(n):
            least = np.inf
            for b in range(n):
                if b != at and b != to:
                    least = min(least, extra[b, at, to])
            if least < np.inf:
                out[at, to] += least
    return out


def turn_terms(nodes: np.ndarray, turn_s: float, travel: np.ndarray,
               energy: np.ndarray | None = None,
               hover_w: np.ndarray | None = None
               ) -> tuple[tuple[np.ndarray, ...], np.ndarray | None]:
    """What `_search` reads of the turn term (`timing.Problem`: a leg from node `at` to
    `to`, come to `at` from `before`, takes `travel[at, to]` plus `-(turn_s / 2) cos`
    of the heading change, from the positions `nodes` (U+1, 2)): ((that extra
    [before, at, to], `_most_gain` of it, the energy extra [before, at, to] (zeros
    without `energy` and `hover_w`), `_most_gain` of that, each leg's least time), each
    leg's least energy (None without `energy`)). The turn is spent hovering at `at`, the
    mean's half comes off the hover at `to` (`Problem.turn_extra_wh`); the ending (into
    node 0) has none."""
    cos = turn_cosines(np.ascontiguousarray(nodes, dtype=np.float64))
    has = ~np.isnan(cos)
    half = 0.5 * turn_s
    extra = np.where(has, -half * np.where(has, cos, 0.0), 0.0)
    n = extra.shape[0]
    eextra = np.zeros((n, n, n))
    least_e = None
    if energy is not None:
        if hover_w is not None:
            w = np.asarray(hover_w, np.float64)
            c = np.where(has, cos, 0.0)
            eextra = np.where(has, half * (w[None, :, None] * (1.0 - c) - w[None, None, :])
                              / 3600.0, 0.0)
            eextra[:, :, 0] = 0.0
        # a leg's energy with its turn is never negative (the turn's hover is part of
        # the leg): clamping at 0 keeps the bound below every real leg
        least_e = np.maximum(_least_leg(np.ascontiguousarray(energy, dtype=np.float64),
                                        eextra), 0.0)
    return ((extra, _most_gain(extra), eextra, _most_gain(eextra),
             _least_leg(np.ascontiguousarray(travel, dtype=np.float64), extra)), least_e)


class _Table:
    """The dominance hash table and search state for U users, kept between calls
    (allocation is slow next to an easy search)."""

    def __init__(self) -> None:
        self.bits = 0
        self.gen = 0
        self.table = np.zeros((0, 2))
        self.state: tuple[np.ndarray, ...] = ()

    def arrays(self, u: int, columns: int = 2) -> tuple[np.ndarray, int, int]:
        """The table (`columns`: 2, one more with energy, one more with the turn
        term), a generation of its own and the
        table's size in bits."""
        bits = min(22, max(10, u + 3))
        if bits != self.bits or self.gen >= _MAX_GEN or self.table.shape[1] != columns:
            self.bits, self.gen = bits, 0
            self.table = np.zeros((1 << bits, columns))
        self.gen += 1
        return self.table, self.gen, self.bits

    def new_state(self, u: int) -> tuple[np.ndarray, ...]:
        """A `_search` state for U users: counters, best order, depth-first stack
        (users, finish times, counts, next child, sets, path, energy spent)."""
        if not self.state or self.state[1].shape[0] != u:
            self.state = (np.zeros(5, np.int64), np.empty(u, np.int64),
                          np.empty((u + 1, u), np.int64), np.empty((u + 1, u)),
                          np.zeros(u + 1, np.int64), np.zeros(u + 1, np.int64),
                          np.zeros(u + 1, np.int64), np.empty(u, np.int64),
                          np.empty((u + 1, u)))
        self.state[0][:] = 0  # depth, nodes, stored, best count, ceiling
        self.state[0][0] = -2  # not started
        return self.state


_TABLES = threading.local()  # one table and state per thread: calls on two threads never share


def _table() -> _Table:
    """This thread's `_Table` (made on first use)."""
    table: _Table | None = getattr(_TABLES, "table", None)
    if table is None:
        table = _TABLES.table = _Table()
    return table


def exact_order(travel: np.ndarray, service: np.ndarray, deadline: np.ndarray,
                control: np.ndarray | None = None, energy: np.ndarray | None = None,
                budget_wh: float = np.inf, *, nodes: np.ndarray | None = None,
                turn_s: float = 0.0,
                hover_w: np.ndarray | None = None) -> tuple[int, ...]:
    """Optimal service order (user indices); every user in it is satisfied.

    With `energy` ((U+1, U+1) Wh, `timing.Problem.energy_wh`) and a finite `budget_wh`,
    the order also keeps the budget's prefix rule (after each user, the energy spent plus
    that of ending the mission from it fits), and is the largest such order.
    Raises ValueError above MAX_USERS users. Time grows quickly with U and with how far
    the bound is from the optimum (fine to about U = 20 at the paper's settings, see
    bench/bench_solvers.py). `control` is `_search`'s (None: not watched); a stopped
    search returns the best order found so far, not necessarily the optimum.

    With `turn_s` > 0 and `nodes` ((U+1, 2), `timing.Problem.nodes_en_m`) each leg takes
    the turn term (`timing.Problem.leg_s`; with energy and `hover_w`, its energy too,
    `Problem.turn_extra_wh`), and the order is optimal for those legs.
    """
    if service.shape[0] == 0:
        return ()
    u = service.shape[0]
    if u > MAX_USERS:
        raise ValueError(f"the exact solver is limited to {MAX_USERS} users")
    if control is None:
        control = np.zeros(2, np.int64)
    ebud = np.inf
    eb = None
    budget = energy is not None and np.isfinite(budget_wh)
    tt = None
    least_e = None
    turns: dict[str, Any] = {}
    if turn_s > 0.0 and nodes is not None:
        tt, least_e = turn_terms(nodes, turn_s, travel, energy if budget else None, hover_w)
        turns = {"nodes": nodes, "turn_s": turn_s}
    if budget:
        assert energy is not None
        ebud = float(budget_wh) + ENERGY_SLACK_WH
        eb = energy_terms(energy, least_e)
    tables = _table()
    table, gen, bits = tables.arrays(u, 2 + (ebud < np.inf) + (tt is not None))
    state = tables.new_state(u)
    none = np.empty(0, np.int64)
    status = _search(travel, service, deadline, eb, ebud, tt, none, EASY_NODES, table, gen,
                     bits, control, *state)
    if status == _PAUSED:  # a hard one: go on from the heuristic's order if it is better
        if eb is not None:
            found = heuristic_order(travel, service, deadline, 0, INCUMBENT_ITERATIONS,
                                    control, energy=energy, budget_wh=budget_wh, **turns)
        else:
            found = heuristic_order(travel, service, deadline, 0, INCUMBENT_ITERATIONS,
                                    control, **turns)
        found_order = _satisfied(np.array(found, np.int64), travel, service, deadline,
                                 None if eb is None else eb[0], ebud, tt)
        if control[0] == 0:  # not asked to stop during the heuristic
            _search(travel, service, deadline, eb, ebud, tt, found_order, -1, table, gen,
                    bits, control, *state)
    ints, best = state[0], state[1]
    return tuple(int(i) for i in best[:ints[3]])
