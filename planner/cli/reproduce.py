"""`reproduce-paper`: regenerate the paper's figures 2-8 with the exact optimum beside them.

The computation lives in `planner.paper.experiments`; this module parses arguments, hands the
chunks of runs to `planner.engine` (this process, local worker processes or a Dask cluster),
keeps the resume cache, and writes CSV, PNG and the summary (all through `atomic_write`).
"""

from __future__ import annotations

import argparse
import csv
import functools
import hashlib
import io
import json
import os
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from planner.cli.common import (
    EXIT_OK,
    OutputError,
    atomic_write,
    run_guarded,
    scheduler_address,
    stderr_bar,
    whole_number,
)
from planner.engine import ClusterError

if TYPE_CHECKING:
    from planner.paper.experiments import ChunkResult, ResultStore, RunBudget, Task

ALL_FIGURES = (2, 3, 4, 5, 6, 7, 8)
# Runs per point of the two expensive solvers (exact, our double Q): the most that keeps
# all seven figures within 20 minutes on two cores (16 min 40 s measured, docs/reproduce.md); 800
# paired runs measure their means to about +-0.06 users (95 %).
DEFAULT_RUNS_HEAVY = 800
CACHE_NAME = "runs-cache.jsonl"
# Sources whose change can change a result: a cache written by other versions is ignored.
FINGERPRINT_SOURCES = ("examples.py", "radio.py", "scenario.py", "timing.py", "solvers")

DESCRIPTION = """\
Regenerate figures 2-8 of the paper (section IV) in its setting: disc of radius 200 m,
U = 20 users (half aerial), Table I, paper timing d / c_U, 5000 independent runs per
point; curves for random (two readings: skipping users that can no longer finish, and
flying to every user, eq. (13) literally), Q-learning (paper), double Q as the paper
writes it, our double Q and the exact optimum (branch and bound). Runs spread over all
cores, or over the workers of a Dask cluster (--scheduler; docs/cluster.md).

Writes figN.csv and figN.png per figure, fig7_convergence.csv, summary.json and
claims.md (the paper's claims beside ours) into OUTPUT. Per-chunk results are appended
to OUTPUT/runs-cache.jsonl: an interrupted run resumes where it stopped, and a repeated
run recomputes nothing.
"""

EPILOG = """\
examples:
  reproduce-paper -o results/                      # all figures: 5000 runs, 800 for exact/ours
  reproduce-paper --figures 2,3 --runs 5000 -o results/
  reproduce-paper --runs-exact 5000 --runs-ours 5000 -o results/   # all 5000 (~1 h, 2 cores)
  reproduce-paper --runs 5 --figures 2,3,8 -o /tmp/smoke           # CI smoke run
  reproduce-paper --scheduler tcp://10.0.0.5:8786 -o results/      # on a Dask cluster

--scheduler ADDRESS sends the chunks to the workers of a running Dask scheduler (dask
scheduler / dask worker; pip install 'uav-mission-planner[cluster]' on every machine)
instead of local processes: same cache, same CSVs. The workers must run this version
of the code (checked before anything runs); a chunk whose worker dies is re-run on
another. --jobs does not apply then (the workers' threads set the parallelism).

--runs-exact and --runs-ours cap the runs of the two expensive solvers (exact, our
double Q: runs 0..N-1 of each point); every comparison with them (distance to the
optimum, gains) uses those paired runs only. The CSV's runs column says how many.

exit codes: 0 done, 2 bad arguments, 1 other failure, 130 interrupted (Ctrl-C; the runs
done so far are kept: the same command resumes).
"""


# --------------------------------------------------------------------------- arguments


