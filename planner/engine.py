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
  scheduler re-runs a task whose worker dies, so a lost worker costs its piece only; a
  piece that has killed `distributed.scheduler.allowed-failures` + 1 workers (3 + 1 by
  default) is given up, a ClusterError naming it. Workers need the same `planner`
  installed: `fn` and the items are pickled to them by reference (module and name), so
  `require_same(client, probe)` checks that first (a worker that cannot unpickle a task
  drops its connection, and the task would wait for ever on a cluster of such workers).

Ctrl-C (KeyboardInterrupt in the caller) drops the running pieces: the local pool is
terminated, the cluster's futures are cancelled. Close the returned generator (or
exhaust it) to release them when stopping early.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Collection, Generator, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol, TypeVar

from planner.errors import PlannerError

T = TypeVar("T")
R = TypeVar("R")

__all__ = ["ClusterError", "ClusterInfo", "check_address", "connect", "hash_files",
           "map_unordered", "require_same"]

# How long to wait for a scheduler to answer before saying it is not there.
CONNECT_TIMEOUT_S = 10.0
# How long to wait for the first worker of a cluster that has none yet.
WORKER_TIMEOUT_S = 60.0

# A Dask address: scheme://host:port (tcp, tls, ucx, ws, wss) or host:port (tcp).
_ADDRESS = re.compile(r"^(?:(?:tcp|tls|ucx|ws|wss)://)?(?:\[[0-9a-fA-F:.]+\]|[^\s/:\[\]]+)"
                      r":\d{1,5}$")
_INSTALL = "pip install 'uav-mission-planner[cluster]'"


class ClusterError(PlannerError):
    """The Dask scheduler cannot be reached, `distributed` is not installed, a worker
    cannot run our code (or runs other code), or a piece kept killing its workers."""


@dataclass(frozen=True)
class ClusterInfo:
    """The workers a check saw: their addresses and total threads (task slots)."""

    workers: tuple[str, ...]
    threads: int


def check_address(scheduler: str) -> str:
    """`scheduler` if it reads as a Dask address (tcp://host:port, host:port), else
    ValueError saying what one looks like."""
    if not _ADDRESS.match(scheduler.strip()):
        raise ValueError(f"{scheduler!r} is not a scheduler address; use tcp://HOST:PORT "
                         "(dask scheduler prints it, port 8786 by default)")
    port = int(scheduler.strip().rsplit(":", 1)[1])
    if not 1 <= port <= 65535:
        raise ValueError(f"{scheduler!r}: port {port} outside 1..65535")
    return scheduler.strip()


def connect(scheduler: str, timeout_s: float = CONNECT_TIMEOUT_S) -> Any:
    """A `distributed.Client` of the scheduler at `scheduler`, or a ClusterError saying why.

    distributed.client's own log records below CRITICAL are dropped from here on: when the
    scheduler goes away it logs tracebacks of its reconnection, and the ClusterError that
    the caller gets says what happened in one line.
    """
    try:
        check_address(scheduler)
    except ValueError as exc:
        raise ClusterError(f"--scheduler: {exc}") from None
    try:
        from distributed import Client
    except ImportError:
        raise ClusterError(
            f"--scheduler {scheduler}: Dask's 'distributed' package is not installed; "
            f"install it with: {_INSTALL}") from None
    _probe_tcp(scheduler, timeout_s)
    _probe_dask(scheduler, timeout_s)
    import logging

    logging.getLogger("distributed.client").setLevel(logging.CRITICAL)
    try:
        return Client(scheduler, timeout=timeout_s, set_as_default=False)
    except (OSError, TimeoutError, ValueError) as exc:
        raise ClusterError(f"--scheduler {scheduler}: no Dask scheduler answers there "
                           f"within {timeout_s:g} s ({exc})") from None


def _probe_dask(scheduler: str, timeout_s: float) -> None:
    """Dask's handshake with the address, without a Client: a service that is not a Dask
    scheduler (a web server, the dashboard's port) fails here cleanly, where a Client
    would fail in its own way and then spend seconds closing at garbage collection."""
    import asyncio

    from distributed.comm import connect as comm_connect

    async def shake() -> None:
        comm = await comm_connect(scheduler, timeout=timeout_s)
        await comm.close()

    port_hint = "is it the scheduler's port (8786 by default, not the dashboard's)?"
    try:  # the whole handshake in timeout_s (a peer may read it and never answer)
        asyncio.run(asyncio.wait_for(shake(), timeout_s))
    except TimeoutError:
        raise ClusterError(f"--scheduler {scheduler}: something accepts connections there "
                           f"but gives no Dask handshake within {timeout_s:g} s; "
                           f"{port_hint}") from None
    except OSError as exc:
        raise ClusterError(f"--scheduler {scheduler}: no Dask scheduler answers there "
                           f"within {timeout_s:g} s ({exc})") from None
    except Exception:  # garbage where a handshake should be (Dask may read it as a size)
        raise ClusterError(f"--scheduler {scheduler}: something answers there, but not a "
                           f"Dask scheduler: {_greeting(scheduler, timeout_s)}; "
                           f"{port_hint}") from None


