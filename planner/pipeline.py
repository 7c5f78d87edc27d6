"""From a scenario to a planned mission: the pure part of `plan-mission` (no disk I/O).

Scenario -> Problem (rates, service and travel times; with a battery, the energy matrix
and budget of issue 22) -> Solution (service order) -> timeline -> MissionPlan, plus the
exact optimum for comparison where it is tractable, and the energy of every stretch of
the mission from the take-off to the disarm (`planner.energy`).
"""

from __future__ import annotations

import dataclasses
import io
import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass
from statistics import NormalDist
from typing import Any

import numpy as np
from numpy.typing import NDArray

from planner.energy import (
    ENERGY_ALLOWANCE,
    EnergyItem,
    energy_matrix,
    node_hover_w,
    trajectory_energy,
)
from planner.errors import InfeasibleTrajectory, PlannerError, ScenarioError
from planner.geo import GeoPoint, enu_to_geodetic
from planner.mavlink.plan_file import Autopilot, MissionPlan, Waypoint, build_mission
from planner.motion import (
    START_ID,
    UNFLYABLE_S,
    Stop,
    Trajectory,
    build_trajectory,
    travel_time_sd_matrix,
    wind_limited_legs,
)
from planner.profiles import VehicleProfile, get_profile
from planner.radio import dwell_radii_m, hover_points, user_rates_bps
from planner.scenario import Scenario
from planner.solvers import Solution, solve
from planner.solvers.solve import LARGE_USERS, ORIENTEERING_ALGORITHMS
from planner.solvers.windows import MAX_USERS as WINDOW_EXACT_MAX_USERS
from planner.solvers.windows import MAX_USERS_TURN as WINDOW_EXACT_MAX_USERS_TURN
from planner.timing import (
    DEADLINE_SLACK_S,
    ENERGY_SLACK_WH,
    Problem,
    Visit,
    build_problem,
    commanded_holds,
    served_value,
    skip_unsatisfiable,
    timeline,
    vehicle_profile,
    with_commanded_holds,
)
from planner.wind import CALM, WIND_LIMITED_ALLOWANCE, min_headway_m_s

SUMMARY_SCHEMA = "planner.summary/1"
# Above this many users the summary's `travel_s` is null and the matrix goes to a binary
# sidecar (`travel_s_file`, a .npy beside the summary): at U = 5000 the JSON matrix alone
# is 600 MB, the .npy 200 MB and read back exactly.
SUMMARY_INLINE_TRAVEL_MAX_USERS = 100

Stage = Callable[[str], None]


@dataclass(frozen=True)
class PlannedMission:
    """Everything `plan-mission` computed for a scenario."""

    scenario: Scenario
    problem: Problem
    solution: Solution
    visits: tuple[Visit, ...]
    optimum: float | None  # the exact optimum's summed priority (its count by default)
    rates_bps: NDArray[np.float64]
    hover_enu_m: NDArray[np.float64]
    profile: VehicleProfile
    trajectory: Trajectory | None  # ruckig timing only
    paper_order_check: tuple[tuple[int, ...], int] | None  # (paper-timing order, flown count)
    # the transmission time each user's data needs (eq. (10)); `problem.service_s` is the
    # hold the autopilot is commanded and flies (ArduPilot: whole seconds, at least 1)
    data_s: NDArray[np.float64]
    autopilot: str
    warnings: tuple[str, ...]  # c_U beyond the profile or the airframe (envelope_warnings)
    # --confidence P: the P planned for, and each visit's probability of being served in
    # time under the wind's gusts (the normal model of `served_probabilities`)
    confidence: float | None = None
    p_served: tuple[float, ...] | None = None
    # the predicted energy of every stretch from the take-off to the disarm (ruckig
    # timing and a profile with a power model); users the deadlines alone would admit
    # but the battery does not (`left_out_for_energy`)
    energy: tuple[EnergyItem, ...] | None = None
    left_out_for_energy: tuple[str, ...] = ()
    # (s, percent): a user was promised with max(s, percent % of its finish) to spare
    # (ruckig timing; planner.margin_s or the profile's promise_margin_s); None: none
    promise_margin: tuple[float, float] | None = None
    # how far from each hover point its link keeps DWELL_RATE_SHARE of the rate (m):
    # where the flown check counts the service (`radio.dwell_radii_m`)
    dwell_radii_m: NDArray[np.float64] | None = None

    @property
    def satisfied(self) -> int:
        return sum(v.satisfied for v in self.visits)

    @property
    def value(self) -> float:
        """The objective: the summed priority of the users served in time (issue 23;
        with unit priorities the count of eq. (13))."""
        assert self.problem.priority is not None
        return float(sum(self.problem.priority[v.index] for v in self.visits
                         if v.satisfied))

    @property
    def mission_wh(self) -> float | None:
        """The predicted energy of the whole mission (Wh), take-off to disarm."""
        return None if self.energy is None else sum(item.wh for item in self.energy)


