"""calibrate-profile: the closed form equals the planned trajectory, the fit recovers a
known profile, and a profile fitted on some SITL flights predicts another (leave-one-out).
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import re
from pathlib import Path

import pytest
import yaml

from planner.cli.calibrate import main as calibrate_main
from planner.flight.validate import mission_from_summary
from planner.flown.calibrate import (
    FITTED,
    CalibrationLeg,
    fit_profile,
    flight_legs,
    items_from_plan,
    leave_one_out,
    predict_all,
    predict_s,
)
from planner.flown.logs import read_flight_log
from planner.mavlink.plan_file import load_mission
from planner.profiles import PROFILES, profile_with
from planner.wind import CALM, Wind

DATA = Path(__file__).resolve().parent / "data" / "flightlogs"
FLIGHTS = ("sitl-B", "sitl-C", "sitl-D")


def _legs(name: str, suffix: str = ".bin.xz") -> tuple[CalibrationLeg, ...]:
    flown = read_flight_log(DATA / f"{name}{suffix}")
    return flight_legs(flown, flown.items, name)


@pytest.mark.parametrize("name", FLIGHTS)
def test_predicted_legs_add_up_to_the_planned_trajectory(name: str) -> None:
    """predict_s is build_trajectory's timing: the planned mission, leg for leg."""
    plan = load_mission(DATA / f"{name}.plan")
    mission = mission_from_summary(json.loads((DATA / f"{name}.summary.json").read_text()),
                                   plan)
    flown = read_flight_log(DATA / f"{name}.bin.xz", plan.home)
    legs = flight_legs(flown, items_from_plan(plan), name)
    traj = mission.trajectory
    total = sum(predict_s(lg, mission.profile) for lg in legs)
    assert total == pytest.approx(traj.duration_s, abs=0.01)
    arrivals = [traj.arrive_s(uid) + mission.user(uid).hold_s for uid in mission.order]
    t = 0.0
    for lg, done in zip(legs[1:], arrivals, strict=False):
        t_prev = t
        t = done
        assert predict_s(lg, mission.profile) == pytest.approx(t - t_prev if t_prev else
                                                               t - predict_s(legs[0],
                                                                             mission.profile),
                                                               abs=0.01)


def test_all_legs_at_once_are_each_leg_alone_to_the_bit() -> None:
    """predict_all (what the fit's loss uses) groups the waypoint legs by speed and wind;
    on flights in still air and in wind, with every term of the profile switched on, it
    gives what predict_s gives leg by leg."""
    plan = load_mission(DATA / "sitl-W.plan")
    windy = [dataclasses.replace(lg, wind=Wind(7.0, 200.0)) for lg in flight_legs(
        read_flight_log(DATA / "sitl-W.tlog", plan.home), items_from_plan(plan), "sitl-W")]
    legs = [*windy, *(lg for name in FLIGHTS for lg in _legs(name))]
    assert {lg.kind for lg in legs} >= {"takeoff", "cruise", "rtl"}
    assert len({(lg.speed_m_s, lg.wind) for lg in legs if lg.kind == "cruise"}) >= 3
    base = PROFILES["arducopter"]
    for p in (base, profile_with(base, hold_lead_s=0.4, waypoint_turn_s=1.3,
                                 headwind_s_per_m_s=0.2, waypoint_speed_s_per_m_s=0.05)):
        assert list(predict_all(legs, p)) == [predict_s(lg, p) for lg in legs]
    assert len(predict_all([], base)) == 0


def test_the_legs_of_a_log_and_of_its_plan_are_the_same() -> None:
    plan = load_mission(DATA / "sitl-D.plan")
    flown = read_flight_log(DATA / "sitl-D.bin.xz")
    from_log = flight_legs(flown, flown.items)
    from_plan = flight_legs(flown, items_from_plan(plan))
    assert [lg.kind for lg in from_log] == ["takeoff", *["cruise"] * 6, "rtl"]
    for a, b in zip(from_log, from_plan, strict=True):
        assert a.flown_s == b.flown_s and a.hold_s == b.hold_s and a.speed_m_s == b.speed_m_s
        assert a.end_enu_m == pytest.approx(b.end_enu_m, abs=0.5)