def _figures_arg(text: str) -> tuple[int, ...]:
    """'2,3', '2-5', 'all' -> sorted figure numbers; unknown ones are an error."""
    if text.strip().lower() == "all":
        return ALL_FIGURES
    out: set[int] = set()
    for part in text.split(","):
        part = part.strip()
        try:
            if "-" in part:
                lo, hi = (int(p) for p in part.split("-", 1))
                nums = range(lo, hi + 1)
            else:
                nums = range(int(part), int(part) + 1)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{part!r} is not a figure number; use e.g. 2,3 or 2-8 or all") from None
        for n in nums:
            if n not in ALL_FIGURES:
                raise argparse.ArgumentTypeError(
                    f"unknown figure {n}; the paper's result figures are 2 to 8")
            out.add(n)
    if not out:
        raise argparse.ArgumentTypeError("no figure given")
    return tuple(sorted(out))


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="reproduce-paper", description=DESCRIPTION, epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("-o", "--output", type=Path, default=Path("results"),
                   help="output directory (default results/)")
    p.add_argument("--figures", type=_figures_arg, default=ALL_FIGURES,
                   help="figures to make: 2,3 or 2-8 or all (default all)")
    p.add_argument("--runs", type=whole_number(1), default=5000,
                   help="independent runs per point (default 5000, the paper's)")
    p.add_argument("--runs-exact", type=whole_number(1), default=DEFAULT_RUNS_HEAVY, metavar="N",
                   help=f"runs per point of the exact optimum, at most --runs (default "
                   f"{DEFAULT_RUNS_HEAVY}: ~50 ms a run, up to 1 s)")
    p.add_argument("--runs-ours", type=whole_number(1), default=DEFAULT_RUNS_HEAVY, metavar="N",
                   help=f"runs per point of our double Q, at most --runs (default "
                   f"{DEFAULT_RUNS_HEAVY}: ~20 ms a run)")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--jobs", type=whole_number(1), default=None,
                       help="worker processes (default: all cores); 1 runs in this process")
    where.add_argument("--scheduler", type=scheduler_address, default=None, metavar="ADDRESS",
                       help="run the chunks on the Dask cluster of this scheduler "
                       "(tcp://host:port) instead of local processes")
    p.add_argument("--example-run", type=whole_number(0), default=0, metavar="K",
                   help="run whose scenario fig. 8 shows (default 0)")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar, no table")
    return p


# --------------------------------------------------------------------------- cache


def code_fingerprint() -> str:
    """Short hash of the code that determines a run's result (the cache is valid for it).

    The scenario, radio, timing and solver modules, and the parts of planner.paper.experiments
    that define a run (settings, seeds, variants, evaluation); not the aggregation.
    """
    import inspect

    from planner.engine import hash_files
    from planner.paper import experiments as ex

    h = hashlib.blake2b(digest_size=6)
    hash_files(h, Path(__file__).resolve().parents[1], FINGERPRINT_SOURCES)
    for obj in (ex.Setting, ex.Variant, ex.evaluate_chunk, ex.trace_episodes):
        h.update(inspect.getsource(obj).encode())
    h.update(repr((ex.TRACE_POINTS, ex.TRACES, ex.CONVERGENCE_EPISODES_PAPER)).encode())
    return h.hexdigest()


def load_cache(path: Path, fingerprint: str) -> tuple[list[ChunkResult], int, list[str]]:
    """Chunks recorded by this code version; also the count of records of other versions
    and one warning per unreadable line, `path:line: why`.

    A damaged line (cut short by an interruption, a flipped byte, not UTF-8, not JSON, a
    checksum that does not match the line's content, a record that does not check) is
    skipped, so its runs are computed again and appended; it never stops the run. Blank
    lines are ignored.
    """
    from planner.paper.experiments import ChunkResult

    chunks: list[ChunkResult] = []
    stale = 0
    bad: list[str] = []
    if not path.exists():
        return chunks, stale, bad
    with path.open("rb") as fh:
        for number, raw in enumerate(fh, 1):
            if not raw.strip():
                continue
            try:
                d = json.loads(raw.decode("utf-8"), parse_constant=_no_constant)
                if isinstance(d, dict):
                    _check_sum(d)
                if isinstance(d, dict) and d.get("code") != fingerprint:
                    stale += 1
                    continue
                chunks.append(ChunkResult.from_dict(d))
            except UnicodeDecodeError as exc:
                bad.append(f"{path}:{number}: not UTF-8 (byte 0x{raw[exc.start]:02x} at "
                           f"column {exc.start + 1})")
            except json.JSONDecodeError as exc:
                bad.append(f"{path}:{number}: not a JSON record ({exc.msg}, column "
                           f"{exc.colno}; a line cut short by an interruption?)")
            except KeyError as exc:
                bad.append(f"{path}:{number}: record without {exc}")
            except (ValueError, TypeError, RecursionError) as exc:
                bad.append(f"{path}:{number}: bad record ({exc})")
    return chunks, stale, bad


def _line_sum(record: dict[str, Any]) -> str:
    """Checksum of a cache record as written (compact JSON, keys in their order)."""
    text = json.dumps(record, separators=(",", ":"))
    return hashlib.blake2b(text.encode(), digest_size=8).hexdigest()


