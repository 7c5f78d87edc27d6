"""Where a plan's own geofence and rally points change its flight, found before it flies.

PX4 enforces an uploaded geofence by default: GF_ACTION 2 switches to Hold at a breach
(navigator/geofence_params.c), so a mission whose path leaves its fence never ends (on
PX4 SIH it hovered at the fence until validate-mission gave up). A point is allowed
when it lies inside at least one inclusion shape, if there is any, and inside no
exclusion shape (`Geofence::isInsidePolygonOrCircle`); polygons are tested with PNPOLY
in degrees, as PX4 does. ArduCopter enforces a fence only with FENCE_ENABLE (off in its
defaults), the same rule otherwise.

The path checked is the one the mission flies: straight up from home, straight legs
from waypoint to waypoint and back home for the RTL, sampled every `step_m`.

Rally points move the RTL: both autopilots return to the closest of home and the rally
points (ArduCopter: AP_Rally::calc_best_rally_or_home_location with RALLY_INCL_HOME 1,
its copter default; PX4: RTL_TYPE 0, rtl_params.c), while the plan's timeline, the
JSBSim check and the report time the return to home (`rally_return`).
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from planner.geo import GeoPoint, enu_to_geodetic_array, geodetic_to_enu
from planner.mavlink.plan_file import GLOBAL_FRAMES, FencePolygon, MissionPlan

__all__ = ["allowed", "fence_breaches", "rally_return"]

_NAV_COMMANDS = frozenset({16, 21, 22})  # NAV_WAYPOINT, NAV_LAND, NAV_TAKEOFF
_RTL = 20


def _in_polygon(poly: FencePolygon, lat: float, lon: float) -> bool:
    inside = False
    verts = poly.vertices
    j = len(verts) - 1
    for i in range(len(verts)):
        (ai, oi), (aj, oj) = verts[i], verts[j]
        if (oi > lon) != (oj > lon) and lat < (aj - ai) * (lon - oi) / (oj - oi) + ai:
            inside = not inside
        j = i
    return inside


def _ground_m(a: GeoPoint, b: GeoPoint) -> float:
    """The horizontal distance (m) between two positions, altitudes ignored."""
    return float(np.linalg.norm(geodetic_to_enu(GeoPoint(a.lat_deg, a.lon_deg, 0.0),
                                                GeoPoint(b.lat_deg, b.lon_deg, 0.0))[:2]))


def allowed(plan: MissionPlan, lat: float, lon: float) -> bool:
    """True when (lat, lon) (deg) is inside the plan's geofence by PX4's rule."""
    had_inclusion = inside_inclusion = False
    for c in plan.fence_circles:
        inside = _ground_m(GeoPoint(lat, lon, 0.0), GeoPoint(c.lat_deg, c.lon_deg, 0.0)) \
            < c.radius_m
        if c.inclusion:
            had_inclusion = True
            inside_inclusion |= inside
        elif inside:
            return False
    for p in plan.fence_polygons:
        inside = _in_polygon(p, lat, lon)
        if p.inclusion:
            had_inclusion = True
            inside_inclusion |= inside
        elif inside:
            return False
    return inside_inclusion or not had_inclusion


def _route(plan: MissionPlan) -> list[tuple[str, GeoPoint]]:
    """The positions the mission flies through, named: home, each item, home again."""
    out = [("home", plan.home)]
    for i, item in enumerate(plan.items):
        if item.command in _NAV_COMMANDS and item.frame in GLOBAL_FRAMES and (item.x or item.y):
            out.append((f"item {i}", GeoPoint(item.x, item.y, plan.home.alt_amsl_m)))
        elif item.command == _RTL:
            out.append(("home (RTL)", plan.home))
    return out


def fence_breaches(plan: MissionPlan, step_m: float = 1.0) -> list[str]:
    """One line per leg of the plan's path that leaves its geofence (empty: none does,
    or the plan has no fence), naming the leg and the first point outside."""
    if not (plan.fence_circles or plan.fence_polygons):
        return []
    out: list[str] = []
    route = _route(plan)
    for (a_name, a), (b_name, b) in itertools.pairwise(route):
        end = geodetic_to_enu(b, a)
        n = max(1, math.ceil(float(np.linalg.norm(end[:2])) / step_m))
        pts = enu_to_geodetic_array(np.outer(np.linspace(0.0, 1.0, n + 1), end), a)
        for k, (lat, lon) in enumerate(pts[:, :2]):
            if not allowed(plan, float(lat), float(lon)):
                gone_m = k * float(np.linalg.norm(end[:2])) / n
                where = a_name if k == 0 else f"{gone_m:.0f} m after {a_name} towards {b_name}"
                out.append(f"the path {a_name} -> {b_name} leaves the geofence at {where} "
                           f"({lat:.7f}, {lon:.7f})")
                break
    return out


def rally_return(plan: MissionPlan) -> str | None:
    """A sentence when the mission's RTL would end at a rally point, not home: the closest
    of home and the rally points seen from where the RTL starts (the last positioned item
    before it). None without rally points, without an RTL, or when home is the closest."""
    if not plan.rally_points:
        return None
    route = _route(plan)
    rtl = next((k for k, (name, _) in enumerate(route) if name == "home (RTL)"), None)
    if rtl is None:
        return None
    from_name, here = route[rtl - 1]
    home_m = _ground_m(plan.home, here)
    k, rally_m = min(enumerate(_ground_m(p, here) for p in plan.rally_points),
                     key=lambda kv: kv[1])
    if rally_m >= home_m:
        return None
    return (f"the RTL from {from_name} goes to rally point {k + 1} ({rally_m:.0f} m away), "
            f"not home ({home_m:.0f} m): the autopilot returns to the closest of home and "
            "its rally points (ArduCopter RALLY_INCL_HOME 1, PX4 RTL_TYPE 0), while the "
            "plan times the return and the landing at home; move the rally point, or expect "
            "the mission to end there")
