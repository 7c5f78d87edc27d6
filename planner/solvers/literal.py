"""The paper's literal Q-learning and double Q-learning, with dense Q rows (compiled).

Algorithm 1 as written, with one choice the paper leaves open: of its state
s = [w, v, t^S, t^F] the Q tables keep only w. A row is keyed on the Zobrist hash of the
set of *handled* users (served, or skipped because it could no longer finish in time:
w with w_i = 1 also for a skipped user, so every action ends a user and an episode ends
after U steps); the UAV's position, the clock and the vectors v, t^S, t^F are not in the
key, so one handled set reached by different orders shares one row. Why: the paper's MDP
proof (Theorem 1, Corollary 1) counts 2^U states, "all the possible combinations of
whether each user has been served", a finite set; v (v_i = T_i) is the same in every
state of a run, and t^S, t^F are continuous times that a finite table cannot hold
without a discretisation the paper does not give. Every unhandled user is an action (a
user that can no longer finish in time is skipped: it is marked handled and not flown
to), the reward is the number of users satisfied so far (eq. (14)),
zero-initialised tables, constant epsilon, and in double Q the greedy action of the
*other* table is taken; ties go to a random one (the paper does not say). Every
unhandled user being an action, one hash probe (the state's Zobrist key -> row) finds
all of a state's Q-values. (It replaced sparse (state, action) tables, with bit-identical
results on 1200 seeded runs, 4x faster.)

A row is handed out, zeroed, on a state's first visit: Q^A(s, .) then (double Q) Q^B(s, .),
one value per unhandled user in ascending order, i.e. per candidate of `tabular`. And
the loop is written out in one function: in numba each call of a helper that takes an
array costs two atomic reference-count updates, a fifth of the run time here.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from planner.solvers.env import DEADLINE_SLACK_S, random_keys, turn_done
from planner.solvers.tabular import _TIE


@njit(cache=True)
def learn_literal(travel: np.ndarray, service: np.ndarray, deadline: np.ndarray,
                  episodes: int, two_tables: bool, alpha: float, gamma: float,
                  epsilon: float, seed: int, max_states: int):
    """Train; return (order, best_episode_count, qa_trace, qb_trace, return_trace).

    `max_states` bounds the states given a row (episodes * U + 1 always suffices).
    """
    return learn_literal_controlled(travel, service, deadline, episodes, two_tables, alpha,
                                    gamma, epsilon, seed, max_states, np.zeros(2, np.int64),
                                    np.zeros((1, 1)), np.inf, None, 0.0)


@njit(cache=True, nogil=True)
def learn_literal_controlled(travel: np.ndarray, service: np.ndarray, deadline: np.ndarray,
                             episodes: int, two_tables: bool, alpha: float, gamma: float,
                             epsilon: float, seed: int, max_states: int, control: np.ndarray,
                             energy: np.ndarray, ebud: float, nodes: np.ndarray | None,
                             half: float):
    """`learn_literal` that another thread can watch and stop through `control` (int64, 2).

    Before each episode it writes the episodes done to control[1], and returns at once,
    with an empty order and best count -1, when control[0] is non-zero.
    With a budget (`ebud` < inf: the budget plus slack, Wh; `energy` the (U+1, U+1)
    matrix, else a dummy never read), a user is also skipped when serving it would leave
    too little energy to end the mission from it: the paper's "cannot finish in time"
    skip, with energy as a second resource (states, actions and rewards unchanged).
    With the turn term (`nodes` the (U+1, 2) positions, `half` = turn_s / 2; None: none,
    and numba compiles the branch away) each leg is timed as the timeline flies it, with
    the turn at the position it leaves (`env.turn_done`); the key stays the handled set.
    """
    u = service.shape[0]
    has = ebud < np.inf
    user_z = random_keys(u, seed * 3 + 1)
    np.random.seed(seed)

    w = 2 if two_tables else 1
    q = np.empty((max(max_states, 1) + 1) * w * u)  # rows, one after another
    q[:2 * w * u] = 0.0  # row 0: all zero, read for states never trained; then s0's row
    root = w * u  # offset of the initial state's row
    used = 2 * w * u
    n_states = 1
    size = 1024  # hash table: a power of two above 1.5 * max_states
    while 2 * size <= 3 * max_states:
        size *= 2
    mask = size - 1
    table = np.zeros(2 * size, np.int64)  # (state key, row offset); offset 0: free slot
    table[1] = root  # key 0 (nothing handled) sits in slot 0

    cand = np.empty(u, np.int64)  # unhandled users, ascending
    episode_actions = np.empty(u, np.int64)
    best_count = -1
    qa_hist = np.zeros(episodes)
    qb_hist = np.zeros(episodes)
    ret_hist = np.zeros(episodes)
    n_act = 0

    for ep in range(episodes + 1):
        control[1] = ep
        if control[0] != 0:  # stopped: the caller discards the result
            return episode_actions[:0].copy(), -1, qa_hist, qb_hist, ret_hist
        rollout = ep == episodes  # a last, purely greedy pass over the learned tables
        for j in range(u):
            cand[j] = j
        n, t, pos, skey, base, count, n_act = u, 0.0, 0, 0, root, 0, 0
        before = 0  # the node before `pos` (read only with the turn term)
        spent = 0.0  # energy (Wh; stays 0 without a budget)
        while n > 0:
            update_a = (not two_tables) or np.random.random() < 0.5
            if not rollout and np.random.random() < epsilon:
                pick = np.random.randint(0, n)
            else:
                # Algorithm 1 acts greedily on the table that is *not* being updated, the
                # rollout on the sum; ties go to a random one (`tabular._argmax`)
                both = two_tables and rollout
                off = base + n if two_tables and not rollout and update_a else base
                best = -np.inf
                pick = 0
                ties = 0
                for k in range(n):
                    v = q[off + k] + q[off + n + k] if both else q[off + k]
                    if v > best + _TIE:
                        best, pick, ties = v, k, 1
                    elif v >= best - _TIE:
                        ties += 1
                        if np.random.random() * ties < 1.0:
                            pick = k
            a = cand[pick]
            # transition: serve a if it finishes in time (and within the budget), else
            # skip it
            done = turn_done(t, before, pos, a, travel, service, nodes, half)
            nkey = skey ^ user_z[a]
            fits = done <= deadline[a] + DEADLINE_SLACK_S
            if has and fits:
                fits = spent + energy[pos, a + 1] + energy[a + 1, 0] <= ebud
            if fits:
                if has:
                    spent += energy[pos, a + 1]
                t, before, pos = done, pos, a + 1
                count += 1
                episode_actions[n_act] = a
                n_act += 1
            r = float(count)
            for k in range(pick, n - 1):
                cand[k] = cand[k + 1]
            n2 = n - 1
            nbase = 0  # the next state's row (row 0 if terminal or never trained)
            if n2 > 0:
                i = nkey & mask
                while table[2 * i + 1] != 0 and table[2 * i] != nkey:
                    i = (i + 1) & mask
                if table[2 * i + 1] != 0:
                    nbase = table[2 * i + 1]
                elif not rollout:
                    if n_states == max_states:  # (then the rows fit in q, too)
                        raise RuntimeError("Q-table capacity exceeded")
                    n_states += 1
                    table[2 * i], table[2 * i + 1] = nkey, used
                    nbase = used
                    used += w * n2
                    for j in range(nbase, used):
                        q[j] = 0.0
            if not rollout:
                target = r
                if n2 > 0:
                    # the updated table selects a*, the other evaluates it (eqs. (16)-(17))
                    sel = nbase if update_a else nbase + n2
                    best = -np.inf
                    k = 0
                    for kk in range(n2):
                        if q[sel + kk] > best + _TIE:
                            best, k = q[sel + kk], kk
                    if two_tables:
                        target = r + gamma * q[(nbase + n2 if update_a else nbase) + k]
                    else:
                        target = r + gamma * q[nbase + k]
                j = (base if update_a else base + n) + pick
                q[j] = (1.0 - alpha) * q[j] + alpha * target
            skey, base, n = nkey, nbase, n2
        if rollout:
            break
        ret_hist[ep] = count
        best_count = max(best_count, count)
        # convergence trace: the greedy value at the initial state in each table
        if u > 0:
            qa_hist[ep] = q[root:root + u].max()
            if two_tables:
                qb_hist[ep] = q[root + u:root + 2 * u].max()

    return episode_actions[:n_act].copy(), best_count, qa_hist, qb_hist, ret_hist
