"""The `arducopter` profile and the flight-log readers against real ArduCopter SITL flights.

The reference flight A lives beside the repository (../shared/flightlogs); the tests on
its whole logs skip without it. tests/data/flightlogs holds small fixtures (flight A
cut down by make_fixtures.py there; flights B, C, D flown by bench/bench_calibrate.py
--fly, each as a filtered tlog and dataflash log with its plan and summary; sitl-F
flown by validate-mission --sitl, a tlog with BATTERY_STATUS, for tests/test_energy_flown.py;
sitl-W flown so in 7 m/s from 200 deg, for tests/test_calibrate.py):
the tests on them run in any clone.
`python -m pytest tests/test_flightlog.py -s` prints the predicted-vs-measured table.
"""

from __future__ import annotations

import base64
import json
import lzma
import os
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from planner.cli.validate import main as validate_main
from planner.errors import MissionFileError
from planner.flown.compare import match_log_mission
from planner.flown.logs import read_flight_log
from planner.mavlink.plan_file import load_mission
from planner.motion import (
    PROFILES,
    Stop,
    build_trajectory,
    leg_duration_s,
    travel_time_matrix,
)

FLIGHTLOGS = Path(__file__).resolve().parents[2] / "shared" / "flightlogs"
NAME = "arducopter-sitl-A"
TOLERANCE = 0.05  # the brief: every leg within 5 %

SHARED_MISSING = f"flight log {NAME} not found in {FLIGHTLOGS} (the shared/ folder beside " \
    "the repo)"


@pytest.fixture(scope="module")
def flight() -> dict[str, Any]:
    if not (FLIGHTLOGS / f"{NAME}.result.json").is_file():
        pytest.skip(SHARED_MISSING)
    mission = json.loads((FLIGHTLOGS / f"{NAME}.mission.json").read_text())
    result = json.loads((FLIGHTLOGS / f"{NAME}.result.json").read_text())
    return {"mission": mission, "result": result}


def _hover_points(mission: dict[str, Any]) -> np.ndarray:
    """Waypoints as ENU metres (east, north, up) from home."""
    return np.array([(w["e"], w["n"], float(mission["alt"])) for w in mission["waypoints"]])


def predicted_legs(flight: dict[str, Any]) -> list[tuple[str, float, float]]:
    """(leg, predicted s, measured s): take-off, then each waypoint's flight plus hold."""
    mission, result = flight["mission"], flight["result"]
    profile = PROFILES["arducopter"]
    hover = _hover_points(mission)
    m = travel_time_matrix((0.0, 0.0, 0.0), hover, float(mission["alt"]), profile)
    takeoff = profile.takeoff_overhead_s + float(
        leg_duration_s((0.0, 0.0, float(mission["takeoff_alt"])), profile)
    )
    legs = result["legs"]
    rows = [("take-off", takeoff, float(legs[0]["leg_s"]))]
    for i, wp in enumerate(mission["waypoints"]):
        # Row 0 of the matrix is take-off + climb + first leg; the log times them apart.
        flight_s = m[0, 1] - takeoff if i == 0 else m[i, i + 1]
        rows.append((f"WP{i + 1}", flight_s + wp["hold"], float(legs[i + 1]["leg_s"])))
    return rows


def test_log_is_the_documented_mission(flight: dict[str, Any]) -> None:
    mission, result = flight["mission"], flight["result"]
    assert mission["alt"] == mission["takeoff_alt"] == 50 and mission["speed"] == 10
    assert len(result["legs"]) == len(mission["waypoints"]) + 2  # take-off, WPs, RTL
    for wp, leg in zip(mission["waypoints"], result["legs"][1:-1], strict=True):
        assert leg["hold_s"] == wp["hold"]
    # distances of the log agree with the mission geometry (from above home, 0.1 m rounding)
    prev = np.zeros(2)
    for pt, leg in zip(_hover_points(mission), result["legs"][1:-1], strict=True):
        assert np.linalg.norm(pt[:2] - prev) == pytest.approx(leg["distance_m"], abs=0.15)
        prev = pt[:2]


