"""Scale benchmark: heuristic, double-q, exact and PyVRP on the same instances.

    python bench/bench_scale.py [--sizes 20 50 ...] [--seeds 3] [--pyvrp-s 10]
                                [--kind half|paper|both] [--time-limit S ...]
                                [--algorithms heuristic double-q] [--per-seed]

Instances (`--kind`): `half` (default), the paper's setting (`paper_scenario`, d / c_U
timing, ArduPilot's whole-second holds as service), with per-user deadlines drawn
uniformly in [0.5, 1.5] x H, where H is the time to serve half the users at their
typical cost (hold + shortest inbound leg), so that about half of them can be served;
`paper`, the scenario `plan-mission --example paper --users U --seed S` writes, as the
pipeline builds its problem with ruckig timing: whole-second holds, the paper's common
deadline of 50 s, so that few users fit (issue 25). Every order, PyVRP's too, is re-checked with
`planner.timing`: a user counts when `skip_unsatisfiable` keeps it (its finish before its
deadline when the order is flown with the users that cannot be served skipped).

PyVRP (the `[bench]` extra) gets one vehicle from a start depot to a dummy end depot
(every leg to it costs 0: an open route), optional clients of equal prize (larger than
any route's travel, so a served user always beats a saved second), `tw_late = deadline
- service` (its windows bound the start of service), times in integer milliseconds,
travel rounded up (a route feasible there is feasible here). The baseline of the ratios
is PyVRP given `--pyvrp-s` seconds, measured in the same run.

Times are wall seconds and, beside them, the process's CPU seconds (less sensitive to
other work on a shared machine); the load average is printed before and after. Below
the table, the issue's targets per size: the heuristic serves at least PyVRP's count
(mean) in at most a tenth of PyVRP's time limit (worst instance, wall), and where the
exact search runs (U <= 20) it is within 1 % of the optimum (total).

`--time-limit S` (one or more) adds a row "heuristic S s" per limit: the heuristic
searching until the limit (no iteration bound), as PyVRP does, so that its quality at
PyVRP's time can be read beside the default's; `--per-seed` prints each seed's served
users per solver (the issue's "on every seed").
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import time
from collections.abc import Callable
from typing import Any, TypeVar

import numpy as np

from planner.examples import paper_scenario
from planner.solvers import solve
from planner.timing import Problem, build_problem, skip_unsatisfiable, with_commanded_holds

T = TypeVar("T")
SCALE = 1000  # PyVRP's integer time unit: 1 ms


def instance(n_users: int, seed: int) -> Problem:
    """The paper's users with deadlines drawn so that about half can be served."""
    pb = with_commanded_holds(build_problem(paper_scenario(n_users, seed), "paper"),
                              "ardupilot")
    inbound = pb.travel_s[:, 1:].copy()
    inbound[np.arange(1, n_users + 1), np.arange(n_users)] = np.inf
    typical = float(np.median(pb.service_s + inbound.min(axis=0)))
    horizon = 0.75 * max(1, n_users // 2) * typical  # 0.75: about half served
    rng = np.random.default_rng(1_000_003 * seed + n_users)
    deadline = rng.uniform(0.5, 1.5, n_users) * horizon
    return dataclasses.replace(pb, deadline_s=deadline)


def paper_instance(n_users: int, seed: int) -> Problem:
    """`plan-mission --example paper --users n_users --seed seed`, ruckig timing."""
    return with_commanded_holds(build_problem(paper_scenario(n_users, seed), "ruckig"),
                                "ardupilot")


KINDS: dict[str, Callable[[int, int], Problem]] = {"half": instance, "paper": paper_instance}


def pyvrp_order(pb: Problem, seconds: float, seed: int) -> tuple[int, ...]:
    """PyVRP's best route on `pb` (see the module docstring for the model)."""
    from pyvrp import Client, Depot, Location, ProblemData, VehicleType
    from pyvrp import solve as pyvrp_solve
    from pyvrp.stop import MaxRuntime

    u = pb.n_users
    travel = np.ceil(pb.travel_s * SCALE).astype(np.int64)
    m = np.zeros((u + 2, u + 2), np.int64)  # 0 start, 1 end, 2 + i user i
    m[0, 0] = 0
    m[0, 2:] = travel[0, 1:]
    m[2:, 2:] = travel[1:, 1:]
    m[1, :] = 0  # the end depot is never left
    m[:, 1] = 0  # reaching it is free: an open route
    hold = np.round(pb.service_s * SCALE).astype(np.int64)
    late = np.floor((pb.deadline_s - pb.service_s) * SCALE).astype(np.int64)
    prize = int(m.max()) * (u + 1) + 1
    clients = [Client(location=2 + i, service_duration=int(hold[i]), tw_late=int(late[i]),
                      prize=prize, required=False) for i in range(u) if late[i] >= 0]
    locations = [Location(0.0, 0.0) for _ in range(u + 2)]
    data = ProblemData(locations, clients, [Depot(0), Depot(1)],
                       [VehicleType(1, start_depot=0, end_depot=1)], [m], [m])
    best = pyvrp_solve(data, MaxRuntime(seconds), seed=seed, display=False).best
    routes = best.routes()
    visits = [] if not routes else [clients[a.idx].location - 2 for a in routes[0]
                                    if a.is_client()]
    return skip_unsatisfiable(pb, visits)


def _timed(fn: Callable[..., T], *args: Any, **kwargs: Any) -> tuple[T, float, float]:
    """fn's result, its wall time and the process's CPU time, in seconds."""
    t0, c0 = time.perf_counter(), time.process_time()
    out = fn(*args, **kwargs)
    return out, time.perf_counter() - t0, time.process_time() - c0


def _load() -> str:
    """The 1, 5 and 15 minute load averages."""
    return ", ".join(f"{x:.2f}" for x in os.getloadavg())


def main() -> None:
    """Run the benchmark and print a table (markdown with --markdown)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[20, 50, 100, 200, 500, 1000, 2000])
    ap.add_argument("--seeds", type=int, default=3, help="instances per size (seeds 1..n)")
    ap.add_argument("--pyvrp-s", type=float, default=10.0, help="PyVRP's time per instance")
    ap.add_argument("--no-pyvrp", action="store_true")
    ap.add_argument("--kind", choices=[*KINDS, "both"], default="half",
                    help="instances (see the module docstring)")
    ap.add_argument("--time-limit", type=float, nargs="+", default=[], metavar="S",
                    help="also the heuristic searching S seconds (a row per limit)")
    ap.add_argument("--algorithms", nargs="+", default=["heuristic", "double-q"],
                    choices=["heuristic", "double-q"],
                    help="our solvers at their defaults (exact too at U <= 20)")
    ap.add_argument("--per-seed", action="store_true",
                    help="print each seed's served users per solver")
    args = ap.parse_args()
    kinds = list(KINDS) if args.kind == "both" else [args.kind]
    warm = instance(20, 0)
    for alg in ("heuristic", "double-q", "exact"):  # compile (or load) the kernels first
        solve(warm, alg, seed=0)
    print(f"machine: {platform.processor() or platform.machine()}, "
          f"{os.cpu_count()} cores, Python {platform.python_version()}; "
          f"load average {_load()}")
    print(f"instances: {args.seeds} per size and kind; baseline: PyVRP {args.pyvrp_s:g} s\n")
    print("| kind | U | solver | mean served | served / PyVRP | mean s | s / PyVRP's | "
          "max s | mean CPU s |")
    print("|---|---|---|---|---|---|---|---|---|")
    targets: list[str] = []
    per_seed: list[str] = []
    for kind, u in ((k, u) for k in kinds for u in args.sizes):
        rows: dict[str, list[tuple[int, float, float]]] = {}
        for seed in range(1, args.seeds + 1):
            pb = KINDS[kind](u, seed)
            runs: list[tuple[str, str, dict[str, Any]]] = [
                (alg, alg, {}) for alg in args.algorithms]
            runs += [("exact", "exact", {})] if u <= 20 else []
            runs += [(f"heuristic {s:g} s", "heuristic",
                      {"episodes": 10**9, "time_limit_s": s}) for s in args.time_limit]
            for name, alg, kw in runs:
                sol, dt, cpu = _timed(solve, pb, alg, seed=seed, **kw)
                checked = skip_unsatisfiable(pb, sol.order)
                assert checked == sol.order, f"{alg} returned an infeasible order"
                rows.setdefault(name, []).append((len(checked), dt, cpu))
            if not args.no_pyvrp:
                order, dt, cpu = _timed(pyvrp_order, pb, args.pyvrp_s, seed)
                rows.setdefault(f"PyVRP {args.pyvrp_s:g} s", []).append((len(order), dt,
                                                                         cpu))
        base = rows.get(f"PyVRP {args.pyvrp_s:g} s")
        for name, vals in rows.items():
            served = np.mean([v[0] for v in vals])
            secs = [v[1] for v in vals]
            ratio = "" if base is None else f"{served / np.mean([b[0] for b in base]):.3f}"
            tratio = "" if base is None else f"{np.mean(secs) / np.mean([b[1] for b in base]):.3f}"
            print(f"| {kind} | {u} | {name} | {served:.2f} | {ratio} | {np.mean(secs):.3f} | "
                  f"{tratio} | {max(secs):.3f} | {np.mean([v[2] for v in vals]):.3f} |",
                  flush=True)
        if args.per_seed:
            per_seed.extend(f"{kind}, U = {u}, {name}: served per seed "
                            f"{' '.join(str(v[0]) for v in vals)}"
                            for name, vals in rows.items())
        if "heuristic" not in rows:
            continue
        heur = rows["heuristic"]
        line = f"{kind}, U = {u}: heuristic max {max(v[1] for v in heur):.3f} s " \
               f"(target <= {args.pyvrp_s / 10:g} s)"
        if base is not None:
            line += f", served {sum(v[0] for v in heur)} vs PyVRP's {sum(b[0] for b in base)}"
        if "exact" in rows:
            line += (f", vs exact {sum(v[0] for v in heur)} / "
                     f"{sum(v[0] for v in rows['exact'])} (target >= 99 %)")
        targets.append(line)
    print(f"\nload average {_load()}")
    print("\n".join(targets))
    if per_seed:
        print("\n" + "\n".join(per_seed))


if __name__ == "__main__":
    main()
