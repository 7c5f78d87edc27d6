"""Vehicle motion profiles: the speed, acceleration and jerk limits a planner times legs with.

A profile is the small set of numbers that `planner.motion` needs to turn a straight
rest-to-rest leg into a duration and a jerk-limited trajectory, plus the fixed
overheads an autopilot adds on top of pure motion. The numbers of the built-in
profiles, and where each one comes from, are documented in `docs/motion.md`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from planner.power import PowerModel

__all__ = ["PROFILES", "SITL_QUAD_POWER", "VehicleProfile", "get_profile", "profile_with"]

_POSITIVE_FIELDS = (
    "max_speed_m_s",
    "max_accel_m_s2",
    "max_jerk_m_s3",
    "climb_speed_m_s",
    "descent_speed_m_s",
    "vertical_accel_m_s2",
    "vertical_jerk_m_s3",
)
_NON_NEGATIVE_FIELDS = (
    "waypoint_overhead_s",
    "takeoff_overhead_s",
    "rtl_alt_m",
    "rtl_loiter_s",
    "land_alt_low_m",
    "land_detect_s",
    "hold_lead_s",
    "waypoint_turn_s",
    "promise_margin_s",
    "headwind_s_per_m_s",
    "gust_leg_sd_s_per_m_s",
    "hover_weathervane_deg_s_per_m2_s2",
    "hover_weathervane_lead_s",
)


@dataclass(frozen=True)
class VehicleProfile:
    """Kinematic limits (SI units) and autopilot overheads of one vehicle.

    Horizontal limits apply along horizontal legs, vertical ones to climbs and
    descents; a sloped leg gets the largest path limits that keep both its
    horizontal and its vertical component within theirs (see `motion.path_limits`).

    `waypoint_overhead_s` is added once to every leg of non-zero length, between the
    arrival of the ideal motion and the start of the hover (the autopilot's own
    trajectory shaping and arrival logic), on average over the turns at the hover
    points: `waypoint_turn_s` is how much longer a leg from a hover point takes when it
    reverses the heading of the leg before than when it goes straight on (ArduCopter
    turns the nose toward the next waypoint as a leg starts), so a leg turning by theta
    gets `-(waypoint_turn_s / 2) cos(theta)` on top (`planner.timing.Problem`; at most
    twice the overhead); `takeoff_overhead_s` is spent on the
    ground before the first climb (arming delay, spool-up, throttle ramp).
    `airframe` names the JSBSim model under `aircraft/` used by the flight check,
    or None when the profile has no physical airframe.

    The end of the mission (RTL or LAND) as the autopilot flies it: the RTL returns at
    no less than `rtl_alt_m` above the start at `rtl_speed_m_s` (None: the cruise speed;
    ArduCopter's RTL ignores DO_CHANGE_SPEED), waits `rtl_loiter_s` above it, and both
    end with the land controller: down at `descent_speed_m_s` to `land_alt_low_m`, then
    at `land_speed_m_s` (None: the descent speed) to the ground, then `land_detect_s`
    until the motors are disarmed. Zeros keep a plain descent at the descent speed.

    How the autopilot holds at a waypoint: `acceptance_radius_m` is written as each
    served waypoint's acceptance radius (NAV_WAYPOINT param2; None writes 0, the
    autopilot's own radius), and `hold_lead_s` is how long before the vehicle comes to
    rest the autopilot's hold timer already runs: PX4 starts it when the vehicle enters
    the acceptance radius, still braking (MissionBlock::is_mission_item_reached_or_completed),
    so the commanded hold is the service time plus `hold_lead_s`. The timeline counts
    the service from rest either way. 0 for ArduCopter, which holds at the stop.

    `max_airspeed_m_s` is the fastest the vehicle flies through the air (its lean-angle
    limit against its drag): in wind, a leg's ground speed is what the wind triangle
    allows under both it and the commanded speed (`planner.wind`). None: no limit known,
    the commanded ground speed is flown in any wind.

    `headwind_s_per_m_s` is what a leg between hover points (or from the start) takes
    beyond its wind-triangle time per m/s of headwind along it (`motion.headwind_extra_s`):
    measured on ArduCopter SITL, not derived (docs/wind.md). The RTL has none.

    `gust_leg_sd_s_per_m_s` is the standard deviation (s) of every leg's time per m/s of
    gusts (SIM_WIND_TURB) on top of the airspeed limit's spread (`motion.travel_time_sd_matrix`):
    the autopilot's own arrival in gusts, measured on repeated SITL flights (docs/wind.md).

    `waypoint_speed_s_per_m_s` makes the waypoint overhead depend on the leg's commanded
    horizontal speed v (the cruise speed, DO_CHANGE_SPEED's c_U; the RTL's speed for the
    return): a leg's overhead is `max(0, waypoint_overhead_s + waypoint_speed_s_per_m_s v)`
    (`waypoint_overhead_at`). It may be negative: PX4 arrives at a stop faster than a
    rest-to-rest S-curve whose acceleration is fitted to its short legs says
    (docs/results/px4-sitl.md). 0 for ArduCopter: the overhead is the same at any speed.

    `rtl_keeps_heading`: the RTL's return flies with the nose where it was when the RTL
    began (ArduCopter, WP_YAW_BEHAVIOR 2: "face the next waypoint except in RTL"), not
    along its track (PX4, RTL_HDG_MD 0). In wind that heading changes what the return can
    make good (`planner.wind.ground_speed_limit_nose`). While the vehicle hovers at the
    last stop, its nose swings side-on to the wind at `hover_weathervane_deg_s_per_m2_s2`
    x w^2 x sin(2 phi) deg/s, phi the nose's angle from where the wind blows from and w
    the wind at that height (`motion.weathervaned_heading_deg`), from
    `hover_weathervane_lead_s` before the leg's motion ends (the nose swings already as
    the vehicle creeps in) until the RTL begins: measured on ArduCopter SITL's quad, 0
    where no such drift is known (docs/wind.md).

    `promise_margin_s` is the least time (s) before its deadline at which a user is
    promised by default (planner.margin_s overrides; with ruckig timing): what flights
    on this autopilot were off by, the take-off's spread included (docs/motion.md).

    `power` is the vehicle's electrical power model (`planner.power.PowerModel`, issue
    22): what its battery delivers hovering, flying, climbing. None: energy unknown.
    """

    name: str
    max_speed_m_s: float
    max_accel_m_s2: float
    max_jerk_m_s3: float
    climb_speed_m_s: float
    descent_speed_m_s: float
    vertical_accel_m_s2: float
    vertical_jerk_m_s3: float
    waypoint_overhead_s: float = 0.0
    waypoint_turn_s: float = 0.0
    takeoff_overhead_s: float = 0.0
    rtl_alt_m: float = 0.0
    rtl_speed_m_s: float | None = None
    rtl_loiter_s: float = 0.0
    land_alt_low_m: float = 0.0
    land_speed_m_s: float | None = None
    land_detect_s: float = 0.0
    max_airspeed_m_s: float | None = None
    acceptance_radius_m: float | None = None
    hold_lead_s: float = 0.0
    airframe: str | None = None
    source: str = ""
    power: PowerModel | None = None
    promise_margin_s: float = 1.5
    headwind_s_per_m_s: float = 0.0
    gust_leg_sd_s_per_m_s: float = 0.0
    waypoint_speed_s_per_m_s: float = 0.0
    rtl_keeps_heading: bool = False
    hover_weathervane_deg_s_per_m2_s2: float = 0.0
    hover_weathervane_lead_s: float = 0.0

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name.strip():
            raise ValueError("name must be a non-empty string")
        for field in _POSITIVE_FIELDS:
            value = getattr(self, field)
            if not _is_real(value) or not math.isfinite(value) or value <= 0.0:
                raise ValueError(f"{field} must be a positive finite number, got {value!r}")
        for field in _NON_NEGATIVE_FIELDS:
            value = getattr(self, field)
            if not _is_real(value) or not math.isfinite(value) or value < 0.0:
                raise ValueError(f"{field} must be a finite number >= 0, got {value!r}")
        if not (_is_real(self.waypoint_speed_s_per_m_s)
                and math.isfinite(self.waypoint_speed_s_per_m_s)):
            raise ValueError("waypoint_speed_s_per_m_s must be a finite number, got "
                             f"{self.waypoint_speed_s_per_m_s!r}")
        if not isinstance(self.rtl_keeps_heading, bool):
            raise ValueError(f"rtl_keeps_heading must be true or false, got "
                             f"{self.rtl_keeps_heading!r}")
        if self.waypoint_turn_s > 2.0 * self.waypoint_overhead_s:
            raise ValueError(f"waypoint_turn_s ({self.waypoint_turn_s!r}) must be at most "
                             "twice waypoint_overhead_s: a leg straight on takes "
                             "waypoint_overhead_s - waypoint_turn_s / 2")
        for name in ("land_speed_m_s", "rtl_speed_m_s", "max_airspeed_m_s",
                     "acceptance_radius_m"):
            value = getattr(self, name)
            if value is not None and not (
                _is_real(value) and math.isfinite(value) and value > 0.0
            ):
                raise ValueError(
                    f"{name} must be None or a positive finite number, got {value!r}")
        if self.airframe is not None and (
            not isinstance(self.airframe, str) or not self.airframe.strip()
        ):
            raise ValueError(f"airframe must be None or a non-empty string, got {self.airframe!r}")
        if not isinstance(self.source, str):
            raise ValueError(f"source must be a string, got {self.source!r}")
        if isinstance(self.power, dict):  # a summary's profile, read back (asdict)
            try:
                object.__setattr__(self, "power", PowerModel(**self.power))
            except TypeError as exc:
                raise ValueError(f"power: {exc}") from None
        if self.power is not None and not isinstance(self.power, PowerModel):
            raise ValueError(f"power must be None or a PowerModel, got {self.power!r}")


    def waypoint_overhead_at(self, speed_m_s: Any) -> Any:
        """The waypoint overhead (s) of a leg commanded at `speed_m_s` (a float or an
        array): `waypoint_overhead_s + waypoint_speed_s_per_m_s * speed`, at least 0."""
        if self.waypoint_speed_s_per_m_s == 0.0:
            return self.waypoint_overhead_s if np.ndim(speed_m_s) == 0 else np.full(
                np.shape(speed_m_s), self.waypoint_overhead_s)
        out = np.maximum(0.0, self.waypoint_overhead_s
                         + self.waypoint_speed_s_per_m_s * np.asarray(speed_m_s, dtype=float))
        return float(out) if out.ndim == 0 else out


def _is_real(value: Any) -> bool:
    """True for int/float (not bool): the profile's numeric fields."""
    return isinstance(value, int | float) and not isinstance(value, bool)