def test_profile_is_the_autopilot_parameters(flight: dict[str, Any]) -> None:
    """The profile numbers are the parameters the SITL flew with (cm -> m)."""
    params = flight["result"]["params"]
    p = PROFILES["arducopter"]
    assert p.max_speed_m_s == params["WPNAV_SPEED"] / 100
    assert p.max_accel_m_s2 == params["WPNAV_ACCEL"] / 100
    assert p.max_jerk_m_s3 == params["WPNAV_JERK"]
    assert p.climb_speed_m_s == params["WPNAV_SPEED_UP"] / 100
    assert p.descent_speed_m_s == params["WPNAV_SPEED_DN"] / 100
    assert p.vertical_accel_m_s2 == params["WPNAV_ACCEL_Z"] / 100
    assert p.vertical_jerk_m_s3 == params["PSC_JERK_Z"]


def test_takeoff_and_every_leg_within_5_percent(flight: dict[str, Any]) -> None:
    rows = predicted_legs(flight)
    print(f"\n{'leg':9s} {'predicted s':>11s} {'measured s':>11s} {'error':>8s}")
    for name, pred, meas in rows:
        print(f"{name:9s} {pred:11.2f} {meas:11.3f} {100 * (pred - meas) / meas:+7.2f}%")
    for name, pred, meas in rows:
        assert abs(pred - meas) <= TOLERANCE * meas, f"{name}: {pred:.2f} s vs {meas:.3f} s"


def test_trajectory_hold_starts_match_the_log(flight: dict[str, Any]) -> None:
    """The cumulative timeline: each hover starts when the autopilot began the hold."""
    mission, result = flight["mission"], flight["result"]
    hover = _hover_points(mission)
    stops = [
        Stop(f"wp{i + 1}", tuple(pt), w["hold"])
        for i, (pt, w) in enumerate(zip(hover, mission["waypoints"], strict=True))
    ]
    traj = build_trajectory(
        (0.0, 0.0, 0.0), stops, float(mission["alt"]), PROFILES["arducopter"], end="rtl"
    )
    items = [it for it in result["items"] if it["command"] == "NAV_WAYPOINT"]
    for stop, item in zip(stops, items, strict=True):
        measured = item["arrived_autopilot_s"]
        assert abs(traj.arrive_s(stop.id) - measured) <= TOLERANCE * measured


def test_rtl_and_landing_timed_until_disarm(flight: dict[str, Any]) -> None:
    """The RTL leg (return, RTL_LOIT_TIME, descent, LAND_SPEED, landing detection)."""
    mission, result = flight["mission"], flight["result"]
    params = result["params"]
    p = PROFILES["arducopter"]
    assert (p.rtl_alt_m, p.rtl_loiter_s) == (params["RTL_ALT"] / 100,
                                              params["RTL_LOIT_TIME"] / 1000)
    assert (p.land_alt_low_m, p.land_speed_m_s) == (params["LAND_ALT_LOW"] / 100,
                                                     params["LAND_SPEED"] / 100)
    stops = [Stop(f"wp{i + 1}", tuple(pt), w["hold"])
             for i, (pt, w) in enumerate(zip(_hover_points(mission), mission["waypoints"],
                                             strict=True))]
    traj = build_trajectory((0.0, 0.0, 0.0), stops, float(mission["alt"]), p, end="rtl")
    rtl_planned = traj.duration_s - traj.hovers[-1].end_s
    rtl_flown = result["legs"][-1]["leg_s"]
    print(f"\nRTL: predicted {rtl_planned:.2f} s, flown {rtl_flown:.3f} s; mission "
          f"{traj.duration_s:.2f} s vs {result['total_mission_s']:.3f} s (AUTO to disarm)")
    # the mission until disarm within 1 %, the RTL phase within 2 % (0.37 s of the
    # landing detection is fitted on this log, the rest derived from parameters)
    assert traj.duration_s == pytest.approx(result["total_mission_s"], rel=0.01)
    assert rtl_planned == pytest.approx(rtl_flown, rel=0.02)


# --- the dataflash log: the limits the autopilot actually flew ---------------------------


@pytest.fixture(scope="module")
def dataflash(tmp_path_factory: pytest.TempPathFactory) -> dict[str, np.ndarray]:
    """Target (desired) NED velocity/acceleration at 10 Hz from the .bin.xz log."""
    dfreader = pytest.importorskip("pymavlink.DFReader")
    path = FLIGHTLOGS / f"{NAME}.bin.xz"
    if not path.is_file():
        pytest.skip(f"{path} not found")
    binary = tmp_path_factory.mktemp("flightlog") / f"{NAME}.bin"
    binary.write_bytes(lzma.decompress(path.read_bytes()))
    log = dfreader.DFReader_binary(str(binary))
    rows: dict[str, list[list[float]]] = {"PSCN": [], "PSCE": [], "PSCD": []}
    try:
        while (msg := log.recv_match(type=list(rows))) is not None:
            t = msg.get_type()
            axis = t[-1]
            rows[t].append(
                [msg.TimeUS * 1e-6, getattr(msg, f"DV{axis}"), getattr(msg, f"DA{axis}")]
            )
    finally:
        log.close()
    return {k: np.array(v) for k, v in rows.items()}


