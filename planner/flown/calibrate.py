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

The power terms come from the flight's battery (`FlownMission.battery`) the same way:
`power_samples` takes the steady parts of one flight (each hold, the cruise of each
leg and of the return, the take-off's climb and the landing's descent), each with its
mean electrical power V x I, airspeed and vertical speed; `fit_power` fits

    level:    P(V) = hover_w + forward_w_s3_m3 * V**3          (V airspeed, m/s)
    climb:    P = P(V) + climb_w_s_m * v_climb                 (m/s up)
    descent:  P = P(V) + descent_w_s_m * v_descent             (m/s down)

by least squares weighted by duration (hover_w the holds' mean power less the forward
term at their airspeed, forward_w_s3_m3 from the cruise, then climb and descent each on
its excess over level flight), and
`power_leave_one_out` judges it on flights it has not seen. The forward law has one
term, the cube of the parasite power, because missions flown at one or two speeds
cannot tell the bowl of the full rotor model (Zeng, Xu, Zhang 2019: induced power
falling with V, blade profile power rising as V^2, parasite as V^3); on ArduCopter
SITL the excess over hover grows 2.3 times from 8 to 10 m/s, nearer V^3 (1.95) than
V^2 (1.56), and no dip shows. These are plain numbers for the profile's power model.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from planner.flown.logs import FlownMission, LoggedItem
from planner.geo import GeoPoint, geodetic_to_enu
from planner.mavlink.plan_file import MissionPlan, mav, to_mavlink_items
from planner.motion import headwind_extra_s, leg_duration_s, turn_cos
from planner.power import PowerModel
from planner.profiles import VehicleProfile, profile_with
from planner.wind import CALM, Wind

__all__ = [
    "FITTED",
    "POWER_KINDS",
    "USERS_YAML_FIELDS",
    "CalibrationLeg",
    "Fit",
    "HeldOut",
    "HeldOutPower",
    "PowerFit",
    "PowerSample",
    "fit_power",
    "fit_profile",
    "flight_legs",
    "items_from_plan",
    "leave_one_out",
    "power_leave_one_out",
    "power_samples",
    "predict_all",
    "predict_power_w",
    "predict_s",
]

# the fields fitted, and how each is searched: "log" (positive, multiplicative steps)
# or "add" (an overhead, >= 0, additive steps in s) or "signed" (additive, either sign)
FITTED: Mapping[str, Literal["log", "add", "signed"]] = {
    "max_accel_m_s2": "log",
    "max_jerk_m_s3": "log",
    "climb_speed_m_s": "log",
    "descent_speed_m_s": "log",
    "rtl_speed_m_s": "log",
    "waypoint_overhead_s": "add",
    "waypoint_turn_s": "add",  # the heading change at a hover point (planner.profiles)
    # the overhead's change per m/s of commanded speed, either sign ("signed": additive
    # steps, no bound); only legs flown at two speeds or more can tell it (fit_profile)
    "waypoint_speed_s_per_m_s": "signed",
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
    it was flown in (what the top airspeed is fitted from); `came_en` the horizontal
    unit track of the waypoint leg that reached its start (None: it starts from the
    take-off), what the turn there is timed from.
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
    came_en: tuple[float, float] | None = None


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
    came: tuple[float, float] | None = None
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
                                       float(it.param1), done - prev_done, wind, came))
            track = math.hypot(end[0] - here[0], end[1] - here[1])
            if track > 0.0:
                came = ((end[0] - here[0]) / track, (end[1] - here[1]) / track)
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
        return float(predict_all([leg], p)[0])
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
                                  nose_en=nose)) + float(
                                      p.waypoint_overhead_at(home.max_speed_m_s))
    return t + p.rtl_loiter_s + _land_s(rtl_z, p)


