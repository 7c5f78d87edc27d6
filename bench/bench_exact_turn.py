"""Benchmark: the exact search with the turn term against the search on the mean legs.

Instances: paper scenarios (r = 200 m, half the users aerial) flown by the arducopter
profile under ruckig timing (its waypoint_turn_s, 0.9 s), c_U = 10 m/s, so that the
turn term is in the problem. On each: the turn-aware search (what `solve(p, "exact")`
runs), and the search on the mean legs (the same problem with turn_s = 0, what the
solvers did before they knew the turn) whose order then loses the users the turn makes
late (`skip_unsatisfiable`). Prints per point the mean and worst wall seconds of both,
and how many users the mean-leg order loses to the optimum. Wall times move with the
machine's load; the node counts do not (`control[1]`).

    python bench/bench_exact_turn.py [--runs 20] [--users 8,12,16,20] [--endurance 60,120]
"""

from __future__ import annotations

import argparse
import dataclasses
import time

from planner.examples import paper_scenario
from planner.solvers.exact import exact_order
from planner.solvers.heuristic import heuristic_order
from planner.timing import Problem, build_problem, served_value, skip_unsatisfiable


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=20)
    ap.add_argument("--users", default="8,12,16,20")
    ap.add_argument("--endurance", default="60,120")
    ap.add_argument("--speed", type=float, default=10.0)
    args = ap.parse_args()

    def problem(u: int, seed: int, endurance: float) -> Problem:
        sc = paper_scenario(u, seed, origin=None, endurance_s=endurance,
                            speed_m_s=args.speed)
        sc = dataclasses.replace(sc, uav=dataclasses.replace(sc.uav, profile="arducopter"))
        return build_problem(sc, "ruckig")

    warm = problem(8, 0, 60.0)  # compile (or load) every kernel outside the timing: the
    # heuristic's too, which a search still running after EASY_NODES nodes calls
    exact_order(warm.travel_s, warm.service_s, warm.deadline_s, nodes=warm.nodes_en_m,
                turn_s=warm.turn_s)
    exact_order(warm.travel_s, warm.service_s, warm.deadline_s)
    heuristic_order(warm.travel_s, warm.service_s, warm.deadline_s, 0, 5,
                    nodes=warm.nodes_en_m, turn_s=warm.turn_s)
    heuristic_order(warm.travel_s, warm.service_s, warm.deadline_s, 0, 5)
    print(f"{'U':>3} {'T':>5}  {'turn mean s':>11} {'turn max s':>10}  "
          f"{'mean-leg mean s':>15} {'mean-leg max s':>14}  lost users (instances)")
    for u in (int(x) for x in args.users.split(",")):
        for endurance in (float(x) for x in args.endurance.split(",")):
            t_turn, t_mean, lost, worse = [], [], 0, 0
            for seed in range(args.runs):
                p = problem(u, seed, endurance)
                assert p.turn_s > 0.0
                t0 = time.perf_counter()
                order = exact_order(p.travel_s, p.service_s, p.deadline_s,
                                    nodes=p.nodes_en_m, turn_s=p.turn_s)
                t_turn.append(time.perf_counter() - t0)
                assert skip_unsatisfiable(p, order) == order
                t0 = time.perf_counter()
                mean = exact_order(p.travel_s, p.service_s, p.deadline_s)
                t_mean.append(time.perf_counter() - t0)
                gap = len(order) - served_value(p, skip_unsatisfiable(p, mean))
                assert gap >= 0
                lost += int(gap)
                worse += gap > 0
            print(f"{u:>3} {endurance:>5g}  {sum(t_turn) / len(t_turn):>11.4f} "
                  f"{max(t_turn):>10.4f}  {sum(t_mean) / len(t_mean):>15.4f} "
                  f"{max(t_mean):>14.4f}  {lost} ({worse} of {args.runs})", flush=True)


if __name__ == "__main__":
    main()
