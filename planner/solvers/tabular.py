"""Tabular Q-learning and double Q-learning on the service-order environment (compiled).

One kernel, two flavours:

* ``literal=True`` follows the paper: the state is the served-set vector w only, every
  unhandled user is an action (a user that can no longer finish in time is skipped: it is
  marked handled and not flown to), the reward is the number of users satisfied so far
  (eq. 16), zero-initialised tables, constant epsilon, and in double Q the greedy action
  of the *other* table is taken (Algorithm 1).
* ``literal=False`` (our default): the state is (served set, UAV position); actions are
  masked to users that can still finish in time; the reward is 1 per satisfied user;
  tables start optimistic (an admissible upper bound of the return); epsilon decays; the
  best episode seen is kept. The clock is not in the state key; instead each state keeps
  the earliest time it was reached (the exact DP's rule): Q-values are tagged with that
  time, a visit that reaches a state *earlier* starts it afresh (optimistic again), and a
  visit that reaches it *later* is dominated (everything it could still do, the earlier
  visit can do too), so the episode ends there with no bootstrap.

Q-tables are sparse: open-addressing hash tables keyed by a Zobrist hash of (state,
action), holding only the pairs that were updated; unseen pairs read their initial value.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from planner.solvers.env import DEADLINE_SLACK_S, arrival_done, feasible_actions, random_keys

_TIE = 1e-12
_SAME_TIME = 1e-9


@njit(cache=True)
def _slot(keys: np.ndarray, used: np.ndarray, key: int) -> int:
    """Open-addressing probe: the slot holding `key`, or the free slot where it would go."""
    m = keys.shape[0] - 1
    i = key & m
    while used[i] and keys[i] != key:
        i = (i + 1) & m
    return i


@njit(cache=True)
def _discounted(n: float, gamma: float) -> float:
    """Return of n more rewards of 1: 1 + gamma + ... + gamma^(n-1) (n may be fractional)."""
    if gamma == 1.0:
        return n
    k = np.floor(n)
    whole = (1.0 - gamma**k) / (1.0 - gamma)
    return whole + (n - k) * gamma**k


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


@njit(cache=True)
def users_bound(handled: np.ndarray, t: float, pos: int, travel: np.ndarray,
                service: np.ndarray, deadline: np.ndarray, cost: np.ndarray,
                by_cost: np.ndarray) -> float:
    """Admissible bound on how many more users can be satisfied from a state.

    Only users feasible now can ever be served (legs obey the triangle inequality),
    each costs at least `cost[j]`, the next one its real leg from here, and all must
    finish by the latest of their deadlines: count the cheapest that fit (`by_cost` =
    users sorted by cost), plus the fraction of the next one that still fits (the LP
    relaxation of this knapsack). The fraction breaks the ties a plain count leaves
    between branches, which is what lets the optimistic search find the optimum.
    """
    latest = -np.inf
    first = np.inf
    n = 0
    for j in range(service.shape[0]):
        if not handled[j] and t + travel[pos, j + 1] + service[j] <= deadline[j] + DEADLINE_SLACK_S:
            latest = max(latest, deadline[j])
            first = min(first, travel[pos, j + 1] + service[j] - cost[j])
            n += 1
    if n == 0:
        return 0.0
    budget = latest - t + DEADLINE_SLACK_S
    k = 0
    acc = first
    frac = 0.0
    for j in by_cost:
        if handled[j] or t + travel[pos, j + 1] + service[j] > deadline[j] + DEADLINE_SLACK_S:
            continue
        if acc + cost[j] > budget:
            frac = max(0.0, (budget - acc) / cost[j])
            break
        acc += cost[j]
        k += 1
    if k == 0:
        return 1.0  # the next user is feasible: at least one more
    return k + frac


@njit(cache=True)
def _action_init(handled, t, pos, a, travel, service, deadline, cost, by_cost, gamma):
    """Optimistic initial Q(s, a): 1 now plus the discounted bound from the next state."""
    done = t + travel[pos, a + 1] + service[a]
    handled[a] = True
    k = users_bound(handled, done, a + 1, travel, service, deadline, cost, by_cost)
    handled[a] = False
    return 1.0 + gamma * _discounted(k, gamma)


@njit(cache=True)
def _argmax(n, qa, qb, use_sum, tie_break):
    """Index of the best of n actions by qa (+ qb); a random one among ties if asked."""
    best = -np.inf
    choice = 0
    ties = 0
    for k in range(n):
        v = qa[k] + qb[k] if use_sum else qa[k]
        if v > best + _TIE:
            best, choice, ties = v, k, 1
        elif v >= best - _TIE:
            ties += 1
            if tie_break and np.random.random() * ties < 1.0:
                choice = k
    return choice


@njit(cache=True)
def _argmax_soonest(n, qa, qb, use_sum, cand, t, pos, travel, service):
    """Best action by qa (+ qb); among ties, the user that finishes soonest."""
    best = -np.inf
    choice = 0
    soon = np.inf
    for k in range(n):
        v = qa[k] + qb[k] if use_sum else qa[k]
        d = travel[pos, cand[k] + 1] + service[cand[k]]
        if v > best + _TIE or (v >= best - _TIE and d < soon):
            best, choice, soon = max(v, best), k, d
    return choice


@njit(cache=True)
def _candidates(literal, handled, t, pos, travel, service, deadline, out):
    """Actions at a state: every unhandled user (paper) or the feasible ones (ours)."""
    if not literal:
        return feasible_actions(handled, t, pos, travel, service, deadline, out)
    n = 0
    for j in range(handled.shape[0]):
        if not handled[j]:
            out[n] = j
            n += 1
    return n


@njit(cache=True)
def _visit(skeys, sused, stime, key, t, record):
    """Earliest known arrival time at a state, lowered to `t` (and stored) if `record`."""
    i = _slot(skeys, sused, key)
    if not sused[i]:
        if record:
            sused[i] = True
            skeys[i] = key
            stime[i] = t
        return t
    if record and t < stime[i] - _SAME_TIME:
        stime[i] = t
    return stime[i]


@njit(cache=True)
def _q_values(literal, skey, tag, cand, n, handled, t, pos, travel, service, deadline, cost,
              by_cost, gamma, act_z, keys, used, qa_v, qb_v, tags, qa, qb):
    """Fill qa[:n], qb[:n] with both tables' values of the candidate actions.

    Entries written for another arrival time of the state (`tags`) are stale: they read
    as unseen, i.e. at their optimistic initial value.
    """
    for k in range(n):
        i = _slot(keys, used, skey ^ act_z[cand[k]])
        if used[i] and tags[i] == tag:
            qa[k] = qa_v[i]
            qb[k] = qb_v[i]
        else:
            init = 0.0 if literal else _action_init(handled, t, pos, cand[k], travel, service,
                                                    deadline, cost, by_cost, gamma)
            qa[k] = init
            qb[k] = init


@njit(cache=True)
def learn(travel: np.ndarray, service: np.ndarray, deadline: np.ndarray, episodes: int,
          two_tables: bool, literal: bool, alpha: float, gamma: float, eps_start: float,
          eps_end: float, eps_decay_episodes: int, seed: int, capacity: int):
    """Train; return (order, best_episode_count, qa_trace, qb_trace, return_trace)."""
    u = service.shape[0]
    user_z = random_keys(u, seed * 3 + 1)
    pos_z = random_keys(u + 1, seed * 3 + 2)
    act_z = random_keys(u, seed * 3 + 3)
    np.random.seed(seed)
    cost = min_inbound(travel, service)
    by_cost = np.argsort(cost)

    keys = np.zeros(capacity, np.int64)  # Q-tables: (state, action) entries
    used = np.zeros(capacity, np.bool_)
    qa_v = np.zeros(capacity)
    qb_v = np.zeros(capacity)
    tags = np.zeros(capacity)
    stored = 0
    skeys = np.zeros(capacity, np.int64)  # earliest arrival time per state (ours)
    sused = np.zeros(capacity, np.bool_)
    stime = np.zeros(capacity)

    handled = np.zeros(u, np.bool_)
    cand = np.empty(u, np.int64)
    cand2 = np.empty(u, np.int64)
    qa = np.empty(u)
    qb = np.empty(u)
    qa2 = np.empty(u)
    qb2 = np.empty(u)
    episode_actions = np.empty(u, np.int64)
    best_actions = np.empty(u, np.int64)
    greedy = np.empty(u, np.int64)
    best_n, best_count, best_time = 0, -1, np.inf
    s0 = 0 if literal else pos_z[0]

    qa_hist = np.zeros(episodes)
    qb_hist = np.zeros(episodes)
    ret_hist = np.zeros(episodes)
    t = 0.0
    n_act = 0

    for ep in range(episodes + 1):
        rollout = ep == episodes  # a last, purely greedy pass over the learned tables
        if rollout:
            eps = 0.0
        elif eps_decay_episodes > 0 and ep < eps_decay_episodes:
            eps = eps_start + (eps_end - eps_start) * ep / eps_decay_episodes
        else:
            eps = eps_end if eps_decay_episodes > 0 else eps_start
        handled[:] = False
        t, pos, skey, count, n_act = 0.0, 0, s0, 0, 0
        tag = 0.0 if literal else _visit(skeys, sused, stime, skey, 0.0, True)
        n = _candidates(literal, handled, t, pos, travel, service, deadline, cand)
        cached = False  # qa, qb already hold this state's values (from the bootstrap)
        while n > 0:
            if not cached:
                _q_values(literal, skey, tag, cand, n, handled, t, pos, travel, service,
                          deadline, cost, by_cost, gamma, act_z, keys, used, qa_v, qb_v, tags,
                          qa, qb)
            update_a = (not two_tables) or np.random.random() < 0.5
            # ties: a random one in the paper's variants (the paper does not say), the user
            # finishing soonest in ours
            if not rollout and np.random.random() < eps:
                pick = np.random.randint(0, n)
            elif literal and two_tables and not rollout:
                # Algorithm 1: act greedily on the table that is *not* being updated
                pick = _argmax(n, qb, qa, False, True) if update_a else \
                    _argmax(n, qa, qb, False, True)
            elif literal:
                pick = _argmax(n, qa, qb, two_tables, True)
            else:
                pick = _argmax_soonest(n, qa, qb, two_tables, cand, t, pos, travel, service)
            a = cand[pick]
            # transition: serve a if it finishes in time, else (paper only) skip it
            done = arrival_done(t, pos, a, travel, service)
            handled[a] = True
            nkey = skey ^ user_z[a]
            if done <= deadline[a] + DEADLINE_SLACK_S:
                if not literal:
                    nkey ^= pos_z[pos] ^ pos_z[a + 1]
                t, pos = done, a + 1
                count += 1
                episode_actions[n_act] = a
                n_act += 1
            r = float(count) if literal else 1.0
            n2 = _candidates(literal, handled, t, pos, travel, service, deadline, cand2)
            dominated = False
            tag2 = 0.0
            if not literal:
                tag2 = _visit(skeys, sused, stime, nkey, t, not rollout)
                dominated = t > tag2 + _SAME_TIME
            cached = False
            if not rollout:
                target = r
                if n2 > 0 and not dominated:
                    cached = True
                    _q_values(literal, nkey, tag2, cand2, n2, handled, t, pos, travel, service,
                              deadline, cost, by_cost, gamma, act_z, keys, used, qa_v, qb_v,
                              tags, qa2, qb2)
                    # the updated table selects a*, the other evaluates it (eqs. 17-18)
                    k = _argmax(n2, qa2 if update_a else qb2, qa2, False, False)
                    if two_tables:
                        target = r + gamma * (qb2[k] if update_a else qa2[k])
                    else:
                        target = r + gamma * qa2[k]
                i = _slot(keys, used, skey ^ act_z[a])
                if not used[i] or tags[i] != tag:  # new, or written for another arrival time
                    if not used[i]:
                        stored += 1
                        if stored * 10 > capacity * 7:
                            raise RuntimeError("Q-table capacity exceeded")
                    used[i] = True
                    keys[i] = skey ^ act_z[a]
                    tags[i] = tag
                    qa_v[i] = qa[pick]
                    qb_v[i] = qb[pick]
                if update_a:
                    qa_v[i] = (1.0 - alpha) * qa_v[i] + alpha * target
                else:
                    qb_v[i] = (1.0 - alpha) * qb_v[i] + alpha * target
            skey, tag = nkey, tag2
            if dominated and not rollout:
                break
            n = n2
            cand, cand2 = cand2, cand
            if cached:  # the values of s' just computed are those of the next state
                qa, qa2 = qa2, qa
                qb, qb2 = qb2, qb
        if rollout:
            greedy[:n_act] = episode_actions[:n_act]
            break
        ret_hist[ep] = count
        if count > best_count or (count == best_count and t < best_time):
            best_count, best_time, best_n = count, t, n_act
            best_actions[:n_act] = episode_actions[:n_act]
        # convergence trace: the greedy value at the initial state in each table
        handled[:] = False
        n0 = _candidates(literal, handled, 0.0, 0, travel, service, deadline, cand2)
        _q_values(literal, s0, 0.0, cand2, n0, handled, 0.0, 0, travel, service, deadline,
                  cost, by_cost, gamma, act_z, keys, used, qa_v, qb_v, tags, qa2, qb2)
        qa_hist[ep] = qa2[:n0].max() if n0 > 0 else 0.0
        qb_hist[ep] = qb2[:n0].max() if n0 > 0 else 0.0

    if literal or n_act > best_count or (n_act == best_count and t <= best_time):
        return greedy[:n_act].copy(), best_count, qa_hist, qb_hist, ret_hist
    return best_actions[:best_n].copy(), best_count, qa_hist, qb_hist, ret_hist
