"""Benchmark: the exact search against its baseline on the paper's figure 2-5 instances.

Target (issue 14, item 5): at T = 70-90 s (U = 20, the paper setting) the mean time per
instance at least 2x lower than the baseline's, no slower at the other points, and the
same optimal count on every instance.

The baseline is planner/solvers/exact.py as of commit BASELINE_COMMIT (the depth-first
search with the inbound-leg bound), read with `git show` into a temporary module, so no
copy of it is kept. Both run on the same instances (runs 0..N-1 of each point, the
reproduction's seeds), one after the other, after a warm-up on a hard instance that
compiles (or loads) every kernel; a solve faster than REPEAT_S is repeated and averaged
(single calls of a few microseconds are noise). Every new order is re-checked by
planner.timing's timeline.

Run under the benchmark lock, e.g.
    flock /tmp/bench.lock python bench/bench_exact.py [--runs 20] [--figures 2,3,4,5]
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from types import ModuleType

import numpy as np

from planner.cli.common import stderr_bar
from planner.paper.experiments import FIGURES, base_setting
from planner.solvers import exact
from planner.timing import Problem, satisfied_count

BASELINE_COMMIT = "bdbb55e"  # the last change to exact.py before issue 14
ROOT = Path(__file__).resolve().parent.parent


def load_baseline(tmp: Path) -> ModuleType:
    """The baseline exact.py as a module of its own (compiled into `tmp`)."""
    src = subprocess.run(["git", "show", f"{BASELINE_COMMIT}:planner/solvers/exact.py"],
                         cwd=ROOT, check=True, capture_output=True, text=True).stdout
    path = tmp / "exact_baseline.py"
    path.write_text(src)
    spec = importlib.util.spec_from_file_location("exact_baseline", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


REPEAT_S = 0.02  # fast solves are repeated for this long (at most 1000 times) and averaged


def timed(mod: ModuleType, p: Problem) -> tuple[tuple[int, ...], float]:
    """An exact solve: its order and mean wall seconds per call."""
    calls, t0 = 0, time.perf_counter()
    while True:
        order = mod.exact_order(p.travel_s, p.service_s, p.deadline_s)
        calls += 1
        elapsed = time.perf_counter() - t0
        if elapsed >= REPEAT_S or calls == 1000:
            return order, elapsed / calls


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=20, help="instances per point (runs 0..N-1)")
    ap.add_argument("--figures", default="2,3,4,5", help="paper figures, comma separated")
    ap.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    args = ap.parse_args()
    figs = [FIGURES[int(f)] for f in args.figures.split(",")]
    points = [(fig.number, fig.x_name, x, s) for fig in figs for x, s in fig.points]
    with tempfile.TemporaryDirectory() as tmp:
        base = load_baseline(Path(tmp))
        warm = base_setting(endurance_s=70.0).problem(11)  # a hard one: every kernel runs
        for mod in (base, exact):
            timed(mod, warm)
        rows = []
        bar = stderr_bar(total=len(points) * args.runs, unit="inst",
                         disable=True if args.quiet else None)
        for number, x_name, x, setting in points:
            old_s, new_s, same = [], [], 0
            for run in range(args.runs):
                p = setting.problem(run)
                a, ta = timed(base, p)
                b, tb = timed(exact, p)
                if satisfied_count(p, b) != len(b):
                    sys.exit(f"new order infeasible at {setting.key} run {run}")
                old_s.append(ta)
                new_s.append(tb)
                same += len(a) == len(b)
                bar.update()
            rows.append((number, x_name, x, old_s, new_s, same))
        bar.close()
    print(f"exact search, {args.runs} runs per point; baseline {BASELINE_COMMIT}; "
          f"load {os.getloadavg()[0]:.2f}")
    print("| fig | point | old mean ms | old max ms | new mean ms | new max ms | old / new "
          "| same count |")
    print("|---|---|---|---|---|---|---|---|")
    for number, x_name, x, old_s, new_s, same in rows:
        print(f"| {number} | {x_name} = {x:g} | {1e3 * np.mean(old_s):.3f} "
              f"| {1e3 * np.max(old_s):.1f} | {1e3 * np.mean(new_s):.3f} "
              f"| {1e3 * np.max(new_s):.1f} "
              f"| {np.mean(old_s) / np.mean(new_s):.1f}x | {same}/{len(old_s)} |")
    long = [r for r in rows if r[0] == 2 and 70 <= r[2] <= 90]
    if long:
        o = np.mean([t for r in long for t in r[3]])
        n = np.mean([t for r in long for t in r[4]])
        print(f"T = 70-90 s: old {1e3 * o:.2f} ms, new {1e3 * n:.2f} ms per instance: "
              f"{o / n:.1f}x")
    total = sum(r[5] for r in rows), sum(len(r[3]) for r in rows)
    print(f"same optimal count on {total[0]} of {total[1]} instances")


if __name__ == "__main__":
    main()
