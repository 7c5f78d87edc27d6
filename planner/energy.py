"""Battery energy of a mission: a rotary-wing power model, the battery, energy per leg.

The UAV of the paper has no battery; a copter carries 15-30 minutes. The propulsion model
is the rotary-wing one of Zeng, Xu and Zhang (2019), "Energy minimization for wireless
communication with rotary-wing UAV", eq. (12), in level flight at airspeed V:

    P(V) = P0 (1 + 3 V^2 / U_tip^2)                                   blade profile
         + Pi (sqrt(1 + V^4 / (4 v0^4)) - V^2 / (2 v0^2))^(1/2)       induced
         + k V^3,          k = d0 rho s A / 2                          parasite

with linear climb and descent terms on top (+ c_up v_z climbing, - c_down |v_z|
descending), the extra thrust of accelerating (times |a + g| / g) and constant powers
while armed on the ground (the take-off's spool-up, the landing detection): the model is
`planner.power.PowerModel`, the battery `planner.power.Battery`. P is the electrical
power drawn from the battery (what ArduPilot SITL's current x voltage measures), not
shaft power: the defaults of the built-in profiles are fitted to SITL (docs/energy.md).
Hovering is P(0) = P0 + Pi; in wind the vehicle hovers at the wind's airspeed, P(w).

A leg's energy integrates P over its jerk-limited rest-to-rest motion (`planner.motion`),
at the airspeed that the ground velocity and the wind at the leg's mean height give (the
height the timing uses too). Two independent ways compute it: `trajectory_energy` samples
a `Trajectory`; `energy_matrix` integrates the closed-form speed profile of every leg of a
`Problem` (Gauss-Legendre on the ramps, the cruise exactly), vectorised. Everything here
is pure.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from planner.motion import (
    START_ID,
    Trajectory,
    build_trajectory,
    headwind_extra_s,
    path_limits,
    wind_speeds,
)
from planner.power import Battery, PowerModel
from planner.profiles import VehicleProfile, profile_with
from planner.wind import CALM, Wind

__all__ = [
    "ENERGY_ALLOWANCE",
    "Battery",
    "EnergyItem",
    "PowerModel",
    "ending_energy_wh",
    "energy_curve",
    "energy_matrix",
    "legs_energy_wh",
    "node_hover_w",
    "takeoff_energy_wh",
    "trajectory_energy",
]

FloatArray = NDArray[np.float64]
# What the solvers add to every predicted energy, as a share of it, before they promise
# an order within the battery (the summary's energy stays the mean prediction): on SITL
# (20 flights) missions drew from 1.3 % more to 0.8 % less than predicted, and one promise
# without the allowance landed below its reserve (docs/results/energy-sitl.md).
ENERGY_ALLOWANCE = 0.03
EnergyKind = Literal["takeoff", "leg", "hover", "rtl", "land"]
WH_PER_J = 1.0 / 3600.0


# --------------------------------------------------------------------------------------
# Energy of a trajectory (sampled)
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class EnergyItem:
    """One stretch of a mission and its energy: `kind` takeoff (on the ground and the
    climb), leg (to a user), hover (its hold, with the waypoint overhead before it), rtl
    (the return, its overhead and loiter), land (descent and landing until disarm)."""

    label: str
    kind: EnergyKind
    start_s: float
    end_s: float
    wh: float


def _air_en(wind: Wind, height_m: float) -> FloatArray:
    return np.asarray(wind.air_velocity_en_m_s) * float(wind.factor_at(height_m))


def _stretch_wh(traj: Trajectory, power: PowerModel, t0: float, t1: float,
                height_m: float, dt_s: float) -> float:
    """Energy (Wh) of [t0, t1] in flight, sampled every <= dt_s (Simpson), in the wind at
    `height_m` above the take-off point."""
    if t1 <= t0:
        return 0.0
    n = 2 * max(1, math.ceil((t1 - t0) / (2.0 * dt_s))) + 1
    t = np.linspace(t0, t1, n)
    states = [traj.state_at(float(x)) for x in t]
    vel = np.array([st[1] for st in states])
    acc = np.array([st[2] for st in states])
    air = vel[:, :2] - _air_en(traj.wind, height_m)
    p = np.asarray(power.power_w(np.hypot(air[:, 0], air[:, 1]), vel[:, 2],
                                 np.hypot(acc[:, 0], acc[:, 1]), acc[:, 2]))
    simpson = (p[0] + p[-1] + 4.0 * p[1:-1:2].sum() + 2.0 * p[2:-1:2].sum()) / 3.0
    return float(simpson * (t[1] - t[0])) * WH_PER_J


def trajectory_energy(traj: Trajectory, power: PowerModel,
                      dt_s: float = 0.05) -> tuple[EnergyItem, ...]:
    """The energy of every stretch of `traj` from the take-off to the disarm, in time
    order; their `wh` sum to the mission's. The stretches follow the plan's timeline:
    take-off (the overhead on the ground and the climb), a leg per user (from the end of
    the previous hold to the arrival: the flight and its waypoint overhead), its hover
    (the hold), the RTL (the return, its overhead and loiter) and the landing (the
    descent at the end and the time on the ground to the disarm). Flight is sampled every
    `dt_s` (airspeed from the ground velocity and the wind at each leg's mean height,
    vertical speed, acceleration); rests hover at P(the wind's speed at their height)."""
    ground = traj.start_enu_m[2]
    served = {h.id for h in traj.hovers}
    leg_label = {leg.to_id: f"{leg.from_id} -> {leg.to_id}" for leg in traj.legs
                 if leg.kind == "cruise" and leg.to_id in served}
    climb_end = traj.legs[0].end_s if traj.legs else 0.0
    last = traj.hovers[-1].id if traj.hovers else START_ID
    rtl = f"{last} -> home (RTL)"
    pieces: list[tuple[float, float, str, EnergyKind, float]] = []
    for leg in traj.legs:
        height = 0.5 * (leg.start_enu_m[2] + leg.end_enu_m[2]) - ground
        wh = _stretch_wh(traj, power, leg.start_s, leg.end_s, height, dt_s)
        kind: EnergyKind
        if leg.start_s < climb_end:
            kind, label = "takeoff", "take-off"
        elif leg.kind == "cruise" and leg.to_id in served:
            kind, label = "leg", leg_label[leg.to_id]
        elif leg.kind == "descent":
            kind, label = "land", f"landing at {leg.from_id}"
        else:
            kind, label = "rtl", rtl
        pieces.append((leg.start_s, leg.end_s, label, kind, wh))
    land_label = next((p[2] for p in pieces if p[3] == "land"), "landing")
    for ov in traj.overheads:
        span = ov.end_s - ov.start_s
        if ov.kind == "takeoff":
            kind, label = "takeoff", "take-off"
            wh = power.takeoff_ground_w * span * WH_PER_J
        elif ov.kind == "landing":
            kind, label = "land", land_label
            wh = power.landing_ground_w * span * WH_PER_J
        else:
            wh = _hover_wh(power, traj.wind, ov.pos_enu_m[2] - ground, span)
            if ov.kind in ("waypoint", "turn") and ov.id in served:
                kind, label = "leg", leg_label[ov.id]
            else:
                kind, label = "rtl", rtl
        pieces.append((ov.start_s, ov.end_s, label, kind, wh))
    for hv in traj.hovers:
        wh = _hover_wh(power, traj.wind, hv.pos_enu_m[2] - ground, hv.end_s - hv.start_s)
        pieces.append((hv.start_s, hv.end_s, f"hover at {hv.id}", "hover", wh))
    pieces.sort(key=lambda p: (p[0], p[1]))
    return _merge(pieces)


def energy_curve(traj: Trajectory, power: PowerModel,
                 items: tuple[EnergyItem, ...] | None = None,
                 ) -> tuple[FloatArray, FloatArray]:
    """Times (s) and the energy used by then (Wh), at every stretch's boundary of
    `trajectory_energy` (linear within a stretch): the battery over the mission."""
    items = trajectory_energy(traj, power) if items is None else items
    t = np.array([0.0, *(it.end_s for it in items)])
    used = np.concatenate([[0.0], np.cumsum([it.wh for it in items])])
    return t, used


def _merge(pieces: list[tuple[float, float, str, EnergyKind, float]]) -> tuple[
        EnergyItem, ...]:
    """Adjacent pieces of the same label and kind as one item."""
    out: list[EnergyItem] = []
    for t0, t1, label, kind, wh in pieces:
        if out and out[-1].label == label and out[-1].kind == kind:
            prev = out[-1]
            out[-1] = EnergyItem(label, kind, prev.start_s, max(prev.end_s, t1), prev.wh + wh)
        else:
            out.append(EnergyItem(label, kind, t0, t1, wh))
    return tuple(out)


def _hover_wh(power: PowerModel, wind: Wind, height_m: float, duration_s: float) -> float:
    """Hovering `duration_s` at `height_m`: P at the wind's airspeed there."""
    w = wind.speed_m_s * float(wind.factor_at(height_m))
    return float(power.level_w(w)) * max(duration_s, 0.0) * WH_PER_J


# --------------------------------------------------------------------------------------
# Energy matrix (closed-form speed profiles, vectorised)
# --------------------------------------------------------------------------------------

# Gauss-Legendre nodes and weights on [0, 1] for each phase of a ramp
_GL_X, _GL_W = np.polynomial.legendre.leggauss(8)
_GL_X = 0.5 * (_GL_X + 1.0)
_GL_W = 0.5 * _GL_W


def _ramp_phases(d: FloatArray, v: FloatArray, a: FloatArray, j: FloatArray) -> tuple[
        FloatArray, FloatArray, FloatArray]:
    """Peak acceleration a_p, peak speed v_p and cruise time t_c of symmetric jerk-limited
    rest-to-rest moves (the three cases of `motion.rest_to_rest_duration`)."""
    a_star = np.minimum(a, np.sqrt(v * j))
    ramp = v / a_star + a_star / j
    q = a * a / j
    v_acc = 2.0 * d * a / (q + np.sqrt(q * q + 4.0 * d * a))
    t_jerk = np.cbrt(32.0 * d / j)
    cruise = d >= v * ramp
    accel = ~cruise & (d >= 2.0 * a * q / j)
    a_p = np.where(cruise, a_star, np.where(accel, a, j * t_jerk / 4.0))
    v_p = np.where(cruise, v, np.where(accel, v_acc, a_p * a_p / j))
    with np.errstate(divide="ignore", invalid="ignore"):
        t_c = np.where(cruise, (d - v * ramp) / np.where(v > 0, v, 1.0), 0.0)
    return a_p, v_p, np.maximum(t_c, 0.0)


def _ramp_samples(a_p: FloatArray, v_p: FloatArray, j: FloatArray) -> tuple[
        FloatArray, FloatArray, FloatArray]:
    """Speeds and accelerations (..., 24) at the Gauss-Legendre nodes of the three phases
    of the ramp from rest to v_p, and the quadrature weights (s) of each node."""
    t1 = a_p / j  # jerk up (and down)
    with np.errstate(divide="ignore", invalid="ignore"):
        t2 = np.where(a_p > 0.0, np.maximum(v_p / np.where(a_p > 0, a_p, 1.0) - t1, 0.0), 0.0)
    x, w = _GL_X, _GL_W
    tau1 = t1[..., None] * x
    s1 = 0.5 * j[..., None] * tau1 ** 2
    v1 = 0.5 * j * t1 * t1
    s2 = v1[..., None] + a_p[..., None] * t2[..., None] * x
    tau3 = t1[..., None] * (1.0 - x)  # time left to the peak
    s3 = v_p[..., None] - 0.5 * j[..., None] * tau3 ** 2
    speeds = np.concatenate([s1, s2, s3], axis=-1)
    accels = np.concatenate([j[..., None] * tau1, np.broadcast_to(a_p[..., None], s2.shape),
                             j[..., None] * tau3], axis=-1)
    weights = np.concatenate([t1[..., None] * w, t2[..., None] * w, t1[..., None] * w],
                             axis=-1)
    return speeds, accels, weights


def legs_energy_wh(delta_enu_m: ArrayLike, profile: VehicleProfile, power: PowerModel,
                   wind: Wind = CALM, height_m: ArrayLike | None = None,
                   nose_en: tuple[float, float] | None = None,
                   max_speed_m_s: float | None = None, any_nose: bool = False) -> FloatArray:
    """Energy (Wh) of straight rest-to-rest legs `delta_enu_m` (..., 3), flown as
    `motion.build_trajectory` flies them (path limits, the wind's ground speed at the
    legs' mean `height_m`, the nose along `nose_en` for one leg, or `any_nose`: the
    slowest any nose gives, `motion.wind_speeds`), without overheads."""
    prof = profile
    if max_speed_m_s is not None:
        prof = profile_with(profile, max_speed_m_s=max_speed_m_s)
    delta = np.asarray(delta_enu_m, dtype=np.float64)
    h = np.hypot(delta[..., 0], delta[..., 1])
    dz = delta[..., 2]
    length = np.hypot(h, dz)
    speeds = wind_speeds(delta, prof, wind, height_m=height_m, nose_en=nose_en,
                         any_nose=any_nose)
    if speeds is not None:
        speeds = np.maximum(speeds, 0.01)  # no headway: a crawl, as travel_time_matrix
    v, a, j = (np.broadcast_to(np.asarray(x, dtype=np.float64), h.shape)
               for x in path_limits(h, dz, prof, speeds))
    a_p, v_p, t_c = _ramp_phases(length, v, a, j)
    u, acc, wts = _ramp_samples(a_p, v_p, j)
    safe = np.where(length > 0.0, length, 1.0)
    frac_h = np.where(length > 0.0, h / safe, 0.0)
    frac_z = np.where(length > 0.0, dz / safe, 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        tx = np.where(h > 0.0, delta[..., 0] / np.where(h > 0, h, 1.0), 0.0)
        ty = np.where(h > 0.0, delta[..., 1] / np.where(h > 0, h, 1.0), 0.0)
    air = np.asarray(wind.air_velocity_en_m_s, dtype=np.float64)
    factor = np.ones(h.shape) if height_m is None else np.broadcast_to(
        wind.factor_at(height_m), h.shape)
    wx, wy = air[0] * factor, air[1] * factor
    along = wx * tx + wy * ty  # the wind along the track
    # a vertical leg moves with no horizontal ground speed: it meets the whole wind
    across = np.where(h > 0.0, wx * ty - wy * tx, np.hypot(wx, wy))

    def p(speed: FloatArray, accel: FloatArray) -> FloatArray:
        """Power at path speed and acceleration (..., k) along the legs."""
        fh, fz = frac_h[..., None], frac_z[..., None]
        airspeed = np.hypot(speed * fh - along[..., None], across[..., None])
        return np.asarray(power.power_w(airspeed, speed * fz, np.abs(accel * fh), accel * fz))

    # the stop mirrors the start: the same speeds, the opposite acceleration
    ramp_j = np.sum((p(u, acc) + p(u, -acc)) * wts, axis=-1)
    cruise_j = p(v_p[..., None], np.zeros((*v_p.shape, 1)))[..., 0] * t_c
    out = (ramp_j + cruise_j) * WH_PER_J
    return np.where(length > 0.0, out, 0.0)


def takeoff_energy_wh(profile: VehicleProfile, power: PowerModel, climb_m: float,
                      wind: Wind = CALM) -> float:
    """The take-off: `takeoff_overhead_s` armed on the ground, then the vertical climb of
    `climb_m` to the service altitude (in the wind at its mean height)."""
    climb = float(legs_energy_wh(np.array([0.0, 0.0, climb_m]), profile, power, wind,
                                 height_m=0.5 * climb_m))
    return power.takeoff_ground_w * profile.takeoff_overhead_s * WH_PER_J + climb


def ending_energy_wh(start_enu_m: ArrayLike, point_enu_m: ArrayLike, altitude_m: float,
                     profile: VehicleProfile, power: PowerModel,
                     end: Literal["rtl", "land"] = "rtl", wind: Wind = CALM) -> float:
    """Ending the mission at `point_enu_m` (RTL and landing, or landing there), as
    `motion.build_trajectory` flies it after the last hover, to the disarm: for "rtl" a
    climb to the RTL altitude if below it, the leg home at the RTL speed (an RTL that
    keeps its heading as slow as any nose makes it, as `timing.ending_times_s` times it), its
    overhead and the loiter above the start; then the land controller."""
    points = np.asarray(point_enu_m, dtype=np.float64).reshape(1, 3)
    return float(_endings_wh(np.asarray(start_enu_m, dtype=np.float64), points, altitude_m,
                             profile, power, end, wind)[0])


def _endings_wh(start: FloatArray, points: FloatArray, altitude_m: float,
                profile: VehicleProfile, power: PowerModel, end: Literal["rtl", "land"],
                wind: Wind) -> FloatArray:
    """`ending_energy_wh` of every point (N, 3), vectorised."""
    sx, sy, sz = (float(c) for c in start)
    pz = points[:, 2]
    zeros = np.zeros(pz.shape)
    wh = np.zeros(pz.shape)
    if end == "rtl":
        rtl_z = max(altitude_m, sz + profile.rtl_alt_m)
        up = np.maximum(rtl_z - pz, 0.0)
        wh += legs_energy_wh(np.stack([zeros, zeros, up], axis=-1), profile, power, wind,
                             height_m=pz + 0.5 * up - sz)
        here_z = np.maximum(pz, rtl_z)  # an aerial user above the RTL altitude: sloped
        home = np.stack([sx - points[:, 0], sy - points[:, 1], rtl_z - here_z], axis=-1)
        height = 0.5 * (here_z + rtl_z) - sz
        # an RTL that keeps its heading: as slow as any nose makes it (build_trajectory)
        wh += legs_energy_wh(home, profile, power, wind, height_m=height,
                             max_speed_m_s=profile.rtl_speed_m_s,
                             any_nose=profile.rtl_keeps_heading)
        moved = np.linalg.norm(home, axis=-1) > 0.0
        rtl_v = profile.max_speed_m_s if profile.rtl_speed_m_s is None else profile.rtl_speed_m_s
        # its overhead, and what a leg into the wind takes beyond its triangle
        arrive_s = float(profile.waypoint_overhead_at(rtl_v)) + headwind_extra_s(
            home[:, :2], profile, wind, height)
        wh += np.where(moved, _hover_wh(power, wind, rtl_z - sz, 1.0) * arrive_s, 0.0)
        wh += _hover_wh(power, wind, rtl_z - sz, profile.rtl_loiter_s)
        pz = np.full(pz.shape, rtl_z)
    # the land controller: the descent speed to LAND_ALT_LOW, the land speed below it,
    # then the ground to the disarm
    low_z = np.minimum(pz, sz + profile.land_alt_low_m)
    wh += legs_energy_wh(np.stack([zeros, zeros, low_z - pz], axis=-1), profile, power, wind,
                         height_m=0.5 * (pz + low_z) - sz)
    slow = profile
    if profile.land_speed_m_s is not None:
        slow = profile_with(profile, descent_speed_m_s=profile.land_speed_m_s)
    wh += legs_energy_wh(np.stack([zeros, zeros, np.minimum(sz - low_z, 0.0)], axis=-1), slow,
                         power, wind, height_m=0.5 * np.maximum(low_z - sz, 0.0))
    return wh + power.landing_ground_w * profile.land_detect_s * WH_PER_J


def node_hover_w(start_enu_m: ArrayLike, hover_points_enu_m: ArrayLike, altitude_m: float,
                 power: PowerModel, wind: Wind = CALM) -> FloatArray:
    """(U+1,) the power (W) hovering above the start at `altitude_m` (index 0) and at each
    hover point, in the wind at its height (`Problem.hover_w`)."""
    start = np.asarray(start_enu_m, dtype=np.float64)
    hover = np.asarray(hover_points_enu_m, dtype=np.float64).reshape(-1, 3)
    heights = np.concatenate([[altitude_m], hover[:, 2]]) - start[2]
    w_at = wind.speed_m_s * wind.factor_at(heights)
    return np.asarray(power.level_w(w_at), dtype=np.float64).reshape(len(heights))


def energy_matrix(start_enu_m: ArrayLike, hover_points_enu_m: ArrayLike, altitude_m: float,
                  holds_s: ArrayLike, profile: VehicleProfile, power: PowerModel,
                  end: Literal["rtl", "land"] = "rtl", wind: Wind = CALM) -> FloatArray:
    """`Problem.energy_wh` (U+1, U+1), Wh: [i, j+1] flying from node i (0: above the start,
    take-off included) to user j with its waypoint overhead and hovering its hold
    `holds_s[j]` (the commanded hold, `timing.commanded_holds`); [j+1, 0] ending the
    mission from user j (`ending_energy_wh`); [0, 0] the take-off and ending with no user.
    Indexed like `motion.travel_time_matrix`; legs as `legs_energy_wh`."""
    start = np.asarray(start_enu_m, dtype=np.float64)
    hover = np.asarray(hover_points_enu_m, dtype=np.float64).reshape(-1, 3)
    holds = np.asarray(holds_s, dtype=np.float64)
    u = hover.shape[0]
    if holds.shape != (u,):
        raise ValueError(f"holds_s must have one entry per user ({u}), got {holds.shape}")
    above = np.array([start[0], start[1], altitude_m])
    nodes = np.vstack([above[None, :], hover])
    delta = nodes[None, :, :] - nodes[:, None, :]
    heights = 0.5 * (nodes[None, :, 2] + nodes[:, None, 2]) - start[2]
    length = np.linalg.norm(delta, axis=-1)
    out = np.zeros((u + 1, u + 1))
    rows = max(1, 200_000 // max(u + 1, 1))  # bound the (rows, U+1, 24) temporaries
    for r0 in range(0, u + 1, rows):
        r1 = min(u + 1, r0 + rows)
        out[r0:r1] = legs_energy_wh(delta[r0:r1], profile, power, wind, heights[r0:r1])
    hover_w = node_hover_w(start, hover, altitude_m, power, wind)[1:]
    overhead = np.where(length[:, 1:] > 0.0,
                        float(profile.waypoint_overhead_at(profile.max_speed_m_s)), 0.0) + \
        headwind_extra_s(delta[:, 1:, :2], profile, wind, heights[:, 1:])
    out[:, 1:] += hover_w[None, :] * (overhead + holds[None, :]) * WH_PER_J
    out[0, 1:] += takeoff_energy_wh(profile, power, altitude_m - float(start[2]), wind)
    out[1:, 0] = _endings_wh(start, hover, altitude_m, profile, power, end, wind)
    none = build_trajectory(tuple(float(c) for c in start), [], altitude_m, profile, end, wind)
    out[0, 0] = sum(item.wh for item in trajectory_energy(none, power))
    np.fill_diagonal(out[1:, 1:], 0.0)
    return out
