"""Flight check: the quad_x JSBSim model, the cascade controller and the closed loop.

Real JSBSim throughout (no mocks); trajectories come from planner.motion (ruckig).
"""

from __future__ import annotations

import dataclasses
import math
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.errors import FlightCheckError
from planner.flight import (
    CascadeController,
    FlightCheck,
    FlightLimits,
    Gains,
    Mixer,
    Turbulence,
    airframe_envelope,
    check_flight,
    check_plan,
    fly,
    load_airframe,
    steady_speed_at_tilt,
)
from planner.flight.model import new_fdm, quiet_jsbsim, throttle_for_thrust
from planner.motion import Stop, build_trajectory, get_profile, profile_with
from planner.pipeline import plan
from planner.scenario import load_scenario
from planner.wind import from_air_velocity

REPO = Path(__file__).resolve().parents[1]
LBF_N = 4.4482216152605


@pytest.fixture(scope="module")
def quad():
    return load_airframe("quad_x")


@pytest.fixture(scope="module")
def leg_200m():
    """One 200 m cruise leg at 10 m/s, 2.5 m/s^2, 5 m/s^3 at 20 m, then a landing."""
    profile = profile_with(get_profile("arducopter"), max_jerk_m_s3=5.0)
    traj = build_trajectory((0, 0, 0), [Stop("a", (200.0, 0.0, 20.0), 5.0)], 20.0, profile, "land")
    return traj, fly(traj)


@pytest.fixture(scope="module")
def example_flight():
    """missions/example.yaml as planned (ArduCopter profile: jerk 1 m/s^3), flown in still air."""
    traj = plan(load_scenario(REPO / "missions" / "example.yaml")).trajectory
    return traj, fly(traj)


def _assert_timed_consistently(check: FlightCheck) -> None:
    """The invariants of the leg timing, whatever the limits: windows chain, nothing is
    negative, and "not arrived" is exactly "no flown arrival"."""
    prev = 0.0
    for lc in check.legs:
        assert lc.flown_start_s == (max(lc.planned_start_s, prev) if prev is not None
                                    else lc.planned_start_s)
        assert lc.planned_start_s <= lc.planned_arrival_s <= lc.planned_end_s
        assert (lc.status == "not arrived") == (lc.flown_end_s is None) == (lc.flown_s is None)
        if lc.flown_end_s is not None:
            assert lc.flown_end_s >= lc.flown_start_s
            assert lc.flown_s is not None and lc.flown_s >= 0.0
        prev = lc.flown_end_s


# --- the model ----------------------------------------------------------------------


def _isa_density(alt_m: float) -> float:
    """ISA troposphere density (kg/m^3), as ArduPilot SITL's get_air_density."""
    return 1.225 * (1.0 - 0.0065 * alt_m / 288.15) ** 4.2559


def test_quad_x_documented_figures(quad):
    assert quad.mass_kg == pytest.approx(3.0, rel=1e-6)  # SITL's default_model.mass
    assert quad.inertia_kg_m2 == pytest.approx((0.0225, 0.024, 0.039), rel=1e-4)
    assert len(quad.rotors) == 4
    assert 2.3 <= quad.thrust_to_weight() <= 2.7
    assert quad.hover_throttle() == pytest.approx(0.589, abs=0.005)
    assert quad.drag_on_body_axes
    # SIM_Frame.cpp Frame::init by hand, from the default model's constants: the drag at
    # refSpd 15.08 m/s and refAngle 45 deg balances m g tan 45, less the momentum drag
    # there, at refAlt 593 m; JSBSim flies at sea level, SITL's missions near 634 m
    g, rho593, rho634 = 9.80665, _isa_density(593.0), _isa_density(634.0)
    cos45 = math.cos(math.radians(45.0))
    momentum = cos45 * 0.2 * 15.08 * cos45 * math.sqrt(3.0 * g / cos45 * rho593 * 0.385)
    area_cd = (3.0 * g - momentum) / (0.5 * rho593 * 15.08**2)
    assert area_cd == pytest.approx(0.1743, abs=5e-5)
    assert quad.drag_area_m2 == pytest.approx(area_cd * rho634 / 1.225, rel=2e-3)
    # SIM_Motor.cpp's momentum_drag_factor: mdrag_coef sqrt(rho disc_area / 4)
    assert quad.momentum_drag_coef == pytest.approx(0.2 * math.sqrt(rho634 * 0.385 / 4), rel=2e-3)
    # X layout: diagonally opposite rotors turn the same way, neighbours opposite
    spins = [r.spin for r in quad.rotors]
    assert sum(spins) == 0 and spins[0] == spins[1] and spins[2] == spins[3]


