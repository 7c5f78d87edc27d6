"""Mission upload, download and read-back verification over MAVLink 2 (pymavlink).

The ground-station side of the MAVLink mission protocol
(https://mavlink.io/en/services/mission.html): MISSION_COUNT, answer MISSION_REQUEST_INT
(and the deprecated MISSION_REQUEST) with MISSION_ITEM_INT until MISSION_ACK; download
with MISSION_REQUEST_LIST -> MISSION_COUNT -> MISSION_REQUEST_INT -> MISSION_ITEM_INT ->
MISSION_ACK. Every wait is bounded: `timeout_s` per message, `retries` resends.

This module (with `planner.cli`) is the only place that touches the network.
"""

from __future__ import annotations

import contextlib
import math
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

# MAVLink 2 is needed for mission_type and MISSION_ITEM_INT extensions; pymavlink picks
# the protocol version from this variable when it loads a dialect.
os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil

if getattr(mavutil.mavlink, "WIRE_PROTOCOL_VERSION", "1.0") != "2.0":
    mavutil.set_dialect("ardupilotmega")

from planner.errors import UploadError
from planner.mavlink.plan_file import (
    GLOBAL_FRAMES,
    LOCAL_FRAMES,
    Autopilot,
    MissionPlan,
    WireItem,
    from_mavlink_items,
    to_mavlink_items,
)

mav = mavutil.mavlink

GCS_SYSTEM_ID = 255
GCS_COMPONENT_ID = mav.MAV_COMP_ID_MISSIONPLANNER
DEFAULT_TIMEOUT_S = 1.5  # the mission protocol's recommended default
DEFAULT_ITEM_TIMEOUT_S = 0.25  # recommended for item requests during download
DEFAULT_RETRIES = 5  # the protocol's recommended maximum
DEFAULT_HEARTBEAT_TIMEOUT_S = 10.0
_HEARTBEAT_PERIOD_S = 1.0
_PARAM_REL_TOL = 1e-6
_PARAM_ABS_TOL = 1e-6
_ALT_TOL_M = 1e-3

ProgressCallback = Callable[[str, int, int], None]
"""progress(stage, done, total); stage is "upload", "verify" or "download"."""

# What each MAV_MISSION_RESULT means for the person at the keyboard.
MISSION_RESULT_MESSAGES: dict[int, str] = {
    mav.MAV_MISSION_ACCEPTED: "mission accepted",
    mav.MAV_MISSION_ERROR: "the vehicle reported a generic mission error",
    mav.MAV_MISSION_UNSUPPORTED_FRAME: (
        "the vehicle does not support an item's coordinate frame"
    ),
    mav.MAV_MISSION_UNSUPPORTED: "the vehicle does not support a mission command in the plan",
    mav.MAV_MISSION_NO_SPACE: "the mission has more items than the vehicle can store",
    mav.MAV_MISSION_INVALID: "the vehicle rejected an item as invalid (one of its parameters)",
    mav.MAV_MISSION_INVALID_PARAM1: "the vehicle rejected param1 of an item",
    mav.MAV_MISSION_INVALID_PARAM2: "the vehicle rejected param2 of an item",
    mav.MAV_MISSION_INVALID_PARAM3: "the vehicle rejected param3 of an item",
    mav.MAV_MISSION_INVALID_PARAM4: "the vehicle rejected param4 of an item",
    mav.MAV_MISSION_INVALID_PARAM5_X: "the vehicle rejected param5 (x / latitude) of an item",
    mav.MAV_MISSION_INVALID_PARAM6_Y: "the vehicle rejected param6 (y / longitude) of an item",
    mav.MAV_MISSION_INVALID_PARAM7: "the vehicle rejected param7 (z / altitude) of an item",
    mav.MAV_MISSION_INVALID_SEQUENCE: (
        "the vehicle received an item out of sequence and gave up"
    ),
    mav.MAV_MISSION_DENIED: (
        "the vehicle refused the mission operation (busy, armed, or not accepting commands)"
    ),
    mav.MAV_MISSION_OPERATION_CANCELLED: "the vehicle cancelled the mission operation",
}


