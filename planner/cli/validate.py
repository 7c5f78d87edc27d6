"""`validate-mission`: fly a planned mission in JSBSim and write a validation report."""

from __future__ import annotations

import argparse
import dataclasses
import json
import shlex
import signal
import sys
import textwrap
from collections.abc import Callable, Iterator, Sequence
from contextlib import AbstractContextManager, contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any

from planner.cli.common import (
    EXIT_FAIL,
    EXIT_OK,
    add_wind_arguments,
    percent_progress,
    positive_number,
    refuse_overwriting,
    run_guarded,
    scenario_in_wind,
    scheduler_address,
    stderr_bar,
    text_table,
    whole_number,
    wind_with_overrides,
)
from planner.errors import MissionFileError, ScenarioError
from planner.files import parent_folders
from planner.radio import DWELL_RATE_SHARE
from planner.wind import Wind

if TYPE_CHECKING:
    from planner.mavlink.plan_file import Autopilot

DESCRIPTION = """\
Fly a mission in JSBSim (the quad_x multirotor model and our controller) and report
whether it flies as planned: per leg the planned (ruckig) and flown durations, per user
the flown arrival and completion against the endurance time, tracking error, tilt,
motor saturation and speed, and a verdict with every reason.

INPUT is a users.yaml scenario (planned first, as plan-mission would) or a mission.plan
written by plan-mission, with its mission.summary.json beside it (the trajectory is
rebuilt from the summary's order, hover points, service times and profile).

Writes OUTPUT (one self-contained HTML file, figures embedded) and the JSON of the same
stem beside it (report.html -> report.json) with the same numbers and figures.

With --runs N it flies the mission N times, Dryden turbulence seeded seed, seed+1, ...
(light turbulence unless --turbulence or the scenario says otherwise), on local
processes (--jobs) or a Dask cluster (--scheduler), and the report gets a Monte Carlo
section: per user the probability of being served in time with its 95 % interval, the
pass rate and the flown durations; the first run is shown in detail below it.
"""

EPILOG = """\
examples:
  validate-mission missions/example.yaml -o report.html
  validate-mission mission.plan -o report.html --wind 4@270 --turbulence light --seed 7
  validate-mission missions/paper-u20-seed1.yaml -o report.html --within-envelope
  validate-mission missions/example.yaml -o report.html --turbulence severe
  validate-mission mission.plan -o report.html --arrival-radius 0.5 --arrival-speed 0.3

  validate-mission missions/example.yaml -o mc.html --runs 100 --turbulence moderate
  validate-mission mission.plan -o mc.html --runs 500 --scheduler tcp://10.0.0.5:8786

  validate-mission mission.plan -o flown.html --sitl ~/ardupilot/build/sitl/bin/arducopter
  validate-mission px4.plan -o flown.html --sitl ~/PX4-Autopilot/build/px4_sitl_default
  validate-mission missions/example.yaml -o flown.html --sitl --autopilot px4  # $PX4_SITL_DIR
  validate-mission mission.plan -o flown.html --log flight.tlog      # or .bin / .bin.xz / .ulg

exit codes: 0 the mission passes (with --runs: every run passes), 1 it fails (the
report says why; with --sitl: a user promised as satisfied is late or cut short when
flown, or the upload or flight failed; with --runs: a run fails, or no Dask scheduler
answers at --scheduler), 2 bad input (the message names the file and the field;
nothing is written; with --log also a log that is not a log, ends before the mission
did, or holds another mission; with --sitl also no SITL where PATH or the environment
says, or a wind PX4 SIH cannot fly), 130 interrupted (Ctrl-C; the simulator is stopped,
no report written; after the flight has ended, its log is kept and the message says how
to make the report from it with --log).
"""

TURBULENCE_CHOICES = ("light", "moderate", "severe")
AUTOPILOT_CHOICES = ("ardupilot", "px4")


