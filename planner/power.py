"""The power model and the battery of a rotary-wing UAV (issue 22): plain values only.

`PowerModel` is Zeng, Xu and Zhang (2019), "Energy minimization for wireless
communication with rotary-wing UAV", eq. (12), with climb, descent, acceleration and
on-the-ground terms; `Battery` the pack and its reserve. They live apart from
`planner.energy` (which integrates them over trajectories) so that the vehicle profiles can
carry a power model without importing motion. docs/energy.md has the terms and the fit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["GRAVITY_M_S2", "Battery", "PowerModel"]

FloatArray = NDArray[np.float64]
GRAVITY_M_S2 = 9.80665


@dataclass(frozen=True)
class PowerModel:
    """Electrical power (W) of a rotary-wing UAV: Zeng et al. 2019 eq. (12) plus climb.

    `blade_profile_w` P0 and `induced_w` Pi are the hover's two parts (P(0) = P0 + Pi),
    `tip_speed_m_s` U_tip, `induced_velocity_m_s` v0 (the mean rotor induced velocity in
    hover), `parasite_w_s3_m3` k = d0 rho s A / 2 (W per (m/s)^3); `climb_w_s_m` c_up and
    `descent_w_s_m` c_down the power added per m/s of climb and saved per m/s of descent;
    `takeoff_ground_w` the mean drawn on the ground during the take-off overhead (arming
    delay, spool-up, throttle ramp), `landing_ground_w` from touchdown to the disarm.
    `thrust_scaled`: accelerating multiplies the power by |a + g| / g, the extra thrust
    it takes (ArduPilot SITL draws current in proportion to thrust, SIM_Motor.cpp).
    `source` says where the numbers come from.
    """

    blade_profile_w: float
    induced_w: float
    tip_speed_m_s: float
    induced_velocity_m_s: float
    parasite_w_s3_m3: float
    climb_w_s_m: float = 0.0
    descent_w_s_m: float = 0.0
    takeoff_ground_w: float = 0.0
    landing_ground_w: float = 0.0
    thrust_scaled: bool = True
    source: str = ""

    def __post_init__(self) -> None:
        for name in ("tip_speed_m_s", "induced_velocity_m_s"):
            value = getattr(self, name)
            if not _real(value) or not math.isfinite(value) or value <= 0.0:
                raise ValueError(f"{name} must be a positive finite number, got {value!r}")
        for name in ("blade_profile_w", "induced_w", "parasite_w_s3_m3", "climb_w_s_m",
                     "descent_w_s_m", "takeoff_ground_w", "landing_ground_w"):
            value = getattr(self, name)
            if not _real(value) or not math.isfinite(value) or value < 0.0:
                raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
        if self.blade_profile_w + self.induced_w <= 0.0:
            raise ValueError("blade_profile_w + induced_w (the hover power) must be positive")
        if not isinstance(self.thrust_scaled, bool):
            raise ValueError(f"thrust_scaled must be true or false, got {self.thrust_scaled!r}")
        if not isinstance(self.source, str):
            raise ValueError(f"source must be a string, got {self.source!r}")

    @property
    def hover_w(self) -> float:
        """P(0) = P0 + Pi: hovering in still air."""
        return self.blade_profile_w + self.induced_w

    def level_w(self, airspeed_m_s: ArrayLike) -> FloatArray | float:
        """P(V) of level flight at airspeed V (m/s), Zeng et al. 2019 eq. (12)."""
        v = np.abs(np.asarray(airspeed_m_s, dtype=np.float64))
        v2 = v * v
        v0_2 = self.induced_velocity_m_s ** 2
        blade = self.blade_profile_w * (1.0 + 3.0 * v2 / self.tip_speed_m_s ** 2)
        # sqrt(1 + x^2) - x with x = V^2 / (2 v0^2), rationalised: 1 / (sqrt(1 + x^2) + x)
        x = v2 / (2.0 * v0_2)
        induced = self.induced_w * np.sqrt(1.0 / (np.sqrt(1.0 + x * x) + x))
        out = blade + induced + self.parasite_w_s3_m3 * v2 * v
        return float(out) if out.ndim == 0 else out

    def power_w(self, airspeed_m_s: ArrayLike, climb_m_s: ArrayLike = 0.0,
                accel_h_m_s2: ArrayLike = 0.0, accel_z_m_s2: ArrayLike = 0.0,
                ) -> FloatArray | float:
        """Power at horizontal airspeed V and vertical speed v_z (m/s, up positive): P(V)
        + c_up v_z climbing, - c_down |v_z| descending, never below 0; with
        `thrust_scaled`, times |a + g| / g for the horizontal and vertical accelerations."""
        vz = np.asarray(climb_m_s, dtype=np.float64)
        extra = np.where(vz > 0.0, self.climb_w_s_m * vz, self.descent_w_s_m * vz)
        out = np.maximum(np.asarray(self.level_w(airspeed_m_s)) + extra, 0.0)
        if self.thrust_scaled:
            out = out * np.hypot(accel_h_m_s2, GRAVITY_M_S2 + np.asarray(accel_z_m_s2)) \
                / GRAVITY_M_S2
        return float(out) if out.ndim == 0 else out


def _real(value: object) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


@dataclass(frozen=True)
class Battery:
    """The battery: `capacity_wh` (Wh), `voltage_v` its nominal voltage (V; mAh = Wh /
    V), `reserve_pct` the share that must be left at landing (%). `from_mah` builds one
    from a capacity in mAh."""

    capacity_wh: float
    voltage_v: float
    reserve_pct: float = 20.0

    def __post_init__(self) -> None:
        for name in ("capacity_wh", "voltage_v"):
            value = getattr(self, name)
            if not _real(value) or not math.isfinite(value) or value <= 0.0:
                raise ValueError(f"{name} must be a positive finite number, got {value!r}")
        if not _real(self.reserve_pct) or not 0.0 <= self.reserve_pct < 100.0:
            raise ValueError(f"reserve_pct must be within [0, 100), got {self.reserve_pct!r}")

    @classmethod
    def from_mah(cls, capacity_mah: float, voltage_v: float,
                 reserve_pct: float = 20.0) -> Battery:
        """A battery of `capacity_mah` mAh at `voltage_v` V: capacity mAh x V / 1000 Wh."""
        return cls(capacity_mah * voltage_v / 1000.0, voltage_v, reserve_pct)

    @property
    def capacity_mah(self) -> float:
        return self.capacity_wh / self.voltage_v * 1000.0

    @property
    def budget_wh(self) -> float:
        """What a mission may use: the capacity above the reserve (Wh)."""
        return self.capacity_wh * (1.0 - self.reserve_pct / 100.0)

    def mah(self, wh: float) -> float:
        """`wh` as mAh at the nominal voltage."""
        return wh / self.voltage_v * 1000.0

    def left_pct(self, used_wh: float) -> float:
        """The charge left (%) after using `used_wh`."""
        return 100.0 * (1.0 - used_wh / self.capacity_wh)
