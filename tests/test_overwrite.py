"""No command's output ever replaces one of its inputs (issue 26).

Each case draws the command's input and output names from one small pool of files in a
folder (symlinks and a hard link among them), keeps only the draws in which some output
(the derived ones too: a plan's summary, a report's JSON) names the same file as an
input or as another output (decided here, by inode), and checks that the command exits
2 and leaves every file as it was.
"""

from __future__ import annotations

import hashlib
import os
import shutil
from pathlib import Path

import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from planner.cli.calibrate import main as calibrate_main
from planner.cli.monitor import main as monitor_main
from planner.cli.plan import main as plan_main  # makes the pool's plan
from planner.cli.validate import main as validate_main

REPO = Path(__file__).resolve().parents[1]
DATA = REPO / "tests" / "data" / "flightlogs"
POOL = ["m.plan", "m.summary.json", "m.summary.html", "m.html", "m.json", "m.tlog", "m.kml",
        "users.yaml", "link.plan", "link.tlog", "hard.json", "hard.html", "other.tlog"]


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A planned mission with its summary, a scenario, a log, a symlink and a hard link."""
    d = tmp_path_factory.mktemp("pool")
    shutil.copy(REPO / "missions" / "example.yaml", d / "users.yaml")
    assert plan_main([str(d / "users.yaml"), "-o", str(d / "m.plan"), "-q"]) == 0
    tlog = next(DATA.glob("*.tlog"))
    shutil.copy(tlog, d / "m.tlog")
    (d / "link.plan").symlink_to("m.plan")
    (d / "link.tlog").symlink_to("m.tlog")
    os.link(d / "m.summary.json", d / "hard.json")
    return d


def _digests(d: Path) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(d.iterdir()) if p.is_file()}


def _same(d: Path, a: str, b: str) -> bool:
    pa, pb = d / a, d / b
    if pa.exists() and pb.exists():
        return os.path.samefile(pa, pb)
    return pa.resolve() == pb.resolve()


def _collides(d: Path, outputs: list[str], inputs: list[str]) -> bool:
    return any(_same(d, o, i) for o in outputs for i in inputs) or any(
        _same(d, a, b) for k, a in enumerate(outputs) for b in outputs[:k])


def _summary(name: str) -> str:
    return name.rsplit(".", 1)[0] + ".summary.json"


def _json(name: str) -> str:
    return name.rsplit(".", 1)[0] + ".json"


PLANS = st.sampled_from(["m.plan", "link.plan"])
LOGS = st.sampled_from(["m.tlog", "link.tlog"])
REPORTS = st.sampled_from(["m.html", "m.summary.html", "hard.html", "other.html"])
ANY = st.sampled_from(POOL)


def _case(command: str, a: str, b: str, c: str) -> tuple[list[str], list[str], list[str]]:
    """inputs, outputs and the arguments of one command (names in the pool)."""
    if command == "validate-log":  # validate-mission PLAN --log LOG -o HTML
        return [a, _summary(a), b], [c, _json(c)], [a, "--log", b, "-o", c, "-q"]
    if command == "calibrate":  # calibrate-profile --log LOG -o OUT
        return [b], [c], ["--log", b, "-o", c]
    # monitor-mission --plan PLAN --tlog TLOG -o HTML
    return ([a, _summary(a)], [c, _json(c), b],
            ["--connect", "udpin:127.0.0.1:14599", "--plan", a, "--tlog", b, "-o", c, "-q"])


CASES = st.one_of(
    st.tuples(st.just("validate-log"), PLANS, LOGS, REPORTS),
    st.tuples(st.just("calibrate"), st.just(""), LOGS, ANY),
    st.tuples(st.just("monitor"), PLANS, ANY, REPORTS),
)
RUN = {"validate-log": validate_main, "calibrate": calibrate_main, "monitor": monitor_main}


@settings(max_examples=80, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.filter_too_much])
@given(case=CASES)
def test_no_output_replaces_an_input(folder: Path, case: tuple[str, str, str, str]) -> None:
    command, a, b, c = case
    inputs, outputs, args = _case(command, a, b, c)
    assume(_collides(folder, outputs, inputs))
    before = _digests(folder)
    argv = [str(folder / x) if x in POOL or x.endswith((".plan", ".tlog", ".html")) else x
            for x in args]
    cwd = os.getcwd()
    try:
        rc = RUN[command](argv)
    except SystemExit as exc:  # argparse's own refusals (parser.error)
        rc = exc.code
    finally:
        os.chdir(cwd)
    assert rc == 2
    assert _digests(folder) == before
