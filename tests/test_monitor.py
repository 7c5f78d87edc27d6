"""monitor-mission: read only, against a replayed tlog (UDP on loopback) and a SITL.

The replay sends the messages of a recorded flight (tests/data/flightlogs/sitl-D.tlog)
over UDP to the monitor, paced by the recorder's timestamps at a speed-up, from a
thread of the test, on a socket of its own: whatever the monitor sent would arrive
there, and the tests check that nothing does. The SITL test flies a mission with the
product's `fly_in_sitl` on SERIAL0 and SERIAL1 while the monitor listens on SERIAL2.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import pytest

from planner.cli.monitor import main as monitor_main
from planner.flown.logs import read_flight_log

DATA = Path(__file__).resolve().parent / "data" / "flightlogs"
FLIGHT = "sitl-D"
REPO = Path(__file__).resolve().parents[1]


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Replay(threading.Thread):
    """Send a tlog's messages to 127.0.0.1:port at `speedup` times the recorder's pace."""

    def __init__(self, tlog: Path, port: int, speedup: float, delay_s: float = 0.5,
                 skip_s: float = 0.0) -> None:
        super().__init__(daemon=True)
        self.tlog, self.port, self.speedup, self.delay_s = tlog, port, speedup, delay_s
        self.skip_s = skip_s  # leave out the recording's first seconds (a late join)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sent = 0
        self.stop = threading.Event()

    def run(self) -> None:
        from pymavlink import mavutil

        time.sleep(self.delay_s)
        log = mavutil.mavlink_connection(str(self.tlog))
        first: float | None = None
        start = time.monotonic()
        while not self.stop.is_set() and (msg := log.recv_msg()) is not None:
            if first is None:
                if msg._timestamp < self._t0(msg) + self.skip_s:
                    continue
                first = msg._timestamp
            wait = (msg._timestamp - first) / self.speedup - (time.monotonic() - start)
            if wait > 0:
                time.sleep(wait)
            self.sock.sendto(msg.get_msgbuf(), ("127.0.0.1", self.port))
            self.sent += 1
        log.close()

    _start: float | None = None

    def _t0(self, msg: object) -> float:
        self._start = msg._timestamp if self._start is None else self._start  # type: ignore[attr-defined]
        return self._start

    def received(self) -> bytes:
        """Whatever came back to the replay's socket (the monitor must send nothing)."""
        self.sock.setblocking(False)
        got = b""
        try:
            while True:
                got += self.sock.recv(65536)
        except BlockingIOError:
            return got


