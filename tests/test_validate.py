"""validate-mission: a planned mission flown in JSBSim, judged per leg and per user.

Real JSBSim and ruckig throughout (no mocks). The missions are small (three users
within 60 m, or one long leg) so that each flight simulates 1-2 minutes in well under
a second.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import math
import re
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from planner.cli.plan import main as plan_main
from planner.cli.validate import main
from planner.errors import MissionFileError
from planner.flight import FlightLimits, airframe_envelope, check_plan
from planner.flight.report import fmt
from planner.flight.validate import (
    DEFAULT_AIRFRAME,
    Validation,
    evaluate,
    fly_mission,
    jerk_hint,
    mission_from_planned,
    mission_from_summary,
    profile_within_envelope,
    resolve_airframe,
    retime_within_envelope,
    scenario_within_envelope,
    turbulence_preset,
)
from planner.mavlink.plan_file import load_mission
from planner.pipeline import plan
from planner.profiles import get_profile
from planner.scenario import load_scenario
from planner.timing import vehicle_profile

REPO = Path(__file__).resolve().parents[1]
DATA = Path(__file__).parent / "data"
G = 9.80665

ORIGIN = "origin: {lat_deg: -35.363262, lon_deg: 149.165237, alt_amsl_m: 584.0}\n"
# three users within 60 m of the start, served at 30 m: a 1.4 min mission at 8 m/s
SMALL = ORIGIN + """\
uav: {altitude_m: 30, speed_m_s: 8, profile: arducopter}
planner: {seed: 1}
users:
  - {id: g1, kind: ground, enu_m: [40, 20, 0], data_mbit: 20, endurance_s: 80}
  - {id: a1, kind: aerial, enu_m: [-30, 40, 60], data_mbit: 10, endurance_s: 110}
  - {id: g2, kind: ground, enu_m: [10, -45, 0], data_mbit: 15, endurance_s: 150}
"""
# the same users at the paper's c_U = 50 m/s, with the paper's unlimited accelerations
FAST = SMALL.replace("speed_m_s: 8, profile: arducopter", "speed_m_s: 50, profile: paper")
# one 220 m leg at c_U = 50 m/s with ArduCopter's accelerations: it reaches 20.5 m/s
LONG = ORIGIN + """\
uav: {altitude_m: 30, speed_m_s: 50, profile: arducopter}
planner: {seed: 1}
users:
  - {id: far, kind: ground, enu_m: [220, 0, 0], data_mbit: 20, endurance_s: 80}