def _check_sum(d: dict[str, Any]) -> None:
    """Remove and check a record's checksum: a changed digit is valid JSON, not a result."""
    if "sum" not in d:
        raise ValueError("no checksum")
    written = d.pop("sum")
    if written != _line_sum(d):
        raise ValueError("its checksum does not match its content: a changed byte?")


def _no_constant(name: str) -> float:
    """json.loads hook: NaN and Infinity are not JSON and never written to the cache."""
    raise ValueError(f"{name} is not a JSON number")


_SHOWN_BAD_LINES = 10  # warnings printed one by one; the rest are counted


def _warn_bad_lines(bad: Sequence[str], path: Path) -> None:
    """One warning line per unreadable cache line (the first few), on stderr."""
    for line in bad[:_SHOWN_BAD_LINES]:
        print(f"warning: {line}; line skipped", file=sys.stderr)
    if len(bad) > _SHOWN_BAD_LINES:
        print(f"warning: {path}: {len(bad) - _SHOWN_BAD_LINES} more unreadable lines "
              "skipped", file=sys.stderr)
    if bad:
        print(f"warning: {path}: runs that only skipped lines held are computed again; "
              "delete those lines (or the file) to silence these warnings", file=sys.stderr)


def _append(fh: io.TextIOBase, chunk: ChunkResult, fingerprint: str) -> None:
    record = {"code": fingerprint, **chunk.to_dict()}
    record["sum"] = _line_sum(record)
    fh.write(json.dumps(record, separators=(",", ":")))
    fh.write("\n")
    fh.flush()


# --------------------------------------------------------------------------- running


def _cost(task: Task) -> float:
    """Rough seconds of a task, to start the longest first (load balance)."""
    v, s = task.variant, task.setting
    scale = (s.n_users / 20) ** 2
    per_run = {"random": 1e-4, "exact": 0.5 * 2.0 ** (s.n_users - 20),
               "double-q": 0.3 * scale}.get(v.algorithm)
    if per_run is None:
        per_run = 1.2e-5 * (v.episodes_for(s) or 1000) * s.n_users / 20
    return per_run * task.n_runs


def run_tasks(tasks: Sequence[Task], store: ResultStore, cache_path: Path, fingerprint: str,
              jobs: int, quiet: bool, client: Any | None = None) -> int:
    """Compute the tasks (in a process pool when jobs > 1, on the Dask cluster of `client`
    when given); append each to the cache."""
    tasks = sorted(tasks, key=_cost, reverse=True)
    total = sum(t.n_runs for t in tasks)
    if not tasks:
        return 0
    cache_path.parent.mkdir(parents=True, exist_ok=True)
    bar = stderr_bar(total=total, unit="run", desc="runs", smoothing=0.02,
                     disable=True if quiet else None, leave=True)
    done = 0
    _end_last_line(cache_path)
    with cache_path.open("a") as fh, bar:
        def record(chunk: ChunkResult) -> None:
            nonlocal done
            _append(fh, chunk, fingerprint)
            store.add(chunk)
            done += len(chunk.satisfied)
            bar.update(len(chunk.satisfied))

        try:
            _compute(tasks, jobs, record, client, fingerprint)
        except KeyboardInterrupt:
            bar.close()
            print(f"{done} new runs kept in {cache_path}; run the same command to resume",
                  file=sys.stderr)
            raise
        except ClusterError as exc:  # a lost scheduler, a chunk that kills its workers
            bar.close()
            exc.add_note(f"{done} new runs kept in {cache_path}; run the same command to "
                         "resume")
            raise
    return done


def _end_last_line(path: Path) -> None:
    """A cache cut short by an interruption gets its newline, so the next append is a
    line of its own (not glued to the broken one, which would lose it as well)."""
    if not path.is_file() or path.stat().st_size == 0:
        return
    with path.open("rb+") as fh:
        fh.seek(-1, os.SEEK_END)
        if fh.read(1) != b"\n":
            fh.write(b"\n")


