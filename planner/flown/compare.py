"""Planned against flown: per user, per leg and in total, from a real autopilot's log.

`compare_flown(mission, plan, flown)` takes the mission as planned (a `FlyableMission`
with its ruckig trajectory), the `MissionPlan` that was uploaded (to map the wire's
sequence numbers to users) and what the autopilot flew (`planner.flown.logs`), and
returns a `FlownComparison`. Pure: no I/O.

A user's flown completion is when the autopilot reported its waypoint done (the end of
the hold), its flown arrival that minus the hold (ArduPilot starts the hold when it has
reached the waypoint). Independently of the autopilot's word, the telemetry gives the
dwell: the longest stretch the vehicle stayed where the user's link keeps at least
`radio.DWELL_RATE_SHARE` (95 %) of its planned rate, within the user's dwell radius of
the hover point (`radio.dwell_radii_m`, in the summary; 2 m for older ones); the service
is covered when that dwell is at least the time the data needs there, data_s / share,
less the telemetry's resolution. Its speed does not matter to the link: PX4 starts its
hold braking and creeps back from up to 2.35 m past the point, still serving.

Where the log has the battery (`FlownMission.battery`), `FlownComparison.energy` holds
the flown energy per segment: the take-off, each leg split into its flight and its hold
(the hold the last `hold_s` before the waypoint's completion, as the arrival above), and
the end (RTL or LAND, to the disarm); in all from the mission start to the disarm. With
the plan's energy (the summary's `energy` block, `planned_energy`), each planned entry
is added to the segment whose planned span holds its midpoint, so planned and flown
meet in the segments and legs the timing comparison uses, whatever the plan's own cut.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from planner.flight.validate import FlyableMission
from planner.flown.logs import FlownMission
from planner.geo import GeoPoint, geodetic_to_enu
from planner.mavlink.plan_file import MissionPlan, WireItem, mav, to_mavlink_items
from planner.motion import START_ID
from planner.radio import DWELL_RATE_SHARE, LEGACY_DWELL_RADIUS_M
from planner.timing import DEADLINE_SLACK_S

__all__ = [
    "DWELL_RESOLUTION_S",
    "ENERGY_KINDS",
    "FlownComparison",
    "FlownEnergy",
    "FlownLeg",
    "FlownUser",
    "PlannedEnergy",
    "PlannedSegment",
    "SegmentEnergy",
    "compare_flown",
    "energy_unavailable",
    "flown_energy",
    "match_log_mission",
    "mission_wire",
    "planned_energy",
]

DWELL_RESOLUTION_S = 0.1  # two samples of the 20 Hz position stream
# how far the log's waypoint may be from the plan's: the wire's 1e-7 deg (1 cm), the
# dataflash CMD's float32 degrees (~0.2 m at 35 deg), and margin
ITEM_TOLERANCE_M = 1.0
# how far the vehicle may be from a waypoint at the end of its hold (WPNAV_RADIUS is 2 m)
HOVER_TOLERANCE_M = 5.0
_EARTH_M_PER_DEG = 111_320.0


@dataclass(frozen=True)
class FlownUser:
    """One served user: planned and flown times (s from mission start)."""

    id: str
    seq: int
    data_s: float
    hold_s: float  # commanded (param1): the service time plus the profile's hold lead
    deadline_s: float
    planned_arrive_s: float
    planned_done_s: float
    flown_arrive_s: float | None
    flown_done_s: float | None
    dwell_s: float | None
    satisfied_planned: bool
    satisfied_flown: bool
    dwell_radius_m: float = LEGACY_DWELL_RADIUS_M

    @property
    def error_s(self) -> float | None:
        """Flown minus planned completion (s)."""
        return None if self.flown_done_s is None else self.flown_done_s - self.planned_done_s

    @property
    def covered(self) -> bool:
        """The vehicle stayed long enough for the data (dwell >= the data's time at the
        least rate the dwell radius allows)."""
        return (self.dwell_s is not None
                and self.dwell_s + DWELL_RESOLUTION_S >= self.data_s / DWELL_RATE_SHARE)


@dataclass(frozen=True)
class FlownLeg:
    """One leg: from the previous item's completion to this one's, planned and flown."""

    name: str
    planned_s: float
    flown_s: float | None

    @property
    def error_s(self) -> float | None:
        return None if self.flown_s is None else self.flown_s - self.planned_s


ENERGY_KINDS = ("takeoff", "leg", "hover", "rtl", "land")  # the summary's per_leg kinds


@dataclass(frozen=True)
class PlannedSegment:
    """One entry of the summary's `energy.per_leg`: planned s from the mission start."""

    label: str
    kind: str
    start_s: float
    end_s: float
    wh: float
    mah: float | None  # None: the plan has no battery (no voltage to turn Wh into mAh)


