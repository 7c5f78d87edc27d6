"""Tests of the mission model, mission building and the .plan / .waypoints formats."""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink import mavutil

from planner.errors import MissionFileError
from planner.geo import GeoPoint
from planner.mavlink import (
    FenceCircle,
    FencePolygon,
    MissionItem,
    MissionPlan,
    Waypoint,
    build_mission,
    check_plan_dict,
    from_mavlink_items,
    load_mission,
    plan_from_dict,
    plan_to_dict,
    plan_to_waypoints_text,
    save_mission,
    to_mavlink_items,
)

mav = mavutil.mavlink
HOME = GeoPoint(47.397742, 8.545594, 488.0)
WAYPOINTS = [Waypoint(47.3980, 8.5460, 30.0, 10.0), Waypoint(47.3990, 8.5470, 40.0, 0.0)]


def example_plan(autopilot: str = "ardupilot", end: str = "rtl") -> MissionPlan:
    return build_mission(HOME, 20.0, 5.0, WAYPOINTS, end=end, autopilot=autopilot)  # type: ignore[arg-type]


# --------------------------------------------------------------------------- building


def test_build_mission_items_hand_checked() -> None:
    plan = example_plan()
    cmds = [it.command for it in plan.items]
    assert cmds == [22, 178, 16, 16, 20]
    takeoff, speed, wp1, wp2, rtl = plan.items
    assert takeoff.frame == 3 and takeoff.z == 20.0
    assert speed.frame == 2 and speed.params == (1.0, 5.0, -1.0, 0.0)
    assert wp1.frame == 3 and wp1.params[0] == 10.0
    assert (wp1.x, wp1.y, wp1.z) == (47.3980, 8.5460, 30.0)
    assert wp2.params[0] == 0.0
    assert rtl.command == mav.MAV_CMD_NAV_RETURN_TO_LAUNCH
    assert plan.cruise_speed_m_s == plan.hover_speed_m_s == 5.0


def test_build_mission_land_and_px4_yaw() -> None:
    plan = example_plan("px4", "land")
    land = plan.items[-1]
    assert land.command == mav.MAV_CMD_NAV_LAND and land.frame == 3
    assert (land.x, land.y, land.z) == (47.3990, 8.5470, 0.0)
    assert math.isnan(plan.items[2].params[3])  # PX4: NaN yaw = keep yaw mode
    assert example_plan("ardupilot").items[2].params[3] == 0.0


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"takeoff_alt_m": 0.0}, "takeoff_alt_m"),
        ({"speed_m_s": -1.0}, "speed_m_s"),
        ({"end": "loiter"}, "end"),
        ({"autopilot": "inav"}, "autopilot"),
    ],
)
def test_build_mission_rejects_bad_arguments(kwargs: dict[str, Any], field: str) -> None:
    args: dict[str, Any] = {"home": HOME, "takeoff_alt_m": 20.0, "speed_m_s": 5.0,
                            "waypoints": WAYPOINTS}
    args.update(kwargs)
    with pytest.raises(ValueError, match=field):
        build_mission(**args)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"x": 91.0}, "latitude"),
        ({"y": -181.0}, "longitude"),
        ({"params": (0.0, 0.0, 0.0)}, "params"),
        ({"command": 70000}, "command"),
        ({"frame": 2, "x": math.nan}, "finite"),
    ],
)
def test_mission_item_rejects_unencodable_values(kwargs: dict[str, Any], field: str) -> None:
    args: dict[str, Any] = {"command": 16, "frame": 3, "params": (0.0, 0.0, 0.0, 0.0),
                            "x": 47.0, "y": 8.0, "z": 10.0}
    args.update(kwargs)
    with pytest.raises(ValueError, match=field):
        MissionItem(**args)