"""


def _write(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def small_yaml(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _write(tmp_path_factory.mktemp("small") / "users.yaml", SMALL)


@pytest.fixture(scope="module")
def small_planned(small_yaml: Path) -> Any:
    return plan(load_scenario(small_yaml))


@pytest.fixture(scope="module")
def small_validation(small_planned: Any) -> Validation:
    return fly_mission(mission_from_planned(small_planned))


@pytest.fixture(scope="module")
def planned_files(small_yaml: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """mission.plan (and mission.summary.json beside it) written by plan-mission."""
    out = tmp_path_factory.mktemp("planned") / "mission.plan"
    assert plan_main([str(small_yaml), "-o", str(out), "-q"]) == 0
    return out


def _summary(plan_path: Path) -> dict[str, Any]:
    return json.loads(plan_path.with_name("mission.summary.json").read_text())


# --- the flight of a feasible mission -----------------------------------------------


def test_small_mission_passes(small_validation: Validation, small_planned: Any) -> None:
    v = small_validation
    assert v.passed and v.verdict == "pass"
    assert v.reasons == () and v.envelope_reasons == () and v.hint is None
    assert v.airframe == "quad_x"
    # climb, a leg to each user, the leg back, the descent to LAND_ALT_LOW and below
    assert len(v.legs) == len(v.check.legs) == len(v.mission.order) + 4
    # arrival at the point and at rest, timed like the plan: no leg is early any more
    # (with the old 1 m rule each cruise leg arrived ~1 s early)
    assert [lg.status for lg in v.legs] == ["ok"] * len(v.legs)
    for lg in v.legs:
        assert lg.flown_s is not None and lg.flown_s == pytest.approx(lg.planned_s, rel=0.01)
    visits = {x.id: x for x in small_planned.visits}
    assert v.satisfied_planned == small_planned.satisfied == 3
    for u in v.users:
        assert u.served
        # the planned times are the pipeline's timeline
        assert u.planned_arrive_s == pytest.approx(visits[u.id].arrive_s, abs=1e-6)
        assert u.planned_done_s == pytest.approx(visits[u.id].done_s, abs=1e-6)
        assert u.flown_arrive_s is not None and u.flown_done_s is not None
        assert u.flown_done_s == pytest.approx(u.flown_arrive_s + u.hold_s, abs=1e-12)
        assert u.satisfied_flown == (u.flown_done_s <= u.endurance_s)
        # the autopilot starts the hold when its own path ends: the planned arrival
        # (the hover's start, after the waypoint overhead), flown as much later as the
        # legs up to it were flown slower than planned (an autopilot waits for each
        # arrival); not when the vehicle is first at the point, which comes
        # waypoint_overhead_s + arrival_lead_s (0.83 + 0.71 s) before it
        leg = next(lc for lc in v.check.legs if lc.to_id == u.id)
        before = [lc for lc in v.check.legs if lc.planned_end_s <= leg.planned_end_s]
        late = sum(lc.flown_s - lc.planned_s for lc in before if lc.flown_s is not None)
        assert len(before) >= 2 and all(lc.flown_s is not None for lc in before)
        assert abs(late) < 0.15
        assert u.flown_arrive_s == pytest.approx(u.planned_arrive_s + late, abs=1e-6)
        first_at_point = next(h for h in v.check.hovers if h.id == u.id).flown_start_s
        # the overhead at the point: waypoint_overhead_s, less half the reversal's turn
        # time on a leg from a hover point (it turned there before the leg)
        overhead = small_planned.profile.waypoint_overhead_s
        if leg.from_id != "start":
            overhead -= 0.5 * small_planned.profile.waypoint_turn_s
        assert first_at_point == pytest.approx(
            u.planned_arrive_s - overhead - leg.arrival_lead_s, abs=0.15)
    assert v.satisfied_flown == 3
    assert v.check.max_tilt_deg < 30.0 + v.limits.tilt_margin_deg
    assert v.check.longest_saturation_s == 0.0


def test_legs_are_check_flights_own(small_validation: Validation) -> None:
    """validate takes check_flight's per-leg timing and reasons as they are."""
    v = small_validation
    for lg, lc in zip(v.legs, v.check.legs, strict=True):
        assert (lg.planned_s, lg.flown_s, lg.lag_s, lg.status) == (
            lc.planned_s, lc.flown_s, lc.lag_s, lc.status)
    # with arrival limits a short rest cannot meet, every leg to a user is "not
    # arrived" and the mission fails; the leg home, followed by the 5 s RTL loiter,
    # settles even to these limits, but late
    strict = FlightLimits(arrival_radius_m=1e-4, arrival_speed_m_s=1e-4)
    judged = evaluate(v.mission, v.log, strict)
    assert not judged.passed and judged.limits is strict
    to_users = [lg for lg in judged.legs if lg.to_id in v.mission.order]
    assert {lg.status for lg in to_users} == {"not arrived"}
    assert all(lg.status != "ok" for lg in judged.legs)
    missed = [lg for lg in judged.legs if lg.status == "not arrived"]
    assert all(lg.flown_s is None for lg in missed)
    assert set(judged.check.reasons) <= set(judged.reasons)
    assert sum("never arrived" in r for r in judged.reasons) == len(missed)


def test_flight_is_deterministic(small_validation: Validation) -> None:
    again = fly_mission(small_validation.mission)
    np.testing.assert_array_equal(again.log.pos_enu_m, small_validation.log.pos_enu_m)
    assert again.users == small_validation.users
    assert again.legs == small_validation.legs


# --- the envelope -------------------------------------------------------------------


