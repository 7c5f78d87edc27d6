"""A minimal PX4 ULog writer for tests, written from the ULog file format spec
(docs.px4.io, dev_log/ulog_file_format): header, flag bits, formats, subscriptions, data
and logged strings. It writes what `planner.flown.logs.read_ulog` reads through pyulog, so
a reader test does not read what the same library wrote.

Topics are given as uORB field lists in PX4's types (msg/*.msg); every topic has a
uint64 `timestamp` (us since boot) first.
"""

from __future__ import annotations

import struct
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

MAGIC = b"ULog\x01\x12\x35"
_PACK = {"uint8_t": "B", "int8_t": "b", "uint16_t": "H", "int16_t": "h", "uint32_t": "I",
         "int32_t": "i", "uint64_t": "Q", "int64_t": "q", "float": "f", "double": "d",
         "bool": "?"}

# The fields read_ulog reads, in PX4's types (VehicleStatus.msg, MissionResult.msg, ...)
PX4_TOPICS: dict[str, tuple[tuple[str, str], ...]] = {
    "vehicle_status": (("uint8_t", "arming_state"), ("uint8_t", "nav_state")),
    "home_position": (("double", "lat"), ("double", "lon"), ("float", "alt"),
                      ("bool", "valid_hpos")),
    "mission_result": (("int32_t", "seq_reached"), ("uint16_t", "seq_current"),
                       ("uint16_t", "seq_total"), ("bool", "finished")),
    "vehicle_local_position": (("float", "x"), ("float", "y"), ("float", "z"),
                               ("float", "vx"), ("float", "vy"), ("float", "vz")),
    "vehicle_global_position": (("double", "lat"), ("double", "lon"), ("float", "alt")),
    "vehicle_land_detected": (("bool", "landed"),),
    "battery_status": (("float", "voltage_v"), ("float", "current_a"),
                       ("float", "discharged_mah")),
}


def _message(kind: bytes, payload: bytes) -> bytes:
    return struct.pack("<HB", len(payload), kind[0]) + payload


@dataclass
class ULogWriter:
    """Collects topics' rows and logged strings; `write(path)` writes the file."""

    topics: Mapping[str, Sequence[tuple[str, str]]] = field(
        default_factory=lambda: dict(PX4_TOPICS))
    rows: list[tuple[int, str, Mapping[str, Any]]] = field(default_factory=list)
    texts: list[tuple[int, str]] = field(default_factory=list)

    def add(self, topic: str, timestamp_us: int, **values: Any) -> None:
        """One message of `topic` at `timestamp_us`; missing fields are 0."""
        self.rows.append((int(timestamp_us), topic, values))

    def text(self, timestamp_us: int, message: str) -> None:
        """A logged string (PX4_INFO), level 6 (info)."""
        self.texts.append((int(timestamp_us), message))

    def write(self, path: Path, *, sys_name: str = "PX4") -> None:
        out = bytearray(MAGIC + b"\x01" + struct.pack("<Q", 0))
        out += _message(b"B", bytes(16) + struct.pack("<3Q", 0, 0, 0))
        key = b"char[%d] sys_name" % len(sys_name)
        out += _message(b"I", bytes([len(key)]) + key + sys_name.encode())
        ids: dict[str, int] = {}
        for i, (name, fields) in enumerate(self.topics.items()):
            fmt = f"{name}:uint64_t timestamp;" + "".join(f"{t} {f};" for t, f in fields)
            out += _message(b"F", fmt.encode())
            ids[name] = i
        for name, i in ids.items():
            out += _message(b"A", struct.pack("<BH", 0, i) + name.encode())
        events: list[tuple[int, int, bytes]] = []
        for k, (t, name, values) in enumerate(self.rows):
            fields = self.topics[name]
            packed = struct.pack("<HQ", ids[name], t) + b"".join(
                struct.pack("<" + _PACK[typ], values.get(f, 0)) for typ, f in fields)
            events.append((t, k, _message(b"D", packed)))
        for k, (t, message) in enumerate(self.texts):
            events.append((t, len(self.rows) + k,
                           _message(b"L", struct.pack("<BQ", ord("6"), t) + message.encode())))
        for _, _, msg in sorted(events):
            out += msg
        path.write_bytes(bytes(out))