def test_nan_params_compare_equal() -> None:
    a = MissionItem(16, 3, (0.0, 0.0, 0.0, math.nan), 47.0, 8.0, 10.0)
    b = MissionItem(16, 3, (0.0, 0.0, 0.0, float("nan")), 47.0, 8.0, 10.0)
    assert a == b and hash(a) == hash(b)
    assert a != MissionItem(16, 3, (0.0, 0.0, 0.0, 0.0), 47.0, 8.0, 10.0)


# --------------------------------------------------------------------------- dialects


def test_ardupilot_wire_has_home_at_seq0() -> None:
    wire = to_mavlink_items(example_plan("ardupilot"))
    assert [w.seq for w in wire] == list(range(6))
    home = wire[0]
    assert home.command == mav.MAV_CMD_NAV_WAYPOINT and home.frame == mav.MAV_FRAME_GLOBAL
    assert (home.x, home.y, home.z) == (473977420, 85455940, 488.0)
    assert wire[1].command == mav.MAV_CMD_NAV_TAKEOFF
    assert wire[3].x == 473980000 and wire[3].y == 85460000


def test_px4_wire_starts_with_first_item() -> None:
    wire = to_mavlink_items(example_plan("px4"))
    assert len(wire) == 5 and wire[0].command == mav.MAV_CMD_NAV_TAKEOFF


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
def test_do_jump_target_follows_dialect(autopilot: str) -> None:
    base = example_plan(autopilot)
    jump = MissionItem(mav.MAV_CMD_DO_JUMP, 2, (3.0, 2.0, 0.0, 0.0), 0.0, 0.0, 0.0)
    plan = MissionPlan(base.home, (*base.items, jump), base.autopilot, 5.0, 5.0)
    wire = to_mavlink_items(plan)
    target_seq = int(wire[-1].param1)
    assert wire[target_seq].command == plan.items[2].command
    assert wire[target_seq].x == round(plan.items[2].x * 1e7)
    back = from_mavlink_items(wire, plan.autopilot, home=plan.home)
    assert back.items == plan.items


def test_from_mavlink_items_round_trip_ardupilot() -> None:
    plan = example_plan("ardupilot")
    back = from_mavlink_items(to_mavlink_items(plan), "ardupilot")
    assert back.home == GeoPoint(47.397742, 8.545594, 488.0)
    assert len(back.items) == len(plan.items)
    for a, b in zip(back.items, plan.items, strict=True):
        assert a.command == b.command and a.frame == b.frame
        assert a.x == pytest.approx(b.x, abs=1e-7) and a.y == pytest.approx(b.y, abs=1e-7)


# --------------------------------------------------------------------------- files


@pytest.mark.parametrize("ext", [".plan", ".waypoints"])
@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
def test_save_load_round_trip(tmp_path: Path, ext: str, autopilot: str) -> None:
    plan = example_plan(autopilot)
    path = tmp_path / f"m{ext}"
    save_mission(plan, path)
    back = load_mission(path, autopilot=autopilot)  # type: ignore[arg-type]
    assert back.items == plan.items
    assert back.home == plan.home
    assert back.autopilot == autopilot


def test_plan_file_structure_matches_qgc_layout(tmp_path: Path) -> None:
    path = tmp_path / "m.plan"
    save_mission(example_plan("ardupilot"), path)
    doc = json.loads(path.read_text())
    assert check_plan_dict(doc) == []
    assert doc["fileType"] == "Plan" and doc["version"] == 1
    assert isinstance(doc["groundStation"], str)
    m = doc["mission"]
    assert (m["version"], m["firmwareType"], m["vehicleType"]) == (2, 3, 2)
    assert m["plannedHomePosition"] == [47.397742, 8.545594, 488.0]
    assert [it["doJumpId"] for it in m["items"]] == [1, 2, 3, 4, 5]
    assert all(it["type"] == "SimpleItem" and len(it["params"]) == 7 for it in m["items"])
    takeoff, speed = m["items"][0], m["items"][1]
    assert takeoff["AltitudeMode"] == 1 and takeoff["Altitude"] == 20.0
    assert takeoff["AMSLAltAboveTerrain"] is None
    assert not {"AltitudeMode", "Altitude", "AMSLAltAboveTerrain"} & speed.keys()
    assert doc["geoFence"] == {"version": 2, "circles": [], "polygons": []}
    assert doc["rallyPoints"] == {"version": 2, "points": []}


