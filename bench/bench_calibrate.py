"""Benchmark: a profile calibrated on one SITL flight predicts another flight's legs.

Two steps. `--fly DIR` plans a few missions (ground users only, all served: other
distances, c_U 5-10 m/s, H 30-80 m) with `plan-mission` and flies each in ArduCopter
SITL (default copter.parm, speed-up 10), keeping beside each plan its tlog and the
autopilot's dataflash log (`NAME.plan`, `NAME.summary.json`, `NAME.tlog`, `NAME.bin`).
Then, over the dataflash logs found in DIR (tests/data/flightlogs holds flight A and
B-D cut down), every ordered pair (calibrate on one flight, predict another) and
leave-one-out over all: the worst leg's and the mission total's prediction error before
and after calibration, from two priors: the built-in `arducopter` profile (itself
measured on flight A) and a naive one (limits off by 20-40 %, no overheads).

    ARDUPILOT_SITL=.../arducopter python bench/bench_calibrate.py --fly /tmp/flights
    python bench/bench_calibrate.py --flights tests/data/flightlogs \\
        --out docs/results/calibrate-bench.md
    python bench/bench_calibrate.py --speed tests/data/flightlogs   # the fit's loss
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
from pathlib import Path
from typing import Any

import yaml

REPO = Path(__file__).resolve().parents[1]
HOME = {"lat_deg": -35.363262, "lon_deg": 149.165237, "alt_amsl_m": 584.0}

# (name, c_U m/s, H m, ground users as (east, north, hold-forcing data Mbit))
MISSIONS: tuple[tuple[str, float, float, tuple[tuple[float, float, float], ...]], ...] = (
    ("B", 7.0, 30.0, ((60, 40, 20), (200, 90, 50), (130, -160, 30), (-40, -90, 80),
                      (-220, 30, 40))),
    ("C", 5.0, 80.0, ((-90, 110, 20), (-30, 230, 60), (150, 140, 30), (80, -40, 40))),
    ("D", 9.0, 60.0, ((250, 0, 30), (260, 180, 20), (40, 260, 60), (-180, 120, 30),
                      (-120, -200, 50), (100, -120, 20))),
)


def _scenario(speed: float, alt: float, users: Any) -> dict[str, Any]:
    return {
        "origin": HOME,
        "uav": {"altitude_m": alt, "speed_m_s": speed, "profile": "arducopter"},
        "planner": {"algorithm": "exact", "seed": 1, "end": "rtl"},
        "users": [{"id": f"u{k + 1}", "kind": "ground", "enu_m": [e, n, 0],
                   "data_mbit": d, "endurance_s": 2000} for k, (e, n, d) in enumerate(users)],
    }


def fly(out: Path, binary: str, speedup: float) -> None:
    """Plan and fly every mission of MISSIONS into `out` (skips those already flown)."""
    import json

    from planner.cli.plan import main as plan_main
    from planner.flown.sitl import fly_in_sitl, run_sitl
    from planner.mavlink.plan_file import load_mission

    out.mkdir(parents=True, exist_ok=True)
    for name, speed, alt, users in MISSIONS:
        plan = out / f"{name}.plan"
        if (out / f"{name}.bin").is_file():
            continue
        (out / f"{name}.yaml").write_text(yaml.safe_dump(_scenario(speed, alt, users)))
        if plan_main([str(out / f"{name}.yaml"), "-o", str(plan), "-q"]) != 0:
            raise SystemExit(f"plan-mission failed on {name}")
        summary = json.loads((out / f"{name}.summary.json").read_text())
        mp = load_mission(plan)
        with run_sitl(binary, home=mp.home, speedup=speedup) as sitl:
            flight = fly_in_sitl(mp, sitl, out / f"{name}.tlog",
                                 expected_s=summary["mission_duration_s"])
            logs = sorted((sitl.workdir / "logs").glob("*.BIN"))
            if not logs:
                raise SystemExit(f"{name}: the SITL wrote no dataflash log")
            shutil.copyfile(logs[-1], out / f"{name}.bin")
        print(f"{name}: flown in {flight.wall_s:.0f} s wall, {flight.sim_duration_s:.0f} s "
              "simulated", file=sys.stderr)


def _flights(folder: Path) -> dict[str, Any]:
    """name -> legs of each flight: DIR/*.bin(.xz), their own mission (CMD)."""
    from planner.flown.calibrate import flight_legs
    from planner.flown.logs import read_flight_log

    out: dict[str, Any] = {}
    for path in sorted([*folder.glob("*.bin"), *folder.glob("*.bin.xz")]):
        name = path.name.split(".")[0]
        if name in out:
            continue
        flown = read_flight_log(path)
        out[name] = flight_legs(flown, flown.items, name)
    return out


def _naive() -> Any:
    """A prior that knows nothing measured: the arducopter limits off by 20-40 %, no
    overheads (nor a turn term, nor a headwind term), no landing detection (what a user
    starting from the docs might write)."""
    from planner.profiles import PROFILES, profile_with

    return profile_with(PROFILES["arducopter"], name="naive", max_accel_m_s2=3.5,
                        max_jerk_m_s3=2.0, climb_speed_m_s=3.0, descent_speed_m_s=1.0,
                        rtl_speed_m_s=8.0, waypoint_overhead_s=0.0, waypoint_turn_s=0.0,
                        headwind_s_per_m_s=0.0, takeoff_overhead_s=0.0, land_detect_s=0.0)


def calibrate(folder: Path) -> str:
    """The benchmark table (markdown): every calibrate-on-one, predict-another pair."""
    from planner.flown.calibrate import HeldOut, fit_profile, leave_one_out
    from planner.profiles import PROFILES

    flights = _flights(folder)
    lines = [f"flights: {', '.join(flights)} (from {folder})", ""]
    for prior in (PROFILES["arducopter"], _naive()):
        lines += [f"### prior `{prior.name}`", "",
                  "| fitted on | predicts | legs | worst leg before | worst leg after | "
                  "total before | total after |", "|---|---|---|---|---|---|---|"]
        worst_leg = worst_total = 0.0
        for fit_name, fit_legs in flights.items():
            fit = fit_profile(fit_legs, prior)
            for name, legs in flights.items():
                if name == fit_name:
                    continue
                ho = HeldOut(name, fit, tuple(legs))
                after = max(abs(e) for e in ho.errors())
                before = max(abs(e) for e in ho.errors(prior))
                worst_leg, worst_total = max(worst_leg, after), max(worst_total,
                                                                    abs(ho.total_error()))
                lines.append(f"| {fit_name} | {name} | {len(legs)} | {100 * before:.2f} % | "
                             f"{100 * after:.2f} % | {100 * ho.total_error(prior):+.2f} % | "
                             f"{100 * ho.total_error():+.2f} % |")
        lines += ["", f"worst over all pairs: leg {100 * worst_leg:.2f} % (target 3 %), "
                  f"mission total {100 * worst_total:.2f} % (target 2 %)", ""]
        if len(flights) >= 3:
            lines += ["leave-one-out (fit on all others):", ""]
            for ho in leave_one_out(flights, prior):
                lines.append(f"- {ho.flight}: worst leg {100 * max(map(abs, ho.errors())):.2f} "
                             f"%, total {100 * ho.total_error():+.2f} %")
            lines.append("")
    return "\n".join(lines)


def speed(folder: Path, repeats: int = 200) -> str:
    """How long the fit's loss takes to time every leg of the flights in `folder`: all
    at once (`predict_all`, what `fit_profile` uses) against leg by leg (`predict_s`,
    the baseline, measured in the same run), and one whole fit."""
    import time

    import numpy as np

    from planner.flown.calibrate import fit_profile, predict_all, predict_s
    from planner.profiles import PROFILES

    legs = [lg for flight in _flights(folder).values() for lg in flight]
    prior = PROFILES["arducopter"]
    t0 = time.perf_counter()
    for _ in range(repeats):
        alone = [predict_s(lg, prior) for lg in legs]
    t1 = time.perf_counter()
    for _ in range(repeats):
        together = predict_all(legs, prior)
    t2 = time.perf_counter()
    if not np.array_equal(np.array(alone), together):
        raise SystemExit("predict_all and predict_s disagree")
    fit = fit_profile(legs, prior)
    t3 = time.perf_counter()
    per_alone, per_all = (t1 - t0) / repeats, (t2 - t1) / repeats
    return (f"{len(legs)} legs of {folder}: leg by leg {1e3 * per_alone:.2f} ms, all at "
            f"once {1e3 * per_all:.2f} ms per loss ({per_alone / per_all:.2f} x faster); "
            f"one fit: {fit.iterations} iterations in {t3 - t2:.1f} s")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--fly", type=Path, metavar="DIR", help="plan and fly the missions into DIR")
    p.add_argument("--flights", type=Path, metavar="DIR", help="calibrate on the flights in DIR")
    p.add_argument("--speedup", type=float, default=10.0)
    p.add_argument("--out", type=Path, help="also write the table (markdown) here")
    p.add_argument("--speed", type=Path, metavar="DIR",
                   help="time the fit's loss on the flights in DIR against leg by leg")
    args = p.parse_args(argv)
    if args.speed:
        print(speed(args.speed))
    if args.fly:
        binary = os.environ.get("ARDUPILOT_SITL", "")
        if not binary:
            raise SystemExit("set ARDUPILOT_SITL to the arducopter SITL binary")
        fly(args.fly, binary, args.speedup)
    if args.flights:
        table = calibrate(args.flights)
        print(table)
        if args.out:
            args.out.write_text("# calibrate-profile benchmark\n\n"
                                "`python bench/bench_calibrate.py --flights "
                                "tests/data/flightlogs`\n\n" + table + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