@dataclass(frozen=True)
class PlannedEnergy:
    """The plan's energy (the summary's `energy` block): the mission and its segments;
    the mAh are None when the plan has no battery."""

    mission_wh: float
    mission_mah: float | None
    per_leg: tuple[PlannedSegment, ...]
    battery_left_pct: float | None = None
    reserve_pct: float | None = None


def _number(block: Mapping[str, Any], key: str, where: str) -> float:
    value = block.get(key)
    if isinstance(value, bool) or not isinstance(value, int | float) or \
            not math.isfinite(value):
        raise ValueError(f"{where}.{key}: expected a number, got {value!r}")
    return float(value)


def _optional(block: Mapping[str, Any], key: str, where: str) -> float | None:
    return None if block.get(key) is None else _number(block, key, where)


def planned_energy(block: Any) -> PlannedEnergy:
    """The summary's `energy` block as a PlannedEnergy; ValueError naming the field."""
    if not isinstance(block, Mapping):
        raise ValueError(f"energy: expected a mapping, got {type(block).__name__}")
    legs = block.get("per_leg", [])
    if not isinstance(legs, list):
        raise ValueError("energy.per_leg: expected a list")
    out = []
    for k, e in enumerate(legs):
        where = f"energy.per_leg[{k}]"
        if not isinstance(e, Mapping):
            raise ValueError(f"{where}: expected a mapping")
        kind = e.get("kind")
        if kind not in ENERGY_KINDS:
            raise ValueError(f"{where}.kind: {kind!r}, expected one of "
                             f"{', '.join(ENERGY_KINDS)}")
        out.append(PlannedSegment(str(e.get("label", "")), str(kind),
                                  _number(e, "start_s", where), _number(e, "end_s", where),
                                  _number(e, "wh", where), _optional(e, "mah", where)))
    optional = {key: _number(block, key, "energy") if block.get(key) is not None else None
                for key in ("battery_left_pct", "reserve_pct")}
    return PlannedEnergy(_number(block, "mission_wh", "energy"),
                         _optional(block, "mission_mah", "energy"), tuple(out), **optional)


@dataclass(frozen=True)
class SegmentEnergy:
    """The flown energy of one segment, and the plan's where it has one.

    `leg` names the timing leg (`FlownComparison.legs`) the segment belongs to; `kind`
    one of ENERGY_KINDS; `start_s` / `end_s` flown, s from the mission start; `wh`,
    `mah` consumed in it; `planned_*` the sum of the plan's entries that fall in it
    (None: none do, or the plan has no energy).
    """

    leg: str
    kind: str
    start_s: float
    end_s: float
    wh: float
    mah: float
    planned_wh: float | None = None
    planned_mah: float | None = None

    @property
    def duration_s(self) -> float:
        return self.end_s - self.start_s

    @property
    def mean_power_w(self) -> float | None:
        """Mean electrical power over the segment (W), None for an empty one."""
        return None if self.duration_s <= 0 else 3600.0 * self.wh / self.duration_s

    @property
    def error_wh(self) -> float | None:
        """Flown minus planned (Wh)."""
        return None if self.planned_wh is None else self.wh - self.planned_wh


