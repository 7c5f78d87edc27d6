"""Shared fixtures: an ArduCopter SITL when ARDUPILOT_SITL names its binary.

`sitl_binary` skips the test (with the reason) when the variable is unset; `sitl` starts
a fresh SITL on a free instance for one test and stops it afterwards
(tests/sitl_fixture.py has `start_sitl` for other set-ups).
"""

from __future__ import annotations

import os
from collections.abc import Iterator

import pytest
from sitl_fixture import SITL_ENV, Sitl, start_sitl

SITL_SPEEDUP = 20


@pytest.fixture
def sitl_binary() -> str:
    """The arducopter binary named by ARDUPILOT_SITL; skips the test when there is none."""
    binary = os.environ.get(SITL_ENV)
    if not binary:
        pytest.skip(f"set {SITL_ENV} to an arducopter SITL binary to run the SITL tests")
    if not os.access(binary, os.X_OK):
        pytest.skip(f"{SITL_ENV}={binary} is not an executable file")
    return binary


@pytest.fixture
def sitl(sitl_binary: str) -> Iterator[Sitl]:
    """A running SITL (heartbeat seen, boot finished) for one test."""
    with start_sitl(sitl_binary, speedup=SITL_SPEEDUP) as s:
        yield s
