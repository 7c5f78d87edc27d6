"""Jerk-limited rest-to-rest motion: leg durations, travel-time matrices, mission trajectories.

The UAV flies straight legs that start and end at rest. Each leg is one degree of
freedom, the path length s in [0, d], timed by ruckig under speed, acceleration and
jerk limits and mapped onto the 3D line; the norms of velocity, acceleration and jerk
therefore stay within the limits whatever the leg's direction (per-axis limits would
let a diagonal exceed them).

Two ways to get the same durations:

- `rest_to_rest_duration` is the closed-form time-optimal duration, vectorised over
  numpy arrays: it feeds `travel_time_matrix` (a million legs for U = 1000 users).
- `build_trajectory` runs ruckig per leg and returns a `Trajectory` with the state at
  any time (flight check, plots). Its arrival times equal the matrix timeline.

`paper_travel_time_matrix` is the paper's model (distance / c_U, no take-off) so that
all timing modes live here. Profiles (limits and overheads) are in `planner.profiles`.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from ruckig import InputParameter, Result, Ruckig, RuckigError
from ruckig import Trajectory as RuckigTrajectory

from planner.errors import InfeasibleTrajectory
from planner.profiles import PROFILES, VehicleProfile, get_profile, profile_with
from planner.wind import (
    CALM,
    DRAG_NORM_P,
    Wind,
    effective_airspeed_m_s,
    ground_speed_limit,
    ground_speed_limit_nose,
    headwind_m_s,
    leg_time_sd_s,
)

__all__ = [
    "PROFILES",
    "UNFLYABLE_S",
    "Hover",
    "Leg",
    "Overhead",
    "Stop",
    "Trajectory",
    "VehicleProfile",
    "build_trajectory",
    "check_hover_wind",
    "get_profile",
    "leg_duration_s",
    "paper_travel_time_matrix",
    "path_limits",
    "profile_with",
    "rest_to_rest_duration",
    "ruckig_segment",
    "travel_time_matrix",
    "travel_time_sd_matrix",
    "turn_cos",
    "weathervaned_heading_deg",
    "wind_limited_legs",
    "wind_speeds",
]

FloatArray = NDArray[np.float64]
LegKind = Literal["climb", "cruise", "descent"]
OverheadKind = Literal["takeoff", "waypoint", "turn", "loiter", "landing"]
START_ID = "start"
# The travel time of a leg the wind does not let the vehicle fly (travel_time_matrix):
# finite, for the solvers' arithmetic, and beyond any endurance time a scenario allows.
UNFLYABLE_S = 1.0e7


# --------------------------------------------------------------------------------------
# Closed form
# --------------------------------------------------------------------------------------


def rest_to_rest_duration(
    distance_m: ArrayLike,
    max_speed_m_s: ArrayLike,
    max_accel_m_s2: ArrayLike,
    max_jerk_m_s3: ArrayLike,
) -> FloatArray | float:
    """Time-optimal duration (s) of a jerk-limited rest-to-rest move of `distance_m`.

    Vectorised: all arguments broadcast together; a float is returned when every
    argument is a scalar. With a* = min(a, sqrt(v j)) the acceleration actually
    reachable before the speed limit, the three cases of the symmetric 7-phase profile
    are

    - cruise reached (d >= v (v/a* + a*/j)):         T = d/v + v/a* + a*/j
    - acceleration limit reached, speed not
      (2 a^3/j^2 <= d, peak speed v_p < v):          T = 2 (v_p/a + a/j), where
      v_p^2/a + v_p a/j = d
    - neither (jerk phases only):                    T = (32 d / j)^(1/3)

    and d = 0 gives 0. Raises ValueError for a negative or non-finite distance or a
    limit that is not positive and finite.
    """
    if (isinstance(distance_m, float | int) and isinstance(max_speed_m_s, float | int)
            and isinstance(max_accel_m_s2, float | int)
            and isinstance(max_jerk_m_s3, float | int)):  # plain numbers: no arrays
        return _rest_to_rest_scalar(float(distance_m), float(max_speed_m_s),
                                    float(max_accel_m_s2), float(max_jerk_m_s3))
    d = np.asarray(distance_m, dtype=np.float64)
    v = np.asarray(max_speed_m_s, dtype=np.float64)
    a = np.asarray(max_accel_m_s2, dtype=np.float64)
    j = np.asarray(max_jerk_m_s3, dtype=np.float64)
    if not (np.isfinite(d).all() and (d >= 0.0).all()):
        raise ValueError("distance_m must be finite and >= 0")
    for name, lim in (("max_speed_m_s", v), ("max_accel_m_s2", a), ("max_jerk_m_s3", j)):
        if not (np.isfinite(lim).all() and (lim > 0.0).all()):
            raise ValueError(f"{name} must be positive and finite")

    a_eff = np.minimum(a, np.sqrt(v * j))
    ramp_s = v / a_eff + a_eff / j  # time to reach v from rest (and to stop from v)
    cruise = d / v + ramp_s
    # Peak speed when only the acceleration limit is reached; the rationalised root of
    # v_p^2/a + v_p a/j - d = 0 avoids cancellation for small d.
    q = a * a / j
    v_peak = 2.0 * d * a / (q + np.sqrt(q * q + 4.0 * d * a))
    accel_only = 2.0 * (v_peak / a + a / j)
    jerk_only = np.cbrt(32.0 * d / j)
    out = np.where(d >= v * ramp_s, cruise, np.where(d >= 2.0 * a * q / j, accel_only, jerk_only))
    return float(out) if out.ndim == 0 else out


def _rest_to_rest_scalar(d: float, v: float, a: float, j: float) -> float:
    """`rest_to_rest_duration` of one move, on floats: the same operations in the same
    order (the same result to the bit), without numpy's cost per call (the calibration
    times legs one by one thousands of times)."""
    if not (math.isfinite(d) and d >= 0.0):
        raise ValueError("distance_m must be finite and >= 0")
    for name, lim in (("max_speed_m_s", v), ("max_accel_m_s2", a), ("max_jerk_m_s3", j)):
        if not (math.isfinite(lim) and lim > 0.0):
            raise ValueError(f"{name} must be positive and finite")
    a_eff = min(a, math.sqrt(v * j))
    ramp_s = v / a_eff + a_eff / j
    if d >= v * ramp_s:
        return d / v + ramp_s
    q = a * a / j
    if d >= 2.0 * a * q / j:
        v_peak = 2.0 * d * a / (q + math.sqrt(q * q + 4.0 * d * a))
        return 2.0 * (v_peak / a + a / j)
    return float(np.cbrt(32.0 * d / j))


def path_limits(
    horizontal_m: ArrayLike, vertical_m: ArrayLike, profile: VehicleProfile,
    horizontal_speed_m_s: ArrayLike | None = None,
) -> tuple[FloatArray | float, FloatArray | float, FloatArray | float]:
    """Speed, acceleration and jerk limits along a straight leg (m/s, m/s^2, m/s^3).

    The leg moves `horizontal_m` horizontally and `vertical_m` up (negative: down).
    The limits are the largest that keep the horizontal component within the
    horizontal limits and the vertical one within the climb (or descent) limits, like
    ArduPilot's `kinematic_limit`: a horizontal leg gets the horizontal limits, a
    vertical one the vertical limits. `horizontal_speed_m_s` replaces the profile's
    horizontal speed limit per leg (the ground speed the wind allows, `wind_speeds`).
    Scalars are returned when every leg is level and no per-leg speed is given.
    """
    h = np.abs(np.asarray(horizontal_m, dtype=np.float64))
    dz = np.asarray(vertical_m, dtype=np.float64)
    speed_h: FloatArray | float = profile.max_speed_m_s
    if horizontal_speed_m_s is not None:
        speed_h = np.asarray(horizontal_speed_m_s, dtype=np.float64)
    if not (dz != 0.0).any():
        if horizontal_speed_m_s is None:
            return profile.max_speed_m_s, profile.max_accel_m_s2, profile.max_jerk_m_s3
        return (np.broadcast_to(speed_h, np.broadcast_shapes(h.shape, np.shape(speed_h))),
                profile.max_accel_m_s2, profile.max_jerk_m_s3)
    length = np.hypot(h, dz)
    safe = np.where(length > 0.0, length, 1.0)
    frac_h = np.where(length > 0.0, h / safe, 1.0)
    frac_z = np.abs(dz) / safe
    v_z = np.where(dz > 0.0, profile.climb_speed_m_s, profile.descent_speed_m_s)

    def limit(horizontal: FloatArray | float, vertical: FloatArray | float) -> FloatArray:
        with np.errstate(divide="ignore"):
            lim_h = np.where(frac_h > 0.0, horizontal / frac_h, np.inf)
            lim_z = np.where(frac_z > 0.0, vertical / frac_z, np.inf)
        return np.minimum(lim_h, lim_z)

    return (
        limit(speed_h, v_z),
        limit(profile.max_accel_m_s2, profile.vertical_accel_m_s2),
        limit(profile.max_jerk_m_s3, profile.vertical_jerk_m_s3),
    )


def wind_speeds(delta_enu_m: ArrayLike, profile: VehicleProfile, wind: Wind,
                speed_m_s: float | None = None,
                height_m: ArrayLike | None = None,
                nose_en: tuple[float, float] | None = None,
                any_nose: bool = False) -> FloatArray | None:
    """Horizontal ground-speed limits (m/s) of legs `delta_enu_m` (..., 3) in `wind`: the
    commanded `speed_m_s` (default the profile's) where the wind triangle allows it, less
    where the profile's top airspeed does not (`planner.wind.ground_speed_limit`), in the
    wind at each leg's `height_m` above the take-off point (its mean height; None: the
    wind's full speed). The nose points along each track, or along `nose_en` for one
    leg (`planner.wind.ground_speed_limit_nose`); `any_nose`: the slowest any heading of
    the nose gives (the round drag law). 0 where the wind at that height is too
    strong to make headway at all. None in calm air or without an airspeed limit: the
    commanded speed everywhere."""
    if wind.calm or profile.max_airspeed_m_s is None:
        return None
    top = effective_airspeed_m_s(profile.max_airspeed_m_s, wind)
    delta = np.asarray(delta_enu_m, dtype=np.float64)
    cap = profile.max_speed_m_s if speed_m_s is None else speed_m_s
    air = np.asarray(wind.air_velocity_en_m_s)
    if height_m is not None:
        air = wind.factor_at(height_m)[..., None] * air
    if nose_en is not None and delta.shape == (3,) and np.hypot(delta[0], delta[1]) > 0.0:
        return np.asarray(min(cap, ground_speed_limit_nose(
            (float(delta[0]), float(delta[1])), (float(air[0]), float(air[1])), nose_en, top)))
    limit = ground_speed_limit(delta[..., :2], air, top, 2.0 if any_nose else DRAG_NORM_P)
    return np.minimum(cap, limit)


def headwind_extra_s(track_en: ArrayLike, profile: VehicleProfile, wind: Wind,
                     height_m: ArrayLike) -> FloatArray:
    """What legs along the horizontal tracks `track_en` (..., 2) at `height_m` above the
    take-off point take beyond their wind-triangle time: `headwind_s_per_m_s` times the
    headwind along each (`planner.wind.headwind_m_s`), 0 with the wind or across it."""
    track = np.asarray(track_en, dtype=np.float64)
    if profile.headwind_s_per_m_s == 0.0 or wind.speed_m_s == 0.0:
        return np.zeros(track.shape[:-1])
    air = wind.factor_at(height_m)[..., None] * np.asarray(wind.air_velocity_en_m_s)
    return profile.headwind_s_per_m_s * headwind_m_s(track, air)


def check_hover_wind(profile: VehicleProfile, wind: Wind, height_m: float) -> None:
    """InfeasibleTrajectory when the wind at `height_m` above the take-off point (the
    service altitude, where the climb ends and the RTL flies) is at or above the
    profile's top airspeed: the vehicle could neither hold a point there nor make
    headway into the wind."""
    if wind.calm or profile.max_airspeed_m_s is None:
        return
    top = effective_airspeed_m_s(profile.max_airspeed_m_s, wind)
    here = wind.speed_m_s * float(wind.factor_at(height_m))
    if here >= top:
        gusty = f" (gusts leave {top:.2f})" if top < profile.max_airspeed_m_s else ""
        at = "" if here == wind.speed_m_s else f" ({here:.1f} m/s at {height_m:g} m)"
        raise InfeasibleTrajectory(
            f"{wind.describe()}{at} is at or above the {profile.name} profile's top "
            f"airspeed {profile.max_airspeed_m_s:g} m/s{gusty} at the service altitude: "
            "the vehicle can neither hold a hover point there nor make headway into it")


def turn_cos(came_en: ArrayLike, go_en: ArrayLike) -> float | None:
    """cos of the heading change at a hover point, from the horizontal track that reached
    it (`came_en`, east and north, any length) to the one that leaves it (`go_en`): what
    `VehicleProfile.waypoint_turn_s` is scaled by. None when either track has length 0:
    no turn there."""
    a = np.asarray(came_en, dtype=np.float64)[:2]
    b = np.asarray(go_en, dtype=np.float64)[:2]
    la, lb = math.hypot(a[0], a[1]), math.hypot(b[0], b[1])
    if la == 0.0 or lb == 0.0:
        return None
    return float(a @ b) / (la * lb)


def weathervaned_heading_deg(heading_deg: float, wind: Wind, height_m: float,
                             rate_deg_s_per_m2_s2: float, duration_s: float) -> float:
    """The heading (deg from north) of a nose that started at `heading_deg` after hovering
    `duration_s` in `wind` at `height_m` above the take-off point, turning side-on to it
    as dphi/dt = k w^2 sin(2 phi) (phi the nose's angle from where the wind blows from, k
    `rate_deg_s_per_m2_s2`, w the wind there; `VehicleProfile.hover_weathervane_deg_s_per_m2_s2`).
    Its solution is tan phi(t) = tan phi(0) exp(2 k w^2 t): a nose straight into the
    wind or out of it stays, every other swings toward the nearer side-on heading."""
    w = wind.speed_m_s * float(wind.factor_at(height_m))
    rate = math.radians(rate_deg_s_per_m2_s2) * w * w * max(duration_s, 0.0)
    if rate == 0.0:
        return heading_deg % 360.0
    phi = math.radians(heading_deg - wind.from_deg)
    # exp(+-rate) overflows past ~700; by then the nose is side-on anyway
    grow = math.exp(min(rate, 700.0))
    swung = math.atan2(math.sin(phi) * grow, math.cos(phi) / grow)
    return (math.degrees(swung) + wind.from_deg) % 360.0


def leg_duration_s(delta_enu_m: ArrayLike, profile: VehicleProfile,
                   wind: Wind = CALM, *, height_m: ArrayLike | None = None,
                   nose_en: tuple[float, float] | None = None) -> FloatArray | float:
    """Rest-to-rest flight time (s) of straight legs, without any overhead.

    `delta_enu_m` is one displacement (3,) or an array (..., 3) of them (end - start,
    metres east/north/up). Limits come from `path_limits`, in `wind` at the legs'
    `height_m` with the nose along `nose_en` (`wind_speeds`).
    """
    delta = np.asarray(delta_enu_m, dtype=np.float64)
    if delta.shape[-1:] != (3,):
        raise ValueError(f"delta_enu_m must have shape (..., 3), got {delta.shape}")
    h = np.hypot(delta[..., 0], delta[..., 1])
    dz = delta[..., 2]
    speeds = wind_speeds(delta, profile, wind, height_m=height_m, nose_en=nose_en)
    if speeds is not None and np.any((speeds <= 0.0) & (h > 0.0)):
        raise InfeasibleTrajectory(f"{wind.describe()}: no headway on a leg of "
                                   f"{float(np.max(h)):.0f} m")
    v, a, j = path_limits(h, dz, profile, speeds)
    return rest_to_rest_duration(np.hypot(h, dz), v, a, j)


# --------------------------------------------------------------------------------------
# Travel-time matrices
# --------------------------------------------------------------------------------------


def _as_point(value: ArrayLike, name: str) -> FloatArray:
    point = np.asarray(value, dtype=np.float64)
    if point.shape != (3,) or not np.isfinite(point).all():
        raise ValueError(f"{name} must be 3 finite ENU coordinates in metres, got {value!r}")
    return point


def _as_points(value: ArrayLike, name: str) -> FloatArray:
    points = np.asarray(value, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3 or not np.isfinite(points).all():
        raise ValueError(f"{name} must be a finite (U, 3) array of ENU metres")
    return points


def _check_altitude(altitude_m: float, start: FloatArray) -> float:
    if not math.isfinite(altitude_m) or altitude_m < start[2]:
        raise ValueError(
            f"altitude_m must be finite and at least the start's z ({start[2]:g} m), "
            f"got {altitude_m!r}"
        )
    return float(altitude_m)


def _node_points(start: FloatArray, hover: FloatArray, altitude_m: float) -> FloatArray:
    """Node 0 = the point above the start at the service altitude, then the hover points."""
    above = np.array([start[0], start[1], altitude_m])
    return np.vstack([above[None, :], hover])


def travel_time_matrix(
    start_enu_m: ArrayLike,
    hover_points_enu_m: ArrayLike,
    altitude_m: float,
    profile: VehicleProfile,
    wind: Wind = CALM,
    min_headway_m_s: float = 0.0,
) -> FloatArray:
    """Flight times (s) between the start and the users' hover points, (U+1, U+1).

    Index 0 is the start, index i+1 user i; rows are "from", columns "to".

    - Between hover points: rest-to-rest time of the straight 3D leg plus
      the waypoint overhead at the commanded speed (`profile.waypoint_overhead_at`) and,
      in wind, `headwind_extra_s` (legs of length 0 cost 0).
    - Row 0 (leave the start): `takeoff_overhead_s`, the vertical climb from the start's
      z to `altitude_m` under the vertical limits, then the leg from above the start to
      the hover point (with its waypoint overhead).
    - Column 0 (return): the leg from the hover point back above the start (RTL), with
      its waypoint overhead; the final descent is not included (it is the same for every
      service order; `build_trajectory` adds it).
    - Diagonal: 0.

    In `wind` each leg flies the ground speed the wind triangle allows (`wind_speeds`),
    so the matrix is not symmetric: into the wind is slower than back. A leg whose
    ground speed would be below `min_headway_m_s` costs UNFLYABLE_S (no solver flies
    it: it is later than any deadline).

    Vectorised closed form (`rest_to_rest_duration`); it agrees with ruckig to ~1e-9 s.
    """
    start = _as_point(start_enu_m, "start_enu_m")
    hover = _as_points(hover_points_enu_m, "hover_points_enu_m")
    altitude = _check_altitude(altitude_m, start)
    nodes = _node_points(start, hover, altitude)

    # Horizontal and vertical parts of every leg (row = from, column = to).
    dx = nodes[None, :, 0] - nodes[:, None, 0]
    dy = nodes[None, :, 1] - nodes[:, None, 1]
    dz = nodes[None, :, 2] - nodes[:, None, 2]
    h = np.hypot(dx, dy)
    length = np.hypot(h, dz)
    check_hover_wind(profile, wind, altitude - start[2])
    heights = 0.5 * (nodes[None, :, 2] + nodes[:, None, 2]) - start[2]
    speeds = wind_speeds(np.stack([dx, dy, dz], axis=-1), profile, wind, height_m=heights)
    # a leg without headway is timed at a crawl only to be marked UNFLYABLE_S below
    v, a, j = path_limits(h, dz, profile, None if speeds is None else np.maximum(speeds, 0.01))
    times = np.asarray(rest_to_rest_duration(length, v, a, j))
    overhead = float(profile.waypoint_overhead_at(profile.max_speed_m_s))
    if overhead > 0.0:
        times = times + np.where(length > 0.0, overhead, 0.0)
    into = headwind_extra_s(np.stack([dx, dy], axis=-1), profile, wind, heights)
    into[:, 0] = 0.0  # the return is the RTL's (build_trajectory): no headwind term
    times = times + into
    climb_s = leg_duration_s((0.0, 0.0, altitude - start[2]), profile, wind)
    times[0, 1:] += profile.takeoff_overhead_s + climb_s
    if speeds is not None and min_headway_m_s > 0.0:
        times = np.where((h > 0.0) & (speeds < min_headway_m_s), UNFLYABLE_S, times)
    np.fill_diagonal(times, 0.0)
    return times


def wind_limited_legs(
    start_enu_m: ArrayLike,
    hover_points_enu_m: ArrayLike,
    altitude_m: float,
    profile: VehicleProfile,
    wind: Wind,
) -> tuple[NDArray[np.bool_], FloatArray]:
    """Which legs the wind slows below the commanded speed (the vehicle at its lean
    limit), (U+1, U+1) indexed as `travel_time_matrix`, and each leg's horizontal
    ground speed (m/s; the commanded speed where not limited)."""
    start = _as_point(start_enu_m, "start_enu_m")
    hover = _as_points(hover_points_enu_m, "hover_points_enu_m")
    nodes = _node_points(start, hover, _check_altitude(altitude_m, start))
    dx = nodes[None, :, 0] - nodes[:, None, 0]
    dy = nodes[None, :, 1] - nodes[:, None, 1]
    heights = 0.5 * (nodes[None, :, 2] + nodes[:, None, 2]) - start[2]
    speeds = wind_speeds(np.stack([dx, dy, np.zeros(dx.shape)], axis=-1), profile, wind,
                         height_m=heights)
    if speeds is None:
        return np.zeros(dx.shape, dtype=bool), np.full(dx.shape, profile.max_speed_m_s)
    return (np.hypot(dx, dy) > 0.0) & (speeds < profile.max_speed_m_s), speeds


def travel_time_sd_matrix(
    start_enu_m: ArrayLike,
    hover_points_enu_m: ArrayLike,
    altitude_m: float,
    profile: VehicleProfile,
    wind: Wind,
) -> FloatArray:
    """Standard deviation (s) of each leg's flown time in the wind's gusts, (U+1, U+1),
    indexed as `travel_time_matrix`: legs that fly at the airspeed limit spread
    (`planner.wind.leg_time_sd_s`, their cruise taken as the whole leg), and every leg to
    a hover point by the profile's measured `gust_leg_sd_s_per_m_s` per m/s of gusts on
    top (independent: the variances add). Zero without gusts."""
    limited, speeds = wind_limited_legs(start_enu_m, hover_points_enu_m, altitude_m,
                                        profile, wind)
    sd = np.zeros(limited.shape)
    if wind.turbulence_m_s == 0.0:
        return sd
    if limited.any():
        start = _as_point(start_enu_m, "start_enu_m")
        nodes = _node_points(start, _as_points(hover_points_enu_m, "hover_points_enu_m"),
                             altitude_m)
        h = np.hypot(nodes[None, :, 0] - nodes[:, None, 0],
                     nodes[None, :, 1] - nodes[:, None, 1])
        with np.errstate(divide="ignore", invalid="ignore"):
            cruise = np.where(limited, h / speeds, 0.0)
        sd = leg_time_sd_s(cruise, np.where(limited, speeds, 1.0), wind)
    legs = ~np.eye(len(sd), dtype=bool)
    legs[:, 0] = False  # the return home serves no one
    return np.where(legs, np.hypot(sd, profile.gust_leg_sd_s_per_m_s * wind.turbulence_m_s),
                    sd)


def paper_travel_time_matrix(
    start_enu_m: ArrayLike,
    hover_points_enu_m: ArrayLike,
    altitude_m: float,
    speed_m_s: float,
) -> FloatArray:
    """The paper's flight times (s): 3D distance / constant speed, (U+1, U+1).

    Same indexing as `travel_time_matrix`; the start is taken at (x0, y0, altitude_m)
    because the paper ignores take-off, and there are no overheads.
    """
    if not (math.isfinite(speed_m_s) and speed_m_s > 0.0):
        raise ValueError(f"speed_m_s must be positive and finite, got {speed_m_s!r}")
    start = _as_point(start_enu_m, "start_enu_m")
    hover = _as_points(hover_points_enu_m, "hover_points_enu_m")
    if not math.isfinite(altitude_m):
        raise ValueError(f"altitude_m must be finite, got {altitude_m!r}")
    nodes = _node_points(start, hover, float(altitude_m))
    diff = nodes[None, :, :] - nodes[:, None, :]
    distance: FloatArray = np.sqrt(np.einsum("ijk,ijk->ij", diff, diff))
    return distance / speed_m_s


# --------------------------------------------------------------------------------------
# ruckig segments
# --------------------------------------------------------------------------------------


def ruckig_segment(
    distance_m: float,
    max_speed_m_s: float,
    max_accel_m_s2: float,
    max_jerk_m_s3: float,
    *,
    otg: Ruckig | None = None,
    what: str = "leg",
) -> RuckigTrajectory:
    """ruckig's time-optimal rest-to-rest trajectory along one path coordinate s.

    s goes from 0 to `distance_m` (metres); the limits are along the path. `what`
    names the leg in error messages; `otg` reuses a `Ruckig(1)` instance. Raises
    InfeasibleTrajectory when ruckig rejects the input or finds no trajectory.
    """
    inp = InputParameter(1)
    inp.current_position = [0.0]
    inp.target_position = [float(distance_m)]
    inp.max_velocity = [float(max_speed_m_s)]
    inp.max_acceleration = [float(max_accel_m_s2)]
    inp.max_jerk = [float(max_jerk_m_s3)]
    traj = RuckigTrajectory(1)
    limits = (
        f"{distance_m:.6g} m with v={max_speed_m_s:.6g} m/s, a={max_accel_m_s2:.6g} m/s^2, "
        f"j={max_jerk_m_s3:.6g} m/s^3"
    )
    try:
        result = (otg or Ruckig(1)).calculate(inp, traj)
    except RuckigError as exc:
        detail = str(exc).strip().splitlines()[0] if str(exc).strip() else "invalid input"
        raise InfeasibleTrajectory(
            f"cannot time the {what} ({limits}): ruckig says {detail!r}; check that the "
            "vehicle profile's limits are positive and finite and the positions are finite"
        ) from exc
    if result != Result.Working:
        raise InfeasibleTrajectory(
            f"cannot time the {what} ({limits}): ruckig returned {result!r}; check the "
            "vehicle profile's limits"
        )
    return traj


# --------------------------------------------------------------------------------------
# Mission trajectory
# --------------------------------------------------------------------------------------


def _as_xyz(value: ArrayLike, name: str) -> tuple[float, float, float]:
    x, y, z = (float(c) for c in _as_point(value, name))
    return (x, y, z)


@dataclass(frozen=True)
class Stop:
    """A place to hover: `id` (not "start"), ENU position (m) and hover time (s)."""

    id: str
    pos_enu_m: tuple[float, float, float]
    hover_s: float

    def __post_init__(self) -> None:
        if not isinstance(self.id, str) or not self.id:
            raise ValueError(f"id must be a non-empty string, got {self.id!r}")
        if self.id == START_ID:
            raise ValueError(f"id {START_ID!r} is reserved for the start")
        object.__setattr__(self, "pos_enu_m", _as_xyz(self.pos_enu_m, "pos_enu_m"))
        if not (math.isfinite(self.hover_s) and self.hover_s >= 0.0):
            raise ValueError(f"hover_s must be finite and >= 0, got {self.hover_s!r}")


@dataclass(frozen=True)
class Leg:
    """One straight rest-to-rest flight segment; times in s from the mission start."""

    kind: LegKind
    from_id: str
    to_id: str
    start_s: float
    end_s: float
    distance_m: float
    start_enu_m: tuple[float, float, float]
    end_enu_m: tuple[float, float, float]
    # the horizontal ground speed the wind allowed it (m/s); None: the commanded speed
    wind_speed_m_s: float | None = None
    # the heading its nose holds (deg from north), in wind; None: along the track
    nose_deg: float | None = None


@dataclass(frozen=True)
class Hover:
    """Service at one stop: from arrival (`start_s`) to departure (`end_s`), in s."""

    id: str
    start_s: float
    end_s: float
    pos_enu_m: tuple[float, float, float]


@dataclass(frozen=True)
class Overhead:
    """Time the autopilot spends at rest beyond pure motion (s), see VehicleProfile.

    kind "takeoff": on the ground at the start before the climb; kind "waypoint":
    after a leg, at its end point, before the hover (or the loiter after the RTL);
    "turn": at a hover point after its hover, the nose turning before the leg to the
    stop `id` (`VehicleProfile.waypoint_turn_s`); "loiter": the RTL's wait above the
    start; "landing": on the ground after the descent, until the autopilot detects the
    landing and disarms.
    """

    kind: OverheadKind
    id: str
    start_s: float
    end_s: float
    pos_enu_m: tuple[float, float, float]


@dataclass(frozen=True, eq=False)
class _Pieces:
    """Piecewise-cubic path: on piece k, pos = origin + unit * s(t - breaks[k])."""

    breaks: list[float]  # N + 1 increasing times (s); breaks[-1] is the duration
    origin: FloatArray  # (N, 3) m
    unit: FloatArray  # (N, 3) unit direction, zero for rests
    coef: FloatArray  # (N, 4) s0 (m), v0 (m/s), a0 (m/s^2), jerk (m/s^3)


class _PieceBuilder:
    """Accumulates rests and ruckig legs into contiguous pieces."""

    def __init__(self) -> None:
        self.t_s = 0.0
        self.breaks: list[float] = [0.0]
        self.origin: list[tuple[float, float, float]] = []
        self.unit: list[tuple[float, float, float]] = []
        self.coef: list[tuple[float, float, float, float]] = []

    def _add(
        self,
        end_s: float,
        origin: Sequence[float],
        unit: Sequence[float],
        coef: tuple[float, float, float, float],
    ) -> None:
        if end_s <= self.breaks[-1]:
            return  # zero-length piece: nothing to evaluate
        self.breaks.append(end_s)
        self.origin.append((origin[0], origin[1], origin[2]))
        self.unit.append((unit[0], unit[1], unit[2]))
        self.coef.append(coef)

    def rest(self, pos: tuple[float, float, float], duration_s: float) -> tuple[float, float]:
        start = self.t_s
        self.t_s = start + duration_s
        self._add(self.t_s, pos, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0))
        return start, self.t_s

    def leg(
        self,
        a: tuple[float, float, float],
        b: tuple[float, float, float],
        traj: RuckigTrajectory | None,
        distance_m: float,
    ) -> tuple[float, float]:
        start = self.t_s
        if traj is None or traj.duration <= 0.0:
            return start, start
        unit = tuple(float(bi - ai) / distance_m for ai, bi in zip(a, b, strict=True))
        profile = traj.profiles[0][0]
        first = len(self.breaks)
        t = start
        for k, phase_s in enumerate(profile.t):
            if phase_s <= 0.0:
                continue
            coef = (profile.p[k], profile.v[k], profile.a[k], profile.j[k])
            t = t + phase_s
            self._add(t, a, unit, coef)
        end = start + traj.duration
        if len(self.breaks) > first:  # end exactly at ruckig's duration, not the phase sum
            self.breaks[-1] = max(end, self.breaks[-2])
        self.t_s = self.breaks[-1]
        return start, self.t_s

    def build(self) -> _Pieces:
        if len(self.breaks) == 1:  # nothing moves or waits: one empty rest
            self.breaks.append(0.0)
            self.origin.append((0.0, 0.0, 0.0))
            self.unit.append((0.0, 0.0, 0.0))
            self.coef.append((0.0, 0.0, 0.0, 0.0))
        return _Pieces(
            breaks=list(self.breaks),
            origin=np.array(self.origin, dtype=np.float64),
            unit=np.array(self.unit, dtype=np.float64),
            coef=np.array(self.coef, dtype=np.float64),
        )


@dataclass(frozen=True, eq=False)
class Trajectory:
    """A whole mission as a jerk-limited trajectory; times in s from the mission start.

    `legs`, `overheads` and `hovers` tile [0, duration_s] in time order. `arrivals`
    maps each stop id to its arrival time (the start of its hover, after the waypoint
    overhead) and, for an "rtl" mission, "start" to the time the vehicle is back above
    the start (before the descent).
    """

    legs: tuple[Leg, ...]
    hovers: tuple[Hover, ...]
    overheads: tuple[Overhead, ...]
    arrivals: Mapping[str, float]
    duration_s: float
    start_enu_m: tuple[float, float, float]
    altitude_m: float
    profile: VehicleProfile
    end: Literal["rtl", "land"]
    _pieces: _Pieces = field(repr=False)
    wind: Wind = CALM

    def __getstate__(self) -> dict[str, Any]:
        """Picklable (a worker process flies it): the read-only arrivals go as a dict."""
        return {**self.__dict__, "arrivals": dict(self.arrivals)}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state, arrivals=MappingProxyType(state["arrivals"]))

    def arrive_s(self, stop_id: str) -> float:
        """Arrival time (s) at a stop; KeyError naming the id if there is no such stop."""
        try:
            return self.arrivals[stop_id]
        except KeyError:
            raise KeyError(f"no stop {stop_id!r} in this trajectory") from None

    def state_at(self, t_s: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Position (m), velocity (m/s), acceleration (m/s^2), ENU, at time `t_s`.

        `t_s` is clamped to [0, duration_s]. A few microseconds per call (bisection
        over the pieces, one cubic), so a 200 Hz control loop can call it every step.
        """
        p = self._pieces
        t = min(max(float(t_s), 0.0), self.duration_s)
        k = min(max(bisect.bisect_right(p.breaks, t) - 1, 0), len(p.breaks) - 2)
        tau = t - p.breaks[k]
        s0, v0, a0, jk = p.coef[k].tolist()
        s = s0 + tau * (v0 + tau * (0.5 * a0 + tau * jk / 6.0))
        v = v0 + tau * (a0 + 0.5 * jk * tau)
        a = a0 + jk * tau
        unit = p.unit[k]
        return p.origin[k] + unit * s, unit * v, unit * a

    def sample(self, dt_s: float) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """Times (N,), positions, velocities, accelerations (N, 3) every `dt_s` seconds.

        The samples are 0, dt, 2 dt, ... and end exactly at duration_s.
        """
        if not (math.isfinite(dt_s) and dt_s > 0.0):
            raise ValueError(f"dt_s must be positive and finite, got {dt_s!r}")
        n = math.floor(self.duration_s / dt_s + 1e-9) + 1
        t = np.arange(n, dtype=np.float64) * dt_s
        if t[-1] < self.duration_s - 1e-9 * max(1.0, self.duration_s):
            t = np.append(t, self.duration_s)
        t = np.minimum(t, self.duration_s)
        p = self._pieces
        breaks = np.asarray(p.breaks)
        k = np.clip(np.searchsorted(breaks, t, side="right") - 1, 0, len(breaks) - 2)
        tau = t - breaks[k]
        s0, v0, a0, jk = (p.coef[k, i] for i in range(4))
        s = s0 + tau * (v0 + tau * (0.5 * a0 + tau * jk / 6.0))
        v = v0 + tau * (a0 + 0.5 * jk * tau)
        a = a0 + jk * tau
        unit = p.unit[k]
        return t, p.origin[k] + unit * s[:, None], unit * v[:, None], unit * a[:, None]


def build_trajectory(
    start_enu_m: ArrayLike,
    stops: Sequence[Stop],
    altitude_m: float,
    profile: VehicleProfile,
    end: Literal["rtl", "land"] = "rtl",
    wind: Wind = CALM,
    *,
    slowest_rtl_nose: bool = False,
) -> Trajectory:
    """The mission as a Trajectory: take off, serve `stops` in order, come back down.

    Climb at the start (after `takeoff_overhead_s` on the ground) to `altitude_m`; for
    each stop, a straight leg to it, the waypoint overhead at rest, then `hover_s`;
    finally ("rtl") a climb to the profile's RTL altitude if below it, a leg back above
    the start at its RTL speed, its overhead and the RTL loiter, or ("land") nothing
    more; both then
    land as the profile's land controller does (descent speed down to `land_alt_low_m`,
    land speed below, `land_detect_s` on the ground until disarmed). Each leg is
    timed by ruckig along its path (`ruckig_segment`) under `path_limits`, each at the
    ground speed that `wind` allows it (`wind_speeds`). A profile whose RTL keeps its
    heading (`VehicleProfile.rtl_keeps_heading`) returns with the nose the last leg and
    the hover left it; `slowest_rtl_nose` times it as slow as any nose makes it (the
    round drag law: `wind_speeds` any_nose), so that the ending depends on the last stop
    alone: what the solvers plan the end with (`timing.ending_times_s`).

    Raises ValueError for bad inputs (duplicate stop ids, altitude below the start,
    unknown `end`) and InfeasibleTrajectory if ruckig cannot time a leg.
    """
    if end not in ("rtl", "land"):
        raise ValueError(f"end must be 'rtl' or 'land', got {end!r}")
    start = _as_xyz(start_enu_m, "start_enu_m")
    altitude = _check_altitude(altitude_m, np.asarray(start))
    seen: set[str] = set()
    for stop in stops:
        if not isinstance(stop, Stop):
            raise ValueError(f"stops must be Stop objects, got {stop!r}")
        if stop.id in seen:
            raise ValueError(f"duplicate stop id {stop.id!r}")
        seen.add(stop.id)

    check_hover_wind(profile, wind, altitude - start[2])
    otg = Ruckig(1)
    pieces = _PieceBuilder()
    legs: list[Leg] = []
    hovers: list[Hover] = []
    overheads: list[Overhead] = []
    arrivals: dict[str, float] = {}

    def fly(
        kind: LegKind,
        from_id: str,
        to_id: str,
        a: tuple[float, float, float],
        b: tuple[float, float, float],
        prof: VehicleProfile = profile,
        nose: tuple[float, float] | None = None,
        any_nose: bool = False,
    ) -> float:
        delta = np.subtract(b, a)
        h = float(np.hypot(delta[0], delta[1]))
        distance = float(np.hypot(h, delta[2]))
        traj = None
        speed = None
        if distance > 0.0:
            speed = wind_speeds(delta, prof, wind, height_m=0.5 * (a[2] + b[2]) - start[2],
                                nose_en=nose, any_nose=any_nose)
            if speed is not None and h > 0.0 and float(speed) <= 0.0:
                raise InfeasibleTrajectory(
                    f"{kind} leg {from_id!r} -> {to_id!r}: {wind.describe()} leaves no "
                    "headway on it")
            v, acc, jerk = (float(x) for x in path_limits(h, float(delta[2]), prof, speed))
            traj = ruckig_segment(
                distance, v, acc, jerk, otg=otg, what=f"{kind} leg {from_id!r} -> {to_id!r}"
            )
        t0, t1 = pieces.leg(a, b, traj, distance)
        legs.append(Leg(kind, from_id, to_id, t0, t1, distance, a, b,
                        None if speed is None or h == 0.0 else float(speed),
                        None if nose is None or h == 0.0
                        else math.degrees(math.atan2(nose[0], nose[1])) % 360.0))
        return distance

    def wait(
        kind: OverheadKind,
        stop_id: str,
        pos: tuple[float, float, float],
        duration_s: float,
    ) -> None:
        if duration_s > 0.0:
            t0, t1 = pieces.rest(pos, duration_s)
            overheads.append(Overhead(kind, stop_id, t0, t1, pos))

    def land(at_id: str, at: tuple[float, float, float]) -> None:
        """The land controller: descent speed to LAND_ALT_LOW, land speed below it."""
        low_z = min(at[2], start[2] + profile.land_alt_low_m)
        low = (at[0], at[1], low_z)
        fly("descent", at_id, at_id, at, low)
        if low_z > start[2]:
            slow = profile
            if profile.land_speed_m_s is not None:
                slow = profile_with(profile, descent_speed_m_s=profile.land_speed_m_s)
            fly("descent", at_id, at_id, low, (at[0], at[1], start[2]), slow)
        wait("landing", at_id, (at[0], at[1], start[2]), profile.land_detect_s)

    above = (start[0], start[1], altitude)
    wait("takeoff", START_ID, start, profile.takeoff_overhead_s)
    fly("climb", START_ID, START_ID, start, above)
    here, here_id = above, START_ID
    came: FloatArray | None = None  # the horizontal track into `here` (None: from the start)
    heading: float | None = None  # where the nose points (deg from north; None: unknown)
    for stop in stops:
        track = np.subtract(stop.pos_enu_m[:2], here[:2])
        height = 0.5 * (here[2] + stop.pos_enu_m[2]) - start[2]
        arrive_s = float(profile.waypoint_overhead_at(profile.max_speed_m_s)) + float(
            headwind_extra_s(track, profile, wind, height))
        cos = None if came is None else turn_cos(came, track)
        if profile.waypoint_turn_s > 0.0 and cos is not None:
            # the turn at `here` before this leg (planner.timing.Problem.turn_extra_s):
            # (1 - cos) / 2 of the reversal's time, the mean's half off the arrival
            wait("turn", stop.id, here, profile.waypoint_turn_s * 0.5 * (1.0 - cos))
            arrive_s -= 0.5 * profile.waypoint_turn_s
        if fly("cruise", here_id, stop.id, here, stop.pos_enu_m) > 0.0:
            wait("waypoint", stop.id, stop.pos_enu_m, arrive_s)
        arrivals[stop.id] = pieces.t_s
        t0, t1 = pieces.rest(stop.pos_enu_m, stop.hover_s)
        hovers.append(Hover(stop.id, t0, t1, stop.pos_enu_m))
        if math.hypot(float(track[0]), float(track[1])) > 0.0:
            heading = math.degrees(math.atan2(float(track[0]), float(track[1]))) % 360.0
        here, here_id, came = stop.pos_enu_m, stop.id, track
    ground = start[2]
    if end == "rtl":
        # ArduCopter RTL: climb to RTL_ALT if below it, return, loiter, then land. It
        # keeps the heading it has (WP_YAW_BEHAVIOR 2, "face the next waypoint except in
        # RTL"): the last leg's, swung toward side-on to the wind while it hovered at the
        # last stop (`weathervaned_heading_deg`); PX4 turns to home (RTL_HDG_MD 0)
        nose = None
        if profile.rtl_keeps_heading and heading is not None and not slowest_rtl_nose:
            hovered = (pieces.t_s - (legs[-1].end_s if legs else 0.0)
                       + profile.hover_weathervane_lead_s)
            swung = math.radians(weathervaned_heading_deg(
                heading, wind, here[2] - ground, profile.hover_weathervane_deg_s_per_m2_s2,
                hovered))
            nose = (math.sin(swung), math.cos(swung))
        rtl_z = max(altitude, ground + profile.rtl_alt_m)
        if rtl_z > here[2]:
            up = (here[0], here[1], rtl_z)
            fly("climb", here_id, here_id, here, up)
            here = up
        above = (start[0], start[1], rtl_z)
        home_speed = profile if profile.rtl_speed_m_s is None else profile_with(
            profile, max_speed_m_s=profile.rtl_speed_m_s)
        if fly("cruise", here_id, START_ID, here, above, home_speed, nose,
               any_nose=profile.rtl_keeps_heading and slowest_rtl_nose) > 0.0:
            # and what a leg into the wind takes beyond its triangle, as every leg does
            wait("waypoint", START_ID, above,
                 float(profile.waypoint_overhead_at(home_speed.max_speed_m_s)) + float(
                     headwind_extra_s(np.subtract(above[:2], here[:2]), profile, wind,
                                      0.5 * (here[2] + above[2]) - ground)))
        arrivals[START_ID] = pieces.t_s
        wait("loiter", START_ID, above, profile.rtl_loiter_s)
        here, here_id = above, START_ID
    land(here_id, here)
    return Trajectory(
        legs=tuple(legs),
        hovers=tuple(hovers),
        overheads=tuple(overheads),
        arrivals=MappingProxyType(arrivals),
        duration_s=pieces.t_s,
        start_enu_m=start,
        altitude_m=altitude,
        profile=profile,
        end=end,
        _pieces=pieces.build(),
        wind=wind,
    )
