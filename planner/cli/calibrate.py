"""`calibrate-profile`: fit the vehicle profile to flown legs and print it for users.yaml."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

from planner.cli.common import (
    EXIT_OK,
    atomic_write,
    percent_progress,
    refuse_overwriting,
    run_guarded,
    stderr_bar,
    wind_argument,
)
from planner.errors import MissionFileError

DESCRIPTION = """\
Fit the profile's limits and overheads (acceleration, jerk, climb and descent speed,
RTL speed, per-waypoint and take-off overheads, landing detection, and with --wind the
top airspeed) to the legs of one
or more flights, print the fitted profile as YAML (the `uav:` overrides users.yaml
takes, and the fields it cannot take as a profile block), and each leg's prediction
error before and after. With two flights or more, also leave-one-out: fit on all but
one flight and predict that one, for each in turn (a fit judged on its own data proves
nothing).

Each --log is a .tlog, .bin, .bin.xz or PX4 .ulg. Its legs come from the mission in the
log (a dataflash log's CMD, a tlog's MISSION_ITEM_INT when a ground station downloaded
the mission on that link; a ULog holds none), or from the --plan given with it (--plan
repeats, one per --log in order, or one for all). The cruise speed of each leg is the one
the mission commanded (DO_CHANGE_SPEED); RTL flies at the fitted RTL speed (WPNAV_SPEED).
"""

EPILOG = """\
examples:
  calibrate-profile --log flight1.bin --log flight2.bin.xz
  calibrate-profile --log flight.tlog --plan mission.plan -o fitted.yaml

