"""Console scripts `upload-mission` and `download-mission`.

Exit codes: 0 success, 1 upload / download / verification failure, 2 bad input.
Heavy imports (pymavlink, tqdm) happen inside the commands so that --help is instant.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Sequence
from typing import Any

from planner.cli.common import (
    EXIT_FAIL,
    EXIT_OK,
    connection_argument,
    positive_number,
    run_guarded,
    whole_number,
)
from planner.errors import MissionFileError, PlannerError

_CONNECT_HELP = (
    "pymavlink connection string: udpin:HOST:PORT (listen), udpout:HOST:PORT (send to), "
    "tcp:HOST:PORT, or a serial device such as /dev/ttyUSB0 (see --baud)"
)
_EPILOG_UPLOAD = """\
examples:
  upload-mission mission.plan --connect udpin:127.0.0.1:14550
  upload-mission mission.waypoints --connect /dev/ttyACM0 --baud 115200 --json

The mission is sent with the MAVLink mission protocol (MISSION_COUNT, then one
MISSION_ITEM_INT per request), then read back and compared item by item with what was
sent; the command succeeds only when they match (--no-verify skips the read-back).
ArduPilot plans put the home position at sequence 0; PX4 plans start with the first item.

exit codes: 0 uploaded (and verified), 1 upload or verification failed, 2 bad input file,
130 interrupted (Ctrl-C; an upload under way is cancelled on the vehicle)
"""
_EPILOG_DOWNLOAD = """\
examples:
  download-mission --connect udpin:127.0.0.1:14550 -o onboard.plan
  download-mission --connect tcp:127.0.0.1:5760 -o onboard.waypoints --json

The output format follows the extension (.plan or .waypoints); the file is written
atomically. The layout (home at sequence 0 or not) follows the vehicle's heartbeat
unless --autopilot is given.