def plan(
    scenario: Scenario,
    *,
    algorithm: str | None = None,
    seed: int | None = None,
    timing: str | None = None,
    episodes: int | None = None,
    stage: Stage | None = None,
    autopilot: str = "ardupilot",
    time_limit_s: float | None = None,
    confidence: float | None = None,
) -> PlannedMission:
    """Plan the service order of a scenario for `autopilot` (its holds are the service).

    `time_limit_s` (default: the scenario's planner.time_limit_s) bounds the heuristic's
    search, for `heuristic` and for double-q above LARGE_USERS users. `confidence` P
    (default planner.confidence; ruckig timing) plans on each leg's P-quantile under the
    wind's gusts (`motion.travel_time_sd_matrix`), so that every promised user is served
    in time with probability at least P; the timeline stays the mean one.
    Raises PlannerError for unusable settings.
    """
    cfg = scenario.planner
    asked = algorithm  # None: the scenario's (or the default) solver, not the caller's
    algorithm = algorithm or cfg.algorithm
    seed = cfg.seed if seed is None else seed
    timing = timing or cfg.timing
    limit = cfg.time_limit_s if time_limit_s is None else time_limit_s
    confidence = cfg.confidence if confidence is None else confidence
    if timing != "ruckig":
        confidence = None  # the paper's timing has no gusts
    note = stage or (lambda _s: None)
    note("radio model and travel times")
    pts = hover_points(scenario)
    rates = user_rates_bps(scenario, pts)
    try:
        exact_problem = build_problem(scenario, timing)
        problem = with_commanded_holds(exact_problem, autopilot)
        profile = vehicle_profile(scenario)
    except InfeasibleTrajectory as exc:  # a wind beyond the vehicle (motion.wind_speeds)
        raise ScenarioError(scenario.source, [f"wind: {exc}"]) from None
    except ValueError as exc:
        raise PlannerError(f"{scenario.source}: {exc}") from None
    assert problem.release_s is not None
    if np.any(problem.release_s > 0.0):
        # the solvers wait for a release (timing.timeline), but the mission file does not
        # yet command that wait as part of the user's hold: refuse rather than fly early
        raise PlannerError(f"{scenario.source}: users[].available_from_s is taken by the "
                           "solvers (planner.solve) but plan-mission cannot yet command the "
                           "wait in the mission; remove it to plan")
    warnings: tuple[str, ...] = ()
    if problem.orienteering and asked is None and algorithm not in ORIENTEERING_ALGORITHMS:
        # priorities or a mission time limit: the learners do not take them (yet), so the
        # solver nobody asked for by name is the one that does
        warnings += (f"priorities or a mission time limit: planned with the heuristic "
                     f"(planner.algorithm {algorithm} does not take them yet)",)
        algorithm = "heuristic"
    if scenario.battery is not None and timing == "ruckig":
        note("energy of every leg")
        problem = with_energy(scenario, problem, profile, pts)
    elif scenario.battery is not None:
        warnings += ("the battery is not checked with paper timing (d / c_U has no "
                     "trajectory to integrate the power over); plan with ruckig timing",)
    if algorithm == "heuristic":
        note("planning the service order (heuristic)")
    elif algorithm == "double-q" and problem.n_users > LARGE_USERS:
        note(f"learning the service order (double-q above {LARGE_USERS} users: the "
             "heuristic, then the learner on its candidate users)")
    else:
        note(f"learning the service order ({algorithm})")

    def run(pb: Problem, alg: str) -> Solution:
        try:
            return solve(pb, alg, seed=seed, episodes=episodes or cfg.episodes,
                         alpha=cfg.alpha, gamma=cfg.gamma, epsilon=cfg.epsilon,
                         time_limit_s=limit)
        except ValueError as exc:
            raise PlannerError(str(exc)) from None

    sd = None
    # what the solvers see: legs the wind slows to the lean limit with their allowance
    # (WIND_LIMITED_ALLOWANCE), and with --confidence the legs' P-quantiles in the gusts
    planned = problem
    if problem.energy_wh is not None:  # and the predicted energies with their allowance
        planned = dataclasses.replace(planned,
                                      energy_wh=problem.energy_wh * (1.0 + ENERGY_ALLOWANCE))
    if timing == "ruckig" and scenario.wind.speed_m_s > 0.0:
        limited, _ = wind_limited_legs(scenario.uav.start_enu_m, pts, scenario.uav.altitude_m,
                                       profile, scenario.wind)
        margin = np.where(limited & (problem.travel_s < UNFLYABLE_S),
                          WIND_LIMITED_ALLOWANCE * problem.travel_s, 0.0)
        planned = dataclasses.replace(planned, travel_s=problem.travel_s + margin)
    if confidence is not None:
        sd = travel_time_sd_matrix(scenario.uav.start_enu_m, pts, scenario.uav.altitude_m,
                                   profile, scenario.wind)
        z = NormalDist().inv_cdf(confidence)
        planned = dataclasses.replace(planned, travel_s=planned.travel_s + z * sd)
    promise: tuple[float, float] | None = None
    if timing == "ruckig":
        promise = (profile.promise_margin_s if cfg.margin_s is None else cfg.margin_s,
                   cfg.margin_percent)
        if not any(promise):
            promise = None
    if promise is not None:
        planned = dataclasses.replace(planned, deadline_s=promise_deadlines_s(
            planned.deadline_s, *promise))
    solution = run(planned, algorithm)
    # every solver's order within the deadlines and the battery, whether it knows the
    # energy constraint or not (planner.timing.skip_unsatisfiable)
    solution = dataclasses.replace(solution, order=skip_unsatisfiable(planned, solution.order))
    optimum = None
    exact_users = cfg.exact_max_users
    if planned.orienteering:  # the exact programme of solvers.windows
        exact_users = min(exact_users, WINDOW_EXACT_MAX_USERS_TURN if planned.turn_s > 0.0
                          else WINDOW_EXACT_MAX_USERS)
    if problem.n_users <= exact_users:
        note("exact optimum (branch and bound)")
        best = solution.order if algorithm == "exact" else skip_unsatisfiable(
            planned, run(planned, "exact").order)
        value = served_value(planned, best)
        optimum = int(value) if value.is_integer() else value
    trajectory = None
    paper_check = None
    if timing == "ruckig":
        stops = [Stop(problem.ids[i], (float(pts[i, 0]), float(pts[i, 1]), float(pts[i, 2])),
                      float(problem.service_s[i])) for i in solution.order]
        trajectory = build_trajectory(scenario.uav.start_enu_m, stops, scenario.uav.altitude_m,
                                      profile, scenario.planner.end, scenario.wind)
        check_headway(scenario, trajectory)
        mission_limit = scenario.planner.mission_time_limit_s
        if mission_limit is not None and trajectory.duration_s > mission_limit + 1e-6:
            warnings += (f"the mission ends at {trajectory.duration_s:.1f} s, after its "
                         f"mission_time_limit_s ({mission_limit:g} s)",)
        # what planning on the paper's d / c_U would have given, flown with real times
        note("paper-timing order (for comparison)")
        try:
            paper_problem = with_commanded_holds(build_problem(scenario, "paper"), autopilot)
        except ValueError as exc:
            raise PlannerError(f"{scenario.source}: {exc}") from None
        paper_order = run(paper_problem, algorithm).order
        paper_check = (paper_order, sum(v.satisfied for v in timeline(problem, paper_order)))
    visits = timeline(problem, solution.order)
    warnings += dialect_warnings(scenario, autopilot)
    warnings += envelope_warnings(scenario, profile, autopilot)
    if timing == "ruckig" and scenario.wind.speed_m_s > 0.0:
        calm = with_commanded_holds(
            build_problem(dataclasses.replace(scenario, wind=CALM), timing), autopilot)
        warnings += wind_warnings(scenario, visits, timeline(calm, solution.order))
    energy = None
    if trajectory is not None and profile.power is not None:
        energy = trajectory_energy(trajectory, profile.power)
    left_out = tuple(planned.ids[i] for i in left_out_for_energy(planned, solution.order))
    return PlannedMission(scenario, problem, solution, visits,
                          optimum, rates, pts, profile, trajectory, paper_check,
                          data_s=exact_problem.service_s, autopilot=autopilot,
                          warnings=warnings, confidence=confidence,
                          p_served=None if sd is None else served_probabilities(visits, sd),
                          energy=energy, left_out_for_energy=left_out,
                          promise_margin=promise, dwell_radii_m=dwell_radii_m(scenario, pts))