# --runs keeps every run's result in memory; a million runs is days of flights here.
MAX_RUNS = 1_000_000


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="validate-mission",
        description=DESCRIPTION,
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("input", type=Path, help="users.yaml, or a mission.plan from plan-mission")
    p.add_argument("-o", "--output", type=Path, default=Path("report.html"),
                   help="HTML report to write (default report.html); the .json goes beside it")
    p.add_argument("--airframe",
                   help="JSBSim airframe (quad_x, F450; default: the profile's, else quad_x)")
    g = p.add_argument_group("conditions")
    add_wind_arguments(g)
    g.add_argument("--turbulence", choices=TURBULENCE_CHOICES,
                   help="JSBSim's Dryden turbulence on top (MIL-F-8785C: W20 15, 30, 45 kt); "
                   "the JSBSim check only (SITL knows --gusts)")
    g.add_argument("--seed", type=int,
                   help="turbulence and gust random seed (default: flight.turbulence_seed, "
                   "else 1)")
    g = p.add_argument_group("limits and envelope")
    g.add_argument("--max-saturation-s", type=positive_number, default=0.5, metavar="S",
                   help="longest a motor may stay saturated at a stretch (default 0.5 s)")
    g.add_argument("--max-tilt-deg", type=positive_number, metavar="DEG",
                   help="tilt limit (default: the airframe's, 30 deg for quad_x); the check "
                   "allows 1 deg more, and more than that for up to --max-tilt-excess-s")
    g.add_argument("--max-tilt-excess-s", type=positive_number, default=0.5, metavar="S",
                   help="longest the tilt may stay beyond its limit + 1 deg at a stretch: a "
                   "gust's kick, 0.05-0.15 s (default 0.5 s)")
    g.add_argument("--arrival-radius", type=positive_number, metavar="M",
                   help="arrival test: a leg has arrived when the vehicle is within this "
                   "distance of its end point (3D) and slower than --arrival-speed "
                   "(default 0.3 m)")
    g.add_argument("--arrival-speed", type=positive_number, metavar="M/S",
                   help="arrival test: the speed below which the vehicle is at rest "
                   "(default 0.25 m/s)")
    g.add_argument("--hover-radius", type=positive_number, metavar="M",
                   help="after arriving, the vehicle must stay within this distance of a "
                   "hover point until the hover's planned end (default: the arrival radius)")
    g.add_argument("--within-envelope", action="store_true",
                   help="cap c_U and the accelerations at the airframe's envelope, re-plan "
                   "(a users.yaml) or re-time (a mission.plan), then fly")
    g.add_argument("--envelope-margin", type=positive_number, default=None, metavar="F",
                   help="share of the envelope --within-envelope plans with (default 0.9)")
    g = p.add_argument_group("Monte Carlo: the same mission flown under many seeds")
    g.add_argument("--runs", type=whole_number(1, MAX_RUNS), metavar="N",
                   help="fly N times, turbulence seeds seed, seed+1, ... (default turbulence "
                   "light), and report per user P(served in time) with a 95 %% interval")
    g.add_argument("--jobs", type=whole_number(1), metavar="J",
                   help="with --runs: local processes to fly in (default: the cores)")
    g.add_argument("--scheduler", metavar="ADDRESS", type=scheduler_address,
                   help="with --runs: fly on the Dask cluster whose scheduler is at ADDRESS "
                   "(tcp://host:port; needs the cluster extra)")
    g = p.add_argument_group("a real autopilot (ArduCopter SITL or PX4 SIH) instead of JSBSim")
    g.add_argument("--sitl", nargs="?", const="", metavar="PATH",
                   help="fly the mission on its autopilot's SITL: ArduCopter (PATH the "
                   "arducopter binary, default $ARDUPILOT_SITL; build-sitl builds one) or PX4 "
                   "SIH (PATH the build folder px4_sitl_default, default $PX4_SITL_DIR); "
                   "start it headless on loopback at the plan's home, upload with "
                   "upload-mission's code and verify, arm, fly the mission until disarm, and "
                   "report planned against flown times by the autopilot's clock")
    g.add_argument("--autopilot", choices=AUTOPILOT_CHOICES,
                   help="with --sitl or --log: the autopilot; a users.yaml is planned in its "
                   "dialect (default ardupilot), a mission.plan flies on the one it was "
                   "written for (plan-mission --autopilot), so there it may only repeat it")
    g.add_argument("--speedup", type=positive_number, default=10.0,
                   help="SITL speed-up over real time (default 10; PX4 runs in lockstep, "
                   "as fast as the machine allows up to it)")
    g.add_argument("--tlog", type=Path,
                   help="ArduCopter: where to keep the flight's telemetry log (default: the "
                   "report's name with .tlog)")
    g.add_argument("--dataflash", type=Path, metavar="BIN",
                   help="ArduCopter: also keep its own dataflash log of the flight here (its "
                   "clock at loop rate, the position controller's targets; ~13 MB for a "
                   "3-minute mission; `--log BIN` reads it; default: not kept)")
    g.add_argument("--ulog", type=Path,
                   help="PX4: where to keep PX4's own ULog of the flight, which the report "
                   "is read from (default: the report's name with .ulg)")
    g = p.add_argument_group("a flight already flown")
    g.add_argument("--log", type=Path, metavar="FLIGHT",
                   help="instead of flying, read the flight log of this mission: a MAVLink "
                   "telemetry log (.tlog), an ArduPilot dataflash log (.bin, .bin.xz) or "
                   "a PX4 ULog (.ulg); "
                   "its mission must be the plan's (exit 2 otherwise); report planned "
                   "against flown times by the autopilot's clock, as --sitl does")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar, no tables")
    return p


def _summary_path(plan_path: Path) -> Path:
    return plan_path.with_name(plan_path.stem + ".summary.json")


def _load_summary(path: Path) -> Any:
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise MissionFileError(
            f"{path}: no such file (validate-mission needs the summary plan-mission writes "
            "beside the plan)"
        ) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise MissionFileError(f"{path}: cannot read: {exc}") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise MissionFileError(
            f"{path}: not valid JSON: {exc.msg} (line {exc.lineno}, column {exc.colno})"
        ) from None


def rebuilt_mission(path: Path, plan: Any) -> tuple[Any, Any]:
    """The summary beside the mission file `path` (its MissionPlan `plan`) and the
    FlyableMission rebuilt from it; what the rebuild could not keep of the plan (a
    profile field this version does not know, another duration) is a warning on stderr
    and stays in the mission's notes."""
    from planner.flight.validate import mission_from_summary

    summary_path = _summary_path(path)
    summary = _load_summary(summary_path)
    mission = mission_from_summary(summary, plan, source=str(summary_path),
                                   plan_source=str(path))
    for note in mission.notes:
        print(f"warning: {note}", file=sys.stderr)
    return summary, mission


def _planned_energy(summary: Any, source: str) -> Any:
    """The PlannedEnergy of a summary's `energy` block (None without one);
    MissionFileError naming `source` and the field when the block is malformed."""
    from planner.flown.compare import planned_energy

    block = summary.get("energy") if isinstance(summary, dict) else None
    if block is None:
        return None
    try:
        return planned_energy(block)
    except ValueError as exc:
        raise MissionFileError(f"{source}: {exc}") from None


