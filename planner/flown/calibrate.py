"""Fit a vehicle profile to the legs of flown missions; judge it on flights it has not seen.

`flight_legs(flown, items)` cuts one flight (a `FlownMission`) into legs timed by the
autopilot: the take-off (mission start to the take-off's completion), each waypoint
(the previous item's completion to its own, flight plus hold) and the end (RTL or
LAND, to the disarm). `items` is the mission flown: the log's own (dataflash CMD, tlog
MISSION_ITEM_INT) or the plan's (`items_from_plan`); holds and DO_CHANGE_SPEED's speed
come from it.

`predict_s(leg, profile)` times a leg with the closed form of `planner.motion` (the
same pieces `build_trajectory` chains, so a prediction equals the planned leg), and
`fit_profile(legs, prior)` fits the FITTED fields by a coordinate (pattern) search on
the squared relative leg errors, with a weak pull towards the prior so that a field
the legs cannot tell (one flight has one RTL) keeps the prior's value.
`leave_one_out` fits on all flights but one and predicts that one. Pure: no I/O.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

from planner.flown.logs import FlownMission, LoggedItem
from planner.geo import GeoPoint, geodetic_to_enu
from planner.mavlink.plan_file import MissionPlan, mav, to_mavlink_items
from planner.motion import leg_duration_s
from planner.profiles import VehicleProfile, profile_with
from planner.wind import CALM, Wind

__all__ = [
    "FITTED",
    "USERS_YAML_FIELDS",
    "CalibrationLeg",
    "Fit",
    "HeldOut",
    "fit_profile",
    "flight_legs",
    "items_from_plan",
    "leave_one_out",
    "predict_s",
]

# the fields fitted, and how each is searched: "log" (positive, multiplicative steps)
# or "add" (an overhead, >= 0, additive steps in s)
FITTED: Mapping[str, Literal["log", "add"]] = {
    "max_accel_m_s2": "log",
    "max_jerk_m_s3": "log",
    "climb_speed_m_s": "log",
    "descent_speed_m_s": "log",
    "rtl_speed_m_s": "log",
    "waypoint_overhead_s": "add",
    "takeoff_overhead_s": "add",
    "land_detect_s": "add",
    "max_airspeed_m_s": "log",  # only legs flown in wind can tell it (fit_profile)
}
# the profile fields a users.yaml `uav:` block can override (planner.scenario)
USERS_YAML_FIELDS = ("max_accel_m_s2", "max_jerk_m_s3", "climb_speed_m_s", "descent_speed_m_s",
                     "max_airspeed_m_s")
PRIOR_WEIGHT = 1e-6  # pull towards the prior, against squared relative leg errors

LegKind = Literal["takeoff", "cruise", "rtl", "land"]


@dataclass(frozen=True)
class CalibrationLeg:
    """One flown leg: what the closed form needs, and its flown duration (s).

    `start_enu_m` / `end_enu_m` from home (up = above home); `speed_m_s` the commanded
    cruise speed (None: the profile's); `hold_s` the waypoint's hold; `wind` the wind
    it was flown in (what the top airspeed is fitted from).
    """

    flight: str
    name: str
    kind: LegKind
    start_enu_m: tuple[float, float, float]
    end_enu_m: tuple[float, float, float]
    speed_m_s: float | None
    hold_s: float
    flown_s: float
    wind: Wind = CALM


def items_from_plan(plan: MissionPlan) -> tuple[LoggedItem, ...]:
    """The plan's mission as the log would hold it (wire numbering)."""
    return tuple(LoggedItem(w.seq, w.command, w.frame, w.param1, w.param2, w.x / 1e7,
                            w.y / 1e7, w.z) for w in to_mavlink_items(plan))


def _enu(item: LoggedItem, home: GeoPoint) -> tuple[float, float, float]:
    e, n, _ = geodetic_to_enu(GeoPoint(item.lat_deg, item.lon_deg, home.alt_amsl_m), home)
    return (float(e), float(n), float(item.alt_m))


def flight_legs(flown: FlownMission, items: Sequence[LoggedItem],
                name: str = "", wind: Wind = CALM) -> tuple[CalibrationLeg, ...]:
    """The legs of one flight, flown in `wind`; ValueError when the mission or the log
    lacks one, or a leg cannot be timed (a position that is not finite, a leg of 0 s).

    Items whose completion is missing end the cut (a log cut short gives its legs so far).
    """
    home = flown.home
    if home is None:
        raise ValueError(f"{name}: the flight has no home")
    legs: list[CalibrationLeg] = []
    speed: float | None = None
    here = (0.0, 0.0, 0.0)
    prev_done = 0.0
    for it in sorted(items, key=lambda i: i.seq):
        if it.seq == 0 and it.frame == 0:
            continue  # ArduPilot's home
        done = flown.completed.get(it.seq)
        values = (it.lat_deg, it.lon_deg, it.alt_m, it.param1, it.param2)
        if not all(math.isfinite(v) for v in values):
            raise ValueError(f"{name}: item {it.seq} is damaged (lat, lon, alt, param1, "
                             f"param2 = {', '.join(f'{v:g}' for v in values)}): its leg "
                             "cannot be timed")
        if it.command == mav.MAV_CMD_DO_CHANGE_SPEED:
            speed = it.param2 if it.param2 > 0 else speed
            continue
        if done is None:
            break
        if it.command == mav.MAV_CMD_NAV_TAKEOFF:
            end = (here[0], here[1], float(it.alt_m))
            legs.append(CalibrationLeg(name, "take-off", "takeoff", here, end, None, 0.0,
                                       done - prev_done, wind))
        elif it.command == mav.MAV_CMD_NAV_WAYPOINT:
            end = _enu(it, home)
            legs.append(CalibrationLeg(name, f"to item {it.seq}", "cruise", here, end, speed,
                                       float(it.param1), done - prev_done, wind))
        elif it.command in (mav.MAV_CMD_NAV_RETURN_TO_LAUNCH, mav.MAV_CMD_NAV_LAND):
            if flown.disarmed_s is None:
                break
            kind: LegKind = "rtl" if it.command == mav.MAV_CMD_NAV_RETURN_TO_LAUNCH else "land"
            legs.append(CalibrationLeg(name, "RTL and landing" if kind == "rtl" else "landing",
                                       kind, here, (0.0, 0.0, 0.0) if kind == "rtl" else here,
                                       None, 0.0, flown.disarmed_s - prev_done, wind))
            break
        else:
            raise ValueError(f"{name}: item {it.seq} (command {it.command}) is not timed by "
                             "the calibration (take-off, waypoints, DO_CHANGE_SPEED, RTL, LAND)")
        here, prev_done = end, done
    for lg in legs:  # a relative error needs a duration
        if not (math.isfinite(lg.flown_s) and lg.flown_s > 0.0):
            raise ValueError(f"{name}: the {lg.name} leg lasted {lg.flown_s:g} s by the log "
                             "(its item completed no later than the one before): a leg "
                             "of no duration cannot be timed")
    if not legs:
        raise ValueError(f"{name}: no leg completed in this flight")
    return tuple(legs)


def _land_s(at_z: float, p: VehicleProfile) -> float:
    """The land controller from `at_z` above home to the disarm (as build_trajectory)."""
    low = min(at_z, p.land_alt_low_m)
    t = float(leg_duration_s((0.0, 0.0, low - at_z), p)) if at_z > low else 0.0
    if low > 0.0:
        slow = p if p.land_speed_m_s is None else profile_with(
            p, descent_speed_m_s=p.land_speed_m_s)
        t += float(leg_duration_s((0.0, 0.0, -low), slow))
    return t + p.land_detect_s


def predict_s(leg: CalibrationLeg, p: VehicleProfile) -> float:
    """The leg's duration (s) by the profile: the pieces of `motion.build_trajectory`."""
    a, b = np.asarray(leg.start_enu_m), np.asarray(leg.end_enu_m)
    if leg.kind == "takeoff":
        return p.takeoff_overhead_s + float(leg_duration_s(b - a, p))
    if leg.kind == "cruise":
        cruise = p if leg.speed_m_s is None else profile_with(p, max_speed_m_s=leg.speed_m_s)
        move = float(leg_duration_s(b - a, cruise, leg.wind, height_m=0.5 * (a[2] + b[2])))
        return move + (p.waypoint_overhead_s if np.any(b != a) else 0.0) + leg.hold_s
    if leg.kind == "land":
        return _land_s(float(a[2]), p)
    t = 0.0
    rtl_z = max(float(a[2]), p.rtl_alt_m)
    if rtl_z > a[2]:
        t += float(leg_duration_s((0.0, 0.0, rtl_z - float(a[2])), p))
    home = p if p.rtl_speed_m_s is None else profile_with(p, max_speed_m_s=p.rtl_speed_m_s)
    back = np.array([-a[0], -a[1], 0.0])
    if np.any(back != 0.0):  # RTL meets the wind along its axis (motion.build_trajectory)
        nose = None if leg.wind.speed_m_s == 0.0 else leg.wind.air_velocity_en_m_s
        t += float(leg_duration_s(back, home, leg.wind, height_m=rtl_z,
                                  nose_en=nose)) + p.waypoint_overhead_s
    return t + p.rtl_loiter_s + _land_s(rtl_z, p)


def _loss(legs: Sequence[CalibrationLeg], p: VehicleProfile, prior: VehicleProfile) -> float:
    err = sum(((predict_s(lg, p) - lg.flown_s) / lg.flown_s) ** 2 for lg in legs)
    pull = 0.0
    for f, how in FITTED.items():
        x, x0 = _value(p, f), _value(prior, f)
        pull += math.log(x / x0) ** 2 if how == "log" else (x - x0) ** 2
    return err + PRIOR_WEIGHT * pull


def _value(p: VehicleProfile, field: str) -> float:
    v = getattr(p, field)
    if v is None and field == "rtl_speed_m_s":
        return p.max_speed_m_s
    if v is None and field == "max_airspeed_m_s":
        return NO_AIRSPEED_PRIOR_M_S
    return float(v)


# Where the top airspeed's search starts for a profile that has none (legs in wind fit it)
NO_AIRSPEED_PRIOR_M_S = 15.0


@dataclass(frozen=True)
class Fit:
    """A fitted profile, the legs it was fitted on and its loss."""

    profile: VehicleProfile
    prior: VehicleProfile
    legs: tuple[CalibrationLeg, ...]
    loss: float
    iterations: int


def fit_profile(legs: Sequence[CalibrationLeg], prior: VehicleProfile,
                fields: Sequence[str] = tuple(FITTED), tol: float = 1e-4,
                max_iter: int = 400) -> Fit:
    """Fit `fields` of `prior` to the flown legs (pattern search; see the module docstring).

    Deterministic. Raises ValueError without legs or for a field not in FITTED.
    """
    if not legs:
        raise ValueError("no legs to fit")
    unknown = sorted(set(fields) - set(FITTED))
    if unknown:
        raise ValueError(f"cannot fit {', '.join(unknown)}; fitted fields: {', '.join(FITTED)}")
    if all(lg.wind.speed_m_s == 0.0 for lg in legs):  # still air cannot tell the top airspeed
        fields = tuple(f for f in fields if f != "max_airspeed_m_s")
    best = prior if prior.rtl_speed_m_s is not None else profile_with(
        prior, rtl_speed_m_s=prior.max_speed_m_s)
    if "max_airspeed_m_s" in fields and best.max_airspeed_m_s is None:
        best = profile_with(best, max_airspeed_m_s=NO_AIRSPEED_PRIOR_M_S)
    loss = _loss(legs, best, prior)
    step = dict.fromkeys(fields, 0.2)  # 20 % (log fields) or 0.2 s (overheads)
    it = 0
    while it < max_iter and max(step.values()) > tol:
        it += 1
        improved = False
        for f in fields:
            x = _value(best, f)
            for sign in (1.0, -1.0):
                if FITTED[f] == "log":
                    y = x * math.exp(sign * step[f])
                else:
                    y = max(0.0, x + sign * step[f])
                if y == x:
                    continue
                cand = profile_with(best, **{f: y})
                c_loss = _loss(legs, cand, prior)
                if c_loss < loss:
                    best, loss, improved = cand, c_loss, True
                    step[f] *= 1.5
                    break
            else:
                step[f] *= 0.5
        if not improved and max(step.values()) <= tol:
            break
    name = f"{prior.name}-calibrated"
    best = dataclasses.replace(best, name=name, source=f"{prior.name} fitted on "
                               f"{len(legs)} flown legs by calibrate-profile")
    return Fit(best, prior, tuple(legs), loss, it)


@dataclass(frozen=True)
class HeldOut:
    """One flight predicted by a profile fitted on the others."""

    flight: str
    fit: Fit
    legs: tuple[CalibrationLeg, ...]

    def errors(self, profile: VehicleProfile | None = None) -> list[float]:
        """Relative error of each leg (predicted / flown - 1), by `profile` or the fit's."""
        p = profile or self.fit.profile
        return [predict_s(lg, p) / lg.flown_s - 1.0 for lg in self.legs]

    def total_error(self, profile: VehicleProfile | None = None) -> float:
        """Relative error of the mission total (sum of legs: start to disarm)."""
        p = profile or self.fit.profile
        flown = sum(lg.flown_s for lg in self.legs)
        return sum(predict_s(lg, p) for lg in self.legs) / flown - 1.0


def leave_one_out(flights: Mapping[str, Sequence[CalibrationLeg]],
                  prior: VehicleProfile) -> tuple[HeldOut, ...]:
    """For each flight: fit on all the others, predict it. Needs two flights or more."""
    if len(flights) < 2:
        raise ValueError("leave-one-out needs two flights or more")
    out = []
    for name, legs in flights.items():
        rest = [lg for other, ls in flights.items() if other != name for lg in ls]
        out.append(HeldOut(name, fit_profile(rest, prior), tuple(legs)))
    return tuple(out)
