"""`monitor-mission`: follow a vehicle flying its mission, read only, and report.

It attaches to a MAVLink link (`--connect`), never sends anything (no heartbeat, no
stream request, no command), records every message as a tlog, and prints one line per
user as its waypoint is completed: on time or late, the margin to its deadline and the
prediction error. When the vehicle disarms after the mission, or on Ctrl-C, it writes
the planned-against-flown report of `validate-mission --log` (a partial one, saying
so, when interrupted).
"""

from __future__ import annotations

import argparse
import contextlib
import itertools
import os
import struct
import sys
import time
from pathlib import Path
from typing import IO, Any

from planner.cli.common import (
    EXIT_BAD_INPUT,
    EXIT_FAIL,
    EXIT_INTERRUPTED,
    EXIT_OK,
    atomic_write,
    connection_argument,
    positive_number,
    refuse_overwriting,
    run_guarded,
)
from planner.errors import MissionFileError, OutputError, ScenarioError
from planner.files import WRITE_REFUSED_ERRNOS

DESCRIPTION = """\
Follow a vehicle that flies a mission, without ever sending it anything, and say per
user, as it is served, whether it is on time.

URL is a pymavlink connection string of a link the vehicle streams on: udpin:HOST:PORT
(a telemetry radio or a ground station forwarding to us), tcp:HOST:PORT (an autopilot's
or SITL's TCP serial port), or a serial device. Being read only, the monitor cannot ask
for streams: the vehicle must send the position (GLOBAL_POSITION_INT), the heartbeat,
STATUSTEXT and MISSION_CURRENT on that link (ArduPilot 4.7: the channel's MAVn_POSITION,
MAVn_EXT_STAT, e.g. MAV3_* for SERIAL2; SRn_* before 4.7; or a ground station on the same
link that asked for them). PX4 streams all of them on its GCS link unasked; PX4 SITL
sends that link to 127.0.0.1:14550 (udpin:127.0.0.1:14550) until a ground station
speaks to it, and to that ground station's port after.

With --plan (a mission.plan and its mission.summary.json beside it) it prints one line
per user when its waypoint is completed (its hold done) and writes the report of
validate-mission --log; without, one line per mission item and a JSON of the times.
Every message is recorded in the tlog (default: the report's name with .tlog).
"""

EPILOG = """\
examples:
  monitor-mission --connect udpin:0.0.0.0:14550 --plan mission.plan -o flown.html
  monitor-mission --connect tcp:127.0.0.1:5763 --plan mission.plan -o flown.html
  monitor-mission --connect udpin:127.0.0.1:14550 --plan px4.plan -o flown.html  # PX4 SITL

exit codes: 0 the mission ended and passed, 1 it ended and a promised user was late or
cut short (or the link went quiet), 2 bad input (plan, URL, or the vehicle flies another
mission), 130 interrupted (Ctrl-C; the report is still written, marked partial).
"""

LINGER_S = 1.0  # wall seconds to keep reading after the disarm (the messages that follow)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="monitor-mission", description=DESCRIPTION, epilog=EPILOG,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--connect", required=True, metavar="URL", type=connection_argument,
                   help="pymavlink connection string (udpin:, tcp:, serial device)")
    p.add_argument("--plan", type=Path, metavar="MISSION",
                   help="the mission.plan being flown (its .summary.json beside it)")
    p.add_argument("-o", "--output", type=Path, default=Path("monitor.html"),
                   help="the report (HTML; the JSON beside it); default monitor.html")
    p.add_argument("--tlog", type=Path, help="where to record the telemetry (default: the "
                   "report's name with .tlog)")
    p.add_argument("--idle-timeout", type=positive_number, default=60.0, metavar="S",
                   help="give up when nothing arrives for S wall seconds (default 60)")
    p.add_argument("-q", "--quiet", action="store_true", help="no per-user lines, no tables")
    return p


def _load_plan(path: Path) -> tuple[Any, Any]:
    from planner.cli.validate import rebuilt_mission
    from planner.mavlink.plan_file import load_mission

    plan = load_mission(path)
    return plan, rebuilt_mission(path, plan)[1]