def predict_all(legs: Sequence[CalibrationLeg], p: VehicleProfile) -> NDArray[np.float64]:
    """`predict_s` of every leg (s): a waypoint leg is its flight (`motion.leg_duration_s`
    at its commanded speed, in its wind at its mean height), the waypoint overhead, the
    turn and headwind terms and its hold; those of one speed and one wind are timed in
    one vectorised call (the fit asks this thousands of times)."""
    out = np.empty(len(legs))
    groups: dict[tuple[float | None, Wind], list[int]] = {}
    for k, lg in enumerate(legs):
        if lg.kind == "cruise":
            groups.setdefault((lg.speed_m_s, lg.wind), []).append(k)
        else:
            out[k] = predict_s(lg, p)
    hold_lead = p.hold_lead_s
    for (speed, wind), idx in groups.items():
        cruise = p if speed is None else profile_with(p, max_speed_m_s=speed)
        a = np.array([legs[k].start_enu_m for k in idx])
        b = np.array([legs[k].end_enu_m for k in idx])
        delta, height = b - a, 0.5 * (a[:, 2] + b[:, 2])
        move = np.asarray(leg_duration_s(delta, cruise, wind, height_m=height), dtype=float)
        into = np.broadcast_to(headwind_extra_s(delta[:, :2], p, wind, height), (len(idx),))
        over = float(p.waypoint_overhead_at(cruise.max_speed_m_s))
        for n, k in enumerate(idx):
            lg = legs[k]
            # a hold commanded with the profile's lead (PX4) is counted from rest without it
            hold = max(lg.hold_s - hold_lead, 0.0) if lg.hold_s > 0.0 else 0.0
            cos = None if lg.came_en is None else turn_cos(lg.came_en, delta[n])
            turn = 0.0 if cos is None else -0.5 * p.waypoint_turn_s * cos
            moved = bool(np.any(delta[n] != 0.0))
            out[k] = float(move[n]) + (over + turn + float(into[n]) if moved else 0.0) + hold
    return out


def _loss(legs: Sequence[CalibrationLeg], p: VehicleProfile, prior: VehicleProfile) -> float:
    flown = np.array([lg.flown_s for lg in legs])
    err = float(np.sum(((predict_all(legs, p) - flown) / flown) ** 2))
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


def _cruise_speeds(legs: Sequence[CalibrationLeg], prior: VehicleProfile) -> set[float]:
    """The commanded speeds the waypoint legs (and the RTL) were flown at."""
    out = {prior.max_speed_m_s if lg.speed_m_s is None else lg.speed_m_s
           for lg in legs if lg.kind == "cruise"}
    if any(lg.kind == "rtl" for lg in legs) and prior.rtl_speed_m_s is not None:
        out.add(prior.rtl_speed_m_s)
    return out


@dataclass(frozen=True)
class Fit:
    """A fitted profile, the legs it was fitted on and its loss."""

    profile: VehicleProfile
    prior: VehicleProfile
    legs: tuple[CalibrationLeg, ...]
    loss: float
    iterations: int


def _pattern_move(base: VehicleProfile, now: VehicleProfile,
                  fields: Sequence[str]) -> VehicleProfile | None:
    """`now` moved on by the step from `base` to it, field by field (a log field by the
    same ratio, an overhead by the same seconds, at least 0); None when that is no
    vehicle."""
    moved = {}
    for f in fields:
        x0, x1 = _value(base, f), _value(now, f)
        if x1 == x0:
            continue
        if FITTED[f] == "log":
            moved[f] = x1 * x1 / x0
        elif FITTED[f] == "signed":
            moved[f] = 2.0 * x1 - x0
        else:
            moved[f] = max(0.0, 2.0 * x1 - x0)
    try:
        return profile_with(now, **moved) if moved else None
    except ValueError:
        return None


