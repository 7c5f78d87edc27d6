"""The mission on a map: GeoJSON (RFC 7946) and KML 2.2, and plan-mission --kml/--geojson.

Positions are checked against hand-computed degrees: a metre north is 1 / M degrees of
latitude, M = 111 132.954 - 559.822 cos 2phi + 1.175 cos 4phi m per degree, and a metre
east 1 / P degrees of longitude, P = 111 412.84 cos phi - 93.5 cos 3phi + 0.118 cos 5phi
(WGS-84 series), independent of pymap3d.
"""

from __future__ import annotations

import dataclasses
import json
import math
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any
from xml.dom import minidom

import jsonschema
import numpy as np
import pytest

from planner.cli.plan import main
from planner.geo import GeoPoint, enu_to_geodetic, enu_to_geodetic_array
from planner.mapfiles import KML_NS, geojson_dict, geojson_text, kml_text, mission_map
from planner.pipeline import PlannedMission, plan
from planner.scenario import load_scenario

LAT0, LON0, ALT0 = 45.0, 7.0, 100.0
H = 50.0
SCENARIO = f"""\
origin: {{lat_deg: {LAT0}, lon_deg: {LON0}, alt_amsl_m: {ALT0}}}
uav: {{altitude_m: {H}, speed_m_s: 10, profile: arducopter}}
planner: {{algorithm: exact, seed: 1}}
users:
  - {{id: north, kind: ground, enu_m: [0, 100, 0], data_mbit: 5, endurance_s: 200}}
  - {{id: east, kind: ground, enu_m: [150, 0, 0], data_mbit: 5, endurance_s: 200}}
  - {{id: drone, kind: aerial, enu_m: [-60, -40, 55], data_mbit: 5, endurance_s: 200}}
  - {{id: far, kind: ground, enu_m: [-300, -300, 0], data_mbit: 5, endurance_s: 5}}
"""
K = f"{{{KML_NS}}}"


def _metres_per_deg_lat(phi_deg: float) -> float:
    phi = math.radians(phi_deg)
    return 111_132.954 - 559.822 * math.cos(2 * phi) + 1.175 * math.cos(4 * phi)


def _metres_per_deg_lon(phi_deg: float) -> float:
    phi = math.radians(phi_deg)
    return 111_412.84 * math.cos(phi) - 93.5 * math.cos(3 * phi) + 0.118 * math.cos(5 * phi)