@pytest.mark.parametrize("throttle", [0.3, 0.589, 1.0])
def test_static_thrust_curve_matches_jsbsim(quad, throttle):
    """The closed-form motor/propeller curve the mixer inverts is what JSBSim flies."""
    with quiet_jsbsim():
        fdm = new_fdm(quad, 0.005)
        fdm["ic/h-agl-ft"] = quad.ground_clearance_m / 0.3048
        fdm.run_ic()
        fdm["propulsion/set-running"] = -1
        fdm["forces/hold-down"] = 1
        for i in range(4):
            fdm[f"fcs/throttle-cmd-norm[{i}]"] = throttle
        for _ in range(600):
            fdm.run()
        thrust = fdm["propulsion/engine[0]/thrust-lbs"] * LBF_N
    assert thrust == pytest.approx(quad.rotor_thrust_n(throttle), rel=2e-3)
    assert throttle_for_thrust(quad, thrust) == pytest.approx(throttle, abs=2e-3)


def test_aircraft_dir_from_environment(tmp_path, monkeypatch):
    shutil.copytree(REPO / "aircraft" / "quad_x", tmp_path / "quad_x")
    monkeypatch.setenv("PLANNER_AIRCRAFT_DIR", str(tmp_path))
    assert load_airframe("quad_x").aircraft_path == str(tmp_path.resolve())
    monkeypatch.setenv("PLANNER_AIRCRAFT_DIR", str(tmp_path / "empty"))
    with pytest.raises(FlightCheckError, match="PLANNER_AIRCRAFT_DIR"):
        load_airframe("quad_x")


# --- the control law ----------------------------------------------------------------


def test_mixer_round_trip_and_saturation(quad):
    mixer = Mixer.for_airframe(quad, 0.04)
    out = [0.0] * 4
    assert not mixer.allocate(20.0, 0.1, -0.2, 0.02, out)
    k = quad.yaw_torque_per_thrust_m
    rotors = quad.rotors
    assert sum(out) == pytest.approx(20.0)
    assert sum(-r.y_m * t for r, t in zip(rotors, out, strict=True)) == pytest.approx(0.1)
    assert sum(r.x_m * t for r, t in zip(rotors, out, strict=True)) == pytest.approx(-0.2)
    assert sum(r.spin * k * t for r, t in zip(rotors, out, strict=True)) == pytest.approx(0.02)
    # more collective than the rotors have: flagged, rotors stay within their limits,
    # roll is kept
    assert mixer.allocate(60.0, 0.3, 0.0, 0.5, out)
    assert max(out) <= mixer.max_thrust_n + 1e-9 and min(out) >= mixer.min_thrust_n - 1e-9
    assert sum(-r.y_m * t for r, t in zip(rotors, out, strict=True)) == pytest.approx(0.3)


@pytest.mark.parametrize(
    ("field", "value"),
    [("att_p", -1.0), ("rate_p", math.nan), ("thrust_share", 1.5), ("wind_tau_s", 0.0),
     ("wind_slope_floor_m_s", 0.0), ("ground_tilt_deg", 95.0), ("disturbance_tau_s", -0.1)],
)
def test_gains_reject_bad_values(field, value):
    with pytest.raises(ValueError, match=field):
        Gains(**{field: value})


# --- closed loop --------------------------------------------------------------------


def test_hover_holds_commanded_altitude():
    profile = get_profile("arducopter")
    traj = build_trajectory((0, 0, 0), [Stop("h", (0.0, 0.0, 20.0), 20.0)], 20.0, profile, "land")
    log = fly(traj)
    hover = traj.hovers[0]
    settled = (log.t_s >= hover.start_s + 3.0) & (log.t_s <= hover.end_s)
    assert settled.sum() > 100
    assert np.abs(log.pos_enu_m[settled, 2] - 20.0).max() < 0.5
    assert np.abs(log.pos_enu_m[settled, :2]).max() < 0.5
    # on the ground at the end, motors stopped
    assert log.pos_enu_m[-1, 2] == pytest.approx(0.0, abs=0.05)
    assert not log.motor_cmd[-1].any()
    check = check_flight(traj, log)
    assert check.passed, check.reasons
    assert check.hovers[0].max_drift_m < 0.5


def test_the_model_reports_its_motor_power_in_a_hover(quad):
    """JSBSim's own motor power (V x I of its brushless DC motors) against the hand
    value from the XML's constants: each rotor lifts m g / 4 at J = 0, so
    n = sqrt(T / (CT rho D^4)), Q = CP rho n^2 D^5 / (2 pi), I = Q / Kt + I0,
    V = I R + rpm / Kv, P = 4 V I (quad_x: 236 W)."""
    from planner.flight.simulate import motor_energy_wh

    profile = get_profile("arducopter")
    traj = build_trajectory((0, 0, 0), [Stop("h", (0.0, 0.0, 20.0), 20.0)], 20.0, profile, "land")
    log = fly(traj)
    assert log.motor_power_w is not None and len(log.motor_power_w) == len(log.t_s)
    m, p = quad.motor, quad.propeller
    thrust = quad.mass_kg * 9.80665 / 4
    n = math.sqrt(thrust / (p.ct_at(0.0) * 1.225 * p.diameter_m ** 4))
    current = p.cp_at(0.0) * 1.225 * n ** 2 * p.diameter_m ** 5 / (2 * math.pi) \
        / m.torque_constant_nm_a + m.no_load_current_a
    volts = current * m.resistance_ohm + 60 * n / m.kv_rpm_v
    hand_w = 4 * volts * current
    hover = traj.hovers[0]
    settled = (log.t_s >= hover.start_s + 3.0) & (log.t_s <= hover.end_s)
    assert float(np.mean(log.motor_power_w[settled])) == pytest.approx(hand_w, rel=0.03)
    assert log.motor_power_w[-1] == 0.0  # on the ground, motors stopped
    # the energy of the hold is its mean power times its length
    wh = motor_energy_wh(log, hover.start_s + 3.0, hover.end_s)
    assert wh == pytest.approx(hand_w * (hover.end_s - hover.start_s - 3.0) / 3600, rel=0.03)


