"""reproduce-paper --scheduler on a real Dask cluster (scheduler and workers as subprocesses
on loopback, tests/dask_fixture.py): the same CSVs as a local run, a worker killed part way,
resume from a local cache, workers with other code or none, bad addresses, Ctrl-C.
"""

from __future__ import annotations

import filecmp
import json
import os
import re
import shutil
import signal
import socketserver
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from dask_fixture import DaskCluster, _free_port, start_cluster

from planner.cli.reproduce import CACHE_NAME, main
from planner.engine import ClusterError, connect, map_unordered

pytest.importorskip("distributed")

# Figure 3 at 20 runs a point: 4 points x 6 curves, 32 chunks, ~3 s on one core.
SMALL = ["--figures", "3", "--runs", "20", "--runs-exact", "20", "--runs-ours", "20", "-q"]
OUTPUTS = ("fig3.csv", "claims.md")
REPO = Path(__file__).resolve().parents[1]


def _lines(path: Path) -> list[str]:
    return path.read_text().splitlines() if path.exists() else []


def _same_outputs(a: Path, b: Path) -> None:
    for name in OUTPUTS:
        assert filecmp.cmp(a / name, b / name, shallow=False), f"{name} differs"


@pytest.fixture(scope="module")
def local(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The reference: the same reproduction in this process (--jobs 1)."""
    out = tmp_path_factory.mktemp("local")
    assert main([*SMALL, "--jobs", "1", "-o", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def cluster(tmp_path_factory: pytest.TempPathFactory) -> Iterator[DaskCluster]:
    """A scheduler and two workers, shared by the tests that kill none of them."""
    with start_cluster(2, tmp_path_factory.mktemp("dask-logs")) as c:
        yield c


@pytest.mark.slow
def test_cluster_run_matches_local_byte_for_byte(local: Path, cluster: DaskCluster,
                                                 tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    assert main([*SMALL, "--scheduler", cluster.address, "-o", str(tmp_path)]) == 0
    _same_outputs(local, tmp_path)
    assert len(_lines(tmp_path / CACHE_NAME)) == len(_lines(local / CACHE_NAME))
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["scheduler"] == cluster.address
    assert summary["jobs"] is None and summary["cluster_threads"] == 2
    assert f"on the Dask cluster at {cluster.address} (2 workers" in capsys.readouterr().out
    # a repeat recomputes nothing, on the cluster as locally
    assert main([*SMALL, "--scheduler", cluster.address, "-o", str(tmp_path)]) == 0
    assert "computed 0 new runs" in capsys.readouterr().out


@pytest.mark.slow
def test_resume_on_the_cluster_from_a_half_written_local_cache(
        local: Path, cluster: DaskCluster, tmp_path: Path) -> None:
    lines = _lines(local / CACHE_NAME)
    half = len(lines) // 2
    # half the records, then one cut short as by an interruption
    (tmp_path / CACHE_NAME).write_text("\n".join(lines[:half]) + "\n" + lines[half][:40])
    assert main([*SMALL, "--scheduler", cluster.address, "-o", str(tmp_path)]) == 0
    _same_outputs(local, tmp_path)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["cached_runs"] > 0 and summary["new_runs"] > 0
    assert summary["cached_runs"] + summary["new_runs"] == json.loads(
        (local / "summary.json").read_text())["new_runs"]


@pytest.mark.slow
def test_a_worker_killed_part_way_costs_only_its_chunks(local: Path, tmp_path: Path) -> None:
    cache = tmp_path / "out" / CACHE_NAME
    killed_at: list[int] = []

    with start_cluster(2, tmp_path / "logs") as c:
        def kill_after_first_chunk() -> None:
            deadline = time.monotonic() + 60
            while time.monotonic() < deadline:
                if len(_lines(cache)) >= 1:
                    c.kill_worker(0)  # SIGKILL: a crash, mid-computation
                    killed_at.append(len(_lines(cache)))
                    return
                time.sleep(0.002)

        watcher = threading.Thread(target=kill_after_first_chunk, daemon=True)
        watcher.start()
        assert main([*SMALL, "--scheduler", c.address, "-o", str(tmp_path / "out")]) == 0
        watcher.join(10)
        assert c.n_connected() == 1
    total = len(_lines(local / CACHE_NAME))
    assert killed_at and killed_at[0] < total, "the run ended before the kill"
    _same_outputs(local, tmp_path / "out")
    assert len(_lines(cache)) == total  # every chunk once: none lost, none twice


@pytest.mark.slow
def test_a_lost_scheduler_is_an_error_that_keeps_the_recorded_chunks(
        local: Path, cluster: DaskCluster, tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    cache = out / CACHE_NAME
    with start_cluster(2, tmp_path / "logs") as c:
        def kill_scheduler_after_first_chunk() -> None:
            deadline = time.monotonic() + 60
            while not _lines(cache) and time.monotonic() < deadline:
                time.sleep(0.002)
            os.killpg(c.scheduler.pid, signal.SIGKILL)

        threading.Thread(target=kill_scheduler_after_first_chunk, daemon=True).start()
        assert main([*SMALL, "--scheduler", c.address, "-o", str(out)]) == 1
    err = capsys.readouterr().err
    assert "error: the Dask cluster dropped the chunk " in err, err
    assert "scheduler-connection-lost" in err and "Traceback" not in err
    kept = len(_lines(cache))
    assert f"note: {sum(len(json.loads(x)['satisfied']) for x in _lines(cache))} new runs " \
        f"kept in {cache}; run the same command to resume" in err
    assert 1 <= kept < len(_lines(local / CACHE_NAME))
    # the same command on another cluster finishes the job
    assert main([*SMALL, "--scheduler", cluster.address, "-o", str(out)]) == 0
    _same_outputs(local, out)


@pytest.mark.slow
def test_ctrl_c_keeps_the_recorded_chunks_and_a_rerun_completes(
        local: Path, cluster: DaskCluster, tmp_path: Path) -> None:
    out = tmp_path / "out"
    cache = out / CACHE_NAME
    proc = subprocess.Popen(
        [sys.executable, "-m", "planner.cli.reproduce", *SMALL, "--scheduler",
         cluster.address, "-o", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        text=True)
    deadline = time.monotonic() + 60
    while len(_lines(cache)) < 1 and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.005)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    total = len(_lines(local / CACHE_NAME))
    kept = len(_lines(cache))
    assert proc.returncode == 130, err
    assert "new runs kept in" in err and "run the same command to resume" in err
    assert 1 <= kept < total
    assert main([*SMALL, "--scheduler", cluster.address, "-o", str(out)]) == 0
    _same_outputs(local, out)


def _refused_address() -> str:
    return f"tcp://127.0.0.1:{_free_port()}"  # nothing listens there


class _Banner(socketserver.BaseRequestHandler):
    def handle(self) -> None:
        try:  # the client may hang up first: that is the end of the talk, not an error
            self.request.sendall(b"SSH-2.0-OpenSSH_9.6\r\n")  # greets first, as ssh does
            self.request.recv(1024)
        except ConnectionError:
            pass


@pytest.fixture
def other_server() -> Iterator[str]:
    """A real peer that is not a Dask scheduler: a server that greets like ssh."""
    srv = socketserver.ThreadingTCPServer(("127.0.0.1", 0), _Banner)
    srv.daemon_threads = True
    threading.Thread(target=srv.serve_forever, daemon=True).start()
    try:
        yield f"tcp://127.0.0.1:{srv.server_address[1]}"
    finally:
        srv.shutdown()
        srv.server_close()


def test_no_scheduler_at_the_address_exits_1_with_a_message(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    address = _refused_address()
    assert main([*SMALL, "--scheduler", address, "-o", str(tmp_path)]) == 1
    err = capsys.readouterr().err
    assert f"error: --scheduler {address}: connection refused" in err
    assert "Traceback" not in err


def test_another_service_is_not_taken_for_a_scheduler(
        other_server: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main([*SMALL, "--scheduler", other_server, "-o", str(tmp_path)]) == 1
    err = capsys.readouterr().err
    assert f"error: --scheduler {other_server}: something answers there, but not a Dask " \
        "scheduler: it greets with 'SSH-2.0-OpenSSH_9.6'" in err
    assert "MemoryError" not in err
    assert "Traceback" not in err


@pytest.mark.parametrize(("argv", "message"), [
    (["--scheduler", "localhost"], "'localhost' is not a scheduler address"),
    (["--scheduler", "http://x:80/path"], "is not a scheduler address"),
    (["--scheduler", "tcp://127.0.0.1:99999"], "port 99999 outside 1..65535"),
    (["--scheduler", "tcp://127.0.0.1:8786", "--jobs", "2"],
     "argument --jobs: not allowed with argument --scheduler"),
])
def test_bad_scheduler_arguments_exit_2(argv: list[str], message: str, tmp_path: Path,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main([*SMALL, *argv, "-o", str(tmp_path)])
    assert exc.value.code == 2
    assert message in capsys.readouterr().err


def _other_checkout(root: Path) -> Path:
    """A copy of planner/ whose timing module differs by a comment: other code."""
    shutil.copytree(REPO / "planner", root / "planner",
                    ignore=shutil.ignore_patterns("__pycache__"))
    with (root / "planner" / "timing.py").open("a") as fh:
        fh.write("# another version\n")
    return root


def _no_planner(root: Path) -> Path:
    """A site where `import planner` fails: the editable install's finder is removed."""
    root.mkdir()
    (root / "sitecustomize.py").write_text(
        "import sys\n"
        "sys.meta_path[:] = [f for f in sys.meta_path\n"
        "                    if 'editable' not in getattr(f, '__module__', '')]\n")
    return root


@pytest.mark.slow
@pytest.mark.parametrize(("site", "message"), [
    (_other_checkout, r"runs other code: planner code fingerprint '(\w+)' there, "
     r"'(\w+)' here; install this version"),
    (_no_planner, r"cannot run planner\.cli\.reproduce\.process_fingerprint: "
     r"ModuleNotFoundError\(\"No module named 'planner'\"\); install"),
])
def test_a_worker_without_this_code_is_refused_before_any_chunk(
        site: object, message: str, tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    root = site(tmp_path / "site")  # type: ignore[operator]
    env = os.environ | {"PYTHONPATH": str(root)}
    with start_cluster(0, tmp_path / "logs") as c:
        c.add_worker(env=env, cwd=root)
        out = tmp_path / "out"
        assert main([*SMALL, "--scheduler", c.address, "-o", str(out)]) == 1
    err = capsys.readouterr().err
    found = re.search(message, err)
    assert found and "Traceback" not in err, err
    if site is _other_checkout:
        there, here = found.groups()
        assert there != here
    assert not _lines(out / CACHE_NAME)  # nothing of the other code was recorded


@pytest.mark.slow
def test_a_cluster_left_without_workers_is_a_cluster_error(tmp_path: Path) -> None:
    """The only worker and its nanny die (SIGKILL to both): Dask would wait forever for
    another; after `no_worker_s` alone it is an error naming the scheduler. (A nanny that
    failed to restart its worker under load hung the slow suite so.)"""
    from planner.engine import _dask

    with start_cluster(1, tmp_path / "logs") as c:
        client = connect(c.address)
        try:
            pieces = _dask(time.sleep, [30.0, 30.0], c.address, client, repr, no_worker_s=3.0)
            threading.Timer(2.0, c.kill_worker, (0,)).start()
            started = time.monotonic()
            with pytest.raises(ClusterError, match=rf"the Dask cluster at {c.address} has "
                               r"had no worker for 3 s"):
                list(pieces)
            assert time.monotonic() - started < 20.0
        finally:
            client.close()


@pytest.mark.slow
def test_a_piece_that_kills_every_worker_is_a_cluster_error(tmp_path: Path) -> None:
    # os._exit kills the worker process running it; its nanny restarts it and the scheduler
    # retries the piece until allowed-failures (3) is used up
    with start_cluster(1, tmp_path / "logs") as c:
        client = connect(c.address)
        try:
            with pytest.raises(ClusterError, match=r"piece 7: the 4 Dask workers that ran it "
                               r"died \(the last was tcp://127\.0\.0\.1:\d+"):
                list(map_unordered(os._exit, [7], client=client,
                                   label=lambda i: f"piece {i}"))
        finally:
            client.close()