def promise_deadlines_s(deadline_s: NDArray[np.float64], margin_s: float,
                        margin_percent: float) -> NDArray[np.float64]:
    """The deadlines the solvers plan to: a user is promised when it finishes
    max(`margin_s`, `margin_percent` % of its finish time) before its own deadline T,
    i.e. by min(T - margin_s, T / (1 + margin_percent / 100)) (never below 0)."""
    tight = np.minimum(deadline_s - margin_s, deadline_s / (1.0 + margin_percent / 100.0))
    return np.maximum(tight, 0.0)


def with_energy(scenario: Scenario, problem: Problem, profile: VehicleProfile,
                hover_enu_m: NDArray[np.float64]) -> Problem:
    """`problem` with the energy matrix of its commanded holds (`energy.energy_matrix`) and
    the battery's budget above its reserve. ScenarioError when the profile has no power
    model or the battery cannot even take off and end the mission with no user (with
    ENERGY_ALLOWANCE, as the solvers see it)."""
    battery = scenario.battery
    assert battery is not None
    if profile.power is None:
        raise ScenarioError(scenario.source, [
            f"battery: the {profile.name} profile has no power model; give uav.power "
            "(docs/energy.md) or use the arducopter or px4 profile"])
    try:
        energy = energy_matrix(scenario.uav.start_enu_m, hover_enu_m, scenario.uav.altitude_m,
                               problem.service_s, profile, profile.power, scenario.planner.end,
                               scenario.wind)
    except InfeasibleTrajectory as exc:
        raise ScenarioError(scenario.source, [f"wind: {exc}"]) from None
    budget = battery.budget_wh
    alone = float(energy[0, 0]) * (1.0 + ENERGY_ALLOWANCE)
    if alone > budget + ENERGY_SLACK_WH:
        raise ScenarioError(scenario.source, [
            f"battery: the take-off and the end of the mission alone need {alone:.2f} Wh "
            f"({battery.mah(alone):.0f} mAh, with the {100 * ENERGY_ALLOWANCE:g} % "
            f"allowance), more than the {budget:.2f} Wh above the "
            f"{battery.reserve_pct:g} % reserve of a {battery.capacity_wh:.2f} Wh battery; "
            "no user can be served (a bigger battery, a smaller reserve or a lower altitude)"])
    hover_w = node_hover_w(scenario.uav.start_enu_m, hover_enu_m, scenario.uav.altitude_m,
                           profile.power, scenario.wind)
    return dataclasses.replace(problem, energy_wh=energy, energy_budget_wh=budget,
                               hover_w=hover_w)


