"""ArduCopter SITL in the loop: start the simulator, fly a mission, record the telemetry.

`run_sitl` starts an `arducopter` SITL binary headless in a scratch folder (a fresh
EEPROM each time, so the default parameters are what flies), bound to loopback, at a
speed-up, and stops it afterwards. `fly_in_sitl` uploads a `MissionPlan` with our own
upload code (and its read-back verification), arms in GUIDED, switches to AUTO, starts
the mission, waits for the disarm after landing and records everything the vehicle sent
as a tlog. The flown times are then read from that tlog by `planner.flown.logs`, the same
reader any recorded flight goes through. The binary is built from an ArduPilot checkout
by `build-sitl` (planner/cli/sitl.py).
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import socket
import subprocess
import tempfile
import threading
import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from planner.errors import PlannerError
from planner.geo import GeoPoint
from planner.wind import Wind

__all__ = [
    "SITL_ENV",
    "SitlError",
    "SitlFlight",
    "SitlProcess",
    "default_params_for",
    "fly_in_sitl",
    "free_instance",
    "run_sitl",
]

SITL_ENV = "ARDUPILOT_SITL"
DEFAULTS_ENV = "ARDUPILOT_SITL_DEFAULTS"
BASE_PORT = 5760  # SERIAL0 of instance 0; instance N uses 5760 + 10 N (SERIAL1: + 2)
COPTER_MODES = {"STABILIZE": 0, "AUTO": 3, "GUIDED": 4, "LOITER": 5, "RTL": 6, "LAND": 9}

Progress = Callable[[str, float, float], None]  # (phase, done, total) in simulated s


class SitlError(PlannerError):
    """The simulator could not be started, or the flight did not complete."""


def default_params_for(binary: Path) -> Path:
    """copter.parm of the ArduPilot tree the binary was built in (or ARDUPILOT_SITL_DEFAULTS).

    A binary at <tree>/build/sitl/bin/arducopter has its defaults at
    <tree>/Tools/autotest/default_params/copter.parm.
    """
    env = os.environ.get(DEFAULTS_ENV)
    if env:
        path = Path(env)
    else:
        path = binary.resolve().parents[3] / "Tools" / "autotest" / "default_params" / \
            "copter.parm" if len(binary.resolve().parents) > 3 else Path("copter.parm")
    if not path.is_file():
        raise SitlError(f"{binary}: no default parameters at {path}; set {DEFAULTS_ENV} to "
                        "ArduPilot's Tools/autotest/default_params/copter.parm")
    return path


def _port_free(port: int) -> bool:
    with socket.socket() as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def free_instance(first: int = 0, last: int = 60) -> int:
    """An instance number whose SITL TCP ports (5760 + 10 N .. + 3) are free on loopback."""
    for inst in range(first, last + 1):
        if all(_port_free(BASE_PORT + 10 * inst + k) for k in range(4)):
            return inst
    raise SitlError(f"no free SITL instance in {first}..{last} (their TCP ports are taken)")


@dataclass
class SitlProcess:
    """A running SITL: its instance, scratch folder and process."""

    binary: Path
    instance: int
    speedup: float
    workdir: Path
    process: subprocess.Popen[bytes]
    log_path: Path

    def url(self, serial: int = 0) -> str:
        """pymavlink connection string of SERIAL0 (5760 + 10 N) or SERIAL1 (+ 2)."""
        return f"tcp:127.0.0.1:{BASE_PORT + 10 * self.instance + (2 if serial else 0)}"

    def output_tail(self, lines: int = 15) -> str:
        """The last lines the simulator printed (for error messages)."""
        try:
            text = self.log_path.read_text(errors="replace")
        except OSError:
            return ""
        return "\n".join(text.splitlines()[-lines:])


def sitl_wind_params(wind: Wind) -> dict[str, float]:
    """SITL's wind parameters for `wind`: SIM_WIND_SPD (m/s), SIM_WIND_DIR (the direction
    it blows from, degrees, as ours; libraries/SITL/SIM_Aircraft.cpp update_wind),
    SIM_WIND_TURB (m/s, the gusts' standard deviation) and the boundary layer: below
    SIM_WIND_T_ALT the wind weakens as sqrt(height / SIM_WIND_T_ALT) (SIM_WIND_T 0,
    SITL_State.cpp), the planner's law with its height_m; height_m 0 is the same wind at
    every height (SIM_WIND_T 1)."""
    params: dict[str, float] = {"SIM_WIND_SPD": wind.speed_m_s, "SIM_WIND_DIR": wind.from_deg,
                                "SIM_WIND_TURB": wind.turbulence_m_s}
    if wind.height_m > 0.0:
        return params | {"SIM_WIND_T": 0, "SIM_WIND_T_ALT": wind.height_m}
    return params | {"SIM_WIND_T": 1}


@contextlib.contextmanager
def run_sitl(binary: str | os.PathLike[str], *, home: GeoPoint, speedup: float = 10.0,
             instance: int | None = None, defaults: Path | None = None,
             params: Mapping[str, float] | None = None, serial1: str | None = None,
             model: str = "quad", start_timeout_s: float = 60.0,
             wind: Wind | None = None) -> Iterator[SitlProcess]:
    """Start `binary` headless (home, speed-up, default parameters), stop it on exit.

    `params` are written to an extra parameter file loaded after the defaults, with the
    simulator's wind (`sitl_wind_params`) when `wind` is given; `serial1`
    is a SITL serial device for SERIAL1 (e.g. ``udpclient:127.0.0.1:14550``). Waits until
    its SERIAL0 TCP port accepts connections. Raises SitlError when the binary is missing
    or does not come up within `start_timeout_s` (wall clock). The simulator's whole
    process group is stopped on exit.
    """
    exe = Path(binary)
    if not (exe.is_file() and os.access(exe, os.X_OK)):
        raise SitlError(f"{exe}: not an executable SITL binary (build one with build-sitl)")
    parm_file = defaults if defaults is not None else default_params_for(exe)
    if not parm_file.is_file():
        raise SitlError(f"SITL defaults {parm_file} not found; set {DEFAULTS_ENV}")
    inst = free_instance() if instance is None else instance
    workdir = Path(tempfile.mkdtemp(prefix=f"sitl{inst}-"))
    log_path = workdir / "sitl.log"
    files = [str(parm_file.resolve())]
    if wind is not None:
        params = {**sitl_wind_params(wind), **(params or {})}
    if params:
        extra = workdir / "extra.parm"
        extra.write_text("".join(f"{k} {v}\n" for k, v in params.items()))
        files.append(str(extra))
    cmd = [str(exe.resolve()), "--model", model, "--speedup", f"{speedup:g}",
           "--defaults", ",".join(files),
           "--home", f"{home.lat_deg:.8f},{home.lon_deg:.8f},{home.alt_amsl_m:.2f},0",
           "-I", str(inst)]
    if serial1:
        cmd += ["--serial1", serial1]
    with open(log_path, "wb") as log:
        proc = subprocess.Popen(cmd, cwd=workdir, stdout=log, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL, start_new_session=True)
    sitl = SitlProcess(exe, inst, speedup, workdir, proc, log_path)
    try:
        port = BASE_PORT + 10 * inst
        deadline = time.monotonic() + start_timeout_s
        while True:
            if proc.poll() is not None:
                raise SitlError(f"{exe} exited with {proc.returncode} at start:\n"
                                f"{sitl.output_tail()}")
            with socket.socket() as s, contextlib.suppress(OSError):
                s.settimeout(0.5)
                s.connect(("127.0.0.1", port))
                break
            if time.monotonic() > deadline:
                raise SitlError(f"{exe} did not open port {port} within {start_timeout_s:g} s:"
                                f"\n{sitl.output_tail()}")
            time.sleep(0.2)
        yield sitl
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=5)
        shutil.rmtree(workdir, ignore_errors=True)


# --- flying --------------------------------------------------------------------------


@dataclass
class _State:
    """What the reader thread has seen so far (shared with the commanding thread)."""

    boot_s: float = 0.0
    armed: bool = False
    mode: int | None = None
    ever_armed: bool = False
    landed_after_flight: bool = False
    prearm_ok: bool = False
    gps_fix: int = 0
    ekf_gps: bool = False
    texts: list[str] = field(default_factory=list)
    acks: dict[int, int] = field(default_factory=dict)
    error: BaseException | None = None


@dataclass(frozen=True)
class SitlFlight:
    """A flight flown in SITL: the tlog it recorded and what the upload reported."""

    tlog: Path
    upload: Any  # planner.mavlink.upload.UploadReport
    sim_duration_s: float
    wall_s: float
    texts: tuple[str, ...]


class _Reader(threading.Thread):
    """Reads every message from the vehicle into the tlog and the shared state."""

    def __init__(self, conn: Any, state: _State) -> None:
        super().__init__(daemon=True)
        self.conn, self.state, self.stop = conn, state, threading.Event()

    def run(self) -> None:
        st = self.state
        try:
            while not self.stop.is_set():
                msg = self.conn.recv_match(blocking=True, timeout=0.2)
                if msg is None:
                    continue
                kind = msg.get_type()
                if msg.get_srcSystem() != 1:
                    continue
                boot = getattr(msg, "time_boot_ms", None)
                if isinstance(boot, int) and boot > 0:
                    st.boot_s = boot / 1000.0
                if kind == "HEARTBEAT" and msg.get_srcComponent() == 1:
                    armed = bool(msg.base_mode & 128)
                    if st.armed and not armed and st.ever_armed:
                        st.landed_after_flight = True
                    st.armed = armed
                    st.ever_armed |= armed
                    st.mode = int(msg.custom_mode)
                elif kind == "SYS_STATUS":
                    st.prearm_ok = bool(msg.onboard_control_sensors_health & 0x10000000)
                elif kind == "GPS_RAW_INT":
                    st.gps_fix = int(msg.fix_type)
                elif kind == "STATUSTEXT":
                    st.texts.append(str(msg.text))
                    if "is using GPS" in msg.text:
                        st.ekf_gps = True
                elif kind == "COMMAND_ACK":
                    st.acks[int(msg.command)] = int(msg.result)
        except BaseException as exc:  # the link died: the commanding side reports it
            st.error = exc


def _wait(cond: Callable[[], bool], state: _State, what: str, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while not cond():
        if state.error is not None:
            raise SitlError(f"telemetry link failed while waiting for {what}: {state.error}")
        if time.monotonic() > deadline:
            last = "; ".join(state.texts[-5:]) or "no messages"
            raise SitlError(f"timed out after {timeout_s:g} s waiting for {what} "
                            f"(last messages: {last})")
        time.sleep(0.05)


def _command(conn: Any, state: _State, command: int, *params: float, what: str,
             timeout_s: float = 5.0) -> None:
    """COMMAND_LONG until ACCEPTED (a few tries); SitlError with the vehicle's words."""
    p = [*params, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0][:7]
    for _ in range(5):
        state.acks.pop(command, None)
        conn.mav.command_long_send(conn.target_system, conn.target_component, command, 0, *p)
        deadline = time.monotonic() + timeout_s
        while command not in state.acks and time.monotonic() < deadline:
            time.sleep(0.02)
        if state.acks.get(command) == 0:
            return
        time.sleep(1.0)
    last = "; ".join(state.texts[-5:])
    raise SitlError(f"the vehicle refused to {what} (result {state.acks.get(command)}; "
                    f"last messages: {last})")


def _set_mode(conn: Any, state: _State, mode: str, wait: bool = True) -> None:
    """Switch the flight mode (accepted ACK), and wait for the heartbeat to show it."""
    from pymavlink import mavutil

    _command(conn, state, mavutil.mavlink.MAV_CMD_DO_SET_MODE,
             mavutil.mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, COPTER_MODES[mode],
             what=f"switch to {mode}")
    if wait:
        _wait(lambda: state.mode == COPTER_MODES[mode], state, f"mode {mode}", 10.0)


def fly_in_sitl(plan: Any, sitl: SitlProcess, tlog: Path, *, expected_s: float,
                progress: Progress | None = None) -> SitlFlight:
    """Upload `plan` (a MissionPlan) to a running SITL, fly it in AUTO, record a tlog.

    `expected_s` is the planned mission time; the flight is given twice that plus two
    minutes of simulated time to end in a disarm. Raises SitlError (no fix, refused
    arming, timeout) and the upload's own errors (UploadError, MissionMismatch).
    """
    from pymavlink import mavutil

    from planner.mavlink.upload import upload_mission

    t_wall = time.monotonic()
    speed = max(sitl.speedup, 1.0)
    conn = mavutil.mavlink_connection(sitl.url(0), source_system=255, source_component=190,
                                      autoreconnect=False)
    tmp = tlog.with_name(f".{tlog.name}.part")
    conn.setup_logfile(str(tmp), mode="wb")
    state = _State()
    reader = _Reader(conn, state)
    try:
        hb = conn.wait_heartbeat(timeout=30)
        if hb is None:
            raise SitlError(f"no heartbeat from the SITL on {sitl.url(0)}:\n"
                            f"{sitl.output_tail()}")
        reader.start()
        conn.mav.request_data_stream_send(conn.target_system, conn.target_component,
                                          mavutil.mavlink.MAV_DATA_STREAM_ALL, 10, 1)
        # the position at 20 Hz: arrival and dwell are timed from it
        _command(conn, state, mavutil.mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
                 mavutil.mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 50_000,
                 what="stream the position at 20 Hz")
        # the landed state at 5 Hz: the landing's time in the tlog (flown.landed_s)
        _command(conn, state, mavutil.mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
                 mavutil.mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, 200_000,
                 what="stream the landed state at 5 Hz")
        if progress:
            progress("waiting for a position fix", 0.0, 1.0)
        _wait(lambda: state.gps_fix >= 3 and state.ekf_gps and state.prearm_ok, state,
              "a GPS fix and the EKF using it (pre-arm checks passing)", 120.0 / speed + 60.0)
        if progress:
            progress("uploading", 0.0, 1.0)
        report = upload_mission(sitl.url(1), plan)
        _set_mode(conn, state, "GUIDED")
        # arm, then AUTO at once: the plan's clock starts when arming and the first item
        # coincide (ARMING_DELAY and the spool-up are in the take-off overhead), as in the
        # reference flight; the accepted ACK means armed, the heartbeat comes at 1 Hz
        _command(conn, state, mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, what="arm")
        _set_mode(conn, state, "AUTO", wait=False)
        _command(conn, state, mavutil.mavlink.MAV_CMD_MISSION_START, 0, 0,
                 what="start the mission")
        start_boot = state.boot_s
        budget_sim = 2.0 * expected_s + 120.0
        deadline = time.monotonic() + budget_sim / speed + 30.0
        while not state.landed_after_flight:
            if state.error is not None:
                raise SitlError(f"telemetry link failed in flight: {state.error}")
            if time.monotonic() > deadline or state.boot_s - start_boot > budget_sim:
                raise SitlError(f"the mission did not end in a disarm within {budget_sim:.0f} s "
                                f"of simulated time (last messages: "
                                f"{'; '.join(state.texts[-5:])})")
            if progress:
                progress("flying", state.boot_s - start_boot, expected_s)
            time.sleep(0.1)
        time.sleep(0.5)  # the messages that follow the disarm
        sim_s = state.boot_s - start_boot
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    finally:
        reader.stop.set()
        if reader.is_alive():
            reader.join(timeout=2.0)
        conn.close()
    os.replace(tmp, tlog)  # only a whole flight's log takes the name
    return SitlFlight(tlog, report, sim_s, time.monotonic() - t_wall, tuple(state.texts))