def _print_tables(v: Any) -> None:
    from planner.flight.report import fmt

    print("legs (s):")
    for line in text_table(
        ("#", "leg", "planned", "flown", "lag", "status"),
        [(str(lg.index + 1), lg.label, fmt(lg.planned_s, "time"), fmt(lg.flown_s, "time"),
          fmt(lg.lag_s, "time"), lg.status) for lg in v.legs],
        "rlrrrl"):
        print(line)
    print()
    print("users (s from the mission start; served in the order flown, then the others):")
    order = {uid: k for k, uid in enumerate(v.mission.order, 1)}
    rows = []
    for u in sorted(v.users, key=lambda u: order.get(u.id, len(order) + 1)):
        state = ("yes" if u.satisfied_flown else "NO") if u.served else "not served"
        rows.append((str(order[u.id]) if u.served else "", u.id, u.kind,
                     fmt(u.endurance_s, "time"), fmt(u.planned_arrive_s, "time"),
                     fmt(u.planned_done_s, "time"), fmt(u.flown_arrive_s, "time"),
                     fmt(u.flown_done_s, "time"), state))
    for line in text_table(
        ("#", "user", "kind", "deadline", "planned\narrival", "planned\ndone",
         "flown\narrival", "flown\ndone", "satisfied\nwhen flown"), rows, "rllrrrrrl"):
        print(line)
    c = v.check
    print()
    print(f"satisfied when flown: {v.satisfied_flown} of {len(v.users)} users (planned "
          f"{v.satisfied_planned})")
    print(f"tracking error max {fmt(c.tracking_error_max_m, 'error')} m, RMS "
          f"{fmt(c.tracking_error_rms_m, 'error')} m; highest tilt "
          f"{fmt(c.max_tilt_deg, 'angle')} deg")
    print(f"motors saturated {fmt(100 * c.saturation_share, 'percent')} % of the time "
          f"(longest stretch {fmt(c.longest_saturation_s, 'time')} s)")
    print(f"highest speed {fmt(c.max_speed_m_s, 'speed')} m/s (c_U "
          f"{fmt(v.mission.speed_m_s, 'speed')} m/s)")
    from planner.flight.report import motor_energy_data

    en = motor_energy_data(v)
    if not en["available"]:
        print(textwrap.fill(f"motor energy: {en['why']}", 80))
        return
    holds = [sg for sg in en["segments"] if sg["kind"] == "hover" and sg["mean_power_w"]]
    moving = [sg for sg in en["segments"] if sg["kind"] != "hover" and sg["mean_power_w"]]

    def mean_w(segs: list[Any]) -> str:
        span = sum(sg["end_s"] - sg["start_s"] for sg in segs)
        return "-" if span <= 0 else f"{3600 * sum(sg['wh'] for sg in segs) / span:.0f}"

    print(f"motor energy (JSBSim model): {en['flown_wh']:.2f} Wh in all, {mean_w(holds)} W "
          f"in holds, {mean_w(moving)} W on legs")