def profile_with(profile: VehicleProfile, **overrides: Any) -> VehicleProfile:
    """A copy of `profile` with some fields replaced, e.g. `max_speed_m_s=8.0`.

    The copy is validated like any profile. Raises ValueError for an unknown field
    name or an invalid value.
    """
    known = {f.name for f in dataclasses.fields(VehicleProfile)}
    unknown = sorted(set(overrides) - known)
    if unknown:
        raise ValueError(f"unknown VehicleProfile field(s): {', '.join(unknown)}")
    return dataclasses.replace(profile, **overrides)


# The part of ArduCopter's landing (ground contact to disarm, and the slow-down at
# LAND_ALT_LOW that a rest-to-rest model leaves out) measured on arducopter-sitl-A.
LAND_DETECT_MEASURED_S = 0.37

# The power drawn by ArduPilot SITL's quad (`--model quad`, SIM_Frame.cpp's default model:
# 3 kg, hover 29.3 A x 12.09 V) as its BATTERY_STATUS reports it, fitted on two SITL flights
# of missions/example.yaml (calm and 6 m/s from 60 deg), 3804 samples at 10 Hz, rms 6.4 W
# (docs/energy.md). SITL's motors draw power in proportion to thrust, so Zeng's blade and
# induced terms are not told apart by it: U_tip is fixed at Zeng et al.'s 120 m/s and the
# rest fitted by least squares (v0 on a 0.25 m/s grid).
SITL_QUAD_POWER = PowerModel(
    blade_profile_w=322.0,
    induced_w=32.3,
    tip_speed_m_s=120.0,
    induced_velocity_m_s=8.25,
    parasite_w_s3_m3=0.0307,
    climb_w_s_m=12.8,
    descent_w_s_m=10.0,
    # the mean over the 3.63 s take-off overhead (2 s armed at rest draws nothing, then
    # spool-up and the throttle ramp) and over the 1.87 s from touchdown to the disarm
    takeoff_ground_w=77.0,
    landing_ground_w=5.0,
    thrust_scaled=True,
    source="ArduPilot SITL quad, BATTERY_STATUS of two SITL flights (docs/energy.md)",
)