def test_a_gusts_kick_beyond_the_tilt_limit_is_a_transient() -> None:
    """sitl-W (the example planned in 7 m/s from 200 deg: its headwind legs fly at the
    30 deg lean limit) in SITL's gusts of 1.5 m/s, seed 1: a gust tips the vehicle to
    32.1 deg for 0.15 s. ArduCopter SITL flies such plans in such gusts on time (the
    gust grid, docs/results/sitl-wind.md), so the check passes it, with a note; beyond
    the limit for longer fails."""
    from planner.flight.simulate import Gusts
    from planner.flight.validate import summary_wind

    logs = DATA / "flightlogs"
    summary = json.loads((logs / "sitl-W.summary.json").read_text())
    mission = mission_from_summary(summary, load_mission(logs / "sitl-W.plan"))
    wind = summary_wind(summary)
    v = fly_mission(mission, wind_enu_m_s=wind.air_velocity_enu_m_s, gusts=Gusts(1.5, 1),
                    wind_height_m=wind.height_m)
    assert v.passed, v.reasons
    assert 31.5 < v.check.max_tilt_deg < 33.0
    assert 0.05 <= v.check.longest_tilt_excess_s <= 0.25
    assert any("a transient" in n for n in v.check.notes)
    # the same flight, judged with no room for a transient of 0.15 s
    strict = evaluate(mission, v.log, FlightLimits(max_tilt_excess_s=0.1))
    assert not strict.passed
    assert any(re.fullmatch(r"tilt reached 32\.\d deg and stayed above 31 deg for 0\.1\d s .*", r)
               for r in strict.reasons), strict.reasons
    # held at the lean limit on the headwind legs for seconds: beyond a 25 deg limit
    # that is no transient
    low = evaluate(mission, v.log, FlightLimits(max_tilt_deg=25.0))
    assert not low.passed and low.check.longest_tilt_excess_s > 10.0


def test_profile_within_envelope_caps_at_the_margin() -> None:
    env = airframe_envelope("quad_x")
    paper = get_profile("paper")
    capped = profile_within_envelope(paper, env, 0.9)
    assert capped.max_speed_m_s == pytest.approx(0.9 * env.max_speed_m_s)
    assert capped.max_accel_m_s2 == pytest.approx(0.9 * env.max_accel_m_s2)
    assert capped.climb_speed_m_s == pytest.approx(0.45 * env.max_climb_speed_m_s)
    assert capped.descent_speed_m_s == pytest.approx(0.45 * env.max_climb_speed_m_s)
    assert capped.vertical_accel_m_s2 == pytest.approx(
        0.45 * min(env.max_climb_accel_m_s2, 0.75 * G)
    )
    assert capped.max_jerk_m_s3 == paper.max_jerk_m_s3  # no jerk figure in the envelope
    at_envelope = profile_within_envelope(paper, env, 1.0)
    assert at_envelope.max_speed_m_s == pytest.approx(env.max_speed_m_s)
    # a profile already within the envelope is returned as it is
    px4 = get_profile("px4")
    assert profile_within_envelope(px4, env) is px4
    # ArduCopter's 10 m/s is beyond 90 % of the SITL quad's 10.3 m/s top speed
    ardu = get_profile("arducopter")
    assert profile_within_envelope(ardu, env).max_speed_m_s == pytest.approx(
        0.9 * env.max_speed_m_s)
    for bad in (0.0, 1.5, math.nan):
        with pytest.raises(ValueError, match="margin"):
            profile_within_envelope(paper, env, bad)


def test_scenario_within_envelope_plans_a_flyable_order(tmp_path: Path) -> None:
    env = airframe_envelope("quad_x")
    sc = load_scenario(_write(tmp_path / "long.yaml", LONG))
    traj = plan(sc).trajectory
    assert traj is not None and check_plan(traj, "quad_x")  # 20.5 m/s on the long leg
    capped = scenario_within_envelope(sc, env)
    assert capped.uav.speed_m_s == pytest.approx(0.9 * env.max_speed_m_s)
    assert vehicle_profile(capped).max_accel_m_s2 == 2.5  # ArduCopter's, already within
    replanned = plan(capped).trajectory
    assert replanned is not None and check_plan(replanned, "quad_x") == ()


def test_retime_within_envelope_keeps_the_order(small_planned: Any) -> None:
    env = airframe_envelope("quad_x")
    mission = mission_from_planned(small_planned)
    fast = retime_within_envelope(dataclasses.replace(mission, profile=get_profile("paper")), env)
    assert fast.order == mission.order
    assert fast.profile.max_speed_m_s == pytest.approx(0.9 * env.max_speed_m_s)
    assert check_plan(fast.trajectory, "quad_x") == ()
    assert "same order" in fast.notes[-1]


