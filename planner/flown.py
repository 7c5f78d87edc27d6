"""Planned against flown: per user, per leg and in total, from a real autopilot's log.

`compare_flown(mission, plan, flown)` takes the mission as planned (a `FlyableMission`
with its ruckig trajectory), the `MissionPlan` that was uploaded (to map the wire's
sequence numbers to users) and what the autopilot flew (`planner.flightlog`), and
returns a `FlownComparison`. Pure: no I/O.

A user's flown completion is when the autopilot reported its waypoint done (the end of
the hold), its flown arrival that minus the hold (ArduPilot starts the hold when it has
reached the waypoint). Independently of the autopilot's word, the telemetry gives the
dwell: how long the vehicle stayed within WPNAV_RADIUS (2 m) of the hover point and
below 0.5 m/s; the service is covered when that dwell is at least the time the data
needs, less the telemetry's resolution.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from planner.flightlog import FlownMission
from planner.geo import GeoPoint, geodetic_to_enu
from planner.mavlink.plan_file import MissionPlan, mav, to_mavlink_items
from planner.timing import DEADLINE_SLACK_S
from planner.validate import FlyableMission

__all__ = [
    "DWELL_RESOLUTION_S",
    "FlownComparison",
    "FlownLeg",
    "FlownUser",
    "compare_flown",
    "prediction_errors",
]

DWELL_RESOLUTION_S = 0.1  # two samples of the 20 Hz position stream


@dataclass(frozen=True)
class FlownUser:
    """One served user: planned and flown times (s from mission start)."""

    id: str
    seq: int
    data_s: float
    hold_s: float
    deadline_s: float
    planned_arrive_s: float
    planned_done_s: float
    flown_arrive_s: float | None
    flown_done_s: float | None
    dwell_s: float | None
    satisfied_planned: bool
    satisfied_flown: bool

    @property
    def error_s(self) -> float | None:
        """Flown minus planned completion (s)."""
        return None if self.flown_done_s is None else self.flown_done_s - self.planned_done_s

    @property
    def covered(self) -> bool:
        """The vehicle stayed long enough for the data (dwell >= data time)."""
        return self.dwell_s is not None and self.dwell_s + DWELL_RESOLUTION_S >= self.data_s


@dataclass(frozen=True)
class FlownLeg:
    """One leg: from the previous item's completion to this one's, planned and flown."""

    name: str
    planned_s: float
    flown_s: float | None

    @property
    def error_s(self) -> float | None:
        return None if self.flown_s is None else self.flown_s - self.planned_s


@dataclass(frozen=True)
class FlownComparison:
    """The whole comparison, with a verdict and every reason for a failure."""

    users: tuple[FlownUser, ...]
    legs: tuple[FlownLeg, ...]
    planned_total_s: float
    flown_total_s: float | None
    reasons: tuple[str, ...]

    @property
    def passed(self) -> bool:
        return not self.reasons

    @property
    def satisfied_planned(self) -> int:
        return sum(u.satisfied_planned for u in self.users)

    @property
    def satisfied_flown(self) -> int:
        return sum(u.satisfied_flown for u in self.users)


def compare_flown(mission: FlyableMission, plan: MissionPlan,
                  flown: FlownMission) -> FlownComparison:
    """Planned against flown; reasons for every promised user flown late or cut short."""
    wire = to_mavlink_items(plan)
    if plan.autopilot == "ardupilot":
        wire = wire[1:]  # sequence 0 is the home position, not an item to fly
    wps = [w.seq for w in wire if w.command == mav.MAV_CMD_NAV_WAYPOINT]
    takeoff = next((w.seq for w in wire if w.command == mav.MAV_CMD_NAV_TAKEOFF), None)
    if len(wps) != len(mission.order):
        raise ValueError(f"the plan has {len(wps)} waypoints for {len(mission.order)} users")
    traj = mission.trajectory
    users: list[FlownUser] = []
    legs: list[FlownLeg] = []
    reasons: list[str] = []
    prev_planned, prev_flown = 0.0, 0.0
    if takeoff is not None and traj.legs:
        climb_end = traj.legs[0].end_s
        got = flown.completed.get(takeoff)
        legs.append(FlownLeg("take-off", climb_end, got))
        prev_planned, prev_flown = climb_end, got if got is not None else 0.0
    home = plan.home
    for seq, uid in zip(wps, mission.order, strict=True):
        u = mission.user(uid)
        item = next(w for w in wire if w.seq == seq)
        arrive = traj.arrive_s(uid)
        done = arrive + u.service_s
        data_s = u.data_mbit / u.rate_mbps if u.rate_mbps > 0 else float("inf")
        got = flown.completed.get(seq)
        flown_arrive = None if got is None else got - u.service_s
        dwell = None
        if got is not None:
            pt = geodetic_to_enu(GeoPoint(item.x / 1e7, item.y / 1e7, home.alt_amsl_m), home)
            dwell = flown.dwell_s((float(pt[0]), float(pt[1]), float(item.z)),
                                  flown.started.get(seq, prev_flown), got)
        planned_ok = done <= u.endurance_s + DEADLINE_SLACK_S
        flown_ok = got is not None and got <= u.endurance_s + DEADLINE_SLACK_S
        fu = FlownUser(uid, seq, data_s, u.service_s, u.endurance_s, arrive, done,
                       flown_arrive, got, dwell, planned_ok, flown_ok)
        users.append(fu)
        legs.append(FlownLeg(f"to {uid}", done - prev_planned,
                             None if got is None else got - prev_flown))
        if got is None:
            reasons.append(f"{uid}: its waypoint (seq {seq}) was never completed in the log")
        elif planned_ok and not flown_ok:
            reasons.append(f"{uid}: promised as satisfied but flown late: done at {got:.2f} s, "
                           f"deadline {u.endurance_s:.2f} s (planned {done:.2f} s)")
        if got is not None and not fu.covered:
            reasons.append(f"{uid}: the vehicle stayed {dwell:.2f} s at the hover point, the "
                           f"data needs {data_s:.2f} s (hold commanded {u.service_s:g} s)")
        prev_planned = done
        prev_flown = got if got is not None else prev_flown
    flown_total = flown.disarmed_s
    end_name = "RTL and landing" if mission.end == "rtl" else "landing"
    legs.append(FlownLeg(end_name, traj.duration_s - prev_planned,
                         None if flown_total is None else flown_total - prev_flown))
    if flown_total is None:
        reasons.append("the log holds no disarm after the flight: the mission did not end")
    return FlownComparison(tuple(users), tuple(legs), traj.duration_s, flown_total,
                           tuple(reasons))


def prediction_errors(cmp: FlownComparison) -> Sequence[float]:
    """Relative errors of every served user's completion (flown / planned - 1)."""
    return [u.error_s / u.planned_done_s for u in cmp.users if u.error_s is not None]