def _run(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    if args.output.suffix.lower() != ".html":
        parser.error(f"--output {args.output}: the report is HTML; give a name ending in .html")
    if args.envelope_margin is not None and args.envelope_margin > 1.0:
        parser.error("--envelope-margin must be in (0, 1]")
    if args.log is not None and args.sitl is not None:
        parser.error("--log and --sitl exclude each other: report a flight flown, or fly one")
    if args.log is not None and args.input.suffix.lower() in (".plan", ".waypoints"):
        for flag in ("wind", "gusts"):
            if getattr(args, flag) is not None:
                parser.error(f"--{flag} with --log: the log flew in the air it met and the "
                             "plan was made in its own wind; there is nothing to apply it to")
    if args.dataflash is not None and args.sitl is None:
        parser.error("--dataflash needs --sitl: it keeps the log of the flight --sitl flies")
    if args.autopilot is not None and args.sitl is None and args.log is None:
        parser.error("--autopilot needs --sitl or --log (it says which autopilot flies)")
    if args.runs is None:
        for flag, value in (("--jobs", args.jobs), ("--scheduler", args.scheduler)):
            if value is not None:
                parser.error(f"{flag} needs --runs N (it says where the N flights go)")
    else:
        for flag, value in (("--sitl", args.sitl), ("--log", args.log)):
            if value is not None:
                parser.error(f"--runs and {flag} exclude each other: --runs flies the mission "
                             f"N times in JSBSim")
        if args.jobs is not None and args.scheduler is not None:
            parser.error("--jobs and --scheduler exclude each other: the cluster's workers "
                         "fly the runs")

    plan_input = args.input.suffix.lower() in (".plan", ".waypoints")
    flying = args.sitl is not None
    refuse_overwriting(
        {"-o": args.output, "the report's JSON": args.output.with_suffix(".json"),
         "--tlog": (args.tlog or args.output.with_suffix(".tlog")) if flying else None,
         "--ulog": (args.ulog or args.output.with_suffix(".ulg")) if flying else None,
         "--dataflash": args.dataflash},
        {"the mission": args.input, "--log": args.log,
         "the plan's summary": _summary_path(args.input) if plan_input else None})

    from planner.flight import AIRFRAMES, FlightLimits, Gusts, airframe_envelope
    from planner.flight.report import render_figures, report_data, write_report
    from planner.flight.validate import (
        DEFAULT_MARGIN,
        fly_mission,
        mission_from_planned,
        resolve_airframe,
        retime_within_envelope,
        scenario_within_envelope,
        turbulence_preset,
    )

    if args.airframe is not None and args.airframe not in AIRFRAMES:
        parser.error(f"--airframe {args.airframe!r}: known airframes: "
                     f"{', '.join(sorted(AIRFRAMES))}")
    margin = DEFAULT_MARGIN if args.envelope_margin is None else args.envelope_margin
    arrival = {
        name: value
        for name, value in (("arrival_radius_m", args.arrival_radius),
                            ("arrival_speed_m_s", args.arrival_speed),
                            ("hover_radius_m", args.hover_radius))
        if value is not None
    }
    limits = FlightLimits(max_saturation_s=args.max_saturation_s, max_tilt_deg=args.max_tilt_deg,
                          max_tilt_excess_s=args.max_tilt_excess_s, **arrival)
    turbulence_name, seed = args.turbulence, args.seed

    # Read and check every input before any work, so that bad input writes nothing.
    path: Path = args.input
    suffix = path.suffix.lower()
    notes: list[str] = []
    requested = None
    if suffix in (".yaml", ".yml"):
        from planner.pipeline import plan
        from planner.scenario import load_scenario
        from planner.timing import vehicle_profile

        # planned and flown in the scenario's wind, where the command line does not say
        scenario = scenario_in_wind(load_scenario(path), args)
        turbulence_name = turbulence_name or scenario.flight.turbulence
        seed = seed if seed is not None else scenario.flight.turbulence_seed
        if args.airframe is None and scenario.flight.airframe is not None:
            args.airframe = scenario.flight.airframe
            if args.airframe not in AIRFRAMES:
                raise ScenarioError(str(path), [
                    f"flight.airframe: unknown airframe {args.airframe!r}; known: "
                    f"{', '.join(sorted(AIRFRAMES))}"])
        if scenario.planner.timing != "ruckig":
            notes.append(f"planned with ruckig timing (the scenario asks for "
                         f"{scenario.planner.timing!r}; a flight needs a trajectory)")
        airframe = resolve_airframe(vehicle_profile(scenario), args.airframe)
        if args.within_envelope:
            requested = vehicle_profile(scenario)
            scenario = scenario_within_envelope(scenario, airframe_envelope(airframe), margin)
            notes.append(f"re-planned within {100 * margin:g} % of the {airframe} envelope")
        # the holds as the autopilot keeps them (ArduPilot: whole seconds; PX4: exact)
        dialect: Autopilot = "px4" if args.autopilot == "px4" else "ardupilot"
        planned = plan(scenario, timing="ruckig", autopilot=dialect)
        for warning in planned.warnings:  # as plan-mission would say them
            if not args.quiet:
                print(f"warning: {path}: {warning}", file=sys.stderr)
            notes.append(warning)
        mission = mission_from_planned(planned)
        wind = mission.wind
        if args.sitl is not None or args.log is not None:
            from planner.pipeline import mission_plan as build_plan
            from planner.pipeline import summary_dict

            # the plan's energy as plan-mission's summary would hold it
            energy = _planned_energy(summary_dict(planned, travel_s_file="travel.npy"),
                                     str(path))
            if args.sitl is not None:
                return _run_sitl(args, mission, build_plan(planned, dialect), path, wind,
                                 energy, notes)
            return _run_log(args, mission, build_plan(planned, dialect), path, energy, notes)
    elif suffix in (".plan", ".waypoints"):
        from planner.mavlink.plan_file import load_mission

        mission_plan = load_mission(path)
        from planner.mavlink.fence import rally_return

        if (rally := rally_return(mission_plan)) is not None:
            print(f"warning: {path}: {rally}", file=sys.stderr)
            notes.append(f"{path}: {rally}")
        if args.autopilot not in (None, mission_plan.autopilot):
            raise MissionFileError(f"{path}: a {mission_plan.autopilot} mission, not "
                                   f"{args.autopilot} (--autopilot); plan it again with "
                                   f"plan-mission --autopilot {args.autopilot}")
        summary, mission = rebuilt_mission(path, mission_plan)
        energy = _planned_energy(summary, str(_summary_path(path)))
        # flown in the wind it was planned in, unless the command line says another
        wind = wind_with_overrides(mission.wind, args)
        if wind != mission.wind:
            notes.append(f"planned in {mission.wind.describe()}, flown in {wind.describe()} "
                         "(--wind / --gusts)")
        if args.sitl is not None:  # (the JSBSim check adds the mission's notes itself)
            return _run_sitl(args, mission, mission_plan, path, wind, energy,
                             [*mission.notes, *notes])
        if args.log is not None:
            return _run_log(args, mission, mission_plan, path, energy,
                            [*mission.notes, *notes])
        airframe = resolve_airframe(mission.profile, args.airframe)
        if args.within_envelope:
            requested = mission.profile
            mission = retime_within_envelope(mission, airframe_envelope(airframe), margin)
    else:
        raise MissionFileError(
            f"{path}: unknown input {suffix or '(no extension)'!r}; give a users.yaml "
            "(.yaml, .yml) or a mission from plan-mission (.plan, .waypoints)"
        )

    seed = 1 if seed is None else seed
    gusts = Gusts(wind.turbulence_m_s, seed) if wind.turbulence_m_s > 0.0 else None
    if args.runs is not None:
        from planner.flight.montecarlo import DEFAULT_TURBULENCE

        if turbulence_name is None and gusts is None:
            turbulence_name = DEFAULT_TURBULENCE
            notes.append(f"Dryden turbulence {DEFAULT_TURBULENCE} (the default of --runs: "
                         "neither gusts, --turbulence nor the scenario name one)")
        return _run_montecarlo(args, mission, airframe, wind,
                               None if turbulence_name is None
                               else turbulence_preset(turbulence_name, seed),
                               limits, notes, path, requested, margin, seed)
    turbulence = None if turbulence_name is None else turbulence_preset(turbulence_name, seed)
    bars: list[Any] = []  # made at the first report, when the flight's length is known

    def progress(t_s: float, total_s: float) -> None:
        if not bars:
            bars.append(stderr_bar(total=total_s, desc=f"flying {airframe} in JSBSim",
                                   disable=True if args.quiet else None,
                                   bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.0f}/"
                                   "{total:.0f} s simulated [{elapsed}<{remaining}]"))
        bar = bars[0]
        if bar.total != total_s:
            bar.total = total_s
        bar.update(t_s - bar.n)

    try:
        v = fly_mission(mission, airframe, wind_enu_m_s=wind.air_velocity_enu_m_s,
                        turbulence=turbulence, limits=limits, progress=progress, notes=notes,
                        gusts=gusts, wind_height_m=wind.height_m)
    finally:
        for bar in bars:
            bar.close()
    figures = render_figures(v)
    data = report_data(v, figures, input_path=str(path), requested_profile=requested,
                       margin=margin if requested is not None else None)
    html_path, json_path = write_report(args.output, data)

    if not args.quiet:
        _print_tables(v)
        print()
        print(f"verdict: {v.verdict.upper()}")
        for r in v.reasons:
            print(f"  - {r}")
        if v.hint:
            print(f"hint: {v.hint}")
        print(f"wrote {html_path} and {json_path}")
    return EXIT_OK if v.passed else EXIT_FAIL


