"""Shared plumbing of the console scripts: exit codes, progress bars, error reporting.

The commands write their files with `planner.files` (re-exported here): a failure to
write is an `OutputError` naming the target, which they report with exit code 1; exit
code 2 is for bad input.
"""

from __future__ import annotations

import argparse
import math
import os
import signal
import sys
import threading
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, NoReturn

from planner.errors import OutputError, OverwriteError, PlannerError
from planner.files import PathLike, atomic_write, atomic_write_files

if TYPE_CHECKING:
    from tqdm import tqdm

__all__ = [
    "EXIT_BAD_INPUT",
    "EXIT_FAIL",
    "EXIT_INTERRUPTED",
    "EXIT_OK",
    "OutputError",
    "PathLike",
    "add_wind_arguments",
    "atomic_write",
    "atomic_write_files",
    "percent_progress",
    "positive_number",
    "refuse_overwriting",
    "run_guarded",
    "scenario_in_wind",
    "scheduler_address",
    "stderr_bar",
    "text_table",
    "whole_number",
    "wind_with_overrides",
]

EXIT_OK = 0
EXIT_FAIL = 1
EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130  # 128 + SIGINT, what a shell reports for a command killed by Ctrl-C
EXIT_TERMINATED = 143  # 128 + SIGTERM


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread as Ctrl-C is, so that it unwinds the same way:
    pools terminated and joined, temporary files removed, caches kept."""


def _raise_terminated(signum: int, frame: object) -> None:
    raise Terminated


def text_table(header: Sequence[str], rows: Sequence[Sequence[str]], align: str,
               gap: int = 2) -> list[str]:
    """A plain table for the terminal, as lines without trailing spaces.

    Each column is as wide as its widest cell and `gap` spaces from the next; `align`
    has one letter per column, "l" (text) or "r" (numbers). A header title may hold
    "\n": its lines stack, the last one on the row just above the data, so that a
    narrow column can carry a long title ("planned\narrival").
    Raises ValueError when a row or `align` does not have one entry per column.
    """
    n = len(header)
    if len(align) != n or any(len(r) != n for r in rows) or set(align) - {"l", "r"}:
        raise ValueError(f"a table of {n} columns needs {n} cells per row and {n} "
                         f"alignments (l or r), got {align!r}")
    titles = [h.split("\n") for h in header]
    depth = max((len(t) for t in titles), default=0)
    titles = [[""] * (depth - len(t)) + t for t in titles]
    widths = [max([len(x) for x in t] + [len(r[k]) for r in rows])
              for k, t in enumerate(titles)]

    def line(cells: Sequence[str]) -> str:
        out = [c.ljust(w) if a == "l" else c.rjust(w)
               for c, w, a in zip(cells, widths, align, strict=True)]
        return (" " * gap).join(out).rstrip()

    return [line([t[k] for t in titles]) for k in range(depth)] + [line(r) for r in rows]


def stderr_bar(**options: Any) -> tqdm[NoReturn]:
    """A tqdm progress bar on stderr that goes when closed; `options` are tqdm's.

    Disabled when stderr is not a terminal (unless `disable` says otherwise). A
    terminal that reports no size (a pseudo-terminal nobody sized, as under `script`)
    is taken as 80 x 24: tqdm would otherwise draw nothing there.
    """
    from tqdm import tqdm

    options.setdefault("disable", None)
    try:
        size = os.get_terminal_size(sys.stderr.fileno())
    except (OSError, ValueError):  # not a terminal, or no file descriptor
        size = os.terminal_size((0, 0))
    if size.columns > 0 and size.lines > 0:
        options.setdefault("dynamic_ncols", True)
    else:
        options.setdefault("ncols", 80)
        options.setdefault("nrows", 24)
    options.setdefault("leave", False)
    return tqdm(file=sys.stderr, **options)


def percent_progress(bar: tqdm[NoReturn]) -> Callable[[float], None]:
    """A progress callback (share done, 0..1) that moves `bar`, of total 100, to that %."""

    def progress(share: float) -> None:
        bar.update(round(100 * share) - bar.n)

    return progress


def whole_number(low: int = 1, high: int | None = None) -> Callable[[str], int]:
    """argparse type: an integer in low..high (no upper bound when None)."""
    def parse(text: str) -> int:
        bounds = f">= {low}" if high is None else f"in {low}..{high}"
        try:
            n = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"expected a whole number {bounds}, got {text!r}") from None
        if n < low or (high is not None and n > high):
            raise argparse.ArgumentTypeError(f"expected a whole number {bounds}, got {n}")
        return n

    return parse


def positive_number(text: str) -> float:
    """argparse type: a finite number > 0 (NaN and infinity are refused)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"expected a finite number > 0, got {text!r}")
    return value