def _write(tmp: Path, text: str, name: str = "users.yaml") -> Path:
    path = tmp / name
    path.write_text(text, encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def planned(tmp_path_factory: pytest.TempPathFactory) -> PlannedMission:
    return plan(load_scenario(_write(tmp_path_factory.mktemp("map"), SCENARIO)))


def _features(doc: dict[str, Any], role: str) -> list[dict[str, Any]]:
    return [f for f in doc["features"] if f["properties"]["role"] == role]


def _by_id(doc: dict[str, Any], role: str) -> dict[str, dict[str, Any]]:
    return {f["properties"]["id"]: f for f in _features(doc, role)}


def test_the_served_and_unserved_users_of_the_fixture(planned: PlannedMission) -> None:
    # what the other tests rely on: three served (in some order), "far" not
    assert {v.id for v in planned.visits} == {"north", "east", "drone"}
    assert all(v.satisfied for v in planned.visits)


def test_a_user_100_m_north_and_150_m_east_in_degrees(planned: PlannedMission) -> None:
    doc = geojson_dict(mission_map(planned))
    north = _by_id(doc, "user")["north"]["geometry"]["coordinates"]
    assert north[1] == pytest.approx(LAT0 + 100 / 111_132, abs=1e-6)
    assert north[1] == pytest.approx(LAT0 + 100 / _metres_per_deg_lat(LAT0), abs=1e-7)
    assert north[0] == pytest.approx(LON0, abs=1e-12)  # longitude unchanged
    assert north[2] == pytest.approx(ALT0, abs=0.01)  # on the ground: the origin's altitude
    east = _by_id(doc, "user")["east"]["geometry"]["coordinates"]
    assert east[0] == pytest.approx(LON0 + 150 / _metres_per_deg_lon(LAT0), abs=1e-7)
    assert east[1] == pytest.approx(LAT0, abs=1e-6)
    # hover points: above the ground users at H, the heights in the properties
    hover = _by_id(doc, "hover")["north"]
    assert hover["geometry"]["coordinates"][:2] == pytest.approx(north[:2], abs=1e-7)
    assert hover["geometry"]["coordinates"][2] == pytest.approx(ALT0 + H, abs=0.01)
    assert hover["properties"]["height_m"] == H
    assert _by_id(doc, "user")["drone"]["properties"]["height_m"] == 55.0


def test_the_route_is_flown_in_service_order_and_returns_home(
        planned: PlannedMission) -> None:
    doc = geojson_dict(mission_map(planned))
    (route,) = _features(doc, "route")
    coords = route["geometry"]["coordinates"]
    hovers = _by_id(doc, "hover")
    order = [v.id for v in planned.visits]
    home = [LON0, LAT0, ALT0]
    above = [LON0, LAT0, ALT0 + H]
    # take off, climb to H, each hover point in order, back above home (RTL at H: the
    # arducopter profile's RTL_ALT is 15 m), land
    expected = [home, above, *(hovers[i]["geometry"]["coordinates"] for i in order),
                above, home]
    assert len(coords) == len(expected)
    for got, want in zip(coords, expected, strict=True):
        assert got == pytest.approx(want, abs=1e-8)
    assert [hovers[i]["properties"]["order"] for i in order] == [1, 2, 3]
    assert route["properties"]["order"] == order
    # each served user's link runs from its hover point to it
    users = _by_id(doc, "user")
    for uid, link in _by_id(doc, "link").items():
        assert link["geometry"]["coordinates"] == [hovers[uid]["geometry"]["coordinates"],
                                                   users[uid]["geometry"]["coordinates"]]
    assert set(_by_id(doc, "link")) == set(order)
    assert users["far"]["properties"]["served"] is False
    assert users["far"]["properties"]["order"] is None
    assert all(users[i]["properties"]["served"] for i in order)


def test_hover_properties_are_the_plan(planned: PlannedMission) -> None:
    doc = geojson_dict(mission_map(planned))
    hovers = _by_id(doc, "hover")
    for v in planned.visits:
        p = hovers[v.id]["properties"]
        assert p["arrive_s"] == pytest.approx(v.arrive_s, abs=1e-3)
        assert p["hold_s"] == pytest.approx(planned.problem.service_s[v.index], abs=1e-3)
        assert p["service_s"] == pytest.approx(planned.data_s[v.index], abs=1e-3)
        assert p["deadline_s"] == pytest.approx(v.deadline_s)
        assert p["satisfied"] is v.satisfied


def test_a_land_mission_ends_at_the_last_user(tmp_path: Path) -> None:
    sc = load_scenario(_write(tmp_path, SCENARIO.replace(
        "planner: {algorithm: exact, seed: 1}", "planner: {algorithm: exact, end: land}")))
    doc = geojson_dict(mission_map(plan(sc)))
    coords = _features(doc, "route")[0]["geometry"]["coordinates"]
    last = _by_id(doc, "hover")[plan(sc).visits[-1].id]["geometry"]["coordinates"]
    assert coords[-2] == last
    assert coords[-1] == pytest.approx([last[0], last[1], ALT0], abs=1e-8)


def test_paper_timing_has_the_same_route_shape(tmp_path: Path) -> None:
    sc = load_scenario(_write(tmp_path, SCENARIO.replace(
        "planner: {algorithm: exact, seed: 1}", "planner: {algorithm: exact, timing: paper}")))
    result = plan(sc)
    assert result.trajectory is None
    doc = geojson_dict(mission_map(result))
    coords = _features(doc, "route")[0]["geometry"]["coordinates"]
    hovers = _by_id(doc, "hover")
    assert coords[2:-2] == [hovers[v.id]["geometry"]["coordinates"] for v in result.visits]
    assert coords[0] == coords[-1] == pytest.approx([LON0, LAT0, ALT0])
    assert _features(doc, "route")[0]["properties"]["duration_s"] is None


POSITION = {"type": "array", "minItems": 2, "maxItems": 3, "items": {"type": "number"},
            "prefixItems": [{"minimum": -180, "maximum": 180},
                            {"minimum": -90, "maximum": 90}]}
# RFC 7946, the parts we write: a FeatureCollection of Features with Point and
# LineString geometries (sections 3.1.2, 3.1.4, 3.2, 3.3); no "crs" (removed by RFC 7946)
GEOJSON_SCHEMA = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "type": "object",
    "required": ["type", "features"],
    "properties": {"type": {"const": "FeatureCollection"},
                   "features": {"type": "array", "items": {"$ref": "#/$defs/feature"}}},
    "not": {"required": ["crs"]},
    "$defs": {
        "feature": {
            "type": "object",
            "required": ["type", "geometry", "properties"],
            "properties": {
                "type": {"const": "Feature"},
                "id": {"type": ["string", "number"]},
                "properties": {"type": ["object", "null"]},
                "geometry": {"oneOf": [
                    {"type": "object", "required": ["type", "coordinates"],
                     "properties": {"type": {"const": "Point"}, "coordinates": POSITION}},
                    {"type": "object", "required": ["type", "coordinates"],
                     "properties": {"type": {"const": "LineString"},
                                    "coordinates": {"type": "array", "minItems": 2,
                                                    "items": POSITION}}},
                ]},
            },
        },
    },
}


