"""Where independent pieces of work run: here, in local processes, or on a Dask cluster.

`map_unordered(fn, items, jobs=..., scheduler=...)` evaluates `fn` on every item and yields
the results as they finish (not in item order). Callers hand it deterministic pieces
(a chunk of seeded runs, one seeded flight) and key the results themselves, so where a
piece ran never changes what it returns.

- `scheduler=None, jobs=1`: in this process, in item order.
- `scheduler=None, jobs>1`: a pool of `jobs` spawned processes (spawn, not fork: the
  caller may hold threads, e.g. a progress bar, and numba state).
- `scheduler="tcp://host:port"`: the tasks of an existing Dask distributed cluster
  (`dask scheduler` / `dask worker`, PyPI `distributed`, the `cluster` extra). The
  scheduler re-runs a task whose worker dies, so a lost worker costs its piece only.
  Workers need the same `planner` installed; `fn` and the items are pickled to them.

Ctrl-C (KeyboardInterrupt in the caller) drops the running pieces: the local pool is
terminated, the cluster's futures are cancelled.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from typing import Any, TypeVar

from planner.errors import PlannerError

T = TypeVar("T")
R = TypeVar("R")

__all__ = ["ClusterError", "connect", "map_unordered"]

# How long to wait for a scheduler to answer before saying it is not there.
CONNECT_TIMEOUT_S = 10.0


class ClusterError(PlannerError):
    """The Dask scheduler cannot be reached, or `distributed` is not installed."""


def connect(scheduler: str, timeout_s: float = CONNECT_TIMEOUT_S) -> Any:
    """A `distributed.Client` of the scheduler at `scheduler`, or a ClusterError saying why."""
    try:
        from distributed import Client
    except ImportError:
        raise ClusterError(
            f"--scheduler {scheduler}: Dask's 'distributed' package is not installed; "
            "install it with: pip install 'uav-mission-planner[cluster]'") from None
    try:
        return Client(scheduler, timeout=timeout_s, set_as_default=False)
    except (OSError, TimeoutError, ValueError) as exc:
        raise ClusterError(f"--scheduler {scheduler}: no Dask scheduler answers there "
                           f"within {timeout_s:g} s ({exc})") from None


def _ignore_sigint() -> None:
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C


def _local(fn: Callable[[T], R], items: Sequence[T], jobs: int) -> Iterator[R]:
    import multiprocessing

    pool = multiprocessing.get_context("spawn").Pool(min(jobs, len(items)),
                                                     initializer=_ignore_sigint)
    try:
        yield from pool.imap_unordered(fn, items, chunksize=1)
        pool.close()
    except BaseException:
        pool.terminate()  # Ctrl-C or a failed piece: drop the running ones
        raise
    finally:
        pool.join()


def _dask(fn: Callable[[T], R], items: Sequence[T], scheduler: str,
          client: Any | None) -> Iterator[R]:
    from distributed import as_completed

    own = client is None
    if client is None:
        client = connect(scheduler)
    # Earlier items first (callers put their longest pieces first); pure=False: every
    # piece is its own task, even if two are equal
    futures = [client.submit(fn, item, pure=False, priority=len(items) - i)
               for i, item in enumerate(items)]
    try:
        for future in as_completed(futures, loop=client.loop):
            yield future.result()
    finally:
        client.cancel([f for f in futures if not f.done()])
        if own:
            client.close()


def map_unordered(fn: Callable[[T], R], items: Sequence[T], *, jobs: int = 1,
                  scheduler: str | None = None, client: Any | None = None) -> Iterator[R]:
    """fn(item) for every item, yielded as each finishes (see the module docstring).

    `fn` must be importable by name (a module-level function) when it runs elsewhere.
    `client`, an open `distributed.Client`, is used instead of connecting to `scheduler`.
    """
    if not items:
        return iter(())
    if scheduler is not None or client is not None:
        return _dask(fn, items, scheduler or "", client)
    if jobs <= 1:
        return (fn(item) for item in items)
    return _local(fn, items, jobs)
