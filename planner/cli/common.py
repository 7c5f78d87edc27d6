"""Shared plumbing of the console scripts: exit codes, progress bars, error reporting.

The commands write their files with `planner.files` (re-exported here): a failure to
write is an `OutputError` naming the target, which they report with exit code 1; exit
code 2 is for bad input.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, NoReturn

from planner.errors import OutputError, PlannerError
from planner.files import PathLike, atomic_write, atomic_write_files

if TYPE_CHECKING:
    from tqdm import tqdm

__all__ = ["EXIT_BAD_INPUT", "EXIT_FAIL", "EXIT_INTERRUPTED", "EXIT_OK", "OutputError",
           "PathLike", "atomic_write", "atomic_write_files", "percent_progress", "run_guarded",
           "scheduler_address", "stderr_bar"]

EXIT_OK = 0
EXIT_FAIL = 1
EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130  # 128 + SIGINT, what a shell reports for a command killed by Ctrl-C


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


def scheduler_address(text: str) -> str:
    """argparse type of --scheduler: a Dask scheduler's address (tcp://host:port)."""
    from planner.engine import check_address

    try:
        return check_address(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def run_guarded(body: Callable[[], int], *, bad_input: tuple[type[BaseException], ...] = ()) -> int:
    """Run a command body; turn PlannerError into a message on stderr and an exit code.

    Errors of the `bad_input` types exit with 2, any other PlannerError with 1 (an
    OutputError too: a file that cannot be written is not bad input); Ctrl-C prints
    "interrupted" and exits with 130.
    """
    try:
        return body()
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except PlannerError as exc:
        print(f"error: {exc}", file=sys.stderr)
        for note in getattr(exc, "__notes__", ()):
            print(f"note: {note}", file=sys.stderr)
        return EXIT_BAD_INPUT if isinstance(exc, bad_input) else EXIT_FAIL
    except OSError as exc:  # a file we were told to read
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"error: {where}{exc.strerror or exc}", file=sys.stderr)
        return EXIT_FAIL
