"""Missions flown on a real ArduCopter SITL: `validate-mission --sitl`.

Run when ARDUPILOT_SITL names an arducopter SITL binary (build one with `build-sitl`);
skipped otherwise. Each flight boots a fresh SITL (default copter.parm) at a speed-up
of 10 and takes about half a minute.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import pytest

from planner.cli.plan import main as plan_main
from planner.cli.validate import main as validate_main

REPO = Path(__file__).resolve().parents[1]
EXAMPLE = REPO / "missions" / "example.yaml"
BINARY = os.environ.get("ARDUPILOT_SITL", "")

pytestmark = [
    pytest.mark.sitl,
    pytest.mark.skipif(not (BINARY and Path(BINARY).is_file()),
                       reason="ARDUPILOT_SITL does not name an arducopter SITL binary "
                       "(build one with build-sitl)"),
]


def _fly(tmp_path: Path, source: Path, *extra: str) -> tuple[int, dict[str, Any]]:
    # in a folder that does not exist yet: the telemetry's .part goes there first (it
    # failed with "No such file" before the folder was made; issue 26)
    report = tmp_path / "new" / "flown.html"
    rc = validate_main([str(source), "-o", str(report), "--sitl", BINARY, "-q", *extra])
    return rc, json.loads(report.with_suffix(".json").read_text())


@pytest.fixture(scope="module")
def example_flown(tmp_path_factory: pytest.TempPathFactory) -> tuple[int, dict[str, Any]]:
    folder = tmp_path_factory.mktemp("example")
    return _fly(folder, EXAMPLE, "--dataflash", str(folder / "df" / "flight.BIN"))


def test_example_flies_as_planned(example_flown: tuple[int, dict[str, Any]]) -> None:
    rc, data = example_flown
    assert rc == 0 and data["verdict"] == "pass" and data["reasons"] == []
    assert data["extra"]["upload"]["ok"] and data["extra"]["upload"]["verified"]
    assert data["satisfied_flown"] == data["satisfied_planned"] == 4
    for u in data["users"]:
        # the target: each completion within 2 % or 1 s, whichever is larger
        tol = max(0.02 * u["planned_done_s"], 1.0)
        assert abs(u["flown_done_s"] - u["planned_done_s"]) <= tol, u["id"]
    m = data["mission"]
    assert abs(m["flown_s"] - m["planned_s"]) <= 0.02 * m["planned_s"]
    # EXTENDED_SYS_STATE is streamed: the landing is timed, before the disarm (ArduCopter
    # disarms about 1-2 s after it detects the landing)
    assert m["landed_s"] is not None and 0.0 < m["flown_s"] - m["landed_s"] < 5.0
    # BATTERY_STATUS is streamed: the flown energy per segment, counted by ArduPilot;
    # SITL's quad holds at 354 W (docs/flightlogs.md)
    en = data["energy"]
    assert en["available"] and en["source"] == "BATTERY_STATUS" and en["counted"]
    assert en["flown_to_disarm"] and en["flown_wh"] > 0
    holds = [s["mean_power_w"] for s in en["segments"] if s["kind"] == "hover"]
    assert holds and all(300 < w < 420 for w in holds)


def test_the_flight_keeps_arducopters_own_log(example_flown: tuple[int, dict[str, Any]],
                                              tmp_path: Path) -> None:
    """--dataflash keeps ArduCopter's dataflash log; read back with --log it reports the
    same completions as the tlog did (the tlog times an event by the last timed message
    before it, streamed at 20 Hz)."""
    _, data = example_flown
    log = Path(data["extra"]["dataflash"])
    assert log.is_file() and log.stat().st_size > 1_000_000
    assert not list(log.parent.glob(".*.part"))
    report = tmp_path / "from-log.html"
    assert validate_main([str(EXAMPLE), "-o", str(report), "--log", str(log), "-q"]) == 0
    logged = json.loads(report.with_suffix(".json").read_text())
    assert logged["extra"]["log_kind"] == "dataflash"
    assert [u["id"] for u in logged["users"]] == [u["id"] for u in data["users"]]
    for a, b in zip(logged["users"], data["users"], strict=True):
        assert abs(a["flown_done_s"] - b["flown_done_s"]) <= 0.1, a["id"]


def test_fractional_service_times_are_covered_by_whole_second_holds(
        example_flown: tuple[int, dict[str, Any]]) -> None:
    _, data = example_flown
    for u in data["users"]:
        # the example's data times are fractional (2.39 s, 1.60 s, ...)
        assert u["data_s"] != int(u["data_s"])
        assert u["hold_s"] == int(u["hold_s"]) and u["hold_s"] >= u["data_s"]
        # the telemetry shows the vehicle staying at the point for the whole service
        assert u["service_covered"] and u["dwell_s"] >= u["data_s"]


def test_a_user_flown_late_fails_the_check(tmp_path: Path) -> None:
    """The vehicle is told 5 m/s where the plan says 10: the promise breaks and exit is 1."""
    plan = tmp_path / "mission.plan"
    assert plan_main([str(EXAMPLE), "-o", str(plan), "-q"]) == 0
    doc = json.loads(plan.read_text())
    speed = next(it for it in doc["mission"]["items"] if it["command"] == 178)
    speed["params"][1] = 5.0
    plan.write_text(json.dumps(doc))
    summary_path = tmp_path / "mission.summary.json"
    summary = json.loads(summary_path.read_text())
    first = summary["timeline"][0]
    for u in summary["users"]:
        if u["id"] == first["id"]:
            u["endurance_s"] = first["done_s"] + 2.0  # promised, with 2 s to spare
    summary_path.write_text(json.dumps(summary))
    rc, data = _fly(tmp_path, plan)
    assert rc == 1 and data["verdict"] == "fail"
    late = next(u for u in data["users"] if u["id"] == first["id"])
    assert late["satisfied_planned"] and not late["satisfied_flown"]
    assert any(r.startswith(f"{first['id']}: promised as satisfied but flown late")
               for r in data["reasons"])
