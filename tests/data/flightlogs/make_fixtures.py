"""Make the small flight-log fixtures of this folder from whole SITL logs.

A tlog is cut down to the vehicle's messages the reader uses (each record keeps its
recorder timestamp and the message bytes as pymavlink wrote them); a dataflash log to
the FMT records and the MSG, EV, POS, CMD, ORGN, BAT and primary-core XKF1 messages,
re-packed by DFReader itself, then xz-compressed. The times the reader gives are
unchanged (tests/test_flightlog.py checks both against the whole logs' result.json).

    python tests/data/flightlogs/make_fixtures.py NAME.tlog|NAME.bin|NAME.bin.xz ... -o DIR
"""

from __future__ import annotations

import argparse
import lzma
import os
import struct
import sys
import tempfile
from pathlib import Path

TLOG_TYPES = {"HEARTBEAT", "GLOBAL_POSITION_INT", "STATUSTEXT", "MISSION_CURRENT",
              "MISSION_ITEM_REACHED", "EXTENDED_SYS_STATE", "MISSION_ITEM_INT",
              "HOME_POSITION", "BATTERY_STATUS"}
DATAFLASH_TYPES = {"MSG", "EV", "POS", "CMD", "ORGN", "XKF1", "BAT"}


def filter_tlog(src: Path, dst: Path) -> None:
    """Keep the vehicle's (sysid 1) messages of TLOG_TYPES, with their timestamps."""
    from pymavlink import mavutil

    log = mavutil.mavlink_connection(str(src))
    with open(dst, "wb") as out:
        while (msg := log.recv_msg()) is not None:
            if msg.get_type() in TLOG_TYPES and msg.get_srcSystem() == 1:
                out.write(struct.pack(">Q", int(msg._timestamp * 1e6)) + msg.get_msgbuf())
    log.close()


def filter_dataflash(src: Path, dst: Path) -> None:
    """Keep FMT and DATAFLASH_TYPES (XKF1 of core 0 only), xz-compressed."""
    from pymavlink import DFReader

    plain = src
    tmp = None
    if src.name.endswith(".xz"):
        fd, tmp = tempfile.mkstemp(suffix=".bin")
        os.write(fd, lzma.decompress(src.read_bytes()))
        os.close(fd)
        plain = Path(tmp)
    log = DFReader.DFReader_binary(str(plain))
    chunks = []
    for fmt in log.formats.values():
        if fmt.name in DATAFLASH_TYPES or fmt.name == "FMT":
            chunks.append(log.make_format_msgbuf(fmt))
    while (msg := log.recv_match(type=sorted(DATAFLASH_TYPES))) is not None:
        if msg.get_type() == "XKF1" and msg.C != 0:
            continue
        chunks.append(msg.get_msgbuf())
    log.close()
    if tmp is not None:
        os.unlink(tmp)
    dst.write_bytes(lzma.compress(b"".join(chunks), preset=9))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("logs", nargs="+", type=Path)
    p.add_argument("-o", "--out", type=Path, default=Path(__file__).parent)
    args = p.parse_args(argv)
    for src in args.logs:
        if src.name.endswith(".tlog"):
            filter_tlog(src, args.out / src.name)
        else:
            stem = src.name.split(".")[0]
            filter_dataflash(src, args.out / f"{stem}.bin.xz")
    return 0


if __name__ == "__main__":
    sys.exit(main())