def left_out_for_energy(problem: Problem, order: tuple[int, ...]) -> tuple[int, ...]:
    """Users not in `order` that the deadlines alone would admit (inserting them somewhere
    keeps every user of the order, and them, in time: eqs. (11)-(12)) but the battery does
    not (no such insertion fits the energy budget with every prefix able to end the
    mission, as `timing.skip_unsatisfiable` requires). Empty without an energy budget."""
    if not problem.energy_bound or problem.energy_wh is None:
        return ()
    e = problem.energy_wh
    budget = problem.energy_budget_wh + ENERGY_SLACK_WH
    nodes = [0, *(i + 1 for i in order)]
    n = len(order)
    visits = timeline(problem, order)
    done = [0.0, *(v.done_s for v in visits)]  # done[k]: leaving node k of `nodes`
    slack = [v.deadline_s + DEADLINE_SLACK_S - v.done_s for v in visits]
    # before[k]: the energy spent when leaving node k; end[k]: that plus ending from it
    before = [0.0]
    for a, b in itertools.pairwise(nodes):
        before.append(before[-1] + float(e[a, b]))
    ending = [before[k] + float(e[nodes[k], 0]) for k in range(n + 1)]
    # the least time slack and the most energy need from position k on (for the users after)
    suffix_slack = [math.inf] * (n + 1)
    suffix_end = [-math.inf] * (n + 2)
    for k in range(n - 1, -1, -1):
        suffix_slack[k] = min(slack[k], suffix_slack[k + 1])
    for k in range(n, -1, -1):
        suffix_end[k] = max(ending[k], suffix_end[k + 1])
    out = []
    kept = set(order)
    for u in range(problem.n_users):
        if u in kept:
            continue
        in_time = fits = False
        for k in range(n + 1):  # insert u after node k
            a = nodes[k]
            done_u = done[k] + float(problem.travel_s[a, u + 1]) + float(problem.service_s[u])
            if done_u > problem.deadline_s[u] + DEADLINE_SLACK_S:
                continue
            if k < n:
                b = nodes[k + 1]
                delay = done_u + float(problem.travel_s[u + 1, b]) - (
                    done[k] + float(problem.travel_s[a, b]))
                if delay > suffix_slack[k]:
                    continue
                extra = float(e[a, u + 1] + e[u + 1, b] - e[a, b])
            else:
                extra = float(e[a, u + 1])
            in_time = True
            here = before[k] + float(e[a, u + 1]) + float(e[u + 1, 0])
            later = suffix_end[k + 1] + extra if k < n else -math.inf
            if here <= budget and later <= budget:
                fits = True
                break
        if in_time and not fits:
            out.append(u)
    return tuple(out)