def test_turbulence_presets_and_airframe() -> None:
    light, moderate, severe = (turbulence_preset(n, seed=7) for n in
                               ("light", "moderate", "severe"))
    assert light.wind_20ft_m_s == pytest.approx(15 * 0.514444)  # MIL-F-8785C: 15 kt
    assert (light.severity, moderate.severity, severe.severity) == (3, 4, 6)
    assert severe.wind_20ft_m_s == pytest.approx(3 * light.wind_20ft_m_s)
    assert light.seed == 7
    with pytest.raises(ValueError, match="gale"):
        turbulence_preset("gale")
    assert resolve_airframe(get_profile("paper")) == DEFAULT_AIRFRAME == "quad_x"
    assert resolve_airframe(get_profile("arducopter")) == "quad_x"
    assert resolve_airframe(get_profile("arducopter"), "F450") == "F450"
    assert jerk_hint(get_profile("arducopter")) is None
    assert "max_jerk_m_s3" in (jerk_hint(get_profile("paper")) or "")


# --- a mission.plan and its summary ---------------------------------------------------


def test_mission_from_summary_rebuilds_the_trajectory(planned_files: Path) -> None:
    summary = _summary(planned_files)
    mission = mission_from_summary(summary, load_mission(planned_files))
    assert mission.order == tuple(summary["order"])
    assert mission.end == "rtl"
    assert mission.profile.name == "arducopter"
    # hover points are rounded to 0.1 mm in the summary: the times agree to a millisecond
    assert mission.trajectory.duration_s == pytest.approx(summary["mission_duration_s"],
                                                          abs=1e-3)
    for row in summary["timeline"]:
        assert mission.trajectory.arrive_s(row["id"]) == pytest.approx(row["arrive_s"],
                                                                       abs=1e-3)
    assert mission.notes == ()


def test_the_summary_carries_each_users_dwell_radius_and_old_ones_read_2_m(
        planned_files: Path) -> None:
    """Where the flown check counts a user's service (`radio.dwell_radii_m`, from the
    scenario the plan was made of) is written per user and read back; a summary from
    before it gets ArduCopter's WPNAV_RADIUS, the radius the check had."""
    from planner.radio import LEGACY_DWELL_RADIUS_M, dwell_radii_m
    from planner.scenario import load_scenario

    summary = _summary(planned_files)
    scenario = load_scenario(summary["scenario"])
    hover = np.array([u["hover_enu_m"] for u in summary["users"]])
    expect = dwell_radii_m(scenario, hover)
    mission = mission_from_summary(summary)
    for raw, r in zip(summary["users"], expect, strict=True):
        assert raw["dwell_radius_m"] == pytest.approx(float(r))
        assert mission.user(raw["id"]).dwell_radius_m == pytest.approx(float(r))
    old = copy.deepcopy(summary)
    for raw in old["users"]:
        del raw["dwell_radius_m"]
    assert {u.dwell_radius_m for u in mission_from_summary(old).users} == {
        LEGACY_DWELL_RADIUS_M}


def test_summary_names_data_and_hold_and_old_summaries_still_read(
        planned_files: Path) -> None:
    """data_s is what the data needs, hold_s what the autopilot flies; a summary written
    before data_s (service_s, with or without hold_s) rebuilds the same mission."""
    summary = _summary(planned_files)
    mission = mission_from_summary(summary)
    for raw in summary["users"]:
        u = mission.user(raw["id"])
        assert "service_s" not in raw
        assert u.hold_s == raw["hold_s"] == max(1, math.ceil(raw["data_s"]))
        assert u.data_s == pytest.approx(raw["data_s"], rel=1e-12) and u.data_s < u.hold_s
    both = copy.deepcopy(summary)  # the summaries of the last release: service_s + hold_s
    only = copy.deepcopy(summary)  # and before: service_s alone, the hold
    for b, o in zip(both["users"], only["users"], strict=True):
        b["service_s"] = b.pop("data_s")
        o["service_s"] = o.pop("hold_s")
        del o["data_s"]
    for old in (both, only):
        again = mission_from_summary(old)
        assert [u.hold_s for u in again.users] == [u.hold_s for u in mission.users]
        assert again.trajectory.duration_s == mission.trajectory.duration_s


