"""A vehicle-side mission peer: MAVSDK's MissionRawServer, run as a subprocess by tests.

Usage: python tests/mavsdk_server.py --port PORT [--lifetime-s S]

Listens with MAVSDK on udpin://127.0.0.1:PORT as system 1 / component 1 (autopilot)
and prints one JSON object per line on stdout:

    {"event": "ready", "port": PORT, "mavsdk": "<version>"}
    {"event": "mission", "result": "SUCCESS", "items": [{"seq": 0, ...}, ...]}
    {"event": "clear_all", "mission_type": N}

It ends by itself after --lifetime-s seconds, or as soon as stdin closes, so a test
that dies cannot leave it running. Independent of the planner: it imports only MAVSDK.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import sys
import threading
from typing import Any

ITEM_FIELDS = ("seq", "frame", "command", "current", "autocontinue", "param1", "param2",
               "param3", "param4", "x", "y", "z", "mission_type")


def emit(obj: dict[str, Any]) -> None:
    """Print one JSON line and flush (the test reads it line by line)."""
    sys.stdout.write(json.dumps(obj, allow_nan=True) + "\n")
    sys.stdout.flush()


def _watch_stdin(loop: asyncio.AbstractEventLoop, done: asyncio.Event) -> None:
    # Blocking read on a thread: EOF means the parent went away.
    sys.stdin.read()
    loop.call_soon_threadsafe(done.set)


async def serve(port: int, lifetime_s: float) -> None:
    """Run the MissionRawServer until stdin closes or the lifetime ends."""
    from mavsdk import Configuration
    from mavsdk.asyncio import Mavsdk as AsyncMavsdk
    from mavsdk.asyncio.plugins.mission_raw_server import MissionRawServerAsync

    cfg = Configuration.create_manual(1, 1, True)
    mv = AsyncMavsdk(cfg)
    await mv.add_any_connection(f"udpin://127.0.0.1:{port}")
    component = await mv.server_component()
    server = MissionRawServerAsync(component)
    emit({"event": "ready", "port": port, "mavsdk": await mv.version()})

    async def missions() -> None:
        async for result, plan in server.subscribe_incoming_mission():
            items = [{f: getattr(it, f) for f in ITEM_FIELDS} for it in plan.mission_items]
            emit({"event": "mission", "result": getattr(result, "name", str(result)),
                  "items": items})

    async def clears() -> None:
        async for mission_type in server.subscribe_clear_all():
            emit({"event": "clear_all", "mission_type": int(mission_type)})

    done = asyncio.Event()
    loop = asyncio.get_running_loop()
    threading.Thread(target=_watch_stdin, args=(loop, done), daemon=True).start()
    tasks = [asyncio.create_task(missions()), asyncio.create_task(clears())]
    try:
        await asyncio.wait_for(done.wait(), timeout=lifetime_s)
    except TimeoutError:
        pass
    finally:
        for t in tasks:
            t.cancel()
        emit({"event": "exit"})


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--port", type=int, required=True, help="UDP port to listen on")
    parser.add_argument("--lifetime-s", type=float, default=120.0,
                        help="exit after this many seconds (default 120)")
    args = parser.parse_args()
    asyncio.run(serve(args.port, args.lifetime_s))
    return 0


if __name__ == "__main__":
    sys.exit(main())
