"""Benchmark of reproduce-paper on a Dask cluster against the local pool, and an estimate
of the all-5000 reproduction on N workers.

Run from the repository root, alone on the machine (`flock /tmp/bench.lock`):

    python bench/bench_cluster.py                 # the four runs, then the estimate
    python bench/bench_cluster.py --estimate-only --sample 10

The same reproduction (`--figures 3`, `--runs R` for every curve; R = 200 is ~40 s on
one core) runs four times, each a fresh `reproduce-paper` process into a fresh folder:
the local pool with --jobs 1 and 2, and --scheduler on a Dask cluster of 1 and 2 local
single-threaded workers (scheduler and workers started as tests/dask_fixture.py does).
It prints the wall times of the computation (`compute_wall_s` of summary.json), the
scaling efficiency at 2 of each engine (T1 / (2 T2), target >= 90 %), the Dask overhead
per chunk, two ways (cluster-1-worker minus jobs-1 time over the chunks; and wall minus
the chunks' own solve times, per chunk, for each run), and checks that the CSVs and
claims are byte-identical across the four.

The estimate times (CPU time of this process, so that other load on the machine does not
inflate it) `--sample` runs of every (point, curve) the all-5000 reproduction
(`--runs-exact 5000 --runs-ours 5000`, figures 2-7) needs, in this process, gives each of
its chunks (planner.paper.experiments.plan_tasks) that per-run cost times its runs plus
the steady-state overhead per chunk (the task stream's mean gap), and schedules them
longest first onto N workers (each chunk to the worker that frees first, as the
scheduler does with its priorities):
estimated wall time for N = 1, 2, 4, 8, 16.
"""

from __future__ import annotations

import argparse
import filecmp
import heapq
import itertools
import json
import os
import resource
import statistics
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from tempfile import TemporaryDirectory

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from dask_fixture import start_cluster  # noqa: E402

from planner.cli.reproduce import CACHE_NAME  # noqa: E402
from planner.paper.experiments import (  # noqa: E402
    ResultStore,
    RunBudget,
    Task,
    evaluate_chunk,
    plan_tasks,
    required,
)

FIGURE = 3
ESTIMATE_FIGURES = (2, 3, 4, 5, 6, 7)
WORKERS = (1, 2, 4, 8, 16)
SAMPLE_FIRST_RUN = 200_000  # sample runs no figure uses


def _reproduce(out: Path, runs: int, engine: list[str]) -> dict[str, object]:
    """One reproduce-paper process; its summary.json, with the CPU seconds of that process
    and the children it waited for (`cpu_s`: the client alone, on a cluster)."""
    cmd = [sys.executable, "-m", "planner.cli.reproduce", "--figures", str(FIGURE),
           "--runs", str(runs), "--runs-exact", str(runs), "--runs-ours", str(runs), "-q",
           "-o", str(out), *engine]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, cwd=ROOT)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    summary: dict[str, object] = json.loads((out / "summary.json").read_text())
    summary["cpu_s"] = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return summary


def _cpu_s(pids: Sequence[int]) -> float:
    """CPU seconds used so far by these processes (not their children)."""
    import psutil

    return sum(sum(psutil.Process(p).cpu_times()[:2]) for p in pids)


def _solve_seconds(cache: Path) -> tuple[int, float]:
    """Chunks in a cache and the sum of their runs' own solve times (s)."""
    n, total = 0, 0.0
    for line in cache.read_text().splitlines():
        n += 1
        total += sum(json.loads(line)["elapsed_s"])
    return n, total


def compare(runs: int, tmp: Path, repeat: int = 1) -> dict[str, float]:
    """The four runs (each `repeat` times, interleaved; the fastest counts, as the least
    disturbed by other load); prints the table, returns the overhead per chunk (s)."""
    outs: dict[str, Path] = {}
    wall: dict[str, float] = {}
    gaps: dict[int, list[float]] = {}

    def keep(name: str, out: Path, t: float, note: str = "") -> None:
        print(f"{name:>18}: {t:7.1f} s{note}", flush=True)
        if name not in wall or t < wall[name]:
            wall[name], outs[name] = t, out

    for r in range(repeat):
        for jobs in (1, 2):
            name = f"local --jobs {jobs}"
            out = tmp / f"local{jobs}-{r}"
            keep(name, out, float(_reproduce(out, runs, ["--jobs", str(jobs)])
                                  ["compute_wall_s"]))  # type: ignore[arg-type]
        for n in (1, 2):
            name = f"dask {n} worker{'s' if n > 1 else ''}"
            out = tmp / f"dask{n}-{r}"
            with start_cluster(n, tmp / f"logs{n}-{r}") as c:
                _gaps(c.address)  # installs the scheduler's task-stream plugin first
                helpers = [c.scheduler.pid, *(w.pid for w in c.workers)]  # + nannies
                cpu0 = _cpu_s(helpers)
                summary = _reproduce(out, runs, ["--scheduler", c.address])
                helper_cpu = _cpu_s(helpers) - cpu0
                t = float(summary["compute_wall_s"])  # type: ignore[arg-type]
                if name not in wall or t < wall[name]:
                    gaps[n] = _gaps(c.address)
            keep(name, out, t, f"   (CPU of the client {summary['cpu_s']:.1f} s, of the "
                 f"scheduler and nannies {helper_cpu:.1f} s)")
    print("fastest of each:", ", ".join(f"{k} {v:.1f} s" for k, v in wall.items()))

    ref = outs["local --jobs 1"]
    names = [f"fig{FIGURE}.csv", "claims.md"]
    same = all(filecmp.cmp(ref / f, o / f, shallow=False) for o in outs.values() for f in names)
    chunks, solve_s = _solve_seconds(ref / CACHE_NAME)
    print(f"\nchunks: {chunks}; their solve time (local --jobs 1): {solve_s:.1f} s")
    print(f"CSVs and claims identical across the four runs: {same}")
    for engine, one, two in (("local pool", "local --jobs 1", "local --jobs 2"),
                             ("dask", "dask 1 worker", "dask 2 workers")):
        print(f"scaling efficiency at 2, {engine}: T1 / (2 T2) = "
              f"{100 * wall[one] / (2 * wall[two]):.1f} %")
    over_diff = (wall["dask 1 worker"] - wall["local --jobs 1"]) / chunks
    print(f"dask overhead per chunk (dask 1 worker - local --jobs 1) / chunks: "
          f"{1000 * over_diff:.1f} ms")
    for name, out in outs.items():
        n, s = _solve_seconds(out / CACHE_NAME)
        workers = 2 if name.endswith(("2", "2 workers")) else 1
        print(f"  {name}: solve time of the chunks {s:.1f} s ({100 * s / solve_s:.0f} % of "
              f"jobs 1's: above 100 %, the cores were shared), (slots x wall - solve "
              f"time) / chunks = {1000 * (workers * wall[name] - s) / n:.1f} ms")
    for n, g in gaps.items():
        print(f"  idle between two chunks on a worker (task stream), {n} worker(s): median "
              f"{1000 * statistics.median(g):.1f} ms, mean {1000 * statistics.mean(g):.1f} ms "
              f"over {len(g)} gaps")
    if not same:
        raise SystemExit("outputs differ between engines")
    return {"overhead_s": statistics.mean(gaps[1])}