def test_200m_leg_flies_its_planned_duration(leg_200m):
    traj, log = leg_200m
    check = check_flight(traj, log)
    assert check.passed, check.reasons
    cruise = next(lc for lc in check.legs if lc.kind == "cruise")
    assert cruise.distance_m == pytest.approx(200.0)
    # with the old rule (1 m, 0.5 m/s) this leg took 24.07 s against 24.50 s planned; at
    # the point and at rest, timed like the plan, it is within 0.5 %
    assert cruise.status == "ok"
    assert cruise.flown_s == pytest.approx(cruise.planned_s, rel=0.005)
    for lc in check.legs:  # the climb and the landing too
        assert lc.ratio == pytest.approx(1.0, abs=0.05), lc
    # within a few metres of the path; in still air it is centimetres
    leg = traj.legs[1]
    sel = (log.t_s >= leg.start_s) & (log.t_s <= leg.end_s)
    assert np.abs(log.pos_enu_m[sel, 1]).max() < 3.0
    assert np.abs(log.pos_enu_m[sel, 2] - 20.0).max() < 3.0
    assert check.tracking_error_max_m < 3.0
    assert check.max_speed_m_s == pytest.approx(10.0, abs=0.5)
    assert check.max_tilt_deg < 30.0 + FlightLimits().tilt_margin_deg
    assert check.longest_saturation_s == 0.0


def test_longest_stretch_counts_each_sample_until_the_next() -> None:
    from planner.flight.simulate import _longest_stretch_s

    t = np.arange(8) * 0.1
    mask = np.array([0, 1, 1, 0, 1, 1, 1, 0], bool)
    assert _longest_stretch_s(t, mask) == pytest.approx(0.3)
    assert _longest_stretch_s(t, np.zeros(8, bool)) == 0.0
    assert _longest_stretch_s(t, np.ones(8, bool)) == pytest.approx(0.8)  # the last: 0.1
    assert _longest_stretch_s(t[:1], np.ones(1, bool)) == 0.0  # one sample, no step
    ends = np.array([1, 0, 0, 0, 0, 0, 1, 1], bool)
    assert _longest_stretch_s(t, ends) == pytest.approx(0.2)


def test_arrival_is_at_the_point_and_at_rest(leg_200m):
    traj, log = leg_200m
    lim = FlightLimits()
    check = check_flight(traj, log)
    speed = np.linalg.norm(log.vel_enu_m_s, axis=1)
    for lc, leg in zip(check.legs, traj.legs, strict=True):
        assert lc.flown_end_s is not None
        # the first sample at or after the (interpolated) arrival passes the test
        k = int(np.searchsorted(log.t_s, lc.flown_end_s - 1e-9))
        assert np.linalg.norm(log.pos_enu_m[k] - leg.end_enu_m) <= lim.arrival_radius_m
        assert speed[k] <= lim.arrival_speed_m_s
        assert not (  # and the one before does not
            np.linalg.norm(log.pos_enu_m[k - 1] - leg.end_enu_m) <= lim.arrival_radius_m
            and speed[k - 1] <= lim.arrival_speed_m_s
        )
    # the plan passes the same test while its speed v = j t^2 / 2 falls through 0.25 m/s:
    # sqrt(2 x 0.25 / 5) = 0.316 s before its end at 5 m/s^3 (only 2.6 cm away then)
    cruise = check.legs[1]
    assert cruise.arrival_lead_s == pytest.approx(math.sqrt(2 * 0.25 / 5.0), abs=1e-3)
    # the vehicle passes it within 0.1 s of the plan: that is the controller's lag
    assert abs(cruise.lag_s) < 0.1
    assert cruise.flown_s == pytest.approx(
        cruise.flown_end_s - cruise.flown_start_s + cruise.arrival_lead_s
    )
    # the hover starts at the leg's flown arrival and stays within the radius
    hover = check.hovers[0]
    assert hover.flown_start_s == pytest.approx(cruise.flown_end_s)
    assert hover.max_drift_m is not None and hover.max_drift_m <= lim.arrival_radius_m
    # after the 5 m/s^3 stop the vehicle sways a few centimetres in the hover (it swayed
    # back 0.25 m before the disturbance observer): a circle smaller than that fails
    assert hover.max_drift_m > 0.02
    tight = check_flight(traj, log, FlightLimits(hover_radius_m=0.02))
    assert [r for r in tight.reasons if r.startswith("hover a drifted")] == [
        f"hover a drifted {hover.max_drift_m:.3f} m from its point during the hover "
        "(limit 0.02 m)"
    ]


