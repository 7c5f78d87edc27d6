"""The planned mission on a map: KML 2.2 and GeoJSON (RFC 7946) texts, no disk I/O.

The report's top view is in local metres; these files put the same mission on the map a
user knows (Google Earth, QGIS, QGroundControl). `mission_map(result)` places once, on
WGS-84, what `plan-mission` decided: the take-off point, the route in service order (the
return home of an RTL mission included), each served user's hover point with its planned
times, every user (served or not) and the link from each hover point to its user.
`geojson_text` and `kml_text` render that one map, so the two files show the same points.

Heights are ENU up: metres above the scenario's ground (z = 0, where ground users stand),
which for a take-off on the ground is the height above the take-off point that the mission
file commands. KML draws them `relativeToGround`; GeoJSON's third coordinate is an altitude,
the origin's `alt_amsl_m` plus the height (as `planner.geo` computes it; RFC 7946 asks for
the height above the ellipsoid, which differs from AMSL by the local geoid), with the height
itself in each point's properties.
"""

from __future__ import annotations

import html
import json
import math
import re
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from planner.geo import GeoPoint, enu_to_geodetic_array
from planner.pipeline import PlannedMission, require_origin

__all__ = [
    "KML_NS",
    "HoverPoint",
    "MapPoint",
    "MapUser",
    "MissionMap",
    "geojson_dict",
    "geojson_text",
    "kml_text",
    "mission_map",
]

KML_NS = "http://www.opengis.net/kml/2.2"
LATLON_DECIMALS = 8  # 1.1 mm, as QGroundControl writes KML
HEIGHT_DECIMALS = 2  # cm
TIME_DECIMALS = 3  # ms


@dataclass(frozen=True)
class MapPoint:
    """One position on the map: WGS-84 degrees, and metres up."""

    lon_deg: float
    lat_deg: float
    alt_m: float  # the origin's alt_amsl_m + height: GeoJSON's third coordinate
    height_m: float  # ENU up, above the scenario's ground z = 0: KML relativeToGround


@dataclass(frozen=True)
class HoverPoint:
    """Where the UAV holds to serve one user; times in s from the mission start."""

    id: str
    order: int  # 1 = served first
    at: MapPoint
    arrive_s: float
    hold_s: float  # the hold the autopilot is commanded
    service_s: float  # the time the user's data needs
    done_s: float
    deadline_s: float
    satisfied: bool
    mission_alt_m: float  # the waypoint's altitude in the mission: above the take-off point


@dataclass(frozen=True)
class MapUser:
    """A user of the scenario, served or not."""

    id: str
    kind: str
    at: MapPoint
    data_mbit: float
    endurance_s: float
    order: int | None  # place in the service order; None: not served (not flown to)
    satisfied: bool  # served before its endurance time
    done_s: float | None
    hover: MapPoint | None  # where it is served from: the other end of its link

    @property
    def served(self) -> bool:
        return self.order is not None


@dataclass(frozen=True)
class MissionMap:
    """A planned mission placed on WGS-84: what the KML and the GeoJSON show."""

    name: str  # the scenario it was planned from
    origin: GeoPoint
    home: MapPoint  # the take-off point
    route: tuple[MapPoint, ...]  # take-off, climb, hover points in order, the end
    end: str  # "rtl" or "land"
    hovers: tuple[HoverPoint, ...]  # in service order
    users: tuple[MapUser, ...]  # as in the scenario
    duration_s: float | None  # take-off to disarm; None with paper timing


# --- placing the mission ---------------------------------------------------------------


def _places(enu_m: NDArray[np.float64] | Sequence[Sequence[float]],
            origin: GeoPoint) -> list[MapPoint]:
    enu = np.asarray(enu_m, dtype=np.float64).reshape(-1, 3)
    geo = enu_to_geodetic_array(enu, origin)
    return [MapPoint(float(g[1]), float(g[0]), float(g[2]), float(p[2]))
            for g, p in zip(geo, enu, strict=True)]


def _same_xy(a: Sequence[float], b: Sequence[float]) -> bool:
    return abs(a[0] - b[0]) <= 1e-9 and abs(a[1] - b[1]) <= 1e-9