def test_plan_file_keeps_full_precision(tmp_path: Path) -> None:
    lat = 47.39774212345678
    plan = build_mission(HOME, 20.0, 5.0, [Waypoint(lat, 8.5455941234567, 30.0)])
    path = tmp_path / "m.plan"
    save_mission(plan, path)
    assert load_mission(path).items[2].x == lat
    wpath = tmp_path / "m.waypoints"
    save_mission(plan, wpath)
    assert load_mission(wpath).items[2].x == lat


def test_fence_and_rally_round_trip(tmp_path: Path) -> None:
    base = example_plan()
    plan = MissionPlan(
        base.home, base.items, "ardupilot", 15.0, 5.0,
        fence_circles=(FenceCircle(47.3977, 8.5456, 300.0, True),),
        fence_polygons=(FencePolygon(((47.39, 8.54), (47.40, 8.54), (47.40, 8.55)), False),),
        rally_points=(GeoPoint(47.398, 8.544, 538.0),),
    )
    path = tmp_path / "f.plan"
    save_mission(plan, path)
    doc = json.loads(path.read_text())
    assert doc["rallyPoints"]["points"] == [[47.398, 8.544, 50.0]]  # metres above home
    back = load_mission(path)
    assert back.fence_circles == plan.fence_circles
    assert back.fence_polygons == plan.fence_polygons
    assert back.rally_points[0].alt_amsl_m == pytest.approx(538.0)
    with pytest.raises(MissionFileError, match="cannot hold geofence"):
        save_mission(plan, tmp_path / "f.waypoints")


def test_reads_qgc_style_plan_with_nulls_and_jump_ids() -> None:
    """A document laid out as QGroundControl writes it (null params, own doJumpIds)."""
    doc = {
        "fileType": "Plan", "version": 1, "groundStation": "QGroundControl",
        "mission": {
            "version": 2, "firmwareType": 12, "vehicleType": 2, "cruiseSpeed": 15,
            "hoverSpeed": 5, "globalPlanAltitudeMode": 1,
            "plannedHomePosition": [47.39, 8.54, 488],
            "items": [
                {"AMSLAltAboveTerrain": None, "Altitude": 50, "AltitudeMode": 1,
                 "autoContinue": True, "command": 22, "doJumpId": 7, "frame": 3,
                 "params": [15, 0, 0, None, 47.391, 8.541, 50], "type": "SimpleItem"},
                {"autoContinue": True, "command": 177, "doJumpId": 8, "frame": 2,
                 "params": [7, 3, 0, 0, 0, 0, 0], "type": "SimpleItem"},
            ],
        },
        "geoFence": {"version": 2, "circles": [], "polygons": []},
        "rallyPoints": {"version": 2, "points": []},
    }
    plan = plan_from_dict(doc)
    assert plan.autopilot == "px4"
    assert math.isnan(plan.items[0].params[3])
    assert plan.items[1].params[0] == 1.0  # doJumpId 7 is the first item
    # Version-1 fence / rally sections are ignored, as QGroundControl does.
    old = copy.deepcopy(doc)
    old["geoFence"] = {"version": 1, "polygon": "whatever"}
    old["rallyPoints"] = {"version": 1}
    assert check_plan_dict(old) == []


def _good_doc() -> dict[str, Any]:
    return plan_to_dict(example_plan())