def fit_profile(legs: Sequence[CalibrationLeg], prior: VehicleProfile,
                fields: Sequence[str] = tuple(FITTED), tol: float = 1e-4,
                max_iter: int = 400,
                progress: Callable[[float], None] | None = None) -> Fit:
    """Fit `fields` of `prior` to the flown legs (pattern search; see the module docstring).

    Deterministic. `progress(share)` is told the share of `max_iter` done, each
    iteration. Raises ValueError without legs or for a field not in FITTED.
    """
    if not legs:
        raise ValueError("no legs to fit")
    unknown = sorted(set(fields) - set(FITTED))
    if unknown:
        raise ValueError(f"cannot fit {', '.join(unknown)}; fitted fields: {', '.join(FITTED)}")
    if all(lg.wind.speed_m_s == 0.0 for lg in legs):  # still air cannot tell the top airspeed
        fields = tuple(f for f in fields if f != "max_airspeed_m_s")
    if len(_cruise_speeds(legs, prior)) < 2:  # one speed cannot tell it from the overhead
        fields = tuple(f for f in fields if f != "waypoint_speed_s_per_m_s")
    best = prior if prior.rtl_speed_m_s is not None else profile_with(
        prior, rtl_speed_m_s=prior.max_speed_m_s)
    if "max_airspeed_m_s" in fields and best.max_airspeed_m_s is None:
        best = profile_with(best, max_airspeed_m_s=NO_AIRSPEED_PRIOR_M_S)
    loss = _loss(legs, best, prior)
    step = dict.fromkeys(fields, 0.2)  # 20 % (log fields) or 0.2 s (overheads)
    it = 0
    while it < max_iter and max(step.values()) > tol:
        it += 1
        if progress is not None:
            progress(it / max_iter)
        improved = False
        base = best
        for f in fields:
            x = _value(best, f)
            for sign in (1.0, -1.0):
                if FITTED[f] == "log":
                    y = x * math.exp(sign * step[f])
                elif FITTED[f] == "signed":
                    y = x + sign * step[f]
                else:
                    y = max(0.0, x + sign * step[f])
                if y == x:
                    continue
                try:
                    cand = profile_with(best, **{f: y})
                except ValueError:  # e.g. a turn beyond twice the overhead: no vehicle
                    continue
                c_loss = _loss(legs, cand, prior)
                if c_loss < loss:
                    best, loss, improved = cand, c_loss, True
                    step[f] *= 1.5
                    break
            else:
                step[f] *= 0.5
        if improved:  # Hooke and Jeeves' pattern move: on along the sweep's way
            ahead = _pattern_move(base, best, fields)
            if ahead is not None and (a_loss := _loss(legs, ahead, prior)) < loss:
                best, loss = ahead, a_loss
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


@dataclass(frozen=True)
class _HoldOut:
    """One fit of a leave-one-out: fit on `rest`, predict `legs` (a piece for a process)."""

    flight: str
    rest: tuple[CalibrationLeg, ...]
    legs: tuple[CalibrationLeg, ...]
    prior: VehicleProfile
    fields: tuple[str, ...]


def _held_out(piece: _HoldOut) -> HeldOut:
    return HeldOut(piece.flight, fit_profile(piece.rest, piece.prior, piece.fields),
                   piece.legs)


def leave_one_out(flights: Mapping[str, Sequence[CalibrationLeg]],
                  prior: VehicleProfile,
                  fields: Sequence[str] = tuple(FITTED), *, jobs: int = 1,
                  progress: Callable[[int, int], None] | None = None
                  ) -> tuple[HeldOut, ...]:
    """For each flight: fit `fields` on all the others, predict it, in the flights'
    order; in `jobs` local processes (`engine.map_unordered`: the fits are independent
    and deterministic, so where one ran changes nothing). `progress(done, total)` after
    each fit. Needs two flights or more."""
    from planner.engine import map_unordered

    if len(flights) < 2:
        raise ValueError("leave-one-out needs two flights or more")
    pieces = [_HoldOut(name, tuple(lg for other, ls in flights.items() if other != name
                                   for lg in ls), tuple(legs), prior, tuple(fields))
              for name, legs in flights.items()]
    done: dict[str, HeldOut] = {}
    for ho in map_unordered(_held_out, pieces, jobs=jobs, label=lambda p: p.flight):
        done[ho.flight] = ho
        if progress is not None:
            progress(len(done), len(pieces))
    return tuple(done[p.flight] for p in pieces)


# --- the power terms, from the battery ---------------------------------------------------

