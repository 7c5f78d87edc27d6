"""Ctrl-C in the middle of a long plan: exit 130 at once, "interrupted", no output file.

Before the fix, SIGINT during the compiled learner was handled only when the kernel
returned, inside numba's conversion of its result (which calls back into Python and
ignores the KeyboardInterrupt raised there): a segfault 5-30 s later. These tests run
plan-mission as a real process and send it a real SIGINT once its stage line says the
solver has started.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PLAN = [sys.executable, "-m", "planner.cli.plan"]
LATENCY_S = 3.0  # loose: a behaviour (answered at once), not a speed target


@pytest.fixture(scope="module")
def warm(tmp_path_factory: pytest.TempPathFactory) -> None:
    """Compile the solvers first (numba caches them): a signal then lands in the solver,
    not in the compiler."""
    out = tmp_path_factory.mktemp("warm") / "m.plan"
    subprocess.run([*PLAN, str(REPO / "missions" / "example.yaml"), "-q", "-o", str(out)],
                   capture_output=True, check=False, timeout=600)


def _example(tmp_path: Path, users: int, seed: int) -> Path:
    path = tmp_path / f"u{users}.yaml"
    text = subprocess.run([*PLAN, "--example", "paper", "--users", str(users), "--seed",
                           str(seed)], capture_output=True, text=True, check=True).stdout
    path.write_text(text)
    return path


def _interrupt(scenario: Path, out: Path, stage: str, *extra: str) -> tuple[int, str, float]:
    """Run plan-mission, send SIGINT 1 s into `stage`; (exit code, stderr, s to exit)."""
    env = dict(os.environ, PYTHONFAULTHANDLER="1")  # a segfault would print its stack
    proc = subprocess.Popen([*PLAN, str(scenario), "-o", str(out), *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    assert proc.stderr is not None
    seen = []
    for line in proc.stderr:  # stderr is a pipe: plain progress lines, one per stage
        seen.append(line)
        if stage in line:
            break
    else:
        proc.wait(timeout=60)
        pytest.fail(f"no stage line {stage!r}; stderr: {''.join(seen)}")
    time.sleep(1.0)  # well inside the solver: the stages before it take milliseconds
    assert proc.poll() is None, "finished before the signal: make the plan longer"
    proc.send_signal(signal.SIGINT)
    t0 = time.monotonic()
    try:
        _, err = proc.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        proc.kill()
        raise
    return proc.returncode, "".join(seen) + err, time.monotonic() - t0


def _assert_interrupted(code: int, err: str, latency_s: float, tmp_path: Path,
                        inputs: set[str]) -> None:
    assert code == 130, err
    assert err.rstrip().endswith("interrupted")
    assert "Traceback" not in err and "Fatal Python error" not in err
    assert latency_s < LATENCY_S, f"{latency_s:.1f} s from SIGINT to exit"
    assert {p.name for p in tmp_path.iterdir()} == inputs  # no plan, summary, temporary


def test_ctrl_c_during_learning_exits_130_at_once(tmp_path: Path, warm: None) -> None:
    """100 users (the plain learner's largest), 100 000 episodes: about 25 s of learning."""
    scenario = _example(tmp_path, 100, 7)
    code, err, latency = _interrupt(scenario, tmp_path / "m.plan",
                                    "learning the service order", "--episodes", "100000")
    _assert_interrupted(code, err, latency, tmp_path, {scenario.name})


def test_ctrl_c_during_the_exact_search_exits_130_at_once(tmp_path: Path, warm: None) -> None:
    """24 users, seed 19: a hard instance for the branch and bound (a few seconds)."""
    scenario = _example(tmp_path, 24, 19)
    code, err, latency = _interrupt(scenario, tmp_path / "m.plan",
                                    "learning the service order (exact)",
                                    "--algorithm", "exact")
    _assert_interrupted(code, err, latency, tmp_path, {scenario.name})


def test_ctrl_c_in_a_python_caller_raises_keyboard_interrupt(tmp_path: Path,
                                                             warm: None) -> None:
    """The library itself: solve() called from Python turns Ctrl-C into a clean
    KeyboardInterrupt (here caught and reported), never a crash."""
    script = tmp_path / "caller.py"
    script.write_text(
        "import os, signal, sys, threading\n"
        "from planner.examples import paper_scenario\n"
        "from planner.solvers import solve\n"
        "from planner.timing import build_problem\n"
        "problem = build_problem(paper_scenario(200, 7), 'paper')\n"
        "threading.Timer(1.0, os.kill, (os.getpid(), signal.SIGINT)).start()\n"
        "try:\n"
        "    solve(problem, 'double-q', seed=7)\n"
        "except KeyboardInterrupt:\n"
        "    print('caught')\n"
        "    sys.exit(0)\n"
        "print('not interrupted')\n"
        "sys.exit(1)\n"
    )
    env = dict(os.environ, PYTHONFAULTHANDLER="1")
    r = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                       env=env, timeout=120)
    assert (r.returncode, r.stdout) == (0, "caught\n"), r.stderr