def _mutate(path: str, value: Any) -> dict[str, Any]:
    """A copy of the good document with `path` (dot/index notation) set or deleted."""
    doc = _good_doc()
    parts = path.replace("]", "").replace("[", ".").split(".")
    target: Any = doc
    for part in parts[:-1]:
        target = target[int(part)] if isinstance(target, list) else target[part]
    last = parts[-1]
    key: Any = int(last) if isinstance(target, list) else last
    if value is _DELETE:
        del target[key]
    else:
        target[key] = value
    return doc


_DELETE = object()

BROKEN_DOCS = [
    ("fileType", "Mission", "fileType"),
    ("version", 2, "version"),
    ("groundStation", _DELETE, "groundStation"),
    ("mission", _DELETE, "mission: missing"),
    ("geoFence", _DELETE, "geoFence: missing"),
    ("rallyPoints", _DELETE, "rallyPoints: missing"),
    ("mission.firmwareType", 8, "mission.firmwareType"),
    ("mission.firmwareType", _DELETE, "mission.firmwareType"),
    ("mission.version", 3, "mission.version"),
    ("mission.cruiseSpeed", "fast", "mission.cruiseSpeed"),
    ("mission.plannedHomePosition", [47.0, 8.0], "mission.plannedHomePosition"),
    ("mission.plannedHomePosition", [47.0, "x", 3.0], "mission.plannedHomePosition"),
    ("mission.items", {}, "mission.items"),
    ("mission.items[0]", 5, "mission.items[0]"),
    ("mission.items[0].type", "ComplexItem", "mission.items[0].type"),
    ("mission.items[0].type", "Waypoint", "mission.items[0].type"),
    ("mission.items[0].command", _DELETE, "mission.items[0].command"),
    ("mission.items[0].command", 16.5, "mission.items[0].command"),
    ("mission.items[0].frame", "3", "mission.items[0].frame"),
    ("mission.items[0].autoContinue", 1, "mission.items[0].autoContinue"),
    ("mission.items[0].params", [0, 0, 0, 0, 47, 8], "mission.items[0].params"),
    ("mission.items[0].params[2]", "0", "mission.items[0].params[2]"),
    ("mission.items[0].params[4]", 95.0, "mission.items[0].params[4]"),
    ("mission.items[1].params[4]", None, "mission.items[1].params"),
    ("mission.items[0].Altitude", _DELETE, "mission.items[0].Altitude"),
    ("mission.items[0].doJumpId", "one", "mission.items[0].doJumpId"),
    ("geoFence.version", 3, "geoFence.version"),
    ("geoFence.circles", _DELETE, "geoFence.circles"),
    ("geoFence.circles", [{"circle": {"center": [1.0], "radius": 5}, "inclusion": True}],
     "geoFence.circles[0].circle.center"),
    ("geoFence.circles", [{"circle": {"center": [1.0, 2.0], "radius": 5}}],
     "geoFence.circles[0].inclusion"),
    ("geoFence.polygons", [{"version": 1, "inclusion": True, "polygon": [[1, 2], [3, 4]]}],
     "geoFence.polygons[0].polygon"),
    ("geoFence.polygons", [{"inclusion": True, "polygon": [[1, 2], [3, 4], [5, 6]]}],
     "geoFence.polygons[0].version"),
    ("rallyPoints.points", [[47.0, 8.0]], "rallyPoints.points[0]"),
    ("rallyPoints.version", 3, "rallyPoints.version"),
]


@pytest.mark.parametrize(("path", "value", "expected"), BROKEN_DOCS,
                         ids=[f"{p}={v!r}"[:60] for p, v, _ in BROKEN_DOCS])
def test_broken_plan_is_rejected_naming_the_field(
    tmp_path: Path, path: str, value: Any, expected: str
) -> None:
    doc = _mutate(path, value)
    problems = check_plan_dict(doc)
    assert any(p.startswith(expected) for p in problems), problems
    f = tmp_path / "broken.plan"
    f.write_text(json.dumps(doc))
    with pytest.raises(MissionFileError) as err:
        load_mission(f)
    lines = str(err.value).splitlines()
    assert all(line.startswith(str(f)) for line in lines)
    assert any(expected in line for line in lines)