def _compute(tasks: Sequence[Task], jobs: int, record: Callable[[ChunkResult], None],
             client: Any | None = None, fingerprint: str = "") -> None:
    """Evaluate the tasks, here, in `jobs` spawned workers or on the cluster of `client`,
    passing each result on (as it finishes)."""
    from planner.engine import map_unordered
    from planner.paper.experiments import evaluate_chunk

    if client is None:
        local = map_unordered(evaluate_chunk, tasks, jobs=jobs)
        try:
            for chunk in local:
                record(chunk)
        finally:
            local.close()  # Ctrl-C in record(): stop the pool now, not at garbage collection
        return
    # by its module's name even when this file runs as __main__ (python -m): a worker
    # imports planner.cli.reproduce, it has no __main__ of ours
    from planner.cli.reproduce import evaluate_fingerprinted

    remote = map_unordered(evaluate_fingerprinted, tasks, client=client, label=_task_label)
    try:
        for code, chunk in remote:
            if code != fingerprint:  # a worker that joined after the check, with other code
                raise ClusterError(
                    f"a Dask worker computed {_task_label(_task_of(chunk, tasks))} with "
                    f"other code (code fingerprint {code}, here {fingerprint}); not "
                    "recorded. Install this version on every worker and restart them "
                    "(a worker keeps the code it loaded first)")
            record(chunk)
    finally:
        remote.close()  # cancels the cluster's pending chunks


@functools.cache
def process_fingerprint() -> str:
    """code_fingerprint() of this process, computed once, when it loads the code (a
    long-lived worker keeps the code it loaded even if the files change later)."""
    return code_fingerprint()


def evaluate_fingerprinted(task: Task) -> tuple[str, ChunkResult]:
    """What a Dask worker runs: the chunk, with the fingerprint of the code that made it."""
    from planner.paper.experiments import evaluate_chunk

    return process_fingerprint(), evaluate_chunk(task)


def _task_label(task: Task) -> str:
    return (f"the chunk {task.setting.key} {task.variant.key} runs "
            f"{task.first}..{task.stop - 1}")


def _task_of(chunk: ChunkResult, tasks: Sequence[Task]) -> Task:
    return next(t for t in tasks if (t.setting.key, t.variant.key, t.first)
                == (chunk.setting_key, chunk.variant_key, chunk.first))


def _connect(scheduler: str, fingerprint: str, quiet: bool) -> tuple[Any, str]:
    """An open client of a cluster whose workers run this code, and how to name it."""
    # by name, as in _compute; the worker's cached value, what its chunks will carry
    from planner.cli.reproduce import process_fingerprint
    from planner.engine import connect, require_same

    client = connect(scheduler)
    try:
        seen = require_same(client, process_fingerprint, fingerprint)
    except BaseException:
        client.close()
        raise
    where = (f"the Dask cluster at {scheduler} ({len(seen.workers)} workers, "
             f"{seen.threads} threads)")
    if not quiet:
        print(f"running on {where}; workers checked: code {fingerprint}", file=sys.stderr)
    return client, where


# --------------------------------------------------------------------------- writing


def _write_csv(path: Path, header: Sequence[str], rows: Iterable[Sequence[Any]]) -> None:
    with atomic_write(path, "w") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(header)
        w.writerows(rows)


def _fmt(v: float) -> str:
    return f"{v:.6f}"


def _save_png(fig: Any, path: Path) -> None:
    from planner.paper.figures import DPI

    with atomic_write(path, "wb") as fh:
        fig.savefig(fh, format="png", dpi=DPI)


def _write_sweep(num: int, store: ResultStore, budget: RunBudget, out: Path) -> list[Path]:
    from planner.paper import figures as plots_paper
    from planner.paper.experiments import FIGURES, sweep_rows

    fig = FIGURES[num]
    rows = sweep_rows(fig, store, budget)
    _write_csv(out / f"fig{num}.csv", ("x", "algorithm", "mean", "std", "runs"),
               ((f"{r.x:g}", r.algorithm, _fmt(r.mean), _fmt(r.std), r.runs) for r in rows))
    _save_png(plots_paper.sweep_figure(fig, rows), out / f"fig{num}.png")
    return [out / f"fig{num}.csv", out / f"fig{num}.png"]