def test_arrival_time_does_not_depend_on_the_log_rate(leg_200m):
    """The arrival is interpolated between samples: the 20 Hz log gives the 200 Hz times."""
    traj, log = leg_200m
    fine = fly(traj, log_hz=200.0)
    for coarse_leg, fine_leg in zip(check_flight(traj, log).legs, check_flight(traj, fine).legs,
                                    strict=True):
        assert coarse_leg.flown_end_s == pytest.approx(fine_leg.flown_end_s, abs=0.03)


def test_arducopter_legs_fly_within_5_percent(example_flight):
    """Jerk 1 m/s^3: the old 1 m rule made every cruise leg ~1.03 s (5.4 % on 19.15 s) early."""
    traj, log = example_flight
    check = check_flight(traj, log)
    assert check.passed, check.reasons
    assert traj.profile.max_jerk_m_s3 == 1.0
    for lc in check.legs:
        assert lc.status == "ok"
        assert lc.ratio == pytest.approx(1.0, abs=0.05), lc
        if lc.kind == "cruise":
            # sqrt(2 x 0.25 / 1) = 0.707 s: the plan's speed is below 0.25 m/s that long
            assert lc.arrival_lead_s == pytest.approx(math.sqrt(0.5), abs=1e-3)
    ends = {lc.to_id: lc.flown_end_s for lc in check.legs if lc.kind == "cruise"}
    for hc in check.hovers:
        assert hc.flown_start_s == ends[hc.id]
        assert hc.max_drift_m is not None and hc.max_drift_m <= FlightLimits().arrival_radius_m
    _assert_timed_consistently(check)


@settings(max_examples=25, deadline=None)
@given(
    radius=st.floats(0.005, 50.0),
    speed=st.floats(0.005, 5.0),
    slack=st.floats(0.0, 3.0),
)
def test_flown_durations_are_never_negative(example_flight, radius, speed, slack):
    """Whatever the limits, a leg's arrival is searched from its own flown start on."""
    traj, log = example_flight
    lim = FlightLimits(arrival_radius_m=radius, arrival_speed_m_s=speed, leg_time_slack_s=slack)
    _assert_timed_consistently(check_flight(traj, log, lim))


def test_flight_log_shape_and_immutability(leg_200m):
    traj, log = leg_200m
    n = len(log.t_s)
    assert n == pytest.approx((traj.duration_s + 5.0) * 20, abs=2)
    assert log.pos_enu_m.shape == log.planned_vel_enu_m_s.shape == log.attitude_rad.shape == (n, 3)
    assert log.motor_cmd.shape == (n, 4) and log.saturated.shape == (n,)
    assert ((log.motor_cmd >= 0.0) & (log.motor_cmd <= 1.0)).all()
    with pytest.raises(ValueError):
        log.pos_enu_m[0, 0] = 1.0


def test_plan_at_50_m_s_is_beyond_the_envelope():
    traj = build_trajectory(
        (0, 0, 0), [Stop("a", (1000.0, 0.0, 30.0), 5.0)], 30.0, get_profile("paper"), "land"
    )
    env = airframe_envelope("quad_x")
    reasons = check_plan(traj, "quad_x")
    assert any(
        "requested 50.0 m/s is beyond the airframe's envelope" in r
        and f"max {env.max_speed_m_s:.1f} m/s at 30 deg tilt" in r
        for r in reasons
    ), reasons
    check = check_flight(traj, fly(traj))
    assert not check.passed
    assert reasons[0] in check.reasons
    # it cannot fly the 50 m/s asked; while it also climbs at full thrust the tilted
    # thrust is more than m g / cos(tilt), so it passes the level top speed for a while
    # (measured 12.3 m/s over the ground, 4.8 m/s up, at the 30 deg limit)
    assert check.max_speed_m_s < env.max_speed_m_s * 1.3
    # the 1000 m leg is still ~500 m short when the log ends: not arrived, no duration
    cruise = next(lc for lc in check.legs if lc.kind == "cruise")
    assert (cruise.status, cruise.flown_end_s, cruise.flown_s) == ("not arrived", None, None)
    assert "leg start -> a never arrived at its end point" in " ".join(check.reasons)
    _assert_timed_consistently(check)


def test_feasible_plan_fits_the_envelope():
    traj = build_trajectory(
        (0, 0, 0), [Stop("a", (100.0, 50.0, 30.0), 1.0)], 30.0, get_profile("px4"), "rtl"
    )
    assert check_plan(traj) == ()


