"""plan-mission end to end: outputs, summary contract, errors and exit codes."""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from planner.cli.plan import main
from planner.mavlink.plan_file import load_mission
from planner.scenario import load_scenario
from planner.timing import DEADLINE_SLACK_S

REPO = Path(__file__).resolve().parents[1]
DATA = Path(__file__).parent / "data"


def test_plan_mission_writes_plan_and_summary(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "mission.plan"
    assert main([str(REPO / "missions" / "example.yaml"), "-o", str(out), "-q"]) == 0
    summary = json.loads((tmp_path / "mission.summary.json").read_text())
    assert summary["schema"] == "planner.summary/1"
    assert summary["timing"] == "ruckig"  # the default for missions
    assert summary["profile"]["name"] == "arducopter"
    assert summary["profile"]["max_speed_m_s"] == 10.0  # c_U of the example
    check = summary["paper_timing_order"]
    assert check["satisfied_when_flown"] <= len(check["order"])
    assert summary["algorithm"] == "double-q"
    n = len(summary["users"])
    assert len(summary["travel_s"]) == n + 1 and all(len(r) == n + 1 for r in summary["travel_s"])
    # check the timeline independently from the summary's own numbers
    idx = {u["id"]: i for i, u in enumerate(summary["users"])}
    t, pos = 0.0, 0
    for entry, uid in zip(summary["timeline"], summary["order"], strict=True):
        i = idx[uid]
        assert entry["depart_s"] == pytest.approx(t)
        assert entry["arrive_s"] == pytest.approx(t + summary["travel_s"][pos][i + 1])
        # ArduPilot holds whole seconds (at least 1): the hold is the service flown
        hold = summary["users"][i]["hold_s"]
        assert hold == max(1, math.ceil(summary["users"][i]["service_s"]))
        t = entry["arrive_s"] + hold
        assert entry["done_s"] == pytest.approx(t)
        assert entry["satisfied"] == (t <= entry["deadline_s"] + DEADLINE_SLACK_S)
        pos = i + 1
    assert summary["satisfied"] == sum(e["satisfied"] for e in summary["timeline"])
    assert summary["optimum"] >= summary["satisfied"]
    plan = json.loads(out.read_text())
    assert plan["fileType"] == "Plan" and plan["version"] == 1
    assert {"mission", "geoFence", "rallyPoints", "groundStation"} <= set(plan)
    items = plan["mission"]["items"]
    # take-off, speed, one waypoint per served user with its hold, RTL
    assert [it["command"] for it in items] == [22, 178] + [16] * len(summary["order"]) + [20]
    for it, uid in zip(items[2:-1], summary["order"], strict=True):
        assert it["params"][0] == summary["users"][idx[uid]]["hold_s"]
    mission = load_mission(out)
    assert len(mission.items) == len(items)


def test_same_seed_same_summary(tmp_path: Path) -> None:
    a, b = tmp_path / "a.plan", tmp_path / "b.plan"
    for out in (a, b):
        assert main([str(REPO / "missions" / "paper-u20-seed1.yaml"), "-o", str(out), "-q"]) == 0
    sa = json.loads((tmp_path / "a.summary.json").read_text())
    sb = json.loads((tmp_path / "b.summary.json").read_text())
    assert sa["order"] == sb["order"] and sa["timeline"] == sb["timeline"]


def test_waypoints_output_by_extension(tmp_path: Path) -> None:
    out = tmp_path / "m.waypoints"
    assert main([str(DATA / "good.yaml"), "-o", str(out), "-q", "--algorithm", "exact"]) == 0
    assert out.read_text().startswith("QGC WPL 110")


@pytest.mark.parametrize("name", ["negative_data.yaml", "unknown_key.yaml", "not_yaml.yaml"])
def test_bad_scenario_exits_2_without_output(
    tmp_path: Path, name: str, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "mission.plan"
    assert main([str(DATA / "broken" / name), "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert str(DATA / "broken" / name) in err and "Traceback" not in err
    assert list(tmp_path.iterdir()) == []


def test_scenario_without_origin_is_bad_input(tmp_path: Path) -> None:
    doc = yaml.safe_load((DATA / "good.yaml").read_text())
    doc.pop("origin")
    doc["users"] = [u for u in doc["users"] if "geo" not in u]
    src = tmp_path / "u.yaml"
    src.write_text(yaml.safe_dump(doc))
    assert main([str(src), "-o", str(tmp_path / "m.plan"), "-q"]) == 2
    assert not (tmp_path / "m.plan").exists()


def test_schema_and_example(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    assert main(["--schema"]) == 0
    schema = json.loads(capsys.readouterr().out)
    assert "users" in schema["properties"]
    assert main(["--example", "paper", "--users", "6", "--seed", "4"]) == 0
    text = capsys.readouterr().out
    path = tmp_path / "ex.yaml"
    path.write_text(text)
    sc = load_scenario(path)
    assert len(sc.users) == 6 and sc.origin is not None
    assert main(["--example", "paper", "--users", "6", "--seed", "4"]) == 0
    assert capsys.readouterr().out == text


def test_console_script_help_and_smoke(tmp_path: Path) -> None:
    exe = shutil.which("plan-mission", path=str(Path(sys.executable).parent))
    if exe is None:
        pytest.skip("plan-mission is not installed in this environment (pip install -e .)")
    assert (
        "endurance"
        in subprocess.run([exe, "--help"], capture_output=True, text=True, check=True).stdout
    )
    r = subprocess.run(
        [exe, str(REPO / "missions" / "example.yaml"), "-o", str(tmp_path / "m.plan")],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stderr
    assert "satisfied" in r.stdout


def test_paper_timing_on_the_command_line(tmp_path: Path) -> None:
    out = tmp_path / "m.plan"
    assert main([str(REPO / "missions" / "example.yaml"), "-o", str(out), "-q",
                 "--timing", "paper"]) == 0
    summary = json.loads((tmp_path / "m.summary.json").read_text())
    assert summary["timing"] == "paper" and summary["profile"] is None
    users = {u["id"]: u for u in summary["users"]}
    first = summary["timeline"][0]
    e, n, _ = users[first["id"]]["hover_enu_m"]
    assert first["arrive_s"] == pytest.approx(float(np.hypot(e, n)) / 10.0)  # d / c_U at H


def test_within_envelope_caps_the_speed(tmp_path: Path) -> None:
    from planner.flight import airframe_envelope

    out = tmp_path / "m.plan"
    src = REPO / "missions" / "paper-u20-seed1.yaml"  # c_U = 50 m/s, beyond quad_x
    assert main([str(src), "-o", str(out), "-q", "--timing", "ruckig", "--within-envelope"]) == 0
    summary = json.loads((tmp_path / "m.summary.json").read_text())
    limit = airframe_envelope("quad_x").max_speed_m_s
    assert summary["speed_m_s"] < limit and summary["profile"]["max_speed_m_s"] < limit
    plan = json.loads(out.read_text())
    speed = next(it for it in plan["mission"]["items"] if it["command"] == 178)["params"][1]
    assert speed == pytest.approx(summary["speed_m_s"])


def test_unwritable_output_is_a_clear_error(tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    blocker = tmp_path / "not-a-dir"
    blocker.write_text("")
    code = main([str(REPO / "missions" / "example.yaml"), "-o", str(blocker / "m.plan"), "-q"])
    err = capsys.readouterr().err
    assert code in (1, 2) and "Traceback" not in err and str(blocker) in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["not-a-dir"]