def served_probabilities(visits: tuple[Visit, ...], sd_s: NDArray[np.float64]) -> tuple[
        float, ...]:
    """Each visit's probability of being served in time: its completion is the mean
    timeline's plus the sum of the independent normal spreads `sd_s` (U+1, U+1) of the
    legs flown up to it, P = Phi(margin / sqrt(sum of variances)); 1 or 0 where nothing
    spreads (the margin's sign)."""
    out = []
    var = 0.0
    pos = 0
    for v in visits:
        var += float(sd_s[pos, v.index + 1]) ** 2
        pos = v.index + 1
        margin = v.deadline_s - v.done_s
        if var > 0.0:
            out.append(NormalDist().cdf(margin / math.sqrt(var)))
        else:
            out.append(1.0 if v.satisfied else 0.0)
    return tuple(out)


# A promised user whose margin the wind shrinks by more than this share gets a warning.
WIND_MARGIN_WARNING = 0.5


def check_headway(scenario: Scenario, trajectory: Trajectory) -> None:
    """ScenarioError naming every leg of `trajectory` that the scenario's wind leaves
    with less ground speed than `min_headway_m_s`: say no before anything is written or
    uploaded. The solvers avoid such legs (UNFLYABLE_S); the return home cannot."""
    wind = scenario.wind
    need = min_headway_m_s(wind)
    slow = []
    for leg in trajectory.legs:
        speed = leg.wind_speed_m_s  # what build_trajectory flew it with in this wind
        if leg.kind == "cruise" and speed is not None and speed < need:
            to = "home" if leg.to_id == START_ID else repr(leg.to_id)
            slow.append(f"{leg.from_id!r} -> {to} ({speed:.1f} m/s)")
    if slow:
        raise ScenarioError(scenario.source, [
            f"wind: {wind.describe()} leaves the {trajectory.profile.name} profile (top "
            f"airspeed {trajectory.profile.max_airspeed_m_s:g} m/s) less than {need:g} m/s "
            f"of ground speed on {', '.join(slow)}; the mission is not flyable in this "
            "wind (fly another day, or closer users)"])


# PX4 v1.14's MPC_XY_VEL_MAX default (mc_pos_control_params.c): the fastest it flies a mission
PX4_MAX_SPEED_M_S = 12.0


