"""Where ArduCopter spends a leg: the plan's legs against SITL's dataflash logs.

For every plan in DIR with a SITL report (.json) and ArduCopter's dataflash log (.BIN)
beside it (`bench_sitl.py --winds ... --keep DIR --dataflash`), each leg from one
hover point to the next, completion to completion:

- the turn at its start (cos of the heading change) and the hold before it;
- the vehicle's offset and velocity along the new leg when the hold ends (from the
  position controller's log, PSCN/PSCE at 10 Hz), and x = their sum: AC_WPNav's
  track_dt_scalar (AC_WPNav::advance_wp_target_along_track) lets the position target
  start at full rate only when x > 0 (the vehicle ahead of the start point along the
  leg, kP 1 s^-1: PSC_POSXY_P); x < 0 holds it back while the vehicle comes round;
- `start`: from the completion until the target is 1 m along the leg (about 1.97 s when
  the start is not held back);
- flown - planned (SITL against the plan).

    python bench/sitl_legs.py DIR [--json OUT]

Prints a line per leg and, per hold, the mean start and the mean of flown - planned
for legs turning back (cos < 0) and going on (cos > 0).
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from pymavlink import mavutil

from planner.flown import logs as flown_logs

ALONG_M = 1.0  # the target this far along the leg: the leg has started


def read_dataflash(path: Path) -> tuple[dict[int, float], np.ndarray]:
    """A dataflash log's item completions (seq -> s, by the log's clock: "Reached command
    #N", as `planner.flown.logs.read_dataflash` reads them) and the position controller's
    horizontal log: rows (t s, target north, target east, north, east, v north, v east),
    metres and m/s from the EKF origin."""
    flown = flown_logs.read_dataflash(path)
    reached = {seq: t + flown.t0_boot_s for seq, t in flown.completed.items()}
    log = mavutil.mavlink_connection(str(path))
    north: list[tuple[float, ...]] = []
    east: list[tuple[float, ...]] = []
    while (msg := log.recv_match(type=["PSCN", "PSCE"])) is not None:
        t = msg.TimeUS * 1e-6
        if msg.get_type() == "PSCN":
            north.append((t, msg.DPN, msg.PN, msg.VN))
        else:
            east.append((t, msg.DPE, msg.PE, msg.VE))
    n = min(len(north), len(east))
    a, b = np.array(north[:n]), np.array(east[:n])
    if n == 0:
        raise ValueError(f"{path}: no PSCN/PSCE records (LOG_BITMASK without NTUN?)")
    return reached, np.column_stack([a[:, 0], a[:, 1], b[:, 1], a[:, 2], b[:, 2], a[:, 3],
                                     b[:, 3]])


def _rise(t: np.ndarray, x: np.ndarray, level: float) -> float:
    """The first time `x` reaches `level`, interpolated; nan if never."""
    i = np.flatnonzero(x >= level)
    if not len(i):
        return float("nan")
    k = int(i[0])
    if k == 0:
        return float(t[0])
    return float(t[k - 1] + (level - x[k - 1]) / (x[k] - x[k - 1]) * (t[k] - t[k - 1]))


def legs(report: dict[str, Any], reached: dict[int, float],
         psc: np.ndarray) -> list[dict[str, float | str]]:
    """The legs between served users of one flight (see the module docstring)."""
    t = psc[:, 0]
    users = report["users"]
    out: list[dict[str, float | str]] = []
    came: np.ndarray | None = None
    for before, user in itertools.pairwise(users):
        if before["seq"] not in reached or user["seq"] not in reached:
            break
        go, done = reached[before["seq"]], reached[user["seq"]]
        hold_start = done - int(float(user["hold_s"]))
        i0, i1 = np.searchsorted(t, go), np.searchsorted(t, hold_start)
        if i1 >= len(t):
            break
        origin, dest = psc[i0, 1:3], psc[i1, 1:3]
        length = float(np.hypot(*(dest - origin)))
        if length < 2 * ALONG_M:
            came = None
            continue
        u = (dest - origin) / length
        window = slice(i0, min(i0 + 80, len(t)))
        along = (psc[window, 1:3] - origin) @ u
        pos = np.array([np.interp(go, t, psc[:, 3]), np.interp(go, t, psc[:, 4])])
        vel = np.array([np.interp(go, t, psc[:, 5]), np.interp(go, t, psc[:, 6])])
        offset, speed = float((pos - origin) @ u), float(vel @ u)
        planned = user["planned_done_s"] - before["planned_done_s"]
        out.append({"leg": f"{before['id']}->{user['id']}", "length_m": length,
                    "cos": float(came @ u) if came is not None else float("nan"),
                    "hold_before_s": float(before["hold_s"]),
                    "offset_m": offset, "speed_m_s": speed, "x": offset + speed,
                    "start_s": _rise(t[window], along, ALONG_M) - go,
                    "flown_minus_planned_s": (done - go) - planned})
        came = u
    return out


def summary(rows: Sequence[dict[str, Any]]) -> str:
    """Per hold before the leg: legs turning back and going on, mean start and error."""
    lines = ["| hold before | turning back (cos < 0): legs, start, flown - planned | going "
             "on (cos > 0): legs, start, flown - planned |", "|---|---|---|"]
    holds = sorted({r["hold_before_s"] for r in rows if r["cos"] == r["cos"]})
    for h in holds:
        cells = []
        for back in (True, False):
            sel = [r for r in rows if r["hold_before_s"] == h and r["cos"] == r["cos"]
                   and (r["cos"] < 0) == back]
            cells.append("-" if not sel else
                         f"{len(sel)}, {np.mean([r['start_s'] for r in sel]):.2f} s, "
                         f"{np.mean([r['flown_minus_planned_s'] for r in sel]):+.2f} s")
        lines.append(f"| {h:g} s | {cells[0]} | {cells[1]} |")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folder", type=Path, help="plans with their .json and .BIN")
    parser.add_argument("--json", type=Path, help="also write every leg's numbers here")
    args = parser.parse_args(argv)
    rows: list[dict[str, Any]] = []
    for log in sorted(args.folder.glob("*.BIN")):
        report = log.with_suffix(".json")
        if not report.exists():
            continue
        reached, psc = read_dataflash(log)
        for row in legs(json.loads(report.read_text()), reached, psc):
            rows.append({"plan": log.stem, **row})
    if not rows:
        print(f"{args.folder}: no plan with both a .json report and a .BIN log", file=sys.stderr)
        return 2
    for r in rows:
        print(f"{r['plan']:14s} {r['leg']:9s} {r['length_m']:6.1f} m  cos {r['cos']:+.2f}  "
              f"hold {r['hold_before_s']:2.0f} s  x {r['x']:+.3f}  start {r['start_s']:.2f} s  "
              f"flown - planned {r['flown_minus_planned_s']:+.2f} s")
    print()
    print(summary(rows))
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
