"""`plan-mission`: plan the service order for a users.yaml and write a mission file."""

from __future__ import annotations

import argparse
import json
import sys
import textwrap
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

from planner.cli.common import (
    EXIT_BAD_INPUT,
    EXIT_OK,
    add_wind_arguments,
    atomic_write_files,
    refuse_overwriting,
    run_guarded,
    scenario_in_wind,
    stderr_bar,
)
from planner.errors import MissionFileError, PlannerError, ScenarioError
from planner.scenario import EPISODES_MAX, EXACT_MAX_USERS, SEED_MAX, TIME_LIMIT_MAX_S

if TYPE_CHECKING:
    from planner.scenario import Scenario
    from planner.solvers.solve import SolverProgress

ALGORITHM_CHOICES = (
    "double-q",
    "double-q-paper",
    "q-learning",
    "q-learning-paper",
    "random",
    "exact",
    "heuristic",
)

DESCRIPTION = """\
Plan which users a UAV base station serves, and in what order, so that as many as possible
get their download before their endurance time; write it as a MAVLink mission.

Writes OUTPUT (.plan for QGroundControl, .waypoints for Mission Planner/MAVProxy) and,
beside it, OUTPUT-stem.summary.json (order, timeline, rates, travel-time matrix, optimum);
above 100 users the matrix goes to OUTPUT-stem.travel_s.npy beside them instead.
"""

EPILOG = """\
examples:
  plan-mission missions/example.yaml -o mission.plan
  plan-mission missions/example.yaml -o mission.plan --timing paper
  plan-mission missions/example.yaml -o mission.plan --wind 6@90 --gusts 1 --confidence 0.95
  plan-mission missions/paper-u20-seed1.yaml -o paper.plan --algorithm exact
  plan-mission --example paper --users 2000 --seed 1 > users-2000.yaml
  plan-mission users-2000.yaml -o mission.plan --time-limit 5
  plan-mission --schema > users.schema.json

exit codes: 0 planned, 2 bad input (the message names the file and the field; also a
wind the vehicle cannot fly in), 1 other failure, 130 interrupted (Ctrl-C; nothing
written).
"""


def _int_in(lo: int, hi: int) -> Callable[[str], int]:
    """argparse type: a whole number within [lo, hi]."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
        if not lo <= value <= hi:
            raise argparse.ArgumentTypeError(f"must be within {lo}..{hi}, got {value}")
        return value

    return parse


def _seconds_in(hi: float) -> Callable[[str], float]:
    """argparse type: seconds, positive and at most `hi`."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected seconds, got {text!r}") from None
        if not 0.0 < value <= hi:  # NaN fails too
            raise argparse.ArgumentTypeError(f"must be within (0, {hi:g}] s, got {text}")
        return value

    return parse


