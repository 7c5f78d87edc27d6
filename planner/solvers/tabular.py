"""Our tabular Q-learning and double Q-learning on the service-order environment (compiled).

The paper's literal variants are in `planner.solvers.literal`. Ours: the state is (served
set, UAV position); actions are masked to users that can still finish in time; the reward
is 1 per satisfied user; tables start optimistic (an admissible upper bound of the
return); epsilon decays; the best episode seen is kept. The clock is not in the state
key; instead each state keeps the earliest time it was reached (the exact search's
dominance rule): Q-values are tagged with that time, a visit that reaches a state
*earlier* starts it afresh (optimistic again), and a visit that reaches it *later* is
dominated (everything it could still do, the earlier visit can do too), so the episode
ends there with no bootstrap.

Storage: one hash table of states (Zobrist key; earliest arrival time = the tag) and, per
state, a *row* in one growing pool: its users, each with Q^A, Q^B, a written flag and
whether it is feasible. A state's values are one probe away, and each optimistic initial
value (an O(U) bound, described in `learn`) is computed once per (state, tag), when the row is
built. A row is rebuilt when the state is reached earlier (a new tag, everything
optimistic again). Its users are those feasible at tag - 1 ns, the earliest clock a
non-dominated visit can have, so that every visit's candidates are in it; a visit's clock
may differ from the tag by float noise, so the row also remembers the clock its
feasibility and initial values are for and redoes them (unwritten entries only) when
another comes. The whole step is written out in one function: numba charges two atomic
reference-count updates per array passed to a helper, which cost half the run time.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from planner.solvers.env import DEADLINE_SLACK_S, random_keys, turn_done

_TIE = 1e-12
_SAME_TIME = 1e-9
_SAME_ENERGY = 1e-9  # Wh


@njit(cache=True)
def min_inbound(travel: np.ndarray, service: np.ndarray) -> np.ndarray:
    """Least time any visit to user j can cost: cheapest inbound leg plus its service."""
    u = service.shape[0]
    out = np.empty(u)
    for j in range(u):
        m = travel[0, j + 1]
        for i in range(u):
            if i != j and travel[i + 1, j + 1] < m:
                m = travel[i + 1, j + 1]
        out[j] = m + service[j]
    return out


# ----------------------------------------------------------------- ours: per-state rows
# `learn` has its whole step in one function, with no array reassigned inside the
# step loop: passing an array to a call (even an inlined one) or reassigning it counts
# references, atomically, which cost more than the work itself. Its tables:
#   states (open addressing on the Zobrist key, grown): sused, skey; sint[i] = (row offset
#       or -1 for none, row length, entries feasible at the clock); sflt[i] = (earliest
#       arrival = the tag, the clock the row's feasibility and initial values are for)
#   rows (one pool, grown): pint[e] = (user, written since the row was built, feasible at
#       the clock), pflt[e] = (Q^A, Q^B); a row lists a state's users in index order

_USER, _WRITTEN, _ACTIVE = 0, 1, 2
_QA, _QB = 0, 1


@njit(cache=True)
def _powers(gamma: float, m: int) -> np.ndarray:
    """Rows gamma^k and 1 + gamma + ... + gamma^(k-1), k = 0..m-1 (one table, no pow calls).

    The return of n more rewards of 1, n fractional, is then row1[k] + (n - k) row0[k]
    with k = floor(n).
    """
    out = np.empty((2, m))
    for k in range(m):
        out[0, k] = gamma ** np.floor(float(k))
        out[1, k] = (1.0 - out[0, k]) / (1.0 - gamma) if gamma != 1.0 else float(k)
    return out


@njit(cache=True)
def _rehashed(sused: np.ndarray, skey: np.ndarray, sint: np.ndarray, sflt: np.ndarray,
              size: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The state table moved into one of `size` slots (a power of two)."""
    used2 = np.zeros(size, np.bool_)
    key2 = np.empty(size, np.int64)
    int2 = np.empty((size, 3), np.int64)
    flt2 = np.empty((size, 4))
    m = size - 1
    for i in range(skey.shape[0]):
        if sused[i]:
            j = skey[i] & m
            while used2[j]:
                j = (j + 1) & m
            used2[j] = True
            key2[j] = skey[i]
            int2[j] = sint[i]
            flt2[j] = sflt[i]
    return used2, key2, int2, flt2


@njit(cache=True)
def _grown(pint: np.ndarray, pflt: np.ndarray, size: int) -> tuple[np.ndarray, np.ndarray]:
    """The row pool copied into arrays of `size` entries."""
    n = pint.shape[0]
    pint2 = np.empty((size, 3), np.int16)
    pflt2 = np.empty((size, 2))
    pint2[:n] = pint
    pflt2[:n] = pflt
    return pint2, pflt2


