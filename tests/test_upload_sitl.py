"""Upload, read-back and restore against a real ArduCopter SITL (the autopilot is the judge).

Run with ARDUPILOT_SITL=/path/to/build/sitl/bin/arducopter (and ARDUPILOT_SITL_DEFAULTS
if copter.parm is not in the binary's tree); skipped otherwise. Each test starts its own
SITL on a free instance, with a fresh EEPROM (tests/sitl_fixture.py).
"""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import pytest
from pymavlink import mavutil
from sitl_fixture import SITL_HOME, Sitl, start_sitl
from udp_relay import FaultyRelay

from planner.geo import GeoPoint
from planner.mavlink import (
    FenceCircle,
    FencePolygon,
    MissionItem,
    MissionPlan,
    Waypoint,
    build_mission,
    load_mission,
    save_mission,
    to_mavlink_items,
)
from planner.mavlink.upload import UploadFailed, download_mission, upload_mission

pytestmark = pytest.mark.sitl
mav = mavutil.mavlink
HERE = Path(__file__).parent
HOME = GeoPoint(SITL_HOME[0], SITL_HOME[1], SITL_HOME[2])
SPEEDUP = 20


def near(i: int, hold_s: float = 0.0) -> Waypoint:
    return Waypoint(HOME.lat_deg + 2e-4 * (i + 1), HOME.lon_deg + 1e-4 * i, 20.0 + i, hold_s)


def plan_a() -> MissionPlan:
    return build_mission(HOME, 15.0, 4.0, [near(i, 3.0) for i in range(4)])


def plan_b() -> MissionPlan:
    return build_mission(HOME, 25.0, 6.0, [near(i + 10, 1.0) for i in range(6)], end="land")


def held(url: str) -> list[MissionItem]:
    return list(download_mission(url).items)


def test_first_count_during_boot_is_refused_with_no_space(sitl_binary: str) -> None:
    """Why upload waits: ArduCopter answers MISSION_COUNT with NO_SPACE while booting.

    Its GCS link works (heartbeats, message handling in the boot delays) before
    AP_Mission::init() has set the mission capacity; the heartbeat says MAV_STATE_BOOT.
    """
    with start_sitl(sitl_binary, speedup=SPEEDUP, wait_heartbeat=False) as s:
        conn = mavutil.mavlink_connection(s.url, retries=0, source_system=250)
        try:
            hb = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=20)
            assert hb is not None and hb.system_status == mav.MAV_STATE_BOOT
            conn.mav.mission_count_send(1, 1, 3, mav.MAV_MISSION_TYPE_MISSION)
            ack = conn.recv_match(type="MISSION_ACK", blocking=True, timeout=10)
            assert ack is not None and ack.type == mav.MAV_MISSION_NO_SPACE
        finally:
            conn.close()


def test_plan_mission_example_uploads_and_verifies_on_first_connection(
    sitl_binary: str, tmp_path: Path
) -> None:
    plan_path = tmp_path / "example.plan"
    subprocess.run(
        [sys.executable, "-c", "import sys; from planner.cli.plan import main; "
         "sys.exit(main(sys.argv[1:]))", str(HERE.parent / "missions" / "example.yaml"),
         "-o", str(plan_path)],
        check=True, capture_output=True, text=True, timeout=600, cwd=tmp_path)
    with start_sitl(sitl_binary, speedup=SPEEDUP, wait_heartbeat=False) as s:
        # The upload is the SITL's first connection: it meets the boot.
        proc = subprocess.run(
            [sys.executable, "-c", "import sys; from planner.cli.upload import upload_main; "
             "sys.exit(upload_main(sys.argv[1:]))", str(plan_path), "--connect", s.url,
             "--json"],
            capture_output=True, text=True, timeout=300)
        assert proc.returncode == 0, proc.stdout + proc.stderr
        out = json.loads(proc.stdout)
        assert out["ok"] is True and out["report"]["verified"] is True
        assert out["report"]["storage_model"] == "ardupilot"
        assert out["report"]["vehicle_autopilot"] == "MAV_AUTOPILOT_ARDUPILOTMEGA"
        onboard = download_mission(s.url)
    sent = load_mission(plan_path)
    assert [it.command for it in onboard.items] == [it.command for it in sent.items]