def _probability(text: str) -> float:
    """argparse type of --confidence: a probability in [0.5, 1)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a probability, got {text!r}") from None
    if not 0.5 <= value < 1.0:  # NaN fails too
        raise argparse.ArgumentTypeError(f"must be within [0.5, 1), got {text}")
    return value


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="plan-mission",
        description=DESCRIPTION,
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("scenario", nargs="?", type=Path, help="the users.yaml scenario file")
    p.add_argument(
        "-o",
        "--output",
        type=Path,
        help="mission file to write (.plan or .waypoints; default mission.plan); with "
        "--example, the users.yaml to write (default: standard output)",
    )
    p.add_argument(
        "--algorithm",
        choices=ALGORITHM_CHOICES,
        help="service-order solver (overrides planner.algorithm; default double-q); "
        "double-q-paper and q-learning-paper are the paper's Algorithm 1 as written: of its "
        "state s = [w, v, t^S, t^F] their Q tables keep only w (users served or skipped), "
        "not position or time",
    )
    p.add_argument("--seed", type=_int_in(0, SEED_MAX),
                   help=f"random seed, 0..{SEED_MAX} (overrides planner.seed)")
    p.add_argument(
        "--timing",
        choices=("ruckig", "paper"),
        help="travel-time model (overrides planner.timing; default ruckig): ruckig = "
        "jerk-limited legs of the vehicle profile with its autopilot overheads; "
        "paper = d / c_U as in the paper",
    )
    p.add_argument("--episodes", type=_int_in(1, EPISODES_MAX),
                   help=f"learning episodes, 1..{EPISODES_MAX} (overrides planner.episodes)")
    p.add_argument("--time-limit", type=_seconds_in(TIME_LIMIT_MAX_S), metavar="S",
                   help="seconds the heuristic may search (the heuristic, and double-q "
                   "above 100 users; overrides planner.time_limit_s); it then returns its "
                   "best order so far")
    p.add_argument(
        "--autopilot",
        choices=("ardupilot", "px4"),
        default="ardupilot",
        help="mission dialect (default ardupilot)",
    )
    p.add_argument("--within-envelope", action="store_true",
                   help="cap c_U and the accelerations at 90 %% of the airframe's envelope "
                   "(what validate-mission reports the vehicle can hold) before planning")
    p.add_argument("--airframe",
                   help="airframe for --within-envelope (default: the profile's, else quad_x)")
    p.add_argument("--kml", type=Path, metavar="FILE",
                   help="also write the mission on a map as KML (.kml: Google Earth, QGIS, "
                   "QGroundControl): route, hover points, users, served or not")
    p.add_argument("--geojson", type=Path, metavar="FILE",
                   help="also write the same map as GeoJSON (.geojson, RFC 7946: QGIS)")
    add_wind_arguments(p)
    p.add_argument("--confidence", type=_probability, metavar="P",
                   help="plan so that each promised user is served in time with probability "
                   "at least P (0.5 to 0.999) under the wind's gusts (--gusts, "
                   "wind.turbulence_m_s); the table gives each user's probability "
                   "(overrides planner.confidence)")
    p.add_argument("-q", "--quiet", action="store_true", help="no table, no progress bar")
    g = p.add_argument_group("other actions")
    g.add_argument(
        "--schema", action="store_true", help="print the JSON Schema of users.yaml and exit"
    )
    g.add_argument(
        "--example",
        choices=("paper",),
        help="print a random scenario of the paper's setting as users.yaml and exit",
    )
    g.add_argument("--users", type=_int_in(1, 100_000), default=20,
                   help="users in --example (default 20)")
    return p


def _print_energy(result: object) -> None:
    """The predicted energy per stretch, the battery left at landing, who it left out."""
    from planner.pipeline import PlannedMission

    assert isinstance(result, PlannedMission)
    if result.energy is None:
        return
    battery = result.scenario.battery
    print(f"{'energy':<32} {'from s':>8} {'to s':>8} {'Wh':>7}"
          + (f" {'mAh':>7}" if battery is not None else ""))
    for item in result.energy:
        mah = f" {battery.mah(item.wh):>7.0f}" if battery is not None else ""
        print(f"{item.label[:32]:<32} {item.start_s:>8.1f} {item.end_s:>8.1f} "
              f"{item.wh:>7.2f}{mah}")
    total = result.mission_wh or 0.0
    if battery is None:
        print(f"mission energy {total:.2f} Wh (no battery given: not checked)")
    else:
        print(f"mission {total:.2f} Wh = {battery.mah(total):.0f} of "
              f"{battery.capacity_mah:.0f} mAh; {battery.left_pct(total):.1f} % left at "
              f"landing (reserve {battery.reserve_pct:g} %)")
    if result.left_out_for_energy:
        print(textwrap.fill("left out for energy (the deadlines admit them, the battery "
                            "does not): " + ", ".join(result.left_out_for_energy), 80))


def _print_table(result: object) -> None:
    from planner.pipeline import PlannedMission

    assert isinstance(result, PlannedMission)
    sc = result.scenario
    kinds = {u.id: u.kind for u in sc.users}
    p_col = result.p_served is not None
    print(
        f"{'#':>3}  {'user':<10} {'kind':<7} {'arrive s':>9} {'data s':>7} {'hold s':>7} "
        f"{'done s':>9} {'deadline s':>10} {'margin s':>9}" + (f" {'P':>6}" if p_col else "")
    )
    for k, v in enumerate(result.visits, 1):
        data, hold = result.data_s[v.index], result.problem.service_s[v.index]
        p = f" {result.p_served[k - 1]:>6.3f}" if result.p_served is not None else ""
        print(
            f"{k:>3}  {v.id:<10} {kinds[v.id]:<7} {v.arrive_s:>9.2f} {data:>7.2f} {hold:>7.2f} "
            f"{v.done_s:>9.2f} {v.deadline_s:>10.2f} {v.margin_s:>9.2f}{p}"
        )
    opt = "not computed" if result.optimum is None else f"{result.optimum:g}"
    print(
        f"satisfied {result.satisfied} of {len(sc.users)} users "
        f"({result.solution.algorithm}, {result.problem.timing} timing); optimum: {opt}"
    )
    if result.problem.orienteering:  # issue 23: the objective is the summed priority
        limit = sc.planner.mission_time_limit_s
        print(f"served value {result.value:g} (summed priority); priorities "
              + ", ".join(f"{v.id} {result.problem.priority[v.index]:g}"  # type: ignore[index]
                          for v in result.visits)
              + ("" if limit is None else f"; mission time limit {limit:g} s"))
    print(f"solver: {result.solution.method} in {result.solution.elapsed_s:.2f} s")
    if result.trajectory is not None:
        prof = result.profile
        wind = "" if sc.wind.calm else f" in wind {sc.wind.describe()}"
        print(f"mission {result.trajectory.duration_s:.1f} s with the {prof.name} profile "
              f"({prof.max_speed_m_s:g} m/s, {prof.max_accel_m_s2:g} m/s^2, "
              f"{prof.max_jerk_m_s3:g} m/s^3){wind}")
    _print_energy(result)
    margin = result.promise_margin
    if margin is not None:
        whose = ("planner.margin_s, margin_percent" if sc.planner.margin_s is not None
                 else f"{result.profile.name} profile; planner.margin_s")
        print(f"promised with max({margin[0]:g} s, {margin[1]:g} %) to spare ({whose})")
    if result.confidence is not None:
        print(f"planned for P >= {result.confidence:g} per promised user under gusts of "
              f"{sc.wind.turbulence_m_s:g} m/s (P: each user's probability)")
    for w in result.warnings:
        print(f"warning: {w}")
    if result.paper_order_check is not None:
        order, flown = result.paper_order_check
        # every user of a planned order is in time by the timing it was planned with
        share = "all of them finish" if flown == len(order) else f"only {flown} of them finish"
        print("for comparison: an order planned with the paper's timing (distance / c_U)\n"
              f"promises {len(order)} users; flown with real leg times, {share} in time")


def _summary_path(output: Path) -> Path:
    return output.with_name(output.stem + ".summary.json")


def _check_summary_is_ours(output: Path) -> None:
    """MissionFileError when the summary beside `output` belongs to another mission file.

    m.plan and m.waypoints share m.summary.json: writing one must not silently replace
    the summary of the other while that other still exists.
    """
    summary = _summary_path(output)
    try:
        owner = json.loads(summary.read_text(encoding="utf-8")).get("mission_file")
    except (OSError, ValueError, AttributeError):
        return  # none yet, or not ours to judge: it is replaced as before
    if isinstance(owner, str) and owner != output.name and (output.parent / owner).exists():
        raise MissionFileError(
            f"{output}: its summary {summary} belongs to {output.parent / owner}, which is "
            "still there; write to another name (or remove that mission first)")


def _travel_path(output: Path) -> Path:
    """The summary's binary sidecar of the travel matrix (above 100 users)."""
    return output.with_name(output.stem + ".travel_s.npy")