def _sitl_forward_force_n(air_m_s: float, tilt_deg: float) -> float:
    """SITL's default quad tilted `tilt_deg` with the air along its nose at `air_m_s`,
    by hand: the tilted thrust's forward part less SIM_Frame's drag on the body's forward
    and up axes (areaCd 0.1743 m^2, momentum drag 0.2 sqrt(rho 0.385 / 4) v sqrt(T) summed
    over 4 rotors), at 634 m; the thrust from the vertical balance by fixed point. > 0:
    the quad gains speed."""
    rho = _isa_density(634.0)
    m, g, th = 3.0, 9.80665, math.radians(tilt_deg)
    k, km = 0.5 * rho * 0.1743, 0.2 * math.sqrt(rho * 0.385 / 4.0)
    f, a = air_m_s * math.cos(th), air_m_s * math.sin(th)
    thrust = m * g / math.cos(th)
    for _ in range(30):
        r = 4.0 * math.sqrt(thrust / 4.0)
        dx, du = k * f * f + km * f * r, k * a * a + km * a * r
        thrust = (m * g - dx * math.sin(th) + du * math.cos(th)) / math.cos(th)
    return thrust * math.sin(th) - dx * math.cos(th) - du * math.sin(th)


def _sitl_top_airspeed(tilt_deg: float) -> float:
    """The airspeed at which `_sitl_forward_force_n` vanishes at `tilt_deg` (bisection)."""
    lo, hi = 0.0, 30.0
    for _ in range(50):
        v = 0.5 * (lo + hi)
        lo, hi = (v, hi) if _sitl_forward_force_n(v, tilt_deg) > 0.0 else (lo, v)
    return lo


def test_envelope_speed_matches_simulated_steady_flight():
    env = airframe_envelope("quad_x")
    assert env.speed_limited_by == "tilt"
    # SITL's quad at ANGLE_MAX 30 deg: 10.30 m/s by its frame model, and measured on SITL
    # in head winds (the arducopter profile's top airspeed)
    assert _sitl_top_airspeed(30.0) == pytest.approx(10.30, abs=0.02)
    assert env.max_speed_m_s == pytest.approx(_sitl_top_airspeed(30.0), rel=3e-3)
    assert env.max_speed_m_s == pytest.approx(get_profile("arducopter").max_airspeed_m_s,
                                              rel=0.01)
    speed, tilt = steady_speed_at_tilt("quad_x")
    assert tilt == pytest.approx(30.0, abs=0.5)
    assert speed == pytest.approx(env.max_speed_m_s, rel=0.01)


def test_leg_that_never_arrives_fails_with_a_reason(leg_200m):
    traj, log = leg_200m
    strict = FlightLimits(arrival_radius_m=1e-4, arrival_speed_m_s=1e-4)
    check = check_flight(traj, log, strict)
    assert not check.passed
    assert any("never arrived" in r for r in check.reasons)
    # climb, cruise, the landing's two descents (to LAND_ALT_LOW, then at LAND_SPEED)
    assert [lc.status for lc in check.legs] == ["not arrived"] * 4
    _assert_timed_consistently(check)


def test_wall_of_wind_leg_never_arrives():
    """15 m/s against a 10 m/s leg: 25 m/s of air, beyond the 10.3 m/s envelope."""
    profile = profile_with(get_profile("arducopter"), max_jerk_m_s3=5.0)
    traj = build_trajectory((0, 0, 0), [Stop("a", (200.0, 0.0, 20.0), 5.0)], 20.0, profile, "land")
    check = check_flight(traj, fly(traj, wind_enu_m_s=(-15.0, 0.0, 0.0)))
    cruise = check.legs[1]
    assert (cruise.status, cruise.flown_s) == ("not arrived", None)
    assert "leg start -> a never arrived at its end point (within 0.3 m, below 0.25 m/s)" \
        in check.reasons
    assert not check.passed
    # the reason says why: it flew at the tilt limit, the plan is beyond the envelope
    tracking = next(r for r in check.reasons if r.startswith("tracking error reached"))
    assert "the tilt was at the airframe's 30 deg limit for" in tracking
    # and it did not touch down while still moving over the ground (it would tip over)
    assert check.max_tilt_deg < 31.0
    assert np.isfinite(check.tracking_error_max_m)
    _assert_timed_consistently(check)


def test_late_leg_fails_and_early_leg_does_not(leg_200m):
    # late: 5 m/s of headwind on a 10 m/s leg planned in still air (15 m/s of air, the
    # envelope is 10.3: 5.3 m/s over the ground); the 30 s hover gives it time to arrive
    profile = profile_with(get_profile("arducopter"), max_jerk_m_s3=5.0)
    traj = build_trajectory((0, 0, 0), [Stop("a", (200.0, 0.0, 20.0), 30.0)], 20.0, profile,
                            "land")
    check = check_flight(traj, fly(traj, wind_enu_m_s=(-5.0, 0.0, 0.0)))
    cruise = check.legs[1]
    assert cruise.status == "late" and cruise.flown_s is not None
    assert cruise.flown_s - cruise.planned_s > max(0.05 * cruise.planned_s, 1.0)
    assert any(r.startswith("leg start -> a took ") for r in check.reasons)
    # early: the 10 m/s flight judged against a plan at 8 m/s, as if it flew faster
    _, log_10 = leg_200m
    slower = build_trajectory((0, 0, 0), [Stop("a", (200.0, 0.0, 20.0), 5.0)], 20.0,
                              profile_with(profile, max_speed_m_s=8.0), "land")
    check = check_flight(slower, log_10)
    cruise = check.legs[1]
    assert cruise.status == "early"
    assert cruise.planned_s - (cruise.flown_s or 0.0) > 1.0
    assert not any("took" in r for r in check.reasons)  # early is no failure