def test_every_problem_gets_its_own_line(tmp_path: Path) -> None:
    doc = _mutate("fileType", "X")
    doc["mission"]["items"][0]["frame"] = "3"
    assert len(check_plan_dict(doc)) == 2


BROKEN_FILES = [
    ("m.plan", "{not json", "not valid JSON"),
    ("m.plan", '{"a": NaN}', "NaN is not valid JSON"),
    ("m.plan", "[1, 2]", "document: must be a JSON object"),
    ("m.plan", b"\xff\xfe\x00", "not a UTF-8"),
    ("m.txt", "QGC WPL 110\n", "unknown extension"),
    ("m.waypoints", "", "expected header"),
    ("m.waypoints", "QGC WPL 120\n", "QGC WPL 120"),
    ("m.waypoints", "QGC WPL 110\n", "no home line"),
    ("m.waypoints", "QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t47\t8\t488\n", "12 tab-separated"),
    ("m.waypoints", "QGC WPL 110\n0\t1\t0\tx\t0\t0\t0\t0\t47\t8\t488\t1\n", "integers"),
    ("m.waypoints", "QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\tz\t47\t8\t488\t1\n", "numbers"),
    ("m.waypoints", "QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t47\t8\t488\t7\n", "autocontinue"),
    ("m.waypoints", "QGC WPL 110\n2\t1\t0\t16\t0\t0\t0\t0\t47\t8\t488\t1\n", "index must be 0"),
    ("m.waypoints", "QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t97\t8\t488\t1\n", "latitude"),
]


@pytest.mark.parametrize(("name", "content", "expected"), BROKEN_FILES,
                         ids=[f"{n}:{e}" for n, _, e in BROKEN_FILES])
def test_broken_files_raise_mission_file_error(
    tmp_path: Path, name: str, content: str | bytes, expected: str
) -> None:
    f = tmp_path / name
    if isinstance(content, bytes):
        f.write_bytes(content)
    else:
        f.write_text(content)
    with pytest.raises(MissionFileError, match=expected) as err:
        load_mission(f)
    assert str(f) in str(err.value)


def test_missing_file_and_unknown_save_extension(tmp_path: Path) -> None:
    with pytest.raises(MissionFileError, match="no such file"):
        load_mission(tmp_path / "absent.plan")
    with pytest.raises(MissionFileError, match="unknown extension"):
        save_mission(example_plan(), tmp_path / "m.json")
    assert not list(tmp_path.iterdir())


def test_waypoints_accepts_mission_planner_spacing(tmp_path: Path) -> None:
    text = (
        "QGC WPL 110\r\n"
        "0\t1\t0\t16\t0.000000\t0.000000\t0.000000\t0.000000\t-35.363262\t149.165237\t584.0\t1\r\n"
        "1 0 3 22 0 0 0 0 -35.36 149.16 20 1\r\n"
    )
    f = tmp_path / "mp.waypoints"
    f.write_text(text)
    plan = load_mission(f)
    assert plan.home == GeoPoint(-35.363262, 149.165237, 584.0)
    assert plan.items[0].command == 22 and plan.items[0].z == 20.0


# --------------------------------------------------------------------------- hypothesis

_lat = st.floats(-90, 90, allow_nan=False)
_lon = st.floats(-180, 180, allow_nan=False)
_param = st.one_of(st.floats(-1e6, 1e6, allow_nan=False), st.just(math.nan))
_alt = st.floats(-500, 10_000, allow_nan=False)


