"""Benchmark of planner.motion: the U = 1000 travel-time matrix against ruckig per leg.

Run from the repository root: `python bench/bench_motion.py [--users 1000] [--subset 2000]`.
The ruckig baseline times `ruckig_segment` on a random subset of the legs and
extrapolates to the full (U+1)^2 matrix; the closed form is also checked against it.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from planner.motion import (
    PROFILES,
    Stop,
    build_trajectory,
    path_limits,
    ruckig_segment,
    travel_time_matrix,
)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--users", type=int, default=1000)
    parser.add_argument("--subset", type=int, default=2000, help="legs timed with ruckig")
    parser.add_argument("--profile", default="arducopter", choices=sorted(PROFILES))
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    profile = PROFILES[args.profile]
    rng = np.random.default_rng(args.seed)
    altitude = 100.0
    start = np.array([0.0, 0.0, 0.0])
    hover = np.column_stack(
        [rng.uniform(-2000.0, 2000.0, (args.users, 2)), np.full(args.users, altitude)]
    )

    times = []
    for _ in range(5):
        t0 = time.perf_counter()
        matrix = travel_time_matrix(start, hover, altitude, profile)
        times.append(time.perf_counter() - t0)
    n_legs = matrix.size
    print(f"profile {profile.name}, U = {args.users}: matrix {matrix.shape}, {n_legs} legs")
    print(
        f"travel_time_matrix: first call {times[0] * 1e3:.1f} ms, "
        f"best of 5 {min(times) * 1e3:.1f} ms ({min(times) / n_legs * 1e9:.0f} ns/leg)"
    )

    # ruckig baseline on a random subset of hover-to-hover legs (same closed-form inputs)
    nodes = np.vstack([[start[0], start[1], altitude], hover])
    i = rng.integers(1, len(nodes), args.subset)
    k = rng.integers(1, len(nodes), args.subset)
    keep = i != k
    i, k = i[keep], k[keep]
    delta = nodes[k] - nodes[i]
    h = np.hypot(delta[:, 0], delta[:, 1])
    v, a, j = path_limits(h, delta[:, 2], profile)
    dist = np.hypot(h, delta[:, 2])
    t0 = time.perf_counter()
    ruck = np.array([ruckig_segment(float(d), float(v), float(a), float(j)).duration for d in dist])
    per_leg = (time.perf_counter() - t0) / len(dist)
    estimate = per_leg * n_legs
    print(
        f"ruckig per leg: {per_leg * 1e6:.1f} us/leg on {len(dist)} legs, "
        f"so about {estimate:.1f} s for the full matrix"
    )
    print(f"speed-up of the closed form: {estimate / min(times):.0f}x")
    closed = matrix[i, k] - profile.waypoint_overhead_s
    print(f"closed form vs ruckig on the subset: max |diff| {np.abs(closed - ruck).max():.2e} s")

    # Trajectory: build and evaluate a 50-stop mission
    order = rng.permutation(args.users)[:50]
    stops = [Stop(f"u{n}", tuple(hover[n]), 10.0) for n in order]
    t0 = time.perf_counter()
    traj = build_trajectory(start, stops, altitude, profile)
    build_s = time.perf_counter() - t0
    probe = np.linspace(0.0, traj.duration_s, 20000)
    t0 = time.perf_counter()
    for t in probe:
        traj.state_at(float(t))
    state_us = (time.perf_counter() - t0) / len(probe) * 1e6
    t0 = time.perf_counter()
    samples = traj.sample(0.005)
    sample_ms = (time.perf_counter() - t0) * 1e3
    print(
        f"build_trajectory, 50 stops: {build_s * 1e3:.1f} ms ({traj.duration_s:.0f} s mission); "
        f"state_at {state_us:.1f} us/call; sample(5 ms) {len(samples[0])} points "
        f"in {sample_ms:.1f} ms"
    )


if __name__ == "__main__":
    main()
