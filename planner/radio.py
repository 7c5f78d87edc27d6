"""Radio model of the paper (eqs. (4)-(10)): channel gains, SNR, rates, transmission delays.

Ground users: probabilistic LoS/NLoS average gain d^-alpha (eqs. (4)-(6)). Aerial users:
mmWave free-space path loss plus eta_LoS in dB (eq. (8)). Rates B log2(1 + SNR) (eqs.
(7), (9)), transmission delay A_i / c_i (eq. (10)); numbers as in the paper's own text.
All functions are pure and vectorised.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from planner.errors import ScenarioError
from planner.scenario import Radio, Scenario

SPEED_OF_LIGHT_M_S = 299_792_458.0

FloatArray = NDArray[np.float64]


def dbm_to_w(dbm: ArrayLike) -> FloatArray:
    """Power in dBm to watts."""
    return 10.0 ** ((np.asarray(dbm, dtype=float) - 30.0) / 10.0)


def elevation_angle(delta_m: ArrayLike, distance_m: ArrayLike, unit: str = "deg") -> FloatArray:
    """Elevation angle phi = asin(Delta / d) (below eq. (5)), in degrees or radians."""
    ratio = np.clip(np.asarray(delta_m, float) / np.asarray(distance_m, float), -1.0, 1.0)
    phi = np.arcsin(ratio)
    return np.degrees(phi) if unit == "deg" else phi


def los_probability(phi: ArrayLike, x: float, y: float) -> FloatArray:
    """Pr(LoS) = 1 / (1 + X exp(-Y (phi - X))) (eq. (5)), phi in the unit X, Y were fit for."""
    return 1.0 / (1.0 + x * np.exp(-y * (np.asarray(phi, float) - x)))


def ground_gain(distance_m: ArrayLike, delta_m: ArrayLike, radio: Radio) -> FloatArray:
    """Average channel gain to a ground user (eqs. (4), (6)): LoS and NLoS weighted by Pr(LoS)."""
    d = np.asarray(distance_m, float)
    p_los = los_probability(
        elevation_angle(delta_m, d, radio.elevation_unit), radio.env_x, radio.env_y
    )
    g_los = d ** (-radio.path_loss_exponent)
    return p_los * g_los + (1.0 - p_los) * radio.eta_nlos * g_los


def aerial_path_loss_db(distance_m: ArrayLike, radio: Radio) -> FloatArray:
    """mmWave path loss to an aerial user, dB: 20 log10(4 pi d f / c) + eta_LoS (eq. (8))."""
    d = np.asarray(distance_m, float)
    return (
        20.0 * np.log10(4.0 * np.pi * d * radio.carrier_hz / SPEED_OF_LIGHT_M_S) + radio.eta_los_db
    )


def ground_snr(distance_m: ArrayLike, delta_m: ArrayLike, radio: Radio) -> FloatArray:
    """SNR of a ground link, P g / sigma^2 (linear)."""
    return radio.tx_power_w * ground_gain(distance_m, delta_m, radio) / dbm_to_w(radio.noise_dbm)


def aerial_snr(distance_m: ArrayLike, radio: Radio) -> FloatArray:
    """SNR of an aerial link, P / (p sigma^2) with the path loss p in linear units."""
    loss = 10.0 ** (aerial_path_loss_db(distance_m, radio) / 10.0)
    return radio.tx_power_w / (loss * dbm_to_w(radio.noise_dbm))


def shannon_rate_bps(snr: ArrayLike, bandwidth_hz: float) -> FloatArray:
    """Downlink rate c = B log2(1 + SNR), bit/s (eqs. (7), (9))."""
    return bandwidth_hz * np.log2(1.0 + np.asarray(snr, float))


def hover_points(scenario: Scenario) -> FloatArray:
    """Where the UAV hovers to serve each user, (U, 3) ENU metres.

    Above the user at the service altitude H. For an aerial user closer than
    `aerial_min_separation_m` to H, the point moves horizontally (radially away from the
    start, or east when the user is right above it) until the 3D separation equals that
    minimum, so the UAV never sits on top of another aircraft.
    """
    pos = scenario.positions_enu_m()
    h = scenario.uav.altitude_m
    sep = scenario.service.aerial_min_separation_m
    out = pos.copy()
    out[:, 2] = h
    start = np.asarray(scenario.uav.start_enu_m, float)
    for i, u in enumerate(scenario.users):
        delta = abs(h - u.enu_m[2])
        if u.kind == "aerial" and delta < sep:
            radial = pos[i, :2] - start[:2]
            norm = float(np.hypot(*radial))
            direction = radial / norm if norm > 1e-9 else np.array([1.0, 0.0])
            out[i, :2] = pos[i, :2] + direction * np.sqrt(sep**2 - delta**2)
    return out


def user_rates_bps(scenario: Scenario, points_enu_m: FloatArray | None = None) -> FloatArray:
    """Rate of each user's link from its hover point, bit/s (U,).

    Raises ScenarioError when a link gives no positive finite rate, or a rate so low that
    the service time A_i / c_i overflows (the SNR under- or overflows, e.g. a user at its
    hover point); the planner never computes with such a link.
    """
    pts = hover_points(scenario) if points_enu_m is None else points_enu_m
    pos = scenario.positions_enu_m()
    # Out-of-range links under- or overflow here (0 m: d^-alpha = inf); they are
    # reported below, with the user, instead of as numpy warnings.
    with np.errstate(divide="ignore", over="ignore", invalid="ignore", under="ignore"):
        rates = _rates_bps(scenario, pts)
        service = np.array([u.data_mbit for u in scenario.users]) * 1e6 / rates
    d = np.linalg.norm(pts - pos, axis=1)
    _check_links(scenario, rates, service, d)
    return rates


def _rates_bps(scenario: Scenario, points_enu_m: FloatArray) -> FloatArray:
    """Each user's rate (bit/s) from UAV positions `points_enu_m` (U, ..., 3): user i's
    link from every position of row i."""
    pos = scenario.positions_enu_m()
    pts = np.asarray(points_enu_m, dtype=np.float64)
    extra = (1,) * (pts.ndim - 2)
    user = pos.reshape(pos.shape[0], *extra, 3)
    d = np.linalg.norm(pts - user, axis=-1)
    delta = np.abs(pts[..., 2] - user[..., 2])
    aerial = np.array([u.kind == "aerial" for u in scenario.users]).reshape(-1, *extra)
    r = scenario.radio
    snr = np.where(aerial, aerial_snr(d, r), ground_snr(d, delta, r))
    return shannon_rate_bps(snr, r.bandwidth_hz)


# The flown check counts a user's service while the UAV is where its link gives at
# least DWELL_RATE_SHARE of the planned rate, within DWELL_RADIUS_MAX_M of the hover
# point (planner.flown.compare): a service there takes at most 1 / share as long.
DWELL_RATE_SHARE = 0.95
DWELL_RADIUS_MAX_M = 5.0
# the radius of summaries written before the radius was (ArduCopter's WPNAV_RADIUS)
LEGACY_DWELL_RADIUS_M = 2.0
_DWELL_STEP_M = 0.1


def dwell_radii_m(scenario: Scenario, points_enu_m: FloatArray | None = None,
                  share: float = DWELL_RATE_SHARE,
                  cap_m: float = DWELL_RADIUS_MAX_M) -> FloatArray:
    """(U,) how far (m, to 0.1 m, at most `cap_m`) the UAV may be from each user's hover
    point in any direction (the 6 axes and 8 diagonals, checked every 0.1 m out) with its
    link still at least `share` of the rate from the point itself. A ground user 60 m
    below keeps 95 % far beyond 5 m; an aerial user 10 m off, about a metre or two."""
    pts = hover_points(scenario) if points_enu_m is None else np.asarray(points_enu_m, float)
    axes = np.vstack([np.eye(3), -np.eye(3)])
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) / np.sqrt(3)
    dirs = np.vstack([axes, corners])  # (14, 3)
    radii = np.arange(1, round(cap_m / _DWELL_STEP_M) + 1) * _DWELL_STEP_M  # (R,)
    around = pts[:, None, None, :] + radii[None, :, None, None] * dirs[None, None, :, :]
    with np.errstate(divide="ignore", over="ignore", invalid="ignore", under="ignore"):
        base = _rates_bps(scenario, pts)
        rates = _rates_bps(scenario, around)  # (U, R, 14)
    ok = np.all(rates >= share * base[:, None, None], axis=2)  # (U, R)
    leading = np.where(ok.all(axis=1), len(radii), np.argmin(ok, axis=1))
    return np.round(leading * _DWELL_STEP_M, 6)


def _check_links(scenario: Scenario, rates: FloatArray, service_s: FloatArray,
                 distance_m: FloatArray) -> None:
    """ScenarioError naming every user whose link cannot be used (see user_rates_bps)."""
    usable = np.isfinite(rates) & (rates > 0.0) & np.isfinite(service_s)
    if usable.all():
        return
    problems = []
    for i in np.flatnonzero(~usable):
        u, rate, d = scenario.users[i], float(rates[i]), float(distance_m[i])
        where = f"users[{i}](id={u.id})"
        if not np.isfinite(rate):
            problems.append(
                f"{where}: the link budget is not a finite number at {d:g} m from the "
                "hover point (check the radio section, and that the user is not at the "
                "service altitude uav.altitude_m)")
        else:
            problems.append(
                f"{where}: the link gives {rate:.3g} bit/s at {d:g} m, so serving "
                f"{u.data_mbit:g} Mbit would take longer than any number of seconds "
                "(check radio.tx_power_w, noise_dbm, bandwidth_hz and the path loss)")
    raise ScenarioError(scenario.source, problems)


def transmission_delay_s(data_mbit: ArrayLike, rate_bps: ArrayLike) -> FloatArray:
    """t^T = A_i / c_i (eq. (10)), seconds."""
    return np.asarray(data_mbit, float) * 1e6 / np.asarray(rate_bps, float)


__all__ = [
    "aerial_path_loss_db",
    "aerial_snr",
    "dbm_to_w",
    "elevation_angle",
    "ground_gain",
    "ground_snr",
    "hover_points",
    "los_probability",
    "shannon_rate_bps",
    "transmission_delay_s",
    "user_rates_bps",
]
