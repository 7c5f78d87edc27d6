"""Mission upload, download and read-back verification over MAVLink 2 (pymavlink).

The ground-station side of the MAVLink mission protocol
(https://mavlink.io/en/services/mission.html): MISSION_COUNT, answer MISSION_REQUEST_INT
(and the deprecated MISSION_REQUEST) with MISSION_ITEM_INT until MISSION_ACK; download
with MISSION_REQUEST_LIST -> MISSION_COUNT -> MISSION_REQUEST_INT -> MISSION_ITEM_INT ->
MISSION_ACK. Every wait is bounded: `timeout_s` per message, `retries` resends.

An upload is a transaction over up to three mission types (mission, geofence, rally):

    check values -> connect -> read what the vehicle holds (backup) -> upload and verify
    each type -> on any failure: cancel (MISSION_ACK), put every touched type back as it
    was (or clear it), say which, raise

so that a failure never leaves a silently mixed mission (ArduPilot truncates its mission
on MISSION_COUNT and replaces items as they arrive). The read-back is compared with what
the vehicle's autopilot stores of each item sent (`planner.mavlink.dialect`).

This module (with `planner.cli`) is the only place that touches the network.
"""

from __future__ import annotations

import math
import struct
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, replace
from typing import Any

from planner.errors import UploadError
from planner.geo import GeoPoint
from planner.mavlink.dialect import (
    FENCE_CIRCLE_COMMANDS,
    FENCE_POLYGON_COMMANDS,
    StorageModel,
    command_name,
    compare_items,
    storage_model_of,
    storage_problems,
    storage_warnings,
)
from planner.mavlink.fence import fence_breaches
from planner.mavlink.link import (
    GCS_COMPONENT_ID,
    GCS_SYSTEM_ID,
    Link,
    mav,
    parse_connection,
    pymavlink_prints_to_stderr,
)
from planner.mavlink.plan_file import (
    GLOBAL_FRAMES,
    LOCAL_FRAMES,
    Autopilot,
    MissionPlan,
    WireItem,
    from_mavlink_items,
    to_mavlink_items,
)
from planner.mavlink.wire import (
    WireRangeError,
    check_wire,
    fence_from_items,
    fence_items,
    rally_from_items,
    rally_items,
)

__all__ = [
    "GCS_COMPONENT_ID",
    "GCS_SYSTEM_ID",
    "MISSION_RESULT_MESSAGES",
    "MissionMismatch",
    "UploadFailed",
    "UploadReport",
    "compare_items",
    "download_mission",
    "mission_result_message",
    "upload_mission",
]

DEFAULT_TIMEOUT_S = 1.5  # the mission protocol's recommended default
DEFAULT_ITEM_TIMEOUT_S = 0.25  # recommended for item requests during download
DEFAULT_RETRIES = 5  # the protocol's recommended maximum
DEFAULT_HEARTBEAT_TIMEOUT_S = 10.0
DEFAULT_READY_TIMEOUT_S = 30.0
BUSY_WAIT_S = 10.0  # ArduPilot frees a stalled upload after 8 s, PX4 after 5 s
NO_SPACE_RETRY_WAIT_S = 2.0

MISSION = mav.MAV_MISSION_TYPE_MISSION
FENCE = mav.MAV_MISSION_TYPE_FENCE
RALLY = mav.MAV_MISSION_TYPE_RALLY
TYPE_NAMES = {MISSION: "mission", FENCE: "geofence", RALLY: "rally points"}
_LABELS = {MISSION: "item", FENCE: "fence item", RALLY: "rally point"}

# The commands a geofence / rally download can hold (to recognise PX4's untyped items).
_TYPE_COMMANDS: dict[int, frozenset[int]] = {
    FENCE: frozenset({*FENCE_POLYGON_COMMANDS, *FENCE_CIRCLE_COMMANDS,
                      mav.MAV_CMD_NAV_FENCE_RETURN_POINT}),
    RALLY: frozenset({mav.MAV_CMD_NAV_RALLY_POINT}),
}

ProgressCallback = Callable[[str, int, int], None]
"""progress(stage, done, total); stage is "backup", "upload", "verify", "restore" or
"download"."""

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


def _result_name(code: int) -> str:
    entry = mav.enums["MAV_MISSION_RESULT"].get(code)
    return entry.name if entry is not None else f"MAV_MISSION_RESULT {code}"


