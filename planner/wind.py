"""One steady wind for the whole scenario, and what it does to a leg (the wind triangle).

The wind is given as meteorologists and autopilots give it (ArduPilot's SIM_WIND_DIR,
a METAR): its speed and the direction it blows *from*, degrees clockwise from north.
The velocity of the air is the opposite vector: a wind from 90 deg (east) moves the air
west. `turbulence_m_s` is the standard deviation of the gusts on top of it (ArduPilot
SITL's SIM_WIND_TURB has exactly that meaning; docs/wind.md).

A multirotor that flies a straight track at a commanded ground speed v_c, nose along
the track (ArduCopter's WP_YAW_BEHAVIOR default), leans at most its lean-angle limit
against the drag of the air that meets it. Its drag is not the same in every direction
of the body: ArduPilot SITL's frame model (SIM_Frame.cpp) has a quadratic drag on each
body axis and a linear rotor (momentum) drag. At the lean limit SITL's quad flies
(|a_x|^p + |a_y|^p)^(1/p) = V_a with p = 2.7 (DRAG_NORM_P), a_x and a_y the air velocity
along and across the nose, V_a its top airspeed straight into the wind: fitted on SITL
flights in head and cross winds of 3-8 m/s, where p came out 2.4 to 3.0 (docs/wind.md).
Along the track's unit vector t, with w the air velocity, a_x = u - w . t and
a_y = w x t, and the ground speed u is the largest that keeps within it:

    u_max(t) = w . t + (V_a^p - |w x t|^p)^(1/p)

and it flies min(v_c, u_max). In a tailwind that is v_c; into a headwind of w it is
V_a - w; across a wind w it is (V_a^p - w^p)^(1/p), more than a round drag law (p = 2)
gives. There is headway in every direction while |w| < V_a. The legs are checked to
keep the triangle inequality (tests), and the solvers do not rely on it.
Below `height_m` the wind weakens as sqrt(height / height_m), the boundary layer of
ArduPilot SITL's default wind; gust fronts, a wind that changes during the mission and a
direction that turns with height are not modelled.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "CALM",
    "DRAG_NORM_P",
    "MIN_HEADWAY_M_S",
    "WIND_LIMITED_ALLOWANCE",
    "Wind",
    "airspeed_m_s",
    "compass",
    "effective_airspeed_m_s",
    "from_air_velocity",
    "ground_speed_limit",
    "ground_speed_limit_nose",
    "headwind_m_s",
    "leg_time_sd_s",
    "min_headway_m_s",
    "parse_wind",
]

WIND_SPEED_MAX_M_S = 50.0  # a storm: beyond any multirotor, and beyond a typo's reach
TURBULENCE_MAX_M_S = 20.0
HEIGHT_MAX_M = 1000.0
# The norm of the air velocity (along, across the nose) that the lean limit bounds:
# fitted to ArduPilot SITL's quad (module docstring).
DRAG_NORM_P = 2.7
# What the solvers add to every leg the wind slows to the lean limit, as a share of its
# time, before they promise a user: on SITL such legs flew 1.9 % (sd 2.1 %, at most
# 1.2 s) later than planned, legs below the limit 0.1 % (docs/wind.md). The timeline
# the plan predicts stays the mean one; only the promise keeps this margin.
WIND_LIMITED_ALLOWANCE = 0.05
# The height at and above which the wind blows at its given speed: ArduPilot SITL's
# SIM_WIND_T_ALT default.
REFERENCE_HEIGHT_M = 60.0


@dataclass(frozen=True)
class Wind:
    """A steady wind: speed (m/s) at `height_m` above the take-off point and higher, the
    direction it blows from (deg clockwise from north, 0 <= from_deg < 360) and the
    standard deviation of its gusts (m/s). Below `height_m` the wind weakens as
    sqrt(height / height_m) (`factor_at`); `height_m` 0: the same wind at every height."""

    speed_m_s: float = 0.0
    from_deg: float = 0.0
    turbulence_m_s: float = 0.0
    height_m: float = REFERENCE_HEIGHT_M

    def __post_init__(self) -> None:
        if not (isinstance(self.height_m, int | float) and math.isfinite(self.height_m)
                and 0.0 <= self.height_m <= HEIGHT_MAX_M):
            raise ValueError(f"height_m must be within [0, {HEIGHT_MAX_M:g}] m, "
                             f"got {self.height_m!r}")
        for name, hi in (("speed_m_s", WIND_SPEED_MAX_M_S),
                         ("turbulence_m_s", TURBULENCE_MAX_M_S)):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value)
                    and 0.0 <= value <= hi):
                raise ValueError(f"{name} must be within [0, {hi:g}] m/s, got {value!r}")
        if not (isinstance(self.from_deg, int | float) and math.isfinite(self.from_deg)
                and 0.0 <= self.from_deg <= 360.0):
            raise ValueError(f"from_deg must be within [0, 360] degrees, got {self.from_deg!r}")
        if self.from_deg == 360.0:
            object.__setattr__(self, "from_deg", 0.0)

    def factor_at(self, height_m: ArrayLike) -> NDArray[np.float64]:
        """The share of `speed_m_s` blowing at `height_m` above the take-off point:
        sqrt(height / height_m) below height_m (0 on the ground), 1 above. The law of
        ArduPilot SITL's default wind (SIM_WIND_T 0, SIM_WIND_T_ALT; SITL_State.cpp)."""
        h = np.asarray(height_m, dtype=np.float64)
        if self.height_m == 0.0:
            return np.ones(h.shape)
        return np.sqrt(np.clip(h / self.height_m, 0.0, 1.0))

    @property
    def calm(self) -> bool:
        """No steady wind and no gusts."""
        return self.speed_m_s == 0.0 and self.turbulence_m_s == 0.0

    @property
    def air_velocity_en_m_s(self) -> tuple[float, float]:
        """The velocity of the air, (east, north) m/s: where it blows to."""
        rad = math.radians(self.from_deg)
        return (-self.speed_m_s * math.sin(rad), -self.speed_m_s * math.cos(rad))

    @property
    def air_velocity_enu_m_s(self) -> tuple[float, float, float]:
        """The velocity of the air with its (zero) vertical part, for the flight model."""
        e, n = self.air_velocity_en_m_s
        return (e, n, 0.0)

    def describe(self) -> str:
        """'6 m/s from 90 deg (E), gusts 2 m/s' or 'calm'."""
        if self.calm:
            return "calm"
        text = f"{self.speed_m_s:g} m/s from {self.from_deg:g} deg ({compass(self.from_deg)})"
        if self.height_m > 0.0:
            text += f" at {self.height_m:g} m"
        if self.turbulence_m_s:
            text += f", gusts {self.turbulence_m_s:g} m/s"
        return text