def _positions(doc: dict[str, Any]) -> list[list[float]]:
    out = []
    for f in doc["features"]:
        g = f["geometry"]
        out += [g["coordinates"]] if g["type"] == "Point" else g["coordinates"]
    return out


@pytest.mark.parametrize("origin", [(LAT0, LON0), (-35.363262, 149.165237),
                                    (10.0, 179.9995), (-89.99, -179.9995)])
def test_geojson_is_rfc_7946_and_every_position_on_the_globe(
        tmp_path: Path, origin: tuple[float, float]) -> None:
    text = SCENARIO.replace(f"lat_deg: {LAT0}, lon_deg: {LON0}",
                            f"lat_deg: {origin[0]}, lon_deg: {origin[1]}")
    result = plan(load_scenario(_write(tmp_path, text)))
    doc = json.loads(geojson_text(mission_map(result)))  # plain JSON: no NaN, no Infinity
    jsonschema.Draft202012Validator(GEOJSON_SCHEMA).validate(doc)
    positions = _positions(doc)
    assert len(positions) == 1 + 7 + 3 + 4 + 3 * 2  # home, route, hovers, users, links
    for lon, lat, _alt in positions:
        assert -180.0 <= lon <= 180.0 and -90.0 <= lat <= 90.0


def test_the_geojson_schema_check_catches_a_swapped_position() -> None:
    bad = {"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {},
         "geometry": {"type": "Point", "coordinates": [45.0, 150.0]}}]}  # lat, lon swapped
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.Draft202012Validator(GEOJSON_SCHEMA).validate(bad)


def _folders(root: ET.Element) -> dict[str, ET.Element]:
    doc = root.find(f"{K}Document")
    assert doc is not None
    return {f.findtext(f"{K}name"): f for f in doc.findall(f"{K}Folder")}


