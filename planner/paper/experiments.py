"""The paper's experiments (section IV, figs. 2-8) as pure computation.

A *setting* is one point of the paper's simulation (users, endurance time, aerial users,
UAV speed; disc of 200 m, Table I, paper timing d / c_U). Run k of a setting draws its
scenario from a seed that depends only on the setting and k, so every algorithm sees the
same scenario (paired comparison) and a setting shared by several figures (U = 20,
T = 50 s, 10 aerial users, 50 m/s) is computed once and gives the same value in all.

Work is cut into *chunks* (a setting, a solver variant, a range of runs) on a fixed grid,
so an interrupted reproduction resumes chunk by chunk. `evaluate_chunk` is what a worker
process runs; `ResultStore` gathers chunk results and the `*_rows`, `gains`,
`optimality`, `convergence_table` functions turn them into the figures' tables. Nothing
here touches disk: `planner.cli.reproduce` does.

The paper's random baseline is read two ways, both curves of figs. 2-5: `random` skips
users that can no longer finish (as every solver does), `random-all` flies to every user
in a random order, late ones included (eq. (13) literally). `random-all` is a paper-only
baseline (`PAPER_ONLY`), not a planning algorithm; like every curve, its satisfied users
are counted by `planner.timing.satisfied_count` on the order it flies.
"""

from __future__ import annotations

import hashlib
import math
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from planner.examples import paper_scenario
from planner.scenario import Scenario
from planner.solvers import default_episodes, solve
from planner.solvers.random_order import random_order_all
from planner.timing import Problem, build_problem, satisfied_count

#: The curves of figs. 2-5, in legend order.
CURVES: tuple[str, ...] = ("random", "random-all", "q-learning-paper", "double-q-paper",
                           "double-q", "exact")

#: Baselines that only the experiments run (not in `planner.solvers.ALGORITHMS`): the
#: order each flies, from (problem, seed). `random-all` flies to late users too, which no
#: mission plan should, so plan-mission does not offer it.
PAPER_ONLY = {"random-all": random_order_all}

#: The two readings of the paper's random baseline, skipping first.
RANDOM_BASELINES: tuple[str, ...] = ("random", "random-all")

LABELS: dict[str, str] = {
    "random": "random (skips late users)",
    "random-all": "random, flies to all (eq. (13))",
    "q-learning-paper": "Q-learning (paper)",
    "double-q-paper": "double Q (paper, literal)",
    "double-q": "double Q (ours)",
    "exact": "exact optimum",
}

#: The paper's "up to" gains of double Q over (random, Q-learning), figs. 3-5. The paper
#: does not say whether its random order skips late users: its random claim is set beside
#: both readings (`paper_gain`).
PAPER_GAINS: dict[int, dict[str, float]] = {
    3: {"random": 0.194, "q-learning-paper": 0.141},
    4: {"random": 0.201, "q-learning-paper": 0.067},
    5: {"random": 0.221, "q-learning-paper": 0.078},
}

#: The paper's iterations to converge against the number of users (figs. 6, 7).
PAPER_CONVERGENCE: dict[int, int] = {5: 100, 10: 500, 15: 600, 20: 1000}

#: Episodes of the paper-literal double Q in the convergence figures (6, 7): three times
#: the paper's 1000, so that "converged by episode 1000" can be checked, not assumed.
CONVERGENCE_EPISODES_PAPER = 3000

#: Relative tolerance of "converged": the mean trace stays within 1 % of its last value.
CONVERGENCE_TOL = 0.01

#: Traces kept for figs. 6-7 (max_a Q^A(s0, a), max_a Q^B(s0, a), satisfied users in the
#: training episode), each as a sum and a sum of squares over a chunk's runs.
TRACES: tuple[str, ...] = ("qa", "qb", "ret")
TRACE_SUMS: tuple[str, ...] = ("qa", "qa2", "qb", "qb2", "ret", "ret2")

#: At most this many trace samples are kept per run (every `stride`-th episode).
TRACE_POINTS = 500

