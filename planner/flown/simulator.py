"""What every simulator in the loop shares: its process group and the link that flies it.

`planner.flown.sitl` (ArduCopter SITL) and `planner.flown.px4` (PX4 SIH) each start
their simulator in a scratch folder and fly one mission over MAVLink; the pieces that do
not depend on the autopilot live here. For the process: `claimed_instance` (an instance
number no other planner process is starting a simulator on), `port_free`, `listens`
(the port is the simulator's own), `wait_until_up` (until it answers, or the reason it
died) and `stop_group` (its whole process group, politely first). For the flight:
`vehicle_link` opens a pymavlink connection, waits for the vehicle's heartbeat and
starts a `TelemetryReader` thread that keeps a `LinkState` (armed, mode, fix, pre-arm,
command ACKs, texts, the autopilot's clock);
`send_command` sends a COMMAND_LONG until it is accepted, `wait_for` waits for a
condition on that state and `fly_until_disarm` follows the flight to the disarm.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import signal
import socket
import subprocess
import tempfile
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import psutil

from planner.errors import PlannerError

__all__ = [
    "GCS_COMPONENT",
    "GCS_SYSTEM",
    "LinkState",
    "Progress",
    "SitlError",
    "TelemetryReader",
    "claimed_instance",
    "flight_phase",
    "fly_until_disarm",
    "instance_claimed",
    "listens",
    "output_tail",
    "port_free",
    "send_command",
    "stop_group",
    "vehicle_link",
    "wait_for",
    "wait_until_up",
]

GCS_SYSTEM, GCS_COMPONENT = 255, 190  # how we appear on the link (a ground station)
_ARMED_FLAG = 128  # MAV_MODE_FLAG_SAFETY_ARMED
_PREARM_OK = 0x10000000  # MAV_SYS_STATUS_PREARM_CHECK in SYS_STATUS health

Progress = Callable[[str, float, float], None]  # (phase, done, total) in simulated s


class SitlError(PlannerError):
    """The simulator could not be started, or the flight did not complete."""


# --- the process -------------------------------------------------------------------------


def port_free(port: int, *, udp: bool = False) -> bool:
    """True when `port` (TCP, or UDP) can be bound on loopback: no simulator holds it."""
    kind = socket.SOCK_DGRAM if udp else socket.SOCK_STREAM
    with socket.socket(socket.AF_INET, kind) as s:
        if not udp:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def _lock_path(kind: str, n: int) -> Path:
    return Path(tempfile.gettempdir()) / f"planner-{kind}-{n}.lock"


def instance_claimed(kind: str, n: int) -> bool:
    """Whether another planner process holds instance `n` of simulator `kind`
    (`claimed_instance`); a probe, which can be out of date when it returns."""
    with open(_lock_path(kind, n), "a") as f:
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            return True
        fcntl.flock(f, fcntl.LOCK_UN)
    return False


@contextlib.contextmanager
def claimed_instance(kind: str, free: Callable[[int], bool], numbers: range | tuple[int, ...],
                     ) -> Iterator[int]:
    """The first of `numbers` whose lock file no other planner process holds and whose
    ports `free(n)` says are free, its lock held until the block ends.

    Without it two planners starting simulators at once could both find an instance's
    ports free and take it; the simulator that came up second could not bind them and
    the second planner flew its mission on the first one's vehicle, in its wind (it
    happened in a benchmark). Raises SitlError when none of `numbers` is free."""
    for n in numbers:
        lock = open(_lock_path(kind, n), "a")  # noqa: SIM115 (held across the yield)
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            lock.close()
            continue
        if not free(n):
            lock.close()
            continue
        try:
            yield n
        finally:
            lock.close()  # releases the lock
        return
    span = (f"{numbers[0]}..{numbers[-1]}" if len(numbers) > 1 else f"{numbers[0]}")
    raise SitlError(f"no free {kind} instance in {span} (another planner holds it, or "
                    "its ports are taken)")


def listens(pid: int, port: int, *, udp: bool = False) -> bool:
    """Whether process `pid` itself has `port` bound on loopback or any address (TCP:
    listening): the simulator answering there is the one we started, not another one
    that held the port already."""
    try:
        conns = psutil.Process(pid).net_connections(kind="udp" if udp else "tcp")
    except (psutil.NoSuchProcess, psutil.AccessDenied, psutil.ZombieProcess):
        return False
    return any(c.laddr and c.laddr.port == port
               and (udp or c.status == psutil.CONN_LISTEN) for c in conns)


def output_tail(path: Path, lines: int = 15) -> str:
    """The last lines a simulator printed to `path` (for error messages; '' if none)."""
    try:
        text = path.read_text(errors="replace")
    except OSError:
        return ""
    return "\n".join(text.splitlines()[-lines:])


def wait_until_up(proc: subprocess.Popen[bytes], ready: Callable[[], bool], *, what: str,
                  sign: str, timeout_s: float, log_path: Path) -> None:
    """Poll `ready()` until it holds; SitlError with the output's tail when the process
    exits first or `timeout_s` (wall clock) passes ("`what` did not `sign` within ...")."""
    deadline = time.monotonic() + timeout_s
    while not ready():
        if proc.poll() is not None:
            raise SitlError(f"{what} exited with {proc.returncode} at start:\n"
                            f"{output_tail(log_path)}")
        if time.monotonic() > deadline:
            raise SitlError(f"{what} did not {sign} within {timeout_s:g} s:\n"
                            f"{output_tail(log_path)}")
        time.sleep(0.2)


def stop_group(proc: subprocess.Popen[bytes], first: int = signal.SIGTERM,
               grace_s: float = 5.0) -> None:
    """Stop the process group `proc` leads (started with start_new_session): `first`,
    then SIGKILL to the group when its leader has not exited after `grace_s`. Safe to
    call again (a group whose leader was reaped is not signalled: its id may be reused)."""
    if proc.poll() is not None:
        return
    with contextlib.suppress(ProcessLookupError):
        os.killpg(proc.pid, first)
    try:
        proc.wait(timeout=grace_s)
    except subprocess.TimeoutExpired:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=5)


# --- the link ----------------------------------------------------------------------------


@dataclass
class LinkState:
    """What the reader thread has seen so far (shared with the commanding thread).

    `boot_s` is the autopilot's clock (the last time_boot_ms), `mode` the heartbeat's
    custom_mode, `home_set` whether a HOME_POSITION came.
    """

    boot_s: float = 0.0
    armed: bool = False
    mode: int | None = None
    ever_armed: bool = False
    landed_after_flight: bool = False
    prearm_ok: bool = False
    gps_fix: int = 0
    ekf_gps: bool = False
    home_set: bool = False
    texts: list[str] = field(default_factory=list)
    acks: dict[int, int] = field(default_factory=dict)
    error: BaseException | None = None

    def last_texts(self, n: int = 5) -> str:
        """The vehicle's last `n` different texts, for error messages."""
        seen = list(dict.fromkeys(t.strip() for t in reversed(self.texts)))[:n]
        return "; ".join(reversed(seen)) or "no messages"


