"""Benchmark of reproduce-paper: per-run cost of each solver, extrapolated to 5000 runs.

Run from the repository root: `python bench/bench_reproduce.py [--sample 3] [--jobs 2]`.
Times `sample` runs of every (point, solver) the figures 2-7 need (shared points once),
measures the speed-up of a process pool on a fixed workload, and prints the estimated
wall time of the full reproduction for a few run budgets, and the largest budget of the
two expensive solvers (exact, our double Q) that fits the target.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections import defaultdict
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from planner.cli.reproduce import DEFAULT_RUNS_HEAVY
from planner.paper.experiments import (
    RunBudget,
    Task,
    Variant,
    base_setting,
    evaluate_chunk,
    required,
)

FIGS = (2, 3, 4, 5, 6, 7)
SAMPLE_FIRST_RUN = 100_000  # sample runs not used by the figures (no cache overlap)


def _per_run_costs(sample: int) -> dict[tuple[str, str], float]:
    """Mean solve-and-score seconds per run of each (setting, variant) needed."""
    need = required(FIGS, RunBudget(1))
    costs = {}
    for (setting, variant) in sorted(need, key=lambda k: (k[1].key, k[0].key)):
        t0 = time.perf_counter()
        evaluate_chunk(Task(setting, variant, SAMPLE_FIRST_RUN, SAMPLE_FIRST_RUN + sample))
        costs[(setting.key, variant.key)] = (time.perf_counter() - t0) / sample
    return costs


def _estimate(costs: dict[tuple[str, str], float], budget: RunBudget) -> dict[str, float]:
    """Core-seconds per solver for a run budget."""
    need = required(FIGS, budget)
    per_alg: dict[str, float] = defaultdict(float)
    for (setting, variant), n in need.items():
        per_alg[variant.key] += n * costs[(setting.key, variant.key)]
    return dict(per_alg)


def _speedup(jobs: int) -> float:
    """Throughput of `jobs` workers over one, on 4 x jobs chunks of 20 runs each."""
    v = Variant("double-q-paper")
    s = base_setting(20)
    tasks = [Task(s, v, SAMPLE_FIRST_RUN + 20 * i, SAMPLE_FIRST_RUN + 20 * (i + 1))
             for i in range(4 * jobs)]
    t0 = time.perf_counter()
    for t in tasks[:jobs]:
        evaluate_chunk(t)
    serial = (time.perf_counter() - t0) / jobs
    with ProcessPoolExecutor(jobs, mp_context=get_context("spawn")) as pool:
        list(pool.map(evaluate_chunk, tasks[:jobs]))  # warm-up: imports, numba cache
        t0 = time.perf_counter()
        list(pool.map(evaluate_chunk, tasks))
        parallel = (time.perf_counter() - t0) / len(tasks)
    return serial / parallel


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sample", type=int, default=3, help="runs timed per point")
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--target-min", type=float, default=20.0)
    parser.add_argument("--runs", type=int, default=5000)
    args = parser.parse_args()

    evaluate_chunk(Task(base_setting(20), Variant("exact"), 0, 1))  # load numba caches
    for alg in ("random", "q-learning-paper", "double-q-paper", "double-q"):
        evaluate_chunk(Task(base_setting(5), Variant(alg), 0, 1))
    t0 = time.perf_counter()
    costs = _per_run_costs(args.sample)
    print(f"timed {args.sample} runs at each of {len(costs)} (point, solver) pairs "
          f"in {time.perf_counter() - t0:.0f} s")
    by_alg: dict[str, list[tuple[str, float]]] = defaultdict(list)
    for (sk, vk), c in costs.items():
        by_alg[vk].append((sk, c))
    print(f"{'solver':<26} {'points':>6} {'ms/run min':>10} {'mean':>8} {'max':>8}  slowest point")
    for vk, items in sorted(by_alg.items()):
        cs = [c for _, c in items]
        slow = max(items, key=lambda t: t[1])[0]
        print(f"{vk:<26} {len(cs):>6} {1e3 * min(cs):>10.1f} {1e3 * sum(cs) / len(cs):>8.1f} "
              f"{1e3 * max(cs):>8.1f}  {slow}")

    speed = _speedup(args.jobs) if args.jobs > 1 else 1.0
    print(f"process pool: {args.jobs} workers give {speed:.2f}x the throughput of one")

    target_s = args.target_min * 60
    heavy = DEFAULT_RUNS_HEAVY
    budgets = [RunBudget(args.runs), RunBudget(args.runs, 1000, 1000),
               RunBudget(args.runs, heavy, heavy), RunBudget(args.runs, 200, 200),
               RunBudget(1000, 200, 200)]
    print(f"\nestimated wall time, figures 2-7, {args.jobs} jobs (fig. 8 adds ~2 s):")
    for b in budgets:
        est = _estimate(costs, b)
        total = sum(est.values())
        ranked = sorted(est.items(), key=lambda kv: -kv[1])
        parts = ", ".join(f"{k} {v / 60:.0f}" for k, v in ranked)
        print(f"  runs {b.runs}, exact {b.for_variant(Variant('exact'))}, ours "
              f"{b.for_variant(Variant('double-q'))}: {total / speed / 60:6.1f} min "
              f"(core-min: {parts})")
    # the largest number of runs for everything, and of the heavy two, within the target
    for label, make in (("all solvers at R runs", lambda r: RunBudget(r)),
                        (f"baselines at {args.runs}, exact and ours at R",
                         lambda r: RunBudget(args.runs, r, r))):
        lo, hi = 0, args.runs
        while lo < hi:
            mid = (lo + hi + 1) // 2
            if sum(_estimate(costs, make(mid)).values()) / speed <= target_s:
                lo = mid
            else:
                hi = mid - 1
        print(f"  within {args.target_min:g} min: {label}: R = {lo}")


if __name__ == "__main__":
    main()