def test_monitor_follows_a_replayed_flight_and_sends_nothing(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # the plan's summary as another version of the planner might write it: a profile
    # field this one does not know is named, not dropped silently
    plan = tmp_path / f"{FLIGHT}.plan"
    shutil.copy(DATA / f"{FLIGHT}.plan", plan)
    summary = json.loads((DATA / f"{FLIGHT}.summary.json").read_text())
    summary["profile"]["a_later_term_s"] = 1.0
    plan.with_suffix(".summary.json").write_text(json.dumps(summary))
    port = _free_udp_port()
    replay = Replay(DATA / f"{FLIGHT}.tlog", port, speedup=10.0)
    replay.start()
    out = tmp_path / "flown.html"
    rc = monitor_main(["--connect", f"udpin:127.0.0.1:{port}", "--plan",
                       str(plan), "-o", str(out), "--idle-timeout", "20"])
    replay.stop.set()
    replay.join(timeout=10)
    assert rc == 0
    assert replay.received() == b""  # read only: not one byte went back
    captured = capsys.readouterr()
    assert "warning: " in captured.err and "profile.a_later_term_s: not a term" in captured.err
    lines = [ln for ln in captured.out.splitlines() if " served at " in ln]
    assert [ln.split()[0] for ln in lines] == [f"u{k}" for k in range(1, 7)]
    assert all("on time" in ln for ln in lines)
    data = json.loads(out.with_suffix(".json").read_text())
    assert data["verdict"] == "pass" and "partial" not in data["extra"]
    assert any("profile.a_later_term_s" in n for n in data["notes"])
    # the report's times are the log's (autopilot clock), whatever the replay's pace
    logged = read_flight_log(DATA / f"{FLIGHT}.tlog")
    for u in data["users"]:  # the report rounds to 0.01 s
        assert u["flown_done_s"] == pytest.approx(logged.completed[u["seq"]], abs=0.006)
    assert data["mission"]["flown_s"] == pytest.approx(logged.disarmed_s, abs=0.006)
    recorded = read_flight_log(out.with_suffix(".tlog"))
    assert recorded.completed == pytest.approx(logged.completed, abs=1e-3)


def test_a_monitor_that_joins_in_flight_refuses_to_report(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Started after take-off, the monitor never saw t = 0: no report (it once said PASS
    with a 0.6 s take-off and users 18 s early), exit 1, the telemetry kept (issue 26)."""
    from pymavlink import mavutil

    log = mavutil.mavlink_connection(str(DATA / f"{FLIGHT}.tlog"))
    stamps = []
    while (msg := log.recv_msg()) is not None:
        stamps.append(msg._timestamp)
    log.close()
    port = _free_udp_port()
    # join half-way through the recording: armed, in the mission, long after its start
    replay = Replay(DATA / f"{FLIGHT}.tlog", port, speedup=10.0,
                    skip_s=(stamps[-1] - stamps[0]) / 2)
    replay.start()
    out = tmp_path / "flown.html"
    rc = monitor_main(["--connect", f"udpin:127.0.0.1:{port}", "--plan",
                       str(DATA / f"{FLIGHT}.plan"), "-o", str(out), "--idle-timeout", "20",
                       "-q"])
    replay.stop.set()
    replay.join(timeout=10)
    assert rc == 1
    assert "already armed when monitoring began" in capsys.readouterr().err
    assert not out.exists() and not out.with_suffix(".json").exists()
    assert out.with_suffix(".tlog").stat().st_size > 0


def test_a_full_disk_names_the_telemetry_file(tmp_path: Path) -> None:
    """The recording fails part way (file sizes capped at 20 kB, EFBIG as on a full disk):
    exit 1 naming the tlog, no traceback (it named no file; issue 26)."""
    import resource

    def cap() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (20_000, 20_000))

    port = _free_udp_port()
    replay = Replay(DATA / f"{FLIGHT}.tlog", port, speedup=20.0, delay_s=2.0)
    replay.start()
    out = tmp_path / "flown.html"
    done = subprocess.run(
        [sys.executable, "-m", "planner.cli.monitor", "--connect", f"udpin:127.0.0.1:{port}",
         "--plan", str(DATA / f"{FLIGHT}.plan"), "-o", str(out), "--idle-timeout", "20", "-q"],
        capture_output=True, text=True, preexec_fn=cap, timeout=120, cwd=REPO)
    replay.stop.set()
    replay.join(timeout=10)
    assert done.returncode == 1, done.stderr
    assert f"{out.with_suffix('.tlog')}: cannot record the telemetry: File too large" in \
        done.stderr
    assert "Traceback" not in done.stderr


def test_ctrl_c_writes_a_partial_report_and_exits_130(tmp_path: Path) -> None:
    port = _free_udp_port()
    out = tmp_path / "flown.html"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen(
        [sys.executable, "-m", "planner.cli.monitor", "--connect", f"udpin:127.0.0.1:{port}",
         "--plan", str(DATA / f"{FLIGHT}.plan"), "-o", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, cwd=REPO)
    replay = Replay(DATA / f"{FLIGHT}.tlog", port, speedup=2.0, delay_s=3.0)
    replay.start()
    try:
        assert proc.stdout is not None
        for line in proc.stdout:  # the first user served, then Ctrl-C
            if " served at " in line:
                break
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        replay.stop.set()
        proc.kill()
    assert proc.returncode == 130, err
    assert replay.received() == b""
    data = json.loads(out.with_suffix(".json").read_text())
    assert data["extra"]["partial"].startswith("partial: interrupted")
    assert data["reasons"][0] == data["extra"]["partial"] and data["verdict"] == "fail"
    assert data["users"][0]["flown_done_s"] is not None
    assert data["users"][-1]["flown_done_s"] is None  # the flight was cut short
    assert out.with_suffix(".tlog").is_file() and out.is_file()


@pytest.mark.parametrize("value", ["nan", "inf", "0", "-1", "x"])
def test_idle_timeout_must_be_a_finite_positive_number(value: str,
                                                       capsys: pytest.CaptureFixture[str]) -> None:
    # nan never timed out, 0 and -1 gave up at once (issue 26)
    with pytest.raises(SystemExit) as exc:
        monitor_main(["--connect", "udpin:127.0.0.1:14550", "--idle-timeout", value])
    assert exc.value.code == 2
    assert "--idle-timeout: expected a" in capsys.readouterr().err


def test_bad_input_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc = monitor_main(["--connect", "udpout:127.0.0.1:14550", "-o", str(tmp_path / "m.html")])
    assert rc == 2 and "never sends" in capsys.readouterr().err
    rc = monitor_main(["--connect", "udpin:127.0.0.1:14550", "--plan", str(tmp_path / "no.plan"),
                       "-o", str(tmp_path / "m.html")])
    assert rc == 2 and "no.plan" in capsys.readouterr().err


# --- against ArduCopter SITL -------------------------------------------------------------

BINARY = os.environ.get("ARDUPILOT_SITL", "")


@pytest.mark.sitl
@pytest.mark.skipif(not (BINARY and Path(BINARY).is_file()),
                    reason="ARDUPILOT_SITL does not name an arducopter SITL binary")
def test_monitor_on_sitl_serial2_while_another_link_flies(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    from pymavlink import mavutil

    from planner.flown.sitl import BASE_PORT, fly_in_sitl, run_sitl
    from planner.mavlink.plan_file import load_mission

    plan = load_mission(DATA / "sitl-B.plan")
    summary = json.loads((DATA / "sitl-B.summary.json").read_text())
    # the monitor asks for nothing: SERIAL2 (MAVLink channel 3) streams by its own rates,
    # MAV3_* in ArduPilot 4.7 (the SRn_* parameters of older versions are gone)
    params = {"SERIAL2_PROTOCOL": 2, "MAV3_POSITION": 20, "MAV3_EXT_STAT": 5,
              "MAV3_EXTRA3": 2}
    written: list[tuple[Any, int]] = []
    real_write = mavutil.mavtcp.write

    def spy(self: Any, buf: bytes) -> Any:
        written.append((self.destination_addr, len(buf)))
        return real_write(self, buf)

    monkeypatch.setattr(mavutil.mavtcp, "write", spy)
    out = tmp_path / "monitored.html"
    result: dict[str, int] = {}
    with run_sitl(BINARY, home=plan.home, speedup=10, params=params) as sitl:
        port = BASE_PORT + 10 * sitl.instance + 3
        url = f"tcp:127.0.0.1:{port}"

        def watch() -> None:
            # SITL serves SERIAL1 and SERIAL2 only once a client took SERIAL0: wait until
            # the flyer's tlog grows (a probe connection would take the port's one client)
            deadline = time.monotonic() + 60
            part = tmp_path / ".flyer.tlog.part"
            while not (part.is_file() and part.stat().st_size > 20_000):
                if time.monotonic() > deadline:
                    return
                time.sleep(0.2)
            result.update(rc=monitor_main(["--connect", url, "--plan",
                                           str(DATA / "sitl-B.plan"), "-o", str(out),
                                           "--idle-timeout", "120"]))

        monitor = threading.Thread(target=watch, daemon=True)
        monitor.start()
        flight = fly_in_sitl(plan, sitl, tmp_path / "flyer.tlog",
                             expected_s=summary["mission_duration_s"])
        monitor.join(timeout=60)
    assert result.get("rc") == 0, capsys.readouterr().err
    monitor_port = BASE_PORT + 10 * sitl.instance + 3
    assert [w for w in written if w[0][1] == monitor_port] == []  # not one byte sent
    data = json.loads(out.with_suffix(".json").read_text())
    flyer = read_flight_log(flight.tlog, plan.home)
    for u in data["users"]:
        assert u["flown_done_s"] == pytest.approx(flyer.completed[u["seq"]], abs=0.2)
    assert data["mission"]["flown_s"] == pytest.approx(flyer.disarmed_s, abs=0.2)
    lines = [ln for ln in capsys.readouterr().out.splitlines() if " served at " in ln]
    assert len(lines) == len(data["users"])


def test_a_second_vehicle_on_the_link_is_not_followed() -> None:
    """Every PX4 SITL instance sends its GCS link to 127.0.0.1:14550: the monitor follows
    the first autopilot it hears (its heartbeat's system) and ignores the others."""
    from pymavlink import mavutil

    from planner.flown.logs import FlightEvents

    m = mavutil.mavlink
    links = {s: m.MAVLink(None, srcSystem=s, srcComponent=1) for s in (1, 2)}

    def feed(events: FlightEvents, sysid: int, msg: Any) -> None:
        msg.pack(links[sysid])
        events.add_mavlink(msg)

    auto_mission = (4 << 16) | (4 << 24)  # PX4 AUTO / MISSION
    events = FlightEvents()
    feed(events, 1, m.MAVLink_heartbeat_message(2, m.MAV_AUTOPILOT_PX4, 0, auto_mission, 3, 3))
    feed(events, 2, m.MAVLink_heartbeat_message(2, m.MAV_AUTOPILOT_PX4, 128, auto_mission,
                                                4, 3))
    feed(events, 2, m.MAVLink_global_position_int_message(5000, 1, 1, 0, 30000, 0, 0, 0, 0))
    feed(events, 2, m.MAVLink_mission_current_message(0))
    feed(events, 2, m.MAVLink_mission_item_reached_message(0))
    assert events.vehicle_system == 1
    assert events.armed_at is None and events.started == {} and events.completed_boot == {}
    # the followed vehicle's own messages still count
    feed(events, 1, m.MAVLink_global_position_int_message(6000, 1, 1, 0, 0, 0, 0, 0, 0))
    feed(events, 1, m.MAVLink_heartbeat_message(2, m.MAV_AUTOPILOT_PX4, 128, auto_mission,
                                                4, 3))
    feed(events, 1, m.MAVLink_mission_current_message(0))
    assert events.armed_at == 6.0 and events.started == {0: 6.0}
