"""ArduCopter SITL in the loop: start the simulator, fly a mission, record the telemetry.

`run_sitl` starts an `arducopter` SITL binary headless in a scratch folder (a fresh
EEPROM each time, so the default parameters are what flies), bound to loopback, at a
speed-up, and stops it afterwards. `fly_in_sitl` uploads a `MissionPlan` with our own
upload code (and its read-back verification), arms in GUIDED, switches to AUTO, starts
the mission, waits for the disarm after landing and records everything the vehicle sent
as a tlog. The flown times are then read from that tlog by `planner.flown.logs`, the same
reader any recorded flight goes through. The binary is built from an ArduPilot checkout
by `build-sitl` (planner/cli/sitl.py). What PX4 SITL (`planner.flown.px4`) shares with
this module, the process group and the commanding link, is in `planner.flown.simulator`.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import socket
import subprocess
import tempfile
import time
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from planner.files import atomic_copy
from planner.flown.simulator import (
    LinkState,
    Progress,
    SitlError,
    claimed_instance,
    fly_until_disarm,
    instance_claimed,
    listens,
    output_tail,
    port_free,
    send_command,
    stop_group,
    vehicle_link,
    wait_for,
    wait_until_up,
)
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


def _ports_free(inst: int) -> bool:
    return all(port_free(BASE_PORT + 10 * inst + k) for k in range(4))


def free_instance(first: int = 0, last: int = 60) -> int:
    """An instance number whose SITL TCP ports (5760 + 10 N .. + 3) are free on loopback
    and that no other planner process is starting a SITL on (a probe: `run_sitl` claims
    the number it is given or finds)."""
    for inst in range(first, last + 1):
        if not instance_claimed("arducopter", inst) and _ports_free(inst):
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
        return output_tail(self.log_path, lines)

    def dataflash_logs(self) -> list[Path]:
        """The dataflash logs ArduCopter wrote in its scratch folder (logs/NNNNNNNN.BIN,
        one per arming), oldest first."""
        return sorted((self.workdir / "logs").glob("*.BIN"))

    def stop(self) -> None:
        """Stop the simulator (SIGTERM to its process group, SIGKILL if it hangs); its
        scratch folder stays until `run_sitl`'s block ends. Safe to repeat."""
        stop_group(self.process)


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
    numbers = range(0, 61) if instance is None else (instance,)
    with claimed_instance("arducopter", _ports_free, numbers) as inst:
        yield from _run_claimed(exe, inst, home=home, speedup=speedup, parm_file=parm_file,
                                params=params, serial1=serial1, model=model,
                                start_timeout_s=start_timeout_s, wind=wind)


def _run_claimed(exe: Path, inst: int, *, home: GeoPoint, speedup: float, parm_file: Path,
                 params: Mapping[str, float] | None, serial1: str | None, model: str,
                 start_timeout_s: float, wind: Wind | None) -> Iterator[SitlProcess]:
    """run_sitl's body, on an instance number it holds."""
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
        # its own port: a SITL that could not bind it exits, another's would answer
        wait_until_up(proc, lambda: listens(proc.pid, port) and _accepts(port), what=str(exe),
                      sign=f"open port {port}", timeout_s=start_timeout_s, log_path=log_path)
        yield sitl
    finally:
        stop_group(proc)
        shutil.rmtree(workdir, ignore_errors=True)


def _accepts(port: int) -> bool:
    """True when a TCP connection to `port` on loopback is accepted."""
    with socket.socket() as s:
        s.settimeout(0.5)
        try:
            s.connect(("127.0.0.1", port))
        except OSError:
            return False
    return True


# --- flying --------------------------------------------------------------------------


@dataclass(frozen=True)
class SitlFlight:
    """A flight flown in SITL: the tlog it recorded and what the upload reported."""

    tlog: Path
    upload: Any  # planner.mavlink.upload.UploadReport
    sim_duration_s: float
    wall_s: float
    texts: tuple[str, ...]


def _set_mode(conn: Any, state: LinkState, mode: str, wait: bool = True) -> None:
    """Switch the flight mode (accepted ACK), and wait for the heartbeat to show it."""
    from pymavlink import mavutil

    send_command(conn, state, mavutil.mavlink.MAV_CMD_DO_SET_MODE,
                 mavutil.mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, COPTER_MODES[mode],
                 what=f"switch to {mode}")
    if wait:
        wait_for(lambda: state.mode == COPTER_MODES[mode], state, f"mode {mode}", 10.0)