#: The run whose own traces are kept besides the sums (fig. 6's single-run curves): the
#: mean over runs makes Q^A and Q^B equal by symmetry, the paper shows one run.
SINGLE_RUN = 0

_TRACED_SUFFIX = "+traces"

FigureKind = Literal["sweep", "convergence", "trajectory"]


# --------------------------------------------------------------------------- settings


@dataclass(frozen=True)
class Setting:
    """One simulated configuration: U users (n_aerial of them aerial), T_i, c_U."""

    n_users: int = 20
    endurance_s: float = 50.0
    n_aerial: int = 10
    speed_m_s: float = 50.0

    def __post_init__(self) -> None:
        if self.n_users < 1:
            raise ValueError("n_users must be >= 1")
        if not 0 <= self.n_aerial <= self.n_users:
            raise ValueError("n_aerial must be between 0 and n_users")
        if self.endurance_s <= 0:
            raise ValueError("endurance_s must be > 0")
        if self.speed_m_s <= 0:
            raise ValueError("speed_m_s must be > 0")

    @property
    def key(self) -> str:
        """Canonical name, e.g. 'U20-T50-A10-v50' (cache key and seed source)."""
        return (f"U{self.n_users}-T{self.endurance_s:g}-A{self.n_aerial}"
                f"-v{self.speed_m_s:g}")

    def seed(self, run: int) -> int:
        """Deterministic scenario (and solver) seed of run `run`: a hash of (key, run)."""
        digest = hashlib.blake2b(f"{self.key}/{run}".encode(), digest_size=8).digest()
        return int.from_bytes(digest, "little") % (2**31 - 1)

    def scenario(self, run: int) -> Scenario:
        """The scenario of run `run` (paper setting: disc r = 200 m, Table I)."""
        return paper_scenario(self.n_users, self.seed(run), endurance_s=self.endurance_s,
                              n_aerial=self.n_aerial, speed_m_s=self.speed_m_s)

    def problem(self, run: int) -> Problem:
        """The solver input of run `run`, with the paper's timing d / c_U."""
        return build_problem(self.scenario(run), "paper")


