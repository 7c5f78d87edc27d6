"""plan-mission end to end: outputs, summary contract, errors and exit codes."""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
import textwrap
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
    for u in summary["users"]:
        # one name, one meaning: data_s what the data needs (eq. (10)), hold_s the hold
        assert "service_s" not in u
        assert u["data_s"] == pytest.approx(u["data_mbit"] / u["rate_mbps"], rel=1e-12)
        assert u["hold_s"] == max(1, math.ceil(u["data_s"])) >= u["data_s"]
    assert len(summary["travel_s"]) == n + 1 and all(len(r) == n + 1 for r in summary["travel_s"])
    # check the timeline independently from the summary's own numbers
    idx = {u["id"]: i for i, u in enumerate(summary["users"])}
    t, pos = 0.0, 0
    turn = summary["profile"]["waypoint_turn_s"]
    assert turn > 0.0  # the arducopter profile turns its nose at each hover point
    xy = [summary["start_enu_m"][:2]] + [u["hover_enu_m"][:2] for u in summary["users"]]
    heading = None
    for entry, uid in zip(summary["timeline"], summary["order"], strict=True):
        i = idx[uid]
        assert entry["depart_s"] == pytest.approx(t)
        # the mean turn is in the matrix; a leg from a hover point turns by the change
        # of heading there: -turn/2 cos of it
        go = math.atan2(xy[i + 1][1] - xy[pos][1], xy[i + 1][0] - xy[pos][0])
        extra = 0.0 if heading is None else -0.5 * turn * math.cos(go - heading)
        assert entry["arrive_s"] == pytest.approx(t + summary["travel_s"][pos][i + 1] + extra)
        heading = go
        # ArduPilot holds whole seconds (at least 1): the hold covers the data time
        hold = summary["users"][i]["hold_s"]
        assert hold == max(1, math.ceil(summary["users"][i]["data_s"]))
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