def _simplified(points: Sequence[Sequence[float]]) -> NDArray[np.float64]:
    """The vertices of a path without repeats and without the inner points of a vertical
    run (the land controller's two descent speeds are one line on a map)."""
    out: list[Sequence[float]] = []
    for p in points:
        if out and _same_xy(out[-1], p) and abs(out[-1][2] - p[2]) <= 1e-9:
            continue
        if (len(out) >= 2 and _same_xy(out[-2], out[-1]) and _same_xy(out[-1], p)
                and min(out[-2][2], p[2]) <= out[-1][2] <= max(out[-2][2], p[2])):
            out[-1] = p
            continue
        out.append(p)
    return np.asarray(out, dtype=np.float64).reshape(-1, 3)


def _route_enu_m(result: PlannedMission) -> NDArray[np.float64]:
    """The path flown, ENU metres: the trajectory's legs (ruckig timing), else the same
    shape from the plan (take-off to H, the hover points, RTL home or land at the last)."""
    traj = result.trajectory
    if traj is not None:
        return _simplified([traj.legs[0].start_enu_m, *(leg.end_enu_m for leg in traj.legs)])
    sc = result.scenario
    start = tuple(float(c) for c in sc.uav.start_enu_m)
    above = (start[0], start[1], float(sc.uav.altitude_m))
    path = [start, above, *(tuple(result.hover_enu_m[v.index]) for v in result.visits)]
    if sc.planner.end == "rtl":
        path += [above, start]
    else:
        path.append((path[-1][0], path[-1][1], start[2]))
    return _simplified(path)


def mission_map(result: PlannedMission) -> MissionMap:
    """Place a planned mission on WGS-84 (planner.geo, from the scenario's origin).

    Raises ScenarioError when the scenario has no origin (a map needs one, like a mission).
    """
    sc, pb = result.scenario, result.problem
    origin = require_origin(sc)
    start_z = float(sc.uav.start_enu_m[2])
    home = _places([sc.uav.start_enu_m], origin)[0]
    route = _places(_route_enu_m(result), origin)
    served = [v.index for v in result.visits]
    hover_at = _places(result.hover_enu_m[served], origin) if served else []
    hovers = tuple(
        HoverPoint(
            id=v.id, order=k, at=at, arrive_s=float(v.arrive_s),
            hold_s=float(pb.service_s[v.index]), service_s=float(result.data_s[v.index]),
            done_s=float(v.done_s), deadline_s=float(v.deadline_s),
            satisfied=bool(v.satisfied),
            mission_alt_m=float(result.hover_enu_m[v.index, 2]) - start_z)
        for k, (v, at) in enumerate(zip(result.visits, hover_at, strict=True), 1)
    )
    by_index = {v.index: (h, v) for h, v in zip(hovers, result.visits, strict=True)}
    users = []
    for i, (u, at) in enumerate(zip(sc.users, _places(sc.positions_enu_m(), origin),
                                    strict=True)):
        h, v = by_index.get(i, (None, None))
        users.append(MapUser(
            id=u.id, kind=u.kind, at=at, data_mbit=float(u.data_mbit),
            endurance_s=float(u.endurance_s), order=None if h is None else h.order,
            satisfied=v is not None and bool(v.satisfied),
            done_s=None if v is None else float(v.done_s),
            hover=None if h is None else h.at))
    return MissionMap(
        name=sc.source, origin=origin, home=home, route=tuple(route), end=sc.planner.end,
        hovers=hovers, users=tuple(users),
        duration_s=None if result.trajectory is None else float(result.trajectory.duration_s))


# --- GeoJSON ---------------------------------------------------------------------------


def _m(metres: float, decimals: int = HEIGHT_DECIMALS) -> float:
    """Metres rounded, never -0.0 (a ground user's z can be -1e-9 after a round trip)."""
    return round(metres, decimals) + 0.0


def _position(p: MapPoint) -> list[float]:
    """[lon, lat, alt] as RFC 7946 orders a position."""
    return [round(p.lon_deg, LATLON_DECIMALS), round(p.lat_deg, LATLON_DECIMALS), _m(p.alt_m)]


def _t(seconds: float | None) -> float | None:
    return None if seconds is None else round(seconds, TIME_DECIMALS)


def _feature(fid: str, geometry: dict[str, Any], properties: dict[str, Any]) -> dict[str, Any]:
    return {"type": "Feature", "id": fid, "geometry": geometry, "properties": properties}


def _point(p: MapPoint) -> dict[str, Any]:
    return {"type": "Point", "coordinates": _position(p)}


def _line(points: Sequence[MapPoint]) -> dict[str, Any]:
    return {"type": "LineString", "coordinates": [_position(p) for p in points]}