# Built-in profiles. Sources are in docs/motion.md; the short form is in `source`.
PROFILES: dict[str, VehicleProfile] = {
    "paper": VehicleProfile(
        name="paper",
        # The paper's constant UAV speed c_U; acceleration and jerk are made large
        # enough to be irrelevant (each leg gains v/a + a/j = 5.1 ms over d/c_U).
        max_speed_m_s=50.0,
        max_accel_m_s2=1.0e4,
        max_jerk_m_s3=1.0e8,
        climb_speed_m_s=50.0,
        descent_speed_m_s=50.0,
        vertical_accel_m_s2=1.0e4,
        vertical_jerk_m_s3=1.0e8,
        waypoint_overhead_s=0.0,
        takeoff_overhead_s=0.0,
        airframe=None,
        source="paper: c_U = 50 m/s, acceleration and jerk effectively unlimited",
    ),
    "arducopter": VehicleProfile(
        name="arducopter",
        max_speed_m_s=10.0,  # WPNAV_SPEED 1000 cm/s
        max_accel_m_s2=2.5,  # WPNAV_ACCEL 250 cm/s/s
        # WPNAV_JERK 1 m/s^3: the S-curve jerk of AUTO missions (PSC_JERK_XY, 5 m/s^3,
        # only shapes position-controller inputs); the SITL log shows 1.00 m/s^3.
        max_jerk_m_s3=1.0,
        climb_speed_m_s=2.5,  # WPNAV_SPEED_UP 250 cm/s
        descent_speed_m_s=1.5,  # WPNAV_SPEED_DN 150 cm/s
        vertical_accel_m_s2=1.0,  # WPNAV_ACCEL_Z 100 cm/s/s
        vertical_jerk_m_s3=5.0,  # PSC_JERK_Z 5 m/s^3
        # 0.30 s raised-cosine jerk ramps (2 x ATC_INPUT_TC) + 0.53 s measured track
        # time-scaling, start and arrival latency (arducopter-sitl-A, six legs).
        waypoint_overhead_s=0.83,
        # a leg from a hover point takes longer the more its heading turns there: a
        # reversal 0.9 s longer than straight on, fitted on 201 SITL legs in calm air
        # and 4-8 m/s of wind (docs/wind.md). Traced in SITL's dataflash logs: when the
        # hold ends the vehicle still sits beyond the point along the leg it came by,
        # and AC_WPNav's track_dt_scalar holds the new leg's start back while the
        # vehicle is behind it along the new leg (a reversal), not when ahead of it.
        waypoint_turn_s=0.9,
        # 2.0 s ARMING_DELAY_SEC + 0.5 s MOT_SPOOL_TIME + 0.78 s throttle slew to hover
        # (MOT_THST_HOVER 0.39 x TKOFF_SLEW_TIME 2 s) + 0.35 s measured softer stop.
        takeoff_overhead_s=3.63,
        # RTL and LAND (AC_WPNav, mode_rtl.cpp, mode_land.cpp defaults): RTL_ALT 1500 cm,
        # the return at RTL_SPEED, 0 = WPNAV_SPEED (AC_WPNav::wp_and_spline_init_cm),
        # RTL_LOIT_TIME 5000 ms, LAND_ALT_LOW 1000 cm, LAND_SPEED 50 cm/s; the descent
        # above LAND_ALT_LOW at WPNAV_SPEED_DN (LAND_SPEED_HIGH 0). LAND_DETECT_S:
        # 1 s land detector trigger + 0.5 s MOT_SPOOL_TIME + LAND_DETECT_MEASURED_S.
        rtl_alt_m=15.0,
        rtl_speed_m_s=10.0,  # RTL_SPEED 0: WPNAV_SPEED, whatever DO_CHANGE_SPEED said
        rtl_loiter_s=5.0,
        land_alt_low_m=10.0,
        land_speed_m_s=0.5,
        land_detect_s=1.5 + LAND_DETECT_MEASURED_S,
        # the SITL quad's top speed through the air straight into the wind in AUTO, at
        # ANGLE_MAX 30 deg: 10.30 m/s measured in head winds of 3.3-6.5 m/s (docs/wind.md)
        max_airspeed_m_s=10.3,
        airframe="quad_x",
        source="ArduCopter 4.7 defaults (AC_WPNav, AC_PosControl), checked on a SITL log",
        power=SITL_QUAD_POWER,
        # every completion of the 130 plans of the wind grid flown on SITL was within
        # max(3 %, 1.5 s) of the plan (docs/results/sitl-wind.md)
        promise_margin_s=1.5,
        # legs into the wind flew 0.067 s longer per m/s of headwind than the wind
        # triangle gives: fitted on 164 SITL legs of the first sweep, 0.066 on the 550 of
        # the second, 0.091 on its 130 legs from the start (docs/wind.md)
        headwind_s_per_m_s=0.067,
        # in gusts of 2 m/s (SIM_WIND_TURB 2), legs below the airspeed limit still spread
        # by 0.069 s (rms of the sd of 10 legs over 2 x 20 flights of one plan each,
        # docs/results/sitl-wind.md): 0.035 s per m/s
        gust_leg_sd_s_per_m_s=0.035,
        # WP_YAW_BEHAVIOR 2: the RTL keeps the heading it has; hovering in wind, SITL's
        # quad turns side-on to it. Fitted on the heading at the start of the RTL of the
        # 90 windy plans of the steady grid: on s1-s5 k 0.110 and 1.5 s, the return's
        # heading on s6-s10 then within 2.2 deg rms (and the other way round, 2.0);
        # the last leg's heading alone is 10.6 deg rms off. The one-second yaw rates of
        # all the grid's hovers, 25 846 of them, alone give k 0.118 (docs/wind.md)
        rtl_keeps_heading=True,
        hover_weathervane_deg_s_per_m2_s2=0.110,
        hover_weathervane_lead_s=1.5,
    ),
    "px4": VehicleProfile(
        name="px4",
        # PX4 v1.14 multicopter defaults and a fit to PX4 SIH mission flights
        # (calibrate-profile --keep rtl_speed_m_s on the ULogs of 30 bench_sitl
        # --autopilot px4 flights, seeds 21-50, c_U 6-10 m/s, 210 legs; the same fit on
        # 21-40 judged on 41-50 and on 31-50 judged on 21-30; docs/motion.md has the
        # source lines, docs/results/px4-sitl.md the flights).
        max_speed_m_s=5.0,  # MPC_XY_CRUISE; the mission's DO_CHANGE_SPEED sets c_U
        # fitted (MPC_ACC_HOR 3, MPC_JERK_AUTO 4 are PX4's limits, but its arrival is
        # the position-error approach of MPC_XY_TRAJ_P, not a rest-to-rest S-curve: short
        # legs need the softer ramps, and waypoint_speed_s_per_m_s below takes back what
        # they overcharge long legs per m/s of c_U)
        max_accel_m_s2=1.365,
        max_jerk_m_s3=6.23,
        # fitted: MPC_Z_V_AUTO_UP 3, less PX4's trajectory time stretch (docs/motion.md)
        climb_speed_m_s=2.75,
        descent_speed_m_s=1.38,  # fitted (MPC_Z_V_AUTO_DN 1.5)
        # min(MPC_ACC_UP_MAX 4, MPC_ACC_DOWN_MAX 3): one vertical limit for both ways.
        vertical_accel_m_s2=3.0,
        vertical_jerk_m_s3=4.0,  # MPC_JERK_AUTO applies to all axes in AUTO
        # fitted: 3.81 s at rest, 0.242 s less per m/s of commanded speed (2.36 s at
        # 6 m/s, 1.39 s at 10). PX4 charges about 0.37 s per m/s for its ramps (its
        # acceleration at MPC_ACC_HOR, its braking by computeMaxSpeedFromDistance into
        # NAV_ACC_RAD, entered at 2.1-2.5 m/s), the S-curve at 1.365 m/s^2 c/a = 0.73:
        # without the term legs ran +0.65 s at 6 m/s and -0.36 s at 10 m/s
        waypoint_overhead_s=3.81,
        waypoint_speed_s_per_m_s=-0.242,
        # the same on PX4, which turns the nose toward the next waypoint too (MPC_YAW_MODE
        # 0, MPC_YAWRAUTO_MAX 45 deg/s): a reversal 1.64 s longer than straight on,
        # fitted with the other terms on the 30 flights above (2.1 s on the 86 legs of
        # seeds 1-20 alone; docs/results/px4-sitl.md)
        waypoint_turn_s=1.64,
        # fitted: COM_SPOOLUP_TIME 1 s + MPC_TKO_RAMP_T 3 s + the climb below
        # MPC_LAND_ALT1 (10 m) at MPC_TKO_SPEED 1.5 m/s (3.3 s) + the slow capture of
        # the height within NAV_MC_ALT_RAD
        takeoff_overhead_s=9.32,
        # RTL: RTL_RETURN_ALT 30 m (rc.mc_defaults), back at MPC_XY_CRUISE whatever
        # DO_CHANGE_SPEED said (RTL::on_activation resets the cruising speed), down to
        # RTL_DESCEND_ALT 10 m, RTL_LAND_DELAY 0 s, LAND slowing from MPC_LAND_ALT1 10 m
        # to MPC_LAND_SPEED 0.7 m/s at MPC_LAND_ALT2 5 m; COM_DISARM_LAND 2 s after the
        # land detector, which said "landed" 3.7-9.1 s after the estimated height fell
        # below 0.5 m: fitted 5.54 s from the descent's end to the disarm.
        rtl_alt_m=30.0,
        rtl_speed_m_s=5.0,
        rtl_loiter_s=0.0,
        land_alt_low_m=5.0,
        land_speed_m_s=0.7,
        land_detect_s=5.54,
        # NAV_ACC_RAD 2 m (rc.mc_defaults) written into every served waypoint; PX4's hold
        # timer starts on entering it: the braking inside it took 2.0-2.5 s of the hold
        # on PX4 SIH (bench seed 1, positions by the ULog's home), so 3 s
        acceptance_radius_m=2.0,
        hold_lead_s=3.0,
        # 107 users of 20 PX4 SIH flights (bench_sitl seeds 21-30, twice) finished up to
        # 4.46 s behind the plan (mean +0.76 s, sd 1.59 s): PX4's take-off alone varies by
        # -1.3 to +3.4 s (its trajectory's time stretch, docs/motion.md)
        promise_margin_s=4.5,
        airframe="quad_x",
        source="PX4 v1.14 multicopter defaults, fitted to PX4 SIH mission flights",
        # the ArduPilot SITL quad's power: PX4 SIH simulates no current (docs/energy.md)
        power=SITL_QUAD_POWER,
    ),
}


def get_profile(name: str) -> VehicleProfile:
    """The built-in profile called `name`; ValueError listing the known names otherwise."""
    try:
        return PROFILES[name]
    except KeyError:
        known = ", ".join(sorted(PROFILES))
        raise ValueError(f"unknown vehicle profile {name!r}; known profiles: {known}") from None