def mission_result_message(code: int) -> str:
    """A one-line explanation of a MAV_MISSION_RESULT code, naming the code."""
    entry = mav.enums["MAV_MISSION_RESULT"].get(code)
    name = entry.name if entry is not None and code in MISSION_RESULT_MESSAGES else None
    text = MISSION_RESULT_MESSAGES.get(code, "the vehicle sent an unknown mission result")
    return f"{text} ({name or f'MAV_MISSION_RESULT {code}'})"


class MissionMismatch(UploadError):
    """The read-back mission differs from the one sent; `report` holds the details."""

    def __init__(self, message: str, report: UploadReport) -> None:
        super().__init__(message)
        self.report = report


@dataclass(frozen=True)
class UploadReport:
    """What an upload did: link counters, the vehicle's answer and the verification."""

    conn_url: str
    target_system: int
    target_component: int
    vehicle_autopilot: str
    dialect: str
    items_sent: int
    item_requests: int
    repeated_requests: int
    resends: int
    ack: str | None
    verified: bool | None
    mismatches: tuple[str, ...] = ()
    upload_s: float = 0.0
    verify_s: float = 0.0
    notes: tuple[str, ...] = field(default=())

    @property
    def ok(self) -> bool:
        """True when the vehicle accepted (or verifiably holds) the mission."""
        return not self.mismatches and (self.ack == "MAV_MISSION_ACCEPTED" or bool(self.verified))

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (for --json)."""
        d = asdict(self)
        d["mismatches"] = list(self.mismatches)
        d["notes"] = list(self.notes)
        d["ok"] = self.ok
        return d


# --------------------------------------------------------------------------- the link


def _autopilot_name(code: int) -> str:
    entry = mav.enums["MAV_AUTOPILOT"].get(code)
    return entry.name if entry is not None else f"MAV_AUTOPILOT {code}"


class _Link:
    """A pymavlink connection bound to one vehicle (system/component from its heartbeat)."""

    def __init__(self, conn_url: str, *, baud: int, heartbeat_timeout_s: float) -> None:
        self.url = conn_url
        try:
            self.conn = mavutil.mavlink_connection(
                conn_url, baud=baud, source_system=GCS_SYSTEM_ID,
                source_component=GCS_COMPONENT_ID, autoreconnect=False,
            )
        except Exception as exc:  # pymavlink raises OSError, SerialException, ValueError...
            raise UploadError(f"cannot open connection {conn_url!r}: {exc}") from None
        self.conn.mav.srcSystem = GCS_SYSTEM_ID
        self.conn.mav.srcComponent = GCS_COMPONENT_ID
        self._next_heartbeat = 0.0
        try:
            hb = self._wait_heartbeat(heartbeat_timeout_s)
        except BaseException:
            self.close()
            raise
        self.target_system = hb.get_srcSystem()
        self.target_component = hb.get_srcComponent()
        self.autopilot_code = int(hb.autopilot)

    def close(self) -> None:
        # Closing a broken link must not mask the real error.
        with contextlib.suppress(Exception):
            self.conn.close()

    def _heartbeat(self, now: float) -> None:
        # Our own heartbeat lets udpin-style peers learn where to answer.
        if now >= self._next_heartbeat:
            self.conn.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0,
                                         mav.MAV_STATE_ACTIVE)
            self._next_heartbeat = now + _HEARTBEAT_PERIOD_S

    def _wait_heartbeat(self, timeout_s: float) -> Any:
        deadline = time.monotonic() + timeout_s
        while True:
            now = time.monotonic()
            if now >= deadline:
                raise UploadError(
                    f"no heartbeat from {self.url} within {timeout_s:g} s; "
                    "is the autopilot running and the URL right?"
                )
            self._heartbeat(now)
            msg = self.conn.recv_match(type="HEARTBEAT", blocking=True,
                                       timeout=min(0.2, deadline - now))
            if msg is None or msg.get_srcSystem() == GCS_SYSTEM_ID:
                continue
            if msg.autopilot == mav.MAV_AUTOPILOT_INVALID or msg.type == mav.MAV_TYPE_GCS:
                continue  # another ground station, not a vehicle
            return msg

    def recv(self, types: Sequence[str], timeout_s: float) -> Any:
        """The next mission-protocol message of `types` from the vehicle to us, or None."""
        deadline = time.monotonic() + timeout_s
        while True:
            now = time.monotonic()
            if now >= deadline:
                return None
            self._heartbeat(now)
            msg = self.conn.recv_match(type=list(types), blocking=True,
                                       timeout=min(0.2, deadline - now))
            if msg is None:
                continue
            if (msg.get_srcSystem(), msg.get_srcComponent()) != (
                self.target_system, self.target_component
            ):
                continue
            if getattr(msg, "target_system", 0) not in (0, GCS_SYSTEM_ID):
                continue
            if getattr(msg, "mission_type", 0) != mav.MAV_MISSION_TYPE_MISSION:
                continue
            return msg

    # Senders -------------------------------------------------------------------------

    def send_count(self, count: int) -> None:
        self.conn.mav.mission_count_send(self.target_system, self.target_component, count,
                                         mav.MAV_MISSION_TYPE_MISSION)

    def send_item(self, w: WireItem) -> None:
        self.conn.mav.mission_item_int_send(
            self.target_system, self.target_component, w.seq, w.frame, w.command, w.current,
            w.autocontinue, w.param1, w.param2, w.param3, w.param4, w.x, w.y, w.z,
            w.mission_type,
        )

    def send_ack(self, result: int) -> None:
        self.conn.mav.mission_ack_send(self.target_system, self.target_component, result,
                                       mav.MAV_MISSION_TYPE_MISSION)

    def send_request_list(self) -> None:
        self.conn.mav.mission_request_list_send(self.target_system, self.target_component,
                                                mav.MAV_MISSION_TYPE_MISSION)

    def send_request(self, seq: int) -> None:
        self.conn.mav.mission_request_int_send(self.target_system, self.target_component, seq,
                                               mav.MAV_MISSION_TYPE_MISSION)


def _dialect_of(link: _Link, autopilot: Autopilot | None) -> Autopilot:
    if autopilot is not None:
        return autopilot
    # Only ArduPilot keeps home at sequence 0; PX4 and others start with the first item.
    return "ardupilot" if link.autopilot_code == mav.MAV_AUTOPILOT_ARDUPILOTMEGA else "px4"


# --------------------------------------------------------------------------- protocol


@dataclass
class _UploadStats:
    requests: int = 0
    repeated: int = 0
    resends: int = 0
    ack: str | None = None
    ack_lost: bool = False


def _send_items(link: _Link, wire: Sequence[WireItem], *, timeout_s: float, retries: int,
                progress: ProgressCallback | None) -> _UploadStats:
    """Run one upload transaction; returns counters. Raises UploadError on failure.

    When the vehicle requested every item but its final MISSION_ACK never arrived, the
    stats say `ack_lost` instead of raising, so that a read-back can decide.
    """
    count = len(wire)
    stats = _UploadStats()
    link.send_count(count)
    answered: set[int] = set()
    last_sent: int | None = None  # None: still waiting for the first request
    misses = 0
    types = ("MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK")
    while True:
        msg = link.recv(types, timeout_s)
        if msg is None:
            misses += 1
            if misses > retries:
                if last_sent is None:
                    raise UploadError(
                        f"no answer to MISSION_COUNT from the vehicle after {retries} resends "
                        f"({timeout_s:g} s each); the link may be one-way or too lossy"
                    )
                if len(answered) == count and last_sent == count - 1:
                    stats.ack_lost = True
                    return stats
                raise UploadError(
                    f"upload stalled after item {last_sent} of {count}: no request or "
                    f"MISSION_ACK within {retries} resends ({timeout_s:g} s each)"
                )
            stats.resends += 1
            if last_sent is None:
                link.send_count(count)
            else:
                link.send_item(wire[last_sent])
            continue
        kind = msg.get_type()
        if kind == "MISSION_ACK":
            if msg.type == mav.MAV_MISSION_ACCEPTED:
                if count == 0 or count - 1 in answered:
                    stats.ack = mav.enums["MAV_MISSION_RESULT"][msg.type].name
                    return stats
                continue  # a stale ACK (duplicate of an earlier transaction): not for us
            raise UploadError(f"upload rejected: {mission_result_message(msg.type)}")
        seq = int(msg.seq)
        if not 0 <= seq < count:
            link.send_ack(mav.MAV_MISSION_INVALID_SEQUENCE)
            raise UploadError(
                f"the vehicle requested item {seq} of a {count}-item mission; upload cancelled"
            )
        misses = 0
        stats.requests += 1
        if seq in answered:
            stats.repeated += 1
        answered.add(seq)
        link.send_item(wire[seq])
        last_sent = seq
        if progress is not None:
            progress("upload", len(answered), count)


def _wire_from_msg(msg: Any) -> WireItem:
    if msg.get_type() == "MISSION_ITEM":  # deprecated float form: re-encode as _INT
        frame = int(msg.frame)
        scale = 1e7 if frame in GLOBAL_FRAMES else 1e4 if frame in LOCAL_FRAMES else 1.0
        x, y = round(msg.x * scale), round(msg.y * scale)
    else:
        x, y = int(msg.x), int(msg.y)
    return WireItem(
        seq=int(msg.seq), frame=int(msg.frame), command=int(msg.command),
        current=int(msg.current), autocontinue=int(msg.autocontinue),
        param1=float(msg.param1), param2=float(msg.param2), param3=float(msg.param3),
        param4=float(msg.param4), x=x, y=y, z=float(msg.z),
        mission_type=int(getattr(msg, "mission_type", 0)),
    )


def _receive_items(link: _Link, *, timeout_s: float, item_timeout_s: float, retries: int,
                   progress: ProgressCallback | None, stage: str) -> tuple[list[WireItem], int]:
    """Run one download transaction; returns (items, resends). Raises UploadError."""
    resends = 0
    link.send_request_list()
    misses = 0
    while True:
        msg = link.recv(("MISSION_COUNT", "MISSION_ACK"), timeout_s)
        if msg is None:
            misses += 1
            if misses > retries:
                raise UploadError(
                    f"no MISSION_COUNT from the vehicle after {retries} resends of "
                    f"MISSION_REQUEST_LIST ({timeout_s:g} s each)"
                )
            resends += 1
            link.send_request_list()
            continue
        if msg.get_type() == "MISSION_ACK":
            if msg.type == mav.MAV_MISSION_ACCEPTED:
                continue  # stale acceptance of the previous upload
            raise UploadError(f"download refused: {mission_result_message(msg.type)}")
        count = int(msg.count)
        break
    items: list[WireItem] = []
    types = ("MISSION_ITEM_INT", "MISSION_ITEM", "MISSION_ACK")
    for seq in range(count):
        link.send_request(seq)
        misses = 0
        while True:
            msg = link.recv(types, item_timeout_s)
            if msg is None:
                misses += 1
                if misses > retries:
                    raise UploadError(
                        f"download stalled at item {seq} of {count}: no MISSION_ITEM_INT "
                        f"after {retries} resends ({item_timeout_s:g} s each)"
                    )
                resends += 1
                link.send_request(seq)
                continue
            if msg.get_type() == "MISSION_ACK":
                if msg.type == mav.MAV_MISSION_ACCEPTED:
                    continue
                raise UploadError(f"download aborted by the vehicle at item {seq}: "
                                  f"{mission_result_message(msg.type)}")
            if int(msg.seq) != seq:
                continue  # out-of-order or duplicate item: drop it, keep waiting
            items.append(_wire_from_msg(msg))
            break
        if progress is not None:
            progress(stage, seq + 1, count)
    link.send_ack(mav.MAV_MISSION_ACCEPTED)
    return items, resends


def _same_float(a: float, b: float, *, rel: float, abs_: float) -> bool:
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    return math.isclose(a, b, rel_tol=rel, abs_tol=abs_)


def compare_items(sent: Sequence[WireItem], got: Sequence[WireItem], *,
                  skip_seq0: bool = False) -> list[str]:
    """Differences between sent and read-back items, one line each (empty: they match).

    command, frame, autocontinue and mission_type must be equal; param1..4 equal within
    float32 precision (NaN equals NaN); x/y (degE7) exactly; z within 1e-3 m.
    `current` is not compared (vehicles rewrite it). `skip_seq0` ignores the ArduPilot
    home item, which the vehicle replaces with its own home position.
    """
    problems: list[str] = []
    if len(sent) != len(got):
        problems.append(f"the vehicle holds {len(got)} items, {len(sent)} were sent")
    for s, g in zip(sent, got, strict=False):
        if skip_seq0 and s.seq == 0:
            continue
        where = f"item {s.seq}"
        for name in ("command", "frame", "autocontinue", "mission_type", "x", "y"):
            if getattr(s, name) != getattr(g, name):
                problems.append(f"{where}: {name} sent {getattr(s, name)}, "
                                f"read back {getattr(g, name)}")
        for i, name in enumerate(("param1", "param2", "param3", "param4"), start=1):
            a = float(np.float32(getattr(s, name)))
            b = getattr(g, name)
            if not _same_float(a, b, rel=_PARAM_REL_TOL, abs_=_PARAM_ABS_TOL):
                problems.append(f"{where}: param{i} sent {a!r}, read back {b!r}")
        a = float(np.float32(s.z))
        if not _same_float(a, g.z, rel=0.0, abs_=_ALT_TOL_M):
            problems.append(f"{where}: z sent {a!r}, read back {g.z!r}")
    return problems


# --------------------------------------------------------------------------- public API


def upload_mission(
    conn_url: str,
    plan: MissionPlan,
    *,
    timeout_s: float = DEFAULT_TIMEOUT_S,
    item_timeout_s: float = DEFAULT_ITEM_TIMEOUT_S,
    retries: int = DEFAULT_RETRIES,
    verify: bool = True,
    heartbeat_timeout_s: float = DEFAULT_HEARTBEAT_TIMEOUT_S,
    baud: int = 57600,
    progress: ProgressCallback | None = None,
) -> UploadReport:
    """Upload `plan` to the autopilot at `conn_url` and (by default) read it back.

    `conn_url` is any pymavlink connection string: ``udpin:HOST:PORT``,
    ``udpout:HOST:PORT``, ``tcp:HOST:PORT``, or a serial device (``/dev/ttyUSB0``, with
    `baud`). The plan's own dialect decides the wire layout (ArduPilot: home at seq 0).
    Timeouts are seconds per message; `retries` bounds resends of each message.
    Returns an UploadReport; raises UploadError for no heartbeat, timeouts and vehicle
    rejections (with the MAV_MISSION_RESULT explained), and MissionMismatch when the
    read-back differs from what was sent.
    """
    _check_timing(timeout_s, item_timeout_s, retries, heartbeat_timeout_s)
    wire = to_mavlink_items(plan)
    link = _Link(conn_url, baud=baud, heartbeat_timeout_s=heartbeat_timeout_s)
    try:
        t0 = time.monotonic()
        stats = _send_items(link, wire, timeout_s=timeout_s, retries=retries,
                            progress=progress)
        t1 = time.monotonic()
        notes: list[str] = []
        if stats.ack_lost:
            notes.append("the vehicle's final MISSION_ACK was lost; the read-back decides")
            if not verify:
                raise UploadError(
                    "the vehicle requested every item but its MISSION_ACK never arrived; "
                    "it may or may not hold the new mission (run again without --no-verify)"
                )
        verified: bool | None = None
        mismatches: list[str] = []
        resends = stats.resends
        if verify:
            got, dl_resends = _receive_items(link, timeout_s=timeout_s,
                                             item_timeout_s=item_timeout_s, retries=retries,
                                             progress=progress, stage="verify")
            resends += dl_resends
            skip0 = plan.autopilot == "ardupilot"
            if skip0:
                notes.append("home (seq 0) not compared: ArduPilot replaces it with its own")
            mismatches = compare_items(wire, got, skip_seq0=skip0)
            verified = not mismatches
        report = UploadReport(
            conn_url=conn_url,
            target_system=link.target_system,
            target_component=link.target_component,
            vehicle_autopilot=_autopilot_name(link.autopilot_code),
            dialect=plan.autopilot,
            items_sent=len(wire),
            item_requests=stats.requests,
            repeated_requests=stats.repeated,
            resends=resends,
            ack=stats.ack,
            verified=verified,
            mismatches=tuple(mismatches),
            upload_s=t1 - t0,
            verify_s=time.monotonic() - t1,
            notes=tuple(notes),
        )
    finally:
        link.close()
    if mismatches:
        shown = "\n".join(f"  {m}" for m in mismatches[:20])
        more = f"\n  ... and {len(mismatches) - 20} more" if len(mismatches) > 20 else ""
        raise MissionMismatch(
            f"the mission read back from the vehicle differs from the one sent:\n{shown}{more}",
            report,
        )
    return report


def download_mission(
    conn_url: str,
    *,
    autopilot: Autopilot | None = None,
    timeout_s: float = DEFAULT_TIMEOUT_S,
    item_timeout_s: float = DEFAULT_ITEM_TIMEOUT_S,
    retries: int = DEFAULT_RETRIES,
    heartbeat_timeout_s: float = DEFAULT_HEARTBEAT_TIMEOUT_S,
    baud: int = 57600,
    progress: ProgressCallback | None = None,
) -> MissionPlan:
    """Download the mission held by the autopilot at `conn_url` as a MissionPlan.

    The dialect is `autopilot` when given, else ArduPilot when the heartbeat says
    ARDUPILOTMEGA and PX4 layout (no home item) otherwise. Raises UploadError.
    """
    _check_timing(timeout_s, item_timeout_s, retries, heartbeat_timeout_s)
    link = _Link(conn_url, baud=baud, heartbeat_timeout_s=heartbeat_timeout_s)
    try:
        dialect = _dialect_of(link, autopilot)
        got, _ = _receive_items(link, timeout_s=timeout_s, item_timeout_s=item_timeout_s,
                                retries=retries, progress=progress, stage="download")
    finally:
        link.close()
    try:
        return from_mavlink_items(got, dialect)
    except ValueError as exc:
        raise UploadError(f"the vehicle's mission cannot be represented: {exc}") from None


def _check_timing(timeout_s: float, item_timeout_s: float, retries: int,
                  heartbeat_timeout_s: float) -> None:
    for name, value in (("timeout_s", timeout_s), ("item_timeout_s", item_timeout_s),
                        ("heartbeat_timeout_s", heartbeat_timeout_s)):
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"{name} must be a positive number of seconds, got {value!r}")
    if not (isinstance(retries, int) and 0 <= retries <= 100):
        raise ValueError(f"retries must be an integer in 0..100, got {retries!r}")