PowerKind = Literal["hover", "cruise", "climb", "descent"]
POWER_KINDS: tuple[PowerKind, ...] = ("hover", "cruise", "climb", "descent")
MIN_SAMPLE_S = 2.0  # a steady part shorter than this is not a sample
HOLD_SETTLE_S = 1.0  # the first second of a hold: the vehicle still settles on the point
STEADY_SHARE = 0.9  # cruise: at least this share of the leg's top horizontal speed
LEVEL_M_S = 0.5  # cruise: slower vertically than this
VERTICAL_SHARE = 0.5  # climb / descent: at least this share of the top vertical speed


@dataclass(frozen=True)
class PowerSample:
    """The steady part of one flown segment: its mean electrical power (W, V x I).

    `duration_s` of the samples kept; `airspeed_m_s` the mean horizontal airspeed
    (ground velocity less the wind at the height flown); `vertical_m_s` the mean speed
    up (climb) or down (descent), both > 0, else 0.
    """

    flight: str
    name: str
    kind: PowerKind
    duration_s: float
    power_w: float
    airspeed_m_s: float
    vertical_m_s: float


def _steady(flight: str, name: str, kind: PowerKind, t: NDArray[np.float64],
            keep: NDArray[np.bool_], power: NDArray[np.float64], air: NDArray[np.float64],
            vz: NDArray[np.float64]) -> PowerSample | None:
    """A sample of the kept position samples, None when they last < MIN_SAMPLE_S."""
    if keep.sum() < 2:
        return None
    duration = float(keep.sum() * np.median(np.diff(t)))
    if duration < MIN_SAMPLE_S:
        return None
    vertical = float(np.mean(np.abs(vz[keep]))) if kind in ("climb", "descent") else 0.0
    return PowerSample(flight, name, kind, duration, float(np.mean(power[keep])),
                       float(np.mean(air[keep])), vertical)


def power_samples(flown: FlownMission, items: Sequence[LoggedItem], name: str = "",
                  wind: Wind = CALM) -> tuple[PowerSample, ...]:
    """The power samples of one flight flown in `wind` (see the module docstring).

    Holds of 3 s or more (less their first second), each leg's cruise (position
    samples at STEADY_SHARE of its top horizontal speed and level), the take-off's
    climb and the end's descent (at VERTICAL_SHARE of the top vertical speed), the
    return's cruise. ValueError when the flight has no battery or no path.
    """
    bat = flown.battery
    if bat is None or len(bat.t_s) < 2:
        raise ValueError(f"{name}: the log holds no battery messages (BATTERY_STATUS, "
                         "SYS_STATUS, BAT, battery_status)")
    if not bat.measured:
        raise ValueError(f"{name}: the log's {bat.source} measures no current (-1)")
    t = flown.t_s
    if len(t) < 3:
        raise ValueError(f"{name}: the log holds no flown path")
    vel = np.gradient(flown.pos_enu_m, t, axis=0)
    air_en = np.asarray(wind.air_velocity_en_m_s)[None, :] * \
        wind.factor_at(flown.pos_enu_m[:, 2])[:, None]
    air = np.linalg.norm(vel[:, :2] - air_en, axis=1)
    ground = np.linalg.norm(vel[:, :2], axis=1)
    vz = vel[:, 2]
    power = np.interp(t, bat.t_s, bat.power_w)
    inside = (t >= bat.t_s[0]) & (t <= bat.t_s[-1])
    out: list[PowerSample] = []

    def span(a: float, b: float) -> NDArray[np.bool_]:
        return inside & (t >= a) & (t <= b)

    def cruise(label: str, sel: NDArray[np.bool_]) -> None:
        if sel.any():
            keep = sel & (ground >= STEADY_SHARE * ground[sel].max()) & (np.abs(vz) < LEVEL_M_S)
            if (got := _steady(name, label, "cruise", t, keep, power, air, vz)) is not None:
                out.append(got)

    def vertical(label: str, kind: PowerKind, sel: NDArray[np.bool_]) -> None:
        v = vz if kind == "climb" else -vz
        if sel.any() and v[sel].max() > LEVEL_M_S:
            keep = sel & (v >= VERTICAL_SHARE * v[sel].max()) & (flown.pos_enu_m[:, 2] > 1.0)
            if (got := _steady(name, label, kind, t, keep, power, air, vz)) is not None:
                out.append(got)

    prev = 0.0
    for it in sorted(items, key=lambda i: i.seq):
        if (it.seq == 0 and it.frame == 0) or it.command == mav.MAV_CMD_DO_CHANGE_SPEED:
            continue
        done = flown.completed.get(it.seq)
        if done is None:
            break
        if it.command == mav.MAV_CMD_NAV_TAKEOFF:
            vertical("take-off climb", "climb", span(prev, done))
        elif it.command == mav.MAV_CMD_NAV_WAYPOINT:
            hold = float(it.param1)
            cruise(f"to item {it.seq}", span(prev, done - hold))
            if hold >= 3.0:
                got = _steady(name, f"hold at item {it.seq}", "hover", t,
                              span(done - hold + HOLD_SETTLE_S, done), power, air, vz)
                if got is not None:
                    out.append(got)
        elif it.command in (mav.MAV_CMD_NAV_RETURN_TO_LAUNCH, mav.MAV_CMD_NAV_LAND):
            end = flown.disarmed_s if flown.disarmed_s is not None else float(t[-1])
            if it.command == mav.MAV_CMD_NAV_RETURN_TO_LAUNCH:
                cruise("return", span(prev, end))
            vertical("landing descent", "descent", span(prev, end))
            break
        prev = done
    return tuple(out)