def test_fractional_hold_verifies_as_stored_and_warns(sitl: Sitl) -> None:
    plan = build_mission(HOME, 15.0, 4.0, [near(0, 2.5), near(1, 7.9), near(2, 4.0)])
    report = upload_mission(sitl.url, plan)
    assert report.ok and report.verified
    assert sum("stored by ArduPilot as" in w for w in report.warnings) == 2
    assert any("2.5 s is stored by ArduPilot as 2 s" in w for w in report.warnings)
    holds = [it.params[0] for it in held(sitl.url) if it.command == mav.MAV_CMD_NAV_WAYPOINT]
    assert holds == [2.0, 7.0, 4.0]


def test_fence_and_rally_upload_and_read_back(sitl: Sitl) -> None:
    plan = replace(
        plan_a(),
        fence_circles=(FenceCircle(HOME.lat_deg, HOME.lon_deg, 500.0, True),),
        fence_polygons=(FencePolygon(((HOME.lat_deg + 0.001, HOME.lon_deg + 0.001),
                                      (HOME.lat_deg + 0.002, HOME.lon_deg + 0.001),
                                      (HOME.lat_deg + 0.002, HOME.lon_deg + 0.002)), False),),
        rally_points=(GeoPoint(HOME.lat_deg + 5e-4, HOME.lon_deg - 5e-4,
                               HOME.alt_amsl_m + 40.0),),
    )
    report = upload_mission(sitl.url, plan)
    assert report.ok and report.verified
    assert (report.fence_items_sent, report.rally_items_sent) == (4, 1)
    back = download_mission(sitl.url)
    assert back.fence_circles == plan.fence_circles
    assert len(back.fence_polygons) == 1 and not back.fence_polygons[0].inclusion
    for (a, b), (c, d) in zip(back.fence_polygons[0].vertices, plan.fence_polygons[0].vertices,
                              strict=True):
        assert abs(a - c) < 1e-7 and abs(b - d) < 1e-7
    # Rally altitudes travel relative to home; before its GPS fix the SITL's home (its
    # seq 0) is still 0, 0, 0 m, so compare above the downloaded home.
    assert back.rally_points[0].alt_amsl_m - back.home.alt_amsl_m == pytest.approx(40.0)


def _with_unsupported_item(plan: MissionPlan, at: int) -> MissionPlan:
    # MAV_CMD_NAV_ROI (80) is not in AP_Mission::mavlink_int_to_mission_cmd: UNSUPPORTED.
    roi = MissionItem(mav.MAV_CMD_NAV_ROI, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                      (0.0, 0.0, 0.0, 0.0), HOME.lat_deg, HOME.lon_deg, 10.0)
    items = list(plan.items)
    items.insert(at, roi)
    return replace(plan, items=tuple(items))


def test_no_restore_shows_the_mixed_mission_that_restore_prevents(sitl: Sitl) -> None:
    upload_mission(sitl.url, plan_a())
    before = held(sitl.url)
    with pytest.raises(UploadFailed, match="MAV_MISSION_UNSUPPORTED"):
        upload_mission(sitl.url, _with_unsupported_item(plan_b(), 4), restore=False)
    mixed = held(sitl.url)
    assert mixed != before and mixed[:2] != before[:2]  # new items in front, old behind
    assert mixed[4:] == before[4:len(mixed)]


