"""Small whole-flight logs for the damage and fuzz tests, cut from flight B's fixtures.

`small_tlog()` keeps every message of flight B's tlog but most of its positions, mission
progress and heartbeats; `small_dataflash()` keeps the FMT, MSG, EV, CMD and ORGN records
of its dataflash log and one POS and XKF1 in 40. Both are ~15 KB, still a whole
mission (take-off to disarm), and read in milliseconds. Each returns the bytes and where
each message starts (its boundaries), to cut a log at every one of them.
"""

from __future__ import annotations

import contextlib
import functools
import io
import lzma
import os
import tempfile
from pathlib import Path

DATA = Path(__file__).resolve().parent / "data" / "flightlogs"
_THIN = {"GLOBAL_POSITION_INT": 60, "MISSION_CURRENT": 30, "HEARTBEAT": 5, "POS": 40,
         "XKF1": 40}


@functools.cache
def small_tlog() -> tuple[bytes, tuple[int, ...]]:
    """(bytes, start offset of each message) of a thinned copy of sitl-B.tlog."""
    from pymavlink import mavutil

    raw = (DATA / "sitl-B.tlog").read_bytes()
    log = mavutil.mavlogfile(str(DATA / "sitl-B.tlog"))
    seen: dict[str, int] = {}
    out, starts = bytearray(), []
    try:
        while True:
            start = log.f.tell()
            msg = log.recv_msg()
            if msg is None:
                break
            kind = msg.get_type()
            seen[kind] = seen.get(kind, 0) + 1
            if (seen[kind] - 1) % _THIN.get(kind, 1) == 0:
                starts.append(len(out))
                out += raw[start:log.f.tell()]
    finally:
        log.close()
    return bytes(out), tuple(starts)


@functools.cache
def small_dataflash() -> tuple[bytes, tuple[int, ...]]:
    """(bytes, start offset of each record) of a thinned copy of sitl-B.bin.xz."""
    from pymavlink import DFReader

    raw = lzma.decompress((DATA / "sitl-B.bin.xz").read_bytes())
    fd, name = tempfile.mkstemp(suffix=".bin", prefix="small-dataflash-")
    plain = Path(name)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(raw)
        with contextlib.redirect_stdout(io.StringIO()):
            log = DFReader.DFReader_binary(str(plain))
        records = []
        for mtype, offsets in enumerate(log.offsets):
            if not offsets or mtype not in log.formats:
                continue
            name, length = log.formats[mtype].name, log.formats[mtype].len
            keep = _THIN.get(name, 1)
            records += [(ofs, length) for k, ofs in enumerate(offsets) if k % keep == 0]
        log.close()
    finally:
        plain.unlink()
    out, starts = bytearray(), []
    for ofs, length in sorted(records):
        starts.append(len(out))
        out += raw[ofs:ofs + length]
    return bytes(out), tuple(starts)