@st.composite
def _items(draw: st.DrawFn) -> MissionItem:
    frame = draw(st.sampled_from([0, 2, 3, 5, 6, 10]))
    params = tuple(draw(_param) for _ in range(4))
    if frame == 2:
        x = float(draw(st.integers(-1000, 1000)))
        y = float(draw(st.integers(-1000, 1000)))
    else:
        x, y = draw(_lat), draw(_lon)
    command = draw(st.sampled_from([16, 17, 19, 20, 21, 22, 178, 183, 201]))
    return MissionItem(command, frame, params, x, y, draw(_alt), draw(st.booleans()))  # type: ignore[arg-type]


@st.composite
def _plans(draw: st.DrawFn) -> MissionPlan:
    home = GeoPoint(draw(_lat), draw(_lon), draw(_alt))
    items = tuple(draw(st.lists(_items(), min_size=0, max_size=12)))
    return MissionPlan(home, items, draw(st.sampled_from(["ardupilot", "px4"])),
                       draw(st.floats(0, 50)), draw(st.floats(0, 50)))


@settings(max_examples=60, suppress_health_check=[HealthCheck.function_scoped_fixture],
          deadline=None)
@given(plan=_plans())
def test_random_plans_round_trip_both_formats(tmp_path: Path, plan: MissionPlan) -> None:
    for ext in (".plan", ".waypoints"):
        path = tmp_path / f"r{ext}"
        save_mission(plan, path)
        back = load_mission(path, autopilot=plan.autopilot)
        # Files keep full double precision: items come back exactly equal.
        assert back.items == plan.items
        assert back.home == plan.home


@settings(max_examples=60, deadline=None)
@given(plan=_plans())
def test_random_plans_wire_round_trip_within_degE7(plan: MissionPlan) -> None:
    back = from_mavlink_items(to_mavlink_items(plan), plan.autopilot, home=plan.home)
    assert len(back.items) == len(plan.items)
    for a, b in zip(back.items, plan.items, strict=True):
        assert (a.command, a.frame, a.autocontinue) == (b.command, b.frame, b.autocontinue)
        tol = 0.5e-7 + 1e-12 if b.frame in (0, 3, 5, 6, 10) else 0.5
        assert abs(a.x - b.x) <= tol and abs(a.y - b.y) <= tol
        assert a.z == b.z and a == MissionItem(a.command, a.frame, b.params, a.x, a.y, b.z,
                                                b.autocontinue)


# --------------------------------------------------------------------------- wire range


def _doc_text(path: str, value: Any, raw: str | None = None) -> str:
    doc = _mutate(path, value)
    text = json.dumps(doc)
    return text.replace('"@RAW@"', raw) if raw is not None else text


WIRE_BROKEN = [
    # (document text, expected line after the file name)
    (_doc_text("mission.items[2].params[6]", 1e308),
     "mission.items[2].params[6] (z (param7)): 1e+308 is outside the float32 range"),
    (_doc_text("mission.items[2].params[0]", 3.5e38),
     "mission.items[2].params[0] (param1): 3.5e+38 is outside the float32 range"),
    (_doc_text("mission.items[1].params[1]", "@RAW@", "1e400"),
     "mission.items[1].params[1] (param2): inf is not finite"),
    (_doc_text("mission.items[1].params[1]", "@RAW@", "1" + "0" * 400),
     "mission.items[1].params[1]: a 401-digit number is too large"),
    (_doc_text("mission.plannedHomePosition[2]", 1e39),
     "mission.plannedHomePosition[2]: 1e+39 is outside the float32 range"),
    (_doc_text("mission.items[0].frame", [3]), "mission.items[0].frame: must be a number"),
    (_doc_text("mission.items[0].params[0]", "@RAW@", "[" * 100_000 + "]" * 100_000),
     "JSON nested too deeply"),
]


@pytest.mark.parametrize(("text", "expected"), WIRE_BROKEN,
                         ids=[e[:40] for _, e in WIRE_BROKEN])
def test_values_the_wire_cannot_carry_are_refused_naming_file_item_field(
    tmp_path: Path, text: str, expected: str
) -> None:
    f = tmp_path / "w.plan"
    f.write_text(text)
    with pytest.raises(MissionFileError) as err:
        load_mission(f)
    assert f"{f}: {expected}" in str(err.value)