def user_seqs(plan: Any, mission: Any) -> dict[int, str]:
    """Wire sequence number of each served user's waypoint, in the plan's dialect
    (ArduPilot numbers home 0, PX4 the first item)."""
    from planner.flown.compare import mission_wire
    from planner.mavlink.plan_file import mav

    wps = [w.seq for w in mission_wire(plan) if w.command == mav.MAV_CMD_NAV_WAYPOINT]
    return dict(zip(wps, mission.order, strict=False))


def completions_boot(events: Any) -> dict[int, float]:
    """Item completions so far (boot s): reported, or the next item's start."""
    done = dict(events.completed_boot)
    nav = sorted(events.started, key=lambda k: (events.started[k], k))
    for a, b in itertools.pairwise(nav):
        done.setdefault(a, events.started[b])
    return done


def served_line(uid: str, done_s: float, mission: Any) -> str:
    """The line printed when a user is served: on time or late, margin, prediction error."""
    from planner.timing import DEADLINE_SLACK_S

    u = mission.user(uid)
    planned = mission.trajectory.arrive_s(uid) + u.hold_s
    margin = u.endurance_s - done_s
    state = "on time" if margin >= -DEADLINE_SLACK_S else "LATE"
    err = done_s - planned
    return (f"{uid:<12} served at {done_s:8.2f} s  {state:<7} margin {margin:+8.2f} s to its "
            f"deadline {u.endurance_s:.2f} s; planned {planned:.2f} s, error {err:+.2f} s "
            f"({100 * err / planned:+.1f} %)")


def _connect(url: str) -> Any:
    from pymavlink import mavutil

    if url.startswith(("udpout:", "udpbcast:")):
        raise MissionFileError(f"--connect {url}: {url.split(':')[0]} has to send before it "
                               "receives; monitor-mission never sends: use udpin: or tcp:")
    try:
        return mavutil.mavlink_connection(url, source_system=255, source_component=190,
                                          autoreconnect=False, retries=2)
    except (OSError, ValueError) as exc:
        raise MissionFileError(f"--connect {url}: cannot open the link: {exc}") from None


def follow(conn: Any, events: Any, seqs: dict[int, str], mission: Any, record: IO[bytes], *,
           quiet: bool, idle_timeout_s: float) -> str | None:
    """Read until the disarm after the mission; None then, else why the flight is partial.

    Every message goes to `record` as a tlog record (8-byte big-endian microseconds of
    the recorder's clock, then the message as received: mavutil records UDP links not
    at all, so we do it for every link). Prints each served user's line as it comes
    (each item's without a plan). Ctrl-C propagates (KeyboardInterrupt) with `events`
    holding all read so far.
    """
    printed: set[int] = set()
    last = time.monotonic()
    ended_at: float | None = None
    while True:
        msg = conn.recv_match(blocking=True, timeout=0.2)
        now = time.monotonic()
        if msg is not None and msg.get_type() != "BAD_DATA":
            last = now
            record.write(struct.pack(">Q", int(time.time() * 1e6)) + msg.get_msgbuf())
            events.add_mavlink(msg)
        elif now - last > idle_timeout_s:
            return f"the link went quiet for {idle_timeout_s:g} s before the mission ended"
        t0 = events.t0_boot_s
        if t0 is not None:
            for seq, boot in sorted(completions_boot(events).items()):
                if seq in printed:
                    continue
                printed.add(seq)
                if quiet:
                    continue
                if seq in seqs and mission is not None:
                    print(served_line(seqs[seq], boot - t0, mission), flush=True)
                elif mission is None:
                    print(f"item {seq:<3} done at {boot - t0:8.2f} s", flush=True)
        if events.ended and ended_at is None:
            ended_at = now
        if ended_at is not None and now - ended_at >= LINGER_S:
            return None