@dataclass(frozen=True)
class FlownEnergy:
    """The flown energy per segment and in all (mission start to disarm, or to the end
    of the last segment the log completes), with the plan's where it has them.

    `source` the battery message read, `counted` whether the log counted the Wh itself.
    """

    segments: tuple[SegmentEnergy, ...]
    total_wh: float
    total_mah: float
    total_to_disarm: bool
    source: str
    counted: bool
    planned: PlannedEnergy | None = None

    def legs(self) -> list[tuple[str, float, float, float | None]]:
        """Per timing leg: (name, flown Wh, flown mAh, planned Wh or None), in order."""
        out: list[tuple[str, float, float, float | None]] = []
        for sg in self.segments:
            name, wh, mah, planned = out.pop() if out and out[-1][0] == sg.leg else \
                (sg.leg, 0.0, 0.0, None)
            if sg.planned_wh is not None:
                planned = (planned or 0.0) + sg.planned_wh
            out.append((name, wh + sg.wh, mah + sg.mah, planned))
        return out


# one segment to cut: (timing leg, kind, planned start, planned end, flown start, flown end)
_Cut = tuple[str, str, float, float, float, float]


def flown_energy(flown: FlownMission, cuts: Sequence[_Cut],
                 planned: PlannedEnergy | None = None) -> FlownEnergy | None:
    """The flown energy of `cuts` from the flight's battery; None without a battery.

    A segment the battery samples do not span is left out; the plan's entries go to the
    segment whose planned span holds their midpoint. Pure.
    """
    bat = flown.battery
    if bat is None or len(bat.t_s) < 2 or not bat.measured:
        return None
    cuts = [c for c in cuts if bat.covers(c[4], c[5])]
    if not cuts:
        return None
    planned_wh: dict[int, float] = {}
    planned_mah: dict[int, float | None] = {}  # None: the plan has no mAh (no battery)
    if planned is not None:
        starts = np.array([c[2] for c in cuts])
        for e in planned.per_leg:
            k = int(np.clip(np.searchsorted(starts, 0.5 * (e.start_s + e.end_s), "right") - 1,
                            0, len(cuts) - 1))
            planned_wh[k] = planned_wh.get(k, 0.0) + e.wh
            before = planned_mah.get(k, 0.0)
            planned_mah[k] = None if before is None or e.mah is None else before + e.mah
    segments = []
    for k, (leg, kind, _, _, a, b) in enumerate(cuts):
        wh, mah = bat.consumed_between(a, b)
        segments.append(SegmentEnergy(leg, kind, a, b, wh, mah, planned_wh.get(k),
                                      planned_mah.get(k)))
    end = flown.disarmed_s if flown.disarmed_s is not None and \
        bat.covers(0.0, flown.disarmed_s) else cuts[-1][5]
    total_wh, total_mah = bat.consumed_between(0.0, end)
    return FlownEnergy(tuple(segments), total_wh, total_mah, end == flown.disarmed_s,
                       bat.source, bat.counted_wh, planned)


def energy_unavailable(flown: FlownMission) -> str:
    """Why a flight has no flown energy, as the report says it."""
    bat = flown.battery
    if bat is None:
        return ("the log holds no battery messages (tlog BATTERY_STATUS / SYS_STATUS, "
                "dataflash BAT, ULog battery_status)")
    if not bat.measured:
        return (f"the log's {bat.source} measures no current and counts no charge (current "
                "-1, as PX4 SIH's simulated battery reports)")
    return "the battery samples do not span the flight"


@dataclass(frozen=True)
class FlownComparison:
    """The whole comparison, with a verdict and every reason for a failure; `energy`
    the flown energy (None when the log has no battery)."""

    users: tuple[FlownUser, ...]
    legs: tuple[FlownLeg, ...]
    planned_total_s: float
    flown_total_s: float | None
    reasons: tuple[str, ...]
    energy: FlownEnergy | None = None

    @property
    def passed(self) -> bool:
        return not self.reasons

    @property
    def satisfied_planned(self) -> int:
        return sum(u.satisfied_planned for u in self.users)

    @property
    def satisfied_flown(self) -> int:
        return sum(u.satisfied_flown for u in self.users)


