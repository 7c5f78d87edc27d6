"""The flight check: fly a planned trajectory in JSBSim and judge how it went.

`fly` runs the closed loop (JSBSim at `dt_s`, the Python cascade of `controller` at
the same rate) and returns a `FlightLog`; `check_flight` compares the log with the
plan and the airframe's limits and returns a `FlightCheck` with a verdict and its
reasons; `airframe_envelope` gives the speed and acceleration an airframe can hold,
and `check_plan` flags a plan that asks for more before anything is flown.

The trajectory is any object with ``duration_s``, ``state_at(t) -> (pos, vel, acc)``
(ENU metres, m/s, m/s^2 relative to the take-off point), ``legs`` and ``hovers`` (see
`planner.motion`). The vehicle starts at rest on the ground at ``state_at(0)``; the
ground is taken as flat at that height.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal, Protocol

import numpy as np

from planner.errors import FlightCheckError
from planner.flight.controller import CascadeController, Gains
from planner.flight.model import (
    G_M_S2,
    RHO_SL_KG_M3,
    Airframe,
    load_airframe,
    new_fdm,
    quiet_jsbsim,
)
from planner.legs import leg_labels

__all__ = [
    "Envelope",
    "FlightCheck",
    "FlightLimits",
    "FlightLog",
    "HoverCheck",
    "LegCheck",
    "Trajectory",
    "Turbulence",
    "airframe_envelope",
    "check_flight",
    "check_plan",
    "fly",
    "motor_energy_wh",
    "steady_speed_at_tilt",
]

_FT = 0.3048
_TILT_WINDOW_S = 10.0  # how far back a tracking failure looks for the tilt limit
_WGS84_A = 6378137.0
_WGS84_E2 = 6.69437999014e-3


class Trajectory(Protocol):
    """What the flight check needs of a planned trajectory (see `planner.motion`)."""

    @property
    def duration_s(self) -> float: ...

    @property
    def legs(self) -> Sequence[Any]: ...

    @property
    def hovers(self) -> Sequence[Any]: ...

    def state_at(self, t_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]: ...


@dataclass(frozen=True)
class Turbulence:
    """JSBSim's MIL-F-8785C (Dryden) turbulence.

    `wind_20ft_m_s` is the mean wind speed 20 ft above ground that sets the intensity
    below 1000 ft (sigma_w = 0.1 x it); `severity` the probability-of-exceedance index
    of the spec (3 light, 4 moderate, 6 severe); `seed` JSBSim's random seed.
    """

    wind_20ft_m_s: float = 7.5
    severity: int = 3
    seed: int = 1

    def __post_init__(self) -> None:
        if not math.isfinite(self.wind_20ft_m_s) or self.wind_20ft_m_s < 0.0:
            raise ValueError(f"wind_20ft_m_s must be >= 0, got {self.wind_20ft_m_s!r}")
        if self.severity not in range(8):
            raise ValueError(f"severity must be an integer 0..7, got {self.severity!r}")


# ArduPilot SITL's physics runs at the copter's loop rate (SCHED_LOOP_RATE 400 Hz,
# SIM_Aircraft::adjust_frame_time); its gust filter is defined per physics step.
SITL_PHYSICS_HZ = 400.0
_SITL_GUST_IIR = 0.98  # SIM_Aircraft::update_wind, iir_coef


@dataclass(frozen=True)
class Gusts:
    """ArduPilot SITL's gusts (SIM_WIND_TURB, SIM_Aircraft::update_wind), reproduced.

    On top of the steady wind, at each physics step: a horizontal gust whose signed
    speed is a first-order low-pass of white noise (coefficient 0.98 per step at
    SITL_PHYSICS_HZ, about 0.125 s) along a direction drawn anew each step, and a
    vertical gust filtered the same way; both have the standard deviation `sigma_m_s`
    and are off on the ground. `seed` makes a flight repeatable.
    """

    sigma_m_s: float = 0.0
    seed: int = 1

    def __post_init__(self) -> None:
        if not math.isfinite(self.sigma_m_s) or self.sigma_m_s < 0.0:
            raise ValueError(f"sigma_m_s must be >= 0, got {self.sigma_m_s!r}")

    def stepper(self, dt_s: float) -> Callable[..., tuple[float, float, float]]:
        """A function of one step of `dt_s`, returning the gust (east, north, up) m/s."""
        rng = np.random.default_rng(self.seed)
        coef = _SITL_GUST_IIR ** (dt_s * SITL_PHYSICS_HZ)
        # the stationary standard deviation stays sigma at any step length
        drive = self.sigma_m_s * math.sqrt(1.0 - coef * coef)
        state = [0.0, 0.0]

        def step(*, airborne: bool = True) -> tuple[float, float, float]:
            if not airborne:
                return (0.0, 0.0, 0.0)
            n_h, n_v, az = rng.standard_normal(), rng.standard_normal(), rng.random()
            state[0] = coef * state[0] + drive * n_h
            state[1] = coef * state[1] + drive * n_v
            a = 2.0 * math.pi * az
            return (state[0] * math.sin(a), state[0] * math.cos(a), state[1])

        return step


@dataclass(frozen=True, eq=False)
class FlightLog:
    """What was flown, sampled at `log_hz` (arrays are read-only).

    Positions ENU metres from the take-off point, velocities m/s, `attitude_rad` roll,
    pitch, yaw (rad, yaw from north), `tilt_deg` the angle of the thrust axis from the
    vertical, `motor_cmd` the four throttles (0..1), `saturated` True where a rotor
    limit changed the allocation at any step since the previous sample.
    `saturated_s` and `longest_saturation_s` are counted at every control step.
    `wind_estimate_m_s` is what the controller's disturbance observer had learnt of the
    wind (east, north; m/s) at each sample; it is never told the wind itself.
    `motor_power_w` is the electrical power of the four motors as JSBSim's brushless DC
    motor model gives it (W, the sum of V x I with V = maxvolts x throttle position and
    I its current-amperes; no battery is modelled), None when the model has no such
    property.
    """

    airframe: str
    dt_s: float
    t_s: np.ndarray
    pos_enu_m: np.ndarray
    vel_enu_m_s: np.ndarray
    planned_pos_enu_m: np.ndarray
    planned_vel_enu_m_s: np.ndarray
    attitude_rad: np.ndarray
    tilt_deg: np.ndarray
    motor_cmd: np.ndarray
    saturated: np.ndarray
    saturated_s: float
    longest_saturation_s: float
    wind_enu_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    turbulence: Turbulence | None = None
    wind_estimate_m_s: np.ndarray | None = None
    gusts: Gusts | None = None
    wind_height_m: float = 0.0  # > 0: the steady wind weakens below it (fly)
    motor_power_w: np.ndarray | None = None

    def __post_init__(self) -> None:
        for f in (
            "t_s",
            "pos_enu_m",
            "vel_enu_m_s",
            "planned_pos_enu_m",
            "planned_vel_enu_m_s",
            "attitude_rad",
            "tilt_deg",
            "motor_cmd",
            "saturated",
        ):
            getattr(self, f).setflags(write=False)
        for g in (self.wind_estimate_m_s, self.motor_power_w):
            if g is not None:
                g.setflags(write=False)

    @property
    def duration_s(self) -> float:
        """Time span of the log, s."""
        return float(self.t_s[-1] - self.t_s[0]) if len(self.t_s) else 0.0


@dataclass(frozen=True)
class Envelope:
    """What an airframe can hold in still air at sea level.

    `max_speed_m_s`: the highest steady level speed at the tilt limit (the drag
    balances the tilted thrust, and the rotors still give it at that inflow);
    `max_accel_m_s2`: horizontal acceleration at the tilt limit from hover, g tan(tilt);
    `max_climb_accel_m_s2`: (full static thrust - weight) / mass;
    `max_climb_speed_m_s`: the vertical speed at which full thrust, reduced by the
    inflow through the rotors, just carries weight plus drag.
    """

    airframe: str
    mass_kg: float
    max_tilt_deg: float
    max_speed_m_s: float
    max_accel_m_s2: float
    max_climb_accel_m_s2: float
    max_climb_speed_m_s: float
    thrust_to_weight: float
    hover_throttle: float
    drag_area_m2: float
    speed_limited_by: str


@dataclass(frozen=True)
class FlightLimits:
    """How strict the check is.

    **Arrival.** The vehicle has arrived at a point when it is within
    `arrival_radius_m` of it (3D distance) and slower than `arrival_speed_m_s`: at the
    point and at rest, as a pilot would say. A leg's flown arrival is the first time
    this holds from the leg's flown start on (see `LegCheck`). A hover must then stay
    within `hover_radius_m` of its point until its planned end (None: the arrival
    radius; the arrival may come at the edge of it, so any drift outward fails).

    **Leg times.** A leg is *late*, and fails, when it is flown slower than planned by
    more than the larger of `leg_time_tolerance` (a share of the planned time) and
    `leg_time_slack_s`. A leg flown faster by as much is reported as *early* and does
    not fail: arriving early costs no user its deadline.

    `max_tilt_deg` None means the airframe's limit; the tilt may exceed it by
    `tilt_margin_deg`, and by more for up to `max_tilt_excess_s` at a stretch: a gust
    tips the vehicle beyond the limit its controller commands for 0.05-0.15 s (SITL's
    gusts of 1.5 m/s, at the lean limit into a 7 m/s wind), as it tips ArduCopter, whose
    lean limit bounds the command too. Saturation may last `max_saturation_s` at a
    stretch; the distance to the planned position may reach `max_tracking_error_m`.
    """

    arrival_radius_m: float = 0.3
    arrival_speed_m_s: float = 0.25
    hover_radius_m: float | None = None
    leg_time_tolerance: float = 0.05
    leg_time_slack_s: float = 1.0
    max_tracking_error_m: float = 5.0
    max_tilt_deg: float | None = None
    max_saturation_s: float = 0.5
    tilt_margin_deg: float = 1.0
    max_tilt_excess_s: float = 0.5

    def __post_init__(self) -> None:
        for name in (
            "arrival_radius_m",
            "arrival_speed_m_s",
            "leg_time_tolerance",
            "leg_time_slack_s",
            "max_tracking_error_m",
            "max_saturation_s",
            "tilt_margin_deg",
            "max_tilt_excess_s",
        ):
            value = getattr(self, name)
            if not math.isfinite(value) or value < 0.0:
                raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
        if self.arrival_radius_m <= 0.0:
            raise ValueError("arrival_radius_m must be > 0")
        if self.arrival_speed_m_s <= 0.0:
            raise ValueError("arrival_speed_m_s must be > 0")
        if self.hover_radius_m is not None and not (
            math.isfinite(self.hover_radius_m) and self.hover_radius_m > 0.0
        ):
            raise ValueError(f"hover_radius_m must be > 0 or None, got {self.hover_radius_m!r}")
        if self.max_tilt_deg is not None and not 0.0 < self.max_tilt_deg < 90.0:
            raise ValueError(f"max_tilt_deg must be in (0, 90), got {self.max_tilt_deg!r}")


LegStatus = Literal["ok", "early", "late", "not arrived"]


@dataclass(frozen=True)
class LegCheck:
    """One leg, planned against flown. Times in seconds from the mission start.

    The same arrival test (`FlightLimits`: within `arrival_radius_m` of the leg's end
    point and slower than `arrival_speed_m_s`) times both the plan and the flight:

    - `planned_arrival_s`: the first time the *plan* passes the test, i.e. the start of
      its final stretch inside it; `arrival_lead_s` = `planned_end_s` -
      `planned_arrival_s`. On a stop whose last jerk phase (jerk j) passes the speed
      limit v_a it is sqrt(2 v_a / j): 0.71 s for ArduCopter's cruise legs (1 m/s^3,
      0.25 m/s), when the plan is still 6 cm short; 0.35 s on its climbs and descents.
    - `flown_start_s`: the later of the planned start and the flown arrival of the leg
      before (the vehicle follows the plan's clock, so it cannot leave earlier; if the
      leg before never arrived, the planned start).
    - `flown_end_s`: the flown arrival, the first time at or after `flown_start_s` that
      the vehicle passes the test, interpolated between log samples; searched until
      the plan has flown the next leg that moves (later passes belong to a later visit
      of the same point). None: never arrived.
    - `flown_s` = `flown_end_s` - `flown_start_s` + `arrival_lead_s`: the flown time to
      the same moment of the stop as `planned_s`, so the two compare directly (never
      negative; None if never arrived).
    - `lag_s` = `flown_end_s` - `planned_arrival_s`: how much later than the plan the
      vehicle passed the test.
    - `status`: "ok"; "late" (slower than planned beyond the tolerance: a failure);
      "early" (faster beyond it: reported, not a failure); "not arrived" (a failure).
    - `label`: the leg as a person names it (`planner.legs.leg_labels`): "take-off
      climb", "leg start -> a", "RTL climb", "return home", "descent to 10 m", "landing".
    """

    kind: str
    from_id: Any
    to_id: Any
    planned_start_s: float
    planned_end_s: float
    planned_s: float
    flown_end_s: float | None
    flown_s: float | None
    lag_s: float | None
    distance_m: float
    planned_arrival_s: float
    flown_start_s: float
    status: LegStatus
    label: str

    @property
    def arrival_lead_s(self) -> float:
        """How long before its planned end the plan passes the arrival test (s)."""
        return self.planned_end_s - self.planned_arrival_s

    @property
    def ratio(self) -> float | None:
        """Flown over planned duration (None if never arrived or planned 0 s)."""
        if self.flown_s is None or self.planned_s <= 0.0:
            return None
        return self.flown_s / self.planned_s


@dataclass(frozen=True)
class HoverCheck:
    """One hover: when it was planned to start, when the vehicle arrived, and the
    largest distance from the hover point between the flown start and the planned end
    (m).

    `flown_start_s` is the flown arrival at the hover point (the arrival test of
    `FlightLimits`, searched as for the leg that ends there; None: never reached).
    The plan's hover starts after the waypoint overhead, at rest at the point, so the
    flown start is usually earlier than `planned_start_s`.

    `planned_arrival_s` is when the plan itself passes the same test at the point (the
    `LegCheck.planned_arrival_s` of the leg that ends there): `lag_s`, the flown
    arrival minus it, is how much later than the plan the vehicle got there.
    """

    id: Any
    planned_start_s: float
    planned_end_s: float
    flown_start_s: float | None
    max_drift_m: float | None
    planned_arrival_s: float

    @property
    def lag_s(self) -> float | None:
        """Flown arrival minus the plan's own arrival at the point (s); None if never."""
        if self.flown_start_s is None:
            return None
        return self.flown_start_s - self.planned_arrival_s