LINE_EVERY_S = 10.0  # a plain progress line at least this often during a long stage


class _Progress:
    """plan-mission's progress on stderr: a bar on a terminal, plain lines otherwise.

    Stages are the pipeline's notes plus our own last one, writing the files. `count`
    is how many stages the run will have, so the bar ends
    at count/count. While a solver runs, its work done (episodes, search nodes) is shown
    beside the stage. Without a terminal (a log), each stage prints one line and a long
    stage another every LINE_EVERY_S seconds; `mode` "off" (-q) prints nothing.
    """

    def __init__(self, count: int, mode: Literal["bar", "lines", "off"]) -> None:
        self.count = count
        self.mode = mode
        self.begun = 0  # stages begun
        self.name = ""
        self.last_line = 0.0
        self.t0 = time.monotonic()
        self.bar: Any = None
        if mode == "bar":
            # the stage's name and work last: on a narrow terminal, they are what is cut
            self.bar = stderr_bar(total=count, desc="planning", disable=False,
                                  bar_format="{n_fmt}/{total_fmt} |{bar:8}| {elapsed} "
                                  "{desc}{postfix}")

    def stage(self, name: str) -> None:
        """A new stage begins (the one before it is done)."""
        self.begun += 1
        self.name = name
        if self.bar is not None:
            self.bar.n = self.begun - 1
            self.bar.set_postfix_str("", refresh=False)
            self.bar.set_description_str(name)  # refreshes
        elif self.mode == "lines":
            self._line(name)

    def solver(self, p: SolverProgress) -> None:
        """A solver's report (planner.solvers.solve.report_progress)."""
        work = f"{p.done}/{p.total} {p.unit}" if p.total else f"{p.done} {p.unit}"
        if self.bar is not None:
            self.bar.set_postfix_str(work)  # tqdm limits the redraws
        elif self.mode == "lines" and time.monotonic() - self.last_line >= LINE_EVERY_S:
            self._line(f"{self.name}: {work}")

    def finish(self) -> None:
        """Every stage is done: the bar shows count/count before it goes."""
        if self.bar is not None:
            self.bar.n = self.count
            self.bar.refresh()

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()

    def _line(self, text: str) -> None:
        self.last_line = time.monotonic()
        print(f"plan-mission: [{self.begun}/{self.count}] {text} "
              f"({self.last_line - self.t0:.1f} s)", file=sys.stderr, flush=True)


