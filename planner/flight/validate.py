"""From a planned mission to how it flies: the pure part of `validate-mission`.

A `FlyableMission` is what the flight needs: the ruckig trajectory, the users with
their service times and endurance times, the order, the vehicle profile. It comes
from a `PlannedMission` (`mission_from_planned`) or from a mission.plan and the
mission.summary.json beside it (`mission_from_summary`), which rebuilds the trajectory
from the summary's order, hover points, service times and profile.

`fly_mission` flies it in JSBSim (`planner.flight.fly`), judges the flight
(`planner.flight.check_flight`) and returns a `Validation`: per leg planned against
flown, per user the flown arrival and completion against the endurance time, and a
verdict with every reason. `evaluate` is that judgement alone, for a log already flown.

A plan that asks more than the airframe can do fails with a reason naming the
airframe's envelope; `profile_within_envelope` / `scenario_within_envelope` cap the
speed and accelerations at (a margin of) the envelope so that the mission can be
re-planned within it, `retime_within_envelope` re-times a fixed order the same way.

Nothing here reads or writes files: the command line (`planner.cli.validate`) does.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from planner.errors import InfeasibleTrajectory, MissionFileError, PlannerError
from planner.flight import (
    Envelope,
    FlightCheck,
    FlightLimits,
    FlightLog,
    Gusts,
    Turbulence,
    airframe_envelope,
    check_flight,
    check_plan,
    fly,
)
from planner.geo import GeoPoint, geodetic_to_enu
from planner.motion import Stop, Trajectory, build_trajectory
from planner.power import Battery
from planner.profiles import VehicleProfile, profile_with
from planner.radio import LEGACY_DWELL_RADIUS_M
from planner.scenario import Scenario
from planner.timing import DEADLINE_SLACK_S, vehicle_profile
from planner.wind import CALM, Wind, airspeed_m_s, from_air_velocity

if TYPE_CHECKING:
    from planner.mavlink.plan_file import MissionPlan
    from planner.pipeline import PlannedMission

__all__ = [
    "DEFAULT_AIRFRAME",
    "DEFAULT_MARGIN",
    "TURBULENCE_PRESETS",
    "FlyableMission",
    "LegResult",
    "MissionUser",
    "UserResult",
    "Validation",
    "envelope_hint",
    "evaluate",
    "fly_mission",
    "jerk_hint",
    "mission_from_planned",
    "mission_from_summary",
    "profile_within_envelope",
    "resolve_airframe",
    "retime_within_envelope",
    "scenario_within_envelope",
    "summary_wind",
    "turbulence_preset",
]

DEFAULT_AIRFRAME = "quad_x"
"""The airframe flown when the vehicle profile names none (the `paper` profile)."""

DEFAULT_MARGIN = 0.9
"""Share of the envelope that `--within-envelope` plans with (see `profile_within_envelope`)."""

# The envelope's climb figures are at full thrust, which the controller never commands
# (it keeps the collective below 92 % so that it can still tilt). Flown on quad_x with
# the horizontal limits at 90 % of the envelope, climbs at 90 % of them saturate the
# motors for 2.6-3.1 s; at 70 % and 50 % they do not. Half of them is used.
_VERTICAL_SHARE = 0.5

# MIL-F-8785C low-altitude turbulence: the wind 20 ft above ground that sets the
# intensity (sigma_w = 0.1 W20) is 15 kt light, 30 kt moderate, 45 kt severe; JSBSim's
# severity index (3, 4, 6) only matters above 1000 ft.
_KT = 0.514444
TURBULENCE_PRESETS: dict[str, tuple[float, int]] = {
    "light": (15.0 * _KT, 3),
    "moderate": (30.0 * _KT, 4),
    "severe": (45.0 * _KT, 6),
}

# The built-in autopilot profiles use 1-5 m/s^3; above this a profile's jerk is taken as
# "effectively unlimited" (the paper profile's 1e8 m/s^3).
_UNLIMITED_JERK_M_S3 = 100.0

Progress = Callable[[float, float], None]


# --- the mission to fly ---------------------------------------------------------------


@dataclass(frozen=True)
class MissionUser:
    """One user of the scenario: where it is, where the UAV serves it, how long it takes.

    Positions ENU metres; `hold_s` the hover at the point: the hold the autopilot is
    commanded and flies, which covers `data_s`, the transmission time (ArduPilot:
    whole seconds); `endurance_s` the time (s from mission start) by which its download
    must be done.
    """

    id: str
    kind: str
    enu_m: tuple[float, float, float]
    hover_enu_m: tuple[float, float, float]
    data_mbit: float
    endurance_s: float
    hold_s: float
    rate_mbps: float
    # how far from the hover point the link keeps `radio.DWELL_RATE_SHARE` of its rate:
    # where the flown check counts the service (older summaries: WPNAV_RADIUS, 2 m)
    dwell_radius_m: float = LEGACY_DWELL_RADIUS_M

    @property
    def data_s(self) -> float:
        """The transmission time the data needs (s, eq. (10)); inf without a link."""
        return self.data_mbit / self.rate_mbps if self.rate_mbps > 0 else math.inf


@dataclass(frozen=True, eq=False)
class FlyableMission:
    """A mission ready to fly: the users, the served order, the ruckig trajectory.

    `users` holds every user of the scenario (served or not); `order` the ids served,
    in order. `speed_m_s` is c_U (the profile's `max_speed_m_s`). `source` names the
    file the mission came from; `notes` says how it was built.
    """

    source: str
    users: tuple[MissionUser, ...]
    order: tuple[str, ...]
    start_enu_m: tuple[float, float, float]
    altitude_m: float
    profile: VehicleProfile
    end: Literal["rtl", "land"]
    trajectory: Trajectory
    algorithm: str | None = None
    notes: tuple[str, ...] = ()
    wind: Wind = CALM  # the wind it was planned in (its trajectory's)
    origin: GeoPoint | None = None  # where ENU (0, 0, 0) is on WGS-84, when known
    battery: Battery | None = None  # the scenario's battery (issue 22), when given

    @property
    def speed_m_s(self) -> float:
        """c_U, the cruise speed the mission was planned with (m/s)."""
        return self.profile.max_speed_m_s

    def user(self, user_id: str) -> MissionUser:
        """The user called `user_id`; KeyError naming it otherwise."""
        for u in self.users:
            if u.id == user_id:
                return u
        raise KeyError(f"no user {user_id!r} in this mission")


def _xyz(values: Sequence[float]) -> tuple[float, float, float]:
    return (float(values[0]), float(values[1]), float(values[2]))


def _stops(users: Sequence[MissionUser], order: Sequence[str]) -> list[Stop]:
    by_id = {u.id: u for u in users}
    return [Stop(i, by_id[i].hover_enu_m, by_id[i].hold_s) for i in order]


def mission_from_planned(result: PlannedMission) -> FlyableMission:
    """The mission of a `planner.pipeline.PlannedMission` planned with ruckig timing.

    Raises PlannerError when the mission has no trajectory (paper timing).
    """
    if result.trajectory is None:
        raise PlannerError(
            f"{result.scenario.source}: the mission was planned with paper timing and has no "
            "trajectory to fly; plan it with planner.timing: ruckig"
        )
    sc: Scenario = result.scenario
    pb = result.problem
    users = tuple(
        MissionUser(
            id=u.id,
            kind=u.kind,
            enu_m=_xyz(u.enu_m),
            hover_enu_m=_xyz(result.hover_enu_m[i]),
            data_mbit=float(u.data_mbit),
            endurance_s=float(u.endurance_s),
            hold_s=float(pb.service_s[i]),  # the commanded hold
            rate_mbps=float(result.rates_bps[i] / 1e6),
            dwell_radius_m=LEGACY_DWELL_RADIUS_M if result.dwell_radii_m is None
            else float(result.dwell_radii_m[i]),
        )
        for i, u in enumerate(sc.users)
    )
    return FlyableMission(
        source=sc.source,
        users=users,
        order=tuple(v.id for v in result.visits),
        start_enu_m=_xyz(sc.uav.start_enu_m),
        altitude_m=float(sc.uav.altitude_m),
        profile=result.profile,
        end=sc.planner.end,
        trajectory=result.trajectory,
        algorithm=result.solution.algorithm,
        wind=sc.wind,
        origin=sc.origin,
        battery=sc.battery,
    )


class _Reader:
    """Typed access to a parsed summary; errors name the file and the field."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, where: str, problem: str) -> MissionFileError:
        return MissionFileError(f"{self.source}: {where}: {problem}")

    def get(self, d: Mapping[str, Any], key: str, where: str) -> Any:
        if not isinstance(d, Mapping) or key not in d:
            return self._missing(where)
        return d[key]

    def _missing(self, where: str) -> Any:
        raise self.fail(where, "required field is missing")

    def number(self, d: Mapping[str, Any], key: str, where: str, *, positive: bool = False,
               non_negative: bool = False) -> float:
        v = self.get(d, key, where)
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise self.fail(where, f"expected a finite number, got {v!r}")
        if positive and v <= 0:
            raise self.fail(where, f"must be > 0, got {v!r}")
        if non_negative and v < 0:
            raise self.fail(where, f"must be >= 0, got {v!r}")
        return float(v)

    def point(self, d: Mapping[str, Any], key: str, where: str) -> tuple[float, float, float]:
        v = self.get(d, key, where)
        if (
            not isinstance(v, list | tuple)
            or len(v) != 3
            or not all(
                isinstance(c, int | float) and not isinstance(c, bool) and math.isfinite(c)
                for c in v
            )
        ):
            raise self.fail(where, f"expected 3 finite numbers [east, north, up], got {v!r}")
        return _xyz(v)

    def text(self, d: Mapping[str, Any], key: str, where: str) -> str:
        v = self.get(d, key, where)
        if not isinstance(v, str) or not v:
            raise self.fail(where, f"expected a non-empty string, got {v!r}")
        return v


def _end_of_plan(plan: MissionPlan | None) -> Literal["rtl", "land"] | None:
    """'rtl' or 'land' from the last mission item of a MissionPlan, None if neither."""
    from planner.mavlink.plan_file import mav

    if plan is None or not plan.items:
        return None
    last = plan.items[-1].command
    if last == mav.MAV_CMD_NAV_RETURN_TO_LAUNCH:
        return "rtl"
    if last == mav.MAV_CMD_NAV_LAND:
        return "land"
    return None


def _check_plan_matches(plan: MissionPlan, users: Sequence[MissionUser],
                        order: Sequence[str], origin: GeoPoint | None, rd: _Reader,
                        plan_source: str) -> None:
    """Raise MissionFileError when the plan's waypoints are not the summary's hover points."""
    from planner.mavlink.plan_file import mav

    wps = [it for it in plan.items if it.command == mav.MAV_CMD_NAV_WAYPOINT]
    if len(wps) != len(order):
        raise MissionFileError(
            f"{plan_source}: has {len(wps)} waypoints but {rd.source} orders {len(order)} "
            "users: the summary does not belong to this plan (plan it again)"
        )
    if origin is None:
        return
    by_id = {u.id: u for u in users}
    home_alt = plan.home.alt_amsl_m
    for k, (it, uid) in enumerate(zip(wps, order, strict=True)):
        enu = geodetic_to_enu(GeoPoint(it.x, it.y, home_alt + it.z), origin)
        hover = by_id[uid].hover_enu_m
        off = math.hypot(float(enu[0]) - hover[0], float(enu[1]) - hover[1])
        if off > 1.0:
            raise MissionFileError(
                f"{plan_source}: waypoint {k + 1} is {off:.1f} m from the hover point of "
                f"{uid!r} in {rd.source}: the summary does not belong to this plan"
            )


def mission_from_summary(
    summary: Mapping[str, Any],
    plan: MissionPlan | None = None,
    *,
    source: str = "mission.summary.json",
    plan_source: str = "mission.plan",
) -> FlyableMission:
    """Rebuild the mission of a mission.summary.json (schema planner.summary/1).

    The trajectory is built from the summary's `order`, the users' `hover_enu_m` and
    `hold_s` (older summaries: `service_s`), `start_enu_m`, `altitude_m` and `profile`;
    the end of the mission (RTL or land) from the last item of `plan` (a `MissionPlan`),
    RTL without one. Profile fields this version does not know are left out and named
    in the mission's `notes`, as is a rebuilt duration other than the summary's.
    When `plan` is given its waypoints must be the summary's hover points (within 1 m).
    Raises MissionFileError naming the file and the field for anything missing or
    malformed, or for a summary planned with paper timing (its profile is null).
    """
    rd = _Reader(source)
    if not isinstance(summary, Mapping):
        raise rd.fail("<top level>", "expected a JSON object")
    schema = summary.get("schema")
    if schema != "planner.summary/1":
        raise rd.fail("schema", f"expected 'planner.summary/1', got {schema!r}")
    raw_profile = rd.get(summary, "profile", "profile")
    if raw_profile is None:
        raise rd.fail(
            "profile",
            "null: the mission was planned with paper timing (d / c_U), which has no "
            "trajectory to fly; plan it again with ruckig timing (the default)",
        )
    if not isinstance(raw_profile, Mapping):
        raise rd.fail("profile", f"expected an object, got {raw_profile!r}")
    known = {f.name for f in dataclasses.fields(VehicleProfile)}
    try:
        profile = VehicleProfile(**{k: v for k, v in raw_profile.items() if k in known})
    except (TypeError, ValueError) as exc:
        raise rd.fail("profile", str(exc)) from None
    notes = []
    if unknown := sorted(set(raw_profile) - known):
        # a summary from another version of the planner: its timing may have used them
        notes.append(f"{source}: profile.{', profile.'.join(unknown)}: not a term of this "
                     "version's vehicle profile, left out of the rebuilt trajectory")

    raw_users = rd.get(summary, "users", "users")
    if not isinstance(raw_users, list) or not raw_users:
        raise rd.fail("users", "expected a non-empty list")
    users = []
    for i, u in enumerate(raw_users):
        where = f"users[{i}]"
        if not isinstance(u, Mapping):
            raise rd.fail(where, "expected an object")
        uid = rd.text(u, "id", f"{where}.id")
        where = f"users[{i}](id={uid})"
        users.append(
            MissionUser(
                id=uid,
                kind=rd.text(u, "kind", f"{where}.kind"),
                enu_m=rd.point(u, "enu_m", f"{where}.enu_m"),
                hover_enu_m=rd.point(u, "hover_enu_m", f"{where}.hover_enu_m"),
                data_mbit=rd.number(u, "data_mbit", f"{where}.data_mbit", positive=True),
                endurance_s=rd.number(u, "endurance_s", f"{where}.endurance_s", positive=True),
                # the hold the autopilot flies (older summaries: the service time)
                hold_s=rd.number(u, "hold_s" if "hold_s" in u else "service_s",
                                    f"{where}.hold_s", non_negative=True),
                rate_mbps=rd.number(u, "rate_mbps", f"{where}.rate_mbps", non_negative=True),
                dwell_radius_m=LEGACY_DWELL_RADIUS_M if u.get("dwell_radius_m") is None
                else rd.number(u, "dwell_radius_m", f"{where}.dwell_radius_m",
                               non_negative=True),
            )
        )
    ids = {u.id for u in users}
    if len(ids) != len(users):
        raise rd.fail("users", "duplicate user ids")
    order = rd.get(summary, "order", "order")
    if not isinstance(order, list) or not all(isinstance(x, str) for x in order):
        raise rd.fail("order", f"expected a list of user ids, got {order!r}")
    for k, uid in enumerate(order):
        if uid not in ids:
            raise rd.fail(f"order[{k}]", f"{uid!r} is not one of the summary's users")
    if len(set(order)) != len(order):
        raise rd.fail("order", "a user is served twice")
    start = rd.point(summary, "start_enu_m", "start_enu_m")
    altitude = rd.number(summary, "altitude_m", "altitude_m", positive=True)

    origin = None
    raw_origin = summary.get("origin")
    if isinstance(raw_origin, Mapping):
        origin = GeoPoint(
            rd.number(raw_origin, "lat_deg", "origin.lat_deg"),
            rd.number(raw_origin, "lon_deg", "origin.lon_deg"),
            rd.number(raw_origin, "alt_amsl_m", "origin.alt_amsl_m"),
        )
    if plan is not None:
        _check_plan_matches(plan, users, order, origin, rd, plan_source)
    end = _end_of_plan(plan)
    if end is None:
        end = "rtl"
        if plan is not None:
            notes.append(f"{plan_source} ends with neither RTL nor LAND: flown as RTL")
    wind = _summary_wind(summary, rd)
    try:
        traj = build_trajectory(start, _stops(users, order), altitude, profile, end, wind)
    except (ValueError, InfeasibleTrajectory) as exc:
        raise rd.fail("<trajectory>", str(exc)) from None
    planned = summary.get("mission_duration_s")
    if isinstance(planned, int | float) and abs(traj.duration_s - planned) > 1e-3:
        notes.append(
            f"the rebuilt trajectory lasts {traj.duration_s:.2f} s, the summary says "
            f"{planned:.2f} s"
        )
    algorithm = summary.get("algorithm")
    return FlyableMission(
        source=str(summary.get("scenario", source)),
        users=tuple(users),
        order=tuple(order),
        start_enu_m=start,
        altitude_m=altitude,
        profile=profile,
        end=end,
        trajectory=traj,
        algorithm=algorithm if isinstance(algorithm, str) else None,
        notes=tuple(notes),
        wind=wind,
        origin=origin,
        battery=_summary_battery(summary),
    )


def _summary_battery(summary: Mapping[str, Any]) -> Battery | None:
    """The battery of a summary's `energy` block (None for summaries without one)."""
    energy = summary.get("energy")
    if not isinstance(energy, Mapping) or energy.get("battery_wh") is None:
        return None
    try:
        return Battery(float(energy["battery_wh"]), float(energy["voltage_v"]),
                       float(energy["reserve_pct"]))
    except (KeyError, TypeError, ValueError):
        return None


def summary_wind(summary: Mapping[str, Any], source: str = "mission.summary.json") -> Wind:
    """The wind a summary was planned in (calm for summaries older than the wind);
    MissionFileError naming `source` and the field when its `wind` is malformed."""
    return _summary_wind(summary, _Reader(source))


def _summary_wind(summary: Mapping[str, Any], rd: _Reader) -> Wind:
    """The wind a summary was planned in; calm for summaries older than the wind."""
    raw = summary.get("wind")
    if raw is None:
        return CALM
    if not isinstance(raw, Mapping):
        raise rd.fail("wind", f"expected an object, got {raw!r}")
    try:
        return Wind(rd.number(raw, "speed_m_s", "wind.speed_m_s"),
                    rd.number(raw, "from_deg", "wind.from_deg"),
                    rd.number(raw, "turbulence_m_s", "wind.turbulence_m_s"),
                    rd.number(raw, "height_m", "wind.height_m"))
    except ValueError as exc:
        raise rd.fail("wind", str(exc)) from None


# --- the envelope ---------------------------------------------------------------------


def profile_within_envelope(
    profile: VehicleProfile, envelope: Envelope, margin: float = DEFAULT_MARGIN
) -> VehicleProfile:
    """`profile` with its limits capped at `margin` of what `envelope` can hold.

    Caps (only ever lowers): the speed c_U at margin x `max_speed_m_s`, the horizontal
    acceleration at margin x `max_accel_m_s2`; the climb and descent speeds at
    margin x half `max_climb_speed_m_s`, the vertical acceleration at margin x half
    the smaller of `max_climb_accel_m_s2` and 0.75 g (the envelope's climb figures are
    at full thrust, and the controller keeps a quarter of the weight as least thrust).
    Jerk is not capped: the envelope has no jerk figure. Raises ValueError for a
    margin outside (0, 1].
    """
    if not (math.isfinite(margin) and 0.0 < margin <= 1.0):
        raise ValueError(f"margin must be in (0, 1], got {margin!r}")
    vertical_speed = margin * _VERTICAL_SHARE * envelope.max_climb_speed_m_s
    vertical_accel = margin * _VERTICAL_SHARE * min(envelope.max_climb_accel_m_s2, 0.75 * 9.80665)
    caps = {
        "max_speed_m_s": margin * envelope.max_speed_m_s,
        "max_accel_m_s2": margin * envelope.max_accel_m_s2,
        "climb_speed_m_s": vertical_speed,
        "descent_speed_m_s": vertical_speed,
        "vertical_accel_m_s2": vertical_accel,
    }
    changes = {k: v for k, v in caps.items() if getattr(profile, k) > v}
    return profile_with(profile, **changes) if changes else profile


def scenario_within_envelope(
    scenario: Scenario, envelope: Envelope, margin: float = DEFAULT_MARGIN
) -> Scenario:
    """`scenario` with c_U and the profile overrides capped by `profile_within_envelope`.

    Plan the result again (`planner.pipeline.plan`) to get an order that is flyable.
    """
    before = vehicle_profile(scenario)
    after = profile_within_envelope(before, envelope, margin)
    overrides = dict(scenario.uav.overrides)
    for f in ("max_accel_m_s2", "climb_speed_m_s", "descent_speed_m_s", "vertical_accel_m_s2"):
        if getattr(after, f) != getattr(before, f):
            overrides[f] = getattr(after, f)
    uav = dataclasses.replace(scenario.uav, speed_m_s=after.max_speed_m_s, overrides=overrides)
    return dataclasses.replace(scenario, uav=uav)


def retime_within_envelope(
    mission: FlyableMission, envelope: Envelope, margin: float = DEFAULT_MARGIN
) -> FlyableMission:
    """The same order flown with the profile capped by `profile_within_envelope`.

    The order is kept (a mission.plan carries no radio model to re-plan with); users
    may lose their deadline at the lower speed, which the flight then shows.
    """
    profile = profile_within_envelope(mission.profile, envelope, margin)
    traj = build_trajectory(mission.start_enu_m, _stops(mission.users, mission.order),
                            mission.altitude_m, profile, mission.end, mission.wind)
    note = (f"re-timed within {100 * margin:g} % of the {envelope.airframe} envelope, "
            "same order (re-plan from users.yaml to change the order)")
    return dataclasses.replace(mission, profile=profile, trajectory=traj,
                               notes=(*mission.notes, note))


def envelope_hint(profile: VehicleProfile, envelope: Envelope,
                  margin: float = DEFAULT_MARGIN) -> str:
    """One line suggesting --within-envelope, with the limits it would plan with."""
    return (
        f"the plan asks more than {envelope.airframe} can do (it holds "
        f"{envelope.max_speed_m_s:.1f} m/s and {envelope.max_accel_m_s2:.1f} m/s^2 at "
        f"{envelope.max_tilt_deg:.0f} deg tilt); run with --within-envelope to cap c_U at "
        f"{margin * envelope.max_speed_m_s:.1f} m/s and the acceleration at "
        f"{margin * envelope.max_accel_m_s2:.1f} m/s^2 ({100 * margin:g} % of the envelope) "
        f"and plan again (the {profile.name} profile asks {profile.max_speed_m_s:g} m/s and "
        f"{profile.max_accel_m_s2:g} m/s^2)"
    )


def jerk_hint(profile: VehicleProfile) -> str | None:
    """A line for a failed flight whose profile has effectively unlimited jerk, else None.

    Without a jerk limit a leg accelerates at its full limit right up to cruise speed,
    where drag already takes most of the tilt; jerk-limited legs taper off first.
    """
    if profile.max_jerk_m_s3 <= _UNLIMITED_JERK_M_S3:
        return None
    return (
        f"the {profile.name} profile's jerk ({profile.max_jerk_m_s3:g} m/s^3) keeps the full "
        "acceleration up to cruise speed, where drag leaves no tilt for it; set "
        "uav.max_jerk_m_s3 in users.yaml (ArduCopter flies 1 m/s^3) or use profile arducopter"
    )


def resolve_airframe(profile: VehicleProfile, airframe: str | None = None) -> str:
    """The airframe to fly: `airframe` if given, else the profile's, else quad_x."""
    return airframe or profile.airframe or DEFAULT_AIRFRAME


def turbulence_preset(name: str, seed: int = 1) -> Turbulence:
    """JSBSim Dryden turbulence for 'light', 'moderate' or 'severe' (MIL-F-8785C).

    Raises ValueError for another name.
    """
    try:
        w20, severity = TURBULENCE_PRESETS[name]
    except KeyError:
        raise ValueError(
            f"unknown turbulence {name!r}; use one of {', '.join(TURBULENCE_PRESETS)}"
        ) from None
    return Turbulence(wind_20ft_m_s=w20, severity=severity, seed=seed)


# --- the result -----------------------------------------------------------------------


@dataclass(frozen=True)
class LegResult:
    """One leg, planned (ruckig) against flown; times in s from the mission start.

    The values are `check_flight`'s (`planner.flight.LegCheck`): `flown_s` is the
    flown time to the same moment of the stop as `planned_s` (the arrival test, within
    `arrival_radius_m` and below `arrival_speed_m_s`, times both the plan and the
    flight); `lag_s` how much later than the plan the vehicle passed that test.
    `status`: "ok"; "late" (flown slower than the plan by more than the larger of
    `leg_time_tolerance` and `leg_time_slack_s`: a failure); "early" (faster by as
    much: not a failure); "not arrived" (never at its end point and at rest: a
    failure). `label` names the leg as a person would (`planner.legs.leg_labels`).
    """

    index: int
    kind: str
    from_id: str
    to_id: str
    distance_m: float
    planned_start_s: float
    planned_s: float
    flown_s: float | None
    lag_s: float | None
    status: str
    label: str


@dataclass(frozen=True)
class UserResult:
    """One user: planned and flown arrival and completion against the endurance time.

    The flown arrival is the planned arrival (the hover's start, when the autopilot's
    own path has ended and it starts the hold) plus the flight's lateness up to there:
    flown minus planned time (`LegCheck.flown_s`, `planned_s`) summed over the legs
    before it, as an autopilot waits for each arrival (None when one never arrived or
    the hover point was never reached); the flown completion is the flown arrival plus
    the hold (`hold_s`, the hold the
    autopilot is commanded, which covers `data_s`, the time the data needs). Times None
    when the user is not served, or (flown) when the hover point was never reached.
    """

    id: str
    kind: str
    served: bool
    endurance_s: float
    data_s: float
    hold_s: float
    planned_arrive_s: float | None
    planned_done_s: float | None
    flown_arrive_s: float | None
    flown_done_s: float | None
    satisfied_planned: bool
    satisfied_flown: bool

    @property
    def flown_margin_s(self) -> float | None:
        """Endurance time minus flown completion (s); negative: too late."""
        return None if self.flown_done_s is None else self.endurance_s - self.flown_done_s


@dataclass(frozen=True, eq=False)
class Validation:
    """How a mission flew: the log, the flight check, legs, users, and the verdict.

    `reasons` lists every failure as a sentence; `envelope_reasons` those where the
    plan asks more than the airframe can do (then `hint` suggests --within-envelope;
    for another failure of a profile without a real jerk limit, it suggests one).
    """

    mission: FlyableMission
    airframe: str
    envelope: Envelope
    limits: FlightLimits
    log: FlightLog
    check: FlightCheck
    legs: tuple[LegResult, ...]
    users: tuple[UserResult, ...]
    passed: bool
    reasons: tuple[str, ...]
    envelope_reasons: tuple[str, ...]
    hint: str | None
    notes: tuple[str, ...]

    @property
    def verdict(self) -> str:
        """'pass' or 'fail'."""
        return "pass" if self.passed else "fail"

    @property
    def satisfied_planned(self) -> int:
        return sum(u.satisfied_planned for u in self.users)

    @property
    def satisfied_flown(self) -> int:
        return sum(u.satisfied_flown for u in self.users)

    @property
    def flown_duration_s(self) -> float | None:
        """When the last leg arrived (s), None if it never did."""
        return self.check.legs[-1].flown_end_s if self.check.legs else None


def _leg_results(check: FlightCheck) -> list[LegResult]:
    """check_flight's per-leg timing, one LegResult per leg (it judges them too)."""
    return [
        LegResult(k, lc.kind, str(lc.from_id), str(lc.to_id), lc.distance_m,
                  lc.planned_start_s, lc.planned_s, lc.flown_s, lc.lag_s, lc.status, lc.label)
        for k, lc in enumerate(check.legs)
    ]


def _lateness_s(check: FlightCheck, until_s: float) -> float | None:
    """Flown minus planned time, summed over the legs planned to end by `until_s` (s):
    how much later than planned an autopilot that waits for each arrival gets there.
    None when one of them never arrived (the autopilot would never go on)."""
    total = 0.0
    for lc in check.legs:
        if lc.planned_end_s > until_s + 1e-6:
            break
        if lc.flown_s is None:
            return None
        total += lc.flown_s - lc.planned_s
    return total


def _user_results(mission: FlyableMission, check: FlightCheck) -> list[UserResult]:
    traj = mission.trajectory
    hovers = {h.id: h for h in traj.hovers}
    flown = {h.id: h for h in check.hovers}
    out = []
    for u in mission.users:
        served = u.id in hovers
        p_arr = p_done = f_arr = f_done = None
        if served:
            p_arr, p_done = float(hovers[u.id].start_s), float(hovers[u.id].end_s)
            hc = flown.get(u.id)
            late = _lateness_s(check, p_arr)
            if hc is not None and hc.flown_start_s is not None and late is not None:
                # the autopilot starts the hold when its own path has ended (the plan's
                # hover start, after the waypoint overhead that the reference spends at
                # rest), not when the vehicle first passes the arrival test; and it
                # waits for every arrival before it starts the next item, so each leg's
                # lateness delays all that come after it (the JSBSim reference runs on
                # the plan's clock and would catch up on the next leg)
                f_arr = p_arr + late
                f_done = f_arr + u.hold_s
        deadline = u.endurance_s + DEADLINE_SLACK_S
        out.append(
            UserResult(
                id=u.id,
                kind=u.kind,
                served=served,
                endurance_s=u.endurance_s,
                data_s=u.data_s,
                hold_s=u.hold_s,
                planned_arrive_s=p_arr,
                planned_done_s=p_done,
                flown_arrive_s=f_arr,
                flown_done_s=f_done,
                satisfied_planned=p_done is not None and p_done <= deadline,
                satisfied_flown=f_done is not None and f_done <= deadline,
            )
        )
    return out


def airspeed_reasons(traj: Trajectory, wind: Wind) -> list[str]:
    """A sentence for each cruise leg of `traj` that asks more airspeed in `wind` than
    its profile's top airspeed (the drag law of `planner.wind`, nose along the track;
    the RTL's along the wind): the autopilot flies such a leg slower than planned, and
    a flight model that is stronger than the vehicle would not show it. None when the
    profile has no top airspeed or the air is calm."""
    va = traj.profile.max_airspeed_m_s
    if va is None or wind.speed_m_s == 0.0:
        return []
    w = np.asarray(wind.air_velocity_en_m_s)
    ground = traj.start_enu_m[2]
    out = []
    for leg in traj.legs:
        track = np.subtract(leg.end_enu_m, leg.start_enu_m)[:2]
        if leg.kind != "cruise" or not np.hypot(*track) > 0.0:
            continue
        n = (w if leg.to_id == "start" else track) / np.hypot(*(
            w if leg.to_id == "start" else track))
        worst = 0.0
        for t in np.linspace(leg.start_s, leg.end_s, 25):
            pos, vel, _ = traj.state_at(float(t))
            a = vel[:2] - w * float(wind.factor_at(pos[2] - ground))
            worst = max(worst, airspeed_m_s(a, n))
        if worst > va * 1.01:
            to = "home" if leg.to_id == "start" else repr(leg.to_id)
            out.append(f"leg {leg.from_id!r} -> {to} asks up to {worst:.1f} m/s through the "
                       f"air in {wind.describe()}; the {traj.profile.name} profile flies at "
                       f"most {va:g} m/s: the autopilot will fly it slower than planned (plan "
                       "it in this wind: plan-mission --wind)")
    return out


def evaluate(
    mission: FlyableMission,
    log: FlightLog,
    limits: FlightLimits | None = None,
    *,
    notes: Sequence[str] = (),
) -> Validation:
    """Judge a flight `log` of `mission`: legs, users, verdict and reasons.

    Fails (one sentence per reason) when the plan exceeds the airframe's envelope,
    when `check_flight` fails (a leg never arrived or flown late beyond the tolerance
    of `limits`, a hover point never reached or left during the hover, tracking error,
    tilt above the limit, motors saturated too long), or when a user satisfied in the
    plan is not when flown. Early legs are reported (status "early"), not failed.
    """
    lim = limits if limits is not None else FlightLimits()
    traj = mission.trajectory
    check = check_flight(traj, log, lim)
    env = check.envelope
    envelope_reasons = check_plan(traj, log.airframe)
    legs = _leg_results(check)
    users = _user_results(mission, check)
    reasons = list(check.reasons)  # check_flight lists the envelope reasons first
    flown_wind = from_air_velocity(log.wind_enu_m_s[0], log.wind_enu_m_s[1],
                                   log.wind_height_m)
    reasons += airspeed_reasons(traj, flown_wind)
    for u in users:
        if u.satisfied_planned and not u.satisfied_flown:
            if u.flown_done_s is None:
                reasons.append(f"user {u.id} is not satisfied when flown: its hover point "
                               "was never reached")
            else:
                reasons.append(
                    f"user {u.id} is not satisfied when flown: done at {u.flown_done_s:.1f} s, "
                    f"endurance {u.endurance_s:g} s"
                )
    hint: str | None
    if envelope_reasons:
        hint = envelope_hint(mission.profile, env)
    else:
        hint = jerk_hint(mission.profile) if reasons else None
    all_notes = [*mission.notes, *notes, *check.notes]
    if mission.profile.airframe is None:
        all_notes.append(f"profile {mission.profile.name} has no airframe: flown on "
                         f"{log.airframe}")
    elif mission.profile.airframe != log.airframe:
        all_notes.append(f"profile {mission.profile.name} is for {mission.profile.airframe}: "
                         f"flown on {log.airframe}")
    return Validation(
        mission=mission,
        airframe=log.airframe,
        envelope=env,
        limits=lim,
        log=log,
        check=check,
        legs=tuple(legs),
        users=tuple(users),
        passed=not reasons,
        reasons=tuple(reasons),
        envelope_reasons=tuple(envelope_reasons),
        hint=hint,
        notes=tuple(all_notes),
    )


def fly_mission(
    mission: FlyableMission,
    airframe: str | None = None,
    *,
    wind_enu_m_s: Sequence[float] = (0.0, 0.0, 0.0),
    turbulence: Turbulence | None = None,
    limits: FlightLimits | None = None,
    progress: Progress | None = None,
    dt_s: float = 0.005,
    notes: Sequence[str] = (),
    gusts: Gusts | None = None,
    wind_height_m: float = 0.0,
) -> Validation:
    """Fly `mission` in JSBSim and judge it (`evaluate`).

    `airframe` defaults to the profile's (`resolve_airframe`); `wind_enu_m_s` is the
    steady air velocity (m/s, east, north, up) at `wind_height_m` and above (weaker
    below; 0: at every height), `turbulence` JSBSim's Dryden model, `gusts` SITL's gust
    model;
    `progress(t_s, total_s)` is called about once per simulated second. Deterministic
    for given inputs; `notes` go into the result. Raises FlightCheckError for an unknown
    airframe.
    """
    name = resolve_airframe(mission.profile, airframe)
    airframe_envelope(name)  # an unknown airframe fails here, before the flight
    log = fly(mission.trajectory, name, dt_s=dt_s, wind_enu_m_s=tuple(wind_enu_m_s),
              turbulence=turbulence, progress=progress, gusts=gusts,
              wind_height_m=wind_height_m)
    return evaluate(mission, log, limits, notes=notes)

