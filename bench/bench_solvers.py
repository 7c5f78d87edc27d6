"""Benchmark: default double-q against the exact optimum on the paper's scenarios.

Target (issue: core): on 200 paper scenarios (U = 20, r = 200 m, T_i = 50 s, c_U = 50 m/s,
paper timing) the default double-q reaches >= 99 % of exact's mean satisfied count, each
plan in <= 1 s. Run: python bench/bench_solvers.py [--scenarios 200] [--algorithms ...]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from planner.examples import paper_scenario
from planner.solvers import solve
from planner.timing import build_problem, satisfied_count


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--scenarios", type=int, default=200)
    ap.add_argument("--users", type=int, default=20)
    ap.add_argument("--algorithms", default="double-q,q-learning,double-q-paper,"
                    "q-learning-paper,random")
    args = ap.parse_args()
    algs = ["exact", *args.algorithms.split(",")]
    warm = build_problem(paper_scenario(8, 0, origin=None))
    for a in algs:  # compile the numba kernels outside the timing
        solve(warm, a, seed=0, episodes=50)
    counts = {a: [] for a in algs}
    times = {a: [] for a in algs}
    for k in range(args.scenarios):
        p = build_problem(paper_scenario(args.users, 10_000 + k, origin=None))
        for a in algs:
            t0 = time.perf_counter()
            sol = solve(p, a, seed=k)
            times[a].append(time.perf_counter() - t0)
            counts[a].append(satisfied_count(p, sol.order))
    ex = np.mean(counts["exact"])
    print(f"{args.scenarios} paper scenarios, U = {args.users}, T = 50 s, c_U = 50 m/s")
    print(f"{'algorithm':<18} {'mean sat.':>9} {'/ exact':>8} {'mean s':>8} {'max s':>8}")
    for a in algs:
        print(f"{a:<18} {np.mean(counts[a]):>9.3f} {np.mean(counts[a]) / ex:>8.2%} "
              f"{np.mean(times[a]):>8.3f} {np.max(times[a]):>8.3f}")
    for a in algs[1:]:
        worse = sum(c < e for c, e in zip(counts[a], counts["exact"], strict=True))
        print(f"{a} below the optimum on {worse} of {args.scenarios} scenarios")


if __name__ == "__main__":
    main()
