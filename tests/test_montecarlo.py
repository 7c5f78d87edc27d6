"""validate-mission --runs: the Monte Carlo flight check of one mission.

The aggregation is checked against hand-computed values (Wilson intervals, counts,
duration statistics) and hypothesis properties (any order of the runs, the interval's
bounds); the flights are real JSBSim, in this process, in spawned local processes and on
a real Dask cluster (a scheduler and two workers as subprocesses on loopback), and all
three must give the same JSON. The mission is three users within 60 m (a 2 min flight
that simulates in under a second).
"""

from __future__ import annotations

import base64
import html
import json
import math
import os
import pickle
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.cli.validate import main
from planner.engine import map_unordered
from planner.flight import FlightLimits, Gusts
from planner.flight.montecarlo import (
    Z_95,
    RunResult,
    RunUser,
    aggregate,
    fly_piece,
    pieces,
    wilson_interval,
)
from planner.flight.validate import FlyableMission, mission_from_planned, turbulence_preset
from planner.pipeline import plan
from planner.scenario import load_scenario

ORIGIN = "origin: {lat_deg: -35.363262, lon_deg: 149.165237, alt_amsl_m: 584.0}\n"
# three users within 60 m of the start, served at 30 m: a 2 min mission at 8 m/s
SMALL = ORIGIN + """\
uav: {altitude_m: 30, speed_m_s: 8, profile: arducopter}
planner: {seed: 1}
users:
  - {id: g1, kind: ground, enu_m: [40, 20, 0], data_mbit: 20, endurance_s: 80}
  - {id: a1, kind: aerial, enu_m: [-30, 40, 60], data_mbit: 10, endurance_s: 110}
  - {id: g2, kind: ground, enu_m: [10, -45, 0], data_mbit: 15, endurance_s: 150}
"""
RUNS = 4