def wind_warnings(scenario: Scenario, visits: tuple[Visit, ...],
                  calm: tuple[Visit, ...]) -> tuple[str, ...]:
    """A sentence for each promised user whose margin the wind shrinks by more than
    WIND_MARGIN_WARNING of what it is in still air (the same order, flown calm)."""
    out = []
    for v, c in zip(visits, calm, strict=True):
        if not v.satisfied or c.margin_s <= 0.0:
            continue
        lost = c.margin_s - v.margin_s
        if lost > WIND_MARGIN_WARNING * c.margin_s:
            out.append(f"the wind ({scenario.wind.describe()}) takes {lost:.1f} s of "
                       f"{v.id}'s {c.margin_s:.1f} s margin ({100 * lost / c.margin_s:.0f} %); "
                       f"{v.margin_s:.1f} s are left")
    return tuple(out)


# the vehicle profile whose timing, holds and margin stand for each mission dialect
DIALECT_PROFILES: dict[str, str] = {"ardupilot": "arducopter", "px4": "px4"}


def dialect_warnings(scenario: Scenario, autopilot: str) -> tuple[str, ...]:
    """A sentence when the scenario's vehicle profile stands for another autopilot than
    the mission's dialect: the plan's times, holds and promise margin are that other
    autopilot's (ArduCopter and PX4 differ by seconds per leg, docs/motion.md). The
    paper profile stands for none."""
    own = DIALECT_PROFILES.get(autopilot)
    name = scenario.uav.profile
    if own is None or name == own or name not in DIALECT_PROFILES.values():
        return ()
    return (f"uav.profile is {name} but the mission is for {autopilot} (--autopilot): its "
            f"times, holds and promise margin are the {name} profile's, not the autopilot's "
            f"that flies it; set uav.profile: {own} in {scenario.source}",)


def envelope_warnings(scenario: Scenario, profile: VehicleProfile,
                      autopilot: str = "ardupilot") -> tuple[str, ...]:
    """Sentences for a c_U the autopilot will not fly as planned, or beyond the airframe.

    The mission commands c_U with DO_CHANGE_SPEED. ArduCopter's AC_WPNav takes it as it
    is (no clamp to WPNAV_SPEED), so a paper-sized 50 m/s reaches the vehicle: warned
    above the profile's cruise speed. PX4 flies it up to MPC_XY_VEL_MAX and caps it
    there (FlightTaskAuto::_evaluateTriplets), so the legs would be slower than
    planned: warned above PX4_MAX_SPEED_M_S (a c_U above MPC_XY_CRUISE is PX4's normal).
    """
    c_u = scenario.uav.speed_m_s
    base = get_profile(scenario.uav.profile)
    out = []
    if autopilot == "px4":
        if c_u > PX4_MAX_SPEED_M_S:
            out.append(
                f"c_U = {c_u:g} m/s is above PX4's MPC_XY_VEL_MAX ({PX4_MAX_SPEED_M_S:g} m/s, "
                "its default): PX4 caps the mission's DO_CHANGE_SPEED there, so every leg "
                "would be flown slower than planned; plan with a uav.speed_m_s of at most "
                f"{PX4_MAX_SPEED_M_S:g} (or raise MPC_XY_VEL_MAX on the vehicle)"
            )
    elif scenario.uav.profile != "paper" and c_u > base.max_speed_m_s:
        out.append(
            f"c_U = {c_u:g} m/s is above the {base.name} profile's cruise speed "
            f"({base.max_speed_m_s:g} m/s); the mission commands it with DO_CHANGE_SPEED "
            "and the autopilot does not clamp it"
        )
    if profile.airframe is not None:
        from planner.flight import airframe_envelope

        env = airframe_envelope(profile.airframe)
        if c_u > env.max_speed_m_s:
            out.append(
                f"c_U = {c_u:g} m/s is beyond the {env.airframe} airframe's envelope (it "
                f"holds {env.max_speed_m_s:.1f} m/s at {env.max_tilt_deg:.0f} deg tilt); "
                "plan with --within-envelope or a lower uav.speed_m_s"
            )
    return tuple(out)