def _set(path: tuple[Any, ...], value: Any) -> Any:
    def edit(d: dict[str, Any]) -> None:
        node = d
        for key in path[:-1]:
            node = node[key]
        if value is KeyError:
            del node[path[-1]]
        else:
            node[path[-1]] = value

    return edit


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (_set(("profile",), None), "profile: null: the mission was planned with paper timing"),
        (_set(("schema",), "other/1"), "schema: expected 'planner.summary/1'"),
        (_set(("users", 0, "hover_enu_m"), [1, 2]), "hover_enu_m: expected 3 finite numbers"),
        (_set(("users", 0, "hold_s"), -1), "hold_s: must be >= 0"),
        (_set(("order",), ["nobody"]), "order[0]: 'nobody' is not one of the summary's users"),
        (_set(("altitude_m",), KeyError), "altitude_m: required field is missing"),
        (_set(("profile", "max_speed_m_s"), 0), "profile: max_speed_m_s must be a positive"),
    ],
)
def test_broken_summary_is_named(planned_files: Path, edit: Any, message: str) -> None:
    summary = copy.deepcopy(_summary(planned_files))
    edit(summary)
    with pytest.raises(MissionFileError) as info:
        mission_from_summary(summary, source="x/mission.summary.json")
    text = str(info.value)
    assert text.startswith("x/mission.summary.json: ")
    assert message in text
    assert "\n" not in text


def test_summary_of_another_plan_is_rejected(planned_files: Path) -> None:
    summary = copy.deepcopy(_summary(planned_files))
    summary["users"][0]["hover_enu_m"][0] += 50.0
    with pytest.raises(MissionFileError, match="does not belong to this plan"):
        mission_from_summary(summary, load_mission(planned_files))


