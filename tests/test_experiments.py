"""planner.paper.experiments and the reproduce-paper CLI: smoke run, pairing, resume, bad input."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from planner.cli.reproduce import CACHE_NAME, main
from planner.paper.experiments import (
    CURVES,
    FIGURES,
    ChunkResult,
    ResultStore,
    RunBudget,
    Setting,
    Task,
    Variant,
    base_setting,
    convergence_episode,
    evaluate_chunk,
    plan_tasks,
    required,
    trace_episodes,
)

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def smoke(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    """One CLI run of figures 3 and 8 at 3 runs per point (shared by several tests)."""
    out = tmp_path_factory.mktemp("smoke")
    code = main(["--runs", "3", "--figures", "3,8", "-o", str(out), "--jobs", "2", "-q"])
    assert code == 0
    return out, (out / "fig3.csv").read_text()


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open() as fh:
        return list(csv.DictReader(fh))


def test_smoke_run_writes_csv_and_pngs(smoke: tuple[Path, str]) -> None:
    out, _ = smoke
    rows = _rows(out / "fig3.csv")
    assert list(rows[0]) == ["x", "algorithm", "mean", "std", "runs"]
    xs = [x for x, _ in FIGURES[3].points]
    assert [(float(r["x"]), r["algorithm"]) for r in rows] == [
        (x, a) for x in xs for a in CURVES]
    assert all(r["runs"] == "3" for r in rows)
    for name in ("fig3.png", "fig8.png"):
        png = (out / name).read_bytes()
        assert png[:8] == PNG_MAGIC
        assert int.from_bytes(png[16:20], "big") == 1200, name  # large enough to read
    fig8 = _rows(out / "fig8.csv")
    assert "data_s" in fig8[0] and "service_s" not in fig8[0]  # the time the data needs
    assert {r["algorithm"] for r in fig8} == {"double-q-paper", "double-q", "exact"}
    assert all(len([r for r in fig8 if r["algorithm"] == a]) == 20 for a in ("exact",))
    summary = json.loads((out / "summary.json").read_text())
    assert summary["new_runs"] == 4 * len(CURVES) * 3


def test_sweep_figure_keeps_its_legend_off_the_data() -> None:
    from planner.paper.experiments import SweepRow
    from planner.paper.figures import DPI, WIDTH_IN, sweep_figure

    xs = [x for x, _ in FIGURES[2].points]
    rows = [SweepRow(x, a, 2.0 + k + 0.1 * x, 1.0, 5) for k, a in enumerate(CURVES)
            for x in xs]
    fig = sweep_figure(FIGURES[2], rows)
    fig.draw_without_rendering()  # lays it out as saving does
    assert WIDTH_IN * DPI == 1200
    assert fig.axes[0].get_legend() is None and len(fig.legends) == 1
    assert not fig.legends[0].get_window_extent().overlaps(fig.axes[0].get_window_extent())
    assert len(fig.legends[0].get_texts()) == len(CURVES)


def test_exact_is_at_least_every_algorithm_paired(smoke: tuple[Path, str]) -> None:
    out, _ = smoke
    lines = [json.loads(s) for s in (out / CACHE_NAME).read_text().splitlines()]
    store = ResultStore(ChunkResult.from_dict(d) for d in lines)
    for _, setting in FIGURES[3].points:
        exact = store.satisfied(setting, Variant("exact"), 3)
        assert exact.size == 3
        for alg in CURVES:
            other = store.satisfied(setting, Variant(alg), 3)
            assert np.all(other <= exact), (setting.key, alg)
    summary = json.loads((out / "summary.json").read_text())
    assert all(o["exceed"] == 0 for o in summary["optimality"])


def test_resume_computes_nothing_new_and_same_csv(smoke: tuple[Path, str],
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    out, first_csv = smoke
    capsys.readouterr()
    assert main(["--runs", "3", "--figures", "3,8", "-o", str(out), "--jobs", "1", "-q"]) == 0
    assert "computed 0 new runs" in capsys.readouterr().out
    assert (out / "fig3.csv").read_text() == first_csv


def test_interrupted_cache_line_is_ignored(tmp_path: Path) -> None:
    # a chunk cut short by an interruption is recomputed, the good one is reused
    args = ["--runs", "2", "--figures", "3", "-o", str(tmp_path), "--jobs", "1", "-q"]
    assert main(args) == 0
    cache = tmp_path / CACHE_NAME
    lines = cache.read_text().splitlines()
    first_csv = (tmp_path / "fig3.csv").read_text()
    cache.write_text("\n".join(lines[:-1]) + "\n" + lines[-1][: len(lines[-1]) // 2])
    assert main(args) == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["new_runs"] == 2
    assert (tmp_path / "fig3.csv").read_text() == first_csv
    # the recomputed chunk went on a line of its own, not glued to the broken one
    assert main(args) == 0
    assert json.loads((tmp_path / "summary.json").read_text())["new_runs"] == 0


@pytest.mark.parametrize(("argv", "message"), [
    (["--figures", "9"], "unknown figure 9"),
    (["--figures", "two"], "not a figure number"),
    (["--runs", "0"], "expected a whole number >= 1, got 0"),
    (["--jobs", "x"], "expected a whole number >= 1, got 'x'"),
    (["--example-run", "-1"], "expected a whole number >= 0, got -1"),
])
def test_bad_arguments_exit_2_with_a_message(argv: list[str], message: str, tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main([*argv, "-o", str(tmp_path)])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert message in err
    assert "Traceback" not in err


def test_output_that_is_a_file_exits_1(tmp_path: Path,
                                       capsys: pytest.CaptureFixture[str]) -> None:
    # an output that cannot be written is a failure (1), like every command's; 2 is input
    target = tmp_path / "taken"
    target.write_text("")
    assert main(["--figures", "8", "-o", str(target)]) == 1
    err = capsys.readouterr().err
    assert f"{target}: cannot use it as the output directory" in err
    assert "Traceback" not in err


def test_seed_depends_on_setting_and_run_only() -> None:
    s = base_setting(20, endurance_s=30.0)
    assert s.seed(7) == Setting(20, 30.0, 10, 50.0).seed(7)
    assert len({s.seed(k) for k in range(100)}) == 100
    assert s.seed(0) != base_setting(20).seed(0)
    # the same scenario for every algorithm at a point (paired), and repeatable
    a, b = s.problem(3), s.problem(3)
    assert np.array_equal(a.service_s, b.service_s)
    assert np.array_equal(a.travel_s, b.travel_s)


def test_shared_point_is_computed_once_across_figures() -> None:
    need = required([2, 3, 4, 5], RunBudget(10, runs_exact=4))
    base = base_setting(20)
    assert need[(base, Variant("exact"))] == 4
    assert need[(base, Variant("random"))] == 10
    # 10 + 3 + 4 + 5 distinct points, every curve at each
    assert len(need) == 22 * len(CURVES)


def test_traced_runs_serve_the_plain_variant() -> None:
    need = required([3, 7], RunBudget(5))
    assert (base_setting(10), Variant("double-q")) not in need
    assert need[(base_setting(10), Variant("double-q", traces=True))] == 5


def test_chunk_evaluation_is_deterministic_and_round_trips() -> None:
    task = Task(base_setting(5), Variant("double-q-paper", 200, traces=True), 0, 3)
    a, b = evaluate_chunk(task), evaluate_chunk(task)
    assert a.satisfied == b.satisfied
    assert a.trace_sums == b.trace_sums
    again = ChunkResult.from_dict(json.loads(json.dumps(a.to_dict())))
    assert again.satisfied == a.satisfied
    assert again.trace_sums == a.trace_sums
    store = ResultStore([again])
    assert plan_tasks({(task.setting, task.variant): 3}, store) == []
    st = store.traces(task.setting, task.variant, 3)
    assert st is not None
    assert st.runs == 3
    assert st.episodes[-1] == 200


def test_trace_sampling_keeps_the_last_episode() -> None:
    assert list(trace_episodes(5)) == [1, 2, 3, 4, 5]
    eps = trace_episodes(3000)
    assert eps[0] == 6
    assert eps[-1] == 3000
    assert len(eps) <= 501
    assert list(trace_episodes(1001))[-2:] == [999, 1001]  # stride 3, then the last


def test_convergence_episode_definition() -> None:
    eps = np.arange(1, 11)
    # within 1 % of the final value (10.0) from episode 6 on
    trace = np.array([0, 2, 4, 6, 9.8, 9.95, 10.05, 9.92, 10.0, 10.0])
    assert convergence_episode(eps, trace) == 6
    assert convergence_episode(eps, np.full(10, 3.0)) == 1
    assert convergence_episode(eps, np.arange(10.0)) == 10  # still rising: the last one


def test_run_budget_caps_only_the_expensive_solvers() -> None:
    b = RunBudget(5000, runs_exact=200)
    assert b.for_variant(Variant("exact")) == 200
    assert b.for_variant(Variant("double-q")) == 5000
    assert b.for_variant(Variant("random")) == 5000
    assert RunBudget(3, 200, 200).for_variant(Variant("exact")) == 3
    with pytest.raises(ValueError, match="runs_ours"):
        RunBudget(10, runs_ours=0)


def _chunk(setting: Setting, alg: str, values: list[int]) -> ChunkResult:
    return ChunkResult(setting.key, alg, 0, tuple(values), tuple(0.0 for _ in values))


def test_gains_and_optimality_by_hand() -> None:
    from planner.paper.experiments import gains, optimality

    fig = FIGURES[3]
    store = ResultStore()
    for x, s in fig.points:
        # random 4, 4 everywhere; double-q-paper +25 %, but +50 % at U = 10; exact 8, 8
        store.add(_chunk(s, "random", [4, 4]))
        store.add(_chunk(s, "double-q-paper", [4, 8] if x == 10 else [5, 5]))
        store.add(_chunk(s, "exact", [8, 8]))
    budget = RunBudget(2)
    g = next(g for g in gains(fig, store, budget)
             if (g.learner, g.baseline) == ("double-q-paper", "random"))
    assert (g.max_gain, g.at_x, g.min_gain, g.runs) == pytest.approx((0.5, 10, 0.25, 2))
    # paired differences 0 and 4: std 2 sqrt(2); 1.96 * 2 sqrt(2) / sqrt(2) / 4
    assert g.ci95 == pytest.approx(0.98)
    opt = {o.algorithm: o for o in optimality(fig, store, budget)}
    assert (opt["random"].worst_ratio, opt["random"].mean_ratio) == pytest.approx((0.5, 0.5))
    assert opt["double-q-paper"].worst_ratio == pytest.approx(5 / 8)
    assert opt["double-q-paper"].mean_ratio == pytest.approx((3 * 5 / 8 + 6 / 8) / 4)
    assert opt["double-q-paper"].exceed == 0


def test_damaged_cache_lines_are_named_skipped_and_recomputed(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # a byte 0xff, a non-JSON constant and a record that is no object: each is a warning
    # naming the file and the line, and its runs are computed again (issue 11)
    args = ["--runs", "2", "--figures", "3", "-o", str(tmp_path), "--jobs", "1", "-q"]
    assert main(args) == 0
    cache = tmp_path / CACHE_NAME
    lines = cache.read_bytes().splitlines(keepends=True)
    first_csv = (tmp_path / "fig3.csv").read_text()
    lost = sum(len(json.loads(lines[i])["satisfied"]) for i in (1, 2, 3))
    lines[1] = lines[1][:10] + b"\xff" + lines[1][11:]
    lines[2] = lines[2].replace(b'"satisfied":[', b'"satisfied":[Infinity,')
    lines[3] = b"[1, 2, 3]\n"
    cache.write_bytes(b"".join(lines))
    capsys.readouterr()
    for rerun in range(2):
        assert main(args) == 0
        err = capsys.readouterr().err
        assert f"warning: {cache}:2: not UTF-8 (byte 0xff at column 11); line skipped" in err
        assert f"warning: {cache}:3: bad record (Infinity is not a JSON number)" in err
        assert f"warning: {cache}:4: bad record (a record is a JSON object)" in err
        assert "Traceback" not in err
        summary = json.loads((tmp_path / "summary.json").read_text())
        assert summary["new_runs"] == (lost if rerun == 0 else 0)
        assert (tmp_path / "fig3.csv").read_text() == first_csv


def test_a_changed_digit_in_the_cache_is_caught_by_its_checksum(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # one digit changed stays valid JSON and a valid record; only the checksum tells
    # (issue 26: it once gave "random = 20001.4" in fig2.csv with exit 0)
    args = ["--runs", "2", "--figures", "3", "-o", str(tmp_path), "--jobs", "1", "-q"]
    assert main(args) == 0
    cache = tmp_path / CACHE_NAME
    lines = cache.read_text().splitlines(keepends=True)
    first_csv = (tmp_path / "fig3.csv").read_text()
    record = json.loads(lines[0])
    n = len(record["satisfied"])
    record["satisfied"][0] += 20000
    lines[0] = json.dumps(record, separators=(",", ":")) + "\n"
    del record["sum"]
    lines.append(json.dumps(record, separators=(",", ":")) + "\n")  # and one with no sum
    cache.write_text("".join(lines))
    capsys.readouterr()
    assert main(args) == 0
    err = capsys.readouterr().err
    assert f"warning: {cache}:1: bad record (its checksum does not match its content" in err
    assert f"warning: {cache}:{len(lines)}: bad record (no checksum)" in err
    assert json.loads((tmp_path / "summary.json").read_text())["new_runs"] == n
    assert (tmp_path / "fig3.csv").read_text() == first_csv


@pytest.mark.parametrize("record", [
    {"satisfied": [1, 2], "elapsed_s": [0.1]},
    {"satisfied": [1e400], "elapsed_s": [0.1]},
    {"satisfied": [True], "elapsed_s": [0.1]},
    {"satisfied": [-1], "elapsed_s": [0.1]},
    {"satisfied": [1], "elapsed_s": [float("nan")]},
    {"satisfied": [1], "elapsed_s": ["0.1"]},
    {"satisfied": [1], "elapsed_s": [0.1], "first": 1.5},
    {"satisfied": [1], "elapsed_s": [0.1], "setting": 7},
    {"satisfied": [1], "elapsed_s": [0.1], "trace_sums": [1]},
    {"satisfied": [1], "elapsed_s": [0.1], "trace_episodes": [1], "trace_sums": {"qa": []}},
])
def test_chunk_records_are_checked_strictly(record: dict[str, object]) -> None:
    d = {"setting": "U20-T50-A10-v50", "variant": "random", "first": 0} | record
    with pytest.raises((ValueError, TypeError)):
        ChunkResult.from_dict(d)


@pytest.mark.slow
def test_sigterm_keeps_the_cache_and_leaves_no_worker(tmp_path: Path) -> None:
    """SIGTERM to reproduce-paper's main process alone, its pool busy: exit 143, the runs
    finished so far kept in the cache (whole lines), no traceback, no worker left running,
    no temporary file (issue 26: the pool's workers were orphaned, BrokenPipe printed)."""
    import os
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "out"
    proc = subprocess.Popen(
        [sys.executable, "-m", "planner.cli.reproduce", "--figures", "3", "--runs", "400",
         "--runs-exact", "400", "--runs-ours", "400", "--jobs", "2", "-o", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
        env={**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])})
    time.sleep(12.0)  # the pool is up and computing (400 runs a point take far longer)
    assert proc.poll() is None, "finished before the signal: ask for more runs"
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 143 and "terminated" in err, err
    for word in ("Traceback", "BrokenPipe", "leaked"):
        assert word not in err, err
    deadline = time.monotonic() + 10.0
    while True:  # the process group: the pool's workers included (zombies do not count)
        ps = subprocess.run(["ps", "-o", "stat=", "-g", str(proc.pid)], capture_output=True,
                            text=True, check=False).stdout.split()
        if not [s for s in ps if not s.startswith("Z")] or time.monotonic() > deadline:
            break
        time.sleep(0.2)
    assert [s for s in ps if not s.startswith("Z")] == []
    cache = out / CACHE_NAME
    if cache.exists():  # every line kept is whole (no half-written record)
        for line in cache.read_text().splitlines():
            json.loads(line)
    assert not [p for p in out.rglob("*.tmp")]
