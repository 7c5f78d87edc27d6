"""One entry point for every solver: problem in, ordered list of served users out.

The compiled kernels never run on the main thread. There, Ctrl-C runs Python's SIGINT
handler at the next Python step, and a kernel's return value is turned into Python
objects by numba code that calls back into Python (`_numba_unpickle`) and does not check
for errors: a KeyboardInterrupt raised there leaves holes in the returned tuple, and
unpacking it segfaults. So `solve` hands the work to a helper thread (signal handlers
only ever run on the main thread), waits for it, and on Ctrl-C asks the kernel to stop
through a shared control array, which it reads once per episode (or per few thousand
search nodes). The same array carries the work done, which `report_progress` passes on.
A time limit uses the same array: a timer thread sets the stop request, and the
heuristic, which reads it once per iteration, returns its best order so far.
"""

from __future__ import annotations

import contextlib
import dataclasses
import queue
import threading
import time
from collections.abc import Callable, Iterator
from contextvars import ContextVar
from dataclasses import dataclass, field
from typing import Any, Literal, TypeVar

import numpy as np

from planner.solvers.exact import exact_order
from planner.solvers.heuristic import (
    candidate_users,
    default_iterations,
    heuristic_order,
    nearest_users,
)
from planner.solvers.learners import LearnerConfig, run_learner
from planner.solvers.random_order import random_order
from planner.solvers.windows import exact_window_order, window_heuristic_order
from planner.timing import Problem, skip_unsatisfiable

ALGORITHMS: dict[str, str] = {
    "double-q": "double Q-learning, our default (Markov state, masking, optimism, best episode)",
    "double-q-paper": "double Q-learning as the paper writes it (Algorithm 1, Table I); of its "
    "state s = [w, v, t^S, t^F] the Q tables key on w only (the set of users served or "
    "skipped), not on position or time",
    "q-learning": "single-table Q-learning with the same states, actions and rewards as double-q",
    "q-learning-paper": "single-table Q-learning with the paper's rewards and, like "
    "double-q-paper, only w of its state s = [w, v, t^S, t^F]",
    "random": "the paper's random order (unsatisfiable users skipped; reproduce-paper also "
    "shows random-all, which flies to every user, as a paper-only baseline)",
    "exact": "the true optimum by branch and bound over (served set, last user) (U <= 24)",
    "heuristic": "cheapest insertion, then ruin and recreate over candidate lists (any U)",
}

# The solvers that take priorities, release times and a mission time limit (issue 23;
# `Problem.orienteering`); the others refuse such a problem.
ORIENTEERING_ALGORITHMS = ("exact", "heuristic", "random")

# Above this many users, double-q starts from the heuristic's order (its incumbent) and
# learns on the candidate users only (the order's users and their nearest neighbours,
# at most SUBPROBLEM_USERS): a learner's episode costs O(U^2), the heuristic's O(U K).
LARGE_USERS = 100
SUBPROBLEM_USERS = 60


def default_episodes(algorithm: str, n_users: int) -> int:
    """Episodes when the scenario does not say: enough for the benchmark targets."""
    if algorithm.endswith("-paper"):
        return 1000  # the paper's iterations to convergence at U = 20 (fig. 6)
    return min(6000, max(500, 300 * n_users))  # 6000 at U = 20: ~0.3 s per plan


def default_epsilon(algorithm: str) -> float:
    """Exploration rate when the scenario does not say.

    Table I's 0.5 for the paper's variants (constant). Ours starts lower and decays to 0:
    its optimistic initial values already make the greedy policy explore, and a high
    epsilon mostly wastes episodes (0.5 costs about 0.5 % of the optimum in the bench).
    """
    return 0.5 if algorithm.endswith("-paper") else 0.1


@dataclass(frozen=True)
class Solution:
    """A service order (user indices; every user in it finishes in time) and how it came."""

    order: tuple[int, ...]
    algorithm: str
    seed: int
    episodes: int | None
    elapsed_s: float
    qa_trace: np.ndarray | None = None
    qb_trace: np.ndarray | None = None
    return_trace: np.ndarray | None = None
    # what really ran, in words ("heuristic (1000 iterations)", "double-q on ... users")
    method: str = ""
    stopped_by_time_limit: bool = False


@dataclass(frozen=True)
class SolverProgress:
    """A report from a running solve: `done` of `total` (0: not known in advance) `unit`."""

    algorithm: str
    phase: Literal["start", "running", "end"]
    done: int
    total: int
    unit: str  # "episodes" (learners), "nodes" (exact search), "iterations" (heuristic)