def test_a_summary_from_another_version_says_what_was_left_out(
        tmp_path: Path, planned_files: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A profile field this version does not know (one a later or a reverted version
    timed the plan with) is named, on stderr and in the report, not silently dropped."""
    plan = tmp_path / "mission.plan"
    shutil.copy(planned_files, plan)
    summary = copy.deepcopy(_summary(planned_files))
    summary["profile"]["waypoint_turn_decay_per_s"] = 0.33
    summary["mission_duration_s"] += 2.0  # what that version's timing made of it
    (tmp_path / "mission.summary.json").write_text(json.dumps(summary))
    mission = mission_from_summary(summary, load_mission(plan), source="s.json")
    assert mission.notes[0] == ("s.json: profile.waypoint_turn_decay_per_s: not a term of "
                                "this version's vehicle profile, left out of the rebuilt "
                                "trajectory")
    assert mission.notes[1].startswith("the rebuilt trajectory lasts ")
    assert mission.trajectory.duration_s == pytest.approx(  # rebuilt as before
        mission_from_summary(_summary(planned_files)).trajectory.duration_s)

    out = tmp_path / "report.html"
    assert main([str(plan), "-o", str(out), "-q"]) == 0
    err = capsys.readouterr().err
    assert "warning: " + str(tmp_path / "mission.summary.json") + \
        ": profile.waypoint_turn_decay_per_s: not a term" in err
    notes = _report(out)["notes"]
    assert sum("waypoint_turn_decay_per_s" in n for n in notes) == 1  # once, not twice


# --- the command line ----------------------------------------------------------------


def _report(html: Path) -> dict[str, Any]:
    return json.loads(html.with_suffix(".json").read_text())


def _column_ends(line: str) -> set[int]:
    return {m.end() for m in re.finditer(r"\S+", line)}


def test_cli_tables_name_legs_and_align_under_their_headers(
    tmp_path: Path, small_yaml: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "report.html"
    capsys.readouterr()
    assert main([str(small_yaml), "-o", str(out)]) == 0
    lines = capsys.readouterr().out.splitlines()
    data = _report(out)
    wide = [x for x in lines if len(x) > 80 and not x.startswith("wrote ")]  # but paths
    assert not wide, wide
    legs = lines[lines.index("legs (s):") + 1:lines.index("")]
    assert legs[0].split() == ["#", "leg", "planned", "flown", "lag", "status"]
    labels = [lg["label"] for lg in data["legs"]]
    assert labels[0] == "take-off climb" and labels[-3:] == [
        "return home", "descent to 10 m", "landing"]
    for row, lg in zip(legs[1:], data["legs"], strict=True):
        assert row.split("  ")[1].strip() == lg["label"]
        # the numbers (planned, flown, lag) end where their titles end
        assert set(sorted(_column_ends(legs[0]))[2:5]) <= _column_ends(row)
    at = lines.index(next(x for x in lines if x.startswith("users (s")))
    top, titles, *rows = lines[at + 1:at + 3 + len(data["users"])]
    assert titles.split() == ["#", "user", "kind", "deadline", "arrival", "done", "arrival",
                              "done", "when", "flown"]
    assert top.split() == ["planned", "planned", "flown", "flown", "satisfied"]
    # each two-line title is one column: its lines end together, over the numbers
    numbers = sorted(_column_ends(titles))[3:8]  # deadline, arrival, done, arrival, done
    assert sorted(_column_ends(top))[:4] == numbers[1:]
    served = [u for u in data["users"] if u["served"]]
    for k, (row, u) in enumerate(zip(rows, sorted(served, key=lambda u: u["position"]),
                                     strict=False), 1):
        cells = row.split()
        assert cells[:3] == [str(k), u["id"], u["kind"]]
        assert cells[3:8] == [fmt(u[f], "time") for f in (
            "endurance_s", "planned_arrive_s", "planned_done_s", "flown_arrive_s",
            "flown_done_s")]
        assert set(numbers) <= _column_ends(row)


def test_cli_plan_at_50_m_s_fails_naming_the_envelope(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "report.html"
    assert main([str(_write(tmp_path / "fast.yaml", FAST)), "-o", str(out), "-q"]) == 1
    data = _report(out)
    assert data["verdict"] == "fail" and data["airframe"] == "quad_x"
    assert "profile paper has no airframe: flown on quad_x" in data["notes"]
    assert any(
        "requested 50.0 m/s is beyond the airframe's envelope (max 10.3 m/s at 30 deg tilt, "
        "quad_x)" in r for r in data["reasons"]
    )
    assert data["envelope_reasons"] and set(data["envelope_reasons"]) <= set(data["reasons"])
    assert "--within-envelope" in data["hint"] and "10.3 m/s" in data["hint"]
    assert data["key"]["satisfied_flown"] == 0 < data["key"]["satisfied_planned"]
    # the vehicle cannot follow: its cruise legs never arrive, and have no flown time
    cruise = [lg for lg in data["legs"] if lg["kind"] == "cruise"]
    assert cruise and all(lg["status"] == "not arrived" and lg["flown_s"] is None
                          for lg in cruise)
    assert any("never arrived at its end point" in r for r in data["reasons"])
    # without -q the reasons and the hint are printed
    capsys.readouterr()
    assert main([str(tmp_path / "fast.yaml"), "-o", str(out)]) == 1
    printed = capsys.readouterr().out
    assert "verdict: FAIL" in printed
    assert "beyond the airframe's envelope (max 10.3 m/s" in printed
    assert "hint: " in printed and "--within-envelope" in printed


def test_cli_within_envelope_replans_and_passes(tmp_path: Path) -> None:
    scenario = _write(tmp_path / "long.yaml", LONG)
    out = tmp_path / "report.html"
    assert main([str(scenario), "-o", str(out), "-q"]) == 1
    data = _report(out)
    assert any("beyond the airframe's envelope" in r for r in data["envelope_reasons"])
    assert main([str(scenario), "-o", str(out), "-q", "--within-envelope"]) == 0
    data = _report(out)
    env = airframe_envelope("quad_x")
    assert data["verdict"] == "pass" and data["hint"] is None
    assert data["within_envelope"]["margin"] == 0.9
    assert data["within_envelope"]["requested_profile"]["max_speed_m_s"] == 50.0
    assert data["profile"]["max_speed_m_s"] == round(0.9 * env.max_speed_m_s, 2)
    assert data["envelope_reasons"] == []


def test_cli_broken_users_yaml_exits_2_without_output(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out" / "report.html"
    assert main([str(DATA / "broken" / "negative_data.yaml"), "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert "negative_data.yaml" in err and "data_mbit" in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()


def test_cli_plan_without_summary_exits_2(
    tmp_path: Path, small_yaml: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    plan_path = tmp_path / "mission.plan"
    assert plan_main([str(small_yaml), "-o", str(plan_path), "-q"]) == 0
    (tmp_path / "mission.summary.json").unlink()
    out = tmp_path / "report.html"
    assert main([str(plan_path), "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "mission.summary.json: no such file" in err and len(err.splitlines()) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mission.plan"]


def test_cli_validates_a_mission_plan(
    tmp_path: Path, planned_files: Path, small_validation: Validation
) -> None:
    out = tmp_path / "report.html"
    assert main([str(planned_files), "-o", str(out), "-q"]) == 0
    data = _report(out)
    assert data["input"] == str(planned_files)
    assert data["verdict"] == "pass"
    assert [lg["planned_s"] for lg in data["legs"]] == [
        round(lg.planned_s, 2) for lg in small_validation.legs
    ]
    assert [u["id"] for u in data["users"]] == [u.id for u in small_validation.users]


def test_cli_wind_and_turbulence(tmp_path: Path, small_yaml: Path) -> None:
    out = tmp_path / "report.html"
    rc = main([str(small_yaml), "-o", str(out), "-q", "--wind", "3@270", "--gusts", "0.5",
               "--turbulence", "light", "--seed", "7", "--max-saturation-s", "0.8"])
    data = _report(out)
    assert rc == (0 if data["verdict"] == "pass" else 1)
    # from the west: the air moves east; planned in the same wind (a users.yaml)
    wind = {"speed_m_s": 3.0, "from_deg": 270.0, "turbulence_m_s": 0.5, "height_m": 60.0}
    assert data["conditions"]["wind"] == pytest.approx(wind)
    assert data["conditions"]["planned_wind"] == wind
    assert data["conditions"]["wind_enu_m_s"] == pytest.approx([3.0, 0.0, 0.0], abs=1e-12)
    assert data["conditions"]["turbulence"] == {
        "wind_20ft_m_s": round(15 * 0.514444, 2), "severity": 3, "seed": 7,
    }
    assert data["limits"]["max_saturation_s"] == 0.8
    assert data["conditions"]["wind_height_m"] == 60.0
    assert any("flown in a steady wind of 3.0 m/s" in n and "SITL gusts of 0.5 m/s" in n
               for n in data["notes"])


def test_cli_arrival_limits(tmp_path: Path, small_yaml: Path) -> None:
    """--arrival-radius, --arrival-speed and --hover-radius reach FlightLimits and the
    report; a hover circle of 1 cm is more than any vehicle holds, and says so."""
    out = tmp_path / "report.html"
    rc = main([str(small_yaml), "-o", str(out), "-q", "--arrival-radius", "0.5",
               "--arrival-speed", "0.3", "--hover-radius", "0.01"])
    data = _report(out)
    assert rc == 1 and data["verdict"] == "fail"
    assert data["limits"]["arrival_radius_m"] == 0.5
    assert data["limits"]["arrival_speed_m_s"] == 0.3
    assert data["limits"]["hover_radius_m"] == 0.01
    drifts = [r for r in data["reasons"] if " drifted " in r]
    assert drifts and all(r.endswith("during the hover (limit 0.01 m)") for r in drifts)
    page = out.read_text(encoding="utf-8")
    assert "within 0.5 m of the leg's end point and below 0.3 m/s" in page
    assert "the vehicle must stay within 0.01 m of the point" in page


@pytest.mark.parametrize(
    "args",
    [
        ["--wind", "3,x"],
        ["--wind", "3"],
        ["--gusts", "-1"],
        ["--arrival-radius", "0"],
        ["--arrival-speed", "x"],
        ["--hover-radius", "-1"],
        ["--wind", "1,2,3,4"],
        ["--turbulence", "gale"],
        ["--airframe", "nope"],
        ["-o", "report.txt"],
        ["--envelope-margin", "1.5"],
    ],
)
def test_cli_bad_arguments_exit_2(tmp_path: Path, small_yaml: Path, args: list[str]) -> None:
    argv = [str(small_yaml), "-o", str(tmp_path / "report.html"), *args]
    with pytest.raises(SystemExit) as info:
        main(argv)
    assert info.value.code == 2
    assert list(tmp_path.iterdir()) == []


def test_cli_help_is_light() -> None:
    """--help needs neither JSBSim nor matplotlib: both are imported inside the command."""
    code = (
        "import sys, planner.cli.validate as v; "
        "print('jsbsim' in sys.modules, 'matplotlib' in sys.modules, 'tqdm' in sys.modules)"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=REPO, check=True)
    assert res.stdout.split() == ["False", "False", "False"]
    res = subprocess.run([sys.executable, "-m", "planner.cli.validate", "--help"],
                         capture_output=True, text=True, cwd=REPO, check=True)
    assert "validate-mission" in res.stdout and "--within-envelope" in res.stdout
    for flag in ("--arrival-radius M", "--arrival-speed M/S", "--hover-radius M"):
        assert flag in res.stdout