def _gaps(address: str) -> list[float]:
    """Seconds each worker stood idle between the end of a chunk and the start of its
    next one (the scheduler's task stream): the steady-state cost of a chunk on Dask."""
    from distributed import Client

    with Client(address, set_as_default=False) as client:
        stream = client.get_task_stream()
    spans: dict[str, list[tuple[float, float]]] = {}
    for rec in stream:
        for ss in rec.get("startstops", ()):
            if ss["action"] == "compute":
                spans.setdefault(rec["worker"], []).append((ss["start"], ss["stop"]))
    out: list[float] = []
    for s in spans.values():
        s.sort()
        out += [max(0.0, b[0] - a[1]) for a, b in itertools.pairwise(s)]
    return out or [0.0]


# --------------------------------------------------------------------------- estimate


def chunk_costs(sample: int) -> list[float]:
    """Estimated seconds of every chunk of the all-5000 reproduction (one core each)."""
    need = required(ESTIMATE_FIGURES, RunBudget(5000, 5000, 5000))
    per_run: dict[tuple[str, str], float] = {}
    t_all = time.perf_counter()
    for setting, variant in need:
        # CPU time, not wall: what a chunk costs a core of its own, whatever else runs here
        t0 = time.process_time()
        evaluate_chunk(Task(setting, variant, SAMPLE_FIRST_RUN, SAMPLE_FIRST_RUN + sample))
        per_run[(setting.key, variant.key)] = (time.process_time() - t0) / sample
    print(f"sampled {sample} runs of {len(need)} (point, curve) pairs in "
          f"{time.perf_counter() - t_all:.1f} s", flush=True)
    return [per_run[(t.setting.key, t.variant.key)] * t.n_runs
            for t in plan_tasks(need, ResultStore())]


def makespan(costs: Sequence[float], n_workers: int) -> float:
    """Wall time of the chunks, longest first, each to the worker that frees first."""
    free = [0.0] * n_workers
    for c in sorted(costs, reverse=True):
        heapq.heappush(free, heapq.heappop(free) + c)
    return max(free)


def estimate(sample: int, overhead_s: float) -> None:
    """The table of estimated wall times of the all-5000 reproduction on N workers."""
    costs = [c + overhead_s for c in chunk_costs(sample)]
    total = sum(costs)
    print(f"\nall-5000 reproduction (figures 2-7, every curve 5000 runs): {len(costs)} "
          f"chunks, {total / 60:.1f} core-min estimated (overhead {1000 * overhead_s:.1f} "
          f"ms a chunk included); longest chunk {max(costs):.1f} s\n")
    print("| workers | estimated wall | efficiency |")
    print("|---|---|---|")
    for n in WORKERS:
        t = makespan(costs, n)
        print(f"| {n} | {t / 60:.1f} min | {100 * total / (n * t):.0f} % |")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--runs", type=int, default=200, help="runs per point and curve (200)")
    p.add_argument("--sample", type=int, default=10,
                   help="runs per (point, curve) timed for the estimate (10)")
    p.add_argument("--overhead-ms", type=float, default=None,
                   help="overhead per chunk for --estimate-only (default: measured, or 0)")
    p.add_argument("--repeat", type=int, default=1,
                   help="times each of the four runs is made; the fastest counts (1)")
    p.add_argument("--estimate-only", action="store_true", help="skip the four runs")
    args = p.parse_args()
    print(f"load: {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f} "
          f"{os.getloadavg()[2]:.2f}; cores: {os.cpu_count()}", flush=True)
    overhead = (args.overhead_ms or 0.0) / 1000
    if not args.estimate_only:
        with TemporaryDirectory() as tmp:
            measured = compare(args.runs, Path(tmp), args.repeat)
        overhead = measured["overhead_s"] if args.overhead_ms is None else overhead
    estimate(args.sample, overhead)
    print(f"\nload at the end: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