@dataclass(frozen=True)
class FlightCheck:
    """The verdict on one flight; `reasons` lists every failed limit as a sentence."""

    airframe: str
    passed: bool
    reasons: tuple[str, ...]
    legs: tuple[LegCheck, ...]
    hovers: tuple[HoverCheck, ...]
    tracking_error_max_m: float
    tracking_error_rms_m: float
    max_tilt_deg: float
    saturation_share: float
    longest_saturation_s: float
    max_speed_m_s: float
    planned_max_speed_m_s: float
    planned_max_accel_m_s2: float
    envelope: Envelope
    notes: tuple[str, ...] = field(default=())
    # longest stretch beyond the tilt limit plus its margin (s)
    longest_tilt_excess_s: float = 0.0


# --- envelope -----------------------------------------------------------------------


def airframe_envelope(airframe: str | Airframe) -> Envelope:
    """Speed and acceleration limits of `airframe`, computed from its JSBSim model.

    The top speed is level flight at the tilt limit with the air along the nose, at
    sea-level density: thrust T along the tilted axis against the drag on the body's
    forward and up axes (`Airframe`: quadratic on each, plus the rotors' momentum drag
    where the model has it; or the drag along the air velocity, split onto them), T
    from the vertical balance. Then it checks the
    rotors: each must give T / 4 with V sin(tilt) of inflow along its axis; if full
    throttle cannot, the speed is lowered until it can (`speed_limited_by` says which
    bound holds). `steady_speed_at_tilt` measures it.
    """
    af = load_airframe(airframe) if isinstance(airframe, str) else airframe
    tilt = math.radians(af.max_tilt_deg)
    w = af.weight_n
    n_rot = len(af.rotors)
    k = 0.5 * RHO_SL_KG_M3 * af.drag_area_m2
    km = af.momentum_drag_coef
    st, ct = math.sin(tilt), math.cos(tilt)

    def level(v: float) -> tuple[float, float]:
        """(thrust N, horizontal force left over N) at speed v, leaning at the limit."""
        ax, au = v * ct, v * st  # the air along the body's forward and up axes
        thrust = w / ct
        for _ in range(50):  # the momentum drag grows with sqrt(thrust): fixed point
            root = math.sqrt(n_rot * thrust)
            if af.drag_on_body_axes:
                dx, du = k * ax * ax + km * ax * root, k * au * au + km * au * root
            else:  # along the air velocity, split onto the two axes
                d = k * v * v + km * v * root
                dx, du = d * ct, d * st
            thrust = max((w - dx * st + du * ct) / ct, 0.0)
        return thrust, thrust * st - dx * ct - du * st

    def thrust_ok(v: float) -> bool:
        need = level(v)[0] / n_rot
        return af.rotor_thrust_n(1.0, axial_speed_m_s=v * st) >= need

    v_drag = math.inf
    if k > 0.0 or km > 0.0:
        lo, hi = 0.0, 200.0
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if level(mid)[1] >= 0.0 else (lo, mid)
        v_drag = lo
    limited_by = "tilt"
    v_max = v_drag
    if not math.isfinite(v_drag) or not thrust_ok(v_drag):
        limited_by = "thrust"
        lo, hi = 0.0, min(v_drag, 200.0)
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if thrust_ok(mid) else (lo, mid)
        v_max = lo

    def climb_ok(v: float) -> bool:
        thrust = n_rot * af.rotor_thrust_n(1.0, axial_speed_m_s=v)
        return thrust >= w + k * v * v + km * v * math.sqrt(n_rot * thrust)

    lo, hi = 0.0, 100.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if climb_ok(mid) else (lo, mid)
    t_max = af.max_thrust_n()
    return Envelope(
        airframe=af.name,
        mass_kg=af.mass_kg,
        max_tilt_deg=af.max_tilt_deg,
        max_speed_m_s=v_max,
        max_accel_m_s2=G_M_S2 * math.tan(tilt),
        max_climb_accel_m_s2=(t_max - w) / af.mass_kg,
        max_climb_speed_m_s=lo,
        thrust_to_weight=t_max / w,
        hover_throttle=af.hover_throttle(),
        drag_area_m2=af.drag_area_m2,
        speed_limited_by=limited_by,
    )