@pytest.mark.parametrize(
    ("field", "value"),
    [("arrival_radius_m", 0.0), ("arrival_speed_m_s", 0.0), ("leg_time_tolerance", -0.1),
     ("leg_time_slack_s", math.nan), ("max_tilt_deg", 95.0), ("hover_radius_m", 0.0)],
)
def test_flight_limits_reject_bad_values(field, value):
    with pytest.raises(ValueError, match=field):
        FlightLimits(**{field: value})


def _sitl_hover_tilt_deg(wind_m_s: float) -> float:
    """The lean of SITL's default quad holding a point in a steady wind, by hand: the
    tilt at which `_sitl_forward_force_n` vanishes for that air (bisection)."""
    lo, hi = 0.0, 60.0
    for _ in range(50):
        deg = 0.5 * (lo + hi)
        lo, hi = (lo, deg) if _sitl_forward_force_n(wind_m_s, deg) > 0.0 else (deg, hi)
    return lo


def test_steady_wind_reaches_jsbsim():
    """The wind is set after run_ic, which would otherwise reset it to zero."""
    traj = build_trajectory((0, 0, 0), [Stop("h", (0.0, 0.0, 20.0), 15.0)], 20.0,
                            get_profile("arducopter"), "land")
    log = fly(traj, wind_enu_m_s=(5.0, 0.0, 0.0))
    hover = traj.hovers[0]
    settled = (log.t_s >= hover.start_s + 5.0) & (log.t_s <= hover.end_s)
    # holding against 5 m/s: SITL's quadratic drag 1/2 rho areaCd v^2 = 2.5 N and its
    # momentum drag 0.0666 x 5 x 4 sqrt(7.4 N) = 3.6 N, about 11.7 deg into the wind
    tilt = _sitl_hover_tilt_deg(5.0)
    assert tilt == pytest.approx(11.7, abs=0.3)
    assert np.mean(log.tilt_deg[settled]) == pytest.approx(tilt, abs=0.5)
    assert np.abs(log.pos_enu_m[settled, :2]).max() < 0.5  # and holds the point


# --- wind: the controller learns it (it is never told) --------------------------------


def _along_track_overshoot_m(traj, log, leg) -> float:
    """How far past its end point (along the leg) the vehicle went around the stop (m)."""
    p0, _, _ = traj.state_at(leg.start_s)
    d = np.asarray(leg.end_enu_m) - np.asarray(p0)
    d /= np.linalg.norm(d)
    sel = (log.t_s >= leg.end_s - 3.0) & (log.t_s <= leg.end_s + 5.0)
    return float(((log.pos_enu_m[sel] - leg.end_enu_m) @ d).max())


@pytest.mark.parametrize(
    "wind", [(-5.0, 0.0, 0.0), (0.0, 5.0, 0.0)], ids=["headwind", "crosswind"]
)
def test_leg_in_5_m_s_wind_arrives_on_time(wind):
    """The 200 m leg planned and flown in a 5 m/s headwind or crosswind: the plan slows
    to what the 10.3 m/s airspeed allows (5.3 m/s over the ground into the wind).

    Before the disturbance observer, the drag feed-forward assumed still air: the
    example's headwind leg overshot its stop by 0.45 m and came back 3.7 s late (+21 %).
    """
    profile = profile_with(get_profile("arducopter"), max_jerk_m_s3=5.0)
    traj = build_trajectory((0, 0, 0), [Stop("a", (200.0, 0.0, 20.0), 5.0)], 20.0, profile,
                            "land", wind=from_air_velocity(wind[0], wind[1]))
    log = fly(traj, wind_enu_m_s=wind)
    check = check_flight(traj, log)
    assert check.passed, check.reasons
    cruise = check.legs[1]
    assert cruise.status == "ok"
    # measured: within 0.2 % in both winds, as in still air
    assert cruise.flown_s == pytest.approx(cruise.planned_s, rel=0.05)
    assert abs(cruise.lag_s) < 0.1
    # a well-damped stop: no overshoot beyond the arrival radius (measured: < 1 cm)
    assert _along_track_overshoot_m(traj, log, traj.legs[1]) < FlightLimits().arrival_radius_m
    assert check.hovers[0].max_drift_m <= FlightLimits().arrival_radius_m
    # what the observer learnt, at the end of the hover (measured: within 0.05 m/s)
    hover = traj.hovers[0]
    k = int(np.searchsorted(log.t_s, hover.end_s))
    np.testing.assert_allclose(log.wind_estimate_m_s[k], wind[:2], atol=0.25)


