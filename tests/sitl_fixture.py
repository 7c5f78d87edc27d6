"""Start a headless ArduCopter SITL for a test, and always stop it.

    with start_sitl(binary, speedup=20) as sitl:      # waits for a heartbeat past BOOT
        upload_mission(sitl.url, plan)               # "tcp:127.0.0.1:5770"

`start_sitl(binary, *, speedup=20, instance=None, home=SITL_HOME, defaults=None,
params=None, serial1=None, wait_heartbeat=True, timeout_s=60)` is a context manager
yielding a `Sitl` (url, instance, workdir, log path, process). The process itself is
started and stopped by the product's `planner.flown.sitl.run_sitl` (a fresh temporary
directory, so a fresh eeprom.bin: default parameters, empty mission; a free instance;
its whole process group killed on exit); this module adds what tests want on top: the
wait for a heartbeat past MAV_STATE_BOOT (`wait_heartbeat=False` returns as soon as the
TCP port listens, so the caller's first connection meets the boot).
"""

from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from subprocess import Popen

from planner.flown.sitl import DEFAULTS_ENV, SITL_ENV, default_params_for, free_instance, run_sitl
from planner.geo import GeoPoint

__all__ = ["DEFAULTS_ENV", "SITL_ENV", "SITL_HOME", "Sitl", "copter_defaults",
           "free_instance", "start_sitl"]

SITL_HOME = (-35.363262, 149.165237, 584.0, 0.0)  # CMAC, ArduPilot's usual SITL home


@dataclass(frozen=True)
class Sitl:
    """A running SITL: connect to `url` (its SERIAL0, TCP)."""

    url: str
    instance: int
    workdir: Path
    log: Path
    process: Popen[bytes]


def copter_defaults(binary: str | os.PathLike[str]) -> Path:
    """copter.parm beside the binary's ArduPilot tree, or ARDUPILOT_SITL_DEFAULTS."""
    return default_params_for(Path(binary))


def _wait_heartbeat(url: str, deadline: float) -> None:
    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink import mavutil

    conn = mavutil.mavlink_connection(url, retries=0, source_system=254, source_component=1)
    try:
        while time.monotonic() < deadline:
            msg = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
            # MAV_STATE_BOOT (1) is left once the mission storage is initialised.
            if msg is not None and msg.get_srcSystem() == 1 and msg.system_status != 1:
                return
        raise TimeoutError(f"no heartbeat from the SITL at {url}")
    finally:
        conn.close()


@contextlib.contextmanager
def start_sitl(binary: str | os.PathLike[str], *, speedup: float = 20.0,
               instance: int | None = None,
               home: tuple[float, float, float, float] = SITL_HOME,
               defaults: str | os.PathLike[str] | None = None,
               params: Mapping[str, float] | None = None, serial1: str | None = None,
               wait_heartbeat: bool = True, timeout_s: float = 60.0) -> Iterator[Sitl]:
    """Run an ArduCopter SITL for the duration of the block; see the module docstring."""
    with run_sitl(binary, home=GeoPoint(home[0], home[1], home[2]), speedup=speedup,
                  instance=free_instance(1) if instance is None else instance,
                  defaults=None if defaults is None else Path(defaults), params=params,
                  serial1=serial1, start_timeout_s=timeout_s) as proc:
        url = proc.url(0)
        if wait_heartbeat:
            _wait_heartbeat(url, time.monotonic() + timeout_s)
        yield Sitl(url, proc.instance, proc.workdir, proc.log_path, proc.process)