ProgressCallback = Callable[[SolverProgress], None]

_REPORT: ContextVar[ProgressCallback | None] = ContextVar("planner_solver_progress",
                                                          default=None)
_POLL_S = 0.1  # how often a waiting main thread reports progress
_STOP_WAIT_S = 2.0  # how long Ctrl-C waits for the kernel to stop before giving up on it
T = TypeVar("T")


@contextlib.contextmanager
def report_progress(callback: ProgressCallback) -> Iterator[None]:
    """Within the block, every `solve` on this thread reports to `callback`.

    A start, then about ten reports a second while it runs, then an end (not after an
    error or Ctrl-C). The callback runs on the caller's thread; what it raises stops the
    solve and propagates.
    """
    token = _REPORT.set(callback)
    try:
        yield
    finally:
        _REPORT.reset(token)


@dataclass
class _Job:
    work: Callable[[], Any]
    done: threading.Event = field(default_factory=threading.Event)
    result: Any = None
    error: BaseException | None = None


class _Helper:
    """One daemon thread that runs the main thread's kernels, one job at a time."""

    def __init__(self) -> None:
        self.jobs: queue.SimpleQueue[_Job] = queue.SimpleQueue()
        self.thread: threading.Thread | None = None

    def submit(self, work: Callable[[], Any]) -> _Job:
        if self.thread is None or not self.thread.is_alive():  # first use, or forked
            self.jobs = queue.SimpleQueue()
            self.thread = threading.Thread(target=self._serve, name="planner-solver",
                                           daemon=True)
            self.thread.start()
        job = _Job(work)
        self.jobs.put(job)
        return job

    def _serve(self) -> None:
        jobs = self.jobs
        while True:
            job = jobs.get()
            try:
                job.result = job.work()
            except BaseException as exc:  # handed to the waiting thread
                job.error = exc
            finally:
                job.done.set()


_HELPER = _Helper()


_TIME_UP = 2  # control[0] when the time limit (not Ctrl-C) asked the kernel to stop


def _watched(work: Callable[[np.ndarray], T], algorithm: str, total: int, unit: str,
             time_limit_s: float | None = None) -> tuple[T, bool]:
    """Run `work(control)` off the main thread; report progress; stop it on Ctrl-C.

    With `time_limit_s`, a timer asks the kernel to stop after that many seconds (only
    the heuristic then returns a usable result). Returns (result, the timer fired).
    """
    control = np.zeros(2, np.int64)  # [stop request, work done]: see the kernels
    timer = None
    if time_limit_s is not None:
        timer = threading.Timer(time_limit_s, control.__setitem__, (0, _TIME_UP))
        timer.daemon = True
        timer.start()
    try:
        result = _run_watched(work, control, algorithm, total, unit)
    finally:
        if timer is not None:
            timer.cancel()
    return result, int(control[0]) == _TIME_UP


def _run_watched(work: Callable[[np.ndarray], T], control: np.ndarray, algorithm: str,
                 total: int, unit: str) -> T:
    if threading.current_thread() is not threading.main_thread():
        return work(control)  # no signal handler can run on this thread
    report = _REPORT.get()

    def note(phase: Literal["start", "running", "end"], done: int) -> None:
        if report is not None:
            report(SolverProgress(algorithm, phase, done, total, unit))

    job = _HELPER.submit(lambda: work(control))
    try:
        note("start", 0)
        while not job.done.wait(_POLL_S):
            note("running", int(control[1]))
    except BaseException:  # Ctrl-C (or the callback failed): stop the kernel, then go
        control[0] = 1
        job.done.wait(_STOP_WAIT_S)
        raise
    if job.error is not None:
        raise job.error
    note("end", total or int(control[1]))
    return job.result


