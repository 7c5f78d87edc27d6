"""A real Dask distributed cluster on loopback for tests: a scheduler and N workers, each its
own subprocess (`python -m distributed.cli.dask_scheduler` / `dask_worker`), so that a test
can kill one worker part way through a computation.

`start_cluster(n_workers)` is a context manager yielding a `DaskCluster`; every process
goes at its end. Workers run this interpreter, so they import the same `planner`, unless a
test gives `add_worker` another environment (another checkout first on PYTHONPATH, or no
`planner` at all) to see how the client treats a worker that does not match.
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path

START_TIMEOUT_S = 60.0
IDLE_TIMEOUT_S = 900.0  # longer than any test waits between two computations


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@dataclass
class DaskCluster:
    """A running scheduler (`address`) and its worker processes."""

    address: str
    scheduler: subprocess.Popen[bytes]
    workers: list[subprocess.Popen[bytes]] = field(default_factory=list)
    log_dir: Path | None = None
    nthreads: int = 1

    def n_connected(self) -> int:
        """Workers the scheduler knows now."""
        from distributed import Client

        with Client(self.address, timeout=10, set_as_default=False) as c:
            return len(c.scheduler_info(n_workers=-1)["workers"])

    def wait_for(self, n_workers: int, timeout_s: float = START_TIMEOUT_S) -> None:
        """Block until the scheduler knows `n_workers` workers (RuntimeError after timeout_s)."""
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                if self.n_connected() >= n_workers:
                    return
            except OSError:
                pass
            if time.monotonic() > deadline:
                raise RuntimeError(f"Dask cluster at {self.address}: {n_workers} workers not "
                                   f"up within {timeout_s:g} s; logs in {self.log_dir}")
            time.sleep(0.3)

    def add_worker(self, *, env: Mapping[str, str] | None = None, cwd: Path | None = None,
                   wait: bool = True) -> int:
        """Start one more single-process worker (its index); `env` replaces the environment.

        `wait`: return once the scheduler knows it. A worker whose `planner` differs still
        joins: the scheduler does not care what a worker can import.
        """
        i = len(self.workers)
        log = (self.log_dir or Path(".")) / f"worker{i}.log"
        self.workers.append(_spawn(
            ["distributed.cli.dask_worker", self.address, "--nworkers", "1", "--nthreads",
             str(self.nthreads), "--no-dashboard", "--name", f"w{i}", "--death-timeout",
             f"{START_TIMEOUT_S:g}s"], log, env=env, cwd=cwd))
        if wait:
            self.wait_for(self.n_running())
        return i

    def n_running(self) -> int:
        """Worker processes started and not yet killed."""
        return sum(p.poll() is None for p in self.workers)

    def kill_worker(self, i: int = 0) -> None:
        """SIGKILL worker i's process group (the nanny and its worker process): a crash."""
        p = self.workers[i]
        with contextlib.suppress(ProcessLookupError):
            os.killpg(p.pid, signal.SIGKILL)
        p.wait(10)


def _spawn(args: list[str], log: Path, env: Mapping[str, str] | None = None,
           cwd: Path | None = None) -> subprocess.Popen[bytes]:
    with log.open("wb") as fh:
        return subprocess.Popen([sys.executable, "-m", *args], stdout=fh,
                                stderr=subprocess.STDOUT, start_new_session=True,
                                env=None if env is None else dict(env), cwd=cwd)


@contextlib.contextmanager
def start_cluster(n_workers: int, log_dir: Path, *, nthreads: int = 1) -> Iterator[DaskCluster]:
    """A scheduler and `n_workers` single-process workers on 127.0.0.1, ready to use."""
    log_dir.mkdir(parents=True, exist_ok=True)
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    sched = _spawn(["distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port",
                    str(port), "--dashboard-address", ":0", "--no-show",
                    # a test process killed without its teardown leaves no cluster behind
                    # for long: the scheduler ends when idle, then its workers
                    "--idle-timeout", f"{IDLE_TIMEOUT_S:g}s"],
                   log_dir / "scheduler.log")
    cluster = DaskCluster(address, sched, log_dir=log_dir, nthreads=nthreads)
    try:
        for _ in range(n_workers):
            cluster.add_worker(wait=False)
        cluster.wait_for(n_workers)
        yield cluster
    finally:
        for p in [*cluster.workers, sched]:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(p.pid, signal.SIGTERM)
        for p in [*cluster.workers, sched]:
            try:
                p.wait(10)
            except subprocess.TimeoutExpired:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(p.pid, signal.SIGKILL)
                p.wait(5)
