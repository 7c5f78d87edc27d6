"""`build-sitl`: build the ArduCopter SITL binary from an ArduPilot source tree.

The tree is a normal ArduPilot checkout (github.com/ArduPilot/ardupilot) with its
submodules; our flight logs were flown with commit 90700977c553 (Copter 4.7-dev). The
build needs gcc/g++ and, in the Python that runs waf, empy 3.3.4, pexpect and future:
they go into a virtual environment of their own beside the tree, so nothing is
installed into the planner's environment. `./waf configure --board sitl` then
`./waf copter` take about 20 minutes on two cores; a rebuild is incremental.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import venv
from pathlib import Path

from planner.cli.common import EXIT_BAD_INPUT, EXIT_FAIL, EXIT_OK, run_guarded
from planner.errors import PlannerError

BUILD_PACKAGES = ("empy==3.3.4", "pexpect", "future", "setuptools")
BINARY = Path("build") / "sitl" / "bin" / "arducopter"

# --loopback: bind SITL's TCP serial ports and its UDP RC input to 127.0.0.1 (stock SITL
# listens on every interface), for sandboxes that refuse the wildcard address.
_UART = "libraries/AP_HAL_SITL/UARTDriver.cpp"
_RCIN = "libraries/AP_RCProtocol/AP_RCProtocol_UDP.cpp"
_MARK = "// build-sitl: loopback"

DESCRIPTION = __doc__.split("\n\n", 1)[1] if __doc__ else ""

EPILOG = """\
examples:
  git clone --recurse-submodules https://github.com/ArduPilot/ardupilot ~/ardupilot
  build-sitl ~/ardupilot
  export ARDUPILOT_SITL=~/ardupilot/build/sitl/bin/arducopter
  validate-mission mission.plan -o flown.html --sitl

exit codes: 0 built, 1 the build failed (the log names the step), 2 not an ArduPilot tree
or a tool is missing, 130 interrupted (Ctrl-C).
"""


class BuildError(PlannerError):
    """A build step failed; the message names it and its log."""


class NotATree(PlannerError):
    """The given folder is not an ArduPilot checkout ready to build."""


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="build-sitl", description=DESCRIPTION, epilog=EPILOG,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("tree", type=Path, help="ArduPilot source tree (with its submodules)")
    p.add_argument("-j", "--jobs", type=int, default=os.cpu_count() or 1,
                   help="parallel compile jobs (default: all cores)")
    p.add_argument("--venv", type=Path,
                   help="virtual environment for waf's Python packages (default: "
                   "TREE/.build-sitl-venv)")
    p.add_argument("--loopback", action="store_true",
                   help="patch the SITL to listen on 127.0.0.1 only (idempotent; stock "
                   "SITL listens on all interfaces)")
    p.add_argument("--log", type=Path, help="build log (default: TREE/build-sitl.log)")
    return p


def check_tree(tree: Path) -> None:
    """Raise NotATree unless `tree` holds ArduPilot's wscript, waf and the MAVLink module."""
    if not (tree / "wscript").is_file() or not (tree / "ArduCopter").is_dir():
        raise NotATree(f"{tree}: not an ArduPilot source tree (no wscript / ArduCopter)")
    missing = [m for m in ("modules/waf/waf-light", "modules/mavlink/message_definitions")
               if not (tree / m).exists()]
    if missing:
        raise NotATree(f"{tree}: submodules missing ({', '.join(missing)}); run "
                       "'git submodule update --init --recursive' in it")
    for tool in ("gcc", "g++"):
        if shutil.which(tool) is None:
            raise NotATree(f"{tool} not found: the SITL build needs a C/C++ compiler "
                           "(e.g. apt-get install build-essential)")


