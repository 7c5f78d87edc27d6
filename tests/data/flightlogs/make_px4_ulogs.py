"""Fly the small PX4 SIH mission flights of this folder and keep their ULogs.

Each NAME.yaml is planned with plan-mission --autopilot px4 (NAME.plan, NAME.summary.json)
and flown on PX4 SIH (PX4_SITL_DIR, the build folder) at the plan's home, in lockstep at
a speed-up of 5, by the runner validate-mission --sitl uses (planner.flown.px4). PX4's
logger logs only the topics `read_ulog` reads (the run folder's logger_topics.txt), the
global position at 5 Hz (the local one, whose velocity the reader no longer uses,
at 1 Hz), so that a 2-minute flight's ULog stays under 300 kB.

    PX4_SITL_DIR=.../build/px4_sitl_default python tests/data/flightlogs/make_px4_ulogs.py \
        tests/data/flightlogs/px4-sih-A.yaml ...
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

# uORB topic -> logging interval (ms; 0 every message): what read_ulog reads
TOPICS = {"vehicle_status": 0, "home_position": 0, "mission_result": 0,
          "vehicle_land_detected": 0, "vehicle_local_position": 1000,
          "vehicle_global_position": 200}


def make(src: Path, build: str, speedup: float) -> Path:
    """Plan `src` for PX4, fly it on PX4 SIH, keep NAME.ulg beside it; its path."""
    from planner.cli.plan import main as plan_main
    from planner.flown.px4 import fly_in_px4, run_px4_sitl
    from planner.mavlink.plan_file import load_mission

    plan_path = src.with_suffix(".plan")
    assert plan_main([str(src), "-o", str(plan_path), "--autopilot", "px4", "-q"]) == 0
    plan = load_mission(plan_path)
    summary = json.loads(plan_path.with_suffix(".summary.json").read_text())
    expected = float(summary["mission_duration_s"])
    ulog = src.with_suffix(".ulg")
    with run_px4_sitl(build, home=plan.home, speedup=speedup, logger_topics=TOPICS) as px4:
        flight = fly_in_px4(plan, px4, ulog, expected_s=expected)
    print(f"{ulog}: {ulog.stat().st_size / 1e3:.0f} kB, upload verified "
          f"{flight.upload.verified}, {flight.sim_duration_s:.1f} s simulated")
    return ulog


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenarios", type=Path, nargs="+", help="NAME.yaml files")
    parser.add_argument("--speedup", type=float, default=5.0)
    args = parser.parse_args()
    build = os.environ.get("PX4_SITL_DIR")
    if not build:
        print("set PX4_SITL_DIR to PX4's build/px4_sitl_default", file=sys.stderr)
        return 2
    for src in args.scenarios:
        make(src, build, args.speedup)
    return 0


if __name__ == "__main__":
    sys.exit(main())