def fly_in_sitl(plan: Any, sitl: SitlProcess, tlog: Path, *, expected_s: float,
                progress: Progress | None = None,
                dataflash: Path | None = None) -> SitlFlight:
    """Upload `plan` (a MissionPlan) to a running SITL, fly it in AUTO, record a tlog.

    `expected_s` is the planned mission time; the flight is given twice that plus two
    minutes of simulated time to end in a disarm. With `dataflash`, ArduCopter's own
    log of the flight (logs/*.BIN: its clock at loop rate, the position controller's
    targets, PSCN/PSCE/PSCD) is kept there too, and the simulator is stopped. Raises
    SitlError (no fix, refused arming, timeout, no dataflash log) and the upload's own
    errors (UploadError, MissionMismatch).
    """
    from pymavlink import mavutil

    from planner.mavlink.upload import upload_mission

    m = mavutil.mavlink
    t_wall = time.monotonic()
    speed = max(sitl.speedup, 1.0)
    tmp = tlog.with_name(f".{tlog.name}.part")
    try:
        with vehicle_link(sitl.url(0), what="the SITL", log_path=sitl.log_path,
                          record=tmp) as (conn, state):
            conn.mav.request_data_stream_send(conn.target_system, conn.target_component,
                                              m.MAV_DATA_STREAM_ALL, 10, 1)
            # the position at 20 Hz: arrival and dwell are timed from it
            send_command(conn, state, m.MAV_CMD_SET_MESSAGE_INTERVAL,
                         m.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 50_000,
                         what="stream the position at 20 Hz")
            # the landed state at 5 Hz: the landing's time in the tlog (flown.landed_s)
            send_command(conn, state, m.MAV_CMD_SET_MESSAGE_INTERVAL,
                         m.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, 200_000,
                         what="stream the landed state at 5 Hz")
            # the battery at 5 Hz: the flown energy per leg (planner.flown.logs.BatterySeries)
            send_command(conn, state, m.MAV_CMD_SET_MESSAGE_INTERVAL,
                         m.MAVLINK_MSG_ID_BATTERY_STATUS, 200_000,
                         what="stream the battery at 5 Hz")
            if progress:
                progress("waiting for a position fix", 0.0, 1.0)
            wait_for(lambda: state.gps_fix >= 3 and state.ekf_gps and state.prearm_ok, state,
                     "a GPS fix and the EKF using it (pre-arm checks passing)",
                     120.0 / speed + 60.0)
            if progress:
                progress("uploading", 0.0, 1.0)
            report = upload_mission(sitl.url(1), plan)
            _set_mode(conn, state, "GUIDED")
            # arm, then AUTO at once: the plan's clock starts when arming and the first
            # item coincide (ARMING_DELAY and the spool-up are in the take-off overhead),
            # as in the reference flight; the accepted ACK means armed, the heartbeat
            # comes at 1 Hz
            send_command(conn, state, m.MAV_CMD_COMPONENT_ARM_DISARM, 1, what="arm")
            _set_mode(conn, state, "AUTO", wait=False)
            send_command(conn, state, m.MAV_CMD_MISSION_START, 0, 0, what="start the mission")
            sim_s = fly_until_disarm(state, expected_s=expected_s,
                                     wall_s_per_sim_s=1.0 / speed, progress=progress)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    os.replace(tmp, tlog)  # only a whole flight's log takes the name
    if dataflash is not None:
        if progress:
            progress("landed; keeping the dataflash log", expected_s, expected_s)
        _keep_dataflash(sitl, dataflash)
    return SitlFlight(tlog, report, sim_s, time.monotonic() - t_wall, tuple(state.texts))


def _keep_dataflash(sitl: SitlProcess, dest: Path, settle_s: float = 0.5,
                    timeout_s: float = 10.0) -> None:
    """Copy the flight's dataflash log, the newest, to `dest` (`files.atomic_copy`) once
    ArduCopter has stopped writing it: disarmed, its logger stops (LOG_DISARMED 0); the
    file is taken when its size has not changed for `settle_s` (at most `timeout_s`),
    then the simulator is stopped."""
    deadline = time.monotonic() + timeout_s
    size = -1
    while time.monotonic() < deadline and (logs := sitl.dataflash_logs()):
        now = logs[-1].stat().st_size
        if now == size:
            break
        size = now
        time.sleep(settle_s)
    sitl.stop()
    logs = sitl.dataflash_logs()
    if not logs:
        raise SitlError(f"ArduCopter SITL wrote no dataflash log in {sitl.workdir / 'logs'}:"
                        f"\n{sitl.output_tail()}")
    atomic_copy(logs[-1], dest)