def require_origin(sc: Scenario) -> GeoPoint:
    """The scenario's geodetic origin; a ScenarioError when a mission file needs one."""
    if sc.origin is None:
        raise ScenarioError(
            sc.source,
            [
                "origin: a mission file needs a geodetic origin "
                "(add origin: {lat_deg: ..., lon_deg: ..., alt_amsl_m: ...})"
            ],
        )
    return sc.origin


def mission_plan(result: PlannedMission, autopilot: Autopilot = "ardupilot") -> MissionPlan:
    """The MAVLink mission: take-off to H, speed c_U, a waypoint per served user, end."""
    sc = result.scenario
    origin = require_origin(sc)
    start = np.asarray(sc.uav.start_enu_m, float)
    home = enu_to_geodetic(start, origin)
    # keep the input's altitude exactly (an ENU round trip gives 584.0000000000479), and
    # the origin's coordinates when the start is the origin
    home = GeoPoint(origin.lat_deg if start[0] == start[1] == 0.0 else home.lat_deg,
                    origin.lon_deg if start[0] == start[1] == 0.0 else home.lon_deg,
                    origin.alt_amsl_m + float(start[2]))
    waypoints = []
    prof = result.profile
    for v in result.visits:
        p = enu_to_geodetic(result.hover_enu_m[v.index], origin)
        waypoints.append(
            Waypoint(
                p.lat_deg,
                p.lon_deg,
                float(result.hover_enu_m[v.index, 2] - start[2]),
                commanded_hold_s(float(result.problem.service_s[v.index]), prof, autopilot),
                prof.acceptance_radius_m or 0.0,
            )
        )
    return build_mission(
        home,
        sc.uav.altitude_m - start[2],
        sc.uav.speed_m_s,
        waypoints,
        end=sc.planner.end,
        autopilot=autopilot,
    )


def commanded_hold_s(hold_s: float, profile: VehicleProfile, autopilot: str) -> float:
    """A waypoint's param1: the hold the timeline counts from rest plus the profile's
    `hold_lead_s` (PX4's timer runs while it brakes inside the acceptance radius); a
    lead is rounded up to whole seconds for ArduPilot, which stores no fraction."""
    if profile.hold_lead_s == 0.0:
        return hold_s
    return float(commanded_holds(np.array([hold_s + profile.hold_lead_s]), autopilot)[0])


def travel_sidecar(result: PlannedMission) -> bytes | None:
    """The travel matrix as .npy bytes when the summary leaves it out; else None."""
    if result.problem.n_users <= SUMMARY_INLINE_TRAVEL_MAX_USERS:
        return None
    buf = io.BytesIO()
    np.save(buf, np.asarray(result.problem.travel_s, np.float64), allow_pickle=False)
    return buf.getvalue()