class TelemetryReader(threading.Thread):
    """Reads every message of vehicle `system` into the shared state (and the
    connection's log file, if it has one); sends our GCS heartbeat every
    `heartbeat_s` when given (PX4 answers only a peer that has spoken)."""

    def __init__(self, conn: Any, state: LinkState, system: int,
                 heartbeat_s: float | None = None) -> None:
        super().__init__(daemon=True)
        self.conn, self.state, self.system = conn, state, system
        self.heartbeat_s = heartbeat_s
        self.stop = threading.Event()

    def run(self) -> None:
        next_beat = 0.0
        try:
            while not self.stop.is_set():
                if self.heartbeat_s is not None and time.monotonic() >= next_beat:
                    send_heartbeat(self.conn)
                    next_beat = time.monotonic() + self.heartbeat_s
                msg = self.conn.recv_match(blocking=True, timeout=0.2)
                if msg is not None and msg.get_srcSystem() == self.system:
                    self._take(msg)
        except BaseException as exc:  # the link died: the commanding side reports it
            self.state.error = exc

    def _take(self, msg: Any) -> None:
        st, kind = self.state, msg.get_type()
        boot = getattr(msg, "time_boot_ms", None)
        if isinstance(boot, int) and boot > 0:
            st.boot_s = boot / 1000.0
        if kind == "HEARTBEAT" and msg.get_srcComponent() == 1:
            armed = bool(msg.base_mode & _ARMED_FLAG)
            if st.armed and not armed and st.ever_armed:
                st.landed_after_flight = True
            st.armed = armed
            st.ever_armed |= armed
            st.mode = int(msg.custom_mode)
        elif kind == "SYS_STATUS":
            st.prearm_ok = bool(msg.onboard_control_sensors_health & _PREARM_OK)
        elif kind == "GPS_RAW_INT":
            st.gps_fix = int(msg.fix_type)
        elif kind == "HOME_POSITION":
            st.home_set = True
        elif kind == "STATUSTEXT":
            st.texts.append(str(msg.text))
            if "is using GPS" in msg.text:  # ArduPilot's EKF
                st.ekf_gps = True
        elif kind == "COMMAND_ACK":
            st.acks[int(msg.command)] = int(msg.result)


def send_heartbeat(conn: Any) -> None:
    """Our GCS heartbeat on `conn`."""
    from pymavlink import mavutil

    m = mavutil.mavlink
    conn.mav.heartbeat_send(m.MAV_TYPE_GCS, m.MAV_AUTOPILOT_INVALID, 0, 0, m.MAV_STATE_ACTIVE)