def _write_convergence(num: int, store: ResultStore, budget: RunBudget,
                       out: Path) -> list[Path]:
    from planner.paper import figures as plots_paper
    from planner.paper.experiments import (
        FIGURES,
        PAPER_CONVERGENCE,
        SINGLE_RUN,
        convergence_table,
    )

    fig = FIGURES[num]
    traces = {}
    for _, s in fig.points:
        for v in fig.variants:
            st = store.traces(s, v, budget.for_variant(v))
            if st is not None:
                traces[(s.n_users, v.algorithm)] = st
    table = convergence_table(fig, store, budget)
    rows: list[tuple[object, ...]] = []
    names = {"qa": "QA", "qb": "QB", "ret": "satisfied"}
    for (u, alg), st in sorted(traces.items()):
        for t, tab in names.items():
            for e, m, sd in zip(st.episodes, st.mean[t], st.std[t], strict=True):
                rows.append((int(e), u, alg, tab, _fmt(m), _fmt(sd), st.runs))
    header: tuple[str, ...] = ("episode", "n_users", "algorithm", "table", "mean", "std", "runs")
    if num == 6:  # a single U: no n_users column; run SINGLE_RUN's own value beside the mean
        rows = []
        for (_, alg), st in sorted(traces.items()):
            for t, tab in names.items():
                one = st.single.get(t)
                for k, (e, m, sd) in enumerate(zip(st.episodes, st.mean[t], st.std[t],
                                                   strict=True)):
                    rows.append((int(e), alg, tab, _fmt(m), _fmt(sd), st.runs,
                                 "" if one is None else _fmt(one[k])))
        header = ("episode", "algorithm", "table", "mean", "std", "runs", f"run_{SINGLE_RUN}")
    paths = [out / f"fig{num}.csv", out / f"fig{num}.png"]
    _write_csv(paths[0], header, rows)
    _save_png(plots_paper.convergence_figure(fig, traces, table), paths[1])
    if num == 7:
        paths.append(out / "fig7_convergence.csv")
        _write_csv(paths[-1], ("n_users", "algorithm", "episodes", "paper", "converged_at",
                               "converged_at_within_1000", "final_qa", "final_qb",
                               "satisfied_first10pct", "satisfied_last10pct", "runs"),
                   ((c.n_users, c.algorithm, c.episodes, PAPER_CONVERGENCE.get(c.n_users, ""),
                     c.converged_at, "" if c.converged_at_1000 is None else c.converged_at_1000,
                     _fmt(c.final_qa), _fmt(c.final_qb), _fmt(c.return_first10),
                     _fmt(c.return_last10), c.runs) for c in table))
    return paths


def _write_example(run: int, out: Path) -> list[Path]:
    from planner.paper import figures as plots_paper
    from planner.paper.experiments import trajectory_example
    from planner.timing import timeline

    ex = trajectory_example(run=run)
    users = ex.scenario.users
    rows = []
    for alg, order in ex.orders.items():
        done = {v.index: v for v in timeline(ex.problem, order)}
        step = {i: k for k, i in enumerate(order, 1)}
        for i, u in enumerate(users):
            v = done.get(i)
            rows.append((alg, step.get(i, ""), u.id, u.kind, *(f"{c:.3f}" for c in u.enu_m),
                         f"{u.data_mbit:.3f}", f"{ex.problem.service_s[i]:.3f}",
                         "" if v is None else f"{v.done_s:.3f}", f"{u.endurance_s:g}",
                         int(v is not None)))
    paths = [out / "fig8.csv", out / "fig8.png"]
    _write_csv(paths[0], ("algorithm", "step", "user", "kind", "x_m", "y_m", "z_m",
                          "data_mbit", "data_s", "done_s", "deadline_s", "served"), rows)
    _save_png(plots_paper.trajectory_figure(ex), paths[1])
    return paths


def _summary(figures: Sequence[int], store: ResultStore, budget: RunBudget) -> dict[str, Any]:
    """Claims vs measured: gains, distance to the optimum, convergence, solve times."""
    from dataclasses import asdict

    from planner.paper.experiments import (
        FIGURES,
        convergence_table,
        gains,
        optimality,
        paper_gain,
    )

    out: dict[str, Any] = {"budget": asdict(budget), "gains": [], "optimality": [],
                           "convergence": [], "solve_time_s": []}
    for num in figures:
        fig = FIGURES[num]
        if fig.kind == "sweep":
            for g in gains(fig, store, budget):
                out["gains"].append(asdict(g) | {"paper": paper_gain(num, g.learner,
                                                                     g.baseline)})
            out["optimality"] += [asdict(o) for o in optimality(fig, store, budget)]
        if num == 7 or (num == 6 and 7 not in figures):
            out["convergence"] += [asdict(c) for c in convergence_table(fig, store, budget)]
    seen = set()
    for num in figures:
        fig = FIGURES[num]
        for x, s in fig.points:
            for v in fig.variants:
                if (s.key, v.key) in seen:
                    continue
                seen.add((s.key, v.key))
                t = store.elapsed(s, v, budget.for_variant(v))
                if t.size:
                    out["solve_time_s"].append({"figure": num, "x": x, "setting": s.key,
                                                "variant": v.key, "runs": int(t.size),
                                                "mean": float(t.mean()), "max": float(t.max())})
    return out