def test_kml_is_kml_2_2_with_a_placemark_per_user_and_hover_point(
        planned: PlannedMission) -> None:
    text = kml_text(mission_map(planned))
    assert text.startswith('<?xml version="1.0" encoding="UTF-8"?>\n<kml xmlns="')
    root = ET.fromstring(text)
    assert root.tag == f"{K}kml"
    folders = _folders(root)
    assert list(folders) == ["route", "hover points", "users", "links"]
    users = folders["users"].findall(f"{K}Placemark")
    hovers = folders["hover points"].findall(f"{K}Placemark")
    assert [u.findtext(f"{K}name") for u in users] == [u.id for u in planned.scenario.users]
    assert [h.findtext(f"{K}name") for h in hovers] == [
        f"{k}. {v.id}" for k, v in enumerate(planned.visits, 1)]
    assert len(folders["links"].findall(f"{K}Placemark")) == len(planned.visits)
    # served and unserved users look different, and each style exists
    styles = {s.get("id"): s for s in root.iter(f"{K}Style")}
    url = {u.findtext(f"{K}name"): u.findtext(f"{K}styleUrl") for u in users}
    assert url["north"] == "#user-ground-in-time" and url["far"] == "#user-ground-not-served"
    assert url["drone"] == "#user-aerial-in-time"
    colour = {sid: s.findtext(f"{K}IconStyle/{K}color") for sid, s in styles.items()}
    assert colour["user-ground-in-time"] != colour["user-ground-not-served"]
    assert all(u[1:] in styles for u in url.values())
    # every geometry is drawn above the ground, heights in metres
    for geom in [*root.iter(f"{K}Point"), *root.iter(f"{K}LineString")]:
        assert geom.findtext(f"{K}altitudeMode") == "relativeToGround"
    north = next(u for u in users if u.findtext(f"{K}name") == "north")
    lon, lat, h = (float(x) for x in north.findtext(f"{K}Point/{K}coordinates", "").split(","))
    assert (lon, lat, h) == pytest.approx((LON0, LAT0 + 100 / 111_132, 0.0), abs=1e-6)
    hover = hovers[[v.id for v in planned.visits].index("north")]
    assert float(hover.findtext(f"{K}Point/{K}coordinates", "").split(",")[2]) == H
    assert "not served" in (next(u for u in users if u.findtext(f"{K}name") == "far")
                            .findtext(f"{K}description") or "")


def _qgc_polyline(text: str, *, drop_last: bool) -> list[tuple[float, float]]:
    """QGroundControl's KML polyline import: the first element whose tag name is
    LineString (QDomDocument without namespace processing, as minidom), its direct
    child "coordinates", whitespace-simplified and split on spaces, then commas.
    QGC 4.x (src/KMLFileHelper.cc) stops at count - 1, dropping the last tuple."""
    dom = minidom.parseString(text.encode("utf-8"))
    line = dom.getElementsByTagName("LineString")[0]
    (coords,) = [c for c in line.childNodes if c.nodeName == "coordinates"]
    tuples = " ".join(coords.firstChild.data.split()).split(" ")
    if drop_last:
        tuples = tuples[:-1]
    return [(float(t.split(",")[0]), float(t.split(",")[1])) for t in tuples]


