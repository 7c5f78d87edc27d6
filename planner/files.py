"""Atomic file writes: every output of the planner goes through here.

`atomic_write` (one file) and `atomic_write_files` (files that belong together, such as
a plan and its summary, or a report's HTML and JSON): the text goes to a temporary file
beside the target, which is renamed onto it only when complete, so a failure never
leaves a half-written file. A failure to write is an `OutputError` naming the target
(never the temporary file). A low module: the file formats and reports use it, and the
commands report its errors.
"""

from __future__ import annotations

import contextlib
import errno
import os
import re
import shutil
import tempfile
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import IO

from planner.errors import OutputError

PathLike = str | os.PathLike[str]

# The errors of a write the disk refuses (full, over quota, past a file size cap,
# read-only): an OutputError naming the file, not a bare "No space left on device".
WRITE_REFUSED_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EFBIG, errno.EROFS})


# what Python makes of a file name's bytes that are not UTF-8 (0xff -> "\udcff")
_UNDECODED = re.compile("[\udc80-\udcff]")


def _utf8(text: str) -> bytes:
    """`text` as UTF-8; the undecodable bytes of a file name in it (a name that is not
    UTF-8) are written as \\xNN, the byte they were, not a UnicodeEncodeError."""
    try:
        return text.encode("utf-8")
    except UnicodeEncodeError:
        shown = _UNDECODED.sub(lambda m: f"\\x{ord(m.group()) - 0xDC00:02x}", text)
        return shown.encode("utf-8", "backslashreplace")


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


def atomic_copy(source: PathLike, path: PathLike) -> None:
    """Copy the file `source` to `path` through `atomic_write`: `path` is then the whole
    copy, or as it was (a flight's log kept under the name the user gave). `source` is
    opened first, so a missing one raises its own OSError and touches nothing."""
    with open(source, "rb") as src, atomic_write(path, "wb") as out:
        shutil.copyfileobj(src, out)


@contextlib.contextmanager
def parent_folders(*paths: PathLike) -> Iterator[None]:
    """Create the missing parent folders of `paths` for the body (a log written while a
    flight runs); when the body fails (an exception, Ctrl-C included) remove those it
    created that are still empty, so an aborted run leaves no folder behind. An OSError
    creating one is an OutputError naming its path."""
    made: list[Path] = []
    try:
        for path in paths:
            parent = Path(path).parent
            for folder in [p for p in (*reversed(parent.parents), parent) if not p.exists()]:
                try:
                    folder.mkdir(exist_ok=True)
                except OSError as exc:
                    raise _cannot_write(Path(path), exc) from exc
                made.append(folder)
        yield
    except BaseException:
        for folder in reversed(made):
            with contextlib.suppress(OSError):  # not empty now: it holds something kept
                folder.rmdir()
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


@contextlib.contextmanager
def _locked(directories: Sequence[Path]) -> Iterator[None]:
    """Hold an exclusive lock on each directory (flock on the directory itself, so no lock
    file is left behind), in one order, so that two writers of the same files take turns.
    Where flock does not exist (Windows), no lock."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not on POSIX
        yield
        return
    fds: list[int] = []
    try:
        for d in sorted({str(d.resolve()) for d in directories}):
            fd = os.open(d, os.O_RDONLY)
            fds.append(fd)
            fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        for fd in fds:
            os.close(fd)  # closing releases the lock


def atomic_write_files(files: Sequence[tuple[PathLike, str | bytes]],
                       remove: Sequence[PathLike] = ()) -> None:
    """Write texts (str, as UTF-8) or bytes to files that belong together: all of them
    are replaced, or none; the files in `remove` (that no longer belong, such as an old
    sidecar) go in the same step.

    Every text goes to a temporary file beside its target first; a failure there leaves
    all the targets untouched. Then, under a lock on their directories (two writers of
    the same files never mix their sets), the temporary files are renamed onto the
    targets one by one, each old file kept under a second name until the end: when a
    rename fails (or Ctrl-C comes), the targets already replaced get their old files back
    (a target that did not exist is removed, a removed file comes back). Raises
    OutputError naming the target that failed.
    """
    targets = [Path(p) for p, _ in files]
    gone = [Path(p) for p in remove if os.path.lexists(p)]
    temps: list[str] = []
    olds: list[tuple[Path, str, str | None]] = []  # (target, its temporary, its old file)
    removed: list[tuple[Path, str]] = []  # (removed file, its old copy)
    stranded: set[str] = set()  # old files that could not be put back: kept for the user
    try:
        for target, (_, text) in zip(targets, files, strict=True):
            fd, tmp = _new_temp(target)
            temps.append(tmp)
            try:
                data = _utf8(text) if isinstance(text, str) else text
                with os.fdopen(fd, "wb") as fh:
                    fh.write(data)
                    _seal(fh, tmp)
            except OSError as exc:
                raise _cannot_write(target, exc) from exc
        with _locked([t.parent for t in targets + gone]):
            for target, tmp in zip(targets, temps, strict=True):
                olds.append((target, tmp, _keep_old(target, tmp)))
                try:
                    os.replace(tmp, target)
                except OSError as exc:
                    raise _cannot_write(target, exc) from exc
            for path in gone:
                old = _keep_old(path, str(path.parent / f".{path.name}.removed"))
                if old is None:
                    continue
                removed.append((path, old))
                try:
                    path.unlink()
                except OSError as exc:
                    raise OutputError(f"{path}: cannot remove it: "
                                      f"{exc.strerror or exc}") from exc
    except BaseException as exc:
        for path, old in reversed(removed):
            if not os.path.lexists(path):
                try:
                    os.replace(old, path)
                except OSError:
                    stranded.add(old)
                    exc.add_note(f"{path}: could not put it back; it is in {old}")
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
        for _, old in removed:
            if old not in stranded:
                _discard(old)