# Shorter names of the curves for the terminal tables, which must fit 100 columns.
SHORT_LABELS: dict[str, str] = {
    "random": "random, skips late",
    "random-all": "random, flies to all",
    "q-learning-paper": "Q-learning, paper",
    "double-q-paper": "double Q, literal",
    "double-q": "double Q, ours",
    "exact": "exact optimum",
}
TERMINAL_WIDTH = 100


def range_text(values: Iterable[float], spec: str = ".1f", unit: str = " %") -> str:
    """'a to b' + unit for the smallest and largest of `values` as formatted by `spec`,
    or the one value when they read the same ("19.4 %", never "19.4 to 19.4 %")."""
    shown = sorted(float(v) for v in values)
    if not shown:
        raise ValueError("range_text needs at least one value")
    lo, hi = format(shown[0], spec), format(shown[-1], spec)
    return f"{lo}{unit}" if lo == hi else f"{lo} to {hi}{unit}"


@dataclass(frozen=True)
class _Table:
    """One table of the claims: Markdown titles and the terminal's ("\\n" splits a
    title over two lines), and the rows of each."""

    header: tuple[str, ...]
    short_header: tuple[str, ...]
    rows: Sequence[tuple[str, ...]]
    short_rows: Sequence[tuple[str, ...]]
    align: str


def _readings(summary: dict[str, Any]) -> list[str | _Table]:
    """The paper's gains of figs. 3-5 beside the literal double Q's against both readings
    of its random baseline and against its Q-learning, and what that says, in words."""
    from planner.paper.experiments import PAPER_GAINS

    up = {(g["figure"], g["baseline"]): g for g in summary["gains"]
          if g["learner"] == "double-q-paper"}
    figs = [n for n in sorted(PAPER_GAINS)
            if all((n, b) in up for b in ("random", "random-all", "q-learning-paper"))]
    if not figs:
        return []

    def cell(n: int, base: str, pm: str = " (+-{:.1f})") -> str:
        g = up[(n, base)]
        return (f"{100 * g['max_gain']:+.1f} %" + pm.format(100 * g["ci95"])
                + f" at {g['at_x']:g}")

    def row(pm: str) -> list[tuple[str, ...]]:
        return [(str(n), f"{100 * PAPER_GAINS[n]['random']:.1f} %",
                 cell(n, "random-all", pm), cell(n, "random", pm),
                 f"{100 * PAPER_GAINS[n]['q-learning-paper']:.1f} %",
                 cell(n, "q-learning-paper", pm)) for n in figs]

    table = _Table(
        ("fig.", "paper: over random", "over random flying to all (eq. (13))",
         "over random skipping late users", "paper: over Q-learning",
         "over Q-learning (paper)"),
        ("fig.", "paper:\nover random", "over random,\nflies to all", "over random,\nskips late",
         "paper: over\nQ-learning", "over\nQ-learning"),
        row(" (+-{:.1f})"), row(" \u00b1{:.1f}"), "rrrrrr")

    def best(base: str) -> str:
        return range_text((100 * up[(n, base)]["max_gain"] for n in figs), "+.1f")

    which = f"fig. {figs[0]}" if len(figs) == 1 else f"figs. {figs[0]}-{figs[-1]}"
    best_is = ("The literal double Q's largest gain is" if len(figs) == 1
               else "The literal double Q's largest gain in each figure is")
    paper_r = range_text(100 * PAPER_GAINS[n]["random"] for n in figs)
    paper_q = range_text(100 * PAPER_GAINS[n]["q-learning-paper"] for n in figs)
    return [
        "The paper does not say whether its random baseline skips users that can no "
        "longer finish in time or flies to every user (eq. (13) read literally), so its "
        "claimed gain over random is set beside both. Each measured cell gives the largest "
        "gain of double Q as the paper writes it (\"literal\") over that baseline among "
        "the figure's points, plus or minus the half-width of its 95 % confidence "
        "interval, and the x value where that gain occurs.",
        table,
        f"Over random, the paper claims {paper_r} ({which}). {best_is} "
        f"{best('random-all')} over the random order that flies to every user and "
        f"{best('random')} over the one that skips late users. Over Q-learning the paper "
        f"claims {paper_q}; {best_is[0].lower()}{best_is[1:]} {best('q-learning-paper')}.",
    ]


