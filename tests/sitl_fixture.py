"""Start a headless ArduCopter SITL for a test, and always stop it (independent of planner).

    with start_sitl(binary, speedup=20) as sitl:      # waits for a heartbeat
        upload_mission(sitl.url, plan)               # "tcp:127.0.0.1:5770"

`start_sitl(binary, *, speedup=20, instance=None, home=SITL_HOME, defaults=None,
params=None, serial1=None, wait_heartbeat=True, timeout_s=60)` is a context manager
yielding a `Sitl` (url, instance, workdir, log path, process). It runs
``BINARY --model quad --speedup N --defaults copter.parm[,extra.parm] --home LAT,LON,ALT,HDG
-I N`` in a fresh temporary directory (so a fresh eeprom.bin: default parameters, empty
mission), on a free instance (TCP 5760 + 10 N must be free), and kills it (its whole
process group) on exit. `copter.parm` is found relative to the binary
(``<tree>/build/sitl/bin/arducopter`` -> ``<tree>/Tools/autotest/default_params``) unless
ARDUPILOT_SITL_DEFAULTS or `defaults` names it. With `wait_heartbeat=False` it returns
as soon as the TCP port listens, so the caller's first connection meets the boot.
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import tempfile
import time
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path

SITL_ENV = "ARDUPILOT_SITL"
DEFAULTS_ENV = "ARDUPILOT_SITL_DEFAULTS"
SITL_HOME = (-35.363262, 149.165237, 584.0, 0.0)  # CMAC, ArduPilot's usual SITL home
BASE_PORT = 5760


@dataclass(frozen=True)
class Sitl:
    """A running SITL: connect to `url` (its SERIAL0, TCP)."""

    url: str
    instance: int
    workdir: Path
    log: Path
    process: subprocess.Popen[bytes]


def copter_defaults(binary: str | os.PathLike[str]) -> Path:
    """copter.parm beside the binary's ArduPilot tree, or ARDUPILOT_SITL_DEFAULTS."""
    env = os.environ.get(DEFAULTS_ENV)
    if env:
        return Path(env)
    return (Path(binary).resolve().parent / "../../../Tools/autotest/default_params/"
            "copter.parm").resolve()


def _port_free(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def free_instance(first: int = 1, last: int = 60) -> int:
    """An instance number whose SITL TCP ports (5760 + 10 N .. + 3) are all free."""
    for n in range(first, last + 1):
        if all(_port_free(BASE_PORT + 10 * n + k) for k in range(4)):
            return n
    raise RuntimeError(f"no free SITL instance in {first}..{last}")


def _wait_listening(port: int, proc: subprocess.Popen[bytes], deadline: float) -> None:
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"SITL exited with code {proc.returncode} before listening")
        with socket.socket() as s:
            s.settimeout(0.2)
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.1)
    raise TimeoutError(f"SITL did not listen on TCP {port}")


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
    """Run an ArduCopter SITL for the duration of the block; see the module docstring.

    `params` are written to an extra parameter file loaded after `defaults`; `serial1` is
    a SITL serial device (e.g. ``udpclient:127.0.0.1:14550``).
    """
    n = free_instance() if instance is None else instance
    parm = Path(defaults) if defaults is not None else copter_defaults(binary)
    if not parm.is_file():
        raise FileNotFoundError(f"SITL defaults {parm} not found; set {DEFAULTS_ENV}")
    with tempfile.TemporaryDirectory(prefix=f"sitl{n}-") as tmp:
        work = Path(tmp)
        files = [str(parm)]
        if params:
            extra = work / "extra.parm"
            extra.write_text("".join(f"{k} {v}\n" for k, v in params.items()))
            files.append(str(extra))
        cmd = [str(binary), "--model", "quad", "--speedup", f"{speedup:g}",
               "--defaults", ",".join(files), "--home", ",".join(f"{v:g}" for v in home),
               f"-I{n}"]
        if serial1:
            cmd += ["--serial1", serial1]
        log = work / "sitl.log"
        with log.open("wb") as out:
            proc = subprocess.Popen(cmd, cwd=work, stdout=out, stderr=subprocess.STDOUT,
                                    stdin=subprocess.DEVNULL, start_new_session=True)
        try:
            port = BASE_PORT + 10 * n
            deadline = time.monotonic() + timeout_s
            _wait_listening(port, proc, deadline)
            url = f"tcp:127.0.0.1:{port}"
            if wait_heartbeat:
                _wait_heartbeat(url, deadline)
            yield Sitl(url, n, work, log, proc)
        finally:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGTERM)
            try:
                proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(proc.pid, signal.SIGKILL)
                proc.wait(timeout=5)