def summary_dict(result: PlannedMission, travel_s_file: str | None = None) -> dict[str, Any]:
    """The mission.summary.json content (schema planner.summary/1).

    Each user carries `data_s`, the transmission time its data needs (eq. (10)), and
    `hold_s`, the hold the autopilot is commanded and flies (ArduPilot: whole seconds);
    summaries written before `data_s` called it `service_s`. Up to
    SUMMARY_INLINE_TRAVEL_MAX_USERS users `travel_s` holds the matrix; above, it is
    null and `travel_s_file` names the .npy sidecar (`travel_sidecar`) beside the summary.
    """
    inline = result.problem.n_users <= SUMMARY_INLINE_TRAVEL_MAX_USERS
    if not inline and travel_s_file is None:
        raise ValueError("a summary of this many users needs the name of its travel_s_file")
    sc, pb, sol = result.scenario, result.problem, result.solution
    traj, check = result.trajectory, result.paper_order_check
    users = [
        {
            "id": u.id,
            "kind": u.kind,
            "enu_m": [round(c, 4) for c in u.enu_m],
            "hover_enu_m": [round(float(c), 4) for c in result.hover_enu_m[i]],
            "data_mbit": u.data_mbit,
            "endurance_s": u.endurance_s,
            "rate_mbps": float(result.rates_bps[i] / 1e6),
            # where the flown check counts its service (radio.dwell_radii_m)
            "dwell_radius_m": None if result.dwell_radii_m is None
            else float(result.dwell_radii_m[i]),
            "data_s": float(result.data_s[i]),  # what the data needs (eq. (10))
            "hold_s": float(pb.service_s[i]),  # what the autopilot is commanded and flies
            "priority": u.priority,  # its weight in the objective (issue 23)
            "available_from_s": u.available_from_s,
        }
        for i, u in enumerate(sc.users)
    ]
    return {
        "schema": SUMMARY_SCHEMA,
        "scenario": sc.source,
        "algorithm": sol.algorithm,
        "seed": sol.seed,
        "episodes": sol.episodes,
        "timing": pb.timing,
        "autopilot": result.autopilot,
        "warnings": list(result.warnings),
        "altitude_m": sc.uav.altitude_m,
        "speed_m_s": sc.uav.speed_m_s,
        "wind": dict(vars(sc.wind)),
        "origin": None
        if sc.origin is None
        else {
            "lat_deg": sc.origin.lat_deg,
            "lon_deg": sc.origin.lon_deg,
            "alt_amsl_m": sc.origin.alt_amsl_m,
        },
        "users": users,
        "start_enu_m": list(sc.uav.start_enu_m),
        "travel_s": [[float(x) for x in row] for row in pb.travel_s] if inline else None,
        "travel_s_file": None if inline else travel_s_file,
        "travel_s_shape": list(pb.travel_s.shape),
        "order": [v.id for v in result.visits],
        "confidence": result.confidence,
        # a user is promised with max(s, percent of its finish) to spare (ruckig timing)
        "promise_margin": (None if result.promise_margin is None else
                           {"s": result.promise_margin[0], "percent": result.promise_margin[1]}),
        "timeline": [
            {
                "id": v.id,
                "depart_s": v.depart_s,
                "arrive_s": v.arrive_s,
                "done_s": v.done_s,
                "deadline_s": v.deadline_s,
                "satisfied": v.satisfied,
                "wait_s": v.wait_s,
                "p_served": None if result.p_served is None else result.p_served[k],
            }
            for k, v in enumerate(result.visits)
        ],
        "satisfied": result.satisfied,
        "served_value": result.value,  # the summed priority of the users served in time
        "mission_time_limit_s": sc.planner.mission_time_limit_s,
        "profile": dataclasses.asdict(result.profile) if pb.timing == "ruckig" else None,
        "mission_duration_s": None if traj is None else traj.duration_s,
        "paper_timing_order": None if check is None else {
            "order": [pb.ids[i] for i in check[0]],
            "satisfied_when_flown": check[1],
        },
        "unserved": [u.id for u in sc.users if u.id not in {v.id for v in result.visits}],
        "optimum": result.optimum,
        "solve_s": sol.elapsed_s,
        "solver": sol.method,  # what ran: e.g. the heuristic, then double-q on candidates
        "stopped_by_time_limit": sol.stopped_by_time_limit,
        "energy": energy_summary(result),
    }


def energy_summary(result: PlannedMission) -> dict[str, Any] | None:
    """The summary's `energy`: the predicted mission energy from the take-off to the
    disarm, per stretch (`energy.trajectory_energy`, on the plan's timeline), and with a
    battery its mAh, the charge left at landing and the users left out for energy.
    None without a power model or with paper timing."""
    if result.energy is None:
        return None
    battery = result.scenario.battery
    total = sum(item.wh for item in result.energy)

    def mah(wh: float) -> float | None:
        return None if battery is None else battery.mah(wh)

    return {
        "mission_wh": total,
        "mission_mah": mah(total),
        "battery_wh": None if battery is None else battery.capacity_wh,
        "battery_mah": None if battery is None else battery.capacity_mah,
        "voltage_v": None if battery is None else battery.voltage_v,
        "battery_left_pct": None if battery is None else battery.left_pct(total),
        "reserve_pct": None if battery is None else battery.reserve_pct,
        "budget_wh": None if battery is None else battery.budget_wh,
        "per_leg": [
            {"label": item.label, "kind": item.kind, "start_s": item.start_s,
             "end_s": item.end_s, "wh": item.wh, "mah": mah(item.wh)}
            for item in result.energy
        ],
        "left_out_for_energy": list(result.left_out_for_energy),
        "power_model": None if result.profile.power is None
        else dataclasses.asdict(result.profile.power),
    }
