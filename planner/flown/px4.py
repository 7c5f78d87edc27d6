"""PX4 SITL with its SIH simulator in the loop: start it, fly a mission, keep its ULog.

`run_px4_sitl` starts PX4's SITL build (`make px4_sitl_default`: `bin/px4`, `etc/`,
`rootfs/`) headless in a scratch run folder (a copy of rootfs and etc, so fresh
parameters and an empty mission each time), with the SIH quadrotor (no Gazebo) at the
plan's home (SIH_LOC_LAT0 / LON0 / H0, set in the run folder's
etc/init.d-posix/px4-rc.params before the simulator starts), in lockstep at a speed-up
(PX4_SIM_SPEED_FACTOR), and stops its process group with SIGINT afterwards.
`fly_in_px4` uploads a `MissionPlan` with our own upload code (and its read-back
verification) on the API link, starts it with MAV_CMD_MISSION_START on the GCS link
(in v1.14 that one command arms and switches to AUTO.MISSION: Commander.cpp
handle_command), waits for the disarm after landing, stops PX4 so that its logger
closes the ULog, and keeps that ULog: the flown times are read from it by
`planner.flown.logs.read_ulog`, by PX4's own clock.

Links of instance N (ROMFS init.d-posix/px4-rc.mavlink), all on UDP: the GCS link at
18570 + N, the API link at 14580 + N. PX4 answers only the first peer that speaks to a
link, so we speak first on each (``udpout:``) and nothing else needs port 14550.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import shutil
import signal
import subprocess
import tempfile
import time
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from planner.files import atomic_copy
from planner.flown.simulator import (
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

__all__ = [
    "PX4_ENV",
    "Px4Flight",
    "Px4Process",
    "build_problem",
    "fly_in_px4",
    "free_px4_instance",
    "run_px4_sitl",
]

PX4_ENV = "PX4_SITL_DIR"  # the build folder, e.g. PX4-Autopilot/build/px4_sitl_default
MODEL = "sihsim_quadx"  # airframe 10040: the SIH quadrotor
GCS_PORT = 18570  # + N: the GCS link (normal mode)
API_PORT = 14580  # + N: the API / offboard link (onboard mode)
PAYLOAD_PORT = 14280  # + N: the onboard payload link (4000 B/s)
# every local UDP port instance N binds (+ N): GCS, API, payload, gimbal, SIH display
_PORTS = (GCS_PORT, API_PORT, PAYLOAD_PORT, 13030, 19450)
Px4Link = Literal["gcs", "api", "payload"]
_LINK_PORTS: dict[str, int] = {"gcs": GCS_PORT, "api": API_PORT, "payload": PAYLOAD_PORT}
_LOCK = "/tmp/px4_lock-{}"  # PX4's own lock of a running instance (posix main.cpp)
# PX4's mission protocol times out by its own clock (MAVLINK_MISSION_PROTOCOL_TIMEOUT_DEFAULT
# 5 s, mavlink_mission.h), which lockstep runs `speedup` times faster than ours: 0.5 s of
# wall time at 10, which a loaded host can miss ("IGN MISSION_ITEM: No transfer")
UPLOAD_ATTEMPTS = 3
_STOP_GRACE_S = 20.0  # SIGINT: PX4 stops its modules and closes the log, ~1 s


def build_problem(build: Path) -> str | None:
    """What makes `build` not a PX4 SITL build folder (bin/px4, etc/init.d-posix/rcS,
    rootfs/), or None when it is one."""
    if not build.is_dir():
        return f"{build}: no such folder (give PX4's build/px4_sitl_default)"
    exe = build / "bin" / "px4"
    if not (exe.is_file() and os.access(exe, os.X_OK)):
        return (f"{build}: no executable bin/px4; not a PX4 SITL build folder "
                "(make px4_sitl_default builds one)")
    for part in ("etc/init.d-posix/rcS", "rootfs"):
        if not (build / part).exists():
            return f"{build}: no {part}; not a PX4 SITL build folder"
    return None


def _instance_free(n: int) -> bool:
    """No PX4 instance `n` is running: its lock is free and its UDP ports too."""
    with contextlib.suppress(FileNotFoundError), open(_LOCK.format(n), "rb") as f:
        try:
            fcntl.lockf(f, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except OSError:
            return False
        fcntl.lockf(f, fcntl.LOCK_UN)
    return all(port_free(base + n, udp=True) for base in _PORTS)


def free_px4_instance(first: int = 0, last: int = 9) -> int:
    """An instance number with no PX4 running, its UDP ports free on loopback and no
    other planner process starting a PX4 on it (a probe: `run_px4_sitl` claims the
    number it is given or finds)."""
    for n in range(first, last + 1):
        if not instance_claimed("px4", n) and _instance_free(n):
            return n
    raise SitlError(f"no free PX4 instance in {first}..{last} (running, or ports taken)")


@dataclass
class Px4Process:
    """A running PX4 SITL: its build, instance, run folder and process."""

    build: Path
    instance: int
    speedup: float
    workdir: Path
    process: subprocess.Popen[bytes]
    log_path: Path

    def url(self, link: Px4Link = "gcs") -> str:
        """pymavlink connection string of the GCS (18570 + N), API (14580 + N) or payload
        (14280 + N) link."""
        return f"udpout:127.0.0.1:{_LINK_PORTS[link] + self.instance}"

    def output_tail(self, lines: int = 15) -> str:
        """The last lines PX4 printed (for error messages)."""
        return output_tail(self.log_path, lines)

    def ulogs(self) -> list[Path]:
        """The ULogs PX4 wrote in its run folder (log/DATE/TIME.ulg), oldest first."""
        return sorted((self.workdir / "log").glob("*/*.ulg"), key=lambda p: p.stat().st_mtime)

    def stop(self) -> None:
        """Stop PX4 (SIGINT to its process group; SIGKILL if it hangs). Safe to repeat."""
        stop_group(self.process, first=signal.SIGINT, grace_s=_STOP_GRACE_S)


def _rc_params(home: GeoPoint, params: Mapping[str, float] | None) -> str:
    """`param set` lines for px4-rc.params: the SIH home (deg x 1e7 integers, m AMSL)
    and `params`; integers are written whole (PX4 reads 1.49e+09 as 1)."""
    values: dict[str, float] = {"SIH_LOC_LAT0": round(home.lat_deg * 1e7),
                                "SIH_LOC_LON0": round(home.lon_deg * 1e7),
                                "SIH_LOC_H0": round(home.alt_amsl_m, 2)}
    values |= dict(params or {})
    return "".join(f"param set {k} {v if isinstance(v, int) else repr(float(v))}\n"
                   for k, v in values.items())


@contextlib.contextmanager
def run_px4_sitl(build: str | os.PathLike[str], *, home: GeoPoint, speedup: float = 1.0,
                 instance: int | None = None, params: Mapping[str, float] | None = None,
                 model: str = MODEL, start_timeout_s: float = 60.0,
                 logger_topics: Mapping[str, int] | None = None) -> Iterator[Px4Process]:
    """Start PX4 SIH headless at `home` (speed-up, extra `params`), stop it on exit.

    `logger_topics` (uORB topic -> interval in ms, 0 every message) makes the ULog log
    those topics only: the run folder's etc/logging/logger_topics.txt, which PX4's logger
    reads instead of SDLOG_PROFILE (LoggedTopics::initialize_logged_topics). None: PX4's
    default topics (~47 MB for a 4-minute mission).

    Waits until its GCS link's UDP port is bound. Raises SitlError when `build` is not a
    PX4 SITL build or PX4 does not come up within `start_timeout_s` (wall clock). The
    whole process group is stopped on exit (SIGINT, then SIGKILL) and the run folder
    removed: take what you need from it (`Px4Process.ulogs`) inside the block.
    """
    root = Path(build).expanduser()
    if (problem := build_problem(root)) is not None:
        raise SitlError(problem)
    numbers = range(0, 10) if instance is None else (instance,)
    with claimed_instance("px4", _instance_free, numbers) as inst:
        yield from _run_claimed(root, inst, home=home, speedup=speedup, params=params,
                                model=model, start_timeout_s=start_timeout_s,
                                logger_topics=logger_topics)


def _run_claimed(root: Path, inst: int, *, home: GeoPoint, speedup: float,
                 params: Mapping[str, float] | None, model: str, start_timeout_s: float,
                 logger_topics: Mapping[str, int] | None) -> Iterator[Px4Process]:
    """run_px4_sitl's body, on an instance number it holds."""
    workdir = Path(tempfile.mkdtemp(prefix=f"px4-{inst}-"))
    log_path = workdir / "px4.out"
    try:
        shutil.copytree(root / "rootfs", workdir, dirs_exist_ok=True)
        shutil.copytree(root / "etc", workdir / "etc")  # links followed, as cp -rL
        with open(workdir / "etc" / "init.d-posix" / "px4-rc.params", "a") as f:
            f.write(_rc_params(home, params))
        if logger_topics:
            (workdir / "etc" / "logging").mkdir(exist_ok=True)
            (workdir / "etc" / "logging" / "logger_topics.txt").write_text(
                "".join(f"{name} {int(ms)}\n" for name, ms in logger_topics.items()))
    except BaseException:
        shutil.rmtree(workdir, ignore_errors=True)
        raise
    env = {k: v for k, v in os.environ.items()
           if k not in ("PX4_HOME_LAT", "PX4_HOME_LON", "PX4_HOME_ALT")}  # they would win
    env |= {"PX4_SIM_MODEL": model, "PX4_SIMULATOR": "sihsim", "HEADLESS": "1"}
    if speedup != 1.0:
        env["PX4_SIM_SPEED_FACTOR"] = f"{speedup:g}"
    cmd = [str((root / "bin" / "px4").resolve()), "-d", "-i", str(inst), "-w", str(workdir),
           str(workdir / "etc")]
    with open(log_path, "wb") as log:
        proc = subprocess.Popen(cmd, cwd=workdir, env=env, stdout=log,
                                stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                start_new_session=True)
    px4 = Px4Process(root, inst, speedup, workdir, proc, log_path)
    try:
        port = GCS_PORT + inst
        # its own port: another PX4 that holds it would answer in its place
        wait_until_up(proc, lambda: listens(proc.pid, port, udp=True), what="PX4",
                      sign=f"bind UDP port {port}", timeout_s=start_timeout_s,
                      log_path=log_path)
        yield px4
    finally:
        px4.stop()
        shutil.rmtree(workdir, ignore_errors=True)


