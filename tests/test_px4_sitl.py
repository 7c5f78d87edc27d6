"""Missions flown on PX4 SITL (SIH): `validate-mission --sitl` with a px4 plan.

The tests marked `sitl` run when PX4_SITL_DIR names a PX4 SITL build folder
(PX4-Autopilot/build/px4_sitl_default; docs/sitl.md says how to build one) and are
skipped otherwise; each flight boots a fresh PX4 at the example's origin, at a speed-up
of 10 in lockstep, and takes about half a minute of wall time. They check that the
flight happens and is reported (upload verified, every served user's flown times, read
from PX4's own ULog by PX4's clock, nothing left running); the example planned with the
fitted px4 profile is also checked against the plan's times, within what the benchmark
measured (docs/results/px4-sitl.md). The quick tests without a PX4 check what needs
none: the run folder's parameters, the build folder check, and the refusals (exit 2).
"""

from __future__ import annotations

import itertools
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

from planner.cli.plan import main as plan_main
from planner.cli.validate import main as validate_main
from planner.flown.logs import read_ulog
from planner.flown.px4 import PX4_ENV, _rc_params, build_problem
from planner.geo import GeoPoint
from planner.mavlink.plan_file import load_mission

REPO = Path(__file__).resolve().parents[1]
EXAMPLE = REPO / "missions" / "example.yaml"
BUILD = os.environ.get(PX4_ENV, "")
HAVE_PX4 = bool(BUILD) and build_problem(Path(BUILD)) is None
Flown = tuple[int, dict[str, Any], Path, set[int]]  # exit code, report, ULog, px4 pids before

needs_px4 = pytest.mark.skipif(not HAVE_PX4, reason=f"{PX4_ENV} does not name a PX4 SITL "
                               "build folder (make px4_sitl_default; docs/sitl.md)")


def _px4_pids() -> set[int]:
    """Processes running this build's bin/px4 (by their executable, not their name)."""
    exe = (Path(BUILD) / "bin" / "px4").resolve()
    pids = set()
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                if Path(os.readlink(entry / "exe")) == exe:
                    pids.add(int(entry.name))
            except OSError:  # gone, or not ours to read
                continue
    return pids


@pytest.fixture(scope="module")
def px4_plan(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """missions/example.yaml planned for PX4: its home is the scenario's origin."""
    plan = tmp_path_factory.mktemp("px4plan") / "mission.plan"
    assert plan_main([str(EXAMPLE), "-o", str(plan), "--autopilot", "px4", "-q"]) == 0
    return plan


# --- without a PX4 ---------------------------------------------------------------------


def test_the_home_goes_into_px4_rc_params_as_px4_reads_it() -> None:
    # deg x 1e7 as whole integers: "1.49165e+09" would be read as 1 (the first flight
    # of this code started at 0.0000001 deg east and PX4 refused the mission as too far)
    text = _rc_params(GeoPoint(-35.363262, 149.165237, 584.0), {"COM_DISARM_LAND": 2,
                                                                 "MPC_XY_CRUISE": 7.5})
    assert text.splitlines() == ["param set SIH_LOC_LAT0 -353632620",
                                 "param set SIH_LOC_LON0 1491652370",
                                 "param set SIH_LOC_H0 584.0",
                                 "param set COM_DISARM_LAND 2",
                                 "param set MPC_XY_CRUISE 7.5"]


def test_a_folder_that_is_not_a_px4_build_is_named(tmp_path: Path) -> None:
    assert "no such folder" in str(build_problem(tmp_path / "nope"))
    assert "no executable bin/px4" in str(build_problem(tmp_path))
    (tmp_path / "bin").mkdir()
    (tmp_path / "bin" / "px4").write_text("#!/bin/sh\n")
    (tmp_path / "bin" / "px4").chmod(0o755)
    assert "no etc/init.d-posix/rcS" in str(build_problem(tmp_path))


@pytest.mark.parametrize(("extra", "env", "message"), [
    (["--sitl"], None, f"set {PX4_ENV}"),
    (["--sitl"], "/nonexistent/build", "/nonexistent/build: no such folder"),
    (["--sitl", "/nonexistent/build"], None, "/nonexistent/build: no such folder"),
    (["--sitl", "/nonexistent/build", "--autopilot", "ardupilot"], None,
     "a px4 mission, not ardupilot"),
    (["--sitl", "--tlog", "x.tlog"], None, "--ulog"),
    (["--sitl", "--dataflash", "x.BIN"], None, "--dataflash: ArduCopter's log"),
])
def test_a_px4_flight_that_cannot_start_exits_2_and_writes_nothing(
        px4_plan: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str], extra: list[str], env: str | None,
        message: str) -> None:
    if env is None:
        monkeypatch.delenv(PX4_ENV, raising=False)
    else:
        monkeypatch.setenv(PX4_ENV, env)
    out = tmp_path / "flown.html"
    assert validate_main([str(px4_plan), "-o", str(out), "-q", *extra]) == 2
    assert message in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_px4_sih_refuses_a_wind(px4_plan: Path, tmp_path: Path,
                                capsys: pytest.CaptureFixture[str]) -> None:
    """SIH v1.14 has no wind model: a flight in wind would be reported as if in still air."""
    build = tmp_path / "build"
    for part in ("bin", "etc/init.d-posix", "rootfs"):
        (build / part).mkdir(parents=True)
    (build / "bin" / "px4").write_text("#!/bin/sh\nexit 1\n")
    (build / "bin" / "px4").chmod(0o755)
    (build / "etc" / "init.d-posix" / "rcS").write_text("")
    out = tmp_path / "out" / "flown.html"
    out.parent.mkdir()
    assert validate_main([str(px4_plan), "-o", str(out), "-q", "--sitl", str(build),
                          "--wind", "5@90"]) == 2
    assert "PX4 SIH (v1.14) simulates no wind" in capsys.readouterr().err
    assert list(out.parent.iterdir()) == []


