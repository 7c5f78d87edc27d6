"""Our solvers on the orienteering literature's OPTW benchmark, beside PyVRP (issue 23).

    python bench/bench_optw.py FILE [FILE ...] [--time-limit S] [--optima FILE]
                               [--prove S] [--no-pyvrp] [--seed N]
                               [--distances truncate1|exact]

Reads instances in the Cordeau / Righini-Salani format of the OPTW benchmark (as the KU
Leuven orienteering page distributes them): a first line `k v N t` (N: the customers),
a second line, then N + 1 vertex lines `i x y d S ... O C` (vertex 0: the depot; d the
service duration, S the profit, O and C the opening and closing of the window in which
service must start; the depot's C is the time by which the route must be back). Travel
times are the Euclidean distances between (x, y) truncated to one decimal, as the
literature computes them for the Solomon-based sets (with unrounded legs some instances
are worth less: rc108 288 instead of 298 here); `--distances exact` keeps them unrounded.
Such an instance is our `Problem` with priority = S, release_s = O, deadline_s = C + d (a
deadline on the finish), mission_time_limit_s = the depot's C and the return to the
depot as the ending; customers of profit 0 are dropped (they add nothing).

Per instance, one line `NAME value=V optimum=O gap=G% time=T` (our heuristic, given
--time-limit seconds), then PyVRP's value at the same time (prizes, optional clients,
time windows; its route checked and scored by `planner.timing`), then the means. The
optimum is printed when --optima gives it (lines `NAME VALUE`, taken from a source the
user cites), or when `--prove S` proves it here: the branch and bound of
`windows.prove_window_order`, started from our heuristic's route and given S seconds,
prints `optimum=O (proven here in T s)` when it ends (no route is worth more), and when
it does not, `optimum=- (not proven in S s; between L and B)`: L the best route it
found, B the relaxation's upper bound. Else `-`.
"""

from __future__ import annotations

import argparse
import math
import threading
import time
from pathlib import Path

import numpy as np

from planner.solvers import solve
from planner.solvers.windows import prove_window_order
from planner.timing import Problem, served_value, skip_unsatisfiable

SCALE = 1000  # PyVRP's integer time unit: 1/1000 of the instance's unit


def read_optw(path: Path, distances: str = "truncate1") -> Problem:
    """The instance at `path` (module docstring) as a Problem, its legs the Euclidean
    distances truncated to one decimal ("truncate1") or unrounded ("exact").
    ValueError when malformed."""
    lines = [ln.split() for ln in path.read_text().splitlines()]
    lines = [ln for ln in lines if ln]
    try:
        n = int(lines[0][2])
        rows = lines[2:2 + n + 1]
        if len(rows) != n + 1:
            raise ValueError(f"{path}: {n + 1} vertex lines expected, got {len(rows)}")
        xy = np.array([[float(r[1]), float(r[2])] for r in rows])
        d = np.array([float(r[3]) for r in rows])
        s = np.array([float(r[4]) for r in rows])
        o = np.array([float(r[-2]) for r in rows])
        c = np.array([float(r[-1]) for r in rows])
    except (IndexError, ValueError) as exc:
        raise ValueError(f"{path}: not an OPTW instance ({exc})") from None
    if any(int(r[0]) != i for i, r in enumerate(rows)):
        raise ValueError(f"{path}: vertex lines must be numbered 0..{n}")
    keep = np.concatenate(([0], 1 + np.flatnonzero(s[1:] > 0)))
    xy, d, s, o, c = xy[keep], d[keep], s[keep], o[keep], c[keep]
    travel = np.linalg.norm(xy[:, None, :] - xy[None, :, :], axis=2)
    if distances == "truncate1":
        travel = np.floor(travel * 10.0 + 1e-9) / 10.0
    elif distances != "exact":
        raise ValueError(f"distances must be 'truncate1' or 'exact', got {distances!r}")
    t0 = o[0]  # the route starts when the depot opens
    return Problem(ids=tuple(str(int(i)) for i in keep[1:]), travel_s=travel,
                   service_s=d[1:], deadline_s=np.maximum(c[1:] + d[1:] - t0, 0.0),
                   timing="optw", priority=s[1:], release_s=np.maximum(o[1:] - t0, 0.0),
                   mission_time_limit_s=float(c[0] - t0))


def pyvrp_order(pb: Problem, seconds: float, seed: int) -> tuple[int, ...]:
    """PyVRP's best route on `pb`: prizes (profit times more than any route's length),
    optional clients, windows on the start of service, one vehicle back by the limit.
    Legs are rounded up to SCALE, so its route is feasible in ours; checked anyway."""
    from pyvrp import Client, Depot, Location, ProblemData, VehicleType
    from pyvrp import solve as pyvrp_solve
    from pyvrp.stop import MaxRuntime

    assert pb.priority is not None and pb.release_s is not None
    u = pb.n_users
    m = np.ceil(pb.travel_s * SCALE).astype(np.int64)
    big = int(m.max()) * (u + 1) + 1
    hold = np.ceil(pb.service_s * SCALE).astype(np.int64)
    early = np.ceil(pb.release_s * SCALE).astype(np.int64)
    late = np.floor((pb.deadline_s - pb.service_s) * SCALE).astype(np.int64)
    clients = [Client(location=1 + i, service_duration=int(hold[i]), tw_early=int(early[i]),
                      tw_late=int(late[i]), prize=round(pb.priority[i]) * big,
                      required=False) for i in range(u)]
    limit = math.floor(pb.mission_time_limit_s * SCALE)
    data = ProblemData([Location(0.0, 0.0) for _ in range(u + 1)], clients,
                       [Depot(0, tw_late=limit)], [VehicleType(1, tw_late=limit)], [m], [m])
    best = pyvrp_solve(data, MaxRuntime(seconds), seed=seed, display=False).best
    routes = best.routes()
    visits = [] if not routes else [clients[a.idx].location - 1 for a in routes[0]
                                    if a.is_client()]
    return skip_unsatisfiable(pb, visits)


