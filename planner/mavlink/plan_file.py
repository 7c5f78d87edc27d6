"""Mission data model, mission building, and the .plan / .waypoints file formats.

Everything here is pure except `save_mission` and `load_mission`, which touch disk.

Conventions
-----------
* `MissionItem.x` / `.y` are latitude / longitude in degrees for every global frame
  (including the deprecated ``*_INT`` frame ids); `.z` is metres in the item's frame.
  Only the wire encoding (`to_mavlink_items`) turns lat/lon into degE7 integers, so the
  files keep full double precision.
* `MissionPlan.items` never contains the ArduPilot home item; the home position lives in
  `MissionPlan.home`. The dialect decides whether home goes on the wire at sequence 0.
* A DO_JUMP item's param1 is the 1-based position of its target in `MissionPlan.items`
  (QGroundControl's ``doJumpId``); `to_mavlink_items` turns it into the wire sequence.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from pymavlink import mavutil

from planner.errors import MissionFileError
from planner.files import atomic_write
from planner.geo import GeoPoint

mav = mavutil.mavlink

Autopilot = Literal["ardupilot", "px4"]
EndAction = Literal["rtl", "land"]

AUTOPILOTS: tuple[str, ...] = ("ardupilot", "px4")
FIRMWARE_TYPE: dict[str, int] = {
    "ardupilot": mav.MAV_AUTOPILOT_ARDUPILOTMEGA,
    "px4": mav.MAV_AUTOPILOT_PX4,
}
AUTOPILOT_OF_FIRMWARE: dict[int, str] = {v: k for k, v in FIRMWARE_TYPE.items()}

# QGroundControl's own offline-editing defaults, used when a file carries no speeds.
DEFAULT_CRUISE_SPEED_M_S = 15.0
DEFAULT_HOVER_SPEED_M_S = 5.0

PLAN_FILE_VERSION = 1
PLAN_MISSION_VERSION = 2
PLAN_GEOFENCE_VERSION = 2
PLAN_RALLY_VERSION = 2
PLAN_FENCE_POLYGON_VERSION = 1
PLAN_FENCE_CIRCLE_VERSION = 1
GROUND_STATION = "uav-mission-planner"
WPL_HEADER = "QGC WPL 110"

# QGroundControl's AltitudeMode enum (QGroundControlQmlGlobal::AltMode).
_ALT_MODE_RELATIVE = 1
_ALT_MODE_ABSOLUTE = 2
_ALT_MODE_TERRAIN_FRAME = 4

GLOBAL_FRAMES: frozenset[int] = frozenset(
    {
        mav.MAV_FRAME_GLOBAL,
        mav.MAV_FRAME_GLOBAL_RELATIVE_ALT,
        mav.MAV_FRAME_GLOBAL_INT,
        mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        mav.MAV_FRAME_GLOBAL_TERRAIN_ALT,
        mav.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
    }
)
LOCAL_FRAMES: frozenset[int] = frozenset(
    {mav.MAV_FRAME_LOCAL_NED, mav.MAV_FRAME_LOCAL_ENU, mav.MAV_FRAME_LOCAL_OFFSET_NED}
)
_ALT_MODE_OF_FRAME: dict[int, int] = {
    mav.MAV_FRAME_GLOBAL: _ALT_MODE_ABSOLUTE,
    mav.MAV_FRAME_GLOBAL_INT: _ALT_MODE_ABSOLUTE,
    mav.MAV_FRAME_GLOBAL_RELATIVE_ALT: _ALT_MODE_RELATIVE,
    mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: _ALT_MODE_RELATIVE,
    mav.MAV_FRAME_GLOBAL_TERRAIN_ALT: _ALT_MODE_TERRAIN_FRAME,
    mav.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT: _ALT_MODE_TERRAIN_FRAME,
}


def _finite(value: float) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


# --------------------------------------------------------------------------- data model


@dataclass(frozen=True)
class MissionItem:
    """One MAVLink mission item (MAV_CMD with its frame and seven parameters).

    `params` are param1..param4; `x`, `y`, `z` are param5..param7 (lat/lon degrees and
    altitude metres in global frames). NaN is allowed in params ("leave unchanged").
    Raises ValueError naming the field when a value cannot go on the wire.
    """

    command: int
    frame: int
    params: tuple[float, float, float, float]
    x: float
    y: float
    z: float
    autocontinue: bool = True

    def _key(self) -> tuple[Any, ...]:
        # NaN means "unset": two unset parameters are equal (and hash alike).
        vals = (*self.params, self.x, self.y, self.z)
        return (self.command, self.frame, self.autocontinue,
                tuple(None if math.isnan(v) else v for v in vals))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, MissionItem):
            return NotImplemented
        return self._key() == other._key()

    def __hash__(self) -> int:
        return hash(self._key())

    def __post_init__(self) -> None:
        if isinstance(self.command, bool) or not isinstance(self.command, int):
            raise ValueError(f"command must be an int, got {self.command!r}")
        if not 0 <= self.command <= 0xFFFF:
            raise ValueError(f"command must be in 0..65535, got {self.command}")
        if isinstance(self.frame, bool) or not isinstance(self.frame, int):
            raise ValueError(f"frame must be an int, got {self.frame!r}")
        if not 0 <= self.frame <= 0xFF:
            raise ValueError(f"frame must be in 0..255, got {self.frame}")
        params = tuple(self.params)
        if len(params) != 4:
            raise ValueError(f"params must hold 4 values (param1..4), got {len(params)}")
        object.__setattr__(self, "params", tuple(float(p) for p in params))
        for name in ("x", "y", "z"):
            object.__setattr__(self, name, float(getattr(self, name)))
        object.__setattr__(self, "autocontinue", bool(self.autocontinue))
        if self.frame in GLOBAL_FRAMES:
            if not (math.isfinite(self.x) and -90.0 <= self.x <= 90.0):
                raise ValueError(f"x (latitude) must be within [-90, 90] deg, got {self.x}")
            if not (math.isfinite(self.y) and -180.0 <= self.y <= 180.0):
                raise ValueError(f"y (longitude) must be within [-180, 180] deg, got {self.y}")
        elif not (math.isfinite(self.x) and math.isfinite(self.y)):
            # x/y travel as int32 in MISSION_ITEM_INT: NaN cannot be encoded.
            raise ValueError("x and y must be finite (they travel as int32 on the wire)")
        elif self.frame in LOCAL_FRAMES:
            if max(abs(self.x), abs(self.y)) * 1e4 > 2**31 - 1:
                raise ValueError("x/y exceed the int32 range of MISSION_ITEM_INT (m * 1e4)")
        elif max(abs(self.x), abs(self.y)) > 2**31 - 1:
            raise ValueError("x/y exceed the int32 range of MISSION_ITEM_INT")


@dataclass(frozen=True)
class FenceCircle:
    """A circular geofence: centre in degrees, radius in metres."""

    lat_deg: float
    lon_deg: float
    radius_m: float
    inclusion: bool = True

    def __post_init__(self) -> None:
        if not (_finite(self.lat_deg) and -90 <= self.lat_deg <= 90):
            raise ValueError(f"lat_deg must be within [-90, 90], got {self.lat_deg}")
        if not (_finite(self.lon_deg) and -180 <= self.lon_deg <= 180):
            raise ValueError(f"lon_deg must be within [-180, 180], got {self.lon_deg}")
        if not (_finite(self.radius_m) and self.radius_m > 0):
            raise ValueError(f"radius_m must be positive, got {self.radius_m}")


@dataclass(frozen=True)
class FencePolygon:
    """A polygonal geofence: at least three (lat_deg, lon_deg) vertices."""

    vertices: tuple[tuple[float, float], ...]
    inclusion: bool = True

    def __post_init__(self) -> None:
        verts = tuple((float(a), float(b)) for a, b in self.vertices)
        if len(verts) < 3:
            raise ValueError(f"vertices must hold at least 3 points, got {len(verts)}")
        for lat, lon in verts:
            if not (math.isfinite(lat) and -90 <= lat <= 90):
                raise ValueError(f"vertices: latitude {lat} outside [-90, 90]")
            if not (math.isfinite(lon) and -180 <= lon <= 180):
                raise ValueError(f"vertices: longitude {lon} outside [-180, 180]")
        object.__setattr__(self, "vertices", verts)


@dataclass(frozen=True)
class MissionPlan:
    """A complete plan: home, mission items, speeds, geofence and rally points.

    `home.alt_amsl_m` is the AMSL altitude that relative-altitude items refer to.
    Rally points carry AMSL altitudes too (the .plan file stores them relative to home).
    """

    home: GeoPoint
    items: tuple[MissionItem, ...]
    autopilot: Autopilot
    cruise_speed_m_s: float = DEFAULT_CRUISE_SPEED_M_S
    hover_speed_m_s: float = DEFAULT_HOVER_SPEED_M_S
    fence_circles: tuple[FenceCircle, ...] = ()
    fence_polygons: tuple[FencePolygon, ...] = ()
    rally_points: tuple[GeoPoint, ...] = field(default=())

    def __post_init__(self) -> None:
        if self.autopilot not in AUTOPILOTS:
            raise ValueError(f"autopilot must be 'ardupilot' or 'px4', got {self.autopilot!r}")
        if not (_finite(self.home.lat_deg) and -90 <= self.home.lat_deg <= 90):
            raise ValueError(f"home.lat_deg must be within [-90, 90], got {self.home.lat_deg}")
        if not (_finite(self.home.lon_deg) and -180 <= self.home.lon_deg <= 180):
            raise ValueError(f"home.lon_deg must be within [-180, 180], got {self.home.lon_deg}")
        if not _finite(self.home.alt_amsl_m):
            raise ValueError(f"home.alt_amsl_m must be finite, got {self.home.alt_amsl_m}")
        for name in ("cruise_speed_m_s", "hover_speed_m_s"):
            value = getattr(self, name)
            if not (_finite(value) and value >= 0):
                raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
        for name in ("items", "fence_circles", "fence_polygons", "rally_points"):
            object.__setattr__(self, name, tuple(getattr(self, name)))
        n = len(self.items)
        for i, item in enumerate(self.items):
            if not isinstance(item, MissionItem):
                raise ValueError(f"items[{i}] must be a MissionItem, got {type(item).__name__}")
            if item.command == mav.MAV_CMD_DO_JUMP and not (
                float(item.params[0]).is_integer() and 1 <= item.params[0] <= n
            ):
                raise ValueError(
                    f"items[{i}]: DO_JUMP param1 must be a 1-based item number in 1..{n}, "
                    f"got {item.params[0]}"
                )
        for i, p in enumerate(self.rally_points):
            if not (_finite(p.lat_deg) and _finite(p.lon_deg) and _finite(p.alt_amsl_m)):
                raise ValueError(f"rally_points[{i}] must have finite coordinates")


@dataclass(frozen=True)
class Waypoint:
    """A waypoint to visit: degrees, metres above home, a hold time (s) and an
    acceptance radius (m; 0: the autopilot's own, NAV_ACC_RAD or WPNAV_RADIUS)."""

    lat_deg: float
    lon_deg: float
    rel_alt_m: float
    hold_s: float = 0.0
    acceptance_m: float = 0.0

    def __post_init__(self) -> None:
        if not (_finite(self.lat_deg) and -90 <= self.lat_deg <= 90):
            raise ValueError(f"lat_deg must be within [-90, 90], got {self.lat_deg}")
        if not (_finite(self.lon_deg) and -180 <= self.lon_deg <= 180):
            raise ValueError(f"lon_deg must be within [-180, 180], got {self.lon_deg}")
        if not _finite(self.rel_alt_m):
            raise ValueError(f"rel_alt_m must be finite, got {self.rel_alt_m}")
        if not (_finite(self.hold_s) and self.hold_s >= 0):
            raise ValueError(f"hold_s must be >= 0, got {self.hold_s}")
        if not (_finite(self.acceptance_m) and self.acceptance_m >= 0):
            raise ValueError(f"acceptance_m must be >= 0, got {self.acceptance_m}")


@dataclass(frozen=True)
class WireItem:
    """The fields of one MISSION_ITEM_INT as it goes on the wire."""

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    y: int
    z: float
    mission_type: int = mav.MAV_MISSION_TYPE_MISSION
    # True for an item that arrived as the deprecated MISSION_ITEM: its x / y were float32
    # (degrees in global frames) and are re-encoded here, so they carry float32 precision.
    float32_xy: bool = False


# --------------------------------------------------------------------------- building


def build_mission(
    home: GeoPoint,
    takeoff_alt_m: float,
    speed_m_s: float,
    waypoints: Sequence[Waypoint],
    end: EndAction = "rtl",
    autopilot: Autopilot = "ardupilot",
) -> MissionPlan:
    """Build takeoff -> set speed -> waypoints (with hold times) -> RTL or land.

    Altitudes are metres above home (MAV_FRAME_GLOBAL_RELATIVE_ALT); `speed_m_s` is the
    ground speed set by DO_CHANGE_SPEED. Raises ValueError naming a bad argument.
    """
    if not (_finite(takeoff_alt_m) and takeoff_alt_m > 0):
        raise ValueError(f"takeoff_alt_m must be positive, got {takeoff_alt_m!r}")
    if not (_finite(speed_m_s) and speed_m_s > 0):
        raise ValueError(f"speed_m_s must be positive, got {speed_m_s!r}")
    if end not in ("rtl", "land"):
        raise ValueError(f"end must be 'rtl' or 'land', got {end!r}")
    if autopilot not in AUTOPILOTS:
        raise ValueError(f"autopilot must be 'ardupilot' or 'px4', got {autopilot!r}")
    # PX4 reads yaw 0 as "face north"; NaN means "keep the yaw mode". ArduPilot ignores it.
    yaw = math.nan if autopilot == "px4" else 0.0
    rel = mav.MAV_FRAME_GLOBAL_RELATIVE_ALT
    items: list[MissionItem] = [
        MissionItem(
            mav.MAV_CMD_NAV_TAKEOFF, rel, (0.0, 0.0, 0.0, yaw),
            home.lat_deg, home.lon_deg, float(takeoff_alt_m),
        ),
        MissionItem(
            mav.MAV_CMD_DO_CHANGE_SPEED, mav.MAV_FRAME_MISSION,
            (1.0, float(speed_m_s), -1.0, 0.0), 0.0, 0.0, 0.0,
        ),
    ]
    for wp in waypoints:
        items.append(
            MissionItem(
                mav.MAV_CMD_NAV_WAYPOINT, rel, (float(wp.hold_s), float(wp.acceptance_m), 0.0, yaw),
                wp.lat_deg, wp.lon_deg, float(wp.rel_alt_m),
            )
        )
    if end == "rtl":
        # RTL has no coordinate: QGroundControl stores it in MAV_FRAME_MISSION as well.
        items.append(
            MissionItem(
                mav.MAV_CMD_NAV_RETURN_TO_LAUNCH, mav.MAV_FRAME_MISSION,
                (0.0, 0.0, 0.0, 0.0), 0.0, 0.0, 0.0,
            )
        )
    else:
        last = waypoints[-1] if waypoints else Waypoint(home.lat_deg, home.lon_deg, 0.0)
        items.append(
            MissionItem(
                mav.MAV_CMD_NAV_LAND, rel, (0.0, 0.0, 0.0, yaw),
                last.lat_deg, last.lon_deg, 0.0,
            )
        )
    return MissionPlan(
        home=home,
        items=tuple(items),
        autopilot=autopilot,
        cruise_speed_m_s=float(speed_m_s),
        hover_speed_m_s=float(speed_m_s),
    )


# --------------------------------------------------------------------------- wire dialects


def _encode_xy(frame: int, value: float) -> int:
    if frame in GLOBAL_FRAMES:
        return round(value * 1e7)
    if frame in LOCAL_FRAMES:
        return round(value * 1e4)
    return round(value)


def _decode_xy(frame: int, value: int) -> float:
    if frame in GLOBAL_FRAMES:
        return value / 1e7
    if frame in LOCAL_FRAMES:
        return value / 1e4
    return float(value)


def home_item(home: GeoPoint) -> MissionItem:
    """The ArduPilot home item (sequence 0): NAV_WAYPOINT at home, AMSL altitude."""
    return MissionItem(
        mav.MAV_CMD_NAV_WAYPOINT, mav.MAV_FRAME_GLOBAL, (0.0, 0.0, 0.0, 0.0),
        home.lat_deg, home.lon_deg, home.alt_amsl_m,
    )


def to_mavlink_items(plan: MissionPlan) -> list[WireItem]:
    """Encode a plan as the MISSION_ITEM_INT sequence its autopilot expects.

    ArduPilot: sequence 0 is the home position, the plan's items follow from 1.
    PX4: sequence 0 is the first item. Lat/lon become degE7 integers; DO_JUMP targets
    become wire sequence numbers.
    """
    offset = 1 if plan.autopilot == "ardupilot" else 0
    items = ([home_item(plan.home)] if offset else []) + list(plan.items)
    wire: list[WireItem] = []
    for seq, item in enumerate(items):
        p1 = item.params[0]
        if item.command == mav.MAV_CMD_DO_JUMP:
            p1 = p1 - 1 + offset
        wire.append(
            WireItem(
                seq=seq,
                frame=item.frame,
                command=item.command,
                current=1 if seq == 0 else 0,
                autocontinue=1 if item.autocontinue else 0,
                param1=p1,
                param2=item.params[1],
                param3=item.params[2],
                param4=item.params[3],
                x=_encode_xy(item.frame, item.x),
                y=_encode_xy(item.frame, item.y),
                z=item.z,
            )
        )
    return wire


def from_mavlink_items(
    wire: Sequence[WireItem],
    autopilot: Autopilot,
    *,
    home: GeoPoint | None = None,
    cruise_speed_m_s: float | None = None,
    hover_speed_m_s: float | None = None,
) -> MissionPlan:
    """Decode a downloaded MISSION_ITEM_INT sequence into a plan (inverse of to_mavlink_items).

    For ArduPilot the home comes from sequence 0. For PX4 the mission carries no home:
    `home` is used when given, else the first global item's position at 0 m AMSL.
    Speeds default to the first DO_CHANGE_SPEED, else QGroundControl's defaults.
    Raises ValueError for an item that cannot be represented.
    """
    offset = 1 if autopilot == "ardupilot" else 0
    decoded: list[MissionItem] = []
    for w in sorted(wire, key=lambda w: w.seq):
        p1 = w.param1
        if w.command == mav.MAV_CMD_DO_JUMP:
            p1 = p1 + 1 - offset
        decoded.append(
            MissionItem(
                w.command, w.frame, (p1, w.param2, w.param3, w.param4),
                _decode_xy(w.frame, w.x), _decode_xy(w.frame, w.y), w.z, bool(w.autocontinue),
            )
        )
    if offset:
        if not decoded:
            raise ValueError("an ArduPilot mission needs the home item at sequence 0")
        h = decoded.pop(0)
        home = home or GeoPoint(h.x, h.y, h.z)
    elif home is None:
        first = next((it for it in decoded if it.frame in GLOBAL_FRAMES), None)
        home = GeoPoint(first.x, first.y, 0.0) if first else GeoPoint(0.0, 0.0, 0.0)
    speed = next(
        (it.params[1] for it in decoded
         if it.command == mav.MAV_CMD_DO_CHANGE_SPEED and it.params[1] > 0),
        None,
    )
    return MissionPlan(
        home=home,
        items=tuple(decoded),
        autopilot=autopilot,
        cruise_speed_m_s=cruise_speed_m_s or speed or DEFAULT_CRUISE_SPEED_M_S,
        hover_speed_m_s=hover_speed_m_s or speed or DEFAULT_HOVER_SPEED_M_S,
    )


# --------------------------------------------------------------------------- .plan (QGC JSON)


def _json_num(value: float) -> float | int | None:
    """NaN -> null (JSON has no NaN; QGroundControl reads null back as NaN)."""
    if isinstance(value, float) and math.isnan(value):
        return None
    return value


def _from_json_num(value: Any) -> float:
    return math.nan if value is None else float(value)


def plan_to_dict(plan: MissionPlan) -> dict[str, Any]:
    """The QGroundControl .plan document (as a JSON-ready dict) for `plan`."""
    items: list[dict[str, Any]] = []
    for i, item in enumerate(plan.items, start=1):
        d: dict[str, Any] = {
            "autoContinue": item.autocontinue,
            "command": item.command,
            "doJumpId": i,
            "frame": item.frame,
            "params": [_json_num(v) for v in (*item.params, item.x, item.y, item.z)],
            "type": "SimpleItem",
        }
        mode = _ALT_MODE_OF_FRAME.get(item.frame)
        if mode is not None:
            # QGroundControl writes the three altitude keys together, or none of them.
            d["AltitudeMode"] = mode
            d["Altitude"] = _json_num(item.z)
            d["AMSLAltAboveTerrain"] = None
        items.append(d)
    h = plan.home
    return {
        "fileType": "Plan",
        "version": PLAN_FILE_VERSION,
        "groundStation": GROUND_STATION,
        "mission": {
            "version": PLAN_MISSION_VERSION,
            "firmwareType": FIRMWARE_TYPE[plan.autopilot],
            "vehicleType": mav.MAV_TYPE_QUADROTOR,
            "cruiseSpeed": plan.cruise_speed_m_s,
            "hoverSpeed": plan.hover_speed_m_s,
            "plannedHomePosition": [h.lat_deg, h.lon_deg, h.alt_amsl_m],
            "items": items,
        },
        "geoFence": {
            "version": PLAN_GEOFENCE_VERSION,
            "circles": [
                {
                    "circle": {"center": [c.lat_deg, c.lon_deg], "radius": c.radius_m},
                    "inclusion": c.inclusion,
                    "version": PLAN_FENCE_CIRCLE_VERSION,
                }
                for c in plan.fence_circles
            ],
            "polygons": [
                {
                    "inclusion": p.inclusion,
                    "polygon": [[lat, lon] for lat, lon in p.vertices],
                    "version": PLAN_FENCE_POLYGON_VERSION,
                }
                for p in plan.fence_polygons
            ],
        },
        "rallyPoints": {
            "version": PLAN_RALLY_VERSION,
            # QGroundControl documents rally altitudes as metres above home.
            "points": [[p.lat_deg, p.lon_deg, p.alt_amsl_m - h.alt_amsl_m]
                       for p in plan.rally_points],
        },
    }


def _is_num(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _is_num_or_null(v: Any) -> bool:
    return v is None or _is_num(v)


def _type_name(v: Any) -> str:
    if v is None:
        return "null"
    return {bool: "bool", int: "number", float: "number", str: "string", list: "array",
            dict: "object"}.get(type(v), type(v).__name__)


class _Checker:
    """Collects one line per problem, each naming the JSON field."""

    def __init__(self) -> None:
        self.problems: list[str] = []

    def add(self, where: str, msg: str) -> None:
        self.problems.append(f"{where}: {msg}")

    def key(self, obj: Mapping[str, Any], where: str, key: str, kind: str,
            required: bool = True) -> bool:
        """Check `obj[key]` has JSON type `kind`; QGC lets null stand for a number (NaN)."""
        path = f"{where}.{key}" if where else key
        if key not in obj:
            if required:
                self.add(path, f"missing (required {kind})")
            return False
        v = obj[key]
        ok = {
            "number": _is_num_or_null(v),
            "string": isinstance(v, str),
            "bool": isinstance(v, bool),
            "array": isinstance(v, list),
            "object": isinstance(v, dict),
        }[kind]
        if not ok:
            self.add(path, f"must be a {kind}, got {_type_name(v)}")
        return ok

    def coord(self, v: Any, where: str, n: int, nulls: bool = False) -> bool:
        if not isinstance(v, list):
            self.add(where, f"must be an array of {n} numbers, got {_type_name(v)}")
            return False
        if len(v) != n:
            self.add(where, f"must contain {n} values, got {len(v)}")
            return False
        check = _is_num_or_null if nulls else _is_num
        bad = [i for i, x in enumerate(v) if not check(x)]
        if bad:
            self.add(where, f"values must be numbers, got {_type_name(v[bad[0]])} at [{bad[0]}]")
            return False
        return True


def _int_like(v: Any) -> bool:
    return _is_num(v) and float(v).is_integer()


_DOUBLE_MAX = 1.7976931348623157e308


def _numbers_beyond_double(d: Any, limit: int = 50) -> list[str]:
    """Integers too large for a double (JSON allows them; float() would overflow).

    Walks the document iteratively, so a deeply nested one cannot exhaust the stack.
    """
    out: list[str] = []
    stack: list[tuple[str, Any]] = [("", d)]
    while stack and len(out) < limit:
        where, v = stack.pop()
        if isinstance(v, dict):
            stack.extend((f"{where}.{k}" if where else str(k), x) for k, x in v.items())
        elif isinstance(v, list):
            stack.extend((f"{where}[{i}]", x) for i, x in enumerate(v))
        elif isinstance(v, int) and not isinstance(v, bool) and abs(v) > _DOUBLE_MAX:
            digits = v.digits if isinstance(v, _LongInt) else len(str(abs(v)))
            out.append(f"{where or 'document'}: a {digits}-digit number is too large "
                       "(beyond the double range)")
    return sorted(out)


def check_plan_dict(d: Any) -> list[str]:
    """Check a parsed .plan document against QGroundControl's loader rules.

    Returns one line per problem ("field: what is wrong"), empty when the file loads.
    Rules follow PlanMasterController / MissionController / SimpleMissionItem /
    MissionItem / GeoFenceController / RallyPointController, plus what this planner needs
    (a known firmwareType, numeric home, SimpleItems only, integer command and frame).
    """
    c = _Checker()
    if not isinstance(d, dict):
        return [f"document: must be a JSON object, got {_type_name(d)}"]
    huge = _numbers_beyond_double(d)
    if huge:
        return huge
    c.key(d, "", "groundStation", "string")
    if c.key(d, "", "fileType", "string") and d["fileType"] != "Plan":
        c.add("fileType", f'must be "Plan", got {d["fileType"]!r}')
    if c.key(d, "", "version", "number") and d["version"] != PLAN_FILE_VERSION:
        c.add("version", f"must be {PLAN_FILE_VERSION}, got {d['version']!r}")
    if c.key(d, "", "mission", "object"):
        _check_mission(c, d["mission"])
    if c.key(d, "", "geoFence", "object"):
        _check_geofence(c, d["geoFence"])
    if c.key(d, "", "rallyPoints", "object"):
        _check_rally(c, d["rallyPoints"])
    return c.problems


def _check_mission(c: _Checker, m: dict[str, Any]) -> None:
    w = "mission"
    if "version" in m and m["version"] != PLAN_MISSION_VERSION:
        c.add("mission.version", f"must be {PLAN_MISSION_VERSION}, got {m['version']!r}")
    if c.key(m, w, "firmwareType", "number") and m["firmwareType"] not in AUTOPILOT_OF_FIRMWARE:
        c.add("mission.firmwareType",
              f"must be 3 (ArduPilot) or 12 (PX4), got {m['firmwareType']!r}")
    for k in ("vehicleType", "cruiseSpeed", "hoverSpeed", "globalPlanAltitudeMode"):
        c.key(m, w, k, "number", required=False)
    for k in ("cruiseSpeed", "hoverSpeed"):
        if _is_num(m.get(k)) and not (math.isfinite(m[k]) and m[k] >= 0):
            c.add(f"mission.{k}", f"must be >= 0, got {m[k]!r}")
    if c.key(m, w, "plannedHomePosition", "array"):
        home = m["plannedHomePosition"]
        if c.coord(home, "mission.plannedHomePosition", 3):
            if not -90 <= home[0] <= 90:
                c.add("mission.plannedHomePosition[0]", f"latitude {home[0]} outside [-90, 90]")
            if not -180 <= home[1] <= 180:
                c.add("mission.plannedHomePosition[1]",
                      f"longitude {home[1]} outside [-180, 180]")
    if not c.key(m, w, "items", "array"):
        return
    jump_ids: dict[float, int] = {}
    jumps: list[tuple[str, float]] = []
    for i, item in enumerate(m["items"]):
        iw = f"mission.items[{i}]"
        if not isinstance(item, dict):
            c.add(iw, f"must be an object, got {_type_name(item)}")
            continue
        if not c.key(item, iw, "type", "string"):
            continue
        if item["type"] == "ComplexItem":
            c.add(f"{iw}.type", "ComplexItem (survey, corridor, structure scan...) is not "
                                "supported; only SimpleItem")
            continue
        if item["type"] != "SimpleItem":
            c.add(f"{iw}.type", f'must be "SimpleItem", got {item["type"]!r}')
            continue
        for k, limit in (("command", 0xFFFF), ("frame", 0xFF)):
            if c.key(item, iw, k, "number") and not (
                _int_like(item[k]) and 0 <= item[k] <= limit
            ):
                c.add(f"{iw}.{k}", f"must be an integer in 0..{limit}, got {item[k]!r}")
        c.key(item, iw, "autoContinue", "bool")
        if c.key(item, iw, "doJumpId", "number", required=False) and _is_num(item["doJumpId"]):
            jump_ids.setdefault(item["doJumpId"], i)
        if c.key(item, iw, "params", "array"):
            params = item["params"]
            if len(params) != 7:
                c.add(f"{iw}.params", f"must contain 7 values, got {len(params)}")
            else:
                for j, p in enumerate(params):
                    if not _is_num_or_null(p):
                        c.add(f"{iw}.params[{j}]", f"must be a number or null, got "
                                                   f"{_type_name(p)}")
                if item.get("command") == mav.MAV_CMD_DO_JUMP:
                    if _is_num(params[0]):
                        jumps.append((f"{iw}.params[0]", params[0]))
                    else:
                        c.add(f"{iw}.params[0]", "DO_JUMP needs its target doJumpId, "
                                                 f"got {_type_name(params[0])}")
                frame = item.get("frame")
                is_global = _is_num(frame) and frame in GLOBAL_FRAMES
                if is_global and all(_is_num_or_null(p) for p in params):
                    lat, lon = params[4], params[5]
                    if lat is None or not -90 <= lat <= 90:
                        c.add(f"{iw}.params[4]", f"latitude must be within [-90, 90], got {lat}")
                    if lon is None or not -180 <= lon <= 180:
                        c.add(f"{iw}.params[5]",
                              f"longitude must be within [-180, 180], got {lon}")
                elif all(_is_num_or_null(p) for p in params) and (
                    params[4] is None or params[5] is None
                ):
                    c.add(f"{iw}.params", "params[4] and params[5] must be numbers (int32 on "
                                          "the wire)")
        alt_keys = ("AltitudeMode", "Altitude", "AMSLAltAboveTerrain")
        present = [k for k in alt_keys if k in item]
        if present:
            for k in alt_keys:
                if k not in item:
                    c.add(f"{iw}.{k}", f"missing: {', '.join(alt_keys)} go together "
                                       f"(found {', '.join(present)})")
                else:
                    c.key(item, iw, k, "number")
    for where, target in jumps:
        if target not in jump_ids:
            c.add(where, f"DO_JUMP target doJumpId {target!r} not found")


def _check_geofence(c: _Checker, g: dict[str, Any]) -> None:
    w = "geoFence"
    if "version" not in g or g["version"] == 1:
        return  # QGroundControl silently ignores version 1 (or unversioned) fences.
    if c.key(g, w, "version", "number") and g["version"] != PLAN_GEOFENCE_VERSION:
        c.add("geoFence.version", f"must be {PLAN_GEOFENCE_VERSION}, got {g['version']!r}")
    if c.key(g, w, "breachReturn", "array", required=False):
        c.coord(g["breachReturn"], "geoFence.breachReturn", 3, nulls=True)
    if c.key(g, w, "circles", "array"):
        for i, circ in enumerate(g["circles"]):
            cw = f"geoFence.circles[{i}]"
            if not isinstance(circ, dict):
                c.add(cw, f"must be an object, got {_type_name(circ)}")
                continue
            c.key(circ, cw, "inclusion", "bool")
            if c.key(circ, cw, "circle", "object"):
                inner = circ["circle"]
                if c.key(inner, f"{cw}.circle", "center", "array") and c.coord(
                    inner["center"], f"{cw}.circle.center", 2
                ):
                    _check_latlon(c, inner["center"], f"{cw}.circle.center")
                if c.key(inner, f"{cw}.circle", "radius", "number") and not (
                    _is_num(inner["radius"]) and math.isfinite(inner["radius"])
                    and inner["radius"] > 0
                ):
                    c.add(f"{cw}.circle.radius", f"must be a positive number of metres, got "
                                                 f"{inner['radius']!r}")
    if c.key(g, w, "polygons", "array"):
        for i, poly in enumerate(g["polygons"]):
            pw = f"geoFence.polygons[{i}]"
            if not isinstance(poly, dict):
                c.add(pw, f"must be an object, got {_type_name(poly)}")
                continue
            if c.key(poly, pw, "version", "number") and poly["version"] != 1:
                c.add(f"{pw}.version", f"must be {PLAN_FENCE_POLYGON_VERSION}, "
                                       f"got {poly['version']!r}")
            c.key(poly, pw, "inclusion", "bool")
            if c.key(poly, pw, "polygon", "array"):
                verts = poly["polygon"]
                for j, v in enumerate(verts):
                    if c.coord(v, f"{pw}.polygon[{j}]", 2):
                        _check_latlon(c, v, f"{pw}.polygon[{j}]")
                if len(verts) < 3:
                    c.add(f"{pw}.polygon", f"needs at least 3 vertices, got {len(verts)}")


def _check_rally(c: _Checker, r: dict[str, Any]) -> None:
    w = "rallyPoints"
    if r.get("version") == 1:
        return  # QGroundControl silently ignores version 1 rally data.
    if c.key(r, w, "version", "number") and r["version"] != PLAN_RALLY_VERSION:
        c.add("rallyPoints.version", f"must be {PLAN_RALLY_VERSION}, got {r['version']!r}")
    if c.key(r, w, "points", "array"):
        for i, p in enumerate(r["points"]):
            if c.coord(p, f"rallyPoints.points[{i}]", 3):
                _check_latlon(c, p, f"rallyPoints.points[{i}]")
                if not math.isfinite(p[2]):
                    c.add(f"rallyPoints.points[{i}][2]", f"altitude must be finite, got {p[2]}")


def _check_latlon(c: _Checker, v: list[Any], where: str) -> None:
    if not -90 <= v[0] <= 90:
        c.add(f"{where}[0]", f"latitude {v[0]} outside [-90, 90]")
    if not -180 <= v[1] <= 180:
        c.add(f"{where}[1]", f"longitude {v[1]} outside [-180, 180]")


def plan_from_dict(d: Any, source: str = "<plan>",
                   autopilot: Autopilot | None = None) -> MissionPlan:
    """Build a MissionPlan from a parsed .plan document.

    Raises MissionFileError with one line per problem, each prefixed by `source`.
    `autopilot` overrides the file's firmwareType.
    """
    problems = check_plan_dict(d)
    if problems:
        raise MissionFileError("\n".join(f"{source}: {p}" for p in problems))
    m = d["mission"]
    raw_items = m["items"]
    # Map QGC doJumpIds to 1-based positions, as MissionController does on load.
    position_of_id: dict[float, int] = {}
    for i, it in enumerate(raw_items, start=1):
        if _is_num(it.get("doJumpId")):
            position_of_id.setdefault(it["doJumpId"], i)
    items: list[MissionItem] = []
    errors: list[str] = []
    for i, it in enumerate(raw_items):
        p = [_from_json_num(v) for v in it["params"]]
        if it["command"] == mav.MAV_CMD_DO_JUMP:
            p[0] = float(position_of_id[it["params"][0]])
        try:
            items.append(MissionItem(int(it["command"]), int(it["frame"]), (p[0], p[1], p[2], p[3]),
                                     p[4], p[5], p[6], it["autoContinue"]))
        except ValueError as exc:
            errors.append(f"{source}: mission.items[{i}]: {exc}")
    home = GeoPoint(*(float(v) for v in m["plannedHomePosition"]))
    fence_circles: list[FenceCircle] = []
    fence_polygons: list[FencePolygon] = []
    g = d["geoFence"]
    if g.get("version") == PLAN_GEOFENCE_VERSION:
        fence_circles = [
            FenceCircle(float(fc["circle"]["center"][0]), float(fc["circle"]["center"][1]),
                        float(fc["circle"]["radius"]), fc["inclusion"])
            for fc in g["circles"]
        ]
        fence_polygons = [
            FencePolygon(tuple((float(a), float(b)) for a, b in fp["polygon"]), fp["inclusion"])
            for fp in g["polygons"]
        ]
    r = d["rallyPoints"]
    rally: list[GeoPoint] = []
    if r.get("version") == PLAN_RALLY_VERSION:
        rally = [GeoPoint(float(a), float(b), float(z) + home.alt_amsl_m)
                 for a, b, z in r["points"]]
    try:
        plan = MissionPlan(
            home=home,
            items=tuple(items),
            autopilot=autopilot or AUTOPILOT_OF_FIRMWARE[int(m["firmwareType"])],  # type: ignore[arg-type]
            cruise_speed_m_s=_speed(m, "cruiseSpeed", DEFAULT_CRUISE_SPEED_M_S),
            hover_speed_m_s=_speed(m, "hoverSpeed", DEFAULT_HOVER_SPEED_M_S),
            fence_circles=tuple(fence_circles),
            fence_polygons=tuple(fence_polygons),
            rally_points=tuple(rally),
        )
    except ValueError as exc:
        errors.append(f"{source}: {exc}")
    else:
        if not errors:
            # Imported here: wire.py builds on this module.
            from planner.mavlink.wire import check_wire

            check_wire(plan, source)
            return plan
    raise MissionFileError("\n".join(errors))


def _speed(m: Mapping[str, Any], key: str, default: float) -> float:
    v = m.get(key)
    return default if v is None else float(v)


# --------------------------------------------------------------------------- .waypoints


def _fmt(value: float) -> str:
    """Shortest text that reads back to the same double ('nan' for NaN, as QGC writes)."""
    if math.isnan(value):
        return "nan"
    if value == int(value) and abs(value) < 1e15:
        return str(int(value))
    return repr(float(value))


def plan_to_waypoints_text(plan: MissionPlan) -> str:
    """The `QGC WPL 110` text for `plan`: line 0 is home, items follow from index 1.

    Raises MissionFileError when the plan holds geofence or rally data (the format has
    no place for them) or when the plan's DO_JUMP targets cannot be expressed.
    """
    if plan.fence_circles or plan.fence_polygons or plan.rally_points:
        raise MissionFileError(
            "the .waypoints format cannot hold geofence or rally points; save as .plan"
        )
    lines = [WPL_HEADER]
    rows = [(home_item(plan.home), 1)] + [(it, 0) for it in plan.items]
    for index, (item, current) in enumerate(rows):
        fields = [str(index), str(current), str(item.frame), str(item.command)]
        fields += [_fmt(v) for v in (*item.params, item.x, item.y, item.z)]
        fields.append("1" if item.autocontinue else "0")
        lines.append("\t".join(fields))
    return "\n".join(lines) + "\n"


def plan_from_waypoints_text(
    text: str,
    source: str = "<waypoints>",
    autopilot: Autopilot = "ardupilot",
) -> MissionPlan:
    """Parse `QGC WPL 110` text (Mission Planner / MAVProxy / QGroundControl).

    Line 0 is the home position. The format stores no autopilot and no speeds: the
    autopilot comes from the argument, speeds from the first DO_CHANGE_SPEED.
    Raises MissionFileError with one line per problem.
    """
    lines = text.splitlines()
    problems: list[str] = []

    def bad(lineno: int, msg: str) -> None:
        problems.append(f"{source}: line {lineno}: {msg}")

    if not lines or lines[0].strip() != WPL_HEADER:
        first = lines[0].strip() if lines else ""
        hint = " (QGC WPL 120 files have no home line; re-save as 110)" if "120" in first else ""
        raise MissionFileError(f"{source}: line 1: expected header {WPL_HEADER!r}, "
                               f"got {first[:40]!r}{hint}")
    rows: list[tuple[int, MissionItem]] = []
    seen = 0  # item lines so far, bad ones included: one bad line is one error, not a cascade
    for lineno, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        expected, seen = seen, seen + 1
        fields = line.rstrip("\r\n").split("\t")
        if len(fields) != 12:
            fields = line.split()
        if len(fields) != 12:
            bad(lineno, f"expected 12 tab-separated fields, got {len(fields)}")
            continue
        try:
            index, _current, frame, command = (int(f) for f in fields[:4])
        except ValueError:
            bad(lineno, "index, current, frame and command must be integers")
            continue
        try:
            vals = [float(f) for f in fields[4:11]]
        except ValueError:
            bad(lineno, "param1..4, lat, lon and alt must be numbers")
            continue
        if fields[11].strip() not in ("0", "1"):
            bad(lineno, f"autocontinue must be 0 or 1, got {fields[11].strip()!r}")
            continue
        if index != expected:
            bad(lineno, f"index must be {expected} (consecutive from 0), got {index}")
            continue
        try:
            item = MissionItem(command, frame, (vals[0], vals[1], vals[2], vals[3]),
                               vals[4], vals[5], vals[6], fields[11].strip() == "1")
        except ValueError as exc:
            bad(lineno, str(exc))
            continue
        rows.append((lineno, item))
    if not rows and not problems:
        problems.append(f"{source}: no home line (index 0) after the header")
    if problems:
        raise MissionFileError("\n".join(problems))
    h = rows[0][1]
    home = GeoPoint(h.x, h.y, h.z)
    items = tuple(it for _, it in rows[1:])
    speed = next((it.params[1] for it in items
                  if it.command == mav.MAV_CMD_DO_CHANGE_SPEED and it.params[1] > 0), None)
    try:
        plan = MissionPlan(
            home=home,
            items=items,
            autopilot=autopilot,
            cruise_speed_m_s=speed or DEFAULT_CRUISE_SPEED_M_S,
            hover_speed_m_s=speed or DEFAULT_HOVER_SPEED_M_S,
        )
    except ValueError as exc:
        raise MissionFileError(f"{source}: {exc}") from None
    from planner.mavlink.wire import PARAM_FIELDS, WireProblem, check_wire

    def where(p: WireProblem) -> str:
        if p.section == "items":
            return f"line {rows[p.index + 1][0]}: {PARAM_FIELDS[p.field]}"
        if p.section == "home":
            return f"line {rows[0][0]}: alt"
        return "items"

    check_wire(plan, source, where)
    return plan


# --------------------------------------------------------------------------- file I/O


def _reject_constant(name: str) -> float:
    raise ValueError(f"{name} is not valid JSON (use null for a missing value)")


def mission_text(plan: MissionPlan, path: str | os.PathLike[str]) -> str:
    """The text of `plan` as a .plan (QGC JSON) or .waypoints file, chosen by extension.

    Raises MissionFileError for an unknown extension or a plan the format cannot hold.
    """
    p = Path(path)
    ext = p.suffix.lower()
    if ext == ".plan":
        return json.dumps(plan_to_dict(plan), indent=4, allow_nan=False) + "\n"
    if ext == ".waypoints":
        try:
            return plan_to_waypoints_text(plan)
        except MissionFileError as exc:
            raise MissionFileError(f"{p}: {exc}") from None
    raise MissionFileError(f"{p}: unknown extension {ext or '(none)'!r}; "
                           "use .plan or .waypoints")


def save_mission(plan: MissionPlan, path: str | os.PathLike[str]) -> None:
    """Write `plan` atomically as .plan (QGC JSON) or .waypoints, chosen by extension.

    Raises MissionFileError for an unknown extension or a plan the format cannot hold.
    """
    p = Path(path)
    text = mission_text(plan, p)
    try:
        with atomic_write(p) as fh:
            fh.write(text)
    except OSError as exc:
        raise MissionFileError(f"{p}: cannot write: {exc.strerror or exc}") from None


class _LongInt(int):
    """An integer longer than Python parses (4300 digits): a stand-in beyond the double
    range that remembers its length, so `_numbers_beyond_double` names its field."""

    digits: int


def _json_int(text: str) -> int:
    """json.loads hook: Python refuses integers of more than 4300 digits with a message
    about sys.set_int_max_str_digits that names no field; those become `_LongInt`s."""
    if len(text) <= 4000:
        return int(text)
    v = _LongInt(-(10**400) if text.startswith("-") else 10**400)
    v.digits = len(text.lstrip("-"))
    return v


def load_mission(path: str | os.PathLike[str], *,
                 autopilot: Autopilot | None = None) -> MissionPlan:
    """Read a .plan or .waypoints file into a MissionPlan.

    `autopilot` overrides the file's firmware (a .waypoints file defaults to ArduPilot).
    Raises MissionFileError naming the file for unreadable, malformed or invalid input.
    """
    p = Path(path)
    ext = p.suffix.lower()
    if ext not in (".plan", ".waypoints"):
        raise MissionFileError(f"{p}: unknown extension {ext or '(none)'!r}; "
                               "use .plan or .waypoints")
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise MissionFileError(f"{p}: no such file") from None
    except UnicodeDecodeError:
        raise MissionFileError(f"{p}: not a UTF-8 text file") from None
    except OSError as exc:
        raise MissionFileError(f"{p}: cannot read: {exc.strerror or exc}") from None
    if ext == ".waypoints":
        return plan_from_waypoints_text(text, str(p), autopilot or "ardupilot")
    try:
        doc = json.loads(text, parse_constant=_reject_constant, parse_int=_json_int)
    except json.JSONDecodeError as exc:
        raise MissionFileError(
            f"{p}: not valid JSON: {exc.msg} (line {exc.lineno}, column {exc.colno})"
        ) from None
    except ValueError as exc:
        raise MissionFileError(f"{p}: {exc}") from None
    except RecursionError:
        raise MissionFileError(f"{p}: JSON nested too deeply to read (a .plan file is at "
                               "most a few levels deep)") from None
    return plan_from_dict(doc, str(p), autopilot)
