"""The console scripts as a user runs them: in a terminal, and with stderr going to a log.

Progress bars are drawn only when stderr is a terminal, so a test with pipes never
draws one (validate-mission's crashed on its first draw, in every terminal). These run
the installed console scripts in a real pseudo-terminal (`pty`), once sized like a
terminal window and once with no size at all, as under `script -qc CMD /dev/null`.
"""

from __future__ import annotations

import fcntl
import os
import re
import select
import shutil
import struct
import subprocess
import sys
import termios
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
EXAMPLE = REPO / "missions" / "example.yaml"
BIN = Path(sys.executable).parent
SIZES = {"window": (30, 100), "unsized": (0, 0)}  # (rows, columns)


def _script(name: str) -> str:
    exe = shutil.which(name, path=str(BIN))
    if exe is None:
        pytest.skip(f"{name} is not installed in this environment (pip install -e .)")
    return exe


def run_in_pty(args: list[str], cwd: Path, size: tuple[int, int] = SIZES["window"],
               timeout_s: float = 600) -> tuple[int, str]:
    """Run a command with stdin, stdout and stderr on a new pseudo-terminal.

    Returns (exit code, everything it wrote, with \\r line ends as they came).
    """
    master, slave = os.openpty()
    if size != (0, 0):
        fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", *size, 0, 0))
    try:
        proc = subprocess.Popen(args, cwd=cwd, stdin=slave, stdout=slave, stderr=slave)
    finally:
        os.close(slave)
    chunks: list[bytes] = []
    deadline = time.monotonic() + timeout_s
    try:
        while time.monotonic() < deadline:
            ready, _, _ = select.select([master], [], [], 1.0)
            if not ready:
                continue
            try:
                data = os.read(master, 1 << 16)
            except OSError:  # EIO: every writer of the terminal has gone
                break
            if not data:
                break
            chunks.append(data)
        else:
            proc.kill()
            pytest.fail(f"{args} still running after {timeout_s} s")
        code = proc.wait(timeout=60)
    finally:
        os.close(master)
    return code, b"".join(chunks).decode("utf-8", "replace")


def _frames(out: str) -> list[str]:
    """What a terminal showed, redraw by redraw (a bar redraws its line after a \\r)."""
    return [f for f in re.split(r"[\r\n]+", out) if f.strip()]


@pytest.mark.parametrize("size", SIZES.values(), ids=SIZES.keys())
def test_plan_mission_in_a_terminal(tmp_path: Path, size: tuple[int, int]) -> None:
    out = tmp_path / "m.plan"
    code, text = run_in_pty([_script("plan-mission"), str(EXAMPLE), "-o", str(out)],
                            tmp_path, size)
    assert code == 0, text
    assert "Traceback" not in text
    assert out.is_file() and (tmp_path / "m.summary.json").is_file()
    assert f"wrote {out}" in text
    frames = _frames(text)
    # the stage bar counts stages done, shows the learning's episodes, and ends full
    counts = [int(m[1]) for f in frames if (m := re.match(r"\s*(\d)/5 \|", f))]
    assert counts == sorted(counts) and counts[0] == 0 and counts[-1] == 5, frames
    assert set(counts) == {0, 1, 2, 3, 4, 5}
    assert any(re.search(r"1/5 .*learning the service order \(double-q\), \d+/\d+ episodes",
                         f) for f in frames), frames
    assert any(re.search(r"3/5 .*paper-timing order", f) for f in frames), frames


def test_plan_mission_quiet_in_a_terminal_prints_nothing(tmp_path: Path) -> None:
    code, text = run_in_pty([_script("plan-mission"), str(EXAMPLE), "-o",
                             str(tmp_path / "m.plan"), "-q"], tmp_path)
    assert code == 0 and text == "", text
    assert (tmp_path / "m.plan").is_file()


@pytest.mark.parametrize("size", SIZES.values(), ids=SIZES.keys())
def test_validate_mission_in_a_terminal(tmp_path: Path, size: tuple[int, int]) -> None:
    """The issue's repro: `script -qc "validate-mission missions/example.yaml -o r.html"`
    (its bar raised TypeError at the first draw in a sized terminal; in an unsized one
    tqdm drew nothing at all)."""
    report = tmp_path / "r.html"
    code, text = run_in_pty([_script("validate-mission"), str(EXAMPLE), "-o", str(report)],
                            tmp_path, size)
    assert code == 0, text
    assert "Traceback" not in text
    assert report.is_file() and (tmp_path / "r.json").is_file()
    assert "verdict: PASS" in text
    assert re.search(r"flying quad_x in JSBSim: +\d+%\|.*\| \d+/\d+ s simulated", text), text