def _window(data: np.ndarray, t0: float, t1: float) -> np.ndarray:
    return data[(data[:, 0] >= t0) & (data[:, 0] <= t1)]


def test_flown_targets_obey_the_profile(
    flight: dict[str, Any], dataflash: dict[str, np.ndarray]
) -> None:
    """Horizontal target speed, acceleration and jerk peak at 10 m/s, 2.5 m/s^2, 1 m/s^3
    (WPNAV_JERK, not PSC_JERK_XY = 5); the take-off climb at 2.5 m/s and 1 m/s^2."""
    result = flight["result"]
    boot = result["auto_engaged_boot_s"]
    p = PROFILES["arducopter"]
    for item in (it for it in result["items"] if it["command"] == "NAV_WAYPOINT"):
        t0, t1 = boot + item["started_s"], boot + item["arrived_autopilot_s"]
        n, e = _window(dataflash["PSCN"], t0, t1), _window(dataflash["PSCE"], t0, t1)
        speed = np.hypot(n[:, 1], e[:, 1])
        accel = np.hypot(n[:, 2], e[:, 2])
        jerk = np.abs(np.diff(accel)) / np.diff(n[:, 0])
        assert speed.max() == pytest.approx(p.max_speed_m_s, rel=0.01)
        assert accel.max() == pytest.approx(p.max_accel_m_s2, rel=0.01)
        assert jerk.max() == pytest.approx(p.max_jerk_m_s3, rel=0.1)
    takeoff = result["items"][0]
    d = _window(dataflash["PSCD"], boot, boot + takeoff["completed_s"])
    assert (-d[:, 1]).max() == pytest.approx(p.climb_speed_m_s, rel=0.01)
    assert (-d[:, 2]).max() == pytest.approx(p.vertical_accel_m_s2, rel=0.01)


def test_takeoff_ground_phase_is_arming_delay_spool_and_throttle_slew(
    flight: dict[str, Any], dataflash: dict[str, np.ndarray]
) -> None:
    """The climb target starts moving ~3.28 s after AUTO: ARMING_DELAY_SEC 2 s +
    MOT_SPOOL_TIME 0.5 s + MOT_THST_HOVER 0.39 x TKOFF_SLEW_TIME 2 s."""
    result = flight["result"]
    params = result["params"]
    boot = result["auto_engaged_boot_s"]
    expected = 2.0 + 0.5 + params["MOT_THST_HOVER"] * 2.0
    d = _window(dataflash["PSCD"], boot, boot + 10.0)
    moving = d[-d[:, 1] > 0.01, 0]
    assert moving[0] - boot == pytest.approx(expected, abs=0.15)
    assert PROFILES["arducopter"].takeoff_overhead_s >= expected


def test_tlog_reader_reproduces_the_measured_times(flight: dict[str, Any]) -> None:
    """planner.flown.logs on the tlog gives every time the flight's result.json measured."""
    from planner.flown.logs import read_tlog
    from planner.geo import GeoPoint

    result = flight["result"]
    home = GeoPoint(result["home"]["lat"], result["home"]["lon"], result["home"]["alt_amsl"])
    flown = read_tlog(FLIGHTLOGS / f"{NAME}.tlog", home)
    assert flown.t0_boot_s == pytest.approx(result["auto_engaged_boot_s"], abs=1e-6)
    for item in result["items"]:
        assert flown.started[item["seq"]] == pytest.approx(item["started_s"], abs=1e-3)
        assert flown.completed[item["seq"]] == pytest.approx(item["completed_s"], abs=1e-3)
    assert flown.landed_s == pytest.approx(result["landed_s"], abs=1e-3)
    assert flown.disarmed_s == pytest.approx(result["disarmed_s"], abs=1e-3)
    # the path: at 50 m over each waypoint while it holds, back on the ground at the end
    wps = [it for it in result["items"] if it["command"] == "NAV_WAYPOINT"]
    for wp, (e, n, u) in zip(wps, _hover_points(flight["mission"]), strict=True):
        dwell = flown.dwell_s((e, n, u), wp["started_s"], wp["completed_s"])
        assert wp["hold_s"] <= dwell <= wp["hold_s"] + 3.0
    assert abs(flown.pos_enu_m[-1, 2]) < 0.2


