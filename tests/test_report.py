"""The validation report: one self-contained HTML file and its JSON, with the same numbers.

The report is rendered for a small mission flown in JSBSim (three users within 60 m,
ArduCopter profile) through the command line, and for a failing one (the paper's
50 m/s) through the rendering functions.
"""

from __future__ import annotations

import base64
import copy
import json
import math
import re
from html.parser import HTMLParser
from pathlib import Path
from typing import Any

import pytest

from planner.cli.validate import main
from planner.flight.report import (
    DECIMALS,
    REPORT_SCHEMA,
    fmt,
    json_path_for,
    render_figures,
    render_html,
    render_json,
    report_data,
    write_report,
)
from planner.flight.validate import fly_mission, mission_from_planned
from planner.pipeline import plan
from planner.scenario import load_scenario

SMALL = """\
origin: {lat_deg: -35.363262, lon_deg: 149.165237, alt_amsl_m: 584.0}
uav: {altitude_m: 30, speed_m_s: 8, profile: arducopter}
planner: {seed: 1}
users:
  - {id: g1, kind: ground, enu_m: [40, 20, 0], data_mbit: 20, endurance_s: 80}
  - {id: a1, kind: aerial, enu_m: [-30, 40, 60], data_mbit: 10, endurance_s: 110}
  - {id: g2, kind: ground, enu_m: [10, -45, 0], data_mbit: 15, endurance_s: 150}
  - {id: late, kind: ground, enu_m: [55, -50, 0], data_mbit: 10, endurance_s: 12}
"""
FAST = SMALL.replace("speed_m_s: 8, profile: arducopter", "speed_m_s: 50, profile: paper")
IMG = '<img src="data:image/png;base64,'
FIGURES = ["top-view", "altitude", "speed", "tilt-motors", "timeline", "battery"]


@pytest.fixture(scope="module")
def report(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str, dict[str, Any]]:
    """validate-mission on the small mission: (html path, html text, json data)."""
    tmp = tmp_path_factory.mktemp("report")
    scenario = tmp / "users.yaml"
    scenario.write_text(SMALL, encoding="utf-8")
    out = tmp / "report.html"
    assert main([str(scenario), "-o", str(out), "-q"]) == 0
    return out, out.read_text(encoding="utf-8"), json.loads(out.with_suffix(".json").read_text())


class _Keyed(HTMLParser):
    """Collects the text of every element with a data-key attribute."""

    def __init__(self) -> None:
        super().__init__()
        self.values: dict[str, str] = {}
        self._open: list[tuple[str, str | None]] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        key = dict(attrs).get("data-key")
        self._open.append((tag, key))
        if key is not None:
            self.values[key] = ""

    def handle_endtag(self, tag: str) -> None:
        while self._open:
            t, _ = self._open.pop()
            if t == tag:
                break

    def handle_data(self, data: str) -> None:
        for _, key in self._open:
            if key is not None:
                self.values[key] += data


def _lookup(data: Any, key: str) -> Any:
    node = data
    for part in key.split("."):
        node = node[int(part)] if isinstance(node, list) else node[part]
    return node


def test_all_figures_are_embedded(report: tuple[Path, str, dict[str, Any]]) -> None:
    _, page, data = report
    assert page.count(IMG) == len(FIGURES) == len(data["figures"])
    assert [f["name"] for f in data["figures"]] == FIGURES
    for f in data["figures"]:
        png = base64.b64decode(f["png_base64"], validate=True)
        assert png.startswith(b"\x89PNG\r\n\x1a\n")
        assert f'id="fig-{f["name"]}"' in page
        assert IMG + f["png_base64"] + '"' in page  # the same image in both files


def _png_size(png: bytes) -> tuple[int, int]:
    return int.from_bytes(png[16:20], "big"), int.from_bytes(png[20:24], "big")