CALM = Wind()


def compass(deg: float) -> str:
    """The 16-point compass name of a direction in degrees ('E', 'NNW')."""
    names = ("N", "NNE", "NE", "ENE", "E", "ESE", "SE", "SSE",
             "S", "SSW", "SW", "WSW", "W", "WNW", "NW", "NNW")
    return names[round((deg % 360.0) / 22.5) % 16]


def from_air_velocity(east_m_s: float, north_m_s: float, height_m: float = 0.0) -> Wind:
    """The Wind whose air moves at (east, north) m/s (at every height, unless `height_m`
    says where): for old files that gave the vector, and for what a log or a flight
    model reports."""
    speed = math.hypot(east_m_s, north_m_s)
    if speed == 0.0:
        return Wind(height_m=height_m)
    return Wind(speed, round(math.degrees(math.atan2(-east_m_s, -north_m_s)) % 360.0, 6),
                height_m=height_m)


_WIND_ARG = re.compile(r"^\s*([0-9.eE+-]+)\s*(?:@\s*([0-9.eE+-]+)\s*)?$")


def parse_wind(text: str, turbulence_m_s: float = 0.0,
               height_m: float = REFERENCE_HEIGHT_M) -> Wind:
    """`SPEED[@FROM_DEG]` as the command line gives it ('6@90': 6 m/s from the east;
    '0': calm); ValueError saying what is expected."""
    m = _WIND_ARG.match(text)
    hint = "expected SPEED[@FROM_DEG], e.g. 6@90 (6 m/s from the east)"
    if not m:
        raise ValueError(f"{text!r}: {hint}")
    try:
        speed = float(m.group(1))
        from_deg = float(m.group(2)) if m.group(2) is not None else 0.0
    except ValueError:
        raise ValueError(f"{text!r}: {hint}") from None
    if speed > 0.0 and m.group(2) is None:
        raise ValueError(f"{text!r}: give the direction the wind blows from, e.g. "
                         f"{m.group(1)}@90 (from the east)")
    try:
        return Wind(speed, from_deg, turbulence_m_s, height_m)
    except ValueError as exc:
        raise ValueError(f"{text!r}: {exc}") from None