@dataclass(frozen=True)
class _Demands:
    """The largest speeds (m/s) and accelerations (m/s^2) a plan asks for."""

    speed: float
    accel: float
    h_speed: float
    h_accel: float
    climb_speed: float
    climb_accel: float


def _plan_demands(traj: Trajectory, step_s: float = 0.01) -> _Demands:
    """Sample the plan every `step_s` seconds and keep the largest demands.

    A trajectory with a vectorised ``sample(dt_s)`` (planner.motion's) is sampled
    every 2 ms instead, fine enough for the shortest jerk phases of a real profile.
    """
    sample = getattr(traj, "sample", None)
    if callable(sample):
        _, _, v, a = sample(0.002)
        vh, ah = np.hypot(v[:, 0], v[:, 1]), np.hypot(a[:, 0], a[:, 1])
        return _Demands(
            speed=float(np.linalg.norm(v, axis=1).max()),
            accel=float(np.linalg.norm(a, axis=1).max()),
            h_speed=float(vh.max()),
            h_accel=float(ah.max()),
            climb_speed=max(float(v[:, 2].max()), 0.0),
            climb_accel=max(float(a[:, 2].max()), 0.0),
        )
    n = max(math.ceil(traj.duration_s / step_s), 1)
    vmax = amax = vh = ah = vz = az = 0.0
    for i in range(n + 1):
        _, v, a = traj.state_at(min(i * step_s, traj.duration_s))
        vmax = max(vmax, math.sqrt(v[0] ** 2 + v[1] ** 2 + v[2] ** 2))
        amax = max(amax, math.sqrt(a[0] ** 2 + a[1] ** 2 + a[2] ** 2))
        vh = max(vh, math.hypot(v[0], v[1]))
        ah = max(ah, math.hypot(a[0], a[1]))
        vz = max(vz, float(v[2]))
        az = max(az, float(a[2]))
    return _Demands(vmax, amax, vh, ah, vz, az)