exit codes: 0 downloaded, 1 download failed, 2 bad arguments (e.g. output extension),
130 interrupted (Ctrl-C; nothing written)
"""


def _link_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--connect", required=True, metavar="URL", type=connection_argument,
                        help=_CONNECT_HELP)
    parser.add_argument("--baud", type=whole_number(50, 20_000_000), default=57600,
                        help="serial baud rate (default 57600; ignored for UDP/TCP; serial "
                             "links use pyserial)")
    parser.add_argument("--timeout", type=positive_number, default=1.5, metavar="S",
                        help="seconds to wait for each answer before resending (default 1.5)")
    parser.add_argument("--retries", type=whole_number(0, 100), default=5, metavar="N",
                        help="resends of one message before giving up (default 5)")
    parser.add_argument("--heartbeat-timeout", type=positive_number, default=10.0,
                        metavar="S",
                        help="seconds to wait for the autopilot's heartbeat (default 10)")
    parser.add_argument("--autopilot", choices=("ardupilot", "px4"), default=None,
                        help="mission layout to use instead of the file's / heartbeat's")
    parser.add_argument("--json", action="store_true",
                        help="print one machine-readable JSON result on stdout; no "
                             "progress bar")


def _progress_bars(enabled: bool) -> tuple[Callable[[str, int, int], None] | None,
                                           Callable[[], None]]:
    """A progress callback drawing one tqdm bar per stage on stderr, and a closer."""
    if not enabled:
        return None, lambda: None
    from planner.cli.common import stderr_bar

    bars: dict[str, Any] = {}

    def progress(stage: str, done: int, total: int) -> None:
        bar = bars.get(stage)
        if bar is None:
            for other in bars.values():
                other.close()
            # drawn in a log too (disable=False): an upload is short and its end matters
            bar = bars[stage] = stderr_bar(total=total, desc=stage, unit="item", leave=True,
                                           disable=False)
        if bar.total != total:
            bar.total = total
            bar.refresh()
        if done > bar.n:
            bar.update(done - bar.n)

    def close() -> None:
        for bar in bars.values():
            bar.close()

    return progress, close


def _emit_json(payload: dict[str, Any]) -> None:
    print(json.dumps(payload, indent=2, allow_nan=False, default=str))


def upload_main(argv: Sequence[str] | None = None) -> int:
    """Entry point of `upload-mission`."""
    parser = argparse.ArgumentParser(
        prog="upload-mission",
        description="Upload a mission (.plan or .waypoints) to an autopilot over MAVLink and "
                    "verify it by reading it back.",
        epilog=_EPILOG_UPLOAD,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("mission", help="mission file: QGroundControl .plan or QGC WPL 110 "
                                        ".waypoints")
    _link_options(parser)
    parser.add_argument("--no-verify", action="store_true",
                        help="skip reading the mission back (success = the vehicle's ACK)")
    parser.add_argument("--no-restore", action="store_true",
                        help="do not read the vehicle's mission first, nor put it back if the "
                             "upload fails (a failed upload may then leave a partial mission)")
    args = parser.parse_args(argv)

    def body() -> int:
        from planner.mavlink.plan_file import load_mission

        try:
            plan = load_mission(args.mission, autopilot=args.autopilot)
        except MissionFileError as exc:
            if args.json:
                _emit_json({"ok": False, "error": str(exc), "exit_code": 2})
            raise
        from planner.mavlink.fence import rally_return
        from planner.mavlink.upload import MissionMismatch, UploadFailed, upload_mission

        rally = rally_return(plan)
        if rally is not None and not args.json:
            print(f"warning: {args.mission}: {rally}", file=sys.stderr)
        progress, close = _progress_bars(not args.json)
        try:
            report = upload_mission(
                args.connect, plan, timeout_s=args.timeout, retries=args.retries,
                verify=not args.no_verify, restore=not args.no_restore,
                heartbeat_timeout_s=args.heartbeat_timeout, baud=args.baud,
                progress=progress,
            )
        except PlannerError as exc:
            close()
            if args.json:
                code = 2 if isinstance(exc, MissionFileError) else 1
                payload: dict[str, Any] = {"ok": False, "error": str(exc), "exit_code": code}
                if isinstance(exc, MissionMismatch):
                    payload["report"] = exc.report.to_dict()
                if isinstance(exc, UploadFailed):
                    payload["restore"] = exc.restore
                _emit_json(payload)
            raise
        close()
        if not args.json:
            for warning in report.warnings:
                print(f"warning: {warning}", file=sys.stderr)
        if args.json:
            _emit_json({"ok": True, "mission": args.mission, "exit_code": 0,
                        "report": report.to_dict(),
                        "warnings": [] if rally is None else [rally]})
        else:
            check = ("read back and verified" if report.verified
                     else "not verified (--no-verify)")
            extra = "".join(f" + {n} {what}" for n, what in (
                (report.fence_items_sent, "fence items"),
                (report.rally_items_sent, "rally points")) if n)
            print(f"uploaded {report.items_sent} items{extra} from {args.mission} to system "
                  f"{report.target_system}/{report.target_component} "
                  f"({report.vehicle_autopilot}, {report.dialect} layout): "
                  f"{report.ack or 'ACK lost'}; {check}; {report.resends} resends")
            for note in report.notes:
                print(f"note: {note}")
        return EXIT_OK if report.ok else EXIT_FAIL

    return run_guarded(body, bad_input=(MissionFileError,))


def download_main(argv: Sequence[str] | None = None) -> int:
    """Entry point of `download-mission`."""
    parser = argparse.ArgumentParser(
        prog="download-mission",
        description="Download the mission held by an autopilot over MAVLink and save it as "
                    ".plan or .waypoints.",
        epilog=_EPILOG_DOWNLOAD,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    _link_options(parser)
    parser.add_argument("-o", "--output", required=True, metavar="FILE",
                        help="output file; .plan (QGroundControl) or .waypoints")
    args = parser.parse_args(argv)

    def body() -> int:
        from pathlib import Path

        ext = Path(args.output).suffix.lower()
        if ext not in (".plan", ".waypoints"):
            exc = MissionFileError(f"{args.output}: unknown extension {ext or '(none)'!r}; "
                                   "use .plan or .waypoints")
            if args.json:
                _emit_json({"ok": False, "error": str(exc), "exit_code": 2})
            raise exc
        from planner.mavlink.plan_file import save_mission
        from planner.mavlink.upload import download_mission

        progress, close = _progress_bars(not args.json)
        notes: list[str] = []
        try:
            plan = download_mission(
                args.connect, autopilot=args.autopilot, timeout_s=args.timeout,
                retries=args.retries, heartbeat_timeout_s=args.heartbeat_timeout,
                baud=args.baud, progress=progress, notes=notes,
            )
            close()
            if ext == ".waypoints" and (plan.fence_circles or plan.fence_polygons
                                        or plan.rally_points):
                from dataclasses import replace

                notes.append(f"{args.output}: the .waypoints format has no place for the "
                             f"vehicle's geofence ({len(plan.fence_circles)} circles, "
                             f"{len(plan.fence_polygons)} polygons) and "
                             f"{len(plan.rally_points)} rally points; save as .plan to "
                             "keep them")
                plan = replace(plan, fence_circles=(), fence_polygons=(), rally_points=())
            save_mission(plan, args.output)
        except PlannerError as exc:
            close()
            if args.json:
                code = 2 if isinstance(exc, MissionFileError) else 1
                _emit_json({"ok": False, "error": str(exc), "exit_code": code})
            raise
        fence = len(plan.fence_circles) + len(plan.fence_polygons)
        if args.json:
            _emit_json({"ok": True, "output": args.output, "exit_code": 0,
                        "autopilot": plan.autopilot, "items": len(plan.items),
                        "fences": fence, "rally_points": len(plan.rally_points),
                        "notes": notes,
                        "home": [plan.home.lat_deg, plan.home.lon_deg, plan.home.alt_amsl_m]})
        else:
            print(f"downloaded {len(plan.items)} items, {fence} geofence shapes and "
                  f"{len(plan.rally_points)} rally points ({plan.autopilot} layout) to "
                  f"{args.output}")
            for note in notes:
                print(f"note: {note}")
        return EXIT_OK

    return run_guarded(body, bad_input=(MissionFileError,))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(upload_main())