def airspeed_m_s(air_en_m_s: ArrayLike, nose_en: ArrayLike) -> float:
    """The airspeed the lean limit bounds, of the air meeting the vehicle at `air_en_m_s`
    (east, north) with its nose along the unit vector `nose_en`: the DRAG_NORM_P norm of
    the air along and across the nose (module docstring)."""
    a = np.asarray(air_en_m_s, dtype=np.float64)
    n = np.asarray(nose_en, dtype=np.float64)
    along, across = abs(float(a @ n)), abs(float(a[0] * n[1] - a[1] * n[0]))
    return float((along**DRAG_NORM_P + across**DRAG_NORM_P) ** (1.0 / DRAG_NORM_P))


def ground_speed_limit_nose(track_en: tuple[float, float], air_en_m_s: tuple[float, float],
                            nose_en: tuple[float, float], max_airspeed_m_s: float) -> float:
    """As `ground_speed_limit` for one track flown with the nose along `nose_en` instead
    of the track (ArduCopter's RTL keeps the heading it had: WP_YAW_BEHAVIOR 2): the
    largest u with (|a.n|^p + |a x n|^p)^(1/p) <= V_a, a = u t - w, by bisection (the
    norm is convex in u). 0 when even u = 0 is beyond the limit."""
    t = np.array(track_en, dtype=np.float64)
    n = np.array(nose_en, dtype=np.float64)
    w = np.array(air_en_m_s, dtype=np.float64)
    t /= np.hypot(*t)
    n /= np.hypot(*n)

    def excess(u: float) -> float:
        return airspeed_m_s(u * t - w, n) - max_airspeed_m_s

    if excess(0.0) > 0.0:
        return 0.0
    lo, hi = 0.0, float(np.hypot(*w)) + max_airspeed_m_s  # beyond hi the norm exceeds V_a
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if excess(mid) <= 0.0 else (lo, mid)
    return lo


