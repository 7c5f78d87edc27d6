"""planner.mavlink.fence: where a plan's own path leaves its geofence (PX4's rule), with
hand-placed shapes around PX4 SIH's default home."""

from __future__ import annotations

import re
from dataclasses import replace

import pytest

from planner.geo import GeoPoint, enu_to_geodetic
from planner.mavlink.fence import allowed, fence_breaches, rally_return
from planner.mavlink.plan_file import (
    FenceCircle,
    FencePolygon,
    MissionPlan,
    Waypoint,
    build_mission,
)

HOME = GeoPoint(45.467116, -73.757837, 32.34)


def _at(east_m: float, north_m: float) -> GeoPoint:
    return enu_to_geodetic((east_m, north_m, 0.0), HOME)


def _plan(*points: tuple[float, float]) -> MissionPlan:
    wps = [Waypoint(p.lat_deg, p.lon_deg, 30.0, 2.0) for p in (_at(*xy) for xy in points)]
    return build_mission(HOME, 30.0, 8.0, wps, autopilot="px4")


def _box(west: float, south: float, east: float, north: float,
         inclusion: bool) -> FencePolygon:
    corners = [_at(west, south), _at(east, south), _at(east, north), _at(west, north)]
    return FencePolygon(tuple((c.lat_deg, c.lon_deg) for c in corners), inclusion)


def _metres(message: str) -> float:
    m = re.search(r"at (\d+) m after", message)
    assert m is not None, message
    return float(m.group(1))


def test_no_fence_no_breach() -> None:
    assert fence_breaches(_plan((0.0, 500.0))) == []


def test_a_leg_beyond_an_inclusion_circle_is_named_where_it_leaves() -> None:
    plan = replace(_plan((0.0, 150.0)),
                   fence_circles=(FenceCircle(HOME.lat_deg, HOME.lon_deg, 100.0, True),))
    (first, back) = fence_breaches(plan, step_m=1.0)
    # in steps of 1 m from home: the first point out is 100 m out (within a step)
    assert first.startswith("the path item 0 -> item 2 leaves the geofence at ")
    assert _metres(first) == pytest.approx(100.0, abs=1.5)
    assert back.startswith("the path item 2 -> home (RTL) leaves the geofence at item 2")
    inside = replace(plan, fence_circles=(FenceCircle(HOME.lat_deg, HOME.lon_deg, 151.0),))
    assert fence_breaches(inside) == []


def test_inclusions_are_a_union_and_exclusions_always_win() -> None:
    plan = _plan((0.0, 150.0))
    two = replace(plan, fence_polygons=(_box(-10, -10, 10, 80, True),
                                        _box(-10, 70, 10, 160, True)))
    assert fence_breaches(two) == []
    hole = replace(two, fence_circles=(FenceCircle(_at(0, 120).lat_deg, _at(0, 120).lon_deg,
                                                   5.0, False),))
    msgs = fence_breaches(hole, step_m=1.0)
    assert len(msgs) == 2 and "after item 0 towards item 2" in msgs[0]
    assert _metres(msgs[0]) == pytest.approx(115.0, abs=1.5)  # the hole's edge, 120 - 5 m
    assert _metres(msgs[1]) == pytest.approx(150.0 - 125.0, abs=1.5)  # and on the way back
    # a point beside the path is allowed; inside the exclusion it is not
    assert allowed(hole, _at(5.0, 50.0).lat_deg, _at(5.0, 50.0).lon_deg)
    assert not allowed(hole, _at(0.0, 121.0).lat_deg, _at(0.0, 121.0).lon_deg)
    assert not allowed(hole, _at(30.0, 50.0).lat_deg, _at(30.0, 50.0).lon_deg)


@pytest.mark.parametrize("inclusion", [True, False])
def test_an_exclusion_off_the_path_or_an_inclusion_around_it_passes(inclusion: bool) -> None:
    box = _box(-200, -200, 200, 200, True) if inclusion else _box(50, 50, 80, 80, False)
    plan = replace(_plan((0.0, 150.0), (-100.0, 0.0)),
                   fence_polygons=(box,))
    assert fence_breaches(plan) == []


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_a_rally_point_closer_than_home_takes_the_rtl(autopilot: str) -> None:
    """The last user is 100 m east: a rally point 10 m from it is where the RTL goes (the
    closest of home and the rally points), one 150 m west of home is not, and a plan
    without rally points or without an RTL says nothing."""
    wps = [Waypoint(p.lat_deg, p.lon_deg, 30.0, 2.0)
           for p in (_at(0.0, 60.0), _at(100.0, 0.0))]
    plan = build_mission(HOME, 30.0, 8.0, wps, autopilot=autopilot)
    assert rally_return(plan) is None
    near = replace(plan, rally_points=(_at(-150.0, 0.0), _at(100.0, 10.0)))
    text = rally_return(near)
    assert text is not None
    assert "rally point 2 (10 m away), not home (100 m)" in text
    assert rally_return(replace(plan, rally_points=(_at(-150.0, 0.0),))) is None
    no_rtl = replace(near, items=tuple(i for i in near.items if i.command != 20))
    assert rally_return(no_rtl) is None