def _optima(path: Path | None) -> dict[str, float]:
    if path is None:
        return {}
    out = {}
    for line in path.read_text().splitlines():
        parts = line.split()
        if len(parts) >= 2 and not parts[0].startswith("#"):
            out[parts[0]] = float(parts[1])
    return out


def _gap(value: float, optimum: float | None) -> float | None:
    return None if optimum is None or optimum <= 0 else 100.0 * (optimum - value) / optimum


def prove(pb: Problem, incumbent: tuple[int, ...], seconds: float
          ) -> tuple[float, bool, float, float]:
    """The branch and bound on `pb` from `incumbent`, stopped after `seconds`: (the best
    value it found, proven, the relaxation's bound, seconds taken)."""
    assert pb.priority is not None and pb.release_s is not None and pb.end_s is not None
    control = np.zeros(2, np.int64)
    timer = threading.Timer(seconds, control.__setitem__, (0, 1))
    t0 = time.perf_counter()
    timer.start()
    try:
        order, proven, bound = prove_window_order(
            pb.travel_s, pb.service_s, pb.deadline_s, pb.release_s, pb.priority, pb.end_s,
            pb.mission_time_limit_s, incumbent, control)
    finally:
        timer.cancel()
    order = skip_unsatisfiable(pb, order)  # keeps all of it: a check
    return served_value(pb, order), proven, bound, time.perf_counter() - t0


def _fmt(x: float | None, spec: str) -> str:
    return "-" if x is None else format(x, spec)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("files", type=Path, nargs="+")
    ap.add_argument("--time-limit", type=float, default=10.0, help="seconds per instance")
    ap.add_argument("--optima", type=Path, help="lines 'NAME VALUE' (cite their source)")
    ap.add_argument("--prove", type=float, metavar="S",
                    help="prove the optimum by branch and bound, S seconds at most")
    ap.add_argument("--no-pyvrp", action="store_true")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--distances", choices=("truncate1", "exact"), default="truncate1",
                    help="legs truncated to one decimal (the literature's) or unrounded")
    args = ap.parse_args(argv)
    optima = _optima(args.optima)
    warm = read_optw(args.files[0], args.distances)
    solve(warm, "heuristic", seed=0, episodes=1)  # compile outside the timing
    if args.prove is not None:
        prove(warm, (), 0.001)
    proven_n = 0
    ours: list[tuple[float, float | None, float]] = []
    theirs: list[float] = []
    for path in args.files:
        name = path.stem
        pb = read_optw(path, args.distances)
        t0 = time.perf_counter()
        sol = solve(pb, "heuristic", seed=args.seed, episodes=10**9,
                    time_limit_s=args.time_limit)
        dt = time.perf_counter() - t0
        value = served_value(pb, sol.order)
        opt = optima.get(name)
        note = ""
        if args.prove is not None:
            found, proven, bound, pt = prove(pb, sol.order, args.prove)
            if proven:
                proven_n += 1
                if opt is not None and opt != found:
                    note = f" (--optima says {opt:g})"
                opt = found
                note = f" (proven here in {pt:.2f} s){note}"
            else:
                note = f" (not proven in {args.prove:g} s; between {found:g} and {bound:g})"
        gap = _gap(value, opt)
        ours.append((value, gap, dt))
        print(f"{name} value={value:g} optimum={_fmt(opt, 'g')}{note} "
              f"gap={_fmt(gap, '.2f')}% time={dt:.2f}", flush=True)
        if not args.no_pyvrp:
            t0 = time.perf_counter()
            pv = served_value(pb, pyvrp_order(pb, args.time_limit, args.seed))
            theirs.append(pv)
            print(f"{name} pyvrp value={pv:g} time={time.perf_counter() - t0:.2f}"
                  f"{'  (ours below PyVRP)' if value < pv else ''}", flush=True)
    gaps = [g for _, g, _ in ours if g is not None]
    print(f"mean value={np.mean([v for v, _, _ in ours]):.2f} "
          f"gap={_fmt(float(np.mean(gaps)) if gaps else None, '.2f')}% "
          f"max gap={_fmt(max(gaps) if gaps else None, '.2f')}% "
          f"time={np.mean([t for _, _, t in ours]):.2f}"
          f"{f'; optimum proven here on {proven_n}/{len(ours)}' if args.prove else ''}")
    if theirs:
        print(f"mean pyvrp value={np.mean(theirs):.2f}; ours >= PyVRP on "
              f"{sum(v >= p for (v, _, _), p in zip(ours, theirs, strict=True))}"
              f"/{len(theirs)}")


if __name__ == "__main__":
    main()