def _greeting(scheduler: str, timeout_s: float) -> str:
    """What the peer at a tcp `scheduler` says first, in words for the error message: a
    server that greets (ssh, smtp) is named by its banner, not by how Dask choked on it."""
    import socket

    host, _, port = scheduler.removeprefix("tcp://").rpartition(":")
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=timeout_s) as s:
            s.settimeout(min(timeout_s, 1.0))
            first = s.recv(64)
    except (OSError, ValueError):
        first = b""
    text = first.split(b"\n")[0].decode("ascii", "replace").strip()
    if text and text.isprintable():
        return f"it greets with {text!r}"
    return "its reply is not Dask's protocol"


def _probe_tcp(scheduler: str, timeout_s: float) -> None:
    """A refused or unresolvable tcp address fails at once (distributed would retry until
    its timeout); anything that accepts a connection is left to the Client to judge."""
    import socket

    if "://" in scheduler and not scheduler.startswith("tcp://"):
        return
    host, _, port = scheduler.removeprefix("tcp://").rpartition(":")
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=timeout_s).close()
    except ConnectionRefusedError:
        raise ClusterError(f"--scheduler {scheduler}: connection refused: no Dask "
                           "scheduler listens there (start one with: dask scheduler)") from None
    except socket.gaierror as exc:
        raise ClusterError(f"--scheduler {scheduler}: unknown host {host!r} "
                           f"({exc.strerror})") from None
    except OSError as exc:  # a timeout, no route: say so now, with the reason
        raise ClusterError(f"--scheduler {scheduler}: no Dask scheduler answers there "
                           f"within {timeout_s:g} s ({exc.strerror or exc})") from None


class _Hash(Protocol):
    def update(self, data: bytes, /) -> None: ...


def hash_files(h: _Hash, root: Path, names: Iterable[str], *, pattern: str = "*.py",
               skip: Collection[str] = ()) -> None:
    """Feed `h` each file's path (relative to `root`) and bytes, in sorted order: the
    files `names` under `root`, a directory giving its files matching `pattern`
    (recursively) except those named in `skip`. What a code fingerprint (a `probe`
    of `require_same`) is made of."""
    for name in names:
        path = root / name
        files = sorted(p for p in path.rglob(pattern) if p.is_file()) if path.is_dir() \
            else [path]
        for f in files:
            if f.name not in skip:
                h.update(f.relative_to(root).as_posix().encode())
                h.update(f.read_bytes())


def _name(fn: Callable[..., Any]) -> str:
    return f"{getattr(fn, '__module__', '?')}.{getattr(fn, '__qualname__', repr(fn))}"


def require_same(client: Any, probe: Callable[[], object], expected: object = None,
                 what: str = "planner code fingerprint",
                 worker_timeout_s: float = WORKER_TIMEOUT_S) -> ClusterInfo:
    """Check that every connected worker can run `probe` and gets `expected` (by default
    the value `probe()` has here).

    `probe` is a module-level function of the code the tasks need (say, a hash of the
    sources that determine a result); running it on a worker proves the worker imports
    that code, and its value proves it is the same code. Waits up to `worker_timeout_s`
    for a first worker. Raises ClusterError naming each worker that fails or differs.
    Workers that join later are not checked here (callers that cache results should
    also check what the tasks return).
    """
    try:
        client.wait_for_workers(1, timeout=worker_timeout_s)
    except TimeoutError:
        raise ClusterError(f"the Dask scheduler at {client.scheduler.address} has no "
                           f"worker after {worker_timeout_s:g} s; start some with: "
                           f"dask worker {client.scheduler.address}") from None
    here = probe() if expected is None else expected
    found = client.run(probe, on_error="return")
    failed = {w: v for w, v in found.items() if isinstance(v, BaseException)}
    if failed:
        w, exc = sorted(failed.items())[0]
        more = f" (and {len(failed) - 1} more workers)" if len(failed) > 1 else ""
        raise ClusterError(
            f"Dask worker {w}{more} cannot run {_name(probe)}: {_unwrap(exc)}; install "
            f"this uav-mission-planner on every worker (same version as here) and "
            f"restart them: {_INSTALL}")
    other = {w: v for w, v in found.items() if v != here}
    if other:
        w, v = sorted(other.items())[0]
        more = f" (and {len(other) - 1} more workers)" if len(other) > 1 else ""
        raise ClusterError(
            f"Dask worker {w}{more} runs other code: {what} {v!r} there, {here!r} "
            "here; install this version of uav-mission-planner on the workers and "
            "restart them, a worker keeps the code it loaded (results of other code "
            "would mix with these)")
    info = client.scheduler_info(n_workers=-1)["workers"]
    threads = sum(int(d.get("nthreads", 1)) for d in info.values())
    return ClusterInfo(tuple(sorted(found)), threads)