def test_hover_in_8_m_s_wind_holds_its_point():
    """8 m/s from the west: it leans 21.9 deg into the wind and stays on the point."""
    traj = build_trajectory((0, 0, 0), [Stop("h", (0.0, 0.0, 20.0), 20.0)], 20.0,
                            get_profile("arducopter"), "land")
    log = fly(traj, wind_enu_m_s=(8.0, 0.0, 0.0))
    hover = traj.hovers[0]
    settled = (log.t_s >= hover.start_s + 3.0) & (log.t_s <= hover.end_s)
    assert settled.sum() > 300
    # measured: within 1 mm once settled (the observer has learnt 8.06 m/s)
    assert np.abs(log.pos_enu_m[settled, :2]).max() < 0.5
    assert np.abs(log.pos_enu_m[settled, 2] - 20.0).max() < 0.5
    # SITL's quadratic and momentum drag at 8 m/s (`_sitl_hover_tilt_deg`)
    tilt = _sitl_hover_tilt_deg(8.0)
    assert np.mean(log.tilt_deg[settled]) == pytest.approx(tilt, abs=0.5)
    assert log.wind_estimate_m_s[settled, 0].mean() == pytest.approx(8.0, abs=0.3)
    check = check_flight(traj, log)
    assert check.passed, check.reasons
    assert log.pos_enu_m[-1, 2] == pytest.approx(0.0, abs=0.05)  # landed on the point
    assert np.linalg.norm(log.pos_enu_m[-1, :2]) < FlightLimits().arrival_radius_m


def test_example_in_5_m_s_wind_flies_every_leg_on_time():
    """missions/example.yaml planned and flown in 5 m/s from the west: it failed
    (survey-1 -> survey-2 +21 %) before the observer."""
    scenario = load_scenario(REPO / "missions" / "example.yaml")
    traj = plan(dataclasses.replace(scenario, wind=from_air_velocity(5.0, 0.0))).trajectory
    check = check_flight(traj, fly(traj, wind_enu_m_s=(5.0, 0.0, 0.0)))
    assert check.passed, check.reasons
    for lc in check.legs:
        assert lc.status == "ok"
        assert lc.ratio == pytest.approx(1.0, abs=0.05), lc
    assert check.tracking_error_max_m < 1.5  # measured 1.31 m, near the 10.3 m/s top speed
    _assert_timed_consistently(check)


