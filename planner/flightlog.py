"""What a vehicle really flew, read from its MAVLink telemetry log (tlog).

`read_tlog(path)` reads a tlog with pymavlink's own reader; `flown_from_messages`
turns the vehicle's messages into a `FlownMission`: when each mission item started and
was completed, landing and disarm, and the flown path, all timed by the autopilot's
clock (time_boot_ms), never by the recorder's wall clock. Events that carry no time of
their own (STATUSTEXT, MISSION_CURRENT, MISSION_ITEM_REACHED, HEARTBEAT) take the boot
time of the last timed message before them: with the position streamed at 20 Hz that is
within 50 ms.

ArduPilot announces "Mission: N <cmd>" when item N starts and "Reached command #N" when
it is done (after its hold); it keeps only one pending MISSION_ITEM_REACHED, so a
take-off's can be overwritten: an item without a completion is taken as completed when
the next item starts.
"""

from __future__ import annotations

import itertools
import math
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from planner.errors import MissionFileError
from planner.geo import GeoPoint, geodetic_to_enu

__all__ = ["FlownMission", "flown_from_messages", "read_tlog"]

_STARTED = re.compile(r"^Mission: (\d+) ")
_REACHED = re.compile(r"^Reached command #(\d+)")
_ARMED_FLAG = 128  # MAV_MODE_FLAG_SAFETY_ARMED
_ON_GROUND = 1  # MAV_LANDED_STATE_ON_GROUND


@dataclass(frozen=True, eq=False)
class FlownMission:
    """A flown mission; times in s from the start of its first item (`t0_boot_s`).

    `started` / `completed` map wire sequence numbers to times; `landed_s` is the
    first time on the ground after the flight, `disarmed_s` the disarm after it.
    `t_s`, `pos_enu_m` (east, north, up from `home`) and `speed_m_s` are the path flown
    (from arming on).
    """

    t0_boot_s: float
    started: Mapping[int, float]
    completed: Mapping[int, float]
    landed_s: float | None
    disarmed_s: float | None
    t_s: NDArray[np.float64]
    pos_enu_m: NDArray[np.float64]
    speed_m_s: NDArray[np.float64]
    texts: tuple[tuple[float, str], ...]

    def dwell_s(self, point_enu_m: tuple[float, float, float], start_s: float, end_s: float,
                radius_m: float = 2.0, speed_m_s: float = 0.5) -> float:
        """Longest stretch in [start_s, end_s] within `radius_m` of a point and slower
        than `speed_m_s`: how long the vehicle really stayed to serve there."""
        sel = (self.t_s >= start_s) & (self.t_s <= end_s)
        if not sel.any():
            return 0.0
        t = self.t_s[sel]
        near = (np.linalg.norm(self.pos_enu_m[sel] - np.asarray(point_enu_m), axis=1)
                <= radius_m) & (self.speed_m_s[sel] <= speed_m_s)
        best, first = 0.0, None
        for k in range(len(t)):
            if near[k]:
                first = t[k] if first is None else first
                best = max(best, float(t[k] - first))
            else:
                first = None
        return best


def _is_auto(autopilot: int, custom_mode: int) -> bool:
    """True in the mission mode: ArduCopter AUTO (3); PX4 AUTO (main 4) / MISSION (sub 4)."""
    if autopilot == 12:  # MAV_AUTOPILOT_PX4
        return (custom_mode >> 16) & 0xFF == 4 and (custom_mode >> 24) & 0xFF == 4
    return custom_mode == 3