def scheduler_address(text: str) -> str:
    """argparse type of --scheduler: a Dask scheduler's address (tcp://host:port)."""
    from planner.engine import check_address

    try:
        return check_address(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _same_file(a: Path, b: Path) -> bool:
    """Whether two paths name one file: the same after resolving links, or (both existing)
    the same inode (a hard link)."""
    if a.resolve() == b.resolve():
        return True
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False


def refuse_overwriting(outputs: Mapping[str, Path | None],
                       inputs: Mapping[str, Path | None]) -> None:
    """Raise OverwriteError when an output would replace an input or another output, and
    OutputError (as the write itself would, exit 1) when an output is a folder.

    `outputs` and `inputs` map what the user would recognise (``-o``, ``the plan's summary``)
    to a path; None entries are ignored. Checked before any work (a plan's solve, a SITL
    flight), so nothing is written and no time is lost.
    """
    outs = [(k, Path(v)) for k, v in outputs.items() if v is not None]
    ins = [(k, Path(v)) for k, v in inputs.items() if v is not None]
    for _, path in outs:
        if path.is_dir():
            raise OutputError(f"{path}: cannot write: Is a directory")
    for i, (name, path) in enumerate(outs):
        for other, src in ins:
            if _same_file(path, src):
                raise OverwriteError(f"{name} {path} would overwrite {other} {src}; write the "
                                     "output elsewhere")
        for other, dst in outs[:i]:
            if _same_file(path, dst):
                raise OverwriteError(f"{name} {path} and {other} {dst} are the same file; "
                                     "give them different names")


def connection_argument(text: str) -> str:
    """argparse type of every ``--connect``: a connection string `parse_connection` accepts.

    One check for every command, so that no command hands pymavlink a file (which it would
    replay as a log, or run as a program) or a transport the project does not document.
    Imported on use (it loads pymavlink), so that --help stays instant.
    """
    from planner.mavlink.link import parse_connection

    try:
        parse_connection(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text


def wind_argument(text: str) -> tuple[float, float]:
    """argparse type of --wind: SPEED[@FROM_DEG] -> (speed m/s, from deg)."""
    from planner.wind import parse_wind

    try:
        w = parse_wind(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return (w.speed_m_s, w.from_deg)


def gusts_argument(text: str) -> float:
    """argparse type of --gusts: the gusts' standard deviation, m/s."""
    from planner.wind import TURBULENCE_MAX_M_S

    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected m/s, got {text!r}") from None
    if not 0.0 <= value <= TURBULENCE_MAX_M_S:  # NaN fails too
        raise argparse.ArgumentTypeError(
            f"must be within [0, {TURBULENCE_MAX_M_S:g}] m/s, got {text}")
    return value


def add_wind_arguments(parser: argparse.ArgumentParser | argparse._ArgumentGroup) -> None:
    """--wind and --gusts, the same on every command that plans or flies."""
    parser.add_argument(
        "--wind", type=wind_argument, metavar="SPEED[@FROM_DEG]",
        help="the mission's steady wind (overrides users.yaml wind:): m/s at wind.height_m "
        "(60 m) and above, weaker below, and the direction it blows from in degrees "
        "clockwise from north, e.g. 6@90 for 6 m/s from the east; 0 for calm air")
    parser.add_argument(
        "--gusts", type=gusts_argument, metavar="M_S",
        help="standard deviation of the gusts on top of it, m/s (overrides "
        "wind.turbulence_m_s; SITL's SIM_WIND_TURB)")


def wind_with_overrides(wind: Any, args: argparse.Namespace) -> Any:
    """`wind` (a planner.wind.Wind) with --wind / --gusts applied, each overriding its part."""
    import dataclasses

    if getattr(args, "wind", None) is not None:
        wind = dataclasses.replace(wind, speed_m_s=args.wind[0], from_deg=args.wind[1])
    if getattr(args, "gusts", None) is not None:
        wind = dataclasses.replace(wind, turbulence_m_s=args.gusts)
    return wind


def scenario_in_wind(scenario: Any, args: argparse.Namespace) -> Any:
    """`scenario` with --wind / --gusts applied to its wind: (`wind_with_overrides`)."""
    import dataclasses

    wind = wind_with_overrides(scenario.wind, args)
    return scenario if wind == scenario.wind else dataclasses.replace(scenario, wind=wind)


def run_guarded(body: Callable[[], int], *, bad_input: tuple[type[BaseException], ...] = ()) -> int:
    """Run a command body; turn PlannerError into a message on stderr and an exit code.

    Errors of the `bad_input` types exit with 2, and an OverwriteError too; any other
    PlannerError with 1 (an OutputError too: a file that cannot be written is not bad
    input). Ctrl-C prints "interrupted" (and the notes the interrupted work added, e.g.
    what a vehicle holds after an interrupted upload) and exits with 130; SIGTERM unwinds
    the same way (`Terminated`), prints "terminated" and exits with 143.
    """
    for stream in (sys.stdout, sys.stderr):
        # a file name the terminal's encoding cannot show is escaped, not a traceback
        # after the work is done (PYTHONIOENCODING=ascii, a C locale)
        if hasattr(stream, "reconfigure"):
            stream.reconfigure(errors="backslashreplace")
    main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _raise_terminated) if main else None
    try:
        return body()
    except KeyboardInterrupt as exc:
        terminated = isinstance(exc, Terminated)
        print("terminated" if terminated else "interrupted", file=sys.stderr)
        for note in getattr(exc, "__notes__", ()):
            print(f"note: {note}", file=sys.stderr)
        return EXIT_TERMINATED if terminated else EXIT_INTERRUPTED
    except PlannerError as exc:
        print(f"error: {exc}", file=sys.stderr)
        for note in getattr(exc, "__notes__", ()):
            print(f"note: {note}", file=sys.stderr)
        return EXIT_BAD_INPUT if isinstance(exc, (*bad_input, OverwriteError)) else EXIT_FAIL
    except OSError as exc:  # a file we were told to read
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"error: {where}{exc.strerror or exc}", file=sys.stderr)
        return EXIT_FAIL
    finally:
        if main:
            signal.signal(signal.SIGTERM, previous)