@pytest.fixture(scope="module")
def small_yaml(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("mc") / "users.yaml"
    path.write_text(SMALL, encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def mission(small_yaml: Path) -> FlyableMission:
    return mission_from_planned(plan(load_scenario(small_yaml), timing="ruckig"))


@pytest.fixture(scope="module")
def local_json(small_yaml: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """The report of RUNS flights in this process (--jobs 1)."""
    out = tmp_path_factory.mktemp("jobs1") / "mc.html"
    rc = main([str(small_yaml), "-o", str(out), "-q", "--runs", str(RUNS), "--jobs", "1",
               "--wind", "2@270", "--turbulence", "moderate", "--seed", "11"])
    data = json.loads(out.with_suffix(".json").read_text(encoding="utf-8"))
    assert rc == (0 if data["verdict"] == "pass" else 1)
    return data


# --- the Wilson interval --------------------------------------------------------------


@pytest.mark.parametrize(
    ("k", "n", "low", "high"),
    [
        # p = 1/2: centre 1/2, half-width z/(1 + z^2/n) sqrt(1/4n + z^2/4n^2)
        (5, 10, 0.236593, 0.763407),
        # k = n: the lower bound is n / (n + z^2); k = 0: the upper bound z^2 / (n + z^2)
        (4, 4, 4 / (4 + Z_95**2), 1.0),
        (0, 20, 0.0, Z_95**2 / (20 + Z_95**2)),
        # the textbook example (Newcombe 1998, table I: 1 of 10)
        (1, 10, 0.017876, 0.404150),
    ],
)
def test_wilson_interval_hand_values(k: int, n: int, low: float, high: float) -> None:
    lo, hi = wilson_interval(k, n)
    assert lo == pytest.approx(low, abs=1e-6) and hi == pytest.approx(high, abs=1e-6)


@given(st.integers(1, 10_000).flatmap(lambda n: st.tuples(st.integers(0, n), st.just(n))))
def test_wilson_interval_holds_the_share_and_is_symmetric(kn: tuple[int, int]) -> None:
    k, n = kn
    lo, hi = wilson_interval(k, n)
    assert 0.0 <= lo <= k / n <= hi <= 1.0
    mlo, mhi = wilson_interval(n - k, n)  # failures instead of successes: mirrored
    assert lo == pytest.approx(1.0 - mhi, abs=1e-12) and hi == pytest.approx(1.0 - mlo,
                                                                              abs=1e-12)
    assert (lo == 0.0) == (k == 0) and (hi == 1.0) == (k == n)


@pytest.mark.parametrize(("k", "n"), [(0, 0), (-1, 5), (6, 5)])
def test_wilson_interval_rejects_impossible_counts(k: int, n: int) -> None:
    with pytest.raises(ValueError, match="successes"):
        wilson_interval(k, n)


# --- the aggregation ------------------------------------------------------------------


def _run(seed: int, flags: dict[str, bool], duration: float | None,
         done: dict[str, float | None] | None = None) -> RunResult:
    done = done or {}
    return RunResult(seed=seed, passed=all(flags.values()),
                     reasons=() if all(flags.values()) else (f"run {seed} failed",),
                     flown_duration_s=duration,
                     users=tuple(RunUser(uid, ok, done.get(uid, 50.0))
                                 for uid, ok in flags.items()))


HAND = [
    _run(3, {"g2": True, "g1": True, "a1": False}, 104.0, {"a1": 111.0}),
    _run(1, {"g2": True, "g1": True, "a1": True}, 100.0, {"a1": 100.0}),
    _run(4, {"g2": True, "g1": False, "a1": False}, None, {"g1": None, "a1": 120.0}),
    _run(2, {"g2": True, "g1": True, "a1": True}, 102.0, {"a1": 105.0}),
]


def test_aggregate_by_hand(mission: FlyableMission) -> None:
    mc = aggregate(HAND, mission)
    assert mc.seeds == (1, 2, 3, 4) and mc.runs == 4
    assert [r.seed for r in mc.results] == [1, 2, 3, 4]
    assert mc.passed == 2 and mc.pass_rate == 0.5
    assert (mc.pass_low, mc.pass_high) == wilson_interval(2, 4)
    by_id = {u.id: u for u in mc.users}
    assert [u.id for u in mc.users] == list(mission.order)  # the plan's order
    assert (by_id["g2"].served_in_time, by_id["g1"].served_in_time,
            by_id["a1"].served_in_time) == (4, 3, 2)
    assert by_id["g1"].p_served == 0.75
    assert (by_id["g1"].p_low, by_id["g1"].p_high) == wilson_interval(3, 4)
    a1 = by_id["a1"]
    assert a1.done_s == (100.0, 105.0, 111.0, 120.0)  # by seed
    assert a1.margins_s == (10.0, 5.0, -1.0, -10.0)  # endurance 110 s
    assert by_id["g1"].done_s[3] is None and by_id["g1"].margins_s[3] is None
    assert all(u.satisfied_planned for u in mc.users)
    # durations 100, 102, 104 and one missing: mean 102, population std sqrt(8/3)
    d = mc.duration_stats()
    assert (d["min"], d["median"], d["mean"], d["max"], d["missing"]) == (100.0, 102.0, 102.0,
                                                                          104.0, 1)
    assert d["std"] == pytest.approx(math.sqrt(8 / 3))
    assert d["p5"] == pytest.approx(100.2) and d["p95"] == pytest.approx(103.8)
    reasons = mc.reasons()
    assert reasons[0] == ("2 of 4 runs fail (seeds 3, 4); seed 3: run 3 failed; "
                          "seed 4: run 4 failed")  # each failed run's reasons, up to 3
    assert any(r.startswith("user a1 is served in time in 2 of 4 runs (P 0.50, 95 % "
                            "interval 0.15-0.85)") for r in reasons)
    assert not any("user g2" in r for r in reasons)


@settings(max_examples=30, deadline=None)
@given(st.permutations(HAND))
def test_aggregate_is_independent_of_the_order_the_runs_came_back(
    mission: FlyableMission, runs: list[RunResult]
) -> None:
    assert aggregate(runs, mission) == aggregate(HAND, mission)


def test_aggregate_rejects_inconsistent_runs(mission: FlyableMission) -> None:
    with pytest.raises(ValueError, match="no runs"):
        aggregate([], mission)
    with pytest.raises(ValueError, match="a seed appears twice"):
        aggregate([HAND[0], HAND[0]], mission)
    with pytest.raises(ValueError, match="no result for user 'g1'"):
        aggregate([_run(1, {"g2": True, "a1": True}, 100.0)], mission)


def test_pieces_are_seeded_in_turn_and_only_the_first_keeps_its_log(
    mission: FlyableMission,
) -> None:
    ps = pieces(mission, "quad_x", wind_enu_m_s=(1, 2, 0),
                turbulence=turbulence_preset("severe", 7), runs=3, limits=FlightLimits())
    assert [p.seed for p in ps] == [7, 8, 9] and [p.keep_log for p in ps] == [True, False,
                                                                             False]
    assert {(p.wind_20ft_m_s, p.severity) for p in ps} == {(45 * 0.514444, 6)}
    # the trajectory a worker receives is the planned one
    rebuilt = pickle.loads(pickle.dumps(ps[0])).mission.trajectory
    assert rebuilt.duration_s == mission.trajectory.duration_s
    assert [h.end_s for h in rebuilt.hovers] == [h.end_s for h in mission.trajectory.hovers]
    with pytest.raises(ValueError, match="runs must be >= 1"):
        pieces(mission, "quad_x", wind_enu_m_s=(0, 0, 0), turbulence=turbulence_preset("light"),
               runs=0, limits=FlightLimits())
    # SITL's gusts alone: seeded from `seed`, no Dryden turbulence
    gusty = pieces(mission, "quad_x", wind_enu_m_s=(0, 0, 0), turbulence=None, runs=2,
                   limits=FlightLimits(), gusts_m_s=1.5, seed=4)
    assert [(p.seed, p.turbulence, p.gusts) for p in gusty] == [
        (4, None, Gusts(1.5, 4)), (5, None, Gusts(1.5, 5))]
    with pytest.raises(ValueError, match="needs turbulence or gusts"):
        pieces(mission, "quad_x", wind_enu_m_s=(0, 0, 0), turbulence=None, runs=2,
               limits=FlightLimits())


# --- the command line -----------------------------------------------------------------


def test_cli_monte_carlo_report(local_json: dict[str, Any], small_yaml: Path,
                                tmp_path: Path) -> None:
    data = local_json
    mc = data["monte_carlo"]
    assert mc["runs"] == RUNS and mc["seeds"] == [11, 12, 13, 14]
    assert mc["wind_enu_m_s"] == pytest.approx([2.0, 0.0, 0.0], abs=1e-12)
    assert mc["gusts_m_s"] == 0.0
    assert mc["turbulence"] == {"wind_20ft_m_s": round(30 * 0.514444, 2), "severity": 4}
    assert mc["detailed_run"]["seed"] == 11
    assert data["conditions"]["turbulence"]["seed"] == 11  # the detail is run 1
    # the seeds fly different flights
    done = {json.dumps(r["flown_done_s"]) for r in mc["per_run"]}
    assert len(done) > 1
    # the counts are those of the runs, the share and interval follow from them
    for i, u in enumerate(mc["users"]):
        k = sum(r["served_in_time"][u["id"]] for r in mc["per_run"])
        assert u["served_in_time"] == k and u["runs"] == RUNS
        lo, hi = wilson_interval(k, RUNS)
        assert u["p_served"] == round(k / RUNS, 3)
        assert u["p_interval"] == [round(lo, 3), round(hi, 3)]
        assert u["id"] == data["monte_carlo"]["users"][i]["id"]
    passed = sum(r["passed"] for r in mc["per_run"])
    assert mc["passed"] == passed
    assert data["verdict"] == ("pass" if passed == RUNS else "fail")
    assert [f["name"] for f in mc["figures"]] == ["mc-users", "mc-margins", "mc-durations"]
    # every figure of the page is as wide as the others (900 px)
    for f in mc["figures"] + data["figures"]:
        png = base64.b64decode(f["png_base64"])
        assert int.from_bytes(png[16:20], "big") == 900, f["name"]
    # the first run in detail is an ordinary single-flight report
    assert {u["id"] for u in data["users"]} == {"g1", "a1", "g2"} and data["legs"]


def test_cli_monte_carlo_html_carries_the_json_numbers(local_json: dict[str, Any],
                                                       small_yaml: Path,
                                                       tmp_path: Path) -> None:
    from planner.flight.report import render_html

    page = render_html(local_json)
    assert "Monte Carlo flight validation (4 runs)" in page
    assert "seed 11\u201314" in page
    for i, u in enumerate(local_json["monte_carlo"]["users"]):
        assert (f'data-key="monte_carlo.users.{i}.p_served">{u["p_served"]:.3f}</td>'
                in page)
    assert 'id="fig-mc-users"' in page and "Run 1 of 4 in detail (seed 11)" in page
    assert "Verdict of the runs" in page
    if local_json["verdict"] == "pass":
        assert "passes</b> in all 4 runs" in page
    else:
        assert all(html.escape(r) in page for r in local_json["reasons"])


def test_cli_monte_carlo_html_is_rendered_from_its_json(small_yaml: Path,
                                                      tmp_path: Path) -> None:
    from planner.flight.report import render_html

    out = tmp_path / "mc.html"
    main([str(small_yaml), "-o", str(out), "-q", "--runs", "2", "--jobs", "1"])
    data = json.loads(out.with_suffix(".json").read_text(encoding="utf-8"))
    assert render_html(data) == out.read_text(encoding="utf-8")


def test_cli_without_runs_has_no_monte_carlo(tmp_path: Path, small_yaml: Path) -> None:
    out = tmp_path / "one.html"
    main([str(small_yaml), "-o", str(out), "-q"])
    data = json.loads(out.with_suffix(".json").read_text(encoding="utf-8"))
    assert "monte_carlo" not in data
    assert "Monte Carlo" not in out.read_text(encoding="utf-8")


def test_cli_runs_without_turbulence_uses_light(tmp_path: Path, small_yaml: Path) -> None:
    out = tmp_path / "mc.html"
    main([str(small_yaml), "-o", str(out), "-q", "--runs", "1", "--jobs", "1"])
    data = json.loads(out.with_suffix(".json").read_text(encoding="utf-8"))
    assert data["monte_carlo"]["turbulence"] == {"wind_20ft_m_s": round(15 * 0.514444, 2),
                                                 "severity": 3}
    assert data["monte_carlo"]["seeds"] == [1]
    assert any("turbulence light (the default of --runs" in n for n in data["notes"])


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--runs", "0"], "--runs: expected a whole number in 1..1000000, got 0"),
        (["--runs", "x"], "--runs: expected a whole number in 1..1000000, got 'x'"),
        (["--runs", "10000000"], "--runs: expected a whole number in 1..1000000, got 10000000"),
        (["--runs", "4", "--jobs", "0"], "--jobs: expected a whole number >= 1"),
        (["--runs", "4", "--sitl", "/bin/true"], "--runs and --sitl exclude each other"),
        (["--runs", "4", "--log", "flight.tlog"], "--runs and --log exclude each other"),
        (["--jobs", "2"], "--jobs needs --runs N"),
        (["--dataflash", "flight.BIN"], "--dataflash needs --sitl"),
        (["--scheduler", "tcp://127.0.0.1:1"], "--scheduler needs --runs N"),
        (["--runs", "2", "--jobs", "2", "--scheduler", "tcp://127.0.0.1:1"],
         "--jobs and --scheduler exclude each other"),
        (["--runs", "2", "--scheduler", "http//nowhere"],
         "--scheduler: 'http//nowhere' is not a scheduler address"),
    ],
)
def test_cli_bad_monte_carlo_arguments_exit_2(
    tmp_path: Path, small_yaml: Path, capsys: pytest.CaptureFixture[str], args: list[str],
    message: str,
) -> None:
    with pytest.raises(SystemExit) as info:
        main([str(small_yaml), "-o", str(tmp_path / "report.html"), *args])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
    assert list(tmp_path.iterdir()) == []


def test_cli_no_scheduler_there_exits_1_without_output(
    tmp_path: Path, small_yaml: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import socket

    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    rc = main([str(small_yaml), "-o", str(tmp_path / "report.html"), "-q", "--runs", "2",
               "--scheduler", f"tcp://127.0.0.1:{port}"])
    err = capsys.readouterr().err
    assert rc == 1 and f"--scheduler tcp://127.0.0.1:{port}: connection refused" in err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
def test_cli_jobs_2_gives_the_json_of_jobs_1(local_json: dict[str, Any], small_yaml: Path,
                                             tmp_path: Path) -> None:
    out = tmp_path / "mc.html"
    main([str(small_yaml), "-o", str(out), "-q", "--runs", str(RUNS), "--jobs", "2",
          "--wind", "2@270", "--turbulence", "moderate", "--seed", "11"])
    assert json.loads(out.with_suffix(".json").read_text(encoding="utf-8")) == local_json


@pytest.mark.slow
def test_cli_on_a_dask_cluster_gives_the_json_of_a_local_run(
    local_json: dict[str, Any], small_yaml: Path, tmp_path: Path
) -> None:
    from dask_fixture import start_cluster

    out = tmp_path / "mc.html"
    with start_cluster(2, tmp_path / "dask") as cluster:
        rc = main([str(small_yaml), "-o", str(out), "-q", "--runs", str(RUNS),
                   "--scheduler", cluster.address, "--wind", "2@270", "--turbulence",
                   "moderate", "--seed", "11"])
    data = json.loads(out.with_suffix(".json").read_text(encoding="utf-8"))
    assert rc == (0 if data["verdict"] == "pass" else 1)
    assert data == local_json


@pytest.mark.slow
def test_a_worker_killed_part_way_loses_only_its_run(
    mission: FlyableMission, local_json: dict[str, Any], tmp_path: Path
) -> None:
    """SIGKILL one of two workers after the first run is back: the scheduler re-runs what
    it held on the other, and the aggregate is the local one."""
    from dask_fixture import start_cluster
    from distributed import Client

    work = pieces(mission, "quad_x", wind_enu_m_s=(2.0, -1.0, 0.0),
                  turbulence=turbulence_preset("moderate", 11), runs=RUNS,
                  limits=FlightLimits())
    local = aggregate([fly_piece(p) for p in work], mission)
    with start_cluster(2, tmp_path / "dask") as cluster, \
            Client(cluster.address, set_as_default=False) as client:
        results = []
        for r in map_unordered(fly_piece, work, client=client):
            results.append(r)
            if len(results) == 1:
                cluster.kill_worker(0)
        assert cluster.workers[0].poll() is not None  # it did die
    assert aggregate(results, mission) == local
    assert [u.served_in_time for u in local.users] == [
        u["served_in_time"] for u in local_json["monte_carlo"]["users"]]


@pytest.mark.slow
def test_ctrl_c_exits_130_without_a_report(small_yaml: Path, tmp_path: Path) -> None:
    """SIGINT to the process group, as a terminal's Ctrl-C: exit 130, nothing written,
    no worker left behind."""
    out = tmp_path / "mc.html"
    proc = subprocess.Popen(
        [sys.executable, "-m", "planner.cli.validate", str(small_yaml), "-o", str(out),
         "--runs", "40", "--jobs", "2", "--turbulence", "light"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    time.sleep(6.0)  # the workers are up and flying (40 runs take far longer)
    assert proc.poll() is None, "finished before the signal: fly more runs"
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and "interrupted" in err and "Traceback" not in err
    assert list(tmp_path.iterdir()) == []
    assert _live_in_group(proc.pid, wait_s=10.0) == []  # workers included


@pytest.mark.slow
def test_sigterm_to_the_main_process_unwinds_as_ctrl_c_does(small_yaml: Path,
                                                           tmp_path: Path) -> None:
    """SIGTERM to the main process alone (as a service manager or `kill` sends it): exit
    143, no traceback from the workers (BrokenPipeError) or the resource tracker (leaked
    semaphores), nothing written, no worker left running (issues 24, 26)."""
    out = tmp_path / "mc.html"
    proc = subprocess.Popen(
        [sys.executable, "-m", "planner.cli.validate", str(small_yaml), "-o", str(out),
         "--runs", "40", "--jobs", "2", "--turbulence", "light"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    time.sleep(6.0)
    assert proc.poll() is None, "finished before the signal: fly more runs"
    started = time.monotonic()
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert time.monotonic() - started < 10.0
    assert proc.returncode == 143 and "terminated" in err, err
    for word in ("Traceback", "BrokenPipe", "leaked"):
        assert word not in err, err
    assert list(tmp_path.iterdir()) == []
    assert _live_in_group(proc.pid, wait_s=10.0) == []  # workers included


def _live_in_group(pgid: int, wait_s: float) -> list[str]:
    """The processes of group `pgid` that still run (zombies, already dead and waiting for
    init to reap them, do not count), after waiting up to `wait_s` for them to go."""
    deadline = time.monotonic() + wait_s
    while True:
        ps = subprocess.run(["ps", "-o", "stat=,args=", "-g", str(pgid)], capture_output=True,
                            text=True, check=False).stdout
        live = [line for line in ps.splitlines() if line.strip() and
                not line.strip().startswith("Z")]
        if not live or time.monotonic() > deadline:
            return live
        time.sleep(0.2)


@pytest.mark.slow
def test_a_worker_with_other_flight_code_is_refused(
    small_yaml: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A worker whose aircraft files differ (one comment more) flies other flights: exit 1
    naming it, before any run, and no report."""
    import shutil

    from dask_fixture import start_cluster

    from planner.flight.model import aircraft_dir

    other = tmp_path / "aircraft"
    shutil.copytree(aircraft_dir(), other)
    xml = next(other.rglob("quad_x.xml"))
    xml.write_text(xml.read_text(encoding="utf-8") + "<!-- another version -->\n",
                   encoding="utf-8")
    out = tmp_path / "report" / "mc.html"
    out.parent.mkdir()
    with start_cluster(0, tmp_path / "dask") as cluster:
        cluster.add_worker(env={**os.environ, "PLANNER_AIRCRAFT_DIR": str(other)})
        rc = main([str(small_yaml), "-o", str(out), "-q", "--runs", "2", "--scheduler",
                   cluster.address])
    err = capsys.readouterr().err
    assert rc == 1 and "runs other code: flight code fingerprint" in err
    assert list(out.parent.iterdir()) == []