def solve(
    problem: Problem,
    algorithm: str = "double-q",
    *,
    seed: int = 0,
    episodes: int | None = None,
    alpha: float = 0.5,
    gamma: float = 0.8,
    epsilon: float | None = None,
    time_limit_s: float | None = None,
) -> Solution:
    """Plan a service order. Deterministic for a given seed. Raises ValueError on bad names.

    For the heuristic, `episodes` is its number of ruin-and-recreate iterations.
    `time_limit_s` bounds the heuristic's search (it returns its best order so far; the
    result then depends on the machine's speed), also within double-q above
    LARGE_USERS users; the learners and the exact search ignore it.
    """
    if algorithm not in ALGORITHMS:
        raise ValueError(f"unknown algorithm {algorithm!r}; choose one of {', '.join(ALGORITHMS)}")
    if time_limit_s is not None and not time_limit_s > 0:
        raise ValueError(f"time_limit_s must be positive, got {time_limit_s!r}")
    if problem.orienteering and algorithm not in ORIENTEERING_ALGORITHMS:
        raise ValueError(f"{algorithm} does not take priorities, release times or a mission "
                         f"time limit; use {', '.join(ORIENTEERING_ALGORITHMS)}")
    if problem.orienteering and problem.energy_bound:
        raise ValueError("priorities, release times or a mission time limit cannot yet be "
                         "combined with an energy budget")
    t0 = time.perf_counter()
    if problem.orienteering and algorithm != "random":
        return _solve_orienteering(problem, algorithm, seed, episodes, time_limit_s, t0)
    if algorithm == "exact":
        turns = _turn_args(problem)
        if turns and problem.energy_bound:
            turns["hover_w"] = problem.hover_w
        order, _ = _watched(lambda c: exact_order(problem.travel_s, problem.service_s,
                                                  problem.deadline_s, c,
                                                  **_energy_args(problem), **turns),
                            algorithm, 0, "nodes")
        if problem.energy_bound or turns:
            order = skip_unsatisfiable(problem, order)  # keeps all of it: a check
        return Solution(order, algorithm, seed, None, time.perf_counter() - t0,
                        method="exact")
    if algorithm == "heuristic" or (algorithm == "double-q"
                                    and problem.n_users > LARGE_USERS):
        return _solve_large(problem, algorithm, seed, episodes, alpha, gamma, epsilon,
                            time_limit_s, t0)
    if algorithm == "random":  # plain numpy, nothing to watch: only a start and an end
        note = _REPORT.get()
        if note is not None:
            note(SolverProgress(algorithm, "start", 0, 1, "orders"))
        order = random_order(problem, seed)
        if note is not None:
            note(SolverProgress(algorithm, "end", 1, 1, "orders"))
        return Solution(order, algorithm, seed, None, time.perf_counter() - t0,
                        method="random")
    n_ep = episodes or default_episodes(algorithm, problem.n_users)
    cfg = LearnerConfig(
        episodes=n_ep,
        alpha=alpha,
        gamma=gamma,
        epsilon=default_epsilon(algorithm) if epsilon is None else epsilon,
        two_tables=algorithm.startswith("double-q"),
        literal=algorithm.endswith("-paper"),
    )
    res, _ = _watched(lambda c: run_learner(problem, cfg, seed, c), algorithm, n_ep,
                      "episodes")
    order = skip_unsatisfiable(problem, res.order)
    return Solution(
        order,
        algorithm,
        seed,
        n_ep,
        time.perf_counter() - t0,
        res.qa_trace,
        res.qb_trace,
        res.return_trace,
        method=f"{algorithm} ({n_ep} episodes)",
    )


def _solve_orienteering(problem: Problem, algorithm: str, seed: int, episodes: int | None,
                        time_limit_s: float | None, t0: float) -> Solution:
    """The exact programme or the heuristic of `windows` (priorities, release times, a
    mission time limit)."""
    assert problem.priority is not None and problem.release_s is not None
    assert problem.end_s is not None
    args = (problem.travel_s, problem.service_s, problem.deadline_s, problem.release_s,
            problem.priority, problem.end_s, problem.mission_time_limit_s)
    turn = _turn_args(problem)
    if algorithm == "exact":
        order, _ = _watched(lambda c: exact_window_order(*args, c, **turn), algorithm, 0,
                            "sets")
        return Solution(skip_unsatisfiable(problem, order), algorithm, seed, None,
                        time.perf_counter() - t0, method="exact (dynamic programme)")
    its = episodes or default_iterations(problem.n_users)
    order, timed_out = _watched(lambda c: window_heuristic_order(*args, seed, its, c,
                                                                 **turn),
                                "heuristic", its, "iterations", time_limit_s)
    note = ", stopped by the time limit" if timed_out else ""
    return Solution(skip_unsatisfiable(problem, order), algorithm, seed, its,
                    time.perf_counter() - t0, method=f"heuristic ({its} iterations{note})",
                    stopped_by_time_limit=timed_out)


def _turn_args(problem: Problem) -> dict[str, Any]:
    """The turn keywords of the exact and heuristic solvers: none without a turn term
    (their paths without it then run exactly as before it existed)."""
    if problem.turn_s == 0.0 or problem.nodes_en_m is None:
        return {}
    return {"nodes": problem.nodes_en_m, "turn_s": problem.turn_s}