class _Rejected(UploadError):
    """The vehicle answered with an error MISSION_ACK; `code` is the MAV_MISSION_RESULT."""

    def __init__(self, message: str, code: int) -> None:
        super().__init__(message)
        self.code = code


class UploadFailed(UploadError):
    """An upload failed part way; `restore` says, per mission type, what the vehicle holds.

    `restore` maps "mission" / "geofence" / "rally points" to "restored", "cleared",
    "unchanged" or "unknown" (neither restore nor clear worked).
    """

    def __init__(self, message: str, restore: dict[str, str]) -> None:
        super().__init__(message)
        self.restore = dict(restore)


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
    warnings: tuple[str, ...] = field(default=())
    storage_model: str = "exact"
    fence_items_sent: int = 0
    rally_items_sent: int = 0

    @property
    def ok(self) -> bool:
        """True when the vehicle accepted (or verifiably holds) the mission."""
        return not self.mismatches and (self.ack == "MAV_MISSION_ACCEPTED" or bool(self.verified))

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (for --json)."""
        d = asdict(self)
        for k in ("mismatches", "notes", "warnings"):
            d[k] = list(d[k])
        d["ok"] = self.ok
        return d


class MissionMismatch(UploadError):
    """The read-back mission differs from the one sent; `report` holds the details."""

    def __init__(self, message: str, report: UploadReport) -> None:
        super().__init__(message)
        self.report = report


def _autopilot_name(code: int) -> str:
    entry = mav.enums["MAV_AUTOPILOT"].get(code)
    return entry.name if entry is not None else f"MAV_AUTOPILOT {code}"


def _dialect_of(link: Link, autopilot: Autopilot | None) -> Autopilot:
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


def _send_items(link: Link, wire: Sequence[WireItem], *, mission_type: int, timeout_s: float,
                retries: int, progress: ProgressCallback | None,
                stage: str = "upload") -> _UploadStats:
    """Run one upload transaction; returns counters. Raises UploadError on failure.

    When the vehicle requested every item but its final MISSION_ACK never arrived, the
    stats say `ack_lost` instead of raising, so that a read-back can decide. On any
    failure after MISSION_COUNT the transaction is cancelled with a MISSION_ACK
    (MAV_MISSION_OPERATION_CANCELLED), so that the vehicle is free again.
    """
    count = len(wire)
    stats = _UploadStats()
    link.send_count(count, mission_type)
    try:
        _serve_requests(link, wire, stats, mission_type=mission_type, timeout_s=timeout_s,
                        retries=retries, progress=progress, stage=stage)
    except BaseException:
        # PX4 and MAVSDK leave their receiving state on this; ArduPilot ignores GCS ACKs
        # and is freed by the next MISSION_COUNT or MISSION_CLEAR_ALL from us.
        link.send_ack(mav.MAV_MISSION_OPERATION_CANCELLED, mission_type)
        raise
    return stats


def _serve_requests(link: Link, wire: Sequence[WireItem], stats: _UploadStats, *,
                    mission_type: int, timeout_s: float, retries: int,
                    progress: ProgressCallback | None, stage: str) -> None:
    count = len(wire)
    label = _LABELS[mission_type]
    answered: set[int] = set()
    last_sent: int | None = None  # None: still waiting for the first request
    misses = 0
    types = ("MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK")
    while True:
        msg = link.recv(types, timeout_s, mission_type=mission_type)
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
                    return
                raise UploadError(
                    f"upload stalled after {label} {last_sent} of {count}: no request or "
                    f"MISSION_ACK within {retries} resends ({timeout_s:g} s each)"
                )
            stats.resends += 1
            if last_sent is None:
                link.send_count(count, mission_type)
            else:
                _send_one(link, wire[last_sent], label)
            continue
        if msg.get_type() == "MISSION_ACK":
            if msg.type == mav.MAV_MISSION_ACCEPTED:
                if count == 0 or count - 1 in answered:
                    stats.ack = _result_name(msg.type)
                    return
                continue  # a stale ACK (duplicate of an earlier transaction): not for us
            if msg.type == mav.MAV_MISSION_INVALID_SEQUENCE and last_sent is not None:
                # ArduPilot answers a duplicate of an item it already stored this way and
                # keeps the transfer open (it re-requests the item it wants).
                continue
            where = ("in answer to MISSION_COUNT" if last_sent is None else
                     f"after {label} {last_sent} ({command_name(wire[last_sent].command)})")
            raise _Rejected(f"upload rejected: {mission_result_message(msg.type)}, {where}"
                            f"{link.said()}", int(msg.type))
        seq = int(msg.seq)
        if not 0 <= seq < count:
            link.send_ack(mav.MAV_MISSION_INVALID_SEQUENCE, mission_type)
            raise UploadError(
                f"the vehicle requested {label} {seq} of a {count}-item upload; upload cancelled"
            )
        misses = 0
        stats.requests += 1
        if seq in answered:
            stats.repeated += 1
        answered.add(seq)
        _send_one(link, wire[seq], label)
        last_sent = seq
        if progress is not None:
            progress(stage, len(answered), count)


def _send_one(link: Link, w: WireItem, label: str) -> None:
    try:
        link.send_item(w)
    except (OverflowError, struct.error) as exc:  # check_wire should have caught it
        raise UploadError(f"{label} {w.seq} ({command_name(w.command)}) cannot be encoded: "
                          f"{exc}") from None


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
        float32_xy=msg.get_type() == "MISSION_ITEM",
    )


def _receive_items(link: Link, *, mission_type: int, timeout_s: float, item_timeout_s: float,
                   retries: int, progress: ProgressCallback | None, stage: str,
                   busy_wait_s: float = 0.0) -> tuple[list[WireItem], int]:
    """Run one download transaction; returns (items, resends). Raises UploadError.

    A MAV_MISSION_DENIED answer (the vehicle is busy with another transfer) is retried
    for `busy_wait_s`; MAV_MISSION_UNSUPPORTED raises _Rejected at once.
    """
    resends = 0
    link.send_request_list(mission_type)
    misses = 0
    busy_until = time.monotonic() + busy_wait_s
    while True:
        msg = link.recv(("MISSION_COUNT", "MISSION_ACK"), timeout_s, mission_type=mission_type)
        if msg is None:
            misses += 1
            if misses > retries:
                raise UploadError(
                    f"no MISSION_COUNT from the vehicle after {retries} resends of "
                    f"MISSION_REQUEST_LIST ({timeout_s:g} s each)"
                )
            resends += 1
            link.send_request_list(mission_type)
            continue
        if msg.get_type() == "MISSION_ACK":
            if msg.type == mav.MAV_MISSION_ACCEPTED:
                continue  # stale acceptance of the previous upload
            if msg.type == mav.MAV_MISSION_DENIED and time.monotonic() < busy_until:
                time.sleep(0.5)  # busy with another (maybe our own stalled) transfer
                link.send_request_list(mission_type)
                continue
            if msg.type == mav.MAV_MISSION_OPERATION_CANCELLED and busy_wait_s > 0:
                # The vehicle timed out a stalled upload of ours (ArduPilot: 8 s) and says
                # so to its sender, us: that transaction is over, ask again.
                link.send_request_list(mission_type)
                continue
            raise _Rejected(f"download refused: {mission_result_message(msg.type)}"
                            f"{link.said()}", int(msg.type))
        count = int(msg.count)
        break
    items: list[WireItem] = []
    types = ("MISSION_ITEM_INT", "MISSION_ITEM", "MISSION_ACK")
    # PX4 v1.14 sends the items of a geofence or rally download with mission_type 0
    # (MavlinkMissionManager::send_mission_item never sets the field): take those whose
    # command belongs to the type asked for, as that type.
    untyped = mission_type != MISSION and link.autopilot_code == mav.MAV_AUTOPILOT_PX4
    try:
        for seq in range(count):
            link.send_request(seq, mission_type)
            misses = 0
            while True:
                msg = link.recv(types, item_timeout_s, mission_type=mission_type,
                                untyped_items=untyped)
                if msg is None:
                    misses += 1
                    if misses > retries:
                        raise UploadError(
                            f"download stalled at {_LABELS[mission_type]} {seq} of {count}: "
                            f"no MISSION_ITEM_INT after {retries} resends "
                            f"({item_timeout_s:g} s each)"
                        )
                    resends += 1
                    link.send_request(seq, mission_type)
                    continue
                if msg.get_type() == "MISSION_ACK":
                    if msg.type == mav.MAV_MISSION_ACCEPTED:
                        continue
                    raise _Rejected(f"download aborted by the vehicle at "
                                    f"{_LABELS[mission_type]} {seq}: "
                                    f"{mission_result_message(msg.type)}{link.said()}",
                                    int(msg.type))
                if int(msg.seq) != seq:
                    continue  # out-of-order or duplicate item: drop it, keep waiting
                if getattr(msg, "mission_type", 0) != mission_type:
                    if int(msg.command) not in _TYPE_COMMANDS[mission_type]:
                        continue  # a mission item, not the fence / rally item asked for
                    items.append(replace(_wire_from_msg(msg), mission_type=mission_type))
                    break
                items.append(_wire_from_msg(msg))
                break
            if progress is not None:
                progress(stage, seq + 1, count)
    except BaseException:
        link.send_ack(mav.MAV_MISSION_OPERATION_CANCELLED, mission_type)
        raise
    link.send_ack(mav.MAV_MISSION_ACCEPTED, mission_type)
    return items, resends


def _clear(link: Link, mission_type: int, *, timeout_s: float, retries: int) -> None:
    """MISSION_CLEAR_ALL for one mission type; raises UploadError unless ACCEPTED."""
    for _ in range(retries + 1):
        link.send_clear_all(mission_type)
        msg = link.recv(("MISSION_ACK",), timeout_s, mission_type=mission_type)
        if msg is None:
            continue
        if msg.type == mav.MAV_MISSION_ACCEPTED:
            return
        raise _Rejected(f"MISSION_CLEAR_ALL refused: {mission_result_message(msg.type)}",
                        int(msg.type))
    raise UploadError(f"no answer to MISSION_CLEAR_ALL after {retries} resends")


# --------------------------------------------------------------------------- transaction


@dataclass
class _Part:
    """One mission type of an upload: what to send, and what the vehicle held before."""

    mission_type: int
    wire: list[WireItem]
    previous: list[WireItem] | None = None
    touched: bool = False

    @property
    def name(self) -> str:
        return TYPE_NAMES[self.mission_type]

    @property
    def label(self) -> str:
        return _LABELS[self.mission_type]


@dataclass
class _Options:
    timeout_s: float
    item_timeout_s: float
    retries: int
    progress: ProgressCallback | None


def _upload_part(link: Link, part: _Part, opts: _Options,
                 stage: str = "upload") -> tuple[_UploadStats, bool]:
    """Send one part; retry once when an ArduPilot still booting answers NO_SPACE.

    Returns (stats, retried_no_space).
    """
    part.touched = True
    try:
        return _send_items(link, part.wire, mission_type=part.mission_type,
                           timeout_s=opts.timeout_s, retries=opts.retries,
                           progress=opts.progress, stage=stage), False
    except _Rejected as exc:
        if exc.code != mav.MAV_MISSION_NO_SPACE:
            raise
        # ArduPilot answers MISSION_COUNT with NO_SPACE until AP_Mission::init() has set
        # its capacity ("Only 0 items are supported"), which its boot can do after the
        # first heartbeats. Wait for the heartbeat to leave MAV_STATE_BOOT, retry once.
        time.sleep(NO_SPACE_RETRY_WAIT_S)
        link.wait_ready(DEFAULT_READY_TIMEOUT_S)
        link.statustexts.clear()
    return _send_items(link, part.wire, mission_type=part.mission_type,
                       timeout_s=opts.timeout_s, retries=opts.retries,
                       progress=opts.progress, stage=stage), True


def _verify_part(link: Link, part: _Part, wire: Sequence[WireItem], opts: _Options,
                 model: StorageModel, skip_seq0: bool, stage: str) -> tuple[list[str], int]:
    got, resends = _receive_items(link, mission_type=part.mission_type,
                                  timeout_s=opts.timeout_s, item_timeout_s=opts.item_timeout_s,
                                  retries=opts.retries, progress=opts.progress, stage=stage)
    return compare_items(wire, got, model=model, skip_seq0=skip_seq0, label=part.label), resends


def _restore(link: Link, parts: Sequence[_Part], opts: _Options, model: StorageModel,
             skip_seq0: bool) -> dict[str, str]:
    """Put every touched part back as it was, else clear it; returns the outcome per part."""
    outcome: dict[str, str] = {}
    for part in parts:
        if not part.touched:
            outcome[part.name] = "unchanged"
            continue
        prev = part.previous
        try:
            if prev:
                back = _Part(part.mission_type, [replace(w, current=0) for w in prev])
                _upload_part(link, back, opts, stage="restore")
                diffs, _ = _verify_part(link, back, back.wire, opts, model, skip_seq0,
                                        "restore")
                if diffs:
                    raise UploadError("the restored copy reads back differently: "
                                      + "; ".join(diffs[:3]))
                outcome[part.name] = "restored"
                continue
        except UploadError:
            pass
        try:
            _clear(link, part.mission_type, timeout_s=opts.timeout_s, retries=opts.retries)
            outcome[part.name] = "restored" if prev == [] else "cleared"
        except UploadError:
            outcome[part.name] = "unknown"
    return outcome


def _restore_text(outcome: dict[str, str], parts: Sequence[_Part]) -> str:
    lines = []
    for part in parts:
        state = outcome.get(part.name, "unchanged")
        n = len(part.previous or [])
        if state == "restored":
            lines.append(f"the vehicle's previous {part.name} was restored ({n} items)"
                         if n else f"the vehicle's {part.name} is empty again, as before")
        elif state == "cleared":
            lines.append(f"the previous {part.name} could not be restored: the vehicle's "
                         f"{part.name} was cleared (MISSION_CLEAR_ALL)")
        elif state == "unknown":
            lines.append(f"the {part.name} could neither be restored nor cleared: the vehicle "
                         "may hold a partial one; check it before flying")
    return "\n".join(lines)


def upload_mission(
    conn_url: str,
    plan: MissionPlan,
    *,
    timeout_s: float = DEFAULT_TIMEOUT_S,
    item_timeout_s: float = DEFAULT_ITEM_TIMEOUT_S,
    retries: int = DEFAULT_RETRIES,
    verify: bool = True,
    restore: bool = True,
    heartbeat_timeout_s: float = DEFAULT_HEARTBEAT_TIMEOUT_S,
    ready_timeout_s: float = DEFAULT_READY_TIMEOUT_S,
    baud: int = 57600,
    progress: ProgressCallback | None = None,
) -> UploadReport:
    """Upload `plan` (mission, and its geofence / rally points if any) and read it back.

    `conn_url` is a pymavlink connection string: ``udpin:HOST:PORT``,
    ``udpout:HOST:PORT``, ``tcp:HOST:PORT``, or a serial device (``/dev/ttyUSB0``, with
    `baud`). The plan's dialect decides the wire layout (ArduPilot: home at seq 0); the
    vehicle's heartbeat decides how the read-back is compared (`planner.mavlink.dialect`).
    Before uploading, the vehicle's current mission (and fence / rally, when the plan has
    them) is read; if the upload then fails, it is put back (`restore`), else cleared.
    A plan without fence / rally leaves the vehicle's fence / rally untouched.

    Raises WireRangeError (a MissionFileError) before connecting when a value cannot go
    on the wire or into the vehicle's storage; UploadError for no heartbeat, timeouts and
    refusals (UploadFailed, with `restore` outcomes, once anything was changed); and
    MissionMismatch when the read-back differs from what the vehicle should hold.
    """
    _check_timing(timeout_s, item_timeout_s, retries, heartbeat_timeout_s)
    parse_connection(conn_url)  # ValueError for a malformed string, before anything else
    check_wire(plan, "plan")
    parts = [_Part(MISSION, to_mavlink_items(plan))]
    if plan.fence_circles or plan.fence_polygons:
        parts.append(_Part(FENCE, fence_items(plan)))
    if plan.rally_points:
        parts.append(_Part(RALLY, rally_items(plan)))
    opts = _Options(timeout_s, item_timeout_s, retries, progress)
    with pymavlink_prints_to_stderr():
        link = Link(conn_url, baud=baud, heartbeat_timeout_s=heartbeat_timeout_s,
                    ready_timeout_s=ready_timeout_s)
        try:
            return _upload_transaction(link, plan, parts, opts, verify=verify, restore=restore)
        finally:
            link.close()


def _upload_transaction(link: Link, plan: MissionPlan, parts: list[_Part], opts: _Options, *,
                        verify: bool, restore: bool) -> UploadReport:
    model = storage_model_of(link.autopilot_code)
    skip0 = plan.autopilot == "ardupilot"
    problems = [p for part in parts
                for p in storage_problems(model, part.wire, label=part.label)]
    if problems:
        raise WireRangeError("the vehicle cannot store this plan "
                             f"({_autopilot_name(link.autopilot_code)}):\n"
                             + "\n".join(f"  {p}" for p in problems))
    warnings = [w for part in parts for w in storage_warnings(model, part.wire, label=part.label)]
    # the vehicle will stop the mission there if it enforces the fence (PX4 by default)
    warnings += [f"{b}: the vehicle stops the mission there if it enforces its fence (PX4 "
                 "does by default: GF_ACTION 2, Hold)" for b in fence_breaches(plan)]
    notes: list[str] = []
    if restore:
        for part in parts:
            try:
                part.previous, _ = _receive_items(
                    link, mission_type=part.mission_type, timeout_s=opts.timeout_s,
                    item_timeout_s=opts.item_timeout_s, retries=opts.retries,
                    progress=opts.progress, stage="backup", busy_wait_s=BUSY_WAIT_S)
            except _Rejected as exc:
                if part.mission_type != MISSION and exc.code == mav.MAV_MISSION_UNSUPPORTED:
                    raise UploadError(f"the vehicle does not take {part.name} "
                                      f"({mission_result_message(exc.code)}); nothing was "
                                      "uploaded") from None
                raise UploadError(f"cannot read the {part.name} the vehicle holds, so it "
                                  f"could not be restored after a failure; nothing was "
                                  f"uploaded: {exc}") from None
            except UploadError as exc:
                raise UploadError(f"cannot read the {part.name} the vehicle holds, so it "
                                  f"could not be restored after a failure; nothing was "
                                  f"uploaded: {exc}") from None
    t0 = time.monotonic()
    t_verify = 0.0
    main: _UploadStats | None = None
    resends = 0
    mismatches: list[str] = []
    try:
        for part in parts:
            stats, retried = _upload_part(link, part, opts)
            if retried:
                notes.append(f"the vehicle first refused the {part.name} with "
                             "MAV_MISSION_NO_SPACE while booting; the retry was accepted")
            resends += stats.resends
            if part.mission_type == MISSION:
                main = stats
            if stats.ack_lost:
                notes.append(f"the vehicle's final MISSION_ACK for the {part.name} was lost; "
                             "the read-back decides")
                if not verify:
                    raise UploadError(
                        f"the vehicle requested every {part.label} but its MISSION_ACK never "
                        f"arrived; it may or may not hold the new {part.name} (run again "
                        "without --no-verify)"
                    )
            if verify:
                tv = time.monotonic()
                diffs, dl_resends = _verify_part(link, part, part.wire, opts, model,
                                                 skip0 and part.mission_type == MISSION,
                                                 "verify")
                t_verify += time.monotonic() - tv
                resends += dl_resends
                mismatches += diffs
    except BaseException as exc:
        outcome = (_restore(link, parts, opts, model, skip0) if restore else
                   {p.name: "unknown" if p.touched else "unchanged" for p in parts})
        text = _restore_text(outcome, parts)
        if not restore and any(p.touched for p in parts):
            text = "--no-restore: the vehicle may hold a partial mission; check it before flying"
        if not isinstance(exc, UploadError):
            if text:  # Ctrl-C: say what the vehicle holds now, not only "interrupted"
                exc.add_note(text)
            raise
        raise UploadFailed(f"{exc}\n{text}" if text else str(exc), outcome) from None
    if verify and skip0:
        notes.append("home (seq 0) not compared: ArduPilot replaces it with its own")
    if verify and model != "exact":
        notes.append(f"read-back compared as {model} stores each item "
                     "(see docs/mavlink.md, 'What the autopilots store')")
    assert main is not None
    report = UploadReport(
        conn_url=link.url,
        target_system=link.target_system,
        target_component=link.target_component,
        vehicle_autopilot=_autopilot_name(link.autopilot_code),
        dialect=plan.autopilot,
        items_sent=len(parts[0].wire),
        item_requests=main.requests,
        repeated_requests=main.repeated,
        resends=resends,
        ack=main.ack,
        verified=(not mismatches) if verify else None,
        mismatches=tuple(mismatches),
        upload_s=time.monotonic() - t0 - t_verify,
        verify_s=t_verify,
        notes=tuple(notes),
        warnings=tuple(warnings),
        storage_model=model,
        fence_items_sent=sum(len(p.wire) for p in parts if p.mission_type == FENCE),
        rally_items_sent=sum(len(p.wire) for p in parts if p.mission_type == RALLY),
    )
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
    ready_timeout_s: float = DEFAULT_READY_TIMEOUT_S,
    baud: int = 57600,
    progress: ProgressCallback | None = None,
    notes: list[str] | None = None,
) -> MissionPlan:
    """Download the mission, geofence and rally points held by the autopilot at `conn_url`.

    The dialect is `autopilot` when given, else ArduPilot when the heartbeat says
    ARDUPILOTMEGA and PX4 layout (no home item) otherwise. A vehicle that does not answer
    for fence or rally (refusal, or silence after one resend) gives a plan without them;
    `notes`, when given, receives one line saying so. Raises UploadError.
    """
    _check_timing(timeout_s, item_timeout_s, retries, heartbeat_timeout_s)
    parse_connection(conn_url)
    extra: dict[int, list[WireItem]] = {}
    with pymavlink_prints_to_stderr():
        link = Link(conn_url, baud=baud, heartbeat_timeout_s=heartbeat_timeout_s,
                    ready_timeout_s=ready_timeout_s)
        try:
            dialect = _dialect_of(link, autopilot)
            px4 = link.autopilot_code == mav.MAV_AUTOPILOT_PX4
            got, _ = _receive_items(link, mission_type=MISSION, timeout_s=timeout_s,
                                    item_timeout_s=item_timeout_s, retries=retries,
                                    progress=progress, stage="download",
                                    busy_wait_s=BUSY_WAIT_S)
            home = _vehicle_home(link) if px4 else None
            for mt in (FENCE, RALLY):
                try:
                    extra[mt], _ = _receive_items(
                        link, mission_type=mt, timeout_s=timeout_s,
                        item_timeout_s=item_timeout_s, retries=min(retries, 1),
                        progress=None, stage="download")
                except UploadError as exc:
                    if notes is not None:
                        notes.append(f"no {TYPE_NAMES[mt]} read: {exc}")
        finally:
            link.close()
    try:
        if px4 and home is None and notes is not None:
            notes.append(f"PX4 sent no HOME_POSITION within {HOME_WAIT_S:g} s: the plan's "
                         "home is its first item's position at 0 m AMSL")
        plan = from_mavlink_items(got, dialect, home=home)
        circles, polygons = fence_from_items(extra.get(FENCE, []))
        # PX4 keeps a rally point's frame but sends every one back as GLOBAL_INT
        rally = rally_from_items(extra.get(RALLY, []), plan.home, frame_lost=px4)
        if px4 and extra.get(RALLY) and notes is not None:
            notes.append("PX4 reads rally points back without their altitude frame; their "
                         "altitudes are taken as metres above home, as upload-mission and "
                         "QGroundControl send them")
        return replace(plan, fence_circles=circles, fence_polygons=polygons, rally_points=rally)
    except ValueError as exc:
        raise UploadError(f"the vehicle's mission cannot be represented: {exc}") from None


# How long a download waits for the vehicle's HOME_POSITION (PX4 streams it at 0.5 Hz
# and answers MAV_CMD_REQUEST_MESSAGE at once)
HOME_WAIT_S = 3.0


def _vehicle_home(link: Link) -> GeoPoint | None:
    """The vehicle's home from its HOME_POSITION (asked for with MAV_CMD_REQUEST_MESSAGE):
    a PX4 mission carries no home item, and without it the plan's home altitude would
    be a guess. None when none comes within HOME_WAIT_S."""
    link.conn.mav.command_long_send(link.target_system, link.target_component,
                                    mav.MAV_CMD_REQUEST_MESSAGE, 0,
                                    mav.MAVLINK_MSG_ID_HOME_POSITION, 0, 0, 0, 0, 0, 0)
    msg = link.recv(["HOME_POSITION"], HOME_WAIT_S)
    if msg is None:
        return None
    return GeoPoint(msg.latitude / 1e7, msg.longitude / 1e7, msg.altitude / 1000.0)


def _check_timing(timeout_s: float, item_timeout_s: float, retries: int,
                  heartbeat_timeout_s: float) -> None:
    for name, value in (("timeout_s", timeout_s), ("item_timeout_s", item_timeout_s),
                        ("heartbeat_timeout_s", heartbeat_timeout_s)):
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"{name} must be a positive number of seconds, got {value!r}")
    if not (isinstance(retries, int) and 0 <= retries <= 100):
        raise ValueError(f"retries must be an integer in 0..100, got {retries!r}")