def compare_flown(mission: FlyableMission, plan: MissionPlan, flown: FlownMission,
                  energy: PlannedEnergy | None = None) -> FlownComparison:
    """Planned against flown; reasons for every promised user flown late or cut short.

    `energy` the plan's energy (the summary's `energy` block), compared per segment with
    the flown where the log has the battery.
    """
    wire = mission_wire(plan)
    wps = [w.seq for w in wire if w.command == mav.MAV_CMD_NAV_WAYPOINT]
    takeoff = next((w.seq for w in wire if w.command == mav.MAV_CMD_NAV_TAKEOFF), None)
    if len(wps) != len(mission.order):
        raise ValueError(f"the plan has {len(wps)} waypoints for {len(mission.order)} users")
    traj = mission.trajectory
    users: list[FlownUser] = []
    legs: list[FlownLeg] = []
    reasons: list[str] = []
    cuts: list[_Cut] = []
    cut_ok = True  # every segment so far has its flown ends
    prev_planned, prev_flown = 0.0, 0.0
    if takeoff is not None and traj.legs:
        climb_end = traj.legs[0].end_s
        got = flown.completed.get(takeoff)
        legs.append(FlownLeg("take-off climb", climb_end, got))
        prev_planned, prev_flown = climb_end, got if got is not None else 0.0
        if got is None:
            cut_ok = False
        else:
            cuts.append(("take-off climb", "takeoff", 0.0, climb_end, 0.0, got))
    home = plan.home
    here = START_ID
    for seq, uid in zip(wps, mission.order, strict=True):
        u = mission.user(uid)
        item = next(w for w in wire if w.seq == seq)
        arrive = traj.arrive_s(uid)
        done = arrive + u.hold_s
        data_s = u.data_s
        got = flown.completed.get(seq)
        flown_arrive = None if got is None else got - u.hold_s
        dwell = None
        if got is not None:
            pt = geodetic_to_enu(GeoPoint(item.x / 1e7, item.y / 1e7, home.alt_amsl_m), home)
            dwell = flown.dwell_s((float(pt[0]), float(pt[1]), float(item.z)),
                                  flown.started.get(seq, prev_flown), got,
                                  radius_m=u.dwell_radius_m, speed_m_s=math.inf)
        planned_ok = done <= u.endurance_s + DEADLINE_SLACK_S
        flown_ok = got is not None and got <= u.endurance_s + DEADLINE_SLACK_S
        # the hold the autopilot was commanded (param1): the service plus any hold lead
        fu = FlownUser(uid, seq, data_s, float(item.param1), u.endurance_s, arrive, done,
                       flown_arrive, got, dwell, planned_ok, flown_ok, u.dwell_radius_m)
        users.append(fu)
        # the leg as the report names it (planner.legs), with the hold at its end
        name = f"leg {here} -> {uid}"
        legs.append(FlownLeg(name, done - prev_planned,
                             None if got is None else got - prev_flown))
        cut_ok = cut_ok and got is not None
        if cut_ok and got is not None:
            hold_from = max(prev_flown, got - u.hold_s)
            cuts.append((name, "leg", prev_planned, arrive, prev_flown, hold_from))
            cuts.append((name, "hover", arrive, done, hold_from, got))
        if got is None:
            reasons.append(f"{uid}: its waypoint (seq {seq}) was never completed in the log")
        elif planned_ok and not flown_ok:
            reasons.append(f"{uid}: promised as satisfied but flown late: done at {got:.2f} s, "
                           f"deadline {u.endurance_s:.2f} s (planned {done:.2f} s)")
        if got is not None and not fu.covered:
            reasons.append(f"{uid}: the vehicle stayed {dwell:.2f} s within "
                           f"{u.dwell_radius_m:g} m of the hover point, the data needs "
                           f"{data_s / DWELL_RATE_SHARE:.2f} s there (hold commanded "
                           f"{item.param1:g} s)")
        prev_planned = done
        prev_flown = got if got is not None else prev_flown
        here = uid
    flown_total = flown.disarmed_s
    end_name = "return home and landing" if mission.end == "rtl" else "landing"
    legs.append(FlownLeg(end_name, traj.duration_s - prev_planned,
                         None if flown_total is None else flown_total - prev_flown))
    if cut_ok and flown_total is not None:
        cuts.append((end_name, mission.end, prev_planned, traj.duration_s, prev_flown, flown_total))
    if flown_total is None:
        reasons.append("the log holds no disarm after the flight: the mission did not end")
    return FlownComparison(tuple(users), tuple(legs), traj.duration_s, flown_total,
                           tuple(reasons), flown_energy(flown, cuts, energy))