def _energy_args(problem: Problem) -> dict[str, Any]:
    """The energy keywords of the exact and heuristic solvers: none without a budget
    (their paths without energy then run exactly as before it existed)."""
    if not problem.energy_bound:
        return {}
    return {"energy": problem.energy_wh, "budget_wh": problem.energy_budget_wh}


def sub_problem(problem: Problem, users: np.ndarray) -> Problem:
    """`problem` restricted to `users` (sorted indices), with their energy terms."""
    keep = np.concatenate(([0], users + 1))
    energy = None if problem.energy_wh is None else problem.energy_wh[np.ix_(keep, keep)]
    assert problem.priority is not None and problem.release_s is not None
    assert problem.end_s is not None
    return dataclasses.replace(problem, ids=tuple(problem.ids[i] for i in users),
                               travel_s=problem.travel_s[np.ix_(keep, keep)],
                               service_s=problem.service_s[users],
                               deadline_s=problem.deadline_s[users], energy_wh=energy,
                               priority=problem.priority[users],
                               release_s=problem.release_s[users],
                               end_s=problem.end_s[keep],
                               nodes_en_m=None if problem.nodes_en_m is None
                               else problem.nodes_en_m[keep],
                               hover_w=None if problem.hover_w is None
                               else problem.hover_w[keep])


def _solve_large(problem: Problem, algorithm: str, seed: int, episodes: int | None,
                 alpha: float, gamma: float, epsilon: float | None,
                 time_limit_s: float | None, t0: float) -> Solution:
    """The heuristic; for double-q, then the learner on the candidate users.

    double-q keeps the learner's order only when it serves more users than the
    heuristic's (its incumbent), so it is never worse than the heuristic.
    """
    its = episodes if algorithm == "heuristic" and episodes else default_iterations(
        problem.n_users)
    nbr = nearest_users(problem.travel_s, None)
    energy = _energy_args(problem)
    turns = _turn_args(problem)
    order, timed_out = _watched(
        lambda c: heuristic_order(problem.travel_s, problem.service_s, problem.deadline_s,
                                  seed, its, c, nbr, **energy, **turns),
        "heuristic", its, "iterations", time_limit_s)
    order = skip_unsatisfiable(problem, order)
    method = f"heuristic ({its} iterations{', stopped by the time limit' if timed_out else ''})"
    if algorithm == "heuristic":
        return Solution(order, algorithm, seed, its, time.perf_counter() - t0,
                        method=method, stopped_by_time_limit=timed_out)
    sub = candidate_users(problem.travel_s, problem.service_s, problem.deadline_s, order,
                          nbr, SUBPROBLEM_USERS, **energy)
    learned = solve(sub_problem(problem, sub), algorithm, seed=seed, episodes=episodes, alpha=alpha,
                    gamma=gamma, epsilon=epsilon)
    learned_order = skip_unsatisfiable(problem, tuple(int(sub[i]) for i in learned.order))
    method += (f", then double-q on {len(sub)} candidate users ({learned.episodes} "
               "episodes): ")
    if len(learned_order) > len(order):
        order, method = learned_order, method + "its order kept"
    else:
        method += "the heuristic's order kept"
    return Solution(order, algorithm, seed, learned.episodes, time.perf_counter() - t0,
                    method=method, stopped_by_time_limit=timed_out)


# The kernels each solver enters (those call the rest, compiled and cached with them).
ENTRY_KERNELS: dict[str, tuple[str, ...]] = {
    "double-q": ("tabular.learn",), "q-learning": ("tabular.learn",),
    "double-q-paper": ("literal.learn_literal",), "q-learning-paper": ("literal.learn_literal",),
    "exact": ("exact._search",), "heuristic": ("heuristic.search",), "random": (),
}


def uncompiled_kernels(names: tuple[str, ...]) -> int:
    """How many of the numba kernels `names` ('module.function' under planner.solvers)
    have no valid compiled copy in numba's cache (beside the sources, or
    NUMBA_CACHE_DIR): the first run after an install or an update compiles them, which
    takes up to a minute on 2 cores. 0 when it cannot tell (numba's cache is its own)."""
    import importlib

    from planner.solvers.kernel_cache import uncompiled

    kernels = []
    for name in names:
        module, _, func = name.partition(".")
        kernels.append(getattr(importlib.import_module(f"planner.solvers.{module}"), func))
    return uncompiled(kernels)