def check_plan(traj: Trajectory, airframe: str | Airframe = "quad_x") -> tuple[str, ...]:
    """Reasons why `traj` asks more than `airframe` can do (empty when it fits).

    Compares the plan's horizontal speed and acceleration, and its climb speed and
    upward acceleration, with `airframe_envelope`.
    """
    env = airframe_envelope(airframe)
    d = _plan_demands(traj)
    tilt = f"at {env.max_tilt_deg:.0f} deg tilt, {env.airframe}"
    reasons = []
    if d.h_speed > env.max_speed_m_s * 1.001:
        reasons.append(
            f"requested {d.h_speed:.1f} m/s is beyond the airframe's envelope "
            f"(max {env.max_speed_m_s:.1f} m/s {tilt})"
        )
    if d.h_accel > env.max_accel_m_s2 * 1.001:
        reasons.append(
            f"requested {d.h_accel:.1f} m/s^2 is beyond the airframe's envelope "
            f"(max {env.max_accel_m_s2:.1f} m/s^2 {tilt})"
        )
    if d.climb_speed > env.max_climb_speed_m_s * 1.001:
        reasons.append(
            f"requested climb at {d.climb_speed:.1f} m/s is beyond the airframe's envelope "
            f"(max {env.max_climb_speed_m_s:.1f} m/s at full thrust, {env.airframe})"
        )
    if d.climb_accel > env.max_climb_accel_m_s2 * 1.001:
        reasons.append(
            f"requested upward acceleration {d.climb_accel:.1f} m/s^2 is beyond the "
            f"airframe's envelope (max {env.max_climb_accel_m_s2:.1f} m/s^2, {env.airframe})"
        )
    return tuple(reasons)


# --- the closed loop ----------------------------------------------------------------


def _vec3(values: Sequence[float], name: str) -> tuple[float, float, float]:
    if len(values) != 3 or not all(math.isfinite(float(v)) for v in values):
        raise ValueError(f"{name} must be three finite numbers, got {values!r}")
    return float(values[0]), float(values[1]), float(values[2])


def fly(
    traj: Trajectory,
    airframe: str | Airframe = "quad_x",
    *,
    dt_s: float = 0.005,
    wind_enu_m_s: Sequence[float] = (0.0, 0.0, 0.0),
    turbulence: Turbulence | None = None,
    log_hz: float = 20.0,
    progress: Callable[[float, float], None] | None = None,
    gains: Gains | None = None,
    hold_s: float = 5.0,
    gusts: Gusts | None = None,
    wind_height_m: float = 0.0,
) -> FlightLog:
    """Fly `traj` in JSBSim with the cascade controller and record what happened.

    The simulation runs from t = 0 to the plan's end plus `hold_s` (the last point
    held), at `dt_s` (at most 5 ms). `wind_enu_m_s` is the steady velocity of the air
    (east, north, up; m/s, where it blows to); `turbulence` adds JSBSim's Dryden
    turbulence, `gusts` ArduPilot SITL's own gust model (`Gusts`) on top of the steady
    wind. With `wind_height_m` > 0 the steady wind blows at that height above the start
    and higher, and weakens below it as sqrt(height / wind_height_m)
    (`planner.wind.Wind.factor_at`). `progress(t_s, total_s)` is called about once per
    simulated second.
    The motors idle while the plan sits on the ground. Deterministic: the same inputs
    give the same log. Raises FlightCheckError when the model cannot be loaded and
    ValueError for bad arguments.
    """
    if not 0.0 < dt_s <= 0.005:
        raise ValueError(f"dt_s must be in (0, 0.005] s, got {dt_s!r}")
    if not 0.0 < log_hz <= 1.0 / dt_s + 1e-9:
        raise ValueError(f"log_hz must be in (0, 1/dt_s], got {log_hz!r}")
    if not math.isfinite(hold_s) or hold_s < 0.0:
        raise ValueError(f"hold_s must be >= 0, got {hold_s!r}")
    duration = float(traj.duration_s)
    if not math.isfinite(duration) or duration < 0.0:
        raise ValueError(f"trajectory duration_s must be finite and >= 0, got {duration!r}")
    wind = _vec3(wind_enu_m_s, "wind_enu_m_s")
    af = load_airframe(airframe) if isinstance(airframe, str) else airframe

    p0, _, _ = traj.state_at(0.0)
    origin = (float(p0[0]), float(p0[1]), float(p0[2]))
    with quiet_jsbsim():
        fdm = new_fdm(af, dt_s)
        fdm["ic/lat-geod-deg"] = 0.0
        fdm["ic/long-gc-deg"] = 0.0
        fdm["ic/terrain-elevation-ft"] = 0.0
        fdm["ic/h-agl-ft"] = af.ground_clearance_m / _FT  # standing on its gear
        fdm["ic/psi-true-deg"] = 0.0
        if turbulence is not None:
            fdm["atmosphere/randomseed"] = turbulence.seed
            fdm["atmosphere/turb-type"] = 3  # ttMilspec: Dryden, MIL-F-8785C
            fdm["atmosphere/turbulence/milspec/windspeed_at_20ft_AGL-fps"] = (
                turbulence.wind_20ft_m_s / _FT
            )
            fdm["atmosphere/turbulence/milspec/severity"] = turbulence.severity
        else:
            fdm["atmosphere/turb-type"] = 0
        if not fdm.run_ic():
            raise FlightCheckError(f"airframe {af.name!r}: JSBSim rejected the initial conditions")
        # after run_ic: it copies the initial condition's wind (zero) over
        # atmosphere/wind-*, so a wind set before it was silently lost
        fdm["atmosphere/wind-north-fps"] = wind[1] / _FT
        fdm["atmosphere/wind-east-fps"] = wind[0] / _FT
        fdm["atmosphere/wind-down-fps"] = -wind[2] / _FT
        fdm["propulsion/set-running"] = -1
        rho = fdm["atmosphere/rho-slugs_ft3"] * 515.378818
        return _run_loop(
            fdm,
            af,
            traj,
            origin,
            duration,
            dt_s,
            log_hz,
            hold_s,
            wind,
            turbulence,
            progress,
            gains,
            rho,
            gusts,
            wind_height_m,
        )