def _run_montecarlo(args: argparse.Namespace, mission: Any, airframe: str,
                    wind: Wind, turbulence: Any, limits: Any,
                    notes: list[str], path: Path, requested: Any, margin: float,
                    seed: int) -> int:
    """Fly `args.runs` seeded flights (here, local processes or Dask), write the report."""
    import os

    from planner.engine import map_unordered
    from planner.flight import airframe_envelope
    from planner.flight.montecarlo import aggregate, detailed_validation, fly_piece, pieces
    from planner.flight.report import (
        montecarlo_report_data,
        render_figures,
        render_montecarlo_figures,
        report_data,
        write_report,
    )

    airframe_envelope(airframe)  # an unknown airframe fails here, not in N workers
    work = pieces(mission, airframe, wind_enu_m_s=wind.air_velocity_enu_m_s,
                  turbulence=turbulence, runs=args.runs, limits=limits,
                  gusts_m_s=wind.turbulence_m_s, seed=seed, wind_height_m=wind.height_m)
    jobs = min(args.jobs or os.cpu_count() or 1, args.runs)
    client = None
    if args.scheduler is not None:
        client, where = _connect(args.scheduler, args.quiet)
    else:
        where = f"in {jobs} local process{'es' if jobs > 1 else ''}"
    bar = stderr_bar(total=args.runs, desc=f"flying {args.runs} runs of {airframe}",
                     disable=True if args.quiet else None,
                     bar_format="{desc}: {percentage:3.0f}%|{bar}| {n}/{total} runs "
                     "[{elapsed}<{remaining}]")
    results = []
    try:
        if client is None:
            local = map_unordered(fly_piece, work, jobs=jobs, label=_run_label)
            try:
                for result in local:
                    results.append(result)
                    bar.update(1)
            finally:
                local.close()  # Ctrl-C between two results: stop the pool now
        else:
            results = _fly_on_cluster(client, work, bar)
    finally:
        bar.close()
        if client is not None:
            client.close()
    mc = aggregate(results, mission)
    first = min(results, key=lambda r: r.seed)
    v = detailed_validation(mission, first, limits, notes=notes)
    data = montecarlo_report_data(
        report_data(v, render_figures(v), input_path=str(path), requested_profile=requested,
                    margin=margin if requested is not None else None),
        mc, render_montecarlo_figures(mc))
    html_path, json_path = write_report(args.output, data)
    if not args.quiet:
        _print_montecarlo(mc)
        print(f"verdict: {data['verdict'].upper()}")
        for r in data["reasons"]:
            print(f"  - {r}")
        print(f"flown {mc.runs} runs {where}; run {first.seed} in detail in the report")
        print(f"wrote {html_path} and {json_path}")
    return EXIT_OK if mc.all_passed else EXIT_FAIL


def _run_label(piece: Any) -> str:
    return f"the run of seed {piece.seed}"


def _connect(scheduler: str, quiet: bool) -> tuple[Any, str]:
    """An open client of a cluster whose workers fly as this process does, and its name."""
    from planner.engine import connect, require_same
    from planner.flight.montecarlo import flight_code_fingerprint

    client = connect(scheduler)
    try:
        seen = require_same(client, flight_code_fingerprint, what="flight code fingerprint")
    except BaseException:
        client.close()
        raise
    where = (f"on the Dask cluster at {scheduler} ({len(seen.workers)} workers, "
             f"{seen.threads} threads)")
    if not quiet:
        print(f"flying {where}; workers checked: flight code "
              f"{flight_code_fingerprint()}", file=sys.stderr)
    return client, where


def _fly_on_cluster(client: Any, work: Any, bar: Any) -> list[Any]:
    """The runs of `work` on the cluster of `client`, each checked to come from our code."""
    from planner.engine import ClusterError, map_unordered
    from planner.flight.montecarlo import flight_code_fingerprint, fly_piece_fingerprinted

    here = flight_code_fingerprint()
    results = []
    remote = map_unordered(fly_piece_fingerprinted, work, client=client, label=_run_label)
    try:
        for code, result in remote:
            if code != here:  # a worker that joined after the check, with other code
                raise ClusterError(
                    f"a Dask worker flew the run of seed {result.seed} with other code "
                    f"(flight code fingerprint {code}, here {here}); install this version "
                    "on every worker and restart them")
            results.append(result)
            bar.update(1)
    finally:
        remote.close()  # cancels the cluster's pending runs
    return results