def test_a_px4_plan_that_leaves_its_own_geofence_is_not_flown(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """PX4 holds at a fence breach (GF_ACTION 2): on SIH a plan whose users lie outside
    its 30 m fence took off, held at the fence and never ended (360 s of simulated time
    until validate-mission gave up). Now it is refused before PX4 starts (exit 2)."""
    from dataclasses import replace

    from planner.mavlink.plan_file import FenceCircle, save_mission

    build = tmp_path / "build"  # never started
    for part in ("bin", "etc/init.d-posix", "rootfs"):
        (build / part).mkdir(parents=True)
    (build / "bin" / "px4").write_text("#!/bin/sh\nexit 1\n")
    (build / "bin" / "px4").chmod(0o755)
    (build / "etc" / "init.d-posix" / "rcS").write_text("")
    plan = load_mission(REPO / "tests" / "data" / "flightlogs" / "px4-sih-A.plan")
    h = plan.home
    src = tmp_path / "in" / "tight.plan"
    src.parent.mkdir()
    save_mission(replace(plan, fence_circles=(FenceCircle(h.lat_deg, h.lon_deg, 30.0),)), src)
    src.with_name("tight.summary.json").write_text(
        (REPO / "tests" / "data" / "flightlogs" / "px4-sih-A.summary.json").read_text())
    out = tmp_path / "out" / "flown.html"
    out.parent.mkdir()
    assert validate_main([str(src), "-o", str(out), "-q", "--sitl", str(build)]) == 2
    err = capsys.readouterr().err
    assert "leaves the geofence" in err and "GF_ACTION 2" in err
    assert list(out.parent.iterdir()) == []


# --- on PX4 SITL -----------------------------------------------------------------------


@pytest.fixture(scope="module")
def px4_flown(px4_plan: Path) -> Flown:
    """The example flown once on PX4 SIH: (exit code, report JSON, its ULog, px4 pids
    running before the flight)."""
    before = _px4_pids()
    report = px4_plan.with_name("flown.html")
    rc = validate_main([str(px4_plan), "-o", str(report), "--sitl", BUILD, "-q"])
    data = json.loads(report.with_suffix(".json").read_text())
    return rc, data, report.with_suffix(".ulg"), before


@pytest.mark.sitl
@needs_px4
def test_the_example_is_flown_and_reported(px4_flown: Flown) -> None:
    rc, data, _, _ = px4_flown
    assert rc in (0, 1), rc  # flown and reported; pass or fail is the px4 profile's matter
    assert data["autopilot"] == "PX4 SITL (SIH)"
    assert len(data["users"]) == data["satisfied_planned"] == 4
    for u in data["users"]:
        assert u["flown_done_s"] is not None and u["flown_arrive_s"] is not None, u["id"]
        assert u["dwell_s"] is not None, u["id"]
    m = data["mission"]
    assert m["flown_s"] is not None and m["landed_s"] is not None
    assert 0.0 < m["flown_s"] - m["landed_s"] < 10.0  # PX4 disarms ~2 s after landing
    assert not any("never completed" in r or "did not end" in r for r in data["reasons"])
    for leg in data["legs"]:
        assert leg["flown_s"] is not None and leg["flown_s"] > 0.0, leg["name"]


@pytest.mark.sitl
@needs_px4
def test_the_upload_was_ours_and_verified(px4_flown: Flown) -> None:
    up = px4_flown[1]["extra"]["upload"]
    assert up["ok"] and up["verified"] is True and up["mismatches"] == []
    assert up["vehicle_autopilot"] == "MAV_AUTOPILOT_PX4" and up["dialect"] == "px4"
    assert up["items_sent"] == 7  # take-off, speed, four waypoints, RTL: no home item


@pytest.mark.sitl
@needs_px4
def test_the_times_are_px4s_own_from_its_ulog(px4_plan: Path,
                                             px4_flown: Flown) -> None:
    _, data, ulog, _ = px4_flown
    assert data["tlog"] == str(ulog) and ulog.is_file()
    assert data["extra"]["log_kind"] == "ulog"
    plan = load_mission(px4_plan)
    flown = read_ulog(ulog)  # its own home_position: where SIH was put
    assert flown.home is not None
    assert abs(flown.home.lat_deg - plan.home.lat_deg) < 2e-5  # ~2 m
    assert abs(flown.home.lon_deg - plan.home.lon_deg) < 2e-5
    assert abs(flown.home.alt_amsl_m - plan.home.alt_amsl_m) < 3.0
    # by PX4's clock: the mission starts after the boot, and the ULog's mission (start
    # to disarm) is the flight the commanding link timed by MAVLink time_boot_ms
    assert flown.t0_boot_s > 5.0
    assert flown.disarmed_s is not None
    assert abs(flown.disarmed_s - data["extra"]["sim_duration_s"]) < 3.0
    again = read_ulog(ulog, plan.home)
    for u in data["users"]:
        assert again.completed[u["seq"]] == pytest.approx(u["flown_done_s"], abs=0.01)


@pytest.mark.sitl
@needs_px4
def test_no_px4_is_left_running(px4_flown: Flown) -> None:
    assert _px4_pids() <= px4_flown[3]


@pytest.mark.sitl
@needs_px4
def test_ctrl_c_in_flight_stops_px4(px4_plan: Path, tmp_path: Path) -> None:
    """SIGINT to validate-mission while PX4 flies: exit 130, PX4 stopped, nothing written."""
    before = _px4_pids()
    out = tmp_path / "flown.html"
    proc = subprocess.Popen([sys.executable, "-m", "planner.cli.validate", str(px4_plan),
                             "-o", str(out), "--sitl", BUILD], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while not _px4_pids() - before:
        assert proc.poll() is None and time.monotonic() < deadline, "PX4 did not start"
        time.sleep(0.2)
    time.sleep(8.0)  # booted, and on the link: connected, waiting for a fix or flying
    assert proc.poll() is None, "finished before the signal"
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    # a SIGINT during the upload adds what the vehicle holds now (the restore's note)
    lines = err.rstrip().splitlines()
    assert "interrupted" in lines and "Traceback" not in err, err
    assert all(ln.startswith("note: ") for ln in lines[lines.index("interrupted") + 1:]), err
    assert _px4_pids() <= before
    assert list(tmp_path.iterdir()) == []


@pytest.mark.sitl
@needs_px4
def test_the_px4_profile_plan_is_flown_as_planned(tmp_path: Path) -> None:
    """The example with the fitted px4 profile (at PX4's own cruise speed, with the hold
    lead) on PX4 SIH: every waypoint carries NAV_ACC_RAD and the lead, every promised user
    is done in time, and the flight is within what the benchmark measured (completions
    within max(5 %, 3 s), the total within 5 %; docs/results/px4-sitl.md); most users'
    dwell covers their data (the benchmark: 48 of 52)."""
    import yaml

    doc = yaml.safe_load(EXAMPLE.read_text())
    doc["uav"] |= {"profile": "px4", "speed_m_s": 8}
    src = tmp_path / "px4.yaml"
    src.write_text(yaml.safe_dump(doc))
    plan = tmp_path / "px4.plan"
    assert plan_main([str(src), "-o", str(plan), "--autopilot", "px4", "-q"]) == 0
    summary = json.loads(plan.with_suffix(".summary.json").read_text())
    wps = [it for it in load_mission(plan).items if it.command == 16]
    data = {u["id"]: u["data_s"] for u in summary["users"]}
    for it, uid in zip(wps, summary["order"], strict=True):
        assert it.params[1] == 2.0 and it.params[0] == pytest.approx(data[uid] + 3.0)
    report = tmp_path / "flown.html"
    rc = validate_main([str(plan), "-o", str(report), "--sitl", BUILD, "-q", "--speedup", "5"])
    flown = json.loads(report.with_suffix(".json").read_text())
    assert rc in (0, 1), rc
    assert flown["satisfied_flown"] == flown["satisfied_planned"] == len(wps)
    for u in flown["users"]:
        assert abs(u["flown_done_s"] - u["planned_done_s"]) <= max(
            0.05 * u["planned_done_s"], 3.0), u["id"]
    assert abs(flown["mission"]["error_percent"]) <= 5.0
    covered = [u for u in flown["users"] if u["dwell_s"] + 0.1 >= u["data_s"]]
    assert len(covered) >= len(wps) - 1


# --- fence, rally and monitor-mission on PX4 SITL --------------------------------------

DATA = REPO / "tests" / "data" / "flightlogs"
# what read_ulog reads, at rates that keep a 2-minute flight's ULog small (make_px4_ulogs.py)
SMALL_ULOG = {"vehicle_status": 0, "home_position": 0, "mission_result": 0,
              "vehicle_land_detected": 0, "vehicle_local_position": 1000,
              "vehicle_global_position": 200}


def _fenced(plan: Any) -> Any:
    """`plan` with an inclusion circle of 400 m around home, an exclusion triangle 250 m
    south-west of it (off every path of the vendored plans) and a rally point 40 m above
    a spot 55 m north-west of home."""
    from dataclasses import replace

    from planner.mavlink.plan_file import FenceCircle, FencePolygon

    h = plan.home
    tri = ((h.lat_deg - 0.0025, h.lon_deg - 0.0030), (h.lat_deg - 0.0025, h.lon_deg - 0.0020),
           (h.lat_deg - 0.0018, h.lon_deg - 0.0025))
    return replace(plan, fence_circles=(FenceCircle(h.lat_deg, h.lon_deg, 400.0, True),),
                   fence_polygons=(FencePolygon(tri, False),),
                   rally_points=(GeoPoint(h.lat_deg + 5e-4, h.lon_deg - 5e-4,
                                          h.alt_amsl_m + 40.0),))


@pytest.mark.sitl
@needs_px4
def test_px4_takes_a_fence_and_rally_points_and_gives_them_back(px4_plan: Path) -> None:
    """Upload with fence and rally to PX4 SIH, read back on another link: PX4 v1.14 sends
    the fence / rally items of a download as mission_type 0 (the download stalled at fence
    item 0 before) and every rally point as GLOBAL_INT; both verify and round-trip."""
    from planner.flown.px4 import run_px4_sitl
    from planner.mavlink.upload import download_mission, upload_mission

    plan = _fenced(load_mission(px4_plan))
    with run_px4_sitl(BUILD, home=plan.home, speedup=1) as px4:
        report = upload_mission(px4.url("api"), plan)
        notes: list[str] = []
        back = download_mission(px4.url("gcs"), notes=notes)  # a second peer, a second link
    assert report.ok and report.verified and report.mismatches == ()
    assert report.vehicle_autopilot == "MAV_AUTOPILOT_PX4" and report.storage_model == "px4"
    assert (report.items_sent, report.fence_items_sent, report.rally_items_sent) == (7, 4, 1)
    assert back.autopilot == "px4" and len(back.items) == 7
    # the home PX4 reports (HOME_POSITION), not the first item's position at 0 m AMSL;
    # SIH moves its home's altitude by up to 2 m while its GPS settles (planner.flown.logs)
    assert abs(back.home.lat_deg - plan.home.lat_deg) < 1e-5
    assert abs(back.home.lon_deg - plan.home.lon_deg) < 1e-5
    assert back.home.alt_amsl_m == pytest.approx(plan.home.alt_amsl_m, abs=3.0)
    assert back.fence_circles == plan.fence_circles
    assert len(back.fence_polygons) == 1 and not back.fence_polygons[0].inclusion
    for (a, b), (c, d) in zip(back.fence_polygons[0].vertices, plan.fence_polygons[0].vertices,
                              strict=True):
        assert abs(a - c) < 1e-7 and abs(b - d) < 1e-7
    (r,) = back.rally_points
    assert abs(r.lat_deg - plan.rally_points[0].lat_deg) < 1e-7
    assert r.alt_amsl_m - back.home.alt_amsl_m == pytest.approx(40.0)  # above home, as sent
    assert any("without their altitude frame" in n for n in notes)


@pytest.mark.sitl
@needs_px4
def test_monitor_mission_follows_a_px4_flight_read_only(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    """monitor-mission on the API link's default port (udpin 14540 + N), never sending,
    while the mission (the vendored px4-sih-A plan with a fence and a rally point) is
    uploaded on the payload link and flown from the GCS link: every user's line, the
    report, and the times PX4's own ULog gives for the same flight: the legs between
    users within 0.3 s; the start and the disarm are seen by the 1 Hz heartbeat (PX4 v1.14
    sends no text at either), so the take-off, the return and every time from the start
    within 2.5 s (0.7-0.8 s late at a load of 1.5, the disarm 1.58 s late at 5)."""
    import threading

    from pymavlink import mavutil

    from planner.cli.monitor import main as monitor_main
    from planner.flown.px4 import fly_in_px4, free_px4_instance, run_px4_sitl
    from planner.mavlink.plan_file import save_mission

    plan_path = tmp_path / "fenced.plan"
    plan = _fenced(load_mission(DATA / "px4-sih-A.plan"))
    save_mission(plan, plan_path)
    summary = (DATA / "px4-sih-A.summary.json").read_text()
    plan_path.with_name("fenced.summary.json").write_text(summary)
    written: list[Any] = []
    real_write = mavutil.mavudp.write

    def spy(self: Any, buf: bytes) -> Any:
        written.append(self.port.getsockname())
        return real_write(self, buf)

    monkeypatch.setattr(mavutil.mavudp, "write", spy)
    inst = free_px4_instance()
    port = 14540 + inst
    out = tmp_path / "monitored.html"
    result: dict[str, int] = {}
    monitor = threading.Thread(target=lambda: result.update(rc=monitor_main(
        ["--connect", f"udpin:127.0.0.1:{port}", "--plan", str(plan_path), "-o", str(out),
         "--idle-timeout", "120"])), daemon=True)
    monitor.start()  # listening before PX4 boots: it sees the vehicle disarmed first
    with run_px4_sitl(BUILD, home=plan.home, speedup=5, instance=inst,
                      logger_topics=SMALL_ULOG) as px4:
        flight = fly_in_px4(plan, px4, tmp_path / "flight.ulg",
                            expected_s=json.loads(summary)["mission_duration_s"],
                            command_link="gcs", upload_link="payload")
    monitor.join(timeout=60)
    err = capsys.readouterr()
    assert result.get("rc") in (0, 1), err.err  # flown and reported
    assert flight.upload.verified and flight.upload.fence_items_sent == 4
    assert not [a for a in written if a[1] == port]  # not one byte from the monitor's port
    data = json.loads(out.with_suffix(".json").read_text())
    assert data["extra"]["monitor"] == f"udpin:127.0.0.1:{port}"
    assert len(data["users"]) == 3 and "partial" not in data["extra"]
    lines = [ln for ln in err.out.splitlines() if " served at " in ln]
    assert len(lines) == 3
    ulog = read_ulog(flight.ulog, plan.home)
    for u in data["users"]:
        assert u["flown_done_s"] == pytest.approx(ulog.completed[u["seq"]], abs=2.5), u["id"]
    flown_legs = [leg["flown_s"] for leg in data["legs"]]
    ends = [ulog.completed[0], *(ulog.completed[u["seq"]] for u in data["users"]),
            ulog.disarmed_s]
    ulog_legs = [b - a for a, b in itertools.pairwise([0.0, *ends])]
    for name, got, want in zip([leg["name"] for leg in data["legs"]], flown_legs, ulog_legs,
                               strict=True):
        # the start and the disarm by the 1 Hz heartbeat, the completions by
        # MISSION_ITEM_REACHED as they come
        tol = 0.3 if name.startswith("leg ") else 2.5
        assert got == pytest.approx(want, abs=tol), name