def _claims(summary: dict[str, Any]) -> list[str | _Table]:
    """The claims as paragraphs and tables (the two readings of the paper's random
    baseline, gains, distance to the optimum, convergence)."""
    from planner.paper.experiments import LABELS, PAPER_CONVERGENCE

    out = _readings(summary)
    gains = summary["gains"]

    def gain_row(g: dict[str, Any], names: dict[str, str],
                 pm: str = " (+-{:.1f})") -> tuple[str, ...]:
        paper = "" if g["paper"] is None else f"{100 * g['paper']:.1f} %"
        return (str(g["figure"]), names[g["learner"]], names[g["baseline"]], paper,
                f"{100 * g['max_gain']:+.1f} %" + pm.format(100 * g["ci95"]), f"{g['at_x']:g}",
                f"{100 * g['min_gain']:+.1f} %", f"{g['min_at_x']:g}", str(g["runs"]))

    out.append(_Table(
        ("fig.", "double Q", "over", "paper: up to", "measured: up to (95 % CI)", "at x",
         "measured: down to", "at x", "paired runs"),
        ("fig.", "double Q", "over", "paper:\nup to", "measured\nup to (95 % CI)", "at x",
         "measured\ndown to", "at x", "runs"),
        [gain_row(g, LABELS) for g in gains],
        [gain_row(g, SHORT_LABELS, " \u00b1{:.1f}") for g in gains],
        "rllrrrrrr"))

    def opt_row(o: dict[str, Any], names: dict[str, str]) -> tuple[str, ...]:
        return (str(o["figure"]), names[o["algorithm"]], f"{100 * o['worst_ratio']:.1f} %",
                f"{o['worst_x']:g}", f"{100 * o['mean_ratio']:.1f} %", str(o["runs"]),
                str(o["exceed"]))

    opt = summary["optimality"]
    out.append(_Table(
        ("fig.", "algorithm", "mean / exact, worst point", "at x", "average over points",
         "paired runs", "runs above exact"),
        ("fig.", "algorithm", "mean / exact,\nworst point", "at x", "average over\npoints",
         "paired\nruns", "runs above\nexact"),
        [opt_row(o, LABELS) for o in opt], [opt_row(o, SHORT_LABELS) for o in opt],
        "rlrrrrr"))
    if summary["convergence"]:
        def conv_row(c: dict[str, Any], names: dict[str, str]) -> tuple[str, ...]:
            short = "" if c["converged_at_1000"] is None else str(c["converged_at_1000"])
            return (str(c["n_users"]), names[c["algorithm"]],
                    str(PAPER_CONVERGENCE.get(c["n_users"], "")),
                    f"{c['converged_at']} (of {c['episodes']})", short,
                    f"{c['final_qa']:.2f} / {c['final_qb']:.2f}",
                    f"{c['return_first10']:.2f} / {c['return_last10']:.2f}", str(c["runs"]))

        conv = summary["convergence"]
        out.append(_Table(
            ("U", "algorithm", "paper", "Q converged at (of horizon)", "Q, first 1000 only",
             "final Q^A / Q^B", "training satisfied, first / last 10 %", "runs"),
            ("U", "algorithm", "paper", "Q converged at\n(of horizon)", "within the\nfirst 1000",
             "final\nQ^A / Q^B", "training satisfied\nfirst / last 10 %", "runs"),
            [conv_row(c, LABELS) for c in conv], [conv_row(c, SHORT_LABELS) for c in conv],
            "rlrrrrrr"))
    return out


def claims_markdown(summary: dict[str, Any]) -> str:
    """The summary as Markdown: paragraphs and pipe tables (claims.md)."""
    lines: list[str] = []
    for block in _claims(summary):
        if isinstance(block, str):
            lines += [block, ""]
            continue
        lines += ["| " + " | ".join(block.header) + " |",
                  "|" + "---|" * len(block.header)]
        lines += ["| " + " | ".join(r) + " |" for r in block.rows]
        lines.append("")
    return "\n".join(lines[:-1]) + "\n" if lines else "\n"