def test_rejected_item_part_way_restores_the_previous_mission(sitl: Sitl) -> None:
    upload_mission(sitl.url, plan_a())
    before = held(sitl.url)
    with pytest.raises(UploadFailed, match="MAV_MISSION_UNSUPPORTED") as err:
        upload_mission(sitl.url, _with_unsupported_item(plan_b(), 4))
    assert err.value.restore == {"mission": "restored"}
    assert held(sitl.url) == before


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_link_outage_part_way_restores_the_previous_mission(sitl_binary: str) -> None:
    """The link dies in the middle of the upload (relay outage); the old mission comes back."""
    gcs_port = _free_udp_port()
    with FaultyRelay(gcs_port) as relay, start_sitl(
        sitl_binary, speedup=SPEEDUP, serial1=f"udpclient:127.0.0.1:{relay.port}",
        params={"SERIAL1_PROTOCOL": 2},
    ) as s:
        url = f"udpin:127.0.0.1:{gcs_port}"
        upload_mission(url, plan_a())
        before = held(url)
        # Cut everything for 3 s after the 4th MISSION_ITEM_INT (msgid 73) we send. The
        # relay's client is the SITL (it sends first), so ours go "down".
        relay.outage(msgid=73, count=4, duration_s=3.0, direction="down")
        t0 = time.monotonic()
        with pytest.raises(UploadFailed, match="upload stalled") as err:
            upload_mission(url, plan_b(), timeout_s=0.5, retries=3)
        assert relay.outages == 1 and time.monotonic() - t0 < 60
        assert err.value.restore == {"mission": "restored"}
        assert held(url) == before
        assert held(s.url) == before  # also over SERIAL0 (TCP)


def test_verified_plan_round_trips_through_a_plan_file(sitl: Sitl, tmp_path: Path) -> None:
    plan = plan_a()
    upload_mission(sitl.url, plan)
    path = tmp_path / "onboard.plan"
    save_mission(download_mission(sitl.url), path)
    # What ArduPilot returned, uploaded again, verifies against its own storage model.
    again = load_mission(path)
    report = upload_mission(sitl.url, again)
    assert report.verified and not report.warnings
    assert len(to_mavlink_items(again)) == len(to_mavlink_items(plan))


def test_an_upload_that_died_without_cancelling_does_not_block_the_next(sitl: Sitl) -> None:
    """A ground station killed mid-upload never ends the transaction (issue 11 item 5).

    ArduPilot keeps it open (and refuses reads with MAV_MISSION_DENIED) until its 8 s
    upload timeout; the next upload waits for that instead of failing, and succeeds.
    """
    upload_mission(sitl.url, plan_a())
    conn = mavutil.mavlink_connection(sitl.url, retries=0, source_system=255,
                                      source_component=mav.MAV_COMP_ID_MISSIONPLANNER)
    try:
        conn.mav.mission_count_send(1, 1, 8, mav.MAV_MISSION_TYPE_MISSION)
        req = conn.recv_match(type=["MISSION_REQUEST", "MISSION_REQUEST_INT"], blocking=True,
                              timeout=10)
        assert req is not None and req.seq == 0
    finally:
        conn.close()  # gone, without a MISSION_ACK: the vehicle is mid-transaction
    report = upload_mission(sitl.url, plan_b())
    assert report.ok and report.verified


def test_an_exception_mid_upload_cancels_and_restores_on_the_vehicle(
    sitl: Sitl, monkeypatch: pytest.MonkeyPatch
) -> None:
    from planner.mavlink import link as link_mod

    upload_mission(sitl.url, plan_a())
    before = held(sitl.url)
    real = link_mod.Link.send_item
    sent = {"n": 0}

    def failing(self: link_mod.Link, w: object) -> None:
        sent["n"] += 1
        if sent["n"] == 3:
            raise OverflowError("float too large to pack with f format")
        real(self, w)

    monkeypatch.setattr(link_mod.Link, "send_item", failing)
    with pytest.raises(UploadFailed, match="cannot be encoded") as err:
        upload_mission(sitl.url, plan_b())
    monkeypatch.undo()
    assert err.value.restore == {"mission": "restored"}
    assert held(sitl.url) == before
    assert upload_mission(sitl.url, plan_b()).verified  # and the vehicle is free at once