def base_setting(n_users: int = 20, **changes: Any) -> Setting:
    """The paper's default point (half aerial, T = 50 s, 50 m/s) with some changes."""
    values: dict[str, Any] = {"n_users": n_users, "n_aerial": n_users // 2} | changes
    return Setting(**values)


# --------------------------------------------------------------------------- variants


@dataclass(frozen=True)
class Variant:
    """A solver as run in the experiments: algorithm, episodes (None: its default)."""

    algorithm: str
    episodes: int | None = None
    traces: bool = False  # keep the Q^A / Q^B convergence traces (figs. 6, 7)

    @property
    def key(self) -> str:
        """Cache key: 'double-q-paper', 'double-q-paper@3000', 'double-q+traces'."""
        k = self.algorithm if self.episodes is None else f"{self.algorithm}@{self.episodes}"
        return k + _TRACED_SUFFIX if self.traces else k

    @property
    def plain(self) -> Variant:
        """The same solver without traces (its runs give identical satisfied counts)."""
        return Variant(self.algorithm, self.episodes)

    def episodes_for(self, setting: Setting) -> int | None:
        """Training episodes at a setting (None for the random orders and exact)."""
        if self.algorithm in ("random", "exact", *PAPER_ONLY):
            return None
        return self.episodes or default_episodes(self.algorithm, setting.n_users)

    @property
    def chunk_runs(self) -> int:
        """Runs per chunk (fixed grid: a chunk is runs [j C, (j + 1) C)); ~1-5 s each."""
        if self.algorithm in RANDOM_BASELINES:
            return 1000
        if self.algorithm in ("exact", "double-q"):
            return 10
        return 50 if (self.episodes or 1000) > 1000 else 100


SWEEP_VARIANTS: tuple[Variant, ...] = tuple(Variant(a) for a in CURVES)
CONVERGENCE_VARIANTS: tuple[Variant, ...] = (
    Variant("double-q-paper", CONVERGENCE_EPISODES_PAPER, traces=True),
    Variant("double-q", None, traces=True),
)
EXAMPLE_VARIANTS: tuple[str, ...] = ("double-q-paper", "double-q", "exact")


# --------------------------------------------------------------------------- figures


@dataclass(frozen=True)
class Figure:
    """One figure of the paper: its points (x, setting) and the variants run at each."""

    number: int
    kind: FigureKind
    title: str
    x_name: str
    x_label: str
    points: tuple[tuple[float, Setting], ...]
    variants: tuple[Variant, ...]
    paper_claim: str = ""


def _figures() -> dict[int, Figure]:
    users = (5, 10, 15, 20)
    return {
        2: Figure(2, "sweep", "Satisfied users vs endurance time", "endurance_s",
                  "endurance time T_i (s)",
                  tuple((float(t), base_setting(endurance_s=float(t)))
                        for t in range(10, 101, 10)),
                  SWEEP_VARIANTS, "all algorithms reach 20 at T = 100 s"),
        3: Figure(3, "sweep", "Satisfied users vs number of users (T = 50 s)", "n_users",
                  "number of users U",
                  tuple((float(u), base_setting(u)) for u in users),
                  SWEEP_VARIANTS, "up to 19.4 % over random, 14.1 % over Q-learning"),
        4: Figure(4, "sweep", "Satisfied users vs number of aerial users (U = 20)", "n_aerial",
                  "number of aerial users U_A",
                  tuple((float(a), base_setting(n_aerial=a)) for a in range(0, 21, 5)),
                  SWEEP_VARIANTS, "up to 20.1 % over random, 6.7 % over Q-learning; "
                  "more aerial users -> more satisfied"),
        5: Figure(5, "sweep", "Satisfied users vs UAV speed (U = 20)", "speed_m_s",
                  "UAV speed c_U (m/s)",
                  tuple((float(v), base_setting(speed_m_s=float(v)))
                        for v in range(10, 61, 10)),
                  SWEEP_VARIANTS, "up to 22.1 % over random, 7.8 % over Q-learning"),
        6: Figure(6, "convergence", "Convergence of Q^A and Q^B (U = 20)", "n_users",
                  "episode", ((20.0, base_setting(20)),), CONVERGENCE_VARIANTS,
                  "converges in 1000 iterations; Q^A and Q^B meet"),
        7: Figure(7, "convergence", "Convergence vs number of users", "n_users",
                  "episode", tuple((float(u), base_setting(u)) for u in users),
                  CONVERGENCE_VARIANTS, "100, 500, 600, 1000 iterations for U = 5..20"),
        8: Figure(8, "trajectory", "Example trajectory (U = 20, T = 50 s)", "run", "x (m)",
                  ((0.0, base_setting(20)),), (), "more aerial than ground users served"),
    }


FIGURES: dict[int, Figure] = _figures()


# --------------------------------------------------------------------------- evaluation


@dataclass(frozen=True)
class Task:
    """Runs [first, stop) of one variant at one setting: what a worker computes."""

    setting: Setting
    variant: Variant
    first: int
    stop: int

    @property
    def n_runs(self) -> int:
        return self.stop - self.first


@dataclass(frozen=True)
class ChunkResult:
    """Per-run satisfied counts and solve times of a task; trace sums when asked."""

    setting_key: str
    variant_key: str
    first: int
    satisfied: tuple[int, ...]
    elapsed_s: tuple[float, ...]
    trace_episodes: tuple[int, ...] = ()  # 1-based episode of each trace sample
    trace_sums: dict[str, tuple[float, ...]] = field(default_factory=dict)
    # the traces of run SINGLE_RUN alone (keys of TRACES), when it is in this chunk
    single_run: dict[str, tuple[float, ...]] = field(default_factory=dict)

    @property
    def stop(self) -> int:
        return self.first + len(self.satisfied)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (one line of the resume cache)."""
        d: dict[str, Any] = {"setting": self.setting_key, "variant": self.variant_key,
                             "first": self.first, "satisfied": list(self.satisfied),
                             "elapsed_s": [round(t, 6) for t in self.elapsed_s]}
        if self.trace_episodes:
            d["trace_episodes"] = list(self.trace_episodes)
            d["trace_sums"] = {k: list(v) for k, v in self.trace_sums.items()}
        if self.single_run:
            d["single_run"] = {k: list(v) for k, v in self.single_run.items()}
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> ChunkResult:
        """Inverse of `to_dict`; raises KeyError / TypeError / ValueError on a bad record.

        Checked as strictly as it is written (a cache line can be damaged on disk): run
        counts and episodes are non-negative integers, times and sums finite numbers.
        """
        if not isinstance(d, dict):
            raise TypeError("a record is a JSON object")
        sat = _naturals(d["satisfied"], "satisfied")
        el = _finite(d["elapsed_s"], "elapsed_s")
        if len(el) != len(sat) or any(t < 0.0 for t in el):
            raise ValueError("elapsed_s must be one time >= 0 per run of satisfied")
        eps = _naturals(d.get("trace_episodes", []), "trace_episodes")
        raw_sums = d.get("trace_sums", {})
        if not isinstance(raw_sums, dict):
            raise TypeError("trace_sums must be a JSON object")
        sums = {str(k): _finite(v, f"trace_sums.{k}") for k, v in raw_sums.items()}
        if any(len(v) != len(eps) for v in sums.values()):
            raise ValueError("trace sums do not match trace_episodes")
        raw_single = d.get("single_run", {})
        if not isinstance(raw_single, dict):
            raise TypeError("single_run must be a JSON object")
        single = {str(k): _finite(v, f"single_run.{k}") for k, v in raw_single.items()}
        if any(len(v) != len(eps) for v in single.values()):
            raise ValueError("single_run traces do not match trace_episodes")
        (first,) = _naturals([d["first"]], "first")
        setting, variant = d["setting"], d["variant"]
        if not (isinstance(setting, str) and isinstance(variant, str)):
            raise TypeError("setting and variant must be strings")
        return cls(setting, variant, first, sat, el, eps, sums, single)


def _naturals(values: Any, name: str) -> tuple[int, ...]:
    """A JSON list of integers >= 0 (not booleans) as a tuple; ValueError otherwise."""
    if not isinstance(values, list) or not all(
            isinstance(x, int) and not isinstance(x, bool) and x >= 0 for x in values):
        raise ValueError(f"{name} must be a list of integers >= 0")
    return tuple(values)


def _finite(values: Any, name: str) -> tuple[float, ...]:
    """A JSON list of finite numbers as a tuple of floats; ValueError otherwise."""
    if not isinstance(values, list) or not all(
            isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)
            for x in values):
        raise ValueError(f"{name} must be a list of finite numbers")
    return tuple(float(x) for x in values)


def trace_episodes(n_episodes: int) -> np.ndarray:
    """1-based episodes at which traces are sampled: every stride-th, and the last."""
    stride = max(1, math.ceil(n_episodes / TRACE_POINTS))
    eps = np.arange(stride, n_episodes + 1, stride)
    if eps.size == 0 or eps[-1] != n_episodes:
        eps = np.append(eps, n_episodes)
    return eps


def evaluate_chunk(task: Task) -> ChunkResult:
    """Solve every run of the task; satisfied users per run (and trace sums).

    Every order, a paper-only baseline's too, is counted by the same timeline
    (`satisfied_count`: users finishing by their deadline along the order flown).
    """
    v, s = task.variant, task.setting
    sat: list[int] = []
    elapsed: list[float] = []
    n_ep = v.episodes_for(s)
    eps = trace_episodes(n_ep) if v.traces and n_ep else np.empty(0, np.int64)
    sums = {name: np.zeros(eps.size) for name in TRACE_SUMS} if eps.size else {}
    single: dict[str, tuple[float, ...]] = {}
    for run in range(task.first, task.stop):
        problem = s.problem(run)
        t0 = time.perf_counter()
        if v.algorithm in PAPER_ONLY:
            order = PAPER_ONLY[v.algorithm](problem, s.seed(run))
            traces = {}
        else:
            sol = solve(problem, v.algorithm, seed=s.seed(run), episodes=v.episodes)
            order = sol.order
            traces = {"qa": sol.qa_trace, "qb": sol.qb_trace, "ret": sol.return_trace}
        elapsed.append(time.perf_counter() - t0)
        sat.append(satisfied_count(problem, order))
        if sums:
            for name in TRACES:
                tr = traces.get(name)
                if tr is None:
                    raise ValueError(f"{v.algorithm} gives no {name} trace")
                x = np.asarray(tr, float)[eps - 1]
                sums[name] += x
                sums[name + "2"] += x * x
                if run == SINGLE_RUN:
                    single[name] = tuple(float(y) for y in x)
    return ChunkResult(s.key, v.key, task.first, tuple(sat), tuple(elapsed),
                       tuple(int(e) for e in eps),
                       {k: tuple(float(x) for x in a) for k, a in sums.items()}, single)


# --------------------------------------------------------------------------- planning


@dataclass(frozen=True)
class RunBudget:
    """Runs per point: `runs` for all, fewer for the two expensive solvers if asked."""

    runs: int = 5000
    runs_exact: int | None = None
    runs_ours: int | None = None

    def __post_init__(self) -> None:
        if self.runs < 1:
            raise ValueError("runs must be >= 1")
        for name in ("runs_exact", "runs_ours"):
            n = getattr(self, name)
            if n is not None and n < 1:
                raise ValueError(f"{name} must be >= 1")

    def for_variant(self, variant: Variant) -> int:
        """Runs of a variant per point (never more than `runs`)."""
        cap = {"exact": self.runs_exact, "double-q": self.runs_ours}.get(variant.algorithm)
        return self.runs if cap is None else min(cap, self.runs)


def required(figures: Iterable[int], budget: RunBudget) -> dict[tuple[Setting, Variant], int]:
    """(setting, variant) -> runs needed by the selected figures (shared points merged)."""
    need: dict[tuple[Setting, Variant], int] = {}
    for num in figures:
        fig = FIGURES[num]
        for _, setting in fig.points:
            for v in fig.variants:
                key = (setting, v)
                need[key] = max(need.get(key, 0), budget.for_variant(v))
    for setting, v in list(need):  # the traced runs also give the plain variant's counts
        if v.traces and (setting, v.plain) in need:
            need[(setting, v)] = max(need[(setting, v)], need.pop((setting, v.plain)))
    return need


def _grid(n_runs: int, size: int) -> list[tuple[int, int]]:
    return [(a, min(a + size, n_runs)) for a in range(0, n_runs, size)]


def plan_tasks(need: dict[tuple[Setting, Variant], int], store: ResultStore) -> list[Task]:
    """Chunks still to compute; a chunk whose runs are all in `store` is skipped."""
    tasks: list[Task] = []
    for (setting, v), n in need.items():
        for a, b in _grid(n, v.chunk_runs):
            if not store.has(setting.key, v, a, b):
                tasks.append(Task(setting, v, a, b))
    return tasks


# --------------------------------------------------------------------------- results


class ResultStore:
    """Chunk results gathered from workers and from the resume cache."""

    def __init__(self, chunks: Iterable[ChunkResult] = ()) -> None:
        self._runs: dict[tuple[str, str], dict[int, tuple[int, float]]] = {}
        self._traces: dict[tuple[str, str], dict[tuple[int, int], ChunkResult]] = {}
        for c in chunks:
            self.add(c)

    def add(self, chunk: ChunkResult) -> None:
        """Record a chunk (a repeated chunk overwrites: results are deterministic)."""
        keys = [chunk.variant_key]
        if chunk.variant_key.endswith(_TRACED_SUFFIX):  # same solve calls as the plain variant
            keys.append(chunk.variant_key.removesuffix(_TRACED_SUFFIX))
        for vk in keys:
            runs = self._runs.setdefault((chunk.setting_key, vk), {})
            for i, (n, t) in enumerate(zip(chunk.satisfied, chunk.elapsed_s, strict=True)):
                runs[chunk.first + i] = (n, t)
        if chunk.trace_sums:
            tr = self._traces.setdefault((chunk.setting_key, chunk.variant_key), {})
            tr[(chunk.first, chunk.stop)] = chunk

    def has(self, setting_key: str, variant: Variant, first: int, stop: int) -> bool:
        """Whether runs [first, stop) are known (for traces: exactly that chunk)."""
        if variant.traces:
            return (first, stop) in self._traces.get((setting_key, variant.key), {})
        runs = self._runs.get((setting_key, variant.key), {})
        return all(k in runs for k in range(first, stop))

    def satisfied(self, setting: Setting, variant: Variant, n_runs: int) -> np.ndarray:
        """Satisfied users of runs 0..n_runs-1 (those known), in run order."""
        runs = self._runs.get((setting.key, variant.key), {})
        return np.array([runs[k][0] for k in range(n_runs) if k in runs], dtype=float)

    def elapsed(self, setting: Setting, variant: Variant, n_runs: int) -> np.ndarray:
        """Solve times (s) of runs 0..n_runs-1 (those known)."""
        runs = self._runs.get((setting.key, variant.key), {})
        return np.array([runs[k][1] for k in range(n_runs) if k in runs], dtype=float)

    def traces(self, setting: Setting, variant: Variant, n_runs: int) -> TraceStats | None:
        """Mean and std over runs of the traces (grid chunks of runs < n_runs)."""
        chunks = self._traces.get((setting.key, variant.key), {})
        parts = [chunks[g] for g in _grid(n_runs, variant.chunk_runs) if g in chunks]
        if not parts:
            return None
        n = sum(len(c.satisfied) for c in parts)
        tot = {k: np.sum([np.array(c.trace_sums[k]) for c in parts], axis=0)
               for k in TRACE_SUMS}
        mean: dict[str, np.ndarray] = {}
        std: dict[str, np.ndarray] = {}
        for t in TRACES:
            mean[t] = tot[t] / n
            var = (tot[t + "2"] - n * mean[t] ** 2) / (n - 1) if n > 1 else 0.0 * mean[t]
            std[t] = np.sqrt(np.maximum(var, 0.0))
        one = next((c.single_run for c in parts if c.single_run), {})
        return TraceStats(np.array(parts[0].trace_episodes), mean, std, n,
                          {k: np.array(v) for k, v in one.items()})


@dataclass(frozen=True)
class TraceStats:
    """Traces averaged over runs, sampled at `episodes` (1-based); keys of TRACES.

    `single`: the same traces of run SINGLE_RUN alone (empty when it was not computed).
    """

    episodes: np.ndarray
    mean: dict[str, np.ndarray]
    std: dict[str, np.ndarray]
    runs: int
    single: dict[str, np.ndarray] = field(default_factory=dict)


# --------------------------------------------------------------------------- aggregation


@dataclass(frozen=True)
class SweepRow:
    """One row of a sweep figure's CSV: mean and sample std of satisfied users."""

    x: float
    algorithm: str
    mean: float
    std: float
    runs: int


def _std(a: np.ndarray) -> float:
    return float(a.std(ddof=1)) if a.size > 1 else 0.0


def sweep_rows(fig: Figure, store: ResultStore, budget: RunBudget) -> list[SweepRow]:
    """Rows (x, algorithm, mean, std, runs) of a sweep figure, x ascending."""
    rows = []
    for x, setting in fig.points:
        for v in fig.variants:
            a = store.satisfied(setting, v, budget.for_variant(v))
            if a.size:
                rows.append(SweepRow(x, v.algorithm, float(a.mean()), _std(a), int(a.size)))
    return rows


def _paired(store: ResultStore, setting: Setting, a: Variant, b: Variant,
            budget: RunBudget) -> tuple[np.ndarray, np.ndarray]:
    """Satisfied users of a and b on the runs both have (runs 0..n-1, n the smaller)."""
    n = min(budget.for_variant(a), budget.for_variant(b))
    xa, xb = store.satisfied(setting, a, n), store.satisfied(setting, b, n)
    m = min(xa.size, xb.size)
    return xa[:m], xb[:m]


@dataclass(frozen=True)
class Gain:
    """'Up to' gain of a double Q over a baseline in one figure, on paired runs.

    The paper's measure: the max over points of (mean_dq - mean_base) / mean_base, with
    the 95 % confidence half-width of that relative paired difference; and the min.
    """

    figure: int
    learner: str
    baseline: str
    max_gain: float
    at_x: float
    ci95: float  # at the max point: 1.96 std(dq - base) / sqrt(n) / mean_base
    min_gain: float
    min_at_x: float
    runs: int  # paired runs at the max point


def paper_gain(figure: int, learner: str, baseline: str) -> float | None:
    """The paper's "up to" gain for a (learner, baseline) pair, None if it gives none.

    Only the literal double Q is the paper's learner; both readings of random get the
    paper's random claim, since the paper does not say which one it ran.
    """
    if learner != "double-q-paper":
        return None
    base = "random" if baseline in RANDOM_BASELINES else baseline
    return PAPER_GAINS.get(figure, {}).get(base)


def gains(fig: Figure, store: ResultStore, budget: RunBudget,
          learners: Sequence[str] = ("double-q-paper", "double-q"),
          baselines: Sequence[str] = ("random", "random-all", "q-learning-paper")
          ) -> list[Gain]:
    """Up-to (and down-to) gains of each learner over each baseline, on paired runs."""
    out = []
    for learner in learners:
        for base in baselines:
            pts: list[tuple[float, float, float, int]] = []  # gain, x, ci95, runs
            for x, setting in fig.points:
                dq, bl = _paired(store, setting, Variant(learner), Variant(base), budget)
                if dq.size == 0 or bl.mean() <= 0:
                    continue
                ci = 1.96 * _std(dq - bl) / math.sqrt(dq.size) / bl.mean()
                pts.append((float((dq.mean() - bl.mean()) / bl.mean()), x, ci, int(dq.size)))
            if pts:
                top = max(pts, key=lambda p: p[0])
                low = min(pts, key=lambda p: p[0])
                out.append(Gain(fig.number, learner, base, top[0], top[1], top[2], low[0],
                                low[1], top[3]))
    return out


@dataclass(frozen=True)
class Optimality:
    """Mean satisfied / mean exact, paired, worst and average over a figure's points."""

    figure: int
    algorithm: str
    worst_ratio: float
    worst_x: float
    mean_ratio: float
    runs: int  # paired runs per point (smallest)
    exceed: int  # runs where the algorithm beat "exact" (must be 0)


def optimality(fig: Figure, store: ResultStore, budget: RunBudget) -> list[Optimality]:
    """Distance of every curve to the optimum (paired with exact on the same runs)."""
    out = []
    exact = Variant("exact")
    for v in fig.variants:
        if v.algorithm == "exact":
            continue
        ratios: list[tuple[float, float]] = []
        runs, exceed = None, 0
        for x, setting in fig.points:
            a, e = _paired(store, setting, v, exact, budget)
            if a.size == 0 or e.mean() <= 0:
                continue
            ratios.append((float(a.mean() / e.mean()), x))
            exceed += int((a > e).sum())
            runs = a.size if runs is None else min(runs, a.size)
        if ratios:
            worst = min(ratios)
            out.append(Optimality(fig.number, v.algorithm, worst[0], worst[1],
                                  float(np.mean([r for r, _ in ratios])), int(runs or 0),
                                  exceed))
    return out


def convergence_episode(episodes: np.ndarray, trace: np.ndarray,
                        tol: float = CONVERGENCE_TOL) -> int:
    """First episode after which `trace` stays within tol x |its last value| of it.

    `trace[i]` is the value after episode `episodes[i]` (1-based, increasing). Returns
    the episode of the first sample from which all later samples are within tolerance
    (the first episode if the whole trace is; quantised to the sampling stride).
    """
    final = float(trace[-1])
    outside = np.nonzero(np.abs(trace - final) > tol * abs(final))[0]
    if outside.size == 0:
        return int(episodes[0])
    return int(episodes[min(outside[-1] + 1, len(episodes) - 1)])


@dataclass(frozen=True)
class Convergence:
    """Iterations (episodes) to converge of one variant at U users.

    `converged_at`: the later of Q^A and Q^B by `convergence_episode`, relative to the
    value at the end of the horizon; `converged_at_1000`: the same on the first 1000
    episodes only (as if training stopped there, the paper's horizon). The satisfied
    users of the training episodes are too noisy for the 1 % rule; their mean over the
    first and the last 10 % of the episodes is given instead.
    """

    n_users: int
    algorithm: str
    episodes: int  # training horizon
    converged_at: int
    converged_at_1000: int | None
    final_qa: float
    final_qb: float
    return_first10: float  # mean satisfied users, first 10 % of the training episodes
    return_last10: float  # and last 10 %
    runs: int


def _q_converged(eps: np.ndarray, st: TraceStats, keep: np.ndarray | None = None) -> int:
    k = np.ones(eps.size, bool) if keep is None else keep
    return max(convergence_episode(eps[k], st.mean["qa"][k]),
               convergence_episode(eps[k], st.mean["qb"][k]))


def convergence_table(fig: Figure, store: ResultStore, budget: RunBudget) -> list[Convergence]:
    """Iterations to converge for each point and variant of a convergence figure."""
    out = []
    for _, setting in fig.points:
        for v in fig.variants:
            st = store.traces(setting, v, budget.for_variant(v))
            if st is None:
                continue
            eps = st.episodes
            short = _q_converged(eps, st, eps <= 1000) if eps[-1] > 1000 else None
            ret = st.mean["ret"]
            tenth = eps[-1] / 10
            out.append(Convergence(
                setting.n_users, v.algorithm, int(eps[-1]), _q_converged(eps, st), short,
                float(st.mean["qa"][-1]), float(st.mean["qb"][-1]),
                float(ret[eps <= tenth].mean()) if (eps <= tenth).any() else float(ret[0]),
                float(ret[eps > eps[-1] - tenth].mean()), st.runs))
    return out


# --------------------------------------------------------------------------- fig. 8


@dataclass(frozen=True)
class Example:
    """Fig. 8: one scenario and the orders three solvers fly on it."""

    setting: Setting
    run: int
    scenario: Scenario
    problem: Problem
    orders: dict[str, tuple[int, ...]]


def trajectory_example(setting: Setting | None = None, run: int = 0,
                       algorithms: Sequence[str] = EXAMPLE_VARIANTS) -> Example:
    """Solve run `run` of a setting (default: the paper's) with each algorithm."""
    s = setting or base_setting(20)
    problem = s.problem(run)
    orders = {a: solve(problem, a, seed=s.seed(run)).order for a in algorithms}
    return Example(s, run, s.scenario(run), problem, orders)


__all__ = [
    "CONVERGENCE_EPISODES_PAPER",
    "CONVERGENCE_TOL",
    "CURVES",
    "FIGURES",
    "LABELS",
    "PAPER_CONVERGENCE",
    "PAPER_GAINS",
    "PAPER_ONLY",
    "RANDOM_BASELINES",
    "SINGLE_RUN",
    "TRACES",
    "ChunkResult",
    "Convergence",
    "Example",
    "Figure",
    "Gain",
    "Optimality",
    "ResultStore",
    "RunBudget",
    "Setting",
    "SweepRow",
    "Task",
    "TraceStats",
    "Variant",
    "base_setting",
    "convergence_episode",
    "convergence_table",
    "evaluate_chunk",
    "gains",
    "optimality",
    "paper_gain",
    "plan_tasks",
    "required",
    "sweep_rows",
    "trace_episodes",
    "trajectory_example",
]