def _run(args: argparse.Namespace) -> int:
    from planner.flown.logs import FlightEvents

    plan = mission = None
    if args.plan is not None:
        plan, mission = _load_plan(args.plan)
        if args.output.suffix.lower() != ".html":
            raise MissionFileError(f"--output {args.output}: the report is HTML; give a name "
                                   "ending in .html")
    tlog = args.tlog or args.output.with_suffix(".tlog")
    refuse_overwriting({"-o": args.output, "the report's JSON": args.output.with_suffix(".json"),
                        "--tlog": tlog},
                       {"--plan": args.plan,
                        "the plan's summary": None if args.plan is None
                        else args.plan.with_name(args.plan.stem + ".summary.json")})
    seqs = user_seqs(plan, mission) if plan is not None else {}
    conn = _connect(args.connect)
    part = tlog.with_name(f".{tlog.name}.part")
    tlog.parent.mkdir(parents=True, exist_ok=True)
    events = FlightEvents()
    interrupted = False
    partial: str | None = None
    if not args.quiet:
        print(f"monitoring {args.connect} (read only); Ctrl-C to stop", file=sys.stderr)
    try:
        with open(part, "wb") as record:
            partial = follow(conn, events, seqs, mission, record, quiet=args.quiet,
                             idle_timeout_s=args.idle_timeout)
    except KeyboardInterrupt:
        interrupted = True
        partial = "partial: interrupted (Ctrl-C) before the mission ended"
    except OSError as exc:
        if exc.errno not in WRITE_REFUSED_ERRNOS:
            raise
        # the recording failed (a full disk): name the file; what it has is kept
        raise OutputError(f"{tlog}: cannot record the telemetry: {exc.strerror or exc} "
                          "(what was recorded before is kept)") from exc
    finally:
        conn.close()
        with contextlib.suppress(OSError):
            os.replace(part, tlog)  # the record so far, whole or partial
    code = _report(args, events, plan, mission, tlog, partial)
    return EXIT_INTERRUPTED if interrupted else code


def _report(args: argparse.Namespace, events: Any, plan: Any, mission: Any, tlog: Path,
            partial: str | None) -> int:
    """Write the report of what was seen (partial or whole); the exit code of a finished run."""
    import json

    if not events.started:
        print(f"error: no mission start seen on {args.connect}; the telemetry is in {tlog}",
              file=sys.stderr)
        return EXIT_FAIL
    if events.joined_armed:
        print(f"error: the vehicle on {args.connect} was already armed when monitoring began, "
              "so the mission's start was not seen and no time in it can be compared with "
              f"the plan; start monitor-mission before arming (the telemetry is in {tlog})",
              file=sys.stderr)
        return EXIT_FAIL
    if plan is None:
        flown = events.flown(None, str(tlog)) if events.home is not None else None
        data = {"schema": "planner.monitor/1", "connect": args.connect, "tlog": str(tlog),
                "partial": partial, "started_s": {}, "completed_s": {}}
        if flown is not None:
            data.update(started_s={str(k): round(v, 3) for k, v in flown.started.items()},
                        completed_s={str(k): round(v, 3) for k, v in flown.completed.items()},
                        disarmed_s=flown.disarmed_s)
        path = args.output.with_suffix(".json")
        with atomic_write(path) as fh:
            fh.write(json.dumps(data, indent=1) + "\n")
        if not args.quiet:
            print(f"wrote {path} and {tlog}")
        return EXIT_OK if partial is None else EXIT_FAIL
    from planner.cli.validate import write_flown
    from planner.flown.compare import match_log_mission

    flown = events.flown(plan.home, str(tlog))
    problems = match_log_mission(plan, flown)
    if problems:
        print(f"error: the vehicle on {args.connect} flies another mission than {args.plan}: "
              + "; ".join(problems[:4]) + f" (telemetry in {tlog})", file=sys.stderr)
        return EXIT_BAD_INPUT
    extra: dict[str, Any] = {"monitor": args.connect}
    if partial is not None:
        extra["partial"] = partial
    return write_flown(args, mission, plan, args.plan, flown,
                       autopilot=f"a vehicle monitored on {args.connect}", tlog=tlog,
                       extra=extra, notes=mission.notes)


def main(argv: list[str] | None = None) -> int:
    """Console entry point of monitor-mission."""
    args = _parser().parse_args(argv)
    return run_guarded(lambda: _run(args), bad_input=(ScenarioError, MissionFileError))


if __name__ == "__main__":
    sys.exit(main())