def geojson_dict(m: MissionMap) -> dict[str, Any]:
    """The map as a GeoJSON FeatureCollection (RFC 7946: WGS-84, [lon, lat, alt]).

    Features, each with a `role` property to style or filter by: the take-off point
    ("home"), the route ("route", a LineString in service order), one "hover" Point per
    served user (order, planned arrival, hold, deadline, satisfied), one "user" Point per
    user (kind, data, endurance, served) and one "link" LineString per served user, from
    its hover point to it. Heights above the ground are in `height_m`.
    """
    features = [
        _feature("home", _point(m.home), {
            "role": "home", "name": "take-off", "height_m": _m(m.home.height_m),
            "origin": {"lat_deg": m.origin.lat_deg, "lon_deg": m.origin.lon_deg,
                       "alt_amsl_m": m.origin.alt_amsl_m}}),
        _feature("route", _line(m.route), {
            "role": "route", "name": "route", "end": m.end, "served": len(m.hovers),
            "satisfied": sum(h.satisfied for h in m.hovers), "duration_s": _t(m.duration_s),
            "order": [h.id for h in m.hovers]}),
    ]
    for h in m.hovers:
        features.append(_feature(f"hover:{h.id}", _point(h.at), {
            "role": "hover", "name": f"{h.order}. {h.id}", "id": h.id, "order": h.order,
            "arrive_s": _t(h.arrive_s), "hold_s": _t(h.hold_s), "service_s": _t(h.service_s),
            "done_s": _t(h.done_s), "deadline_s": _t(h.deadline_s), "satisfied": h.satisfied,
            "height_m": _m(h.at.height_m), "mission_alt_m": _m(h.mission_alt_m)}))
    for u in m.users:
        features.append(_feature(f"user:{u.id}", _point(u.at), {
            "role": "user", "name": u.id, "id": u.id, "kind": u.kind,
            "data_mbit": u.data_mbit, "endurance_s": u.endurance_s, "served": u.served,
            "order": u.order, "satisfied": u.satisfied, "done_s": _t(u.done_s),
            "height_m": _m(u.at.height_m)}))
    for u in m.users:
        if u.hover is not None:
            features.append(_feature(f"link:{u.id}", _line([u.hover, u.at]), {
                "role": "link", "name": f"link to {u.id}", "id": u.id, "order": u.order}))
    return {"type": "FeatureCollection", "name": f"UAV mission: {m.name}",
            "features": features}


def geojson_text(m: MissionMap) -> str:
    """`geojson_dict` as JSON text (ends with a newline)."""
    return json.dumps(geojson_dict(m), indent=2, allow_nan=False, ensure_ascii=False) + "\n"


# --- KML -------------------------------------------------------------------------------

# KML colours are aabbggrr. Okabe-Ito, as the report's figures, readable by colour-blind
# readers: blue route, orange hover points, green served in time, vermillion late, grey
# not served.
_ROUTE = "ffb27200"
_HOVER = "ff009fe6"
_STATE_COLOUR = {"in-time": "ff739e00", "late": "ff005ed5", "not-served": "ff999999"}
_ICON = "http://maps.google.com/mapfiles/kml/shapes/{}.png"
_KIND_ICON = {"ground": "placemark_circle", "aerial": "triangle"}
# XML 1.0 forbids these code points even escaped: a text with one would not parse
_NOT_XML = re.compile("[^\t\n\r\x20-\ud7ff\ue000-\ufffd\U00010000-\U0010ffff]")


def _el(parent: ET.Element, tag: str, text: str | None = None) -> ET.Element:
    el = ET.SubElement(parent, tag)
    if text is not None:
        el.text = _NOT_XML.sub("\ufffd", text)  # ElementTree escapes & < > on writing
    return el


def _coords(points: Sequence[MapPoint]) -> str:
    """KML coordinates: lon,lat,height tuples without spaces inside, separated by one
    space, as every reader splits them (QGroundControl: on whitespace, then on commas)."""
    return " ".join(f"{p.lon_deg:.{LATLON_DECIMALS}f},{p.lat_deg:.{LATLON_DECIMALS}f},"
                    f"{_m(p.height_m):.{HEIGHT_DECIMALS}f}" for p in points)


def _kml_point(placemark: ET.Element, p: MapPoint) -> None:
    pt = _el(placemark, "Point")
    _el(pt, "altitudeMode", "relativeToGround")
    _el(pt, "coordinates", _coords([p]))