# --- every reader against the flight's result.json, on whole logs and on the fixtures ----

DATA = Path(__file__).resolve().parent / "data" / "flightlogs"
READER_TOLERANCE_S = 0.2  # the issue: the readers recover result.json's times within 0.2 s


def _result_a() -> dict[str, Any]:
    return json.loads((DATA / f"{NAME}.result.json").read_text())


def _reader_errors(path: Path) -> dict[str, float]:
    """Largest |read - result.json| per kind of time (s) for one of flight A's logs."""
    from planner.flown.logs import read_flight_log

    result = _result_a()
    flown = read_flight_log(path)
    items = result["items"]
    return {
        "started": max(abs(flown.started[i["seq"]] - i["started_s"]) for i in items),
        "completed": max(abs(flown.completed[i["seq"]] - i["completed_s"]) for i in items),
        "landed": abs(flown.landed_s - result["landed_s"]),
        "disarmed": abs(flown.disarmed_s - result["disarmed_s"]),
    }


@pytest.mark.parametrize("path", [
    pytest.param(FLIGHTLOGS / f"{NAME}.tlog", id="shared-tlog"),
    pytest.param(FLIGHTLOGS / f"{NAME}.bin.xz", id="shared-dataflash"),
])
def test_both_readers_recover_result_json_on_the_whole_logs(path: Path) -> None:
    if not path.is_file():
        pytest.skip(SHARED_MISSING)
    errors = _reader_errors(path)
    print(f"\n{path.name}: " + ", ".join(f"{k} {v * 1000:.0f} ms" for k, v in errors.items()))
    assert max(errors.values()) <= READER_TOLERANCE_S, errors


def test_the_dataflash_log_holds_the_mission_and_its_home() -> None:
    from planner.flown.logs import read_flight_log

    mission = json.loads((DATA / f"{NAME}.mission.json").read_text())
    flown = read_flight_log(DATA / f"{NAME}.bin.xz")
    assert flown.home is not None and flown.home.lat_deg == pytest.approx(mission["home"][0])
    wps = [it for it in flown.items if it.command == 16 and it.seq > 0]
    assert [it.param1 for it in wps] == [w["hold"] for w in mission["waypoints"]]
    speed = next(it for it in flown.items if it.command == 178)
    assert speed.param2 == mission["speed"]


# --- the fixtures (any clone) ---------------------------------------------------------

FLIGHTS = ("sitl-B", "sitl-C", "sitl-D")


@pytest.mark.parametrize("suffix", [".tlog", ".bin.xz"])
def test_fixture_readers_recover_result_json_within_0_2_s(suffix: str) -> None:
    result = _result_a()
    flown = read_flight_log(DATA / f"{NAME}{suffix}")
    for item in result["items"]:
        assert flown.started[item["seq"]] == pytest.approx(item["started_s"], abs=0.2)
        assert flown.completed[item["seq"]] == pytest.approx(item["completed_s"], abs=0.2)
    assert flown.landed_s == pytest.approx(result["landed_s"], abs=0.2)
    assert flown.disarmed_s == pytest.approx(result["disarmed_s"], abs=0.2)
    # the path: on the ground at home at the end, at 50 m and 10 m/s in between
    assert abs(flown.pos_enu_m[-1]).max() < 0.5
    assert flown.pos_enu_m[:, 2].max() == pytest.approx(50.0, abs=1.0)
    assert flown.speed_m_s.max() == pytest.approx(10.0, abs=0.2)


@pytest.mark.parametrize("name", FLIGHTS)
def test_tlog_and_dataflash_of_one_flight_agree(name: str) -> None:
    """Two recorders of one flight (the GCS link and the autopilot's own log)."""
    tlog = read_flight_log(DATA / f"{name}.tlog")
    df = read_flight_log(DATA / f"{name}.bin.xz")
    assert set(tlog.completed) == set(df.completed)
    for seq, t in tlog.completed.items():
        assert df.completed[seq] == pytest.approx(t, abs=0.2)
    assert df.disarmed_s == pytest.approx(tlog.disarmed_s, abs=0.2)
    assert tlog.items == () and len(df.items) > 0  # only the dataflash holds the mission


