"""Keeps numba's cached kernels in step with every source they are compiled from.

numba's on-disk cache checks a kernel against its own file only (a hash of its
contents), not against the files of the compiled helpers it calls and inlines
(`env.turn_extra` into `tabular.learn`, ...): after a change to env.py alone, by an edit
in a checkout or by an upgrade, numba would go on loading kernels compiled from the old
env.py. So the package stamps the contents of all its sources beside numba's cache, and
when they differ from the stamp it deletes its kernels' cached copies there: the next
call compiles them again.
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterable, Sequence
from pathlib import Path
from types import ModuleType
from typing import Any

from planner.errors import OutputError
from planner.files import atomic_write

__all__ = ["STAMP_NAME", "cache_dirs", "clear_stale", "refresh", "sources_digest", "uncompiled"]

STAMP_NAME = "planner-solvers-sources.sha256"


def sources_digest(paths: Sequence[Path]) -> str:
    """SHA-256 over the names and contents of `paths` (in the order given)."""
    h = hashlib.sha256()
    for p in paths:
        h.update(p.name.encode())
        h.update(b"\0")
        h.update(p.read_bytes())
        h.update(b"\0")
    return h.hexdigest()


def _cache_file(kernel: object) -> Any:
    """numba's cache file of a cached kernel (its index and data; numba's own, not public
    API: the one place this package reaches into it), None for anything else."""
    return getattr(getattr(kernel, "_cache", None), "_cache_file", None)


def cache_dirs(modules: Iterable[ModuleType]) -> set[Path]:
    """The folders numba keeps the compiled kernels of `modules` in (beside the sources,
    or under NUMBA_CACHE_DIR); empty when this numba keeps them otherwise."""
    out: set[Path] = set()
    try:
        for module in modules:
            for value in vars(module).values():
                index = getattr(_cache_file(value), "_index_path", None)
                if isinstance(index, str):
                    out.add(Path(index).parent)
    except Exception:  # a numba whose cache is laid out otherwise: leave it to numba
        return set()
    return out


def uncompiled(kernels: Iterable[object]) -> int:
    """How many of `kernels` (numba functions with cache=True) have no valid compiled
    copy in numba's cache: the next call compiles them. 0 when it cannot tell (a numba
    whose cache is laid out otherwise)."""
    try:
        return sum(not _cache_file(k)._load_index() for k in kernels)
    except Exception:
        return 0


def refresh(modules: Sequence[ModuleType]) -> bool:
    """`clear_stale` for the kernels of `modules` (their files, numba's folders for them,
    their names); call it before any of their kernels is first called."""
    paths = [Path(str(m.__file__)) for m in modules]
    return clear_stale(paths, cache_dirs(modules), [m.__name__.rsplit(".", 1)[-1]
                                                    for m in modules])


def clear_stale(paths: Sequence[Path], folders: Iterable[Path],
                prefixes: Iterable[str]) -> bool:
    """In each of `folders` whose stamp differs from the contents of `paths` (or that has
    none): delete the cached kernels whose names start with one of `prefixes` (a module
    name and a dot: numba's index and data files, *.nbi and *.nbc), then write the stamp.
    True when it deleted or stamped anything. Never raises for a file it cannot read or
    write: the cache is then numba's alone, as without this."""
    try:
        digest = sources_digest(paths)
    except OSError:
        return False
    ours = tuple(f"{p}." for p in prefixes)
    done = False
    for folder in folders:
        stamp = folder / STAMP_NAME
        try:
            if stamp.is_file() and stamp.read_text() == digest:
                continue
            for f in folder.iterdir():
                if f.suffix in (".nbi", ".nbc") and f.name.startswith(ours):
                    f.unlink(missing_ok=True)
            with atomic_write(stamp) as fh:
                fh.write(digest)
            done = True
        except (OSError, OutputError):
            continue
    return done
