"""What a person calls each leg of a trajectory: "take-off climb", "leg start -> cafe", ...

`planner.motion.build_trajectory` knows a leg by its kind (climb, cruise, descent) and
the ids of its ends. Those alone do not tell the legs apart: the take-off climb, the
RTL's leg home and both descents of the land controller all run from and to "start".
`leg_labels` names them as the report, the terminal tables and the verdict's reasons
say them. Pure, no I/O.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Protocol

from planner.motion import START_ID

__all__ = ["leg_label", "leg_labels"]

# below this height above the start (m) a descent ends on the ground: the landing
_GROUND_M = 1e-6


def leg_label(kind: str, from_id: str, to_id: str, *, after_cruise: bool,
              end_height_m: float) -> str:
    """The name of one leg.

    `after_cruise`: a cruise leg came before it (a climb then is the RTL's, not the
    take-off's); `end_height_m`: the height of its end above the start (m), which says
    where a descent stops. Raises ValueError for an unknown kind.
    """
    if kind == "climb":
        return "RTL climb" if after_cruise else "take-off climb"
    if kind == "cruise":
        if to_id == START_ID and from_id != START_ID:
            return "return home"
        return f"leg {from_id} -> {to_id}"
    if kind == "descent":
        if end_height_m <= _GROUND_M:
            return "landing"
        return f"descent to {round(end_height_m, 1):g} m"
    raise ValueError(f"unknown leg kind {kind!r}")


class _Leg(Protocol):
    """What naming needs of a leg (`planner.motion.Leg` has it)."""

    @property
    def kind(self) -> str: ...

    @property
    def from_id(self) -> Any: ...

    @property
    def to_id(self) -> Any: ...

    @property
    def end_enu_m(self) -> Sequence[float]: ...


def leg_labels(legs: Sequence[_Leg], ground_z_m: float) -> tuple[str, ...]:
    """The name of every leg of a trajectory (`planner.motion.Leg`s), in order;
    `ground_z_m` is the start's up coordinate (m), the ground the mission takes off
    from and lands on."""
    out = []
    cruised = False
    for leg in legs:
        out.append(leg_label(leg.kind, str(leg.from_id), str(leg.to_id), after_cruise=cruised,
                             end_height_m=float(leg.end_enu_m[2]) - ground_z_m))
        cruised = cruised or leg.kind == "cruise"
    return tuple(out)