def flown_from_messages(messages: Iterable[Any], home: GeoPoint,
                        source: str = "<log>") -> FlownMission:
    """A FlownMission from pymavlink messages of one flight (the vehicle's, sysid 1).

    Raises MissionFileError naming `source` when the log holds no mission start.
    """
    boot = 0.0
    started: dict[int, float] = {}
    completed: dict[int, float] = {}
    texts: list[tuple[float, str]] = []
    path: list[tuple[float, float, float, float, float]] = []
    armed_at: float | None = None
    disarmed: float | None = None
    landed: float | None = None
    current: int | None = None
    in_auto = False
    airborne = False  # above 1 m since arming: a later "on ground" is the landing
    for msg in messages:
        kind = msg.get_type()
        if kind == "BAD_DATA" or msg.get_srcSystem() == 255:
            continue
        t = getattr(msg, "time_boot_ms", None)
        if isinstance(t, int) and t > 0:
            boot = t / 1000.0
        if kind == "GLOBAL_POSITION_INT" and armed_at is not None and (msg.lat or msg.lon):
            # the flight only: before arming (and before a fix, at 0, 0) it is not flown
            enu = geodetic_to_enu(GeoPoint(msg.lat / 1e7, msg.lon / 1e7, home.alt_amsl_m), home)
            path.append((boot, float(enu[0]), float(enu[1]), msg.relative_alt / 1000.0,
                         math.hypot(msg.vx, msg.vy, msg.vz) / 100.0))
            airborne |= armed_at is not None and msg.relative_alt > 1000
        elif kind == "STATUSTEXT":
            text = str(msg.text)
            texts.append((boot, text))
            if disarmed is not None:
                continue  # the flight is over; a later mission is another flight
            if m := _STARTED.match(text):
                started.setdefault(int(m.group(1)), boot)
            elif m := _REACHED.match(text):
                completed.setdefault(int(m.group(1)), boot)
            elif text.startswith("Disarming motors") and armed_at is not None:
                disarmed = disarmed if disarmed is not None else boot
        elif kind == "MISSION_CURRENT" and armed_at is not None and in_auto and \
                disarmed is None:
            if msg.seq != current:
                current = int(msg.seq)
                started.setdefault(current, boot)
        elif kind == "MISSION_ITEM_REACHED" and armed_at is not None and disarmed is None:
            completed.setdefault(int(msg.seq), boot)
        elif kind == "HEARTBEAT" and msg.get_srcComponent() == 1:
            armed = bool(msg.base_mode & _ARMED_FLAG)
            in_auto = _is_auto(msg.autopilot, msg.custom_mode)
            if armed and armed_at is None:
                armed_at = boot
            elif not armed and armed_at is not None and disarmed is None:
                disarmed = boot
        elif (kind == "EXTENDED_SYS_STATE" and msg.landed_state == _ON_GROUND
              and airborne and landed is None):
            landed = boot
    nav = sorted(started, key=lambda k: (started[k], k))
    if not nav:
        raise MissionFileError(f"{source}: no mission start in this log (no 'Mission: N' text "
                               "or MISSION_CURRENT while armed)")
    t0 = started[nav[0]]
    # an item never reported completed is done when the next one starts
    for a, b in itertools.pairwise(nav):
        completed.setdefault(a, started[b])
    arr = np.array(path, dtype=np.float64).reshape(-1, 5)
    return FlownMission(
        t0_boot_s=t0,
        started={k: v - t0 for k, v in started.items()},
        completed={k: v - t0 for k, v in completed.items()},
        landed_s=None if landed is None else landed - t0,
        disarmed_s=None if disarmed is None else disarmed - t0,
        t_s=arr[:, 0] - t0,
        pos_enu_m=arr[:, 1:4],
        speed_m_s=arr[:, 4],
        texts=tuple((t - t0, s) for t, s in texts),
    )


def read_tlog(path: str | Path, home: GeoPoint) -> FlownMission:
    """Read a MAVLink telemetry log (.tlog) with pymavlink; see `flown_from_messages`."""
    from pymavlink import mavutil

    p = Path(path)
    if not p.is_file():
        raise MissionFileError(f"{p}: no such log file")
    log = mavutil.mavlink_connection(str(p), robust_parsing=True)

    def messages() -> Iterable[Any]:
        while (msg := log.recv_msg()) is not None:
            yield msg

    try:
        return flown_from_messages(messages(), home, str(p))
    finally:
        log.close()
