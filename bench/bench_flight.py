"""Benchmark: how much faster than real time the JSBSim flight check runs.

A ~6-minute mission (ArduCopter profile, eight stops over 600 m, 5 s hovers) flown
by quad_x at 200 Hz; prints simulated time, wall time and the speed-up factor (target:
at least 50x on the 2-core reference machine).

    PYTHONPATH=. python bench/bench_flight.py [--repeat N] [--profile] [--airframe NAME]
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import time

from planner.flight import check_flight, fly
from planner.motion import Stop, Trajectory, build_trajectory, get_profile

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
    if args.profile:
        prof = cProfile.Profile()
        prof.enable()
        fly(traj, args.airframe)
        prof.disable()
        pstats.Stats(prof).sort_stats("tottime").print_stats(12)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