def _kml_line(placemark: ET.Element, points: Sequence[MapPoint]) -> None:
    line = _el(placemark, "LineString")
    _el(line, "altitudeMode", "relativeToGround")
    _el(line, "coordinates", _coords(points))


def _placemark(folder: ET.Element, name: str, description: Sequence[str], style: str,
               data: dict[str, Any] | None = None) -> ET.Element:
    """A Placemark (its geometry to add): `description` lines are plain text, which
    Google Earth shows as HTML, so each is HTML-escaped before the XML escaping."""
    pm = _el(folder, "Placemark")
    _el(pm, "name", name)
    _el(pm, "description", "<br>".join(html.escape(line, quote=False) for line in description))
    _el(pm, "styleUrl", f"#{style}")
    if data:
        ext = _el(pm, "ExtendedData")  # QGIS reads these as the feature's attributes
        for key, value in data.items():
            d = _el(ext, "Data")
            d.set("name", key)
            _el(d, "value", _data_text(value))
    return pm


def _data_text(value: Any) -> str:
    """An ExtendedData value: JSON's spelling of null and booleans, numbers as Python's."""
    if value is None or isinstance(value, bool):
        return json.dumps(value)
    return str(value)


def _style(doc: ET.Element, sid: str, *, icon: str | None = None, colour: str,
           scale: float = 1.0, width: float | None = None) -> None:
    st = _el(doc, "Style")
    st.set("id", sid)
    if icon is not None:
        ist = _el(st, "IconStyle")
        _el(ist, "color", colour)
        _el(ist, "scale", f"{scale:g}")
        _el(_el(ist, "Icon"), "href", _ICON.format(icon))
    if width is not None:
        ls = _el(st, "LineStyle")
        _el(ls, "color", colour)
        _el(ls, "width", f"{width:g}")


def _state(u: MapUser) -> str:
    return "not-served" if not u.served else "in-time" if u.satisfied else "late"


def _s(seconds: float) -> str:
    return f"{seconds:.2f} s"


def _hover_lines(h: HoverPoint) -> list[str]:
    margin = h.deadline_s - h.done_s
    verdict = (f"in time, {_s(margin)} before the deadline" if h.satisfied
               else f"late by {_s(-margin)}")
    return [
        f"#{h.order} in the service order: hover here to serve {h.id}",
        f"arrive {_s(h.arrive_s)}, hold {_s(h.hold_s)} (the data needs {_s(h.service_s)}), "
        f"done {_s(h.done_s)}",
        f"deadline {_s(h.deadline_s)}: {verdict}",
        f"{_m(h.at.height_m, 1):.1f} m above the ground (waypoint altitude in the mission: "
        f"{_m(h.mission_alt_m, 1):.1f} m above the take-off point)",
    ]


def _user_lines(u: MapUser) -> list[str]:
    lines = [f"{u.kind} user, {u.data_mbit:g} Mbit to download, waits {u.endurance_s:g} s",
             f"{_m(u.at.height_m, 1):.1f} m above the ground"]
    if u.order is None or u.done_s is None:
        lines.append("not served: it is not in the planned order, the UAV does not fly to it")
    elif u.satisfied:
        lines.append(f"served #{u.order}: done at {_s(u.done_s)}, "
                     f"{_s(u.endurance_s - u.done_s)} before it stops waiting")
    else:
        lines.append(f"served #{u.order} but late: done at {_s(u.done_s)}, "
                     f"{_s(u.done_s - u.endurance_s)} after it stops waiting")
    return lines


def _look_at(doc: ET.Element, m: MissionMap) -> None:
    """Where Google Earth opens: above the middle of the mission, all of it in view."""
    pts = [m.home, *m.route, *(u.at for u in m.users)]
    lon = [p.lon_deg for p in pts]
    lat = [p.lat_deg for p in pts]
    mid_lon, mid_lat = (min(lon) + max(lon)) / 2, (min(lat) + max(lat)) / 2
    span_m = max(111_320.0 * (max(lat) - min(lat)),
                 111_320.0 * math.cos(math.radians(mid_lat)) * (max(lon) - min(lon)))
    la = _el(doc, "LookAt")
    for tag, value in (("longitude", mid_lon), ("latitude", mid_lat), ("altitude", 0.0),
                       ("heading", 0.0), ("tilt", 30.0), ("range", max(300.0, 2.0 * span_m))):
        _el(la, tag, f"{value:.{LATLON_DECIMALS}f}".rstrip("0").rstrip("."))
    _el(la, "altitudeMode", "relativeToGround")


