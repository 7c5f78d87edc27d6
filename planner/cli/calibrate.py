"""`calibrate-profile`: fit the vehicle profile to flown legs and print it for users.yaml."""

from __future__ import annotations

import argparse
import math
import os
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from planner.cli.common import (
    EXIT_OK,
    atomic_write,
    percent_progress,
    refuse_overwriting,
    run_guarded,
    stderr_bar,
    whole_number,
    wind_argument,
)
from planner.errors import MissionFileError

if TYPE_CHECKING:
    from planner.wind import Wind

DESCRIPTION = """\
Fit the profile's limits and overheads (acceleration, jerk, climb and descent speed,
RTL speed, per-waypoint and take-off overheads, landing detection, and for legs flown
in wind the top airspeed) to the legs of one or more flights, print the fitted profile
as YAML (the `uav:` overrides users.yaml takes, and the fields it cannot take as a
profile block), and each leg's prediction error before and after. With two flights or
more, also leave-one-out: fit on all but one flight and predict that one, for each in
turn (a fit judged on its own data proves nothing).

Each --log is a .tlog, .bin, .bin.xz or PX4 .ulg. Its legs come from the mission in the
log (a dataflash log's CMD, a tlog's MISSION_ITEM_INT when a ground station downloaded
the mission on that link; a ULog holds none), or from the --plan given with it (--plan
repeats, one per --log in order, or one for all). The cruise speed of each leg is the one
the mission commanded (DO_CHANGE_SPEED); RTL flies at the fitted RTL speed (WPNAV_SPEED).
The legs are timed in --wind, or else in the wind each --plan was planned in (its
mission.summary.json beside it; a note on stderr says so), or else in still air.

Where the logs hold the battery (tlog BATTERY_STATUS or SYS_STATUS, dataflash BAT, ULog
battery_status), it also fits the power terms from the steady parts of each flight:
hover_w from the holds, P(V) = hover_w + forward_w_s3_m3 V^3 from the cruise at airspeed
V, and W per m/s of climb (take-off) and of descent (landing); printed with each part's
error, and with two flights or more judged by leave-one-out as the timing terms are.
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
                   help="the wind the logs were flown in (at 60 m, as users.yaml's wind:), "
                   "for every log; without it, each --plan's summary says the wind it was "
                   "planned in (still air without a plan); --wind 0 for still air. Legs "
                   "flown in wind fit max_airspeed_m_s, the top airspeed")
    p.add_argument("--keep", action="append", default=[], metavar="FIELD",
                   help="a profile field not to fit, kept at --profile's value (e.g. "
                   "climb_speed_m_s, a parameter default the legs cannot separate from "
                   "the take-off overhead); repeat for several")
    p.add_argument("--jobs", type=whole_number(1), metavar="J",
                   help="local processes for the leave-one-out fits (default: the cores)")
    p.add_argument("-o", "--output", type=Path, help="also write the YAML to this file")
    p.add_argument("-q", "--quiet", action="store_true", help="the YAML only, no tables")
    return p


def _load(args: argparse.Namespace) -> tuple[dict[str, Any], dict[str, Any]]:
    """name -> legs of every log (reading each with progress on stderr), and name ->
    its power samples, or the reason it has none (a str)."""
    from planner.flown.calibrate import flight_legs, items_from_plan, power_samples
    from planner.flown.compare import match_log_mission
    from planner.flown.logs import read_flight_log
    from planner.mavlink.plan_file import load_mission

    logs: list[Path] = args.log
    plans: list[Path] = args.plan
    if plans and len(plans) not in (1, len(logs)):
        raise MissionFileError(f"--plan: give one plan for all logs or one per --log "
                               f"({len(logs)}), not {len(plans)}")
    for opt, paths in (("--log", logs), ("--plan", plans)):
        for path in paths:
            refuse_overwriting({"-o": args.output}, {opt: path})
    flights: dict[str, Any] = {}
    power: dict[str, Any] = {}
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
        wind = _flight_wind(args.wind, plan_path, log)
        try:
            flights[name] = flight_legs(flown, items, name, wind)
        except ValueError as exc:
            raise MissionFileError(f"{log}: {exc}") from None
        try:
            power[name] = power_samples(flown, items, name, wind)
        except ValueError as exc:  # no battery: the timing is still fitted
            power[name] = str(exc)
    return flights, power


def _flight_wind(given: tuple[float, float] | None, plan_path: Path | None,
                 log: Path) -> Wind:
    """The wind a log's legs are timed in: --wind when given; else the wind its plan's
    summary (beside the plan) was planned in, said on stderr; else still air. A flight
    in wind timed as in still air would fit its headwind legs as a slow vehicle."""
    from planner.cli.validate import _load_summary, _summary_path
    from planner.flight.validate import summary_wind
    from planner.wind import CALM, Wind

    if given is not None:
        return Wind(given[0], given[1])
    if plan_path is None or not _summary_path(plan_path).exists():
        return CALM
    path = _summary_path(plan_path)
    try:
        wind = summary_wind(_load_summary(path), str(path))
    except MissionFileError as exc:  # the wind is all it is read for: say how to skip it
        raise MissionFileError(f"{exc} (calibrate-profile reads it for the wind the "
                               "flight was planned in; --wind gives it instead)") from None
    if not wind.calm:
        print(f"note: {log}: legs timed in the wind its plan was made for, "
              f"{wind.describe()} ({path}); --wind says otherwise (--wind 0: still air)",
              file=sys.stderr)
    return wind


# the power model's terms written into users.yaml's uav.power (planner.power.PowerModel)
POWER_YAML_FIELDS = ("blade_profile_w", "induced_w", "tip_speed_m_s", "induced_velocity_m_s",
                     "parasite_w_s3_m3", "climb_w_s_m", "descent_w_s_m", "takeoff_ground_w",
                     "landing_ground_w")


def profile_yaml(profile: Any, flights: int, legs: int, in_wind: bool = False,
                 power: Any = None) -> str:
    """The fitted profile as YAML: `uav:` overrides for users.yaml, then the rest; the top
    airspeed only when legs flown in wind (`in_wind`) fitted it; `power` (a PowerModel
    fitted on the battery) as `uav.power`."""
    from planner.flown.calibrate import FITTED, USERS_YAML_FIELDS

    lines = [f"# calibrate-profile: fitted on {legs} legs of {flights} flight(s), "
             f"from the {profile.source.split()[0]} profile",
             "# users.yaml (the cruise speed c_U stays uav.speed_m_s: the mission commands it)",
             "uav:", f"  profile: {profile.source.split()[0]}"]
    lines += [f"  {f}: {getattr(profile, f):.3f}" for f in USERS_YAML_FIELDS
              if getattr(profile, f) is not None and (in_wind or f != "max_airspeed_m_s")]
    if power is not None:
        lines += ["  power:  # fitted on the battery (planner.power.PowerModel, docs/energy.md)"]
        lines += [f"    {f}: {getattr(power, f):.6g}" for f in POWER_YAML_FIELDS]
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
# the waypoint overhead's change per m/s of commanded speed, at most this either way
# (px4 fits -0.28 s per m/s; 1 s per m/s would be 10 s between 0 and 10 m/s)
MAX_SPEED_TERM_S_PER_M_S = 1.0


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
        if how == "add":
            lo, hi = 0.0, MAX_OVERHEAD_S
        elif how == "signed":
            lo, hi = -MAX_SPEED_TERM_S_PER_M_S, MAX_SPEED_TERM_S_PER_M_S
        else:
            lo, hi = ranges.get(term, SPEED_RANGE_M_S)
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
    from planner.flown.calibrate import FITTED

    unknown = sorted(set(args.keep) - set(FITTED))
    if unknown:
        raise MissionFileError(f"--keep: {', '.join(unknown)} is not fitted; fitted fields: "
                               f"{', '.join(FITTED)}")
    fields = tuple(f for f in FITTED if f not in args.keep)
    flights, power = _load(args)
    legs = [lg for ls in flights.values() for lg in ls]
    names = ", ".join(str(log) for log in args.log)
    bar = stderr_bar(total=100, desc=f"fitting the profile on {len(legs)} legs",
                     disable=True if args.quiet else None,
                     bar_format="{desc}: {percentage:3.0f}%|{bar}| [{elapsed}]")
    try:
        fit = fit_profile(legs, prior, fields, progress=percent_progress(bar))
    except ValueError as exc:  # legs the closed form cannot time
        raise MissionFileError(f"{names}: {exc}; nothing written") from None
    finally:
        bar.close()
    in_wind = any(lg.wind.speed_m_s > 0.0 for lg in legs)
    if problems := fit_problems(fit.profile, in_wind):
        raise MissionFileError(f"{names}: the fit is not a vehicle ({'; '.join(problems)}): "
                               "these legs do not determine it; nothing written")
    power_fit, power_lines = power_report(power)
    model = None
    if power_fit is not None and prior.power is not None:
        from planner.flown.calibrate import power_model_from_fit

        samples = [sm for ss in power.values() if not isinstance(ss, str) for sm in ss]
        model = power_model_from_fit(power_fit, prior.power, samples)
    text = profile_yaml(fit.profile, len(flights), len(legs), in_wind=in_wind, power=model)
    if power_fit is not None and model is None:
        text += power_yaml(power_fit)
    print(text, end="")
    if args.quiet:
        _write_yaml(args.output, text)
        return EXIT_OK
    print()
    print("\n".join(_table(f"fitted on all {len(flights)} flight(s): its own data (this "
                           "says how well it fits, not how well it predicts)", legs, prior,
                           fit.profile)))
    if len(flights) >= 2:
        bar = stderr_bar(total=len(flights), unit="fit",
                         desc="leave-one-out: each flight by a fit on the others")

        def fitted(done: int, _total: int) -> None:
            bar.update(done - bar.n)

        try:
            held = leave_one_out(flights, prior, fields, jobs=args.jobs or os.cpu_count() or 1,
                                 progress=fitted)
        finally:
            bar.close()
        print()
        print("leave-one-out: each flight predicted by the profile fitted on the others")
        for ho in held:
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
    print()
    print("\n".join(power_lines))
    _write_yaml(args.output, text)  # at the end: a Ctrl-C before it writes nothing
    return EXIT_OK


def _write_yaml(path: Path | None, text: str) -> None:
    if path is not None:
        with atomic_write(path) as fh:
            fh.write(text)


def power_yaml(fit: Any) -> str:
    """The fitted power terms as YAML comments, for a profile without a power model to
    carry them (the --profile's `power` is None)."""
    def num(x: float | None) -> str:
        return "null" if x is None else f"{x:.4g}"

    return ("\n# power terms fitted on the battery (calibrate-profile; for the vehicle's "
            "power model):\n"
            f"#   hover_w: {num(fit.hover_w)}            # W, in a hold\n"
            f"#   forward_w_s3_m3: {num(fit.forward_w_s3_m3)}  # P(V) = hover_w + this V^3, "
            "V airspeed m/s\n"
            f"#   climb_w_s_m: {num(fit.climb_w_s_m)}       # W per m/s of climb\n"
            f"#   descent_w_s_m: {num(fit.descent_w_s_m)}     # W per m/s of descent\n")


def _power_table(title: str, samples: Any, fit: Any) -> list[str]:
    from planner.flown.calibrate import predict_power_w

    out = [title, f"{'flight':<24} {'part':<18} {'kind':<8} {'s':>6} {'air m/s':>7} "
           f"{'vz m/s':>6} {'flown W':>8} {'model W':>8} {'err':>7}"]
    for sm in samples:
        w = predict_power_w(sm, fit)
        out.append(f"{sm.flight:<24} {sm.name:<18} {sm.kind:<8} {sm.duration_s:6.1f} "
                   f"{sm.airspeed_m_s:7.2f} {sm.vertical_m_s:6.2f} {sm.power_w:8.1f} "
                   f"{w:8.1f} {100 * (w / sm.power_w - 1):+6.2f}%")
    return out


def power_report(power: dict[str, Any]) -> tuple[Any, list[str]]:
    """The power fit on every flight with a battery (None when none can fit it) and the
    lines that show it, its errors and the leave-one-out."""
    from planner.flown.calibrate import fit_power, power_leave_one_out

    lines = [f"power: {why}; not used for the power terms"
             for name, why in power.items() if isinstance(why, str)]
    with_battery = {name: s for name, s in power.items() if not isinstance(s, str) and s}
    samples = [sm for ss in with_battery.values() for sm in ss]
    try:
        fit = fit_power(samples)
    except ValueError as exc:
        return None, [*lines, f"power: not fitted ({exc})" if with_battery else
                      "power: no log holds the battery; the power terms are not fitted"]

    def term(x: float | None, unit: str) -> str:
        return "not fitted (no such part flown)" if x is None else f"{x:.4g} {unit}"

    lines += [f"power terms fitted on {len(samples)} steady parts of {len(with_battery)} "
              "flight(s), electrical power V x I from the battery:",
              f"  hover_w          {fit.hover_w:.1f} W",
              f"  forward_w_s3_m3  {term(fit.forward_w_s3_m3, 'W/(m/s)^3')}  "
              "(P(V) = hover_w + forward_w_s3_m3 V^3, V airspeed)",
              f"  climb_w_s_m      {term(fit.climb_w_s_m, 'W/(m/s)')}",
              f"  descent_w_s_m    {term(fit.descent_w_s_m, 'W/(m/s)')}", ""]
    lines += _power_table("each part by the terms fitted on all (its own data)", samples, fit)
    if len(with_battery) >= 2:
        lines += ["", "power leave-one-out: each flight's parts by the terms fitted on the "
                  "others"]
        try:
            held = power_leave_one_out(with_battery)
        except ValueError as exc:
            return fit, [*lines, f"  not judged: {exc}"]
        for ho in held:
            lines += ["", *_power_table(f"held out {ho.flight}", ho.samples, ho.fit)]
            worst = max((abs(e) for e in ho.errors()), default=0.0)
            lines.append(f"{ho.flight}: worst part {100 * worst:.2f} %, energy of its parts "
                         f"{100 * ho.energy_error():+.2f} %")
    else:
        lines += ["", "one flight with a battery: no power leave-one-out"]
    return fit, lines


def main(argv: list[str] | None = None) -> int:
    """Console entry point of calibrate-profile."""
    args = _parser().parse_args(argv)
    return run_guarded(lambda: _run(args), bad_input=(MissionFileError,))


if __name__ == "__main__":
    sys.exit(main())