def test_fence_and_rally_values_are_checked(tmp_path: Path) -> None:
    plan = MissionPlan(example_plan().home, example_plan().items, "ardupilot",
                       fence_circles=(FenceCircle(47.3977, 8.5456, 300.0, True),),
                       rally_points=(GeoPoint(47.398, 8.544, 538.0),))
    doc = plan_to_dict(plan)
    doc["geoFence"]["circles"][0]["circle"]["center"] = [95.0, 8.0]
    doc["rallyPoints"]["points"][0][2] = 1e39
    f = tmp_path / "f.plan"
    problems = check_plan_dict(doc)
    where = "geoFence.circles[0].circle.center[0]: latitude 95.0"
    assert any(p.startswith(where) for p in problems)
    doc["geoFence"]["circles"][0]["circle"]["center"] = [47.0, 8.0]
    f.write_text(json.dumps(doc))
    with pytest.raises(MissionFileError, match=r"rallyPoints.points\[0\]\[2\]: 1e\+39 is outside"):
        load_mission(f)
    doc["rallyPoints"]["points"][0][2] = 50.0
    doc["geoFence"]["circles"][0]["circle"]["radius"] = float("inf")
    assert any("circle.radius: must be a positive number" in p for p in check_plan_dict(doc))


def test_do_jump_without_target_is_a_problem() -> None:
    doc = _good_doc()
    doc["mission"]["items"].append({"autoContinue": True, "command": 177, "doJumpId": 9,
                                    "frame": 2, "params": [None, 1, 0, 0, 0, 0, 0],
                                    "type": "SimpleItem"})
    assert any("DO_JUMP needs its target" in p for p in check_plan_dict(doc))


def test_waypoints_out_of_float32_names_the_line(tmp_path: Path) -> None:
    lines = plan_to_waypoints_text(example_plan()).splitlines()
    fields = lines[4].split("\t")
    fields[10] = "1e39"
    lines[4] = "\t".join(fields)
    f = tmp_path / "w.waypoints"
    f.write_text("\n".join(lines) + "\n")
    with pytest.raises(MissionFileError, match=rf"{f}: line 5: z \(param7\): 1e\+39 is outside"):
        load_mission(f)


@pytest.mark.parametrize("broken", ["abc", "", "1e999"])
def test_one_bad_waypoints_line_is_one_error(tmp_path: Path, broken: str) -> None:
    # the lines after a bad one kept their indices; they were reported as out of order
    # too, one false error each (issue 26)
    lines = plan_to_waypoints_text(example_plan()).splitlines()
    fields = lines[3].split("\t")
    if broken == "abc":
        fields[3] = "abc"  # the command
    elif broken == "":
        fields = fields[:5]  # a line cut short
    else:
        fields[8] = broken  # the latitude
    lines[3] = "\t".join(fields)
    f = tmp_path / "w.waypoints"
    f.write_text("\n".join(lines) + "\n")
    with pytest.raises(MissionFileError) as err:
        load_mission(f)
    problems = str(err.value).splitlines()
    assert len(problems) == 1 and problems[0].startswith(f"{f}: line 4: ")


def test_an_integer_too_long_for_python_names_its_field(tmp_path: Path) -> None:
    # 5000 digits: json.loads refused it with "use sys.set_int_max_str_digits()" and no field
    doc = _good_doc()
    doc["mission"]["items"][0]["params"][0] = 12345
    f = tmp_path / "huge.plan"
    f.write_text(json.dumps(doc).replace("12345", "1" * 5000, 1))
    with pytest.raises(MissionFileError) as err:
        load_mission(f)
    assert "mission.items[0].params[0]: a 5000-digit number is too large" in str(err.value)
    assert "set_int_max_str_digits" not in str(err.value)