@dataclass(frozen=True)
class Px4Flight:
    """A flight flown in PX4 SITL: its ULog and what the upload reported."""

    ulog: Path
    upload: Any  # planner.mavlink.upload.UploadReport
    sim_duration_s: float
    wall_s: float
    texts: tuple[str, ...]


def _upload(px4: Px4Process, plan: Any, progress: Progress | None,
            link: Px4Link = "api") -> Any:
    """Upload and verify `plan`, again from the start (up to UPLOAD_ATTEMPTS times) when
    the transfer fails; the last UploadError is raised. A MissionMismatch (the vehicle
    stored something else) is never retried."""
    from planner.errors import UploadError
    from planner.mavlink.upload import MissionMismatch, upload_mission

    for attempt in range(1, UPLOAD_ATTEMPTS + 1):
        try:
            return upload_mission(px4.url(link), plan)
        except MissionMismatch:
            raise
        except UploadError:
            if attempt == UPLOAD_ATTEMPTS:
                raise
            if progress:
                progress(f"uploading again ({attempt + 1} of {UPLOAD_ATTEMPTS})", 0.0, 1.0)
    raise AssertionError("unreachable")


def fly_in_px4(plan: Any, px4: Px4Process, ulog: Path, *, expected_s: float,
               progress: Progress | None = None, command_link: Px4Link = "gcs",
               upload_link: Px4Link = "api") -> Px4Flight:
    """Upload `plan` (a MissionPlan of the px4 dialect) to a running PX4, fly it in
    AUTO.MISSION until the disarm, stop PX4 and keep the flight's ULog as `ulog`.

    `command_link` waits for the fix and starts the mission, `upload_link` takes the
    upload; they must differ (PX4 talks to the first peer on a link only). A link we
    never speak to keeps streaming to its default port (the GCS link to
    127.0.0.1:14550), for a ground station or `monitor-mission`: command on "api" and
    upload on "payload" to leave the GCS link to them.

    `expected_s` is the planned mission time; the flight is given twice that plus two
    minutes of simulated time (and as much wall time: lockstep may run slower than
    asked). A failed upload is tried again from the start (UPLOAD_ATTEMPTS in all).
    Raises SitlError (no fix, refused start, timeout, no ULog) and the upload's own
    errors (UploadError, MissionMismatch).
    """
    from pymavlink import mavutil

    if command_link == upload_link:
        raise ValueError(f"command and upload on the same PX4 link ({command_link!r}): PX4 "
                         "answers only the first peer of a link")
    t_wall = time.monotonic()
    with vehicle_link(px4.url(command_link), what="PX4", log_path=px4.log_path,
                      heartbeat_s=1.0, timeout_s=60.0) as (conn, state):
        if progress:
            progress("waiting for a position fix", 0.0, 1.0)
        wait_for(lambda: state.gps_fix >= 3 and state.home_set and state.prearm_ok, state,
                 "a GPS fix, a home position and the pre-arm checks passing", 180.0)
        if progress:
            progress("uploading", 0.0, 1.0)
        report = _upload(px4, plan, progress, upload_link)
        # from the first item (param1 0); accepted means armed and in AUTO.MISSION
        send_command(conn, state, mavutil.mavlink.MAV_CMD_MISSION_START, 0, 0,
                     what="arm and start the mission")
        sim_s = fly_until_disarm(state, expected_s=expected_s, wall_s_per_sim_s=1.0,
                                 progress=progress)
    if progress:
        progress("landed; keeping PX4's log", expected_s, expected_s)
    px4.stop()  # the logger closes the ULog (SDLOG_MODE 1 would, a moment after disarm)
    logs = px4.ulogs()
    if not logs:
        raise SitlError(f"PX4 wrote no ULog in {px4.workdir / 'log'}:\n{px4.output_tail()}")
    atomic_copy(logs[-1], ulog)  # only a whole flight's log takes the name
    return Px4Flight(ulog, report, sim_s, time.monotonic() - t_wall, tuple(state.texts))
