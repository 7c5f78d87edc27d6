"""Benchmark: how much faster than real time the JSBSim flight check runs, and how
closely the flown legs keep the plan's durations.

A ~6-minute mission (ArduCopter profile, eight stops over 600 m, 5 s hovers) flown
by quad_x at 200 Hz; prints simulated time, wall time and the speed-up factor (target:
at least 50x on the 2-core reference machine). Then missions/example.yaml, planned and
flown in still air: per leg the flown / planned duration (`LegCheck.ratio`) and the
largest |ratio - 1| (target: within 5 % when the plan is inside the envelope), for
this mission and for the example. Last, the example in steady wind (`WINDS`): verdict,
largest |ratio - 1|, tracking error, tilt and the wind the controller learnt (it is
never told the wind).

    PYTHONPATH=. python bench/bench_flight.py [--repeat N] [--profile] [--airframe NAME]
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import time
from pathlib import Path

import numpy as np

from planner.flight import FlightCheck, check_flight, fly
from planner.motion import Stop, Trajectory, build_trajectory, get_profile

EXAMPLE = Path(__file__).resolve().parents[1] / "missions" / "example.yaml"
RATIO_TARGET = 0.05
WINDS = [(5.0, 0.0, 0.0), (0.0, -8.0, 0.0)]  # E, N, U m/s: the example's headwind legs

STOPS = [
    (150.0, 80.0),
    (320.0, -60.0),
    (480.0, 150.0),
    (600.0, 20.0),
    (420.0, -220.0),
    (180.0, -300.0),
    (-80.0, -150.0),
    (-200.0, 120.0),
]


def mission() -> Trajectory:
    """The benchmark mission: take off, eight stops at 30 m, return and land."""
    stops = [Stop(f"u{i}", (x, y, 30.0), 5.0) for i, (x, y) in enumerate(STOPS)]
    return build_trajectory((0.0, 0.0, 0.0), stops, 30.0, get_profile("arducopter"), "rtl")


def example_mission() -> Trajectory:
    """missions/example.yaml as plan-mission plans it (ruckig timing, ArduCopter)."""
    from planner.pipeline import plan
    from planner.scenario import load_scenario

    traj = plan(load_scenario(EXAMPLE)).trajectory
    assert traj is not None
    return traj


def print_ratios(title: str, check: FlightCheck) -> float:
    """Print the per-leg timing table of `check`; return the largest |ratio - 1|."""
    print(f"\n{title}: flown / planned per leg (the arrival test times both)")
    print(f"  {'leg':<8} {'from -> to':<24} {'planned s':>9} {'flown s':>8} {'ratio':>7} "
          f"{'raw':>7} {'lead s':>6} {'lag s':>6}  status")
    worst = 0.0
    for lc in check.legs:
        pair = f"{lc.from_id} -> {lc.to_id}"
        if lc.flown_s is None or lc.flown_end_s is None or lc.lag_s is None:
            print(f"  {lc.kind:<8} {pair:<24} {lc.planned_s:9.2f} {'-':>8} {'-':>7} {'-':>7} "
                  f"{lc.arrival_lead_s:6.3f} {'-':>6}  {lc.status}")
            worst = float("inf")  # never arrived: the target is missed
            continue
        if lc.ratio is None:  # a leg of no length has no ratio
            continue
        # raw: flown arrival - flown start over the planned time, without the lead
        raw = (lc.flown_end_s - lc.flown_start_s) / lc.planned_s
        worst = max(worst, abs(lc.ratio - 1.0))
        print(f"  {lc.kind:<8} {pair:<24} {lc.planned_s:9.2f} {lc.flown_s:8.2f} "
              f"{lc.ratio:7.4f} {raw:7.4f} {lc.arrival_lead_s:6.3f} {lc.lag_s:+6.3f}  "
              f"{lc.status}")
    verdict = "within" if worst <= RATIO_TARGET else "OUTSIDE"
    print(f"  max |ratio - 1| = {100 * worst:.2f} % ({verdict} the {100 * RATIO_TARGET:g} % "
          "target)")
    return worst


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3, help="runs; the best is reported")
    parser.add_argument("--profile", action="store_true", help="print a cProfile summary")
    parser.add_argument("--airframe", default="quad_x")
    args = parser.parse_args()

    traj = mission()
    fly(traj, args.airframe, hold_s=0.0)  # warm up: model load, caches
    best = float("inf")
    log = None
    for _ in range(max(args.repeat, 1)):
        t0 = time.perf_counter()
        log = fly(traj, args.airframe)
        best = min(best, time.perf_counter() - t0)
    assert log is not None
    sim_s = log.duration_s
    check = check_flight(traj, log)
    print(f"mission: {len(STOPS)} stops, planned {traj.duration_s:.1f} s, simulated {sim_s:.1f} s")
    print(f"wall (best of {args.repeat}): {best:.3f} s at dt 5 ms")
    print(f"speed-up: {sim_s / best:.0f}x real time (target >= 50x)")
    print(
        f"check: {'pass' if check.passed else 'FAIL'}; tracking max "
        f"{check.tracking_error_max_m:.2f} m, rms {check.tracking_error_rms_m:.3f} m, "
        f"tilt max {check.max_tilt_deg:.1f} deg"
    )
    for reason in check.reasons:
        print(f"  - {reason}")
    worst = print_ratios("benchmark mission", check)

    example = example_mission()
    t0 = time.perf_counter()
    ex_log = fly(example, args.airframe)
    ex_wall = time.perf_counter() - t0
    ex_check = check_flight(example, ex_log)
    print(f"\nexample: planned {example.duration_s:.1f} s, simulated {ex_log.duration_s:.1f} s "
          f"in {ex_wall:.3f} s ({ex_log.duration_s / ex_wall:.0f}x real time); check "
          f"{'pass' if ex_check.passed else 'FAIL'}")
    ex_worst = print_ratios("missions/example.yaml", ex_check)

    print("\nmissions/example.yaml in steady wind:")
    wind_worst = 0.0
    for wind in WINDS:
        w_log = fly(example, args.airframe, wind_enu_m_s=wind)
        w_check = check_flight(example, w_log)
        ratios = [abs(lc.ratio - 1.0) for lc in w_check.legs if lc.ratio is not None]
        w_worst = max(ratios) if len(ratios) == len(w_check.legs) else float("inf")
        wind_worst = max(wind_worst, w_worst)
        # the last estimate in flight (idle on the ground resets it)
        est = w_log.wind_estimate_m_s
        flying = np.flatnonzero(np.any(est != 0.0, axis=1)) if est is not None else []
        learnt = est[flying[-1]] if est is not None and len(flying) else None
        print(f"  wind {wind[0]:g},{wind[1]:g} m/s: {'pass' if w_check.passed else 'FAIL'}; "
              f"max |ratio - 1| {100 * w_worst:.2f} %; tracking max "
              f"{w_check.tracking_error_max_m:.2f} m; tilt max {w_check.max_tilt_deg:.1f} deg"
              + ("" if learnt is None else f"; learnt wind {learnt[0]:.2f},{learnt[1]:.2f} m/s"
                 " (at touchdown)"))
        for reason in w_check.reasons:
            print(f"    - {reason}")
    print(f"\nsummary: speed-up {sim_s / best:.0f}x (target >= 50x); max |ratio - 1| "
          f"{100 * worst:.2f} % (benchmark), {100 * ex_worst:.2f} % (example), "
          f"{100 * wind_worst:.2f} % (example in wind); target {100 * RATIO_TARGET:g} %")
    if args.profile:
        prof = cProfile.Profile()
        prof.enable()
        fly(traj, args.airframe)
        prof.disable()
        pstats.Stats(prof).sort_stats("tottime").print_stats(12)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