@dataclass(frozen=True)
class PowerFit:
    """The fitted power terms (see the module docstring); None: no sample of that kind.

    `hover_w` W; `forward_w_s3_m3` W per (m/s)^3 of airspeed; `climb_w_s_m` and
    `descent_w_s_m` W per m/s of vertical speed; `samples` how many were fitted.
    """

    hover_w: float
    forward_w_s3_m3: float | None
    climb_w_s_m: float | None
    descent_w_s_m: float | None
    samples: int


def _slope(excess: Sequence[tuple[float, float, float]]) -> float | None:
    """Weighted least squares through 0 of (x, y, weight): y = k x; None without x."""
    sxx = sum(w * x * x for x, _, w in excess)
    return None if sxx <= 0.0 else sum(w * x * y for x, y, w in excess) / sxx


def _level_w(s: PowerSample, hover_w: float, forward: float | None) -> float:
    """Level flight at the sample's airspeed: hover_w + forward_w_s3_m3 V^3."""
    return hover_w + (forward or 0.0) * s.airspeed_m_s ** 3


def fit_power(samples: Sequence[PowerSample]) -> PowerFit:
    """Fit the power terms to samples (duration-weighted); ValueError without a hold.

    hover_w and forward_w_s3_m3 together: hover_w the holds' mean less the forward term
    at their airspeed (a hold in wind flies through the air), forward_w_s3_m3 the
    cruise's excess over hover_w against V^3; then climb and descent on their excess
    over level flight at their airspeed.
    """
    hover = [s for s in samples if s.kind == "hover"]
    if not hover:
        raise ValueError("no hold of 3 s or more to fit the hover power from")
    cruise = [s for s in samples if s.kind == "cruise"]
    wh = sum(s.duration_s for s in hover)
    p_h = sum(s.power_w * s.duration_s for s in hover) / wh
    x_h = sum(s.airspeed_m_s ** 3 * s.duration_s for s in hover) / wh
    # h + k x_h = p_h;  h sum(w x) + k sum(w x^2) = sum(w x p), over the cruise
    sx = sum(s.duration_s * s.airspeed_m_s ** 3 for s in cruise)
    sxx = sum(s.duration_s * s.airspeed_m_s ** 6 for s in cruise)
    sxp = sum(s.duration_s * s.airspeed_m_s ** 3 * s.power_w for s in cruise)
    det = sxx - x_h * sx
    forward = (sxp - p_h * sx) / det if cruise and det > 1e-9 * max(sxx, 1.0) else None
    hover_w = p_h - (forward or 0.0) * x_h

    def excess(kind: PowerKind) -> float | None:
        return _slope([(s.vertical_m_s, s.power_w - _level_w(s, hover_w, forward),
                        s.duration_s) for s in samples if s.kind == kind])

    return PowerFit(hover_w, forward, excess("climb"), excess("descent"), len(samples))