def _distinct(points: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """Without repeats (within 1e-7 deg, 1 cm: a vertical leg in ENU, away from the
    origin, leans by a millimetre on the ellipsoid)."""
    return [p for k, p in enumerate(points)
            if k == 0 or max(abs(p[0] - points[k - 1][0]), abs(p[1] - points[k - 1][1])) > 1e-7]


@pytest.mark.parametrize("end", ["rtl", "land"])
@pytest.mark.parametrize("drop_last", [False, True], ids=["qgc-5", "qgc-4"])
def test_qgroundcontrol_reads_the_route_as_its_polyline(
        tmp_path: Path, drop_last: bool, end: str) -> None:
    sc = load_scenario(_write(tmp_path, SCENARIO.replace(
        "planner: {algorithm: exact, seed: 1}", f"planner: {{algorithm: exact, end: {end}}}")))
    m = mission_map(plan(sc))
    route = [(round(p.lon_deg, 8), round(p.lat_deg, 8)) for p in m.route]
    # the route ends with the landing, straight below the vertex before it: QGC 4's
    # dropped last tuple loses no position on the map
    assert route[-1] == pytest.approx(route[-2], abs=1e-7)
    read = _distinct(_qgc_polyline(kml_text(m), drop_last=drop_last))
    assert len(read) == len(_distinct(route)) == 2 + len(m.hovers) - (end == "land")
    for got, want in zip(read, _distinct(route), strict=True):
        assert got == pytest.approx(want, abs=1e-7)


def test_special_characters_in_ids_and_names_are_escaped(
        planned: PlannedMission) -> None:
    odd = ['a&b <c> "d"', "<Placemark>", "bell\x07ring"]
    sc = planned.scenario
    users = tuple(dataclasses.replace(u, id=odd[i]) if i < 3 else u
                  for i, u in enumerate(sc.users))
    result = plan(dataclasses.replace(sc, users=users, source="x&y <z>.yaml"))
    text = kml_text(mission_map(result))
    root = ET.fromstring(text)  # it parses: every & < > is escaped
    folders = _folders(root)
    names = [u.findtext(f"{K}name") for u in folders["users"].findall(f"{K}Placemark")]
    # XML 1.0 cannot carry a BEL even escaped: it becomes U+FFFD
    assert names == ['a&b <c> "d"', "<Placemark>", "bell\ufffdring", "far"]
    assert len(folders["users"].findall(f"{K}Placemark")) == 4  # no Placemark injected
    assert root.findtext(f"{K}Document/{K}name") == "UAV mission: x&y <z>.yaml"
    # descriptions are HTML to Google Earth: the id is escaped once more in there
    desc = folders["hover points"].findall(f"{K}Placemark")
    texts = " ".join(d.findtext(f"{K}description") or "" for d in desc)
    assert "serve a&amp;b &lt;c&gt; \"d\"" in texts and "<c>" not in texts
    doc = json.loads(geojson_text(mission_map(result)))
    assert set(_by_id(doc, "user")) == {'a&b <c> "d"', "<Placemark>", "bell\x07ring", "far"}


def test_enu_to_geodetic_array_equals_the_point_function() -> None:
    origin = GeoPoint(-35.363262, 149.165237, 584.0)
    enu = np.random.default_rng(0).uniform(-2000.0, 2000.0, (50, 3))
    many = enu_to_geodetic_array(enu, origin)
    for row, p in zip(many, enu, strict=True):
        one = enu_to_geodetic(p, origin)
        assert tuple(row) == (one.lat_deg, one.lon_deg, one.alt_amsl_m)


# --- plan-mission --kml / --geojson ------------------------------------------------------


def test_plan_mission_writes_both_maps(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                       planned: PlannedMission) -> None:
    src = _write(tmp_path, SCENARIO)
    out, kml, geo = tmp_path / "m.plan", tmp_path / "m.kml", tmp_path / "m.geojson"
    assert main([str(src), "-o", str(out), "--kml", str(kml), "--geojson", str(geo)]) == 0
    assert f"wrote the map: {kml}, {geo}" in capsys.readouterr().out
    assert out.exists() and (tmp_path / "m.summary.json").exists()
    root = ET.parse(kml).getroot()
    assert root.tag == f"{K}kml"
    doc = json.loads(geo.read_text(encoding="utf-8"))
    assert doc == json.loads(geojson_text(mission_map(plan(load_scenario(src)))))
    assert [f["properties"]["id"] for f in _features(doc, "hover")] == json.loads(
        (tmp_path / "m.summary.json").read_text())["order"]


@pytest.mark.parametrize("args", [["--kml", "m.kmz"], ["--geojson", "m.json"],
                                  ["--kml", "m.geojson"], ["--geojson", "m.kml"],
                                  ["--kml", "m"]])
def test_plan_mission_refuses_a_map_with_the_wrong_extension(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str]) -> None:
    (tmp_path / "in").mkdir()
    src = _write(tmp_path / "in", SCENARIO)
    out = tmp_path / "out"
    out.mkdir()
    code = main([str(src), "-o", str(out / "m.plan"), args[0], str(out / args[1]), "-q"])
    assert code == 2
    err = capsys.readouterr().err
    assert f"{args[0]} {out / args[1]}: unknown extension" in err and "Traceback" not in err
    assert list(out.iterdir()) == []


def test_a_map_that_cannot_be_written_leaves_no_plan(tmp_path: Path) -> None:
    src = _write(tmp_path, SCENARIO)
    (tmp_path / "m.kml").mkdir()  # a directory where the KML should go
    code = main([str(src), "-o", str(tmp_path / "m.plan"), "--kml", str(tmp_path / "m.kml"),
                 "--geojson", str(tmp_path / "m.geojson"), "-q"])
    assert code == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.kml", "users.yaml"]