def mission_wire(plan: MissionPlan) -> list[WireItem]:
    """The items the vehicle flies, numbered as on its link (ArduPilot's home left out)."""
    wire = to_mavlink_items(plan)
    return wire[1:] if plan.autopilot == "ardupilot" else wire


def _apart_m(lat1: float, lon1: float, lat2: float, lon2: float) -> float:
    """Horizontal distance (m) of two nearby points (equirectangular: fine below 10 km)."""
    dn = (lat2 - lat1) * _EARTH_M_PER_DEG
    de = (lon2 - lon1) * _EARTH_M_PER_DEG * math.cos(math.radians(lat1))
    return math.hypot(dn, de)


def match_log_mission(plan: MissionPlan, flown: FlownMission) -> tuple[str, ...]:
    """Every way the mission of the log differs from `plan`; empty when it is the same.

    With the log's own mission (tlog MISSION_ITEM_INT, dataflash CMD): item by item,
    the command, a waypoint's position (ITEM_TOLERANCE_M), altitude (0.5 m) and hold,
    DO_CHANGE_SPEED's speed. Without it: the flown position at the end of each
    waypoint's hold against the plan's waypoint (HOVER_TOLERANCE_M), and that the log
    ran the plan's items. Pure.
    """
    wire = mission_wire(plan)
    problems: list[str] = []
    logged = {it.seq: it for it in flown.items if not (it.seq == 0 and it.frame == 0)}
    if logged:
        if len(logged) != len(wire):
            problems.append(f"the log's mission has {len(logged)} items, the plan "
                            f"{len(wire)}")
        for w in wire:
            it = logged.get(w.seq)
            name = mav.enums["MAV_CMD"][w.command].name.removeprefix("MAV_CMD_") \
                if w.command in mav.enums["MAV_CMD"] else str(w.command)
            if it is None:
                continue
            if it.command != w.command:
                problems.append(f"item {w.seq}: the log has command {it.command}, the plan "
                                f"{name} ({w.command})")
                continue
            if w.command == mav.MAV_CMD_NAV_WAYPOINT:
                apart = _apart_m(w.x / 1e7, w.y / 1e7, it.lat_deg, it.lon_deg)
                if apart > ITEM_TOLERANCE_M:
                    problems.append(f"item {w.seq} ({name}): the log's waypoint is "
                                    f"{apart:.1f} m from the plan's")
                if abs(it.alt_m - w.z) > 0.5:
                    problems.append(f"item {w.seq} ({name}): altitude {it.alt_m:g} m in the "
                                    f"log, {w.z:g} m in the plan")
                if abs(it.param1 - w.param1) > 0.5:
                    problems.append(f"item {w.seq} ({name}): hold {it.param1:g} s in the log, "
                                    f"{w.param1:g} s in the plan")
            elif w.command == mav.MAV_CMD_DO_CHANGE_SPEED and abs(it.param2 - w.param2) > 0.01:
                problems.append(f"item {w.seq} ({name}): speed {it.param2:g} m/s in the log, "
                                f"{w.param2:g} m/s in the plan")
        return tuple(problems)
    # no mission in the log: the flown hover positions against the plan's waypoints
    last = max(flown.started, default=0)
    if flown.disarmed_s is not None and last != wire[-1].seq:  # else: a truncated log
        problems.append(f"the log's mission ran items up to {last}, the plan has "
                        f"{wire[-1].seq}")
    home = plan.home
    for w in wire:
        if w.command != mav.MAV_CMD_NAV_WAYPOINT or w.seq not in flown.completed:
            continue
        pt = geodetic_to_enu(GeoPoint(w.x / 1e7, w.y / 1e7, home.alt_amsl_m), home)
        at = flown.position_at(flown.completed[w.seq] - 0.2)  # just before it moves on
        apart = float(np.hypot(at[0] - pt[0], at[1] - pt[1]))
        if not apart <= HOVER_TOLERANCE_M:
            problems.append(f"item {w.seq}: at the end of its hold the vehicle was "
                            f"{apart:.1f} m from the plan's waypoint")
        elif abs(at[2] - w.z) > HOVER_TOLERANCE_M:
            problems.append(f"item {w.seq}: at the end of its hold the vehicle was at "
                            f"{at[2]:.1f} m, the plan's waypoint at {w.z:g} m")
    return tuple(problems)