def _print_montecarlo(mc: Any) -> None:
    print(f"{'user':<12} {'kind':<7} {'endur. s':>8} {'plan done':>9} {'planned':>7} "
          f"{'in time':>9} {'P':>5}  95 % interval   flown done s (min-max)")
    for u in mc.users:
        done = [d for d in u.done_s if d is not None]
        spread = f"{min(done):.2f}-{max(done):.2f}" if done else "never reached"
        print(f"{u.id:<12} {u.kind:<7} {u.endurance_s:>8.2f} {u.planned_done_s:>9.2f} "
              f"{'yes' if u.satisfied_planned else 'no':>7} "
              f"{f'{u.served_in_time}/{u.runs}':>9} {u.p_served:>5.2f}  "
              f"{u.p_low:.2f}-{u.p_high:.2f}      {spread}")
    d = mc.duration_stats()
    print()
    print(f"runs passed {mc.passed} of {mc.runs} (rate {mc.pass_rate:.2f}, 95 % interval "
          f"{mc.pass_low:.2f}-{mc.pass_high:.2f}); seeds {mc.seeds[0]}-{mc.seeds[-1]}")
    if d["median"] is not None:
        print(f"flown duration: median {d['median']:.2f} s, 5-95 % {d['p5']:.2f}-"
              f"{d['p95']:.2f} s, min {d['min']:.2f}, max {d['max']:.2f}"
              + (f"; {d['missing']} run(s) never finished" if d["missing"] else ""))
    print()


def _sitl_binary(args: argparse.Namespace) -> Path:
    import os

    from planner.flown.sitl import SITL_ENV

    text = args.sitl or os.environ.get(SITL_ENV, "")
    if not text:
        raise MissionFileError(f"--sitl: give the arducopter SITL binary (--sitl BINARY) or "
                               f"set {SITL_ENV}; build-sitl builds one from an ArduPilot tree")
    binary = Path(text).expanduser()
    if binary.is_dir():
        raise MissionFileError(f"--sitl {binary}: a folder; an ardupilot mission flies on "
                               "ArduCopter SITL, give the arducopter binary (a PX4 build "
                               "folder flies missions of plan-mission --autopilot px4)")
    if not (binary.is_file() and os.access(binary, os.X_OK)):
        raise MissionFileError(f"--sitl {binary}: not an executable file")
    return binary


def _run_sitl(args: argparse.Namespace, mission: Any, mission_plan: Any, path: Path,
              wind: Wind, energy: Any = None, notes: Sequence[str] = ()) -> int:
    """Fly `mission_plan` on its autopilot's SITL and write the planned-against-flown
    report: ArduCopter in `wind` (SIM_WIND_*), from the tlog; PX4 SIH, from its ULog.
    `energy` the plan's (a PlannedEnergy), compared with the flown battery; `notes` what
    the report says of how the plan was made or flown."""
    if mission_plan.autopilot == "px4":
        return _run_px4(args, mission, mission_plan, path, wind, energy, notes)
    from planner.flown.logs import read_tlog
    from planner.flown.sitl import fly_in_sitl, run_sitl

    if args.ulog is not None:
        raise MissionFileError("--ulog: PX4 writes ULogs; ArduCopter SITL keeps a --tlog")
    binary = _sitl_binary(args)
    tlog = args.tlog or args.output.with_suffix(".tlog")
    expected = mission.trajectory.duration_s
    with parent_folders(tlog):  # its .part is written beside it while the flight runs
        flight = _fly_with_bar(
            args, "ArduCopter SITL", expected,
            run_sitl(binary, home=mission_plan.home, speedup=args.speedup, wind=wind),
            lambda sitl, progress: fly_in_sitl(mission_plan, sitl, tlog, expected_s=expected,
                                               progress=progress, dataflash=args.dataflash))
    with _report_from_log_hint(path, args.output, tlog):
        flown = read_tlog(tlog, mission_plan.home)
        extra = {"sitl": str(binary), **_flight_extra(args, flight, wind)}
        if args.dataflash is not None:
            extra["dataflash"] = str(args.dataflash)
        return write_flown(args, mission, mission_plan, path, flown,
                           autopilot="ArduCopter SITL", tlog=tlog, extra=extra,
                           energy=energy, notes=notes)


@contextmanager
def _report_from_log_hint(path: Path, output: Path, log: Path) -> Iterator[None]:
    """After a SITL flight: a Ctrl-C while its report is made (reading the log, drawing
    the figures) says how to make the report from the log the flight left, so that
    minutes of flight are not flown again for it."""
    try:
        yield
    except KeyboardInterrupt as exc:
        command = shlex.join(["validate-mission", str(path), "-o", str(output),
                              "--log", str(log)])
        exc.add_note(f"the flight had ended: its log {log} is kept, and `{command}` "
                     "writes the report from it")
        raise


def _px4_build(args: argparse.Namespace) -> Path:
    """The PX4 SITL build folder of --sitl PATH or $PX4_SITL_DIR; MissionFileError (exit 2)
    when neither names one."""
    import os

    from planner.flown.px4 import PX4_ENV, build_problem

    text = args.sitl or os.environ.get(PX4_ENV, "")
    if not text:
        raise MissionFileError(f"--sitl: a px4 mission flies on PX4 SITL; give its build "
                               f"folder (--sitl PX4-Autopilot/build/px4_sitl_default) or set "
                               f"{PX4_ENV}; make px4_sitl_default builds it (docs/sitl.md)")
    build = Path(text).expanduser()
    if (problem := build_problem(build)) is not None:
        raise MissionFileError(f"--sitl {problem}")
    return build


