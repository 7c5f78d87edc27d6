"""Shared plumbing of the console scripts: atomic writes and error reporting.

Every file a command writes goes through `atomic_write` (one file) or
`atomic_write_files` (files that belong together, such as a plan and its summary): the
text goes to a temporary file beside the target, which is renamed onto it only when
complete, so a failure never leaves a half-written file. A failure to write is an
`OutputError` naming the target (never the temporary file), which the commands report
with exit code 1: exit code 2 is for bad input.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import sys
import tempfile
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import IO, Any

from planner.errors import PlannerError

EXIT_OK = 0
EXIT_FAIL = 1
EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130  # 128 + SIGINT, what a shell reports for a command killed by Ctrl-C

PathLike = str | os.PathLike[str]


class OutputError(PlannerError):
    """An output file cannot be written (disk full, a directory in the way, no permission).

    The message names the file the user asked for, not the temporary file beside it.
    """


def _cannot_write(target: Path, exc: OSError) -> OutputError:
    return OutputError(f"{target}: cannot write: {exc.strerror or exc}")


def _new_temp(target: Path) -> tuple[int, str]:
    """Create a temporary file beside `target` (and the missing parent directories)."""
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        return tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    except OSError as exc:
        raise _cannot_write(target, exc) from exc


def _seal(fh: IO, tmp: str) -> None:
    """Flush `fh` to the disk and give `tmp` the mode a plain open() would (mkstemp: 0600)."""
    fh.flush()
    os.fsync(fh.fileno())
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)


def _discard(path: str) -> None:
    with contextlib.suppress(FileNotFoundError):
        os.unlink(path)


@contextlib.contextmanager
def atomic_write(path: PathLike, mode: str = "w") -> Iterator[IO]:
    """Open a temporary file beside `path`; rename it onto `path` only on success.

    A failure (exception) removes the temporary file, so `path` is never half written.
    An OSError on the way (the body's writes included: disk full, file too large, a
    directory at `path`) is raised as OutputError naming `path`.
    """
    target = Path(path)
    fd, tmp = _new_temp(target)
    try:
        with os.fdopen(fd, mode) as fh:
            yield fh
            _seal(fh, tmp)
        os.replace(tmp, target)
    except OSError as exc:
        _discard(tmp)
        raise _cannot_write(target, exc) from exc
    except BaseException:
        _discard(tmp)
        raise


def _keep_old(target: Path, tmp: str) -> str | None:
    """A second name for the file at `target` before it is replaced (None: no such file)."""
    if not target.is_file() and not target.is_symlink():
        return None  # nothing to keep (a directory there makes the rename fail anyway)
    backup = tmp + ".old"
    try:
        try:
            os.link(target, backup, follow_symlinks=False)  # no copy, same file
        except OSError:  # a file system without hard links
            shutil.copy2(target, backup, follow_symlinks=False)
    except OSError as exc:
        _discard(backup)
        raise OutputError(f"{target}: cannot keep the old file while replacing it: "
                          f"{exc.strerror or exc}") from exc
    return backup


def atomic_write_files(files: Sequence[tuple[PathLike, str | bytes]]) -> None:
    """Write texts (str, as UTF-8) or bytes to files that belong together: all of them
    are replaced, or none.

    Every text goes to a temporary file beside its target first; a failure there leaves
    all the targets untouched. Then the temporary files are renamed onto the targets one
    by one, each old file kept under a second name until the end: when a rename fails
    (or Ctrl-C comes), the targets already replaced get their old files back (a target
    that did not exist is removed). Raises OutputError naming the target that failed.
    """
    targets = [Path(p) for p, _ in files]
    temps: list[str] = []
    olds: list[tuple[Path, str, str | None]] = []  # (target, its temporary, its old file)
    stranded: set[str] = set()  # old files that could not be put back: kept for the user
    try:
        for target, (_, text) in zip(targets, files, strict=True):
            fd, tmp = _new_temp(target)
            temps.append(tmp)
            try:
                data = text.encode("utf-8") if isinstance(text, str) else text
                with os.fdopen(fd, "wb") as fh:
                    fh.write(data)
                    _seal(fh, tmp)
            except OSError as exc:
                raise _cannot_write(target, exc) from exc
        for target, tmp in zip(targets, temps, strict=True):
            olds.append((target, tmp, _keep_old(target, tmp)))
            try:
                os.replace(tmp, target)
            except OSError as exc:
                raise _cannot_write(target, exc) from exc
    except BaseException as exc:
        for target, tmp, old in reversed(olds):
            if os.path.lexists(tmp):  # not renamed: the target is as it was
                continue
            try:
                if old is None:
                    target.unlink()
                else:
                    os.replace(old, target)
            except OSError as undo:
                if old is not None:
                    stranded.add(old)
                exc.add_note(f"{target}: could not put the old file back ({undo.strerror}); "
                             f"it is in {old}" if old else f"{target}: could not remove it")
        raise
    finally:
        for tmp in temps:
            _discard(tmp)
        for _, _, old in olds:
            if old is not None and old not in stranded:
                _discard(old)


def stderr_bar(**options: Any) -> Any:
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