@pytest.mark.parametrize("name", FLIGHTS)
@pytest.mark.parametrize("suffix", [".tlog", ".bin.xz"])
def test_the_log_matches_its_own_plan_and_no_other(name: str, suffix: str) -> None:
    flown = read_flight_log(DATA / f"{name}{suffix}")
    assert match_log_mission(load_mission(DATA / f"{name}.plan"), flown) == ()
    for other in FLIGHTS:
        if other != name:
            assert match_log_mission(load_mission(DATA / f"{other}.plan"), flown) != ()


@pytest.mark.parametrize("flag", [["--wind", "6@90"], ["--gusts", "2"]])
def test_wind_with_a_log_is_refused_not_ignored(tmp_path: Path, flag: list[str],
                                                capsys: pytest.CaptureFixture[str]) -> None:
    # the log flew in the air it met: a wind on the command line had no effect (issue 26)
    with pytest.raises(SystemExit) as exc:
        validate_main([str(DATA / "sitl-D.plan"), "-o", str(tmp_path / "f.html"), "--log",
                       str(DATA / "sitl-D.tlog"), *flag])
    assert exc.value.code == 2
    assert f"{flag[0]} with --log" in capsys.readouterr().err
    assert not (tmp_path / "f.html").exists()


@pytest.mark.parametrize("suffix", [".tlog", ".bin.xz"])
def test_validate_mission_log_writes_the_flown_report(tmp_path: Path, suffix: str,
                                                      capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "flown.html"
    rc = validate_main([str(DATA / "sitl-D.plan"), "-o", str(out), "--log",
                        str(DATA / f"sitl-D{suffix}")])
    assert rc == 0
    data = json.loads(out.with_suffix(".json").read_text())
    assert data["schema"] == "planner.flown.compare/1" and data["verdict"] == "pass"
    assert [lg["name"] for lg in data["legs"]] == [
        "take-off climb", "leg start -> u1", *(f"leg u{k} -> u{k + 1}" for k in range(1, 6)),
        "return home and landing"]
    for u in data["users"]:
        assert u["satisfied_flown"] and abs(u["error_percent"]) < 2.0
        assert u["flown_arrive_s"] == pytest.approx(u["flown_done_s"] - u["hold_s"])
    assert abs(data["mission"]["error_percent"]) < 1.0
    assert data["notes"] == []  # a plan flown as written: nothing to say of it
    assert "return home and landing" in capsys.readouterr().out
    for f in data["figures"]:  # as wide as the JSBSim report's figures
        png = base64.b64decode(f["png_base64"])
        assert int.from_bytes(png[16:20], "big") == 900, f["name"]


def test_the_flown_report_keeps_validate_missions_notes(tmp_path: Path,
                                                        capsys: pytest.CaptureFixture[str]) -> None:
    """What validate-mission says of how it planned (here: ruckig timing where the
    scenario asks for the paper's) reaches the flown report, not only the JSBSim one."""
    src = tmp_path / "paper-timing.yaml"
    src.write_text((DATA / "sitl-D.yaml").read_text().replace("  end: rtl\n",
                                                             "  end: rtl\n  timing: paper\n"))
    out = tmp_path / "flown.html"
    rc = validate_main([str(src), "-o", str(out), "--log", str(DATA / "sitl-D.tlog")])
    assert rc == 0
    note = ("planned with ruckig timing (the scenario asks for 'paper'; a flight needs a "
            "trajectory)")
    assert json.loads(out.with_suffix(".json").read_text())["notes"] == [note]
    assert f"Notes: {note}".replace("'", "&#x27;") in out.read_text()
    assert f"note: {note}" in capsys.readouterr().out


def _truncated(tmp: Path, src: Path, keep: int) -> Path:
    dst = tmp / src.name
    dst.write_bytes(src.read_bytes()[:keep])
    return dst


@pytest.mark.parametrize("make, message", [
    (lambda t: t / "missing.tlog", "no such log file"),
    (lambda t: (t / "d.tlog").mkdir() or t / "d.tlog", "a directory, not a log file"),
    (lambda t: os.mkfifo(t / "f.tlog") or t / "f.tlog", "not a regular file (a FIFO"),
    (lambda t: (t / "x.tlog").write_text("not a log\n") and t / "x.tlog",
     "not a MAVLink telemetry log"),
    (lambda t: (t / "x.bin").write_bytes(b"\x00" * 4096) and t / "x.bin",
     "not an ArduPilot dataflash log"),
    (lambda t: (t / "e.bin").write_bytes(b"") is not None and t / "e.bin", "empty file"),
    (lambda t: _truncated(t, DATA / "sitl-B.bin.xz", 20_000), "truncated?"),
    (lambda t: _truncated(t, DATA / "sitl-B.tlog", 200_000), "ends before the mission did"),
    (lambda t: DATA / "sitl-C.bin.xz", "holds a different mission"),
    (lambda t: DATA / "sitl-C.tlog", "holds a different mission"),
    (lambda t: t / "flight.csv", "unknown flight log kind"),
    # issue 24: what the field makes of logs
    (lambda t: _truncated(t, DATA / "sitl-B.tlog", 100), "the log ends inside a message: "
     "read up to the last whole one, which ends at byte"),
    (lambda t: (t / "r.bin").write_bytes(bytes(range(7, 256)) * 800) and t / "r.bin",
     "not an ArduPilot dataflash log (no FMT record in its first 65536 bytes)"),
    (lambda t: (t / "b.bin.xz").write_bytes(lzma.compress(bytes(1 << 20)) * 1000)
     and t / "b.bin.xz", "not an ArduPilot dataflash log (no FMT record"),
])
def test_bad_logs_exit_2_naming_the_file(tmp_path: Path, make: Any, message: str,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    log = make(tmp_path)
    out = tmp_path / "flown.html"
    rc = validate_main([str(DATA / "sitl-B.plan"), "-o", str(out), "--log", str(log), "-q"])
    err = capsys.readouterr().err
    assert rc == 2, err
    assert str(log) in err and message in err and "Traceback" not in err
    assert not out.exists() and not out.with_suffix(".json").exists()


def test_reader_errors_are_mission_file_errors(tmp_path: Path) -> None:
    (tmp_path / "x.tlog").write_bytes(bytes(range(256)) * 8)
    with pytest.raises(MissionFileError, match=r"x\.tlog"):
        read_flight_log(tmp_path / "x.tlog")


def test_the_dwell_counts_where_the_link_serves_not_how_fast_the_vehicle_creeps() -> None:
    """PX4's hold as SIH flew it (bench seed 52, u6): in at 3 m/s, 2.2 m past the point,
    creeping back at up to 0.5 m/s. Within 2 m and below 0.5 m/s it "stayed" 2.96 s of a
    6.56 s service; where the link keeps 95 % of its rate (2.7 m for that aerial user)
    it stayed the whole hold. The user is covered when that dwell gives the data at 95 %
    of the rate: 6.56 / 0.95 = 6.91 s."""
    from planner.flown.compare import FlownUser
    from planner.flown.logs import FlownMission

    t = np.arange(0.0, 12.0, 0.05)
    # along x: in at 3 m/s, 2.2 m past the point (x = 0) at 2.4 s, held there 2 s, then
    # creeping back at 0.25 m/s (0.55 m/s for a second at 8-9 s) to 0.3 m by 12 s
    x = np.where(t < 2.4, -5.0 + 3.0 * t, np.where(t < 4.4, 2.2, 2.2 - 0.25 * (t - 4.4)))
    speed = np.where(t < 2.4, 3.0, np.where(t < 4.4, 0.0, 0.25))
    speed[(t >= 8.0) & (t <= 9.0)] = 0.55
    pos = np.column_stack([x, np.zeros_like(t), np.zeros_like(t)])
    flown = FlownMission(0.0, {}, {}, None, None, t, pos, speed, ())
    legacy = flown.dwell_s((0.0, 0.0, 0.0), 0.0, 12.0)  # 2 m, below 0.5 m/s
    radio = flown.dwell_s((0.0, 0.0, 0.0), 0.0, 12.0, radius_m=2.7, speed_m_s=np.inf)
    # by hand, on the 20 Hz samples: the longest slow stretch within 2 m is 9.05-11.95 s
    assert legacy == pytest.approx(11.95 - 9.05)
    assert radio == pytest.approx(11.95 - 0.8)  # within 2.7 m from x = -2.6 at 0.8 s on
    assert legacy < 6.56 < 6.56 / 0.95 < radio

    def user(dwell: float) -> FlownUser:
        return FlownUser("u6", 6, 6.56, 9.56, 132.1, 118.4, 125.0, 118.2, 124.8, dwell,
                         True, True, 2.7)

    assert user(6.56 / 0.95 - 0.1).covered and not user(6.56 / 0.95 - 0.15).covered
    assert user(radio).covered and not user(legacy).covered