def kml_text(m: MissionMap) -> str:
    """The map as a KML 2.2 document (Google Earth, QGIS, QGroundControl's KML import).

    Folders "route" (the route LineString, then the take-off point), "hover points" (one
    Placemark per served user, in order), "users" (one per user, styled by kind and by
    served in time / late / not served) and "links". Heights are relativeToGround.

    QGroundControl takes the first LineString of a file for a polyline import: that is
    the route, as lon,lat tuples (QGC ignores the heights and reads altitudeMode as
    absolute). QGroundControl 4.x (src/KMLFileHelper.cc) drops a LineString's last tuple
    (its loop stops at count - 1); the route ends with the landing, straight below the
    vertex before it, so no position on the map is lost.
    """
    # unprefixed tags under a default xmlns: readers that match tag names without
    # namespaces (QGroundControl's QDomDocument elementsByTagName) find "LineString"
    kml = ET.Element("kml", xmlns=KML_NS)
    doc = _el(kml, "Document")
    satisfied = sum(h.satisfied for h in m.hovers)
    _el(doc, "name", f"UAV mission: {m.name}")
    _el(doc, "open", "1")
    o = m.origin
    _el(doc, "description", "<br>".join(html.escape(line, quote=False) for line in [
        f"planned by plan-mission from {m.name}",
        f"{len(m.hovers)} of {len(m.users)} users served, {satisfied} in time"
        + ("" if m.duration_s is None else f"; mission {m.duration_s:.1f} s"),
        f"origin (ENU 0, 0, 0): {o.lat_deg:.6f}, {o.lon_deg:.6f}, {o.alt_amsl_m:g} m AMSL",
        "heights are metres above the ground (relativeToGround)",
    ]))
    _look_at(doc, m)
    _style(doc, "home", icon="placemark_square", colour="ff000000", scale=1.2)
    _style(doc, "route", colour=_ROUTE, width=3)
    _style(doc, "hover", icon="placemark_circle", colour=_HOVER, scale=0.8)
    _style(doc, "link", colour="ff999999", width=1)
    for kind, icon in _KIND_ICON.items():
        for state, colour in _STATE_COLOUR.items():
            _style(doc, f"user-{kind}-{state}", icon=icon, colour=colour, scale=1.1)

    folder = _el(doc, "Folder")
    _el(folder, "name", "route")
    end = "return to launch" if m.end == "rtl" else "land at the last user"
    pm = _placemark(folder, "route", [
        f"take off, serve {len(m.hovers)} users in order ("
        + ", ".join(h.id for h in m.hovers) + f"), then {end}"], "route")
    _kml_line(pm, m.route)
    pm = _placemark(folder, "take-off", [
        f"take-off point, {_m(m.home.height_m, 1):.1f} m above the ground"], "home")
    _kml_point(pm, m.home)

    folder = _el(doc, "Folder")
    _el(folder, "name", "hover points")
    for h in m.hovers:
        pm = _placemark(folder, f"{h.order}. {h.id}", _hover_lines(h), "hover", {
            "id": h.id, "order": h.order, "arrive_s": _t(h.arrive_s), "hold_s": _t(h.hold_s),
            "service_s": _t(h.service_s), "done_s": _t(h.done_s),
            "deadline_s": _t(h.deadline_s), "satisfied": h.satisfied})
        _kml_point(pm, h.at)

    folder = _el(doc, "Folder")
    _el(folder, "name", "users")
    for u in m.users:
        pm = _placemark(folder, u.id, _user_lines(u), f"user-{u.kind}-{_state(u)}", {
            "id": u.id, "kind": u.kind, "data_mbit": u.data_mbit,
            "endurance_s": u.endurance_s, "served": u.served, "order": u.order,
            "satisfied": u.satisfied})
        _kml_point(pm, u.at)

    folder = _el(doc, "Folder")
    _el(folder, "name", "links")
    for u in m.users:
        if u.hover is not None:
            pm = _placemark(folder, f"link to {u.id}", [
                f"the radio link from hover point #{u.order} to {u.id}"], "link")
            _kml_line(pm, [u.hover, u.at])

    ET.indent(kml, space="  ")
    body = ET.tostring(kml, encoding="unicode")
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + body + "\n"