def _track_headings(traj: Any) -> list[tuple[float, float]]:
    """(planned start s, heading rad from north) of each cruise leg the vehicle turns
    its nose along: ArduCopter's WP_YAW_BEHAVIOR default faces the next waypoint, except
    in RTL, which keeps the heading it has (so does a climb or a descent). The drag of
    the vehicle is not the same on every side of it (quad_x's, like SITL's, acts on
    each body axis), so the heading changes what a leg in wind can make good. A leg
    the plan times with another heading (`Leg.nose_deg`: ArduCopter's RTL in wind, its
    nose swung toward side-on while it hovered at the last stop) is flown with it."""
    out = []
    for leg in getattr(traj, "legs", ()):
        de, dn = (float(leg.end_enu_m[i]) - float(leg.start_enu_m[i]) for i in (0, 1))
        if leg.kind != "cruise" or math.hypot(de, dn) <= 1.0:
            continue
        nose = getattr(leg, "nose_deg", None)
        out.append((float(leg.start_s),
                    math.atan2(de, dn) if nose is None else math.radians(nose)))
    return out


def _run_loop(
    fdm: Any,
    af: Airframe,
    traj: Trajectory,
    origin: tuple[float, float, float],
    duration: float,
    dt_s: float,
    log_hz: float,
    hold_s: float,
    wind: tuple[float, float, float],
    turbulence: Turbulence | None,
    progress: Callable[[float, float], None] | None,
    gains: Gains | None,
    rho: float,
    gusts: Gusts | None = None,
    wind_height_m: float = 0.0,
) -> FlightLog:
    """The 200 Hz loop: read state, control, write throttles, step JSBSim, log."""
    pm = fdm.get_property_manager()
    gust_step = None if gusts is None or gusts.sigma_m_s == 0.0 else gusts.stepper(dt_s)
    sheared = wind_height_m > 0.0 and any(wind)

    def node(name: str) -> Any:
        n = pm.get_node(name)
        if n is None:
            raise FlightCheckError(f"airframe {af.name!r}: JSBSim has no property {name}")
        return n

    lat_n, lon_n, h_n = (
        node(p) for p in ("position/lat-geod-rad", "position/long-gc-rad", "position/h-sl-meters")
    )
    vn_n, ve_n, vd_n = (node(f"velocities/v-{a}-fps") for a in ("north", "east", "down"))
    phi_n, th_n, psi_n = (node(f"attitude/{a}-rad") for a in ("phi", "theta", "psi"))
    p_n, q_n, r_n = (node(f"velocities/{a}-rad_sec") for a in ("p", "q", "r"))
    motor_nodes = [node(p) for p in af.spec.motor_properties]
    wind_n = [node(f"atmosphere/wind-{a}-fps") for a in ("east", "north", "down")]
    # the motors' own current and throttle position (FGBrushLessDCMotor, JSBSim 1.2+)
    power_nodes = [(pm.get_node(f"fcs/throttle-pos-norm[{i}]"),
                    pm.get_node(f"propulsion/engine[{i}]/current-amperes"))
                   for i in range(len(motor_nodes))]
    has_power = all(a is not None and b is not None for a, b in power_nodes)
    volts = af.motor.max_volts

    lat0, lon0, h0 = lat_n.get_double_value(), lon_n.get_double_value(), h_n.get_double_value()
    s0 = math.sin(lat0)
    den = math.sqrt(1.0 - _WGS84_E2 * s0 * s0)
    k_north = _WGS84_A * (1.0 - _WGS84_E2) / den**3 + h0  # meridian radius, m/rad
    k_east = (_WGS84_A / den + h0) * math.cos(lat0)  # parallel radius, m/rad
    ox, oy, oz = origin

    ctrl = CascadeController(af, gains, dt_s=dt_s, rho_kg_m3=rho)
    ctrl.reset(psi_n.get_double_value())
    turns = _track_headings(traj)
    turn = 0

    total_s = duration + hold_s
    n_steps = round(total_s / dt_s) + 1
    log_every = max(round(1.0 / (log_hz * dt_s)), 1)
    n_log = (n_steps - 1) // log_every + 1
    ref_every = max(round(0.02 / dt_s), 1)  # reference sampled at 50 Hz
    progress_every = max(round(1.0 / dt_s), 1)

    t_log = np.empty(n_log)
    pos_log = np.empty((n_log, 3))
    vel_log = np.empty((n_log, 3))
    ppos_log = np.empty((n_log, 3))
    pvel_log = np.empty((n_log, 3))
    att_log = np.empty((n_log, 3))
    tilt_log = np.empty(n_log)
    cmd_log = np.empty((n_log, 4))
    sat_log = np.zeros(n_log, dtype=bool)
    wind_log = np.zeros((n_log, 2))
    power_log = np.zeros(n_log)

    ft = _FT
    sat_s = 0.0
    run_s = 0.0
    longest = 0.0
    sat_since_log = False
    rp = rv = ra = (0.0, 0.0, 0.0)
    t_ref = 0.0
    throttle = ctrl.throttle
    j = 0
    for k in range(n_steps):
        t = k * dt_s
        if k % ref_every == 0:
            t_ref = min(t, duration)
            while turn < len(turns) and t_ref >= turns[turn][0]:
                ctrl.yaw_hold = turns[turn][1]
                turn += 1
            p_, v_, a_ = traj.state_at(t_ref)
            rp = (float(p_[0]), float(p_[1]), float(p_[2]))
            rv = (float(v_[0]), float(v_[1]), float(v_[2]))
            ra = (float(a_[0]), float(a_[1]), float(a_[2]))
            if t >= duration:
                rv = ra = (0.0, 0.0, 0.0)
            ref_p, ref_v, ref_a = rp, rv, ra
        else:
            # between samples: second-order extrapolation of the 50 Hz reference
            tau = min(t, duration) - t_ref
            ref_p = (
                rp[0] + tau * (rv[0] + 0.5 * tau * ra[0]),
                rp[1] + tau * (rv[1] + 0.5 * tau * ra[1]),
                rp[2] + tau * (rv[2] + 0.5 * tau * ra[2]),
            )
            ref_v = (rv[0] + tau * ra[0], rv[1] + tau * ra[1], rv[2] + tau * ra[2])
            ref_a = ra

        pos = (
            ox + (lon_n.get_double_value() - lon0) * k_east,
            oy + (lat_n.get_double_value() - lat0) * k_north,
            oz + h_n.get_double_value() - h0,
        )
        vel = (
            ve_n.get_double_value() * ft,
            vn_n.get_double_value() * ft,
            -vd_n.get_double_value() * ft,
        )
        att = (phi_n.get_double_value(), th_n.get_double_value(), psi_n.get_double_value())

        # the ground is flat at the start's height (where the CG rests on the gear)
        height = pos[2] - oz
        on_plan_ground = (
            ref_p[2] - oz < 0.05 and ref_v[2] < 0.05 and abs(ref_v[0]) + abs(ref_v[1]) < 0.05
        )
        if on_plan_ground and height < 0.15:
            ctrl.idle()
        else:
            rates = (p_n.get_double_value(), q_n.get_double_value(), r_n.get_double_value())
            # within 0.3 m the tilt is held small; below 5 cm the gear may touch, and
            # the observer learns nothing from the ground's reaction
            ctrl.update(pos, vel, att, rates, ref_p, ref_v, ref_a, near_ground=height < 0.3,
                        on_ground=height < 0.05)
        for mn, value in zip(motor_nodes, throttle, strict=True):
            mn.set_double_value(value)

        if ctrl.saturated:
            sat_s += dt_s
            run_s += dt_s
            longest = max(longest, run_s)
            sat_since_log = True
        else:
            run_s = 0.0

        if k % log_every == 0:
            t_log[j] = t
            pos_log[j] = pos
            vel_log[j] = vel
            ppos_log[j] = ref_p
            pvel_log[j] = ref_v
            att_log[j] = att
            # thrust axis from the vertical: cos(tilt) = cos(roll) cos(pitch)
            c = max(-1.0, min(1.0, math.cos(att[0]) * math.cos(att[1])))
            tilt_log[j] = math.degrees(math.acos(c))
            cmd_log[j] = throttle
            sat_log[j] = sat_since_log
            wind_log[j] = ctrl.wind_m_s
            if has_power:
                power_log[j] = sum(volts * tp.get_double_value() * cur.get_double_value()
                                   for tp, cur in power_nodes)
            sat_since_log = False
            j += 1
        if progress is not None and k % progress_every == 0:
            progress(t, total_s)
        if gust_step is not None or sheared:
            ge, gn, gu = (0.0, 0.0, 0.0) if gust_step is None else gust_step(
                airborne=height > 0.05)
            # the steady wind at this height: sqrt(height / wind_height_m) below it
            share = math.sqrt(min(max(height, 0.0) / wind_height_m, 1.0)) if sheared else 1.0
            wind_n[0].set_double_value((wind[0] * share + ge) / ft)
            wind_n[1].set_double_value((wind[1] * share + gn) / ft)
            wind_n[2].set_double_value(-(wind[2] * share + gu) / ft)
        if k + 1 < n_steps:
            fdm.run()

    return FlightLog(
        airframe=af.name,
        dt_s=dt_s,
        t_s=t_log[:j],
        pos_enu_m=pos_log[:j],
        vel_enu_m_s=vel_log[:j],
        planned_pos_enu_m=ppos_log[:j],
        planned_vel_enu_m_s=pvel_log[:j],
        attitude_rad=att_log[:j],
        tilt_deg=tilt_log[:j],
        motor_cmd=cmd_log[:j],
        saturated=sat_log[:j],
        saturated_s=sat_s,
        longest_saturation_s=longest,
        wind_enu_m_s=wind,
        turbulence=turbulence,
        wind_estimate_m_s=wind_log[:j],
        gusts=gusts,
        wind_height_m=wind_height_m,
        motor_power_w=power_log[:j] if has_power else None,
    )


