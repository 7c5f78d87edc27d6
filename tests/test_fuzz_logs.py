"""Fuzz the flight-log readers with hypothesis: tlog and dataflash bytes truncated, flipped
and spliced (issue 24).

Whatever the bytes, `read_flight_log` gives a FlownMission or raises MissionFileError,
prints nothing, and what it gives goes through what validate-mission --log and
calibrate-profile do with it (`match_log_mission`, `flight_legs`, `predict_s`) with no
other error than the ValueError they turn into a message. The bases are flight B's small
logs (tests/small_logs.py), whole missions read in milliseconds.

LOG_FUZZ_EXAMPLES sets the number of examples (default 150, seconds in the quick suite);
the issue's target is `LOG_FUZZ_EXAMPLES=2000 pytest tests/test_fuzz_logs.py`.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from small_logs import DATA, small_dataflash, small_tlog

from planner.errors import MissionFileError
from planner.flown.calibrate import flight_legs, items_from_plan, predict_s
from planner.flown.compare import match_log_mission
from planner.flown.logs import read_flight_log
from planner.mavlink.plan_file import load_mission
from planner.motion import PROFILES

EXAMPLES = int(os.environ.get("LOG_FUZZ_EXAMPLES", "150"))
BASES = {".tlog": small_tlog, ".bin": small_dataflash}
PLAN = load_mission(DATA / "sitl-B.plan")

# an edit at a share (0..1) of the log: flip a byte, overwrite or insert a slice of the
# log elsewhere (splice), delete a stretch, cut the log there
edit = st.one_of(
    st.tuples(st.just("flip"), st.floats(0, 1), st.integers(1, 255)),
    st.tuples(st.just("splice"), st.floats(0, 1), st.floats(0, 1), st.integers(1, 400),
              st.booleans()),
    st.tuples(st.just("delete"), st.floats(0, 1), st.integers(1, 400)),
    st.tuples(st.just("cut"), st.floats(0, 1)),
)


def _at(share: float, data: bytearray) -> int:
    return min(int(share * len(data)), max(len(data) - 1, 0))


def mutate(data: bytes, edits: list[tuple]) -> bytes:
    """`data` with `edits` applied in order."""
    out = bytearray(data)
    for e in edits:
        if not out:
            break
        if e[0] == "flip":
            out[_at(e[1], out)] ^= e[2]
        elif e[0] == "splice":
            src, dst = _at(e[1], out), _at(e[2], out)
            piece = out[src:src + e[3]]
            out[dst:dst + (0 if e[4] else len(piece))] = piece
        elif e[0] == "delete":
            at = _at(e[1], out)
            del out[at:at + e[2]]
        else:
            del out[_at(e[1], out):]
    return bytes(out)


@pytest.fixture(scope="module")
def folder() -> Path:
    with tempfile.TemporaryDirectory(prefix="fuzz-logs-") as d:
        yield Path(d)


@pytest.mark.parametrize("suffix", list(BASES))
@settings(max_examples=EXAMPLES, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(edits=st.lists(edit, min_size=1, max_size=6))
def test_damaged_logs_read_or_are_one_error(folder: Path, suffix: str, edits: list[tuple],
                                            capfd: pytest.CaptureFixture[str]) -> None:
    data, _ = BASES[suffix]()
    log = folder / f"fuzzed{suffix}"
    log.write_bytes(mutate(data, edits))
    try:
        flown = read_flight_log(log, PLAN.home)
    except MissionFileError as exc:
        assert str(exc).startswith(f"{log}: ") and "\n" not in str(exc)
    else:
        match_log_mission(PLAN, flown)
        for items in {flown.items, items_from_plan(PLAN)}:
            try:
                legs = flight_legs(flown, items, "fuzzed")
            except ValueError:
                continue  # calibrate-profile's message naming the log
            for leg in legs:
                predict_s(leg, PROFILES["arducopter"])
    assert capfd.readouterr() == ("", "")


def test_the_mutations_damage_the_logs() -> None:
    """The edits do what they say (a fuzz over unchanged bytes would prove nothing)."""
    data = bytes(range(100))
    assert mutate(data, [("flip", 0.5, 255)])[50] == 50 ^ 255
    assert mutate(data, [("cut", 0.2)]) == data[:20]
    assert mutate(data, [("delete", 0.1, 5)]) == data[:10] + data[15:]
    assert mutate(data, [("splice", 0.0, 0.5, 3, True)]) == data[:50] + data[:3] + data[50:]
    assert mutate(data, [("splice", 0.0, 0.5, 3, False)]) == data[:50] + data[:3] + data[53:]
