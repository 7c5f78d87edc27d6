"""PX4 ULog (.ulg) flight logs: `read_ulog` through pyulog.

Besides the real PX4 flights of tests/test_px4_ulog.py, ULogs are written here by
tests/ulog_writer.py (from the ULog spec, not with pyulog) from real ArduCopter SITL
flights: each dataflash event becomes the uORB message PX4 publishes for it
(mission_result when an item becomes current or is reached, vehicle_status at arming and
disarm, vehicle_land_detected, vehicle_global_position and vehicle_local_position from
POS and XKF1, home_position from ORGN, battery_status from BAT). The reader must then
give the dataflash reader's times, path and battery: what it checks is the PX4 topics,
fields, clock and the mission-mode rule, not PX4's own flying.
"""

from __future__ import annotations

import contextlib
import io
import json
import lzma
import shutil
from pathlib import Path

import numpy as np
import pytest
from ulog_writer import ULogWriter

from planner.cli.validate import main as validate_main
from planner.errors import MissionFileError
from planner.flown.compare import energy_unavailable, flown_energy, match_log_mission
from planner.flown.logs import read_dataflash, read_flight_log, read_ulog
from planner.mavlink.plan_file import load_mission

DATA = Path(__file__).parent / "data" / "flightlogs"
_DISARMED, _ARMED = 1, 2  # VehicleStatus.msg arming_state
_MISSION, _LOITER = 3, 4  # VehicleStatus.msg nav_state


def _dataflash_to_ulog(src: Path, dst: Path, *, mission_mode: bool = True,
                       home: bool = True, battery: bool = True,
                       sih_battery: bool = False) -> Path:
    """A ULog of the flight in the ArduPilot dataflash log `src` (see the module docstring)."""
    from pymavlink import DFReader

    plain = dst.with_suffix(".bin")
    with lzma.open(src) as fi, plain.open("wb") as fo:
        shutil.copyfileobj(fi, fo)
    w = ULogWriter()
    armed, nav, current, reached = _DISARMED, _LOITER, 0, -1
    with contextlib.redirect_stdout(io.StringIO()):
        log = DFReader.DFReader_binary(str(plain), zero_time_base=True)
        while (m := log.recv_match(type=["MSG", "EV", "POS", "XKF1", "ORGN", "BAT"])) \
                is not None:
            t = int(m.TimeUS)
            kind = m.get_type()
            text = str(m.Message) if kind == "MSG" else ""
            if text:
                w.text(t, text)  # PX4 logs its own strings; these are ArduPilot's
            if text.startswith("Arming motors") or (kind == "EV" and m.Id == 10):
                armed = _ARMED
                w.add("vehicle_status", t, arming_state=armed, nav_state=nav)
            elif text.startswith("Disarming motors") or (kind == "EV" and m.Id == 11):
                armed = _DISARMED
                w.add("vehicle_status", t, arming_state=armed, nav_state=nav)
            elif kind == "EV" and m.Id == 18:
                w.add("vehicle_land_detected", t, landed=True)
            elif text.startswith(("Mission: ", "Reached command #")):
                if text.startswith("Mission: "):
                    current = int(text.split()[1])
                    if mission_mode and nav != _MISSION:  # ArduPilot says it only in AUTO
                        nav = _MISSION
                        w.add("vehicle_status", t, arming_state=armed, nav_state=nav)
                else:
                    reached = int(text.removeprefix("Reached command #").split()[0])
                w.add("mission_result", t, seq_current=current, seq_reached=reached)
            elif kind == "POS":
                w.add("vehicle_global_position", t, lat=m.Lat, lon=m.Lng, alt=m.Alt)
            elif kind == "XKF1" and m.C == 0:
                w.add("vehicle_local_position", t, vx=m.VN, vy=m.VE, vz=m.VD)
            elif kind == "ORGN" and m.Type == 1 and home:
                w.add("home_position", t, lat=m.Lat, lon=m.Lng, alt=m.Alt, valid_hpos=True)
            elif kind == "BAT" and m.Inst == 0 and battery:
                # PX4 SIH (v1.14) simulates the voltage only: current_a -1, nothing counted
                w.add("battery_status", t, voltage_v=m.Volt,
                      current_a=-1.0 if sih_battery else m.Curr,
                      discharged_mah=0.0 if sih_battery else m.CurrTot)
        log.close()
    plain.unlink()
    w.write(dst)
    return dst