def apply_loopback(tree: Path) -> list[str]:
    """Bind SITL's listening sockets to 127.0.0.1; returns the files changed (none twice)."""
    changed = []
    uart = tree / _UART
    text = uart.read_text()
    if _MARK not in text:
        new, n = re.subn(r"^(\s*)_listen_sockaddr\.sin_family = AF_INET;\n",
                         lambda m: f"{m.group(0)}{m.group(1)}_listen_sockaddr.sin_addr.s_addr "
                         f"= htonl(INADDR_LOOPBACK);  {_MARK}\n", text, flags=re.M)
        if n == 0:
            raise BuildError(f"{uart}: found no listening socket to bind to loopback")
        uart.write_text(new)
        changed.append(_UART)
    rcin = tree / _RCIN
    text = rcin.read_text()
    if '"0.0.0.0"' in text:
        rcin.write_text(text.replace('"0.0.0.0"', '"127.0.0.1"'))
        changed.append(_RCIN)
    return changed


def _run(cmd: list[str], *, cwd: Path, env: dict[str, str], log: Path, step: str) -> None:
    with open(log, "a", encoding="utf-8") as fh:
        fh.write(f"\n$ {' '.join(cmd)}\n")
        fh.flush()
        proc = subprocess.Popen(cmd, cwd=cwd, env=env, stdout=subprocess.PIPE,
                                stderr=subprocess.STDOUT, text=True, errors="replace")
        assert proc.stdout is not None
        for line in proc.stdout:
            fh.write(line)
            if re.match(r"^\[\s*\d+/\d+\]", line):  # waf's progress: [ 12/1380] Compiling
                print(f"\r{step}: {line.split(']')[0]}]", end="", file=sys.stderr, flush=True)
        rc = proc.wait()
    print(file=sys.stderr)
    if rc != 0:
        raise BuildError(f"{step} failed (exit {rc}); see {log}")


def build(tree: Path, *, jobs: int, venv_dir: Path, log: Path, loopback: bool) -> Path:
    """Build arducopter SITL in `tree`; returns the binary. Raises BuildError / NotATree."""
    check_tree(tree)
    if loopback:
        for f in apply_loopback(tree):
            print(f"patched {f} to listen on 127.0.0.1", file=sys.stderr)
    py = venv_dir / "bin" / "python"
    if not py.exists():
        print(f"creating {venv_dir} for waf's Python packages", file=sys.stderr)
        venv.create(venv_dir, with_pip=True)
    env = dict(os.environ, PATH=f"{venv_dir / 'bin'}{os.pathsep}{os.environ.get('PATH', '')}")
    env.pop("PYTHONPATH", None)
    log.write_text("")
    _run([str(py), "-m", "pip", "install", "-q", *BUILD_PACKAGES], cwd=tree, env=env, log=log,
         step="installing empy, pexpect, future")
    # the submodules were checked above; waf would otherwise fetch more (gtest) online
    _run([str(py), "waf", "configure", "--board", "sitl", "--no-submodule-update"],
         cwd=tree, env=env, log=log,
         step="waf configure --board sitl")
    _run([str(py), "waf", "copter", f"-j{jobs}"], cwd=tree, env=env, log=log,
         step="waf copter")
    binary = tree / BINARY
    if not binary.is_file():
        raise BuildError(f"waf finished but {binary} is not there; see {log}")
    return binary


def build_paths(tree: Path, venv: Path | None, log: Path | None) -> tuple[Path, Path]:
    """The venv and the log of a build: as given, relative to where the command runs (not
    to the tree, where the build runs), else inside the tree."""
    return (venv.expanduser().absolute() if venv else tree / ".build-sitl-venv",
            log.expanduser().absolute() if log else tree / "build-sitl.log")


def main(argv: list[str] | None = None) -> int:
    """Console entry point of build-sitl."""
    parser = _parser()
    args = parser.parse_args(argv)
    if args.jobs < 1:
        parser.error("--jobs must be >= 1")

    def body() -> int:
        tree = args.tree.expanduser().resolve()
        venv_dir, log = build_paths(tree, args.venv, args.log)
        binary = build(tree, jobs=args.jobs, venv_dir=venv_dir, log=log,
                       loopback=args.loopback)
        print(f"built {binary}")
        print(f"use it: export ARDUPILOT_SITL={binary}")
        return EXIT_OK

    return run_guarded(body, bad_input=(NotATree,))


if __name__ == "__main__":
    sys.exit(main())


__all__ = ["EXIT_BAD_INPUT", "EXIT_FAIL", "apply_loopback", "build", "check_tree", "main"]