@pytest.mark.slow  # a few fits of ~5 s each
def test_the_fit_recovers_a_known_profile_from_its_own_timing() -> None:
    """Legs timed by a known profile (other accel, jerk, climb, overheads): the fit, from
    the arducopter defaults, predicts them to 0.1 % and finds the fields they tell."""
    truth = profile_with(PROFILES["arducopter"], max_accel_m_s2=2.0, max_jerk_m_s3=1.3,
                         climb_speed_m_s=2.0, descent_speed_m_s=1.2, rtl_speed_m_s=8.0,
                         waypoint_overhead_s=1.2, waypoint_turn_s=1.4, takeoff_overhead_s=2.5,
                         land_detect_s=1.0)
    legs = [CalibrationLeg(lg.flight, lg.name, lg.kind, lg.start_enu_m, lg.end_enu_m,
                           lg.speed_m_s, lg.hold_s, predict_s(lg, truth), lg.wind, lg.came_en)
            for name in FLIGHTS for lg in _legs(name)]
    assert sum(lg.came_en is not None for lg in legs) >= 10  # legs that turn at their start
    fit = fit_profile(legs, PROFILES["arducopter"])
    for lg in legs:
        assert predict_s(lg, fit.profile) == pytest.approx(lg.flown_s, rel=1e-3), lg.name
    # three take-off altitudes (30, 80, 60 m) tell the climb from the take-off overhead,
    # the short and long legs the acceleration; jerk and the waypoint overhead trade off
    # (a/j + overhead is what a leg that reaches cruise shows), and so do the RTL speed,
    # descent and landing detection over three RTLs: those are not asserted
    assert fit.profile.climb_speed_m_s == pytest.approx(2.0, rel=0.02)
    assert fit.profile.takeoff_overhead_s == pytest.approx(2.5, abs=0.1)
    assert fit.profile.max_accel_m_s2 == pytest.approx(2.0, rel=0.05)
    # the turn at a hover point, told from the overhead by the legs' mix of headings
    assert fit.profile.waypoint_turn_s == pytest.approx(1.4, abs=0.05)


def test_fit_is_deterministic_and_checks_its_fields() -> None:
    legs = _legs("sitl-B")
    assert fit_profile(legs, PROFILES["arducopter"], max_iter=20).profile == \
        fit_profile(legs, PROFILES["arducopter"], max_iter=20).profile
    with pytest.raises(ValueError, match="cannot fit"):
        fit_profile(legs, PROFILES["arducopter"], fields=("name",))
    with pytest.raises(ValueError, match="no legs"):
        fit_profile([], PROFILES["arducopter"])


@pytest.mark.parametrize("scale", [30.0, 0.02])
def test_a_fit_that_is_no_vehicle_is_named_term_by_term(scale: float) -> None:
    # legs 30 times slower (or 50 times faster) than any copter flies: the fit ran off to
    # an acceleration of 0.0008 (or 2e13) m/s^2 and was written with exit 0 (issue 26)
    from planner.cli.calibrate import fit_problems

    legs = [dataclasses.replace(lg, flown_s=lg.flown_s * scale) for lg in _legs("sitl-B")]
    problems = fit_problems(fit_profile(legs, PROFILES["arducopter"], max_iter=20).profile,
                            in_wind=False)
    assert any(p.startswith("max_accel_m_s2 = ") and "outside 0.01..10000" in p
               for p in problems)
    # the fit of the real flight is a vehicle
    real = fit_profile(_legs("sitl-B"), PROFILES["arducopter"], max_iter=20).profile
    assert fit_problems(real, in_wind=False) == []


