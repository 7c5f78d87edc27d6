"""Every command that takes --connect checks it the same way, before pymavlink sees it.

pymavlink runs a connection string as a program when it names an existing file ending in
``.elf`` or containing ``/bin/``, and replays other files as logs; none of that may be
reached from our commands.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def _program(tmp_path: Path, name: str) -> tuple[Path, Path]:
    """An executable at tmp_path/name that leaves a marker file when run."""
    marker = tmp_path / "it-ran"
    prog = tmp_path / name
    prog.parent.mkdir(parents=True, exist_ok=True)
    prog.write_text(f"#!/bin/sh\ntouch {marker}\n")
    prog.chmod(0o755)
    return prog, marker


def _run(module: str, connect: str, tmp_path: Path) -> subprocess.CompletedProcess[str]:
    args = [sys.executable, "-m", module]
    if module.endswith("upload"):
        args += [str(tmp_path / "m.plan")]
    args += ["--connect", connect]
    if module.endswith("monitor"):
        args += ["-o", str(tmp_path / "m.html")]
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    return subprocess.run(args, capture_output=True, text=True, timeout=60, env=env,
                          cwd=tmp_path)


@pytest.mark.parametrize("module", ["planner.cli.upload", "planner.cli.monitor"])
@pytest.mark.parametrize("name", ["bin/prog", "prog.elf"])
def test_a_program_as_connect_is_refused_and_never_run(tmp_path: Path, module: str,
                                                        name: str) -> None:
    prog, marker = _program(tmp_path, name)
    done = _run(module, str(prog), tmp_path)
    assert done.returncode == 2, done.stderr
    assert "--connect" in done.stderr and str(prog) in done.stderr
    assert "Traceback" not in done.stderr
    assert not marker.exists()


@pytest.mark.parametrize("module", ["planner.cli.upload", "planner.cli.monitor"])
@pytest.mark.parametrize(("connect", "problem"), [
    ("udpin:127.0.0.1:99999", "outside 1..65535"),
    ("tcp:127.0.0.1:99999", "outside 1..65535"),
    ("tcp:127.0.0.1:0", "outside 1..65535"),
    ("weird:thing", "unknown connection type"),
])
def test_bad_connection_strings_are_one_line_errors(tmp_path: Path, module: str, connect: str,
                                                    problem: str) -> None:
    done = _run(module, connect, tmp_path)
    assert done.returncode == 2
    assert problem in done.stderr and "Traceback" not in done.stderr