@njit(cache=True, nogil=True)
def learn(travel: np.ndarray, service: np.ndarray, deadline: np.ndarray, episodes: int,
          two_tables: bool, alpha: float, gamma: float, eps_start: float, eps_end: float,
          eps_decay_episodes: int, seed: int, capacity: int, control: np.ndarray,
          energy: np.ndarray, ebud: float, nodes: np.ndarray | None, half: float
          ) -> tuple[np.ndarray, int, np.ndarray, np.ndarray, np.ndarray]:
    """Train; return (order, best_episode_count, qa_trace, qb_trace, return_trace).

    A step: arrive at a state (record the arrival time, get its row for this clock), finish
    the pending update of the action that led here (bootstrapping from the row), then act.
    `capacity` is the first size of the row pool (it grows between episodes if needed).
    `control` (int64, 2) lets another thread watch and stop the run: before each episode
    the kernel writes the episodes done to control[1] and returns at once, with an empty
    order and best count -1, when control[0] is non-zero.

    With a budget (`ebud` < inf: the budget plus slack, Wh; `energy` the (U+1, U+1)
    matrix, else a dummy never read), an action is feasible only when the UAV can still
    end the mission from the user (the prefix rule), the episode carries its energy
    spent, a row's feasibility is for a (clock, energy) pair, and a visit is dominated
    only when it is later than the state's tag *and* has spent no less than the tag's
    visit. Without one, every step is what it was before energy existed.

    With the turn term (`nodes` the (U+1, 2) positions, `half` = turn_s / 2; None: none,
    and numba compiles the kernel without it), every leg takes `env.turn_extra` at the
    position it leaves, come there from the node before (`before`), and the state is
    (set, position, the node before it): the leg out of a position depends on it. The
    optimistic values take each later user's cheapest inbound leg `half` shorter (a leg
    straight on).
    """
    u = service.shape[0]
    has = ebud < np.inf
    eend = energy[1:, 0].copy() if has else np.zeros(1)
    if u >= 1 << 15:
        raise ValueError("too many users for the row pool (int16)")
    user_z = random_keys(u, seed * 3 + 1)
    pos_z = random_keys(u + 1, seed * 3 + 2)
    # the turn's keys (None: no turn term, and numba compiles the kernel without it)
    before_z = np.zeros(1, np.int64)
    if nodes is not None:
        before_z = random_keys(u + 1, seed * 3 + 3)
    np.random.seed(seed)
    due = deadline + DEADLINE_SLACK_S
    cost = min_inbound(travel, service)
    by_cost = np.argsort(cost)
    extra = np.empty((u + 1, u))  # the first leg's extra over its cheapest, per position
    for p in range(u + 1):
        for j in range(u):
            extra[p, j] = travel[p, j + 1] + service[j] - cost[j]
    if nodes is not None:
        cost = cost - half
    powers = _powers(gamma, u + 2)

    size = 1 << 12
    sused = np.zeros(size, np.bool_)  # the rest is read only where sused
    skey = np.empty(size, np.int64)
    sint = np.empty((size, 3), np.int64)
    sflt = np.empty((size, 4))  # + the tag's energy, the energy the row's feasibility is for
    n_states = 0
    # `capacity` bounds the (state, action) pairs updated, about as many as the rows hold
    # (grown if not); pages never written cost nothing
    pool_cap = max(2 * capacity, 4 * (u + 1) * u)
    pint = np.empty((pool_cap, 3), np.int16)
    pflt = np.empty((pool_cap, 2))
    pool_n = 0

    handled = np.zeros(u, np.bool_)
    unhandled = np.empty(u, np.int64)  # cheapest first
    fits = np.empty(u, np.int64)
    episode_actions = np.empty(u, np.int64)
    best_actions = np.empty(u, np.int64)
    greedy = np.empty(u, np.int64)
    best_n, best_count, best_time = 0, -1, np.inf
    s0 = pos_z[0]
    if nodes is not None:
        s0 ^= before_z[0]

    qa_hist = np.zeros(episodes)
    qb_hist = np.zeros(episodes)
    ret_hist = np.zeros(episodes)
    t = 0.0
    spent = 0.0
    n_act = 0

    for ep in range(episodes + 1):
        control[1] = ep
        if control[0] != 0:  # stopped: the caller discards the result
            return best_actions[:0].copy(), -1, qa_hist, qb_hist, ret_hist
        rollout = ep == episodes  # a last, purely greedy pass over the learned tables
        if rollout:
            eps = 0.0
        elif eps_decay_episodes > 0 and ep < eps_decay_episodes:
            eps = eps_start + (eps_end - eps_start) * ep / eps_decay_episodes
        else:
            eps = eps_end if eps_decay_episodes > 0 else eps_start
        # room for an episode: at most u + 1 new states and rows (grown here, not in the
        # step loop, where reassigning the arrays would count references at every step)
        while pool_n + (u + 1) * u > pool_cap:
            pool_cap *= 2
            pint, pflt = _grown(pint, pflt, pool_cap)
        while (n_states + u + 1) * 10 > size * 7:
            size *= 2
            sused, skey, sint, sflt = _rehashed(sused, skey, sint, sflt, size)
        mask = size - 1
        for j in range(u):
            handled[j] = False
        t, pos, key, count, n_act = 0.0, 0, s0, 0, 0
        before = 0  # the node before `pos` (read only with the turn term)
        spent = 0.0  # energy spent (Wh; stays 0 without a budget)
        prev = -1  # pool entry of the action that led here, its update pending
        update_a = True
        while True:
            # ---- arrive: the state's slot (`_visit`) and row
            i = key & mask
            while sused[i] and skey[i] != key:
                i = (i + 1) & mask
            dominated = False
            fresh = False  # the row's feasibility and initial values are for another clock
            off, end, n = 0, 0, 0
            if rollout:
                # recording nothing: the users feasible now as a scratch row at the pool's
                # end, with the values written for the state's tag, if any
                e, e_end = 0, 0
                if sused[i] and sint[i, 0] >= 0:
                    e, e_end = sint[i, 0], sint[i, 0] + sint[i, 1]
                off = end = pool_n
                for j in range(u):
                    if handled[j]:
                        continue
                    d = turn_done(t, before, pos, j, travel, service, nodes, half)
                    if d <= due[j]:
                        if has and spent + energy[pos, j + 1] + eend[j] > ebud:
                            continue
                        while e < e_end and pint[e, _USER] < j:
                            e += 1
                        pint[end, _USER] = j
                        pint[end, _WRITTEN] = 0
                        if e < e_end and pint[e, _USER] == j and pint[e, _WRITTEN] == 1:
                            pint[end, _WRITTEN] = 1
                            pflt[end, _QA] = pflt[e, _QA]
                            pflt[end, _QB] = pflt[e, _QB]
                        end += 1
                fresh = True
            else:
                if not sused[i]:
                    sused[i] = True
                    skey[i] = key
                    sflt[i, 0] = t
                    sflt[i, 2] = spent
                    sint[i, 0] = -1
                    n_states += 1
                elif t < sflt[i, 0] - _SAME_TIME:  # reached earlier: start it afresh
                    sflt[i, 0] = t
                    sflt[i, 2] = spent
                    sint[i, 0] = -1
                dominated = t > sflt[i, 0] + _SAME_TIME
                if has and dominated:  # later, but with more energy left: not dominated
                    dominated = spent >= sflt[i, 2] - _SAME_ENERGY
                if not dominated:
                    if sint[i, 0] < 0:
                        # a new tag: the users feasible at the earliest clock a visit with
                        # this tag can have (tag - 1 ns), so every visit's are among them
                        t_lo = sflt[i, 0] - _SAME_TIME
                        sint[i, 0] = pool_n
                        for j in range(u):
                            if handled[j]:
                                continue
                            d = turn_done(t_lo, before, pos, j, travel, service, nodes, half)
                            if d <= due[j]:
                                pint[pool_n, _USER] = j
                                pint[pool_n, _WRITTEN] = 0
                                pool_n += 1
                        sint[i, 1] = pool_n - sint[i, 0]
                        sflt[i, 1] = np.nan  # equals no clock
                    off = sint[i, 0]
                    end = off + sint[i, 1]
                    n = sint[i, 2]
                    fresh = sflt[i, 1] != t or (has and sflt[i, 3] != spent)
            if fresh:
                # the users feasible at this clock and the optimistic initial values of the
                # unwritten ones: 1 + gamma * (discounted return of B more users), B an
                # admissible bound on the users still possible after a. Only users
                # feasible then can be served (if legs obey the triangle inequality; if
                # not, e.g. wind, the value may fall short: it only steers exploration,
                # the actions are masked on the real legs, so orders stay feasible), each
                # costs at least min_inbound, the next one its real leg, all must finish by
                # the latest of their deadlines: count the cheapest that fit plus the
                # fraction of the next (the LP relaxation of this knapsack; the fraction
                # breaks ties a plain count leaves between branches). One pass over the
                # users, cheapest first.
                nub = 0
                for q in range(u):
                    if not handled[by_cost[q]]:
                        unhandled[nub] = by_cost[q]
                        nub += 1
                n = 0
                for e in range(off, end):
                    a = pint[e, _USER]
                    done = turn_done(t, before, pos, a, travel, service, nodes, half)
                    active = done <= due[a]
                    if has and active:
                        active = spent + energy[pos, a + 1] + eend[a] <= ebud
                    pint[e, _ACTIVE] = active
                    n += active
                    if not active or pint[e, _WRITTEN] == 1:
                        continue
                    pa = a + 1
                    latest, first, m = -np.inf, np.inf, 0
                    for q in range(nub):
                        j = unhandled[q]
                        dj = turn_done(done, pos, pa, j, travel, service, nodes, half)
                        if j != a and dj <= due[j]:
                            latest = max(latest, deadline[j])
                            first = min(first, extra[pa, j])
                            fits[m] = j
                            m += 1
                    bound = 0.0
                    if m > 0:
                        budget = latest - done + DEADLINE_SLACK_S
                        k, acc, frac = 0, first, 0.0
                        for q in range(m):
                            c = cost[fits[q]]
                            if acc + c > budget:
                                frac = max(0.0, (budget - acc) / c)
                                break
                            acc += c
                            k += 1
                        bound = 1.0 if k == 0 else k + frac
                    if gamma == 1.0:
                        v = 1.0 + gamma * bound
                    else:
                        kf = np.floor(bound)
                        v = 1.0 + gamma * (powers[1, int(kf)] + (bound - kf) * powers[0, int(kf)])
                    pflt[e, _QA] = v
                    pflt[e, _QB] = v
                if not rollout:
                    sflt[i, 1] = t
                    sflt[i, 3] = spent
                    sint[i, 2] = n
            if prev >= 0 and not rollout:
                # the pending update: the updated table selects a*, the other evaluates it
                # (eqs. (16)-(17)); no bootstrap from a dominated or a final state
                target = 1.0
                if n > 0:
                    sel = _QA if update_a else _QB
                    best, be = -np.inf, off
                    for e in range(off, end):
                        if pint[e, _ACTIVE] == 1 and pflt[e, sel] > best + _TIE:
                            best, be = pflt[e, sel], e
                    target = 1.0 + gamma * pflt[be, (_QB if update_a else _QA) if two_tables
                                                else _QA]
                col = _QA if update_a else _QB
                pint[prev, _WRITTEN] = 1
                pflt[prev, col] = (1.0 - alpha) * pflt[prev, col] + alpha * target
            if dominated or n == 0:
                break
            # ---- act: epsilon-greedy, ties to the user finishing soonest
            update_a = (not two_tables) or np.random.random() < 0.5
            pe = off
            if not rollout and np.random.random() < eps:
                k = np.random.randint(0, n)
                for e in range(off, end):
                    if pint[e, _ACTIVE] == 1:
                        if k == 0:
                            pe = e
                            break
                        k -= 1
            else:
                best, soon = -np.inf, np.inf
                for e in range(off, end):
                    if pint[e, _ACTIVE] == 1:
                        v = pflt[e, _QA] + pflt[e, _QB] if two_tables else pflt[e, _QA]
                        d = turn_done(0.0, before, pos, pint[e, _USER], travel, service, nodes,
                                      half)
                        if v > best + _TIE or (v >= best - _TIE and d < soon):
                            best, pe, soon = max(v, best), e, d
            prev = pe
            a = pint[pe, _USER]
            done = turn_done(t, before, pos, a, travel, service, nodes, half)
            handled[a] = True
            key ^= user_z[a]
            if done <= due[a]:  # always: the candidates are feasible
                key ^= pos_z[pos] ^ pos_z[a + 1]
                if nodes is not None:
                    key ^= before_z[before] ^ before_z[pos]
                if has:
                    spent += energy[pos, a + 1]
                t, before, pos = done, pos, a + 1
                count += 1
                episode_actions[n_act] = a
                n_act += 1
        if rollout:
            greedy[:n_act] = episode_actions[:n_act]
            break
        ret_hist[ep] = count
        if count > best_count or (count == best_count and t < best_time):
            best_count, best_time, best_n = count, t, n_act
            best_actions[:n_act] = episode_actions[:n_act]
        # convergence trace: the greedy value at the initial state in each table (its row
        # is current for clock 0, the clock of every visit)
        i = s0 & mask
        while sused[i] and skey[i] != s0:
            i = (i + 1) & mask
        qa_best, qb_best = -np.inf, -np.inf
        for e in range(sint[i, 0], sint[i, 0] + sint[i, 1]):
            if pint[e, _ACTIVE] == 1:
                qa_best = max(qa_best, pflt[e, _QA])
                qb_best = max(qb_best, pflt[e, _QB])
        qa_hist[ep] = qa_best if qa_best > -np.inf else 0.0
        qb_hist[ep] = qb_best if qb_best > -np.inf else 0.0

    if n_act > best_count or (n_act == best_count and t <= best_time):
        return greedy[:n_act].copy(), best_count, qa_hist, qb_hist, ret_hist
    return best_actions[:best_n].copy(), best_count, qa_hist, qb_hist, ret_hist