@pytest.mark.slow  # a few fits of ~5 s each
def test_leave_one_out_predicts_each_held_out_flight() -> None:
    """The issue's target on flights of other distances, speeds (5-9 m/s) and altitudes
    (30-80 m): each leg within 3 %, the mission total within 2 %."""
    flights = {name: _legs(name) for name in FLIGHTS}
    held = leave_one_out(flights, PROFILES["arducopter"], jobs=2)  # in two processes
    assert [ho.flight for ho in held] == list(FLIGHTS)  # in the flights' order
    for ho in held:
        errors = ho.errors()
        print(f"\n{ho.flight}: worst leg {100 * max(map(abs, errors)):.2f} %, total "
              f"{100 * ho.total_error():+.2f} %")
        assert max(abs(e) for e in errors) <= 0.03
        assert abs(ho.total_error()) <= 0.02
        assert ho.flight not in {lg.flight for lg in ho.fit.legs}  # never fitted on itself
    # where a fit ran changes nothing: the first one again, here
    rest = [lg for name in FLIGHTS[1:] for lg in flights[name]]
    assert fit_profile(rest, PROFILES["arducopter"]).profile == held[0].fit.profile


@pytest.mark.slow  # a few fits of ~5 s each
def test_cli_prints_users_yaml_and_a_profile_block(tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "fitted.yaml"
    rc = calibrate_main(["--log", str(DATA / "sitl-B.bin.xz"), "--log",
                         str(DATA / "sitl-C.tlog"), "--plan", str(DATA / "sitl-B.plan"),
                         "--plan", str(DATA / "sitl-C.plan"), "-o", str(out)])
    text = capsys.readouterr().out
    assert rc == 0
    doc = yaml.safe_load(out.read_text())
    # flights in still air cannot tell the top airspeed: it is not printed as fitted
    assert set(doc["uav"]) == {"profile", "max_accel_m_s2", "max_jerk_m_s3",
                               "climb_speed_m_s", "descent_speed_m_s"}
    assert set(doc["profile"]) == {"name", *(f for f in FITTED if f not in doc["uav"]
                                             and f != "max_airspeed_m_s")}
    assert "leave-one-out" in text and "held out sitl-C.tlog" in text


@pytest.mark.parametrize("args, message", [
    (["--log", str(DATA / "sitl-B.tlog")], "holds no mission"),
    (["--log", str(DATA / "sitl-B.bin.xz"), "--plan", str(DATA / "sitl-C.plan")],
     "holds a different mission"),
    (["--log", str(DATA / "sitl-B.plan")], "unknown flight log kind"),
    (["--log", str(DATA / "sitl-B.bin.xz"), "--profile", "nope"], "unknown vehicle profile"),
])
def test_cli_bad_input_exits_2(args: list[str], message: str,
                               capsys: pytest.CaptureFixture[str]) -> None:
    assert calibrate_main([*args, "-q"]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_legs_flown_in_wind_fit_the_top_airspeed() -> None:
    """Cruise legs timed by a known top airspeed (9.5 m/s) in 6 m/s from the east: the
    fit, from the arducopter profile's 10.3 m/s, finds it; in still air it is left alone."""
    wind = Wind(6.0, 90.0, height_m=0.0)
    truth = profile_with(PROFILES["arducopter"], max_airspeed_m_s=9.5)
    ends = [(200.0, 0.0, 50.0), (200.0, 150.0, 50.0), (0.0, 150.0, 50.0), (-120.0, -80.0, 50.0)]
    legs, here = [], (0.0, 0.0, 50.0)
    for k, end in enumerate(ends):
        leg = CalibrationLeg("windy", f"to {k}", "cruise", here, end, 10.0, 2.0, 1.0, wind)
        legs.append(dataclasses.replace(leg, flown_s=predict_s(leg, truth)))
        here = end
    fit = fit_profile(legs, PROFILES["arducopter"], fields=("max_airspeed_m_s",))
    assert fit.profile.max_airspeed_m_s == pytest.approx(9.5, rel=2e-3)
    calm = [dataclasses.replace(lg, wind=CALM) for lg in legs]
    assert fit_profile(calm, PROFILES["arducopter"]).profile.max_airspeed_m_s == 10.3
    # the first leg, straight into the wind, is slower than in calm air by the truth
    assert predict_s(legs[0], truth) > predict_s(calm[0], truth) + 10.0


def _before_errors(out: str) -> dict[str, float]:
    """leg -> the starting profile's error (%) in calibrate-profile's first table."""
    rows = re.findall(r"^\S+\s+(.+?)\s+[\d.]+\s+[\d.]+\s+([+-][\d.]+)%\s+[\d.]+\s+"
                      r"[+-][\d.]+%$", out, flags=re.M)
    return {leg: float(err) for leg, err in rows}


def test_a_flight_in_wind_is_timed_in_the_wind_its_plan_was_made_for(
        capsys: pytest.CaptureFixture[str]) -> None:
    """sitl-W: the example planned in 7 m/s from 200 deg and flown by validate-mission
    --sitl in that wind (SIM_WIND_SPD 7, SIM_WIND_DIR 200; planned 200.52 s, flown
    201.05 s). Without --wind, its plan's summary gives the wind, and the arducopter
    profile predicts every leg within 2 %; timed in still air, the legs into the wind come
    out 14-30 % short, and a fit would make the vehicle slow."""
    args = ["--log", str(DATA / "sitl-W.tlog"), "--plan", str(DATA / "sitl-W.plan")]
    assert calibrate_main(args) == 0
    out, err = capsys.readouterr()
    assert "7 m/s from 200 deg" in err and "sitl-W.summary.json" in err
    planned = _before_errors(out)
    assert len(planned) == 5 and max(abs(e) for e in planned.values()) < 2.0, planned
    assert "max_airspeed_m_s" in yaml.safe_load(out.split("\n\n")[0])["uav"]  # in wind
    assert calibrate_main([*args, "--wind", "0"]) == 0
    out, err = capsys.readouterr()
    assert "legs timed in the wind" not in err
    still = _before_errors(out)
    assert still.keys() == planned.keys() and min(still.values()) < -10.0, still


def test_a_broken_summary_beside_the_plan_is_named_and_wind_skips_it(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    for suffix in (".plan", ".tlog"):
        (tmp_path / f"sitl-W{suffix}").write_bytes((DATA / f"sitl-W{suffix}").read_bytes())
    summary = json.loads((DATA / "sitl-W.summary.json").read_text())
    summary["wind"]["speed_m_s"] = "fast"
    (tmp_path / "sitl-W.summary.json").write_text(json.dumps(summary))
    args = ["--log", str(tmp_path / "sitl-W.tlog"), "--plan", str(tmp_path / "sitl-W.plan"),
            "-q", "-o", str(tmp_path / "fit.yaml")]
    assert calibrate_main(args) == 2
    err = capsys.readouterr().err
    assert "sitl-W.summary.json: wind.speed_m_s: expected a finite number" in err
    assert "--wind gives it instead" in err and "Traceback" not in err
    assert not (tmp_path / "fit.yaml").exists()
    assert calibrate_main([*args, "--wind", "7@200"]) == 0
    assert "max_airspeed_m_s" in yaml.safe_load((tmp_path / "fit.yaml").read_text())["uav"]


def test_a_px4_hold_is_predicted_without_its_braking_lead() -> None:
    # PX4's hold runs from the acceptance radius: param1 = service + hold_lead_s, and the
    # leg (previous completion to this one) is the flight to rest plus the service alone
    px4 = PROFILES["px4"]
    move = predict_s(CalibrationLeg("f", "m", "cruise", (0.0, 0.0, 50.0), (80.0, 0.0, 50.0),
                                    8.0, 0.0, 1.0), px4)
    held = CalibrationLeg("f", "h", "cruise", (0.0, 0.0, 50.0), (80.0, 0.0, 50.0), 8.0,
                          4.0 + px4.hold_lead_s, 1.0)
    assert predict_s(held, px4) == pytest.approx(move + 4.0, abs=1e-9)
    # ArduCopter holds from rest: its param1 is all service
    ardu = PROFILES["arducopter"]
    assert ardu.hold_lead_s == 0.0
    assert predict_s(dataclasses.replace(held, hold_s=4.0), ardu) == pytest.approx(
        predict_s(dataclasses.replace(held, hold_s=0.0), ardu) + 4.0, abs=1e-9)


def test_cli_keeps_a_field_at_the_profiles_value_on_px4_ulogs(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # calibrate-profile on real PX4 SIH mission flights (ULogs, their plans beside them):
    # a --keep field is printed at the px4 profile's value, the others are fitted
    out = tmp_path / "fitted.yaml"
    logs = [a for n in ("px4-sih-A", "px4-sih-B")
            for a in ("--log", str(DATA / f"{n}.ulg"), "--plan", str(DATA / f"{n}.plan"))]
    assert calibrate_main([*logs, "--profile", "px4", "--keep", "climb_speed_m_s",
                           "--keep", "land_detect_s", "-o", str(out), "-q"]) == 0
    doc = yaml.safe_load(out.read_text())
    px4 = PROFILES["px4"]
    assert doc["uav"]["climb_speed_m_s"] == pytest.approx(px4.climb_speed_m_s, abs=1e-3)
    assert doc["profile"]["land_detect_s"] == pytest.approx(px4.land_detect_s, abs=1e-3)
    assert doc["uav"]["max_accel_m_s2"] != pytest.approx(px4.max_accel_m_s2, abs=1e-3)
    assert calibrate_main([*logs, "--keep", "airframe", "-q"]) == 2
    assert "--keep: airframe is not fitted" in capsys.readouterr().err


def _ulog_legs_by_pyulog(path: Path) -> list[float]:
    """The legs of a PX4 mission flight straight from its uORB topics (pyulog, not our
    reader): t0 the first mission_result once vehicle_status says armed (arming_state 2)
    in AUTO.MISSION (nav_state 3); each navigation item done at its first seq_reached;
    the last leg to the disarm. Item 1 (DO_CHANGE_SPEED) is reached with the take-off."""
    import numpy as np
    from pyulog import ULog

    log = ULog(str(path), message_name_filter_list=["mission_result", "vehicle_status"])
    d = {x.name: x.data for x in log.data_list}
    vs, mr = d["vehicle_status"], d["mission_result"]
    flying = (vs["arming_state"] == 2) & (vs["nav_state"] == 3)
    t_auto = vs["timestamp"][np.argmax(flying)]
    t_disarm = vs["timestamp"][np.flatnonzero(vs["arming_state"] == 2)[-1] + 1]
    t0 = mr["timestamp"][np.argmax(mr["timestamp"] >= t_auto)]
    reached: dict[int, int] = {}
    for t, seq in zip(mr["timestamp"], mr["seq_reached"], strict=True):
        if seq >= 0 and t >= t0:
            reached.setdefault(int(seq), int(t))
    ends = [t0, *(reached[k] for k in sorted(reached) if k != 1), t_disarm]
    return [(b - a) / 1e6 for a, b in itertools.pairwise(ends)]


def test_cli_on_px4_ulogs_reads_each_leg_as_pyulog_does(
        capsys: pytest.CaptureFixture[str]) -> None:
    """calibrate-profile on the two vendored PX4 SIH ULogs (with their plans): every flown
    leg it fits is the one PX4's own topics give (pyulog, by hand above) within 20 ms, the
    legs add up to both flights' start-to-disarm, each flight is judged on a fit of the
    other, and the ULogs' battery-less flights leave the power terms unfitted."""
    logs = [a for n in ("px4-sih-A", "px4-sih-B")
            for a in ("--log", str(DATA / f"{n}.ulg"), "--plan", str(DATA / f"{n}.plan"))]
    assert calibrate_main([*logs, "--profile", "px4"]) == 0
    out = capsys.readouterr().out
    own = out.split("fitted on all 2 flight(s)")[1].split("leave-one-out")[0]
    rows: dict[str, list[float]] = {}
    for line in own.splitlines():
        if line.startswith("px4-sih-"):
            name, rest = line.split(maxsplit=1)
            rows.setdefault(name, []).append(float(rest.rsplit(maxsplit=5)[1]))
    total = 0.0
    for name in ("px4-sih-A", "px4-sih-B"):
        want = _ulog_legs_by_pyulog(DATA / f"{name}.ulg")
        # take-off, one leg per user (A three, B two), RTL and landing
        assert len(want) == {"px4-sih-A": 5, "px4-sih-B": 4}[name]
        assert rows[f"{name}.ulg"] == pytest.approx(want, abs=0.02), name
        total += sum(want)
    assert f"all legs: flown {total:.2f} s" in out
    assert "held out px4-sih-A.ulg" in out and "held out px4-sih-B.ulg" in out
    assert "power: no log holds the battery; the power terms are not fitted" in out