def _along_across(track: NDArray[np.float64], air: NDArray[np.float64],
                  ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """(length, along, across) of tracks (..., 2) in the air velocity `air` (..., 2): the
    track's length and the air's part along its unit vector and across it (w x t);
    zero-length tracks get a unit vector of 0 (the callers mask them)."""
    length = np.hypot(track[..., 0], track[..., 1])
    safe = np.where(length > 0.0, length, 1.0)
    te, tn = track[..., 0] / safe, track[..., 1] / safe
    we, wn = air[..., 0], air[..., 1]
    return length, we * te + wn * tn, we * tn - wn * te


def ground_speed_limit(track_en: ArrayLike, air_en_m_s: ArrayLike,
                       max_airspeed_m_s: float | None,
                       norm_p: float = DRAG_NORM_P) -> NDArray[np.float64]:
    """The fastest ground speed (m/s) along each horizontal track of `track_en` (..., 2)
    (east, north; any length, zero-length tracks give +inf) that keeps the airspeed
    within `max_airspeed_m_s` (the body-axis drag law of the module docstring, the nose
    along the track) in the air velocity `air_en_m_s` (one, or one per track). +inf
    everywhere without a limit or in calm air; 0 where the wind's crosswind part alone
    exceeds the limit or the headway is negative (the vehicle cannot make good that
    track). `norm_p` 2 is the round law |a| <= V_a: the slowest any heading of the nose
    gives, as the p-norm (p >= 2) of the air's parts along and across it is at most |a|."""
    track = np.asarray(track_en, dtype=np.float64)
    air = np.asarray(air_en_m_s, dtype=np.float64)  # (2,) or one per track (..., 2)
    shape = np.broadcast_shapes(track.shape[:-1], air.shape[:-1])
    if max_airspeed_m_s is None or not np.any(air):
        return np.full(shape, np.inf)
    length, along, cross = _along_across(track, air)
    room = max_airspeed_m_s**norm_p - np.abs(cross) ** norm_p
    u = along + np.maximum(room, 0.0) ** (1.0 / norm_p)
    u = np.where(room > 0.0, np.maximum(u, 0.0), 0.0)
    return np.where(length > 0.0, u, np.inf)


def headwind_m_s(track_en: ArrayLike, air_en_m_s: ArrayLike) -> NDArray[np.float64]:
    """The headwind (m/s, >= 0) along each horizontal track of `track_en` (..., 2): the
    part of the air velocity `air_en_m_s` (one, or one per track) against the track;
    0 where the air moves with it or across it, and for zero-length tracks."""
    length, along, _ = _along_across(np.asarray(track_en, dtype=np.float64),
                                     np.asarray(air_en_m_s, dtype=np.float64))
    return np.where(length > 0.0, np.maximum(-along, 0.0), 0.0)


# ArduPilot SITL's gusts (SIM_WIND_TURB; SIM_Aircraft::update_wind): at every physics
# step (the copter's 400 Hz loop) a horizontal gust along a direction drawn anew, so that
# its part along a track is white noise at that step, and the gust's standard deviation
# is the parameter itself.
GUST_STEP_S = 1.0 / 400.0


def effective_airspeed_m_s(max_airspeed_m_s: float, wind: Wind) -> float:
    """The top airspeed left in gusts: drag grows with the square of the airspeed, so
    gusts of standard deviation s (s^2 / 2 on each horizontal axis) cost on average what
    an extra s^2 / 2 of squared airspeed would: sqrt(V_a^2 - s^2 / 2)."""
    s = wind.turbulence_m_s
    return math.sqrt(max(max_airspeed_m_s * max_airspeed_m_s - 0.5 * s * s, 0.0))


def leg_time_sd_s(cruise_s: ArrayLike, ground_speed_m_s: ArrayLike,
                  wind: Wind) -> NDArray[np.float64]:
    """Standard deviation (s) of the time of legs that fly `cruise_s` at the airspeed
    limit, at `ground_speed_m_s` along track, in the wind's gusts: the mean along-track
    gust over the leg (white, variance s^2 / 2 per GUST_STEP_S) changes the ground speed
    and so the time: sd = s sqrt(cruise_s GUST_STEP_S / 2) / u. A leg below the limit
    holds its commanded speed whatever the gusts (the position controller takes them):
    give it cruise_s 0."""
    t = np.asarray(cruise_s, dtype=np.float64)
    u = np.asarray(ground_speed_m_s, dtype=np.float64)
    s = wind.turbulence_m_s
    with np.errstate(divide="ignore", invalid="ignore"):
        sd = s * np.sqrt(np.maximum(t, 0.0) * GUST_STEP_S / 2.0) / u
    return np.where((t > 0.0) & (u > 0.0), sd, 0.0)


# A leg is flown only with at least this ground speed along its track (and at least one
# standard deviation of the gusts): slower, a small error in the top airspeed becomes a
# large error in the leg's time, and a gust front would stop the vehicle.
MIN_HEADWAY_M_S = 1.0


def min_headway_m_s(wind: Wind) -> float:
    """The least ground speed (m/s) along a track that the planner accepts in `wind`."""
    return max(MIN_HEADWAY_M_S, wind.turbulence_m_s)