@contextlib.contextmanager
def vehicle_link(url: str, *, what: str, log_path: Path, record: Path | None = None,
                 heartbeat_s: float | None = None,
                 timeout_s: float = 30.0) -> Iterator[tuple[Any, LinkState]]:
    """A pymavlink connection to the vehicle at `url` and the state its reader keeps.

    Waits up to `timeout_s` for a vehicle's heartbeat (sending ours every `heartbeat_s`
    meanwhile, when given), then sets the connection's target to it; `record` keeps
    every message as a tlog. SitlError (with `what`'s output from `log_path`) when no
    heartbeat comes. The reader is stopped and the connection closed on exit.
    """
    from pymavlink import mavutil

    conn = mavutil.mavlink_connection(url, source_system=GCS_SYSTEM,
                                      source_component=GCS_COMPONENT, autoreconnect=False)
    if record is not None:
        conn.setup_logfile(str(record), mode="wb")
    state = LinkState()
    reader: TelemetryReader | None = None
    try:
        hb = _vehicle_heartbeat(conn, timeout_s, heartbeat_s)
        if hb is None:
            raise SitlError(f"no heartbeat from {what} on {url}:\n{output_tail(log_path)}")
        conn.target_system, conn.target_component = hb.get_srcSystem(), hb.get_srcComponent()
        reader = TelemetryReader(conn, state, hb.get_srcSystem(), heartbeat_s)
        reader.start()
        yield conn, state
    finally:
        if reader is not None:
            reader.stop.set()
            if reader.is_alive():
                reader.join(timeout=2.0)
        conn.close()


def _vehicle_heartbeat(conn: Any, timeout_s: float, heartbeat_s: float | None) -> Any:
    """The first heartbeat of a vehicle (not a ground station), or None after timeout_s."""
    from pymavlink import mavutil

    deadline = time.monotonic() + timeout_s
    next_beat = 0.0
    while (now := time.monotonic()) < deadline:
        if heartbeat_s is not None and now >= next_beat:
            send_heartbeat(conn)
            next_beat = now + heartbeat_s
        hb = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.2)
        if hb is not None and hb.autopilot != mavutil.mavlink.MAV_AUTOPILOT_INVALID \
                and hb.type != mavutil.mavlink.MAV_TYPE_GCS:
            return hb
    return None


def wait_for(cond: Callable[[], bool], state: LinkState, what: str, timeout_s: float) -> None:
    """Wait until `cond()` holds; SitlError when the link dies or `timeout_s` passes."""
    deadline = time.monotonic() + timeout_s
    while not cond():
        if state.error is not None:
            raise SitlError(f"telemetry link failed while waiting for {what}: {state.error}")
        if time.monotonic() > deadline:
            raise SitlError(f"timed out after {timeout_s:g} s waiting for {what} "
                            f"(last messages: {state.last_texts()})")
        time.sleep(0.05)


def send_command(conn: Any, state: LinkState, command: int, *params: float, what: str,
                 timeout_s: float = 5.0, tries: int = 5) -> None:
    """COMMAND_LONG until ACCEPTED (`tries` times); SitlError with the vehicle's words."""
    p = [*params, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0][:7]
    for _ in range(tries):
        state.acks.pop(command, None)
        conn.mav.command_long_send(conn.target_system, conn.target_component, command, 0, *p)
        deadline = time.monotonic() + timeout_s
        while command not in state.acks and time.monotonic() < deadline:
            time.sleep(0.02)
        if state.acks.get(command) == 0:
            return
        time.sleep(1.0)
    raise SitlError(f"the vehicle refused to {what} (result {state.acks.get(command)}; "
                    f"last messages: {state.last_texts()})")


def fly_until_disarm(state: LinkState, *, expected_s: float, wall_s_per_sim_s: float,
                     progress: Progress | None = None) -> float:
    """Follow the flight from now to the disarm after landing; its simulated length (s,
    to the first message that shows the disarm).

    The flight is given twice `expected_s` plus two minutes of simulated time, and that
    times `wall_s_per_sim_s` (plus 30 s) of wall time; SitlError after either, or when
    the link dies.
    """
    start_boot = state.boot_s
    budget_sim = 2.0 * expected_s + 120.0
    deadline = time.monotonic() + budget_sim * wall_s_per_sim_s + 30.0
    while not state.landed_after_flight:
        if state.error is not None:
            raise SitlError(f"telemetry link failed in flight: {state.error}")
        if time.monotonic() > deadline or state.boot_s - start_boot > budget_sim:
            raise SitlError(f"the mission did not end in a disarm within {budget_sim:.0f} s "
                            f"of simulated time (last messages: {state.last_texts()})")
        if progress:
            progress(flight_phase(state.boot_s - start_boot, expected_s),
                     state.boot_s - start_boot, expected_s)
        time.sleep(0.1)
    flown_s = state.boot_s - start_boot
    time.sleep(0.5)  # the messages that follow the disarm
    return flown_s


def flight_phase(flown_s: float, expected_s: float) -> str:
    """What a progress bar says of a flight `flown_s` into a plan of `expected_s`: past
    the plan's end it says by how much, so that a bar full at 100 % while the vehicle
    still lands (or holds, or is late) does not read as a flight that is over."""
    late = flown_s - expected_s
    return "flying" if late < 1.0 else f"flying, {late:.0f} s past the plan's end"