@pytest.mark.slow
def test_validate_mission_of_a_plan_in_a_terminal(tmp_path: Path) -> None:
    plan = tmp_path / "m.plan"
    assert run_in_pty([_script("plan-mission"), str(EXAMPLE), "-o", str(plan), "-q"],
                      tmp_path)[0] == 0
    code, text = run_in_pty([_script("validate-mission"), str(plan), "-o",
                             str(tmp_path / "r.html")], tmp_path)
    assert code == 0, text
    assert "Traceback" not in text and "s simulated" in text
    assert (tmp_path / "r.html").is_file() and (tmp_path / "r.json").is_file()


@pytest.mark.parametrize("name", ["plan-mission", "validate-mission", "upload-mission",
                                  "download-mission", "reproduce-paper"])
def test_help_in_a_terminal(tmp_path: Path, name: str) -> None:
    code, text = run_in_pty([_script(name), "--help"], tmp_path)
    assert code == 0, text
    assert "Traceback" not in text and "usage:" in text and "exit code" in text


# --- stderr not a terminal (a log): plain lines instead of a bar ---------------------

LINE = re.compile(r"plan-mission: \[(\d+)/(\d+)\] (.*) \(\d+\.\d s\)$")


def _stage_lines(stderr: str) -> list[tuple[int, int, str]]:
    lines = [LINE.match(line) for line in stderr.splitlines()]
    assert all(lines), stderr  # nothing else on stderr
    return [(int(m[1]), int(m[2]), m[3]) for m in lines if m]


@pytest.mark.parametrize("algorithm", ["double-q", "exact", "random"])
def test_plan_mission_with_stderr_to_a_log_prints_one_line_per_stage(
    tmp_path: Path, algorithm: str
) -> None:
    r = subprocess.run([sys.executable, "-m", "planner.cli.plan", str(EXAMPLE), "-o",
                        str(tmp_path / "m.plan"), "--algorithm", algorithm],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    assert "\r" not in r.stderr and "\x1b" not in r.stderr  # no bar drawing in a log
    stages = [(k, n, name) for k, n, name in _stage_lines(r.stderr) if ": " not in name]
    assert [(k, n) for k, n, _ in stages] == [(k, 5) for k in range(1, 6)]
    assert [name for *_, name in stages] == [
        "radio model and travel times", f"learning the service order ({algorithm})",
        "exact optimum (branch and bound)", "paper-timing order (for comparison)",
        "writing the mission"]
    # -q: silent
    q = subprocess.run([sys.executable, "-m", "planner.cli.plan", str(EXAMPLE), "-o",
                        str(tmp_path / "q.plan"), "-q"], capture_output=True, text=True,
                       timeout=600)
    assert q.returncode == 0 and q.stderr == ""


def test_stage_count_without_optimum_or_comparison(tmp_path: Path) -> None:
    """More users than planner.exact_max_users and paper timing: 3 stages, 3/3 at the end."""
    r = subprocess.run([sys.executable, "-m", "planner.cli.plan", "--example", "paper",
                        "--users", "21", "--seed", "3"], capture_output=True, text=True,
                       check=True)
    scenario = tmp_path / "u21.yaml"
    scenario.write_text(r.stdout)
    r = subprocess.run([sys.executable, "-m", "planner.cli.plan", str(scenario), "-o",
                        str(tmp_path / "m.plan")], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    assert [(k, n) for k, n, name in _stage_lines(r.stderr) if ": " not in name] == [
        (1, 3), (2, 3), (3, 3)]


@pytest.mark.slow
def test_long_stage_prints_a_line_every_ten_seconds(tmp_path: Path) -> None:
    """A log of a long run shows signs of life: the learning's episodes every ~10 s."""
    # 100 users: the most the plain learner takes (above, double-q starts from the
    # heuristic and learns on far fewer users); 100 000 episodes take about 25 s
    r = subprocess.run([sys.executable, "-m", "planner.cli.plan", "--example", "paper",
                        "--users", "100", "--seed", "7"], capture_output=True, text=True,
                       check=True)
    scenario = tmp_path / "u100.yaml"
    scenario.write_text(r.stdout)
    r = subprocess.run([sys.executable, "-m", "planner.cli.plan", str(scenario), "-o",
                        str(tmp_path / "m.plan"), "--episodes", "100000"],
                       capture_output=True, text=True, timeout=1200)
    assert r.returncode == 0, r.stderr
    work = [name for k, n, name in _stage_lines(r.stderr) if ": " in name]
    assert work, r.stderr
    assert all(re.fullmatch(r"learning the service order \(double-q\): \d+/100000 episodes",
                            w) for w in work), work