@pytest.fixture(scope="module")
def ulog_a(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _dataflash_to_ulog(DATA / "arducopter-sitl-A.bin.xz",
                              tmp_path_factory.mktemp("ulog") / "flight-A.ulg")


def test_ulog_reader_gives_the_dataflash_times_and_path(ulog_a: Path) -> None:
    ulog = read_flight_log(ulog_a)
    df = read_dataflash(DATA / "arducopter-sitl-A.bin.xz")
    assert ulog.started.keys() == df.started.keys()
    assert ulog.completed.keys() == df.completed.keys()
    assert ulog.t0_boot_s == pytest.approx(df.t0_boot_s, abs=1e-6)
    for seq, t in df.started.items():
        assert ulog.started[seq] == pytest.approx(t, abs=1e-6)
    for seq, t in df.completed.items():
        assert ulog.completed[seq] == pytest.approx(t, abs=1e-6)
    assert ulog.landed_s == pytest.approx(df.landed_s, abs=1e-6)
    assert ulog.disarmed_s == pytest.approx(df.disarmed_s, abs=1e-6)
    # the path: the same samples; height from AMSL minus home within the float32 of alt
    assert len(ulog.t_s) == len(df.t_s)
    np.testing.assert_allclose(ulog.pos_enu_m[:, :2], df.pos_enu_m[:, :2], atol=0.01)
    np.testing.assert_allclose(ulog.pos_enu_m[:, 2], df.pos_enu_m[:, 2], atol=0.05)
    # the speed is the path's own rate of change (PX4's EKF velocity can disagree with its
    # position at hover): on ArduCopter's flight, where they agree, it is the EKF's speed
    # within a few cm/s (the 1 s difference rounds the jerk ramps, 0.35 m/s at most)
    diff = np.abs(ulog.speed_m_s - df.speed_m_s)
    assert np.median(diff) < 0.03 and np.percentile(diff, 95) < 0.1 and diff.max() < 0.5
    assert ulog.items == ()  # a ULog does not hold the mission
    assert any("Arming motors" in text for _, text in ulog.texts)


def test_ulog_reader_recovers_result_json_within_0_2_s(ulog_a: Path) -> None:
    result = json.loads((DATA / "arducopter-sitl-A.result.json").read_text())
    flown = read_ulog(ulog_a)
    for item in result["items"]:
        assert flown.started[item["seq"]] == pytest.approx(item["started_s"], abs=0.2)
        assert flown.completed[item["seq"]] == pytest.approx(item["completed_s"], abs=0.2)
    assert flown.landed_s == pytest.approx(result["landed_s"], abs=0.2)
    assert flown.disarmed_s == pytest.approx(result["disarmed_s"], abs=0.2)


def test_a_ulog_matches_its_own_plan_by_the_hover_positions(tmp_path: Path) -> None:
    ulg = _dataflash_to_ulog(DATA / "sitl-B.bin.xz", tmp_path / "sitl-B.ulg")
    flown = read_ulog(ulg)
    assert match_log_mission(load_mission(DATA / "sitl-B.plan"), flown) == ()
    assert match_log_mission(load_mission(DATA / "sitl-D.plan"), flown) != ()


def test_validate_mission_log_reads_a_ulog(tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    ulg = _dataflash_to_ulog(DATA / "sitl-D.bin.xz", tmp_path / "sitl-D.ulg")
    out = tmp_path / "flown.html"
    rc = validate_main([str(DATA / "sitl-D.plan"), "-o", str(out), "--log", str(ulg)])
    assert rc == 0, capsys.readouterr().err
    got = json.loads(out.with_suffix(".json").read_text())
    out_bin = tmp_path / "flown-bin.html"
    assert validate_main([str(DATA / "sitl-D.plan"), "-o", str(out_bin), "--log",
                          str(DATA / "sitl-D.bin.xz"), "-q"]) == 0
    want = json.loads(out_bin.with_suffix(".json").read_text())
    assert got["verdict"] == want["verdict"] == "pass"
    for u, v in zip(got["users"], want["users"], strict=True):
        assert u["id"] == v["id"]
        assert u["flown_done_s"] == pytest.approx(v["flown_done_s"], abs=1e-3)


def test_a_ulog_outside_the_mission_mode_has_no_mission_start(tmp_path: Path) -> None:
    ulg = _dataflash_to_ulog(DATA / "sitl-B.bin.xz", tmp_path / "loiter.ulg",
                             mission_mode=False)
    with pytest.raises(MissionFileError, match=r"loiter\.ulg: no mission start"):
        read_ulog(ulg)


def test_a_ulog_without_home_needs_the_plan(tmp_path: Path) -> None:
    ulg = _dataflash_to_ulog(DATA / "sitl-B.bin.xz", tmp_path / "nohome.ulg", home=False)
    with pytest.raises(MissionFileError, match=r"nohome\.ulg: the log holds no valid "
                       "home_position"):
        read_ulog(ulg)
    plan = load_mission(DATA / "sitl-B.plan")
    flown = read_ulog(ulg, home=plan.home)  # the plan's home (validate-mission passes it)
    assert match_log_mission(plan, flown) == ()


@pytest.mark.parametrize("content, message", [
    (b"", "not a readable PX4 ULog"),
    (b"ULog\x01\x12\x35\x01" + bytes(8), "without any of the topics"),
    (b"not a log at all\n" * 100, "not a readable PX4 ULog"),
])
def test_bad_ulogs_exit_2_naming_the_file(tmp_path: Path, content: bytes, message: str,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    log = tmp_path / "bad.ulg"
    log.write_bytes(content)
    out = tmp_path / "flown.html"
    rc = validate_main([str(DATA / "sitl-B.plan"), "-o", str(out), "--log", str(log), "-q"])
    err = capsys.readouterr().err
    assert rc == 2, err
    assert str(log) in err and message in err and "Traceback" not in err
    assert not out.exists()


def test_the_ulog_battery_is_the_dataflash_battery(ulog_a: Path) -> None:
    """battery_status counts mAh (discharged_mah) but not Wh: Wh is integrated from
    voltage_v x current_a, and must meet the autopilot's own EnrgTot count."""
    ulog = read_ulog(ulog_a)
    df = read_dataflash(DATA / "arducopter-sitl-A.bin.xz")
    assert ulog.battery is not None and df.battery is not None
    assert ulog.battery.source == "battery_status" and df.battery.source == "BAT"
    assert ulog.battery.counted_mah and not ulog.battery.counted_wh
    assert df.battery.counted_mah and df.battery.counted_wh
    end = df.disarmed_s
    wh_u, mah_u = ulog.battery.consumed_between(0.0, end)
    wh_d, mah_d = df.battery.consumed_between(0.0, end)
    assert mah_u == pytest.approx(mah_d, abs=0.01)  # float32 of discharged_mah
    assert wh_u == pytest.approx(wh_d, rel=2e-3)


def test_a_ulog_without_battery_status_has_no_battery(tmp_path: Path) -> None:
    ulg = _dataflash_to_ulog(DATA / "arducopter-sitl-A.bin.xz", tmp_path / "nobat.ulg",
                             battery=False)  # the flight had BAT; its ULog does not
    assert read_ulog(ulg).battery is None


def test_a_battery_without_current_gives_no_energy(tmp_path: Path) -> None:
    """PX4 SIH's battery_status (seen on a v1.14 SIH flight): current_a -1 and
    discharged_mah 0 throughout; that is no measurement, not 0 Wh."""
    ulg = _dataflash_to_ulog(DATA / "arducopter-sitl-A.bin.xz", tmp_path / "sih.ulg",
                             sih_battery=True)
    flown = read_ulog(ulg)
    assert flown.battery is not None and not flown.battery.measured
    assert flown_energy(flown, [("all", "rtl", 0.0, 1.0, 0.0, 10.0)]) is None
    assert "measures no current" in energy_unavailable(flown)