def _run_px4(args: argparse.Namespace, mission: Any, mission_plan: Any, path: Path,
             wind: Wind, energy: Any = None, notes: Sequence[str] = ()) -> int:
    """Fly `mission_plan` (px4 dialect) on PX4 SIH and write the planned-against-flown
    report from PX4's own ULog, by PX4's clock."""
    from planner.flown.logs import read_ulog
    from planner.flown.px4 import fly_in_px4, run_px4_sitl

    if args.tlog is not None:
        raise MissionFileError("--tlog: PX4 SITL keeps its own ULog; say where with --ulog")
    if args.dataflash is not None:
        raise MissionFileError("--dataflash: ArduCopter's log; PX4 SITL keeps its own ULog, "
                               "say where with --ulog")
    from planner.mavlink.fence import fence_breaches

    build = _px4_build(args)
    if breaches := fence_breaches(mission_plan):
        raise MissionFileError(f"{path}: " + "; ".join(breaches) + ": PX4 switches to Hold "
                               "at a geofence breach (GF_ACTION 2), so the mission would "
                               "never end; move the fence or the users")
    if not wind.calm:
        raise MissionFileError(f"{path}: PX4 SIH (v1.14) simulates no wind, and this flight "
                               f"is in {wind.describe()}; fly it in still air (--wind 0) or "
                               "on ArduCopter SITL")
    ulog = args.ulog or args.output.with_suffix(".ulg")
    expected = mission.trajectory.duration_s
    flight = _fly_with_bar(
        args, "PX4 SIH", expected,
        run_px4_sitl(build, home=mission_plan.home, speedup=args.speedup),
        lambda px4, progress: fly_in_px4(mission_plan, px4, ulog, expected_s=expected,
                                         progress=progress))
    with _report_from_log_hint(path, args.output, ulog):
        flown = read_ulog(ulog, mission_plan.home)  # by PX4's clock: the ULog's timestamps
        extra = {"px4_sitl": str(build), **_flight_extra(args, flight, wind),
                 "log": str(ulog), "log_kind": "ulog",
                 "sim_duration_s": round(flight.sim_duration_s, 2)}
        return write_flown(args, mission, mission_plan, path, flown,
                           autopilot="PX4 SITL (SIH)", tlog=ulog, extra=extra, energy=energy,
                           notes=notes)


def _flight_extra(args: argparse.Namespace, flight: Any, wind: Wind) -> dict[str, Any]:
    """What the report's `extra` says of a SITL flight: speed-up, upload, wall time, wind."""
    return {"speedup": args.speedup, "upload": flight.upload.to_dict(),
            "wall_s": round(flight.wall_s, 1), "wind": dict(vars(wind))}


def _fly_with_bar(args: argparse.Namespace, name: str, expected_s: float,
                  simulator: AbstractContextManager[Any],
                  fly: Callable[[Any, Callable[[str, float, float], None]], Any]) -> Any:
    """Start `simulator` and run `fly(sim, progress)` in it under a progress bar on stderr
    (simulated s flown of the plan's); SIGTERM unwinds it like Ctrl-C, so the simulator
    is stopped either way."""
    total_s = round(expected_s)
    bar = stderr_bar(total=total_s, desc=name, unit="s",
                     disable=True if args.quiet else None,
                     bar_format="{desc}: {percentage:3.0f}%|{bar}| {n}/{total} s flown "
                     "[{elapsed}]")

    def progress(phase: str, done: float, total: float) -> None:
        bar.set_description_str(f"{name}: {phase}")  # set_description adds ": "
        bar.update(max(0, min(round(done), total_s) - bar.n))

    def terminated(signum: int, frame: object) -> None:
        raise SystemExit(128 + signum)  # unwinds: the simulator is stopped, no log is left

    previous = signal.signal(signal.SIGTERM, terminated)
    try:
        with simulator as sim:
            return fly(sim, progress)
    finally:
        signal.signal(signal.SIGTERM, previous)
        bar.close()


def _run_log(args: argparse.Namespace, mission: Any, mission_plan: Any, path: Path,
             energy: Any = None, notes: Sequence[str] = ()) -> int:
    """Read the flight log of `mission_plan` and write the planned-against-flown report."""
    from planner.flown.compare import match_log_mission
    from planner.flown.logs import read_flight_log

    log: Path = args.log
    bar = stderr_bar(total=100, desc=f"reading {log.name}", disable=True if args.quiet else None,
                     bar_format="{desc}: {percentage:3.0f}%|{bar}| [{elapsed}]")
    try:
        flown = read_flight_log(log, mission_plan.home,
                                progress=percent_progress(bar))
    finally:
        bar.close()
    problems = match_log_mission(mission_plan, flown)
    if problems:
        raise MissionFileError(f"{log}: holds a different mission than {path}: "
                               + "; ".join(problems[:6])
                               + (f" (and {len(problems) - 6} more)" if len(problems) > 6
                                  else ""))
    if flown.disarmed_s is None:
        raise MissionFileError(f"{log}: the log ends before the mission did (no disarm after "
                               "the flight); truncated?"
                               + "".join(f"; {note}" for note in flown.notes))
    for note in flown.notes:  # what the reader skipped, one line each
        print(f"note: {log}: {note}", file=sys.stderr)
    name = log.name.lower()
    kind = "tlog" if name.endswith(".tlog") else "ulog" if name.endswith(".ulg") else "dataflash"
    return write_flown(args, mission, mission_plan, path, flown,
                       autopilot="PX4 (flight log)" if kind == "ulog" else
                       "ArduPilot (flight log)", tlog=log,
                       extra={"log": str(log), "log_kind": kind}, energy=energy,
                       notes=notes)