def motor_energy_wh(log: FlightLog, start_s: float, end_s: float) -> float | None:
    """The motors' electrical energy (Wh) from `start_s` to `end_s` of a flight log
    (trapezoids over its samples, the ends interpolated); None without motor power."""
    if log.motor_power_w is None or len(log.t_s) < 2 or end_s <= start_s:
        return None if log.motor_power_w is None else 0.0
    inner = (log.t_s > start_s) & (log.t_s < end_s)
    t = np.concatenate([[start_s], log.t_s[inner], [end_s]])
    p = np.interp(t, log.t_s, log.motor_power_w)
    return float(np.sum(0.5 * (p[1:] + p[:-1]) * np.diff(t))) / 3600.0


# --- judging a flight ---------------------------------------------------------------


def _first_arrival(
    log: FlightLog,
    dist_m: np.ndarray,
    speed_m_s: np.ndarray,
    lim: FlightLimits,
    from_s: float,
    until_s: float,
) -> float | None:
    """First time in [from_s, until_s] at which the vehicle passes the arrival test.

    `dist_m` and `speed_m_s` are per log sample. Between the last sample outside the
    test and the first inside, the time is interpolated linearly in
    max(dist / radius, speed / speed limit) - 1, which crosses 0 there; this resolves
    the arrival to a few milliseconds at the default 20 Hz log (the motion over 50 ms
    is smooth). The result is never earlier than `from_s`.
    """
    t = log.t_s
    i0 = int(np.searchsorted(t, from_s - 1e-9, side="left"))
    i1 = int(np.searchsorted(t, until_s + 1e-9, side="right"))
    if i0 >= i1:
        return None
    m = np.maximum(dist_m / lim.arrival_radius_m, speed_m_s / lim.arrival_speed_m_s) - 1.0
    inside = np.flatnonzero(m[i0:i1] <= 0.0)
    if not inside.size:
        return None
    k = i0 + int(inside[0])
    if k == 0:
        return max(float(t[0]), from_s)
    m0, m1 = float(m[k - 1]), float(m[k])
    if m0 <= 0.0:  # only when k == i0: already inside when the window opened
        return from_s
    arrival = float(t[k - 1]) + (float(t[k]) - float(t[k - 1])) * m0 / (m0 - m1)
    return min(max(arrival, from_s), float(t[k]))


def _planned_arrival(
    traj: Trajectory, start_s: float, end_s: float, point: np.ndarray, lim: FlightLimits
) -> float:
    """When the plan itself passes the arrival test on a leg: the start of its final
    stretch within `arrival_radius_m` of `point` and slower than `arrival_speed_m_s`.

    Scans back from `end_s` in 5 ms steps, then bisects to 10 us. `end_s` when the plan
    does not pass the test at its end (a leg that does not end at rest).
    """

    def inside(t_s: float) -> bool:
        p, v, _ = traj.state_at(t_s)
        return bool(
            np.linalg.norm(np.asarray(p, float) - point) <= lim.arrival_radius_m
            and np.linalg.norm(np.asarray(v, float)) <= lim.arrival_speed_m_s
        )

    if end_s <= start_s or not inside(end_s):
        return end_s
    t_in = end_s
    while t_in > start_s:
        t_out = max(t_in - 0.005, start_s)
        if not inside(t_out):
            while t_in - t_out > 1e-5:
                mid = 0.5 * (t_in + t_out)
                t_in, t_out = (mid, t_out) if inside(mid) else (t_in, mid)
            return t_in
        t_in = t_out
    return start_s