def test_figures_keep_legends_and_labels_off_the_data(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Every figure of the report: one width, legends outside the axes, every point label
    inside them, each motor in a panel of its own, the deadlines named off the bars."""
    from matplotlib.text import Annotation

    from planner.flight import report as report_module

    drawn: list[Any] = []
    real_png = report_module._png

    def keep(fig: Any) -> bytes:
        drawn.append(fig)
        return real_png(fig)

    monkeypatch.setattr(report_module, "_png", keep)
    scenario = tmp_path / "users.yaml"
    scenario.write_text(SMALL, encoding="utf-8")
    v = fly_mission(mission_from_planned(plan(load_scenario(scenario))))
    figures = render_figures(v)
    assert len(drawn) == len(figures) == len(FIGURES)
    assert {_png_size(f.png)[0] for f in figures} == {900}
    for name, fig in zip(FIGURES, drawn, strict=True):
        fig.canvas.draw()
        boxes = [ax.get_window_extent() for ax in fig.axes]
        assert all(ax.get_legend() is None for ax in fig.axes), name
        assert len(fig.legends) == 1, name
        legend = fig.legends[0].get_window_extent()
        assert not any(legend.overlaps(b) for b in boxes), name
        for ax, box in zip(fig.axes, boxes, strict=True):
            for t in ax.texts:
                bb = t.get_window_extent()
                assert box.x0 <= bb.x0 and bb.x1 <= box.x1 and box.y0 <= bb.y0 \
                    and bb.y1 <= box.y1, (name, t.get_text())
    top = drawn[FIGURES.index("top-view")]
    # 'late (not served)' is the easternmost user: right of its point, its label would
    # run out of the axes, so it goes to the left
    labels = {t.get_text(): t for t in top.axes[0].texts if isinstance(t, Annotation)}
    assert len(labels) == 4
    assert labels["late (not served)"].get_horizontalalignment() == "right"
    assert labels["late (not served)"].xyann[0] < 0
    tilt = drawn[FIGURES.index("tilt-motors")]
    motors = tilt.axes[1:]
    assert len(motors) == v.log.motor_cmd.shape[1] == 4
    assert [ax.get_ylabel() for ax in motors] == ["motor 1", "motor 2", "motor 3", "motor 4"]
    assert all(len(ax.lines) == 1 for ax in motors)
    assert len({ax.lines[0].get_color() for ax in motors}) == 4
    timeline = drawn[FIGURES.index("timeline")].axes[0]
    assert len(timeline.texts) == 0  # no deadline label among the bars
    ticks = [t.get_text() for t in timeline.get_yticklabels()]
    assert ticks[-1] == "late (not served)\ndeadline 12 s"
    assert all("\ndeadline " in t for t in ticks)


def test_numbers_in_the_html_equal_the_json(report: tuple[Path, str, dict[str, Any]]) -> None:
    _, page, data = report
    parser = _Keyed()
    parser.feed(page)
    shown = parser.values
    assert len(shown) > 50
    for key, text in shown.items():
        value = _lookup(data, key)
        if key == "verdict":
            assert text == value.upper() == "PASS"
        elif isinstance(value, str):
            assert text == value, key
        elif value is None:
            assert text == "\u2013", key
        else:
            assert float(text) == pytest.approx(value, abs=1e-9), key
    # per leg: planned and flown durations, formatted as the report formats times
    for i, leg in enumerate(data["legs"]):
        assert shown[f"legs.{i}.planned_s"] == fmt(leg["planned_s"], "time")
        assert shown[f"legs.{i}.flown_s"] == fmt(leg["flown_s"], "time")
        assert shown[f"legs.{i}.status"] == leg["status"]
    for i, user in enumerate(data["users"]):
        for field in ("endurance_s", "planned_arrive_s", "planned_done_s", "flown_arrive_s",
                      "flown_done_s"):
            assert shown[f"users.{i}.{field}"] == fmt(user[field], "time")
    tilt = data["key"]["max_tilt_deg"]
    assert shown["key.max_tilt_deg"] == fmt(tilt, "angle") == f"{tilt:.{DECIMALS['angle']}f}"
    assert f'data-key="key.max_tilt_deg">{fmt(tilt, "angle")}</span> deg' in page


def test_report_json_contents(report: tuple[Path, str, dict[str, Any]]) -> None:
    _, _, data = report
    assert set(data) == {
        "schema", "input", "scenario", "verdict", "reasons", "envelope_reasons", "hint",
        "notes", "airframe", "algorithm", "end", "origin", "profile", "within_envelope",
        "conditions", "limits", "envelope", "key", "legs", "motor_energy", "users", "figures",
    }
    assert data["schema"] == REPORT_SCHEMA
    assert data["origin"] == {"lat_deg": -35.363262, "lon_deg": 149.165237, "alt_amsl_m": 584.0}
    assert data["verdict"] == "pass" and data["reasons"] == [] and data["hint"] is None
    assert set(data["key"]) >= {
        "tracking_error_max_m", "tracking_error_rms_m", "max_tilt_deg", "saturation_share_pct",
        "longest_saturation_s", "max_speed_m_s", "speed_c_u_m_s", "satisfied_flown",
    }
    assert data["limits"]["max_tilt_deg"] == 30.0 and data["limits"]["max_saturation_s"] == 0.5
    assert data["envelope"]["max_speed_m_s"] == 10.3  # SITL's quad at 30 deg (test_flight)
    assert set(data["legs"][0]) == {
        "index", "label", "kind", "from", "to", "distance_m", "planned_start_s", "planned_s",
        "flown_s", "lag_s", "status",
    }
    # legs named as a person would, the two descents of the land controller apart
    order = [u["id"] for u in sorted((u for u in data["users"] if u["served"]),
                                     key=lambda u: u["position"])]
    assert [lg["label"] for lg in data["legs"]] == [
        "take-off climb", *(f"leg {a} -> {b}" for a, b in zip(["start", *order], order,
                                                             strict=False)),
        "return home", "descent to 10 m", "landing"]
    # check_flight's statuses; this mission flies every leg as planned
    assert [lg["status"] for lg in data["legs"]] == ["ok"] * len(data["legs"])
    assert data["limits"]["arrival_radius_m"] == 0.3
    assert data["limits"]["arrival_speed_m_s"] == 0.25
    assert data["limits"]["hover_radius_m"] == 0.3  # FlightLimits' None: the arrival radius
    # 'late' cannot be served in time (12 s): the plan leaves it out
    users = {u["id"]: u for u in data["users"]}
    assert users["late"]["served"] is False and users["late"]["planned_done_s"] is None
    assert data["key"]["users_total"] == 4 and data["key"]["users_served"] == 3
    for u in users.values():
        if u["served"]:
            assert u["satisfied_flown"] == (u["flown_done_s"] <= u["endurance_s"])
            # the flown completion is the arrival plus the hold the autopilot flies
            assert u["flown_done_s"] == pytest.approx(u["flown_arrive_s"] + u["hold_s"],
                                                      abs=0.011)
        # data_s the time the data needs, hold_s the whole seconds ArduPilot holds
        assert "service_s" not in u
        assert u["hold_s"] == max(1, math.ceil(u["data_s"])) and u["data_s"] < u["hold_s"]


def test_html_is_self_contained(report: tuple[Path, str, dict[str, Any]]) -> None:
    _, page, _ = report
    # the one address is a link for a person to open the origin on a map; nothing loads it
    osm = ('<a href="https://www.openstreetmap.org/?mlat=-35.363262&amp;mlon=149.165237'
           '#map=17/-35.363262/149.165237">open it on OpenStreetMap</a>')
    assert page.count(osm) == 1
    # under the top view: after its image, before the next figure
    assert (page.index('id="fig-top-view"') < page.index('<p class="where">')
            < page.index('id="fig-altitude"'))
    assert "latitude <span data-key=\"origin.lat_deg\">-35.363262</span>" in page
    assert "(35.363262° S, 149.165237° E), 584 m AMSL" in page
    page = page.replace(osm, "")
    assert page.startswith("<!DOCTYPE html>")
    assert "<style>" in page
    assert "<script" not in page and "<link" not in page
    assert re.search(r'(?:src|href)="(?!data:)', page) is None
    assert "http://" not in page and "https://" not in page
    assert '<div class="verdict pass" data-key="verdict">PASS</div>' in page
    assert "not served" in page
    assert '<td data-key="legs.0.label">take-off climb</td>' in page
    assert "start &rarr; start" not in page and "start -&gt; start" not in page
    assert '<th class="num">data s</th><th class="num">hold s</th>' in page
    assert "service s" not in page and "service_s" not in page
    assert "Arrival: within 0.3 m of the leg's end point and below 0.25 m/s" in page
    assert "the vehicle must stay within 0.3 m of the point" in page
    assert "<th>arrival test</th><td>within 0.3 m and below 0.25 m/s; hover circle 0.3 m" in page


def test_html_is_rendered_from_the_json_alone(report: tuple[Path, str, dict[str, Any]]) -> None:
    path, page, data = report
    assert render_html(data) == page
    assert render_json(data) == json_path_for(path).read_text()
    # a report written before limits.hover_radius_m existed still renders (the arrival
    # radius was the hover circle then)
    old = copy.deepcopy(data)
    del old["limits"]["hover_radius_m"]
    assert render_html(old) == page
    # ... and one from before the origin was in it, without the line that says where it is
    where = re.search(r'<p class="where">.*?</p>', page)
    assert where is not None
    no_origin = copy.deepcopy(old)
    del no_origin["origin"]
    assert render_html(no_origin) == page.replace(where.group(0), "")
    # one written before legs had labels names them by kind and ends
    for lg in old["legs"]:
        del lg["label"]
    assert "<td>climb start -&gt; start</td>" in render_html(old)


def test_failed_report_and_write(tmp_path: Path) -> None:
    scenario = tmp_path / "fast.yaml"
    scenario.write_text(FAST, encoding="utf-8")
    v = fly_mission(mission_from_planned(plan(load_scenario(scenario))))
    assert not v.passed
    figures = render_figures(v)
    # the paper profile has no power model: no battery figure
    assert [f.name for f in figures] == [f for f in FIGURES if f != "battery"]
    data = report_data(v, figures, input_path="fast.yaml")
    page = render_html(data)
    assert '<div class="verdict fail" data-key="verdict">FAIL</div>' in page
    assert page.count('<li>') == len(data["reasons"]) == len(v.reasons) > 0
    assert "beyond the airframe&#x27;s envelope (max 10.3 m/s" in page
    assert '<div class="hint"><b>Hint:</b>' in page
    html_path, json_path = write_report(tmp_path / "out" / "fast.html", data)
    assert json_path == tmp_path / "out" / "fast.json"
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["fast.html", "fast.json"]
    assert json.loads(json_path.read_text()) == data
    assert html_path.read_text() == page


def test_formatting() -> None:
    assert fmt(None, "time") == "\u2013"
    assert fmt(24.1, "time") == "24.10"
    assert fmt(19.46, "angle") == "19.5"
    assert fmt(-0.002, "time") == "0.00" and fmt(-0.02, "time") == "-0.02"
    assert json_path_for("a/b/report.html") == Path("a/b/report.json")