def test_observer_learns_nothing_on_the_ground(quad):
    """The gear's reaction is no disturbance: on the ground the estimates stay at zero."""
    ctrl = CascadeController(quad, dt_s=0.005)
    for k in range(200):  # a velocity that thrust and gravity cannot explain
        vel = (0.01 * k, 0.0, 0.0)
        ctrl.update((0.0, 0.0, 0.0), vel, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0),
                    (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), near_ground=True)
    assert ctrl.wind_m_s == [0.0, 0.0] and ctrl.residual_m_s2 == [0.0, 0.0, 0.0]
    ctrl.update((0.0, 0.0, 1.0), (2.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0),
                (0.0, 0.0, 1.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    assert ctrl.residual_m_s2[0] > 0.0 and ctrl.wind_m_s[0] > 0.0  # in the air it does


def test_diverged_simulation_fails_with_a_reason(leg_200m):
    """A crash can take JSBSim to NaN; the check judges what came before and says so."""
    traj, log = leg_200m
    n = len(log.t_s) // 2
    pos = log.pos_enu_m.copy()
    pos[n:] = np.nan
    check = check_flight(traj, dataclasses.replace(log, pos_enu_m=pos))
    assert not check.passed
    assert f"the simulation diverged at t={log.t_s[n]:.1f} s" in " ".join(check.reasons)
    # measured 1.19 m: the 10 m/s leg is near the 10.3 m/s top speed
    assert math.isfinite(check.tracking_error_max_m) and check.tracking_error_max_m < 1.5


@pytest.mark.parametrize(
    ("kwargs", "error"),
    [
        ({"dt_s": 0.01}, ValueError),
        ({"dt_s": 0.0}, ValueError),
        ({"log_hz": 0.0}, ValueError),
        ({"wind_enu_m_s": (1.0, 2.0)}, ValueError),
        ({"wind_enu_m_s": (1.0, math.inf, 0.0)}, ValueError),
        ({"airframe": "no_such_quad"}, FlightCheckError),
    ],
)
def test_fly_rejects_bad_arguments(kwargs, error):
    traj = _Hold(duration_s=1.0)
    with pytest.raises(error):
        fly(traj, **kwargs)


@pytest.mark.slow
def test_mission_in_wind_and_turbulence_is_deterministic():
    # planned in the wind it flies in, at the arducopter profile's own limits: the quad_x
    # fitted to SITL's quad (10.3 m/s through the air at its 30 deg limit) cannot fly a
    # still-air plan at 10 m/s into 5 m/s (15 m/s of airspeed), nor brake at 5 m/s^3 of
    # jerk with the wind behind it within its lean (33.8 deg measured); in
    # moderate turbulence it passes, in severe (7.5 m/s, severity 3) it leaves the corridor
    profile = get_profile("arducopter")
    stops = [Stop("a", (200.0, 100.0, 20.0), 5.0), Stop("b", (-50.0, 150.0, 40.0), 5.0)]
    traj = build_trajectory((0, 0, 0), stops, 20.0, profile, "rtl",
                            from_air_velocity(4.0, -3.0))
    turb = Turbulence(wind_20ft_m_s=5.0, severity=2, seed=7)
    log = fly(traj, wind_enu_m_s=(4.0, -3.0, 0.0), turbulence=turb)
    # This test used a 0.5 m / 0.3 m/s arrival test: the old controller fed forward the
    # drag of still air and swayed ~0.45 m at its stops in wind. With the disturbance
    # observer the default test (0.3 m, 0.25 m/s) holds, and the legs keep their times.
    check = check_flight(traj, log)
    assert check.passed, check.reasons
    assert check.tracking_error_max_m < 4.0  # 3.4 m measured (the old 18 m/s quad: < 1)
    for lc in check.legs:
        assert lc.ratio == pytest.approx(1.0, abs=0.05), lc
    again = fly(traj, wind_enu_m_s=(4.0, -3.0, 0.0), turbulence=turb)
    np.testing.assert_array_equal(log.pos_enu_m, again.pos_enu_m)
    other = fly(traj, wind_enu_m_s=(4.0, -3.0, 0.0), turbulence=Turbulence(5.0, 2, seed=8))
    assert not np.array_equal(log.pos_enu_m, other.pos_enu_m)


@pytest.mark.slow
def test_bundled_f450_flies_the_200m_leg(leg_200m):
    traj, _ = leg_200m
    log = fly(traj, "F450")
    check = check_flight(traj, log)
    assert check.passed, check.reasons
    assert airframe_envelope("F450").max_speed_m_s > airframe_envelope("quad_x").max_speed_m_s


@dataclass(frozen=True)
class _Hold:
    """Smallest stand-in for the trajectory protocol: sit on the ground."""

    duration_s: float
    legs: tuple = ()
    hovers: tuple = ()

    def state_at(self, t_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return np.zeros(3), np.zeros(3), np.zeros(3)


def test_the_rtl_flies_with_the_nose_the_plan_times_it_with() -> None:
    """ArduCopter's RTL keeps the heading it has: the last leg's in calm air; in wind the
    last leg's swung toward side-on while the quad hovered (SITL's quad does; the plan
    times the return so). The JSBSim check flies the return with that nose: it flew it
    with the last leg's heading before, and with the air along the nose before that,
    and the example in 8 m/s from the east came home 5.5 s late in JSBSim while SITL
    flew it on time (-1.4 %). PX4 turns to home (RTL_HDG_MD 0): along the track."""
    from planner.flight.simulate import _track_headings
    from planner.wind import Wind

    profile = get_profile("arducopter")
    stops = [Stop("a", (100.0, 0.0, 60.0), 5.0), Stop("b", (200.0, 100.0, 60.0), 5.0)]
    east = Wind(8.0, 90.0)  # from the east: the air moves west
    calm = build_trajectory((0, 0, 0), stops, 60.0, profile, "rtl")
    windy = build_trajectory((0, 0, 0), stops, 60.0, profile, "rtl", east)
    legs = [math.atan2(100.0, 0.0), math.atan2(100.0, 100.0)]  # east, then north-east
    assert [h for _, h in _track_headings(calm)] == pytest.approx([*legs, legs[1]])
    # by hand: the nose at 45 deg, the wind from 90: phi0 = -45 deg, and
    # tan(phi) = tan(phi0) exp(2 k w^2 T) with T from the leg's end (less the lead) on
    ab = next(leg for leg in windy.legs if leg.to_id == "b")
    hovered = windy.hovers[-1].end_s - ab.end_s + profile.hover_weathervane_lead_s
    k = math.radians(profile.hover_weathervane_deg_s_per_m2_s2) * 64.0
    nose = 90.0 - math.degrees(math.atan(math.exp(2.0 * k * hovered)))
    assert 0.0 < nose < 45.0
    headings = _track_headings(windy)
    assert [h for _, h in headings] == pytest.approx([*legs, math.radians(nose)], abs=1e-9)
    rtl = next(leg for leg in windy.legs if leg.kind == "cruise" and leg.to_id == "start")
    assert rtl.nose_deg == pytest.approx(nose)
    assert headings[-1][0] == pytest.approx(rtl.start_s)
    px4 = build_trajectory((0, 0, 0), stops, 60.0, get_profile("px4"), "rtl", east)
    home = math.atan2(-200.0, -100.0)
    assert [h for _, h in _track_headings(px4)][-1] == pytest.approx(home)