def test_plan_mission_says_what_the_paper_timing_comparison_compares(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "mission.plan"
    assert main([str(REPO / "missions" / "example.yaml"), "-o", str(out)]) == 0
    lines = capsys.readouterr().out.splitlines()
    check = json.loads((tmp_path / "mission.summary.json").read_text())["paper_timing_order"]
    promised, flown = len(check["order"]), check["satisfied_when_flown"]
    assert flown < promised  # the example: 2 of 7
    at = lines.index("for comparison: an order planned with the paper's timing (distance / c_U)")
    assert lines[at + 1] == (f"promises {promised} users; flown with real leg times, only "
                             f"{flown} of them finish in time")
    assert all(len(x) <= 80 for x in lines if not x.startswith("wrote "))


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
    assert code == 1 and "Traceback" not in err and str(blocker) in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["not-a-dir"]


# --- writing: the plan and its summary together, write failures exit 1 -------------

EXAMPLE = REPO / "missions" / "example.yaml"


def _plan_mission(args: list[str], fsize_limit: int | None = None
                  ) -> subprocess.CompletedProcess[str]:
    """plan-mission in a child process, its file sizes capped at `fsize_limit` bytes.

    RLIMIT_FSIZE makes a write beyond the cap fail with EFBIG (Python ignores SIGXFSZ):
    a real failed write, as on a full disk, for the child only.
    """
    import resource

    def cap() -> None:
        if fsize_limit is not None:
            resource.setrlimit(resource.RLIMIT_FSIZE, (fsize_limit, fsize_limit))

    return subprocess.run([sys.executable, "-m", "planner.cli.plan", *args],
                          capture_output=True, text=True, preexec_fn=cap, timeout=300)


def _snapshot(path: Path) -> tuple[int, bytes]:
    return path.stat().st_ino, path.read_bytes()


def test_replan_with_summary_blocked_keeps_the_old_mission(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The plan is renamed into place first; when the summary's rename then fails (a
    directory in the way), the old plan comes back: same file, same bytes."""
    out, summary = tmp_path / "m.plan", tmp_path / "m.summary.json"
    assert main([str(EXAMPLE), "-o", str(out), "-q"]) == 0
    summary.unlink()
    summary.mkdir()
    (summary / "keep.txt").write_text("not a summary")
    old_plan = _snapshot(out)
    capsys.readouterr()
    # a different plan (paper timing), so that a replaced file could not pass as the old
    assert main([str(EXAMPLE), "-o", str(out), "-q", "--timing", "paper"]) == 1
    err = capsys.readouterr().err
    assert f"{summary}: cannot write" in err and ".tmp" not in err and "Traceback" not in err
    assert _snapshot(out) == old_plan
    assert [p.name for p in summary.iterdir()] == ["keep.txt"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.plan", "m.summary.json"]


def test_replan_whose_summary_cannot_be_written_keeps_plan_and_summary(tmp_path: Path) -> None:
    """The same re-plan with files capped between the plan's size and the summary's: the
    new plan is written, its summary fails (EFBIG), and neither old file is replaced."""
    out, summary = tmp_path / "m.plan", tmp_path / "m.summary.json"
    assert _plan_mission([str(EXAMPLE), "-o", str(out), "-q"]).returncode == 0
    old = _snapshot(out), _snapshot(summary)
    plan_size, summary_size = (p.stat().st_size for p in (out, summary))
    assert plan_size < summary_size
    r = _plan_mission([str(EXAMPLE), "-o", str(out), "-q"], (plan_size + summary_size) // 2)
    assert r.returncode == 1, r.stderr
    assert f"{summary}: cannot write: File too large" in r.stderr
    assert ".tmp" not in r.stderr and "Traceback" not in r.stderr
    assert (_snapshot(out), _snapshot(summary)) == old
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.plan", "m.summary.json"]


def test_failed_write_exits_1_naming_the_file(tmp_path: Path) -> None:
    """A full disk (here: a file size cap below the plan's size) is not bad input."""
    out = tmp_path / "m.plan"
    r = _plan_mission([str(EXAMPLE), "-o", str(out), "-q"], 1000)
    assert r.returncode == 1, r.stderr
    assert r.stderr.strip() == f"error: {out}: cannot write: File too large"
    assert list(tmp_path.iterdir()) == []


def test_output_that_is_a_directory_exits_1(tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "m.plan"
    out.mkdir()
    assert main([str(EXAMPLE), "-o", str(out), "-q"]) == 1
    err = capsys.readouterr().err
    assert f"{out}: cannot write: Is a directory" in err and ".tmp" not in err
    assert [p.name for p in tmp_path.iterdir()] == ["m.plan"] and out.is_dir()


@pytest.mark.parametrize("flag", ["--tlog", "--dataflash"])
def test_a_flights_log_that_is_a_folder_fails_before_the_flight(
        flag: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Said before SITL is even looked for (the binary here does not exist), not after a
    flight of minutes whose log then has nowhere to go."""
    from planner.cli.validate import main as validate_main

    (tmp_path / "logs").mkdir()
    assert validate_main([str(EXAMPLE), "-o", str(tmp_path / "r.html"), "-q",
                          "--sitl", str(tmp_path / "no-arducopter"),
                          flag, str(tmp_path / "logs")]) == 1
    err = capsys.readouterr().err
    assert err.strip() == f"error: {tmp_path / 'logs'}: cannot write: Is a directory"
    assert [p.name for p in tmp_path.iterdir()] == ["logs"]


@pytest.mark.slow
def test_validate_mission_write_failure_exits_1(tmp_path: Path) -> None:
    """validate-mission writes its report through the same helper: exit 1, file named."""
    report = tmp_path / "r.html"
    (tmp_path / "r.json").mkdir()  # written first
    r = subprocess.run([sys.executable, "-m", "planner.cli.validate", str(EXAMPLE),
                        "-o", str(report), "-q"], capture_output=True, text=True, timeout=600)
    assert r.returncode == 1, r.stderr
    assert f"{tmp_path / 'r.json'}: cannot write: Is a directory" in r.stderr
    assert ".tmp" not in r.stderr and "Traceback" not in r.stderr
    assert [p.name for p in tmp_path.iterdir()] == ["r.json"]


def test_atomic_write_files_replaces_all_or_none(tmp_path: Path) -> None:
    from planner.cli.common import OutputError, atomic_write_files

    a, b, c = tmp_path / "a.txt", tmp_path / "b.txt", tmp_path / "c.txt"
    atomic_write_files([(a, "a1"), (b, "b1")])
    assert (a.read_text(), b.read_text()) == ("a1", "b1")
    assert oct(a.stat().st_mode & 0o777) == oct(0o666 & ~_umask())
    old_a = _snapshot(a)
    b.unlink()
    b.mkdir()  # the second rename fails
    with pytest.raises(OutputError, match=f"^{b}: cannot write"):
        atomic_write_files([(a, "a2"), (c, "c2"), (b, "b2")])
    assert _snapshot(a) == old_a  # put back, the same file
    assert not c.exists()  # did not exist before: removed again
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt", "b.txt"]


def _umask() -> int:
    import os

    mask = os.umask(0)
    os.umask(mask)
    return mask


def test_download_write_path_is_an_output_error_not_bad_input(tmp_path: Path) -> None:
    """download-mission saves with save_mission: a directory in the way is exit 1, not 2."""
    from planner.cli.common import OutputError, run_guarded
    from planner.errors import MissionFileError
    from planner.mavlink.plan_file import save_mission

    src = tmp_path / "m.plan"
    assert main([str(EXAMPLE), "-o", str(src), "-q"]) == 0
    plan = load_mission(src)
    target = tmp_path / "onboard.plan"
    target.mkdir()
    with pytest.raises(OutputError, match=f"^{target}: cannot write") as info:
        save_mission(plan, target)
    assert not isinstance(info.value, MissionFileError)
    assert run_guarded(lambda: save_mission(plan, target) or 0,
                       bad_input=(MissionFileError,)) == 1


@pytest.mark.parametrize(("args", "message"), [
    (["--seed", "-1"], "argument --seed: must be within 0..2147483647, got -1"),
    (["--seed", "1.5"], "argument --seed: expected a whole number, got '1.5'"),
    (["--episodes", "99999999999999999999"], "argument --episodes: must be within 1..10000000"),
    (["--episodes", "0"], "argument --episodes: must be within 1..10000000, got 0"),
])
def test_out_of_range_options_are_usage_errors(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str], message: str
) -> None:
    out = tmp_path / "m.plan"
    with pytest.raises(SystemExit) as info:
        main([str(REPO / "missions" / "example.yaml"), "-o", str(out), "-q", *args])
    assert info.value.code == 2
    assert message in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_exact_beyond_its_limit_is_bad_input(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    users = tmp_path / "u30.yaml"
    assert main(["--example", "paper", "--users", "30", "--seed", "1"]) == 0
    users.write_text(capsys.readouterr().out)
    assert main([str(users), "-o", str(tmp_path / "m.plan"), "--algorithm", "exact"]) == 2
    assert "exact handles at most 24 users, the scenario has 30" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["u30.yaml"]


def _paper_example(tmp_path: Path, users: int, seed: int) -> Path:
    from planner.examples import paper_scenario
    from planner.scenario import scenario_to_dict

    path = tmp_path / f"u{users}.yaml"
    path.write_text(yaml.safe_dump(scenario_to_dict(paper_scenario(users, seed))))
    return path


@pytest.mark.slow
def test_large_summary_keeps_the_matrix_in_a_npy_sidecar(tmp_path: Path,
                                                         capsys: pytest.CaptureFixture[str]
                                                         ) -> None:
    """Above 100 users: travel_s null, the .npy beside it; its legs explain the timeline."""
    from planner.timing import build_problem, with_commanded_holds

    scenario = _paper_example(tmp_path, 130, 3)
    out = tmp_path / "big.plan"
    assert main([str(scenario), "-o", str(out)]) == 0
    assert "travel times in" in capsys.readouterr().out
    summary = json.loads((tmp_path / "big.summary.json").read_text())
    assert summary["travel_s"] is None and summary["travel_s_file"] == "big.travel_s.npy"
    assert summary["travel_s_shape"] == [131, 131]
    assert summary["solver"].startswith("heuristic (") and "then double-q" in summary["solver"]
    travel = np.load(tmp_path / summary["travel_s_file"], allow_pickle=False)
    expected = with_commanded_holds(build_problem(load_scenario(scenario), "paper"),
                                    "ardupilot").travel_s
    assert np.array_equal(travel, expected)  # bit for bit
    idx = {u["id"]: i for i, u in enumerate(summary["users"])}
    t, pos = 0.0, 0
    for entry in summary["timeline"]:
        i = idx[entry["id"]]
        assert entry["arrive_s"] == pytest.approx(t + travel[pos, i + 1])
        t, pos = entry["done_s"], i + 1
        assert t <= summary["users"][i]["endurance_s"] + DEADLINE_SLACK_S


def test_small_summary_keeps_the_matrix_inline(tmp_path: Path) -> None:
    out = tmp_path / "m.plan"
    assert main([str(_paper_example(tmp_path, 12, 1)), "-o", str(out), "-q"]) == 0
    summary = json.loads((tmp_path / "m.summary.json").read_text())
    assert summary["travel_s_file"] is None and len(summary["travel_s"]) == 13
    assert not (tmp_path / "m.travel_s.npy").exists()
    assert summary["solver"] == "double-q (3600 episodes)"


def test_sidecar_joins_the_all_or_nothing_write(tmp_path: Path) -> None:
    """A sidecar that cannot be written leaves the old plan and summary as they were."""
    scenario = _paper_example(tmp_path, 110, 2)
    out = tmp_path / "m.plan"
    assert main([str(scenario), "-o", str(out), "-q"]) == 0
    before = [_snapshot(tmp_path / n) for n in ("m.plan", "m.summary.json")]
    (tmp_path / "m.travel_s.npy").unlink()
    (tmp_path / "m.travel_s.npy").mkdir()  # in the way
    assert main([str(scenario), "-o", str(out), "-q", "--seed", "5"]) == 1
    assert [_snapshot(tmp_path / n) for n in ("m.plan", "m.summary.json")] == before


def test_a_name_the_terminal_cannot_encode_is_escaped_not_a_traceback(tmp_path: Path) -> None:
    # PYTHONIOENCODING=ascii and an output named mé.plan: the files are written and the
    # "wrote" line escapes the é (it was a UnicodeEncodeError after writing; issue 26)
    env = {**os.environ, "PYTHONIOENCODING": "ascii"}
    done = subprocess.run([sys.executable, "-m", "planner.cli.plan",
                           str(REPO / "missions" / "example.yaml"), "-o", "mé.plan"],
                          capture_output=True, cwd=tmp_path, env=env, timeout=300)
    assert done.returncode == 0, done.stderr
    assert b"Traceback" not in done.stderr
    assert b"wrote m\\xe9.plan" in done.stdout
    assert (tmp_path / "mé.plan").is_file() and (tmp_path / "mé.summary.json").is_file()


def test_a_smaller_replan_removes_the_old_sidecar(tmp_path: Path) -> None:
    """Re-planning 110 users with 12 under the same name: the old .npy does not stay
    beside a summary that no longer names it (issue 26)."""
    out = tmp_path / "m.plan"
    assert main([str(_paper_example(tmp_path, 110, 2)), "-o", str(out), "-q"]) == 0
    assert (tmp_path / "m.travel_s.npy").exists()
    assert main([str(_paper_example(tmp_path, 12, 1)), "-o", str(out), "-q"]) == 0
    assert not (tmp_path / "m.travel_s.npy").exists()
    assert json.loads((tmp_path / "m.summary.json").read_text())["travel_s_file"] is None


def test_a_failed_write_keeps_the_file_it_was_to_remove(tmp_path: Path) -> None:
    from planner.cli.common import OutputError, atomic_write_files

    a, old, blocked = tmp_path / "a.txt", tmp_path / "old.npy", tmp_path / "b.txt"
    atomic_write_files([(a, "a1"), (old, "sidecar")])
    blocked.mkdir()  # the second target cannot be replaced
    with pytest.raises(OutputError, match=r"b\.txt"):
        atomic_write_files([(a, "a2"), (blocked, "b2")], remove=[old])
    assert a.read_text() == "a1" and old.read_text() == "sidecar"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt", "b.txt", "old.npy"]


def test_two_writers_of_one_plan_never_mix_their_files(tmp_path: Path) -> None:
    """Two threads write the same plan and summary at once, 200 times: the pair on disk is
    always one writer's (without the lock, about 1 in 40 mixed here)."""
    import threading

    from planner.cli.common import atomic_write_files

    a, b = tmp_path / "m.plan", tmp_path / "m.summary.json"
    mixed = 0
    for r in range(200):
        start = threading.Barrier(2)

        def write(k: int, r: int = r, start: threading.Barrier = start) -> None:
            start.wait()
            atomic_write_files([(a, f"{r}-{k};" * 100), (b, f"{r}-{k};" * 100)])

        threads = [threading.Thread(target=write, args=(k,)) for k in (0, 1)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        mixed += a.read_text() != b.read_text()
    assert mixed == 0


def test_atomic_write_files_writes_bytes_as_they_are(tmp_path: Path) -> None:
    from planner.cli.common import atomic_write_files

    blob = bytes(range(256)) * 4
    atomic_write_files([(tmp_path / "a.txt", "é\n"), (tmp_path / "b.bin", blob)])
    assert (tmp_path / "a.txt").read_bytes() == "é\n".encode()
    assert (tmp_path / "b.bin").read_bytes() == blob


def test_atomic_copy_is_the_whole_file_or_the_old_one(tmp_path: Path) -> None:
    from planner.errors import OutputError
    from planner.files import atomic_copy

    blob = bytes(range(256)) * 1000
    (tmp_path / "log.bin").write_bytes(blob)
    dest = tmp_path / "kept" / "deeper" / "f.BIN"  # folders made as it goes
    atomic_copy(tmp_path / "log.bin", dest)
    assert dest.read_bytes() == blob
    dest.write_bytes(b"old")
    with pytest.raises(IsADirectoryError):  # a source that cannot be read: nothing touched
        atomic_copy(tmp_path / "kept", dest)
    assert dest.read_bytes() == b"old"
    with pytest.raises(OutputError, match="deeper"):  # a folder where the copy goes
        atomic_copy(tmp_path / "log.bin", dest.parent)
    assert sorted(p.name for p in dest.parent.iterdir()) == ["f.BIN"]  # no temp left


def test_parent_folders_go_again_when_the_run_fails(tmp_path: Path) -> None:
    from planner.errors import OutputError
    from planner.files import parent_folders

    (tmp_path / "there").mkdir()
    tlog, bin_ = tmp_path / "there" / "a" / "b" / "f.tlog", tmp_path / "c" / "f.BIN"
    with pytest.raises(KeyboardInterrupt), parent_folders(tlog, bin_):
        assert tlog.parent.is_dir() and bin_.parent.is_dir()
        raise KeyboardInterrupt
    assert sorted(p.name for p in tmp_path.iterdir()) == ["there"]  # made, then removed
    assert list((tmp_path / "there").iterdir()) == []  # it was there before: kept
    with pytest.raises(RuntimeError), parent_folders(tlog, bin_):
        tlog.write_text("a whole flight")  # what the run kept keeps its folders
        raise RuntimeError
    assert tlog.read_text() == "a whole flight" and not (tmp_path / "c").exists()
    with parent_folders(bin_):
        pass
    assert bin_.parent.is_dir()  # a run that succeeds keeps them
    (tmp_path / "file").write_text("")
    with pytest.raises(OutputError, match=r"file/x/f\.tlog"), parent_folders(
            tmp_path / "new" / "f.BIN", tmp_path / "file" / "x" / "f.tlog"):
        pass  # the second cannot be made (a file on its way): the first goes again
    assert not (tmp_path / "new").exists()


def test_ctrl_c_after_the_flight_says_how_to_make_the_report_from_its_log(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import shlex

    from planner.cli.common import run_guarded
    from planner.cli.validate import _report_from_log_hint

    plan, out, log = (tmp_path / "my plans" / "m.plan", tmp_path / "r.html",
                      tmp_path / "logs" / "it's.tlog")

    def body() -> int:
        with _report_from_log_hint(plan, out, log):
            raise KeyboardInterrupt  # while the report is made
        return 0

    assert run_guarded(body) == 130
    err = capsys.readouterr().err.splitlines()
    assert err[0] == "interrupted"
    note = err[1]
    assert note.startswith(f"note: the flight had ended: its log {log} is kept")
    command = note.split("`")[1]
    assert shlex.split(command) == ["validate-mission", str(plan), "-o", str(out),
                                    "--log", str(log)]  # pasted into a shell as it is

    def failed() -> int:
        with _report_from_log_hint(plan, out, log):
            raise ValueError("not a Ctrl-C")
        return 0

    with pytest.raises(ValueError) as info:  # other errors pass through, no hint added
        failed()
    assert not getattr(info.value, "__notes__", None)


def test_time_limit_on_the_command_line_and_in_the_scenario(tmp_path: Path) -> None:
    scenario = _paper_example(tmp_path, 12, 1)
    data = yaml.safe_load(scenario.read_text())
    data["planner"].update(algorithm="heuristic", time_limit_s=30)
    scenario.write_text(yaml.safe_dump(data))
    assert load_scenario(scenario).planner.time_limit_s == 30
    out = tmp_path / "m.plan"
    assert main([str(scenario), "-o", str(out), "-q", "--time-limit", "20"]) == 0
    summary = json.loads((tmp_path / "m.summary.json").read_text())
    assert summary["algorithm"] == "heuristic" and summary["stopped_by_time_limit"] is False


@pytest.mark.parametrize("bad", ["0", "-1", "nan", "1e9", "soon"])
def test_bad_time_limit_is_a_usage_error(bad: str, tmp_path: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main([str(_paper_example(tmp_path, 3, 1)), "-o", str(tmp_path / "m.plan"),
              "--time-limit", bad])
    assert exc.value.code == 2
    assert "--time-limit" in capsys.readouterr().err


def test_example_goes_to_the_output_file_when_one_is_given(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "u5.yaml"
    assert main(["--example", "paper", "--users", "5", "--seed", "2", "-o", str(out)]) == 0
    assert capsys.readouterr().out == f"wrote {out}\n"
    assert main(["--example", "paper", "--users", "5", "--seed", "2"]) == 0
    assert out.read_text() == capsys.readouterr().out  # the same text as on stdout
    with pytest.raises(SystemExit) as info:
        main(["--example", "paper", "-o", str(tmp_path / "u.plan")])
    assert info.value.code == 2


def test_a_summary_of_another_mission_file_is_not_silently_replaced(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    example = str(REPO / "missions" / "example.yaml")
    assert main([example, "-o", str(tmp_path / "m.plan"), "-q"]) == 0
    before = (tmp_path / "m.summary.json").read_bytes()
    assert main([example, "-o", str(tmp_path / "m.waypoints"), "-q"]) == 2
    assert "m.summary.json belongs to" in capsys.readouterr().err
    assert (tmp_path / "m.summary.json").read_bytes() == before
    assert not (tmp_path / "m.waypoints").exists()
    assert main([example, "-o", str(tmp_path / "m.plan"), "-q"]) == 0  # re-planning is fine
    (tmp_path / "m.plan").unlink()
    assert main([example, "-o", str(tmp_path / "m.waypoints"), "-q"]) == 0  # owner gone


def test_home_altitude_is_the_input_value(tmp_path: Path) -> None:
    out = tmp_path / "m.plan"
    assert main([str(REPO / "missions" / "example.yaml"), "-o", str(out), "-q"]) == 0
    home = json.loads(out.read_text())["mission"]["plannedHomePosition"]
    assert home == [-35.363262, 149.165237, 584.0]  # exactly the example's origin


@pytest.mark.slow
def test_the_first_run_says_it_compiles_and_the_second_does_not(tmp_path: Path) -> None:
    """A cold numba cache (a fresh NUMBA_CACHE_DIR, as after an install) gets one line
    saying what the silent minute is; the run after it finds the compiled code."""
    import os

    env = os.environ | {"NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    argv = [sys.executable, "-m", "planner.cli.plan", str(REPO / "missions" / "example.yaml"),
            "-o", str(tmp_path / "m.plan")]
    first = subprocess.run(argv, capture_output=True, text=True, env=env, timeout=600)
    second = subprocess.run(argv, capture_output=True, text=True, env=env, timeout=600)
    assert first.returncode == second.returncode == 0, first.stderr + second.stderr
    assert "compiling the solvers for this machine first" in first.stderr
    assert "compiling" not in second.stderr


def test_build_sitl_resolves_its_paths_where_it_runs(tmp_path: Path,
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    # `build-sitl TREE --venv v` made the venv TREE/v: the build runs in the tree, and the
    # relative path was handed to it as it was (issue 26)
    from planner.cli.sitl import build_paths

    monkeypatch.chdir(tmp_path)
    tree = Path("/somewhere/ardupilot")
    assert build_paths(tree, Path("v"), Path("b.log")) == (tmp_path / "v", tmp_path / "b.log")
    assert build_paths(tree, None, None) == (tree / ".build-sitl-venv", tree / "build-sitl.log")


def test_the_sitl_flight_bar_draws_on_a_terminal_that_reports_no_size() -> None:
    """A pseudo-terminal nobody sized (as under `script -qc`): tqdm left to itself draws
    nothing there, so a whole SITL flight showed no progress."""

    code = textwrap.dedent("""
        import argparse, contextlib, os
        from planner.cli.validate import _fly_with_bar
        print("size", tuple(os.get_terminal_size(2)))
        def fly(sim, progress):
            for s in range(11):
                progress("flying", s, 10)
            return "flown"
        print(_fly_with_bar(argparse.Namespace(quiet=False), "SITL", 10.0,
                            contextlib.nullcontext(), fly))
    """)
    master, slave = os.openpty()
    proc = subprocess.Popen([sys.executable, "-c", code], stdin=slave, stdout=slave,
                            stderr=slave, close_fds=True)
    os.close(slave)
    out = b""
    while True:
        try:
            chunk = os.read(master, 4096)
        except OSError:  # EIO: the child has closed the terminal
            break
        if not chunk:
            break
        out += chunk
    os.close(master)
    assert proc.wait(timeout=60) == 0, out
    text = out.decode(errors="replace")
    assert "size (0, 0)" in text  # the premise: a terminal with no size
    assert "SITL: " in text and "/10 s flown" in text  # the bar was drawn
    assert text.rstrip().endswith("flown")