def _progress_for(scenario: Scenario, args: argparse.Namespace) -> _Progress:
    """The progress display of this run, its stages counted as `pipeline.plan` goes."""
    timing = args.timing or scenario.planner.timing
    exact = len(scenario.users) <= scenario.planner.exact_max_users
    # stages: radio, [energy], learning, [exact optimum], [paper-timing comparison], writing
    ruckig = timing == "ruckig"
    count = 3 + exact + ruckig + (ruckig and scenario.battery is not None)
    mode: Literal["bar", "lines", "off"] = (
        "off" if args.quiet else "bar" if sys.stderr.isatty() else "lines")
    return _Progress(count, mode)


def _say_if_compiling(scenario: Scenario, args: argparse.Namespace) -> None:
    """One line on stderr when this run must compile the solvers first (the first run
    after an install or an update), so that a silent minute is not taken for a hang."""
    from planner.solvers.solve import ENTRY_KERNELS, LARGE_USERS, uncompiled_kernels

    algorithm = args.algorithm or scenario.planner.algorithm
    names = set(ENTRY_KERNELS.get(algorithm, ()))
    if len(scenario.users) <= scenario.planner.exact_max_users:
        names |= set(ENTRY_KERNELS["exact"])
    if algorithm == "heuristic" or len(scenario.users) > LARGE_USERS:
        names |= set(ENTRY_KERNELS["heuristic"])
    if uncompiled_kernels(tuple(sorted(names))):
        print("plan-mission: compiling the solvers for this machine first (once after an "
              "install or update: up to a minute on 2 cores; later runs reuse the "
              "compiled code)", file=sys.stderr, flush=True)


