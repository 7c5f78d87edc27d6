"""`read_ulog` on real PX4 mission flights: two PX4 v1.14 SIH ULogs in tests/data.

px4-sih-A.ulg and px4-sih-B.ulg were flown by tests/data/flightlogs/make_px4_ulogs.py
(plan-mission --autopilot px4 of the .yaml beside them, flown on PX4 SIH with PX4's
logger cut down to the topics the reader reads). Each time the reader gives is checked
against the same ULog read here with pyulog alone, by the rules PX4 itself publishes
(arming_state, nav_state, seq_current, seq_reached, landed), and a few against times
read by hand from the log once.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from pyulog import ULog

from planner.cli.validate import main as validate_main
from planner.flown.compare import match_log_mission
from planner.flown.logs import read_flight_log, read_ulog
from planner.mavlink.plan_file import load_mission

DATA = Path(__file__).parent / "data" / "flightlogs"
NAMES = ("px4-sih-A", "px4-sih-B")
_ARMED, _AUTO_MISSION = 2, 3  # msg/VehicleStatus.msg


def _topics(name: str) -> dict[str, dict[str, Any]]:
    log = ULog(str(DATA / f"{name}.ulg"))
    return {d.name: d.data for d in log.data_list if d.multi_id == 0}


def _first(mask: Any, stamps: Any) -> float:
    idx = np.flatnonzero(mask)
    assert len(idx), "no such message"
    return float(stamps[idx[0]]) / 1e6


@pytest.mark.parametrize("name", NAMES)
def test_the_vendored_ulogs_are_small_and_only_the_readers_topics(name: str) -> None:
    path = DATA / f"{name}.ulg"
    assert path.stat().st_size < 300_000
    # PX4's logger always adds its own `event` topic to the topics file's
    assert set(_topics(name)) - {"event"} == {"vehicle_status", "home_position", "mission_result",
                                  "vehicle_land_detected", "vehicle_local_position",
                                  "vehicle_global_position"}


@pytest.mark.parametrize("name", NAMES)
def test_the_reader_gives_pyulogs_own_times(name: str) -> None:
    t = _topics(name)
    vs, mr, ld = t["vehicle_status"], t["mission_result"], t["vehicle_land_detected"]
    flown = read_ulog(DATA / f"{name}.ulg")
    # the mission starts when PX4 is armed in AUTO_MISSION: MISSION_START does both
    armed = vs["arming_state"] == _ARMED
    t_arm = _first(armed, vs["timestamp"])
    assert _first(armed & (vs["nav_state"] == _AUTO_MISSION), vs["timestamp"]) == \
        pytest.approx(t_arm, abs=0.02)
    assert flown.t0_boot_s == pytest.approx(t_arm, abs=0.05)
    t0 = flown.t0_boot_s
    plan = load_mission(DATA / f"{name}.plan")
    n = len(plan.items)  # take-off, speed, waypoints, RTL: PX4 numbers them from 0
    # every item's seq_reached, at the first mission_result that says so
    for seq in range(n - 1):
        got = _first(mr["seq_reached"] == seq, mr["timestamp"]) - t0
        assert flown.completed[seq] == pytest.approx(got, abs=1e-6), seq
    # the RTL (last item) ends with the disarm; landing before it
    t_disarm = _first((vs["arming_state"] != _ARMED) & (vs["timestamp"] > t_arm * 1e6),
                      vs["timestamp"])
    assert flown.disarmed_s == pytest.approx(t_disarm - t0, abs=1e-6)
    assert flown.completed[n - 1] == pytest.approx(t_disarm - t0, abs=1e-6)
    flying = _first((ld["landed"] == 0) & (ld["timestamp"] > t_arm * 1e6), ld["timestamp"])
    t_landed = _first((ld["landed"] == 1) & (ld["timestamp"] > flying * 1e6), ld["timestamp"])
    assert flown.landed_s == pytest.approx(t_landed - t0, abs=1e-6)
    assert 0.0 < flown.disarmed_s - flown.landed_s < 10.0  # COM_DISARM_LAND 2 s after it
    # the home: the last valid home_position before the take-off was reached
    hp = t["home_position"]
    before = np.flatnonzero((hp["valid_hpos"] == 1)
                            & (hp["timestamp"] <= (flown.completed[0] + t0) * 1e6 + 1))
    k = before[-1]
    assert flown.home is not None
    assert flown.home.alt_amsl_m == pytest.approx(float(hp["alt"][k]), abs=1e-4)
    assert flown.home.lat_deg == pytest.approx(float(hp["lat"][k]), abs=1e-9)


@pytest.mark.parametrize("name", NAMES)
def test_the_flight_is_the_plans_and_stops_at_each_waypoint(name: str) -> None:
    plan = load_mission(DATA / f"{name}.plan")
    flown = read_flight_log(DATA / f"{name}.ulg", plan.home)
    assert match_log_mission(plan, flown) == ()
    assert match_log_mission(load_mission(DATA / f"{NAMES[NAMES.index(name) - 1]}.plan"),
                             flown) != ()
    # on the rest of the hold after PX4's braking inside NAV_ACC_RAD the vehicle stands:
    # the path's speed (from its positions) is below 0.5 m/s at the end of every hold
    for seq, it in enumerate(plan.items):
        if it.command == 16:
            end = flown.completed[seq]
            sel = (flown.t_s > end - 0.6) & (flown.t_s < end - 0.1)
            assert sel.any() and flown.speed_m_s[sel].max() < 0.5, seq


@pytest.mark.parametrize("name", NAMES)
def test_validate_mission_reports_the_vendored_flight(name: str, tmp_path: Path) -> None:
    out = tmp_path / "flown.html"
    rc = validate_main([str(DATA / f"{name}.plan"), "--log", str(DATA / f"{name}.ulg"),
                        "-o", str(out), "-q"])
    data = json.loads(out.with_suffix(".json").read_text())
    assert rc in (0, 1)
    assert data["extra"]["log_kind"] == "ulog"
    for u in data["users"]:
        assert u["flown_done_s"] is not None and u["dwell_s"] is not None, u["id"]
        assert u["dwell_s"] + 0.2 >= u["data_s"], u["id"]  # the hold lead covered it


# read by hand from the logs with pyulog once (boot s): the mission_result rows where
# seq_reached changes, vehicle_status.arming_state 2 -> 1, vehicle_land_detected 0 -> 1
HAND = {
    "px4-sih-A": {"start": 22.832, "reached": (44.224, 44.236, 60.360, 76.392, 92.224),
                  "landed": 141.168, "disarmed": 143.180},
    "px4-sih-B": {"start": 19.012, "reached": (43.208, 43.216, 60.960, 81.520),
                  "landed": 134.288, "disarmed": 136.296},
}


@pytest.mark.parametrize("name", NAMES)
def test_the_reader_gives_the_hand_read_times(name: str) -> None:
    hand = HAND[name]
    flown = read_ulog(DATA / f"{name}.ulg")
    t0 = hand["start"]
    assert flown.t0_boot_s == pytest.approx(t0, abs=1e-3)
    for seq, t in enumerate(hand["reached"]):
        assert flown.completed[seq] == pytest.approx(t - t0, abs=1e-3), seq
    assert flown.landed_s == pytest.approx(hand["landed"] - t0, abs=1e-3)
    assert flown.disarmed_s == pytest.approx(hand["disarmed"] - t0, abs=1e-3)
