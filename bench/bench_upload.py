"""Benchmark: upload + verify a 100-waypoint mission to MAVSDK's MissionRawServer.

Runs the server (tests/mavsdk_server.py) in a subprocess on loopback, then times
`upload_mission` (upload + read-back) with no loss and through the fault-injecting relay
(tests/udp_relay.py) at 10 % loss, and prints both and their ratio.

    PYTHONPATH=. python bench/bench_upload.py [--repeats N] [--seed S]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))

from test_upload import MavsdkServer, assert_wire_equal, big_plan  # noqa: E402
from udp_relay import FaultyRelay  # noqa: E402

from planner.errors import UploadError  # noqa: E402
from planner.mavlink import to_mavlink_items  # noqa: E402
from planner.mavlink.upload import upload_mission  # noqa: E402


def _run(server: MavsdkServer, url: str, plan: object) -> tuple[float, int] | None:
    """(seconds, resends) of one verified upload; None when it failed (and was undone)."""
    t0 = time.perf_counter()
    try:
        report = upload_mission(url, plan)  # type: ignore[arg-type]
    except UploadError as exc:
        print(f"  failed after {time.perf_counter() - t0:.1f} s: {exc}", file=sys.stderr)
        return None
    elapsed = time.perf_counter() - t0
    assert report.ok and report.verified
    assert_wire_equal(to_mavlink_items(plan), server.missions(settle_s=0.3)[-1])  # type: ignore[arg-type]
    return elapsed, report.resends


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3, help="runs per condition (default 3)")
    parser.add_argument("--seed", type=int, default=0, help="first relay seed (default 0)")
    args = parser.parse_args()

    plan = big_plan(100)  # takeoff + speed + 100 waypoints + RTL = 103 items
    n_items = len(to_mavlink_items(plan))
    server = MavsdkServer(Path("/tmp") / "bench_upload_mavsdk.log")
    try:
        clean, lossy, lossy_resends, failed = [], [], [], 0
        for _ in range(args.repeats):
            run = _run(server, server.url, plan)
            assert run is not None, "an upload without loss failed"
            clean.append(run[0])
        for i in range(args.repeats):
            with FaultyRelay(server.port, drop=0.10, seed=args.seed + i) as relay:
                run = _run(server, f"udpout:127.0.0.1:{relay.port}", plan)
            if run is None:  # the peer gave up (MAVSDK's own retries): counted, not timed
                failed += 1
                continue
            lossy.append(run[0])
            lossy_resends.append(run[1])
    finally:
        server.close()

    # The first heartbeat costs up to 1 s (MAVSDK beats at 1 Hz) and is part of each run.
    c = statistics.median(clean)
    lo = statistics.median(lossy) if lossy else float("nan")
    print(f"mission: {n_items} items, upload + read-back verify, loopback UDP, MAVSDK "
          f"MissionRawServer, {args.repeats} runs each (median; all runs in brackets)")
    print(f"no loss : {c:7.2f} s  [{', '.join(f'{t:.2f}' for t in clean)}]")
    print(f"10% loss: {lo:7.2f} s  [{', '.join(f'{t:.2f}' for t in lossy)}]  "
          f"GCS resends {lossy_resends}; {failed} of {args.repeats} failed (restored)")
    print(f"ratio   : {lo / c:7.2f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