def _run(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    if args.schema:
        from planner.scenario import scenario_json_schema

        print(json.dumps(scenario_json_schema(), indent=2))
        return EXIT_OK
    if args.example:
        import yaml

        from planner.examples import paper_scenario
        from planner.scenario import scenario_to_dict

        sc = paper_scenario(args.users, 0 if args.seed is None else args.seed)
        text = (f"# {sc.source}: disc r = 200 m, half aerial, Table I, T_i = 50 s\n"
                + yaml.safe_dump(scenario_to_dict(sc), sort_keys=False,
                                 default_flow_style=None))
        if args.output is None:
            print(text, end="")
        elif args.output.suffix.lower() not in (".yaml", ".yml"):
            parser.error(f"-o {args.output}: --example writes a users.yaml; give a name "
                         "ending in .yaml")
        else:
            atomic_write_files([(args.output, text)])
            if not args.quiet:
                print(f"wrote {args.output}")
        return EXIT_OK
    if args.scenario is None:
        parser.error("give a users.yaml scenario (or --schema / --example)")
    if args.output is None:
        args.output = Path("mission.plan")
    if args.output.suffix.lower() not in (".plan", ".waypoints"):
        raise MissionFileError(f"{args.output}: unknown extension; use .plan or .waypoints")
    maps = [(opt, path) for opt, path in (("--kml", args.kml), ("--geojson", args.geojson))
            if path is not None]
    for opt, path in maps:
        if path.suffix.lower() != (ext := "." + opt.removeprefix("--")):
            raise MissionFileError(f"{opt} {path}: unknown extension; use {ext}")
    refuse_overwriting({"-o": args.output, "the plan's summary": _summary_path(args.output),
                        "its travel-time sidecar": _travel_path(args.output),
                        "--kml": args.kml, "--geojson": args.geojson},
                       {"the scenario": args.scenario})
    _check_summary_is_ours(args.output)

    from planner.mavlink.plan_file import mission_text
    from planner.pipeline import (
        mission_plan,
        plan,
        require_origin,
        summary_dict,
        travel_sidecar,
    )
    from planner.scenario import load_scenario
    from planner.solvers.solve import report_progress

    scenario = scenario_in_wind(load_scenario(args.scenario), args)
    require_origin(scenario)  # fail before the work, not after
    if (args.algorithm or scenario.planner.algorithm) == "exact" and \
            len(scenario.users) > EXACT_MAX_USERS:
        raise ScenarioError(str(args.scenario), [
            f"planner.algorithm: exact handles at most {EXACT_MAX_USERS} users, the scenario "
            f"has {len(scenario.users)}; use double-q (the default)"])
    if args.within_envelope:
        from planner.flight import AIRFRAMES, airframe_envelope
        from planner.flight.validate import resolve_airframe, scenario_within_envelope
        from planner.timing import vehicle_profile

        airframe = resolve_airframe(vehicle_profile(scenario), args.airframe)
        if airframe not in AIRFRAMES:
            parser.error(f"--airframe {airframe!r}: known airframes: {', '.join(AIRFRAMES)}")
        before = scenario.uav.speed_m_s
        scenario = scenario_within_envelope(scenario, airframe_envelope(airframe))
        if not args.quiet:
            print(f"within the {airframe} envelope: c_U {before:g} -> "
                  f"{scenario.uav.speed_m_s:g} m/s", file=sys.stderr)
    if not args.quiet:
        _say_if_compiling(scenario, args)
    progress = _progress_for(scenario, args)
    try:
        with report_progress(progress.solver):
            result = plan(
                scenario,
                algorithm=args.algorithm,
                seed=args.seed,
                timing=args.timing,
                episodes=args.episodes,
                autopilot=args.autopilot,
                stage=progress.stage,
                time_limit_s=args.time_limit,
                confidence=args.confidence,
            )
        progress.stage("writing the mission")
        mission = mission_plan(result, args.autopilot)
        sidecar = travel_sidecar(result)
        summary = summary_dict(result, None if sidecar is None
                               else _travel_path(args.output).name)
        summary["mission_file"] = args.output.name
        summary["autopilot"] = args.autopilot
        files: list[tuple[Path, str | bytes]] = [
            (args.output, mission_text(mission, args.output)),
            (_summary_path(args.output), json.dumps(summary, indent=2, allow_nan=False) + "\n"),
        ]
        if sidecar is not None:
            files.append((_travel_path(args.output), sidecar))
        if maps:
            from planner.mapfiles import geojson_text, kml_text, mission_map

            where = mission_map(result)
            files += [(path, kml_text(where) if opt == "--kml" else geojson_text(where))
                      for opt, path in maps]
        # the plan, its summary, its sidecar and its maps are one output: all or none; a
        # sidecar of an earlier plan of this name no longer belongs (its summary is gone)
        atomic_write_files(files, remove=[] if sidecar is not None
                           else [_travel_path(args.output)])
        progress.finish()
    finally:
        progress.close()
    if not args.quiet:
        _print_table(result)
        extra = "" if sidecar is None else f" (travel times in {_travel_path(args.output)})"
        print(f"wrote {args.output} and {_summary_path(args.output)}{extra}")
        if maps:
            print("wrote the map: " + ", ".join(str(path) for _, path in maps))
    return EXIT_OK


def main(argv: list[str] | None = None) -> int:
    """Console entry point of plan-mission."""
    parser = _parser()
    args = parser.parse_args(argv)
    return run_guarded(lambda: _run(args, parser), bad_input=(ScenarioError, MissionFileError))


if __name__ == "__main__":
    sys.exit(main())


__all__ = ["EXIT_BAD_INPUT", "PlannerError", "main"]