def power_model_from_fit(fit: PowerFit, prior: PowerModel,
                         samples: Sequence[PowerSample] = ()) -> PowerModel:
    """The profile's power model (Zeng et al. 2019 eq. (12)) carrying the fitted terms.

    The hover power P0 + Pi is the fitted hover_w, split as the prior splits it (the
    battery cannot tell the blade from the induced part: SITL draws current in proportion
    to thrust); the parasite coefficient is the one whose P(V) meets hover_w +
    forward_w_s3_m3 V^3 best (least squares, duration-weighted) at the cruise samples'
    airspeeds; climb and descent are the fitted slopes (descent as power saved, >= 0).
    A term the flights did not fit keeps the prior's value; so do the tip speed, v0 and
    the ground terms. Pure.
    """
    share = prior.blade_profile_w / prior.hover_w
    scaled = dataclasses.replace(prior, blade_profile_w=share * fit.hover_w,
                                 induced_w=(1.0 - share) * fit.hover_w, parasite_w_s3_m3=0.0)
    parasite = prior.parasite_w_s3_m3
    cruise = [s for s in samples if s.kind == "cruise" and s.airspeed_m_s > 0.0]
    if fit.forward_w_s3_m3 is not None and cruise:
        v = np.array([s.airspeed_m_s for s in cruise])
        w = np.array([s.duration_s for s in cruise])
        want = fit.hover_w + fit.forward_w_s3_m3 * v ** 3
        base = np.asarray(scaled.level_w(v))
        parasite = max(0.0, float(np.sum(w * v ** 3 * (want - base)) / np.sum(w * v ** 6)))
    return dataclasses.replace(
        scaled, parasite_w_s3_m3=parasite,
        climb_w_s_m=prior.climb_w_s_m if fit.climb_w_s_m is None else max(0.0,
                                                                          fit.climb_w_s_m),
        descent_w_s_m=prior.descent_w_s_m if fit.descent_w_s_m is None else max(
            0.0, -fit.descent_w_s_m),
        source=f"calibrate-profile: fitted on {fit.samples} steady parts, from {prior.source}"
        if prior.source else f"calibrate-profile: fitted on {fit.samples} steady parts")


def predict_power_w(sample: PowerSample, fit: PowerFit) -> float:
    """The sample's mean power (W) by the fitted terms (a term not fitted counts 0):
    level flight at its airspeed (a hold in wind too), plus climb or descent."""
    level = _level_w(sample, fit.hover_w, fit.forward_w_s3_m3)
    if sample.kind == "climb":
        return level + (fit.climb_w_s_m or 0.0) * sample.vertical_m_s
    if sample.kind == "descent":
        return level + (fit.descent_w_s_m or 0.0) * sample.vertical_m_s
    return level


@dataclass(frozen=True)
class HeldOutPower:
    """One flight's power samples predicted by the terms fitted on the others."""

    flight: str
    fit: PowerFit
    samples: tuple[PowerSample, ...]

    def errors(self, fit: PowerFit | None = None) -> list[float]:
        """Relative error of each sample's power (predicted / flown - 1)."""
        f = fit or self.fit
        return [predict_power_w(s, f) / s.power_w - 1.0 for s in self.samples]

    def energy_error(self, fit: PowerFit | None = None) -> float:
        """Relative error of the energy of all its samples (sum of power x duration)."""
        f = fit or self.fit
        flown = sum(s.power_w * s.duration_s for s in self.samples)
        return sum(predict_power_w(s, f) * s.duration_s for s in self.samples) / flown - 1.0


def power_leave_one_out(flights: Mapping[str, Sequence[PowerSample]]
                        ) -> tuple[HeldOutPower, ...]:
    """For each flight: fit the power terms on all the others, predict its samples.

    Needs two flights or more; ValueError when the others hold no hold to fit from.
    """
    if len(flights) < 2:
        raise ValueError("leave-one-out needs two flights or more")
    return tuple(HeldOutPower(name, fit_power([s for other, ss in flights.items()
                                               if other != name for s in ss]), tuple(samples))
                 for name, samples in flights.items())