exit codes: 0 fitted, 2 bad input (a log that is not a log, a log without a mission and
no --plan, a plan that is not the log's mission), 1 any other failure, 130 interrupted
(Ctrl-C; nothing written).
"""


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="calibrate-profile", description=DESCRIPTION,
                                epilog=EPILOG,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--log", type=Path, action="append", required=True, metavar="FLIGHT",
                   help="a flight log (.tlog, .bin, .bin.xz, .ulg); repeat for several flights")
    p.add_argument("--plan", type=Path, action="append", default=[], metavar="MISSION",
                   help="the mission.plan a log flew (one per --log, or one for all)")
    p.add_argument("--profile", default="arducopter",
                   help="the profile to start from (and fall back to where the legs cannot "
                   "tell a field); default arducopter")
    p.add_argument("--wind", type=wind_argument, metavar="SPEED[@FROM_DEG]",
                   help="the wind the logs were flown in (at 60 m, as users.yaml's wind:); "
                   "legs flown in wind fit max_airspeed_m_s, the top airspeed")
    p.add_argument("-o", "--output", type=Path, help="also write the YAML to this file")
    p.add_argument("-q", "--quiet", action="store_true", help="the YAML only, no tables")
    return p


def _load(args: argparse.Namespace) -> dict[str, Any]:
    """name -> legs of every log (reading each with progress on stderr)."""
    from planner.flown.calibrate import flight_legs, items_from_plan
    from planner.flown.compare import match_log_mission
    from planner.flown.logs import read_flight_log
    from planner.mavlink.plan_file import load_mission
    from planner.wind import CALM, Wind

    logs: list[Path] = args.log
    plans: list[Path] = args.plan
    if plans and len(plans) not in (1, len(logs)):
        raise MissionFileError(f"--plan: give one plan for all logs or one per --log "
                               f"({len(logs)}), not {len(plans)}")
    for opt, paths in (("--log", logs), ("--plan", plans)):
        for path in paths:
            refuse_overwriting({"-o": args.output}, {opt: path})
    flights: dict[str, Any] = {}
    for k, log in enumerate(logs):
        plan_path = plans[k if len(plans) > 1 else 0] if plans else None
        plan = load_mission(plan_path) if plan_path is not None else None
        bar = stderr_bar(total=100, desc=f"reading {log.name}",
                         disable=True if args.quiet else None,
                         bar_format="{desc}: {percentage:3.0f}%|{bar}| [{elapsed}]")
        try:
            flown = read_flight_log(log, None if plan is None else plan.home,
                                    progress=percent_progress(bar))
        finally:
            bar.close()
        for note in flown.notes:  # what the reader skipped, one line each
            print(f"note: {log}: {note}", file=sys.stderr)
        if plan is not None:
            problems = match_log_mission(plan, flown)
            if problems:
                raise MissionFileError(f"{log}: holds a different mission than {plan_path}: "
                                       + "; ".join(problems[:4]))
            items = items_from_plan(plan)
        elif [it for it in flown.items if it.seq > 0]:
            items = flown.items
        else:
            raise MissionFileError(f"{log}: the log holds no mission (no CMD / "
                                   "MISSION_ITEM_INT); give the plan it flew with --plan")
        name = log.name
        while name in flights:
            name += "'"
        wind = CALM if args.wind is None else Wind(args.wind[0], args.wind[1])
        try:
            flights[name] = flight_legs(flown, items, name, wind)
        except ValueError as exc:
            raise MissionFileError(f"{log}: {exc}") from None
    return flights


def profile_yaml(profile: Any, flights: int, legs: int, in_wind: bool = False) -> str:
    """The fitted profile as YAML: `uav:` overrides for users.yaml, then the rest; the top
    airspeed only when legs flown in wind (`in_wind`) fitted it."""
    from planner.flown.calibrate import FITTED, USERS_YAML_FIELDS

    lines = [f"# calibrate-profile: fitted on {legs} legs of {flights} flight(s), "
             f"from the {profile.source.split()[0]} profile",
             "# users.yaml (the cruise speed c_U stays uav.speed_m_s: the mission commands it)",
             "uav:", f"  profile: {profile.source.split()[0]}"]
    lines += [f"  {f}: {getattr(profile, f):.3f}" for f in USERS_YAML_FIELDS
              if getattr(profile, f) is not None and (in_wind or f != "max_airspeed_m_s")]
    rest = [f for f in FITTED if f not in USERS_YAML_FIELDS]  # all fitted in any air
    lines += ["", "# users.yaml cannot take these (VehicleProfile fields: a profile of",
              "# planner/profiles.py, e.g. VehicleProfile(..., **this block)):",
              "profile:", f"  name: {profile.name}"]
    lines += [f"  {f}: {getattr(profile, f):.3f}" for f in rest]
    return "\n".join(lines) + "\n"


def _table(title: str, legs: Any, before: Any, after: Any) -> list[str]:
    from planner.flown.calibrate import predict_s

    out = [title, f"{'flight':<24} {'leg':<16} {'flown s':>8} {'before s':>8} {'err':>7} "
           f"{'after s':>8} {'err':>7}"]
    for lg in legs:
        b, a = predict_s(lg, before), predict_s(lg, after)
        eb, ea = 100 * (b / lg.flown_s - 1), 100 * (a / lg.flown_s - 1)
        out.append(f"{lg.flight:<24} {lg.name:<16} {lg.flown_s:8.2f} {b:8.2f} {eb:+6.2f}% "
                   f"{a:8.2f} {ea:+6.2f}%")
    return out


# an overhead the autopilot adds to a leg, at most this (a minute is no overhead, it is
# a log the model does not explain)
MAX_OVERHEAD_S = 60.0


def fit_problems(profile: Any, in_wind: bool) -> list[str]:
    """The fitted terms outside what users.yaml accepts (the scenario schema's ranges; an
    overhead within 0..MAX_OVERHEAD_S): `term = value, outside lo..hi` each."""
    from planner.flown.calibrate import FITTED
    from planner.scenario import ACCEL_RANGE_M_S2, JERK_RANGE_M_S3, SPEED_RANGE_M_S

    ranges = {"max_accel_m_s2": ACCEL_RANGE_M_S2, "max_jerk_m_s3": JERK_RANGE_M_S3}
    out = []
    for term, how in FITTED.items():
        value = getattr(profile, term)
        if value is None or (term == "max_airspeed_m_s" and not in_wind):
            continue
        lo, hi = (0.0, MAX_OVERHEAD_S) if how == "add" else ranges.get(term, SPEED_RANGE_M_S)
        if not (math.isfinite(value) and lo <= value <= hi):
            out.append(f"{term} = {value:g}, outside {lo:g}..{hi:g}")
    return out


def _run(args: argparse.Namespace) -> int:
    from planner.flown.calibrate import fit_profile, leave_one_out, predict_s
    from planner.profiles import get_profile

    try:
        prior = get_profile(args.profile)
    except ValueError as exc:
        raise MissionFileError(f"--profile: {exc}") from None
    flights = _load(args)
    legs = [lg for ls in flights.values() for lg in ls]
    names = ", ".join(str(log) for log in args.log)
    try:
        fit = fit_profile(legs, prior)
    except ValueError as exc:  # legs the closed form cannot time
        raise MissionFileError(f"{names}: {exc}; nothing written") from None
    in_wind = any(lg.wind.speed_m_s > 0.0 for lg in legs)
    if problems := fit_problems(fit.profile, in_wind):
        raise MissionFileError(f"{names}: the fit is not a vehicle ({'; '.join(problems)}): "
                               "these legs do not determine it; nothing written")
    text = profile_yaml(fit.profile, len(flights), len(legs), in_wind=in_wind)
    print(text, end="")
    if args.output is not None:
        with atomic_write(args.output) as fh:
            fh.write(text)
    if args.quiet:
        return EXIT_OK
    print()
    print("\n".join(_table(f"fitted on all {len(flights)} flight(s): its own data (this "
                           "says how well it fits, not how well it predicts)", legs, prior,
                           fit.profile)))
    if len(flights) >= 2:
        print()
        print("leave-one-out: each flight predicted by the profile fitted on the others")
        for ho in leave_one_out(flights, prior):
            print()
            print("\n".join(_table(f"held out {ho.flight}", ho.legs, prior, ho.fit.profile)))
            worst = max(abs(e) for e in ho.errors())
            print(f"{ho.flight}: worst leg {100 * worst:.2f} %, mission total "
                  f"{100 * ho.total_error():+.2f} % (before: worst "
                  f"{100 * max(abs(e) for e in ho.errors(prior)):.2f} %, total "
                  f"{100 * ho.total_error(prior):+.2f} %)")
    else:
        print("\none flight: no leave-one-out (give two --log or more to judge the fit on "
              "a flight it has not seen)")
    total = sum(lg.flown_s for lg in legs)
    pred = sum(predict_s(lg, fit.profile) for lg in legs)
    print(f"\nall legs: flown {total:.2f} s, predicted {pred:.2f} s after the fit")
    return EXIT_OK


def main(argv: list[str] | None = None) -> int:
    """Console entry point of calibrate-profile."""
    args = _parser().parse_args(argv)
    return run_guarded(lambda: _run(args), bad_input=(MissionFileError,))


if __name__ == "__main__":
    sys.exit(main())
