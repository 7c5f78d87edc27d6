"""Benchmark: solvers against the exact optimum when the battery binds (issue 22, item 2).

Target: with a battery that binds (about half the users reachable), the served users of
the heuristic at least 99 % of the exact energy-constrained optimum on 50 instances at
U = 20; double-q (plan-mission's default algorithm) is measured too.

Instances: the paper's scenarios (U = 20, r = 200 m, T_i = 50 s, c_U = 50 m/s, paper
timing), with a synthetic energy matrix (this bench does not need the power model):
flight power x travel time, plus hover power x service time x a per-user factor drawn in
[0.6, 1.6] (users in worse air, or with longer holds), take-off on the first leg and
landing on the ending; `--wind` makes every leg's energy depend on its direction. The
budget is FRACTION of the energy of the optimum without a battery, so that about half
the users fit. Every order is re-checked by planner.timing (deadlines and the budget's
prefix rule).

Run under the benchmark lock, e.g.
    flock /tmp/bench.lock python bench/bench_energy_solvers.py [--instances 50] [--wind]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time

import numpy as np

from planner.examples import paper_scenario
from planner.solvers import solve
from planner.timing import Problem, build_problem, order_energy_wh, skip_unsatisfiable

FLY_W, HOVER_W = 400.0, 300.0
TAKEOFF_WH, LANDING_WH = 0.5, 0.3
FRACTION = 0.5


def with_battery(p: Problem, seed: int, wind: bool, fraction: float) -> Problem:
    """`p` with a synthetic energy matrix and a budget that binds."""
    rng = np.random.default_rng(seed)
    u = p.n_users
    energy = FLY_W * p.travel_s / 3600.0
    if wind:  # a head wind one way, a tail wind the other: asymmetric energy
        skew = rng.uniform(-0.3, 0.3, (u + 1, u + 1))
        energy = energy * (1.0 + skew - skew.T)
    energy[:, 1:] += HOVER_W * p.service_s * rng.uniform(0.6, 1.6, u) / 3600.0
    energy[0, 1:] += TAKEOFF_WH
    energy[1:, 0] += LANDING_WH
    energy[0, 0] = LANDING_WH
    np.fill_diagonal(energy[1:, 1:], 0.0)
    free = dataclasses.replace(p, energy_wh=energy)
    best = solve(free, "exact").order
    return dataclasses.replace(free, energy_budget_wh=fraction * order_energy_wh(free, best))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--instances", type=int, default=50)
    ap.add_argument("--users", type=int, default=20)
    ap.add_argument("--fraction", type=float, default=FRACTION,
                    help="budget / energy of the optimum without a battery")
    ap.add_argument("--wind", action="store_true", help="asymmetric energy legs")
    ap.add_argument("--algorithms", default="heuristic,double-q")
    ap.add_argument("--iterations", type=int, default=None,
                    help="heuristic iterations (default: the solver's own default)")
    args = ap.parse_args()
    algs = ["exact", *args.algorithms.split(",")]
    warm = with_battery(build_problem(paper_scenario(8, 0, origin=None), "paper"), 0,
                        args.wind, args.fraction)
    for a in algs:  # compile (or load) the kernels outside the timing
        solve(warm, a, seed=0, episodes=50)
    counts: dict[str, list[int]] = {a: [] for a in algs}
    times: dict[str, list[float]] = {a: [] for a in algs}
    print(f"{args.instances} paper scenarios, U = {args.users}, budget {args.fraction:g} x "
          f"the energy of the optimum without one{', wind' if args.wind else ''}; "
          f"load {os.getloadavg()[0]:.2f}")
    print("| instance | budget Wh | " + " | ".join(f"{a} (s)" for a in algs) + " |")
    print("|---|---|" + "---|" * len(algs))
    for k in range(args.instances):
        p = with_battery(build_problem(paper_scenario(args.users, 10_000 + k, origin=None),
                                       "paper"), k, args.wind, args.fraction)
        cells = []
        for a in algs:
            t0 = time.perf_counter()
            its = args.iterations if a == "heuristic" else None
            order = solve(p, a, seed=k, episodes=its).order
            times[a].append(time.perf_counter() - t0)
            if skip_unsatisfiable(p, order) != order:
                sys.exit(f"{a} order breaks a deadline or the budget on instance {k}")
            counts[a].append(len(order))
            cells.append(f"{len(order)} ({times[a][-1]:.3f})")
        print(f"| {k} | {p.energy_budget_wh:.2f} | " + " | ".join(cells) + " |")
    ex = sum(counts["exact"])
    print(f"\n{'algorithm':<12} {'served':>7} {'/ exact':>8} {'below on':>9} {'mean s':>8} "
          f"{'max s':>8}")
    for a in algs:
        worse = sum(c < e for c, e in zip(counts[a], counts["exact"], strict=True))
        print(f"{a:<12} {sum(counts[a]):>7} {sum(counts[a]) / ex:>8.2%} {worse:>9} "
              f"{np.mean(times[a]):>8.3f} {np.max(times[a]):>8.3f}")
    ratios = [c / e for c, e in zip(counts["heuristic"], counts["exact"], strict=True)
              if e > 0] if "heuristic" in counts else []
    if ratios:
        print(f"heuristic: worst instance {min(ratios):.2%} of the optimum; mean of the "
              f"per-instance ratios {np.mean(ratios):.2%}")


if __name__ == "__main__":
    main()
