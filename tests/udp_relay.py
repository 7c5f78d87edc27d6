"""A fault-injecting UDP relay for loopback tests (independent of the planner).

    client <-> 127.0.0.1:relay.port  [relay]  -> 127.0.0.1:server_port <-> server

Each direction has its own seeded RNG and drops, duplicates or reorders (holds a packet
back until the next one in that direction, or 50 ms) a fixed share of datagrams.
`spare_heartbeats` lets MAVLink HEARTBEAT (msgid 0) through untouched, so a test can
cut only the mission protocol. `outage(msgid, count, duration_s, direction)` cuts the
link (both directions, heartbeats too) for `duration_s` once `count` datagrams of message
`msgid` have passed in `direction` ("up": client -> server, "down", or None: either), to
break a transfer part way. The relay runs on a daemon thread and stops
by itself after `lifetime_s`.
"""

from __future__ import annotations

import random
import select
import socket
import threading
import time
from dataclasses import dataclass, field

_HOLD_S = 0.05


def mavlink_msgid(datagram: bytes) -> int | None:
    """The message id of the first MAVLink frame in a datagram (v1 or v2), else None."""
    if len(datagram) >= 10 and datagram[0] == 0xFD:
        return datagram[7] | datagram[8] << 8 | datagram[9] << 16
    if len(datagram) >= 6 and datagram[0] == 0xFE:
        return datagram[5]
    return None


@dataclass
class DirectionStats:
    """Counters of one direction."""

    seen: int = 0
    dropped: int = 0
    duplicated: int = 0
    reordered: int = 0


@dataclass
class _Direction:
    rng: random.Random
    stats: DirectionStats = field(default_factory=DirectionStats)
    held: bytes | None = None
    held_until: float = 0.0


class FaultyRelay:
    """Relay UDP datagrams between one client and a server on loopback, with faults."""

    def __init__(self, server_port: int, *, drop: float = 0.0, duplicate: float = 0.0,
                 reorder: float = 0.0, seed: int = 0, spare_heartbeats: bool = False,
                 lifetime_s: float = 300.0) -> None:
        for name, p in (("drop", drop), ("duplicate", duplicate), ("reorder", reorder)):
            if not 0.0 <= p <= 1.0:
                raise ValueError(f"{name} must be a probability in [0, 1], got {p}")
        self.server_addr = ("127.0.0.1", server_port)
        self.drop, self.duplicate, self.reorder = drop, duplicate, reorder
        self.spare_heartbeats = spare_heartbeats
        self.lifetime_s = lifetime_s
        self.up = _Direction(random.Random(seed * 2 + 1))  # client -> server
        self.down = _Direction(random.Random(seed * 2 + 2))  # server -> client
        self._front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._front.bind(("127.0.0.1", 0))
        self._back = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._back.bind(("127.0.0.1", 0))
        self.port: int = self._front.getsockname()[1]
        self._client: tuple[str, int] | None = None
        self._outage: tuple[int, int, float, str | None] | None = None
        self._outage_seen = 0
        self._outage_until = 0.0
        self.outages = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="faulty-relay", daemon=True)

    def __enter__(self) -> FaultyRelay:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Stop the thread and close both sockets."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)
        self._front.close()
        self._back.close()

    def outage(self, msgid: int, count: int, duration_s: float,
               direction: str | None = None) -> None:
        """Cut both directions for `duration_s` after `count` datagrams of `msgid`."""
        if direction not in (None, "up", "down"):
            raise ValueError(f"direction must be 'up', 'down' or None, got {direction!r}")
        self._outage = (msgid, count, duration_s, direction)
        self._outage_seen = 0

    def _in_outage(self, direction: _Direction, data: bytes) -> bool:
        now = time.monotonic()
        if now < self._outage_until:
            return True
        name = "up" if direction is self.up else "down"
        if (self._outage is not None and mavlink_msgid(data) == self._outage[0]
                and self._outage[3] in (None, name)):
            self._outage_seen += 1
            if self._outage_seen == self._outage[1]:
                self._outage_until = now + self._outage[2]
                self._outage = None
                self.outages += 1
                return True
        return False

    def _send(self, direction: _Direction, data: bytes) -> None:
        if direction is self.up:
            self._back.sendto(data, self.server_addr)
        elif self._client is not None:
            self._front.sendto(data, self._client)

    def _forward(self, direction: _Direction, data: bytes) -> None:
        st = direction.stats
        st.seen += 1
        if self._in_outage(direction, data):
            st.dropped += 1
            return
        if self.spare_heartbeats and mavlink_msgid(data) == 0:
            self._send(direction, data)
            return
        rng = direction.rng
        if rng.random() < self.drop:
            st.dropped += 1
            return
        copies = 2 if rng.random() < self.duplicate else 1
        st.duplicated += copies - 1
        if direction.held is None and rng.random() < self.reorder:
            st.reordered += 1
            direction.held = data
            direction.held_until = time.monotonic() + _HOLD_S
            return
        for _ in range(copies):
            self._send(direction, data)
        self._release(direction)

    def _release(self, direction: _Direction) -> None:
        if direction.held is not None:
            data, direction.held = direction.held, None
            self._send(direction, data)

    def _run(self) -> None:
        deadline = time.monotonic() + self.lifetime_s
        while not self._stop.is_set() and time.monotonic() < deadline:
            try:
                ready, _, _ = select.select([self._front, self._back], [], [], 0.01)
            except (OSError, ValueError):
                return
            now = time.monotonic()
            for d in (self.up, self.down):
                if d.held is not None and now >= d.held_until:
                    self._release(d)
            for sock in ready:
                try:
                    data, addr = sock.recvfrom(65535)
                except OSError:
                    continue
                if sock is self._front:
                    self._client = addr
                    self._forward(self.up, data)
                else:
                    self._forward(self.down, data)