def write_flown(args: argparse.Namespace, mission: Any, mission_plan: Any, path: Path,
                flown: Any, *, autopilot: str, tlog: Path,
                extra: dict[str, Any], energy: Any = None, notes: Sequence[str] = ()) -> int:
    """Compare planned with flown, write the report (HTML + JSON), print the tables.

    Shared by --sitl, --log and monitor-mission; exit 0 when it passes, 1 otherwise.
    `energy` the plan's (PlannedEnergy, the summary's `energy` block) or None; `notes`
    the report's notes on how the plan was made or flown.
    """
    from planner.flight.report import flown_report_data, render_flown_figures, write_flown_report
    from planner.flown.compare import compare_flown

    cmp = compare_flown(mission, mission_plan, flown, energy)
    if extra.get("partial"):
        cmp = dataclasses.replace(cmp, reasons=(str(extra["partial"]), *cmp.reasons))
    data = flown_report_data(cmp, mission, flown, input_path=str(path), autopilot=autopilot,
                             tlog=str(tlog), figures=render_flown_figures(cmp, mission,
                             flown), extra=extra, notes=notes)
    html_path, json_path = write_flown_report(args.output, data)
    if not args.quiet:
        def t(x: float | None, spec: str = ".2f") -> str:
            return "-" if x is None else format(x, spec)

        print("users (s; deadline, arrival and done from the mission start):")
        for line in text_table(
            ("#", "user", "data", "hold", "deadline", "planned\narrival", "planned\ndone",
             "flown\ndone", "error", "dwell", "satisfied\nflown"),
            [(str(k), u.id, t(u.data_s), t(u.hold_s, "g"), t(u.deadline_s),
              t(u.planned_arrive_s), t(u.planned_done_s), t(u.flown_done_s),
              t(u.error_s, "+.2f"), t(u.dwell_s),
              "yes" if u.satisfied_flown and u.covered else "NO")
             for k, u in enumerate(cmp.users, 1)],
            "rlrrrrrrrrl"):
            print(line)
        print("data: the time the user's data needs; hold: what the autopilot holds;\n"
              "dwell: how long the telemetry shows the vehicle where the link keeps "
              f"{100 * DWELL_RATE_SHARE:g} %\nof its rate (within the user's dwell radius of "
              "the point); it must cover the\ndata at that rate")
        print()
        print("legs (s, each to the end of its hold):")
        for line in text_table(
            ("leg", "planned", "flown", "error"),
            [(lg.name, f"{lg.planned_s:.2f}", t(lg.flown_s),
              "-" if lg.error_s is None or lg.planned_s <= 0
              else f"{100 * lg.error_s / lg.planned_s:+.1f} %") for lg in cmp.legs],
            "lrrr"):
            print(line)
        print()
        flown_total = "-" if cmp.flown_total_s is None else f"{cmp.flown_total_s:.2f}"
        print(f"mission: planned {cmp.planned_total_s:.2f} s, flown {flown_total} s "
              "(to disarm)")
        print(f"satisfied when flown {cmp.satisfied_flown} of {len(cmp.users)} served "
              f"(planned {cmp.satisfied_planned})")
        print()
        for line in energy_lines(cmp.energy, flown):
            print(line)
        print(f"verdict: {'PASS' if cmp.passed else 'FAIL'}")
        for r in cmp.reasons:
            print(f"  - {r}")
        for note in notes:
            print(f"note: {note}")
        kept = f", dataflash: {extra['dataflash']}" if "dataflash" in extra else ""
        print(f"wrote {html_path} and {json_path} (telemetry: {tlog}{kept})")
    return EXIT_OK if cmp.passed else EXIT_FAIL


def energy_lines(energy: Any, flown: Any) -> list[str]:
    """The flown energy per segment (and the plan's) as terminal lines; what is missing
    said plainly."""
    if energy is None:
        from planner.flown.compare import energy_unavailable

        return [*textwrap.wrap(f"energy: {energy_unavailable(flown)}; no flown energy", 80),
                ""]

    def t(x: float | None, spec: str = ".2f") -> str:
        return "-" if x is None else format(x, spec)

    planned = energy.planned is not None
    how = "counted by the autopilot" if energy.counted else "integrated from V x I"
    lines = [f"energy ({energy.source}, {how}"
             + ("; planned: the summary's" if planned else "") + "):"]
    header: tuple[str, ...] = ("leg", "part", "s", "flown\nWh", "flown\nmAh", "mean\nW")
    rows = []
    for sg in energy.segments:
        row: tuple[str, ...] = (sg.leg, sg.kind, t(sg.duration_s), t(sg.wh), t(sg.mah, ".0f"),
                                t(sg.mean_power_w, ".0f"))
        if planned:
            err = None if sg.planned_wh is None or sg.planned_wh <= 0 else \
                100 * (sg.error_wh or 0.0) / sg.planned_wh
            row += (t(sg.planned_wh), t(err, "+.1f") + (" %" if err is not None else ""))
        rows.append(row)
    if planned:
        header += ("planned\nWh", "error")
    lines += text_table(header, rows, "llrrrrrr"[:len(header)])
    span = "mission start to disarm" if energy.total_to_disarm else \
        "mission start to the last segment the log completes"
    lines.append(f"energy: flown {energy.total_wh:.2f} Wh, {energy.total_mah:.0f} mAh ({span})")
    if planned:
        p = energy.planned
        err = 100 * (energy.total_wh / p.mission_wh - 1) if p.mission_wh > 0 else None
        mah = "" if p.mission_mah is None else f", {p.mission_mah:.0f} mAh"
        lines.append(f"        planned {p.mission_wh:.2f} Wh{mah}"
                     + (f" ({err:+.1f} %)" if err is not None else ""))
    return [*lines, ""]


def main(argv: list[str] | None = None) -> int:
    """Console entry point of validate-mission."""
    parser = _parser()
    args = parser.parse_args(argv)
    return run_guarded(lambda: _run(args, parser), bad_input=(ScenarioError, MissionFileError))


if __name__ == "__main__":
    sys.exit(main())