def _leg_status(flown_s: float | None, planned_s: float, lim: FlightLimits) -> LegStatus:
    """'not arrived', 'late' / 'early' beyond max(tolerance x planned, slack), or 'ok'."""
    if flown_s is None:
        return "not arrived"
    tol = max(lim.leg_time_tolerance * planned_s, lim.leg_time_slack_s)
    if flown_s - planned_s > tol:
        return "late"
    if planned_s - flown_s > tol:
        return "early"
    return "ok"


def _judge_legs(
    traj: Trajectory, log: FlightLog, lim: FlightLimits, speed: np.ndarray
) -> tuple[list[LegCheck], list[float]]:
    """Time every leg (see `LegCheck`); also returns each leg's search bound (s)."""
    legs = list(traj.legs)
    moving_ends = [float(lg.end_s) for lg in legs if float(lg.end_s) > float(lg.start_s)]
    out: list[LegCheck] = []
    bounds: list[float] = []
    prev_arrival: float | None = 0.0
    labels = leg_labels(legs, float(traj.state_at(0.0)[0][2]))  # the ground: the start
    for leg, label in zip(legs, labels, strict=True):
        start, end = float(leg.start_s), float(leg.end_s)
        end_pos, _, _ = traj.state_at(end)
        point = np.asarray(end_pos, float)
        # once the plan has flown the next leg that moves, the vehicle has left this
        # point: a later pass (an RTL over the climb's end point) is another visit
        until = next((e for e in moving_ends if e > end + 1e-9), math.inf)
        # the vehicle follows the plan's clock: it leaves when the plan leaves, or when
        # it has arrived from the leg before, whichever is later
        flown_start = max(start, prev_arrival) if prev_arrival is not None else start
        dist = np.linalg.norm(log.pos_enu_m - point, axis=1)
        flown_end = _first_arrival(log, dist, speed, lim, flown_start, until)
        planned_arrival = _planned_arrival(traj, start, end, point, lim)
        planned = end - start
        flown = None if flown_end is None else flown_end - flown_start + (end - planned_arrival)
        out.append(
            LegCheck(
                kind=str(leg.kind),
                from_id=leg.from_id,
                to_id=leg.to_id,
                planned_start_s=start,
                planned_end_s=end,
                planned_s=planned,
                flown_end_s=flown_end,
                flown_s=flown,
                lag_s=None if flown_end is None else flown_end - planned_arrival,
                distance_m=float(leg.distance_m),
                planned_arrival_s=planned_arrival,
                flown_start_s=flown_start,
                status=_leg_status(flown, planned, lim),
                label=label,
            )
        )
        bounds.append(until)
        prev_arrival = flown_end
    return out, bounds


def _judge_hovers(
    traj: Trajectory,
    log: FlightLog,
    lim: FlightLimits,
    speed: np.ndarray,
    legs: Sequence[LegCheck],
    bounds: Sequence[float],
) -> list[HoverCheck]:
    """Flown start and drift of every hover (see `HoverCheck`)."""
    out: list[HoverCheck] = []
    for hv in traj.hovers:
        start, end = float(hv.start_s), float(hv.end_s)
        point = np.asarray(hv.pos_enu_m, float)
        # searched as for the leg that ends here (the last one planned to end by the
        # hover's start): from its flown start until its bound
        k = max((i for i, lc in enumerate(legs) if lc.planned_end_s <= start + 1e-6), default=-1)
        from_s = legs[k].flown_start_s if k >= 0 else 0.0
        until = bounds[k] if k >= 0 else end
        dist = np.linalg.norm(log.pos_enu_m - point, axis=1)
        flown_start = _first_arrival(log, dist, speed, lim, from_s, until)
        drift = None
        if flown_start is not None:
            sel = (log.t_s >= flown_start) & (log.t_s <= end)
            drift = float(dist[sel].max()) if sel.any() else None
        # the plan's own arrival here: that of the leg ending at this point, else the
        # hover's start (a hover with no leg to it)
        ends_here = k >= 0 and bool(
            np.linalg.norm(np.asarray(traj.state_at(legs[k].planned_end_s)[0], float) - point)
            <= 1e-6)
        planned_arrival = legs[k].planned_arrival_s if ends_here else start
        out.append(HoverCheck(hv.id, start, end, flown_start, drift, planned_arrival))
    return out