def claims_text(summary: dict[str, Any], width: int = TERMINAL_WIDTH) -> str:
    """The summary for the terminal: paragraphs wrapped at `width` columns and aligned
    plain tables with the short curve names (they fit 100 columns)."""
    import textwrap

    from planner.cli.common import text_table
    from planner.paper.experiments import LABELS

    def wrap(text: str) -> list[str]:
        # a number keeps its unit on its line: "+1.5 %", never "+1.5" and "%"
        return [x.replace("\u00a0", " ")
                for x in textwrap.wrap(text.replace(" %", "\u00a0%"), width)]

    lines: list[str] = []
    for block in _claims(summary):
        if isinstance(block, str):
            lines += [*wrap(block), ""]
            continue
        lines += [*text_table(block.short_header, block.short_rows, block.align), ""]
    key = "; ".join(f"{short} = {LABELS[k]}" for k, short in SHORT_LABELS.items()
                    if short != LABELS[k])
    lines += wrap(f"Names in the tables: {key}. Runs: the runs both curves of a comparison "
                  "ran (paired).")
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------- main


def _run(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    from planner.paper.experiments import FIGURES, ResultStore, RunBudget, plan_tasks, required

    t0 = time.perf_counter()
    budget = RunBudget(args.runs, args.runs_exact, args.runs_ours)
    out: Path = args.output
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:  # an output problem, not bad input: exit 1 like every write
        raise OutputError(f"{out}: cannot use it as the output directory: "
                          f"{exc.strerror or exc}") from None
    fingerprint = code_fingerprint()
    cache_path = out / CACHE_NAME
    chunks, stale, bad = load_cache(cache_path, fingerprint)
    store = ResultStore(chunks)
    _warn_bad_lines(bad, cache_path)  # even with -q: the cache is damaged
    if not args.quiet and stale:
        print(f"cache: ignored {stale} records of other code versions", file=sys.stderr)
    need = required([n for n in args.figures if FIGURES[n].kind != "trajectory"], budget)
    tasks = plan_tasks(need, store)
    cached_runs = sum(need.values()) - sum(t.n_runs for t in tasks)
    jobs: int = args.jobs or os.cpu_count() or 1
    if args.scheduler is None:
        new_runs = run_tasks(tasks, store, cache_path, fingerprint, jobs, args.quiet)
        where = f"{jobs} job(s)"
        engine: dict[str, Any] = {"jobs": jobs}
    else:
        client, where = _connect(args.scheduler, fingerprint, args.quiet)
        try:
            n_threads = sum(client.nthreads().values())
            new_runs = run_tasks(tasks, store, cache_path, fingerprint, jobs, args.quiet,
                                 client)
        finally:
            client.close()
        engine = {"jobs": None, "scheduler": args.scheduler, "cluster_threads": n_threads}
    t_runs = time.perf_counter() - t0

    written: list[Path] = []
    for num in args.figures:
        kind = FIGURES[num].kind
        if kind == "sweep":
            written += _write_sweep(num, store, budget, out)
        elif kind == "convergence":
            written += _write_convergence(num, store, budget, out)
        else:
            written += _write_example(args.example_run, out)
    summary = _summary(args.figures, store, budget)
    summary |= {"figures": list(args.figures), **engine, "new_runs": new_runs,
                "cached_runs": cached_runs, "compute_wall_s": round(t_runs, 3),
                "total_wall_s": round(time.perf_counter() - t0, 3), "code": fingerprint}
    with atomic_write(out / "summary.json") as fh:
        json.dump(summary, fh, indent=1)
        fh.write("\n")
    md = claims_markdown(summary)
    with atomic_write(out / "claims.md") as fh:
        fh.write(md)
    written += [out / "summary.json", out / "claims.md"]
    print(f"computed {new_runs} new runs ({cached_runs} cached) in {t_runs:.1f} s "
          f"{'with' if args.scheduler is None else 'on'} {where}")
    exceed = sum(o["exceed"] for o in summary["optimality"])
    if exceed:
        print(f"warning: {exceed} runs beat the exact optimum: a solver bug", file=sys.stderr)
    if not args.quiet:
        print(claims_text(summary), end="")
        print("wrote " + ", ".join(str(p) for p in written))
    return EXIT_OK


def main(argv: list[str] | None = None) -> int:
    """Console entry point of reproduce-paper."""
    parser = _parser()
    args = parser.parse_args(argv)
    return run_guarded(lambda: _run(args, parser))


if __name__ == "__main__":
    sys.exit(main())


__all__ = ["claims_markdown", "claims_text", "code_fingerprint", "evaluate_fingerprinted",
           "load_cache", "main", "process_fingerprint", "range_text", "run_tasks"]