def _unwrap(exc: BaseException) -> str:
    """A worker's exception as one line; distributed wraps some in Exception(repr(...))."""
    text = str(exc)
    return text if text else type(exc).__name__


def _ignore_sigint() -> None:
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C


def _local(fn: Callable[[T], R], items: Sequence[T], jobs: int) -> Generator[R, None, None]:
    import multiprocessing
    import signal
    import threading

    # The children inherit an ignored SIGINT across spawn's exec, so a Ctrl-C while they
    # boot (before _ignore_sigint runs) prints no traceback of theirs; the parent's
    # handler is back before any piece runs. Only the main thread may set handlers.
    main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None
    try:
        pool = multiprocessing.get_context("spawn").Pool(min(jobs, len(items)),
                                                         initializer=_ignore_sigint)
    finally:
        if main:
            signal.signal(signal.SIGINT, previous)
    try:
        yield from pool.imap_unordered(fn, items, chunksize=1)
        pool.close()
    except BaseException:
        pool.terminate()  # Ctrl-C, a failed piece or an early close: drop the running ones
        raise
    finally:
        pool.join()


def _as_completed_while_workers(pending: Any, client: Any,
                                no_worker_s: float) -> Generator[Any, None, None]:
    """The futures of `pending` (a distributed.as_completed) as they finish; a ClusterError
    when the cluster has had no worker for `no_worker_s` (every worker gone, or their
    nannies failed to restart them): Dask itself would wait for one forever."""
    import time

    alone_since: float | None = None
    asked = 0.0  # when the scheduler was last asked for its workers (once a second)
    while not pending.is_empty():
        batch = pending.next_batch(block=False)
        if batch:
            alone_since = None
            yield from batch
            continue
        now = time.monotonic()
        if now - asked < 1.0:
            time.sleep(0.05)
            continue
        asked = now
        if client.scheduler_info().get("workers"):
            alone_since = None
        else:
            alone_since = now if alone_since is None else alone_since
            if now - alone_since > no_worker_s:
                raise ClusterError(f"the Dask cluster at {client.scheduler.address} has had no "
                                   f"worker for {no_worker_s:g} s (they died or could not "
                                   "start; see their logs); the pieces finished before are "
                                   "kept")
        time.sleep(0.05)


def _dask(fn: Callable[[T], R], items: Sequence[T], scheduler: str, client: Any | None,
          label: Callable[[T], str],
          no_worker_s: float = WORKER_TIMEOUT_S) -> Generator[R, None, None]:
    from concurrent.futures import CancelledError

    from distributed import KilledWorker, as_completed

    own = client is None
    if client is None:
        client = connect(scheduler)
    try:
        # Earlier items first (callers put their longest pieces first); pure=False: every
        # piece is its own task, even if two are equal
        futures = [client.submit(fn, item, pure=False, priority=len(items) - i)
                   for i, item in enumerate(items)]
        index = {f.key: i for i, f in enumerate(futures)}
        try:
            for future in _as_completed_while_workers(as_completed(futures, loop=client.loop),
                                                      client, no_worker_s):
                try:
                    result = future.result()
                except CancelledError as exc:  # not by us (we cancel after the loop)
                    why = getattr(exc, "reason", None) or "cancelled on the cluster"
                    raise ClusterError(
                        f"the Dask cluster dropped {label(items[index[future.key]])} "
                        f"({why}: the scheduler went away or another client cancelled "
                        "it); the pieces finished before are kept") from None
                except KilledWorker as exc:
                    last = getattr(exc.last_worker, "address", exc.last_worker)
                    raise ClusterError(
                        f"{label(items[index[future.key]])}: the {exc.allowed_failures + 1} "
                        f"Dask workers that ran it died (the last was {last}; see its "
                        "log): the piece itself kills them (memory, a crash), so it is "
                        "not tried again") from None
                yield result
        finally:
            client.cancel([f for f in futures if not f.done()])
    finally:
        if own:
            client.close()


def _empty() -> Generator[Any, None, None]:
    yield from ()


def map_unordered(fn: Callable[[T], R], items: Sequence[T], *, jobs: int = 1,
                  scheduler: str | None = None, client: Any | None = None,
                  label: Callable[[T], str] = repr) -> Generator[R, None, None]:
    """fn(item) for every item, yielded as each finishes (see the module docstring).

    `fn` must be importable by name (a module-level function) when it runs elsewhere.
    `client`, an open `distributed.Client`, is used instead of connecting to `scheduler`
    (and left open). `label(item)` names a piece in errors. An exception of `fn` reaches
    the caller as it is; on a cluster, a piece that kills its workers is a ClusterError.
    """
    if not items:
        return _empty()
    if scheduler is not None or client is not None:
        return _dask(fn, items, scheduler or "", client, label)
    if jobs <= 1:
        return (fn(item) for item in items)
    return _local(fn, items, jobs)