def check_flight(
    traj: Trajectory, log: FlightLog, limits: FlightLimits | None = None
) -> FlightCheck:
    """Judge `log` (a flight of `traj`) against the plan, the airframe and `limits`.

    Fails, with one sentence per reason, when: the plan exceeds the airframe's
    envelope (`check_plan`); a leg never arrives (at its end point and at rest, see
    `FlightLimits`) or is flown late beyond the tolerance (early legs are reported,
    not failed); a hover point is never reached or the vehicle leaves its radius
    during the hover; the tracking error exceeds its limit; the tilt exceeds the limit
    (plus `tilt_margin_deg` for transients); a saturation lasts longer than
    `max_saturation_s`. Per-leg timing is in `FlightCheck.legs` (`LegCheck`).
    """
    lim = limits if limits is not None else FlightLimits()
    af = load_airframe(log.airframe)
    env = airframe_envelope(af)
    reasons: list[str] = list(check_plan(traj, af))
    notes: list[str] = []
    demands = _plan_demands(traj)
    speed = np.linalg.norm(log.vel_enu_m_s, axis=1)
    test = f"within {lim.arrival_radius_m:g} m, below {lim.arrival_speed_m_s:g} m/s"

    legs, bounds = _judge_legs(traj, log, lim, speed)
    for lc in legs:
        name = lc.label
        if lc.status == "not arrived":
            reasons.append(f"{name} never arrived at its end point ({test})")
        elif lc.status == "late" and lc.flown_s is not None:
            reasons.append(
                f"{name} took {lc.flown_s:.1f} s flown vs {lc.planned_s:.1f} s planned "
                f"({100.0 * (lc.flown_s - lc.planned_s) / max(lc.planned_s, 1e-9):+.0f} %)"
            )

    hovers = _judge_hovers(traj, log, lim, speed, legs, bounds)
    hover_radius = lim.hover_radius_m if lim.hover_radius_m is not None else lim.arrival_radius_m
    for hc in hovers:
        if hc.flown_start_s is None:
            reasons.append(f"hover {hc.id} was never reached ({test})")
        elif hc.max_drift_m is not None and hc.max_drift_m > hover_radius:
            reasons.append(
                f"hover {hc.id} drifted {hc.max_drift_m:.3f} m from its point during the "
                f"hover (limit {hover_radius:g} m)"
            )

    # a vehicle that tipped over can take JSBSim's state to NaN: judge what came before
    diverged = ~np.isfinite(log.pos_enu_m).all(axis=1) | ~np.isfinite(log.vel_enu_m_s).all(axis=1)
    ok = ~diverged
    if diverged.any():
        reasons.append(
            f"the simulation diverged at t={float(log.t_s[int(np.argmax(diverged))]):.1f} s: "
            "the vehicle left controlled flight (a crash)"
        )
    err = np.linalg.norm(log.pos_enu_m[ok] - log.planned_pos_enu_m[ok], axis=1)
    err_max = float(err.max()) if err.size else 0.0
    err_rms = float(np.sqrt(np.mean(err**2))) if err.size else 0.0
    tilt_max = float(log.tilt_deg[ok].max()) if ok.any() else 0.0
    speed_max = float(speed[ok].max()) if ok.any() else 0.0
    share = log.saturated_s / log.duration_s if log.duration_s > 0 else 0.0
    tilt_limit = lim.max_tilt_deg if lim.max_tilt_deg is not None else af.max_tilt_deg

    if err_max > lim.max_tracking_error_m:
        t_worst = float(log.t_s[ok][int(np.argmax(err))])
        reason = (
            f"tracking error reached {err_max:.1f} m at t={t_worst:.1f} s "
            f"(limit {lim.max_tracking_error_m:g} m)"
        )
        # held at the tilt limit on the way there: the vehicle was flying as hard as it
        # can, so the plan (in this wind) asks more than the airframe has
        before = (log.t_s >= t_worst - _TILT_WINDOW_S) & (log.t_s <= t_worst)
        at_limit = float(np.mean(log.tilt_deg[before] >= af.max_tilt_deg - 0.5))
        if at_limit >= 0.25:
            reason += (
                f"; the tilt was at the airframe's {af.max_tilt_deg:g} deg limit for "
                f"{100 * at_limit:.0f} % of the {_TILT_WINDOW_S:g} s before: in these "
                "conditions the plan asks more than the airframe's envelope"
            )
        reasons.append(reason)
    beyond = log.tilt_deg[ok] > tilt_limit + lim.tilt_margin_deg
    tilt_excess_s = _longest_stretch_s(log.t_s[ok], beyond)
    if tilt_excess_s > lim.max_tilt_excess_s:
        reasons.append(f"tilt reached {tilt_max:.1f} deg and stayed above "
                       f"{tilt_limit + lim.tilt_margin_deg:g} deg for {tilt_excess_s:.2f} s "
                       f"at a stretch (limit {tilt_limit:g} deg; beyond it for up to "
                       f"{lim.max_tilt_excess_s:g} s is a transient)")
    elif beyond.any():
        notes.append(f"tilt reached {tilt_max:.1f} deg (limit {tilt_limit:g} deg) for "
                     f"{tilt_excess_s:.2f} s at most at a stretch: a transient, as a gust "
                     "gives")
    if log.longest_saturation_s > lim.max_saturation_s:
        reasons.append(
            f"motors saturated for {log.longest_saturation_s:.2f} s at a stretch "
            f"(limit {lim.max_saturation_s:g} s; {100.0 * share:.1f} % of the flight)"
        )
    if log.turbulence is not None or log.gusts is not None or any(log.wind_enu_m_s):
        e, n, u = log.wind_enu_m_s
        notes.append(
            f"flown in a steady wind of {math.hypot(e, n):.1f} m/s (air velocity east "
            f"{e:.1f}, north {n:.1f}, up {u:.1f} m/s)"
            + (f" with Dryden turbulence {log.turbulence}" if log.turbulence else "")
            + (f" with SITL gusts of {log.gusts.sigma_m_s:g} m/s" if log.gusts else "")
        )
    return FlightCheck(
        airframe=af.name,
        passed=not reasons,
        reasons=tuple(reasons),
        legs=tuple(legs),
        hovers=tuple(hovers),
        tracking_error_max_m=err_max,
        tracking_error_rms_m=err_rms,
        max_tilt_deg=tilt_max,
        saturation_share=share,
        longest_saturation_s=log.longest_saturation_s,
        max_speed_m_s=speed_max,
        planned_max_speed_m_s=demands.speed,
        planned_max_accel_m_s2=demands.accel,
        envelope=env,
        notes=tuple(notes),
        longest_tilt_excess_s=tilt_excess_s,
    )


def _longest_stretch_s(t_s: np.ndarray, mask: np.ndarray) -> float:
    """The longest run of consecutive samples where `mask` holds, in s (each sample lasts
    until the next; the last one as long as the one before)."""
    if not mask.any():
        return 0.0
    step = np.diff(t_s)
    dt = np.append(step, step[-1] if step.size else 0.0)
    edges = np.flatnonzero(np.diff(np.concatenate(([0], mask.astype(np.int8), [0]))))
    spans = np.concatenate(([0.0], np.cumsum(dt)))
    return float(np.max(spans[edges[1::2]] - spans[edges[::2]]))


# --- measuring the envelope ---------------------------------------------------------


@dataclass(frozen=True)
class _Dash:
    """A reference that runs away north at `speed_m_s` at `alt_m`: the velocity loop
    saturates at the tilt limit and the vehicle settles at its top speed."""

    speed_m_s: float
    alt_m: float
    duration_s: float
    legs: tuple[Any, ...] = ()
    hovers: tuple[Any, ...] = ()

    def state_at(self, t_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if t_s < 8.0:
            climb = min(t_s / 5.0, 1.0)
            vz = self.alt_m / 5.0 if t_s < 5.0 else 0.0
            return np.array([0.0, 0.0, self.alt_m * climb]), np.array([0.0, 0.0, vz]), np.zeros(3)
        return (
            np.array([0.0, self.speed_m_s * (t_s - 8.0), self.alt_m]),
            np.array([0.0, self.speed_m_s, 0.0]),
            np.zeros(3),
        )


def steady_speed_at_tilt(
    airframe: str | Airframe = "quad_x", *, run_s: float = 40.0, dt_s: float = 0.005
) -> tuple[float, float]:
    """Measure (steady ground speed m/s, mean tilt deg) flying level at the tilt limit.

    Flies a reference that runs away far faster than the airframe can follow, so the
    controller holds the tilt limit at constant altitude; averages the last 5 s.
    """
    traj = _Dash(speed_m_s=100.0, alt_m=20.0, duration_s=run_s)
    log = fly(traj, airframe, dt_s=dt_s, hold_s=0.0, log_hz=20.0)
    sel = log.t_s >= log.t_s[-1] - 5.0
    speed = float(np.mean(np.hypot(log.vel_enu_m_s[sel, 0], log.vel_enu_m_s[sel, 1])))
    return speed, float(np.mean(log.tilt_deg[sel]))
