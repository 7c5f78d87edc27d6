"""The waypoint overhead's speed term (profiles.VehicleProfile.waypoint_speed_s_per_m_s):
hand-computed overheads, the matrix, the trajectory and its RTL, calibrate-profile's
prediction and fit; ArduCopter's timing is what it was."""

from __future__ import annotations

import numpy as np
import pytest

from planner.flown.calibrate import CalibrationLeg, fit_profile, predict_s
from planner.motion import (
    Stop,
    build_trajectory,
    leg_duration_s,
    rest_to_rest_duration,
    travel_time_matrix,
)
from planner.profiles import PROFILES, VehicleProfile, profile_with

# 3 s at rest, 0.25 s less per m/s of commanded speed; no turn term, so a leg's overhead
# is the speed term's alone
SPEEDY = profile_with(PROFILES["arducopter"], waypoint_overhead_s=3.0, waypoint_turn_s=0.0,
                      waypoint_speed_s_per_m_s=-0.25, max_speed_m_s=8.0, rtl_speed_m_s=10.0)


def test_the_overhead_falls_with_the_speed_and_stops_at_zero() -> None:
    assert SPEEDY.waypoint_overhead_at(4.0) == pytest.approx(2.0)  # 3 - 0.25 * 4
    assert SPEEDY.waypoint_overhead_at(8.0) == pytest.approx(1.0)
    assert SPEEDY.waypoint_overhead_at(12.0) == pytest.approx(0.0)
    assert SPEEDY.waypoint_overhead_at(20.0) == 0.0  # 3 - 5 < 0: no overhead, not -2 s
    np.testing.assert_allclose(SPEEDY.waypoint_overhead_at(np.array([4.0, 8.0, 20.0])),
                               [2.0, 1.0, 0.0])
    rising = profile_with(SPEEDY, waypoint_speed_s_per_m_s=0.1)
    assert rising.waypoint_overhead_at(10.0) == pytest.approx(4.0)


def test_the_term_is_validated() -> None:
    for bad in (float("nan"), float("inf"), True):
        with pytest.raises(ValueError, match="waypoint_speed_s_per_m_s"):
            profile_with(SPEEDY, waypoint_speed_s_per_m_s=bad)


def test_arducopter_keeps_one_overhead_at_any_speed() -> None:
    ardu = PROFILES["arducopter"]
    assert ardu.waypoint_speed_s_per_m_s == 0.0
    assert ardu.waypoint_overhead_at(3.0) == ardu.waypoint_overhead_at(10.0) == 0.83
    # a hover-to-hover leg of 100 m: the S-curve at WPNAV's limits plus 0.83 s
    m = travel_time_matrix((0.0, 0.0, 0.0), [(100.0, 0.0, 0.0), (200.0, 0.0, 0.0)], 50.0, ardu)
    assert m[1, 2] == pytest.approx(float(rest_to_rest_duration(100.0, 10.0, 2.5, 1.0)) + 0.83)
    assert VehicleProfile.__dataclass_fields__["waypoint_speed_s_per_m_s"].default == 0.0


def test_the_matrix_and_the_trajectory_take_the_overhead_at_the_commanded_speed() -> None:
    hover = [(100.0, 0.0, 50.0), (200.0, 0.0, 50.0)]
    m = travel_time_matrix((0.0, 0.0, 0.0), hover, 50.0, SPEEDY)
    scurve = float(rest_to_rest_duration(100.0, 8.0, 2.5, 1.0))
    assert m[1, 2] == pytest.approx(scurve + 1.0)  # 3 - 0.25 * 8 m/s
    flat = profile_with(SPEEDY, waypoint_speed_s_per_m_s=0.0)
    assert m[1, 2] == pytest.approx(travel_time_matrix((0.0, 0.0, 0.0), hover, 50.0,
                                                       flat)[1, 2] - 2.0)
    traj = build_trajectory((0.0, 0.0, 0.0), [Stop("a", hover[0], 2.0), Stop("b", hover[1], 0.0)],
                            50.0, SPEEDY, "rtl")
    assert traj.arrive_s("b") - traj.arrive_s("a") == pytest.approx(m[1, 2] + 2.0)
    waits = {(o.kind, o.id): o.end_s - o.start_s for o in traj.overheads}
    assert waits[("waypoint", "a")] == pytest.approx(1.0)
    # the RTL flies home at RTL speed 10 m/s: 3 - 2.5 = 0.5 s
    assert waits[("waypoint", "start")] == pytest.approx(0.5)


def test_calibrate_predicts_each_leg_at_its_own_speed() -> None:
    a, b = (0.0, 0.0, 50.0), (80.0, 0.0, 50.0)
    for speed, overhead in ((4.0, 2.0), (8.0, 1.0)):
        leg = CalibrationLeg("f", "m", "cruise", a, b, speed, 0.0, 1.0)
        move = float(leg_duration_s(np.subtract(b, a),
                                    profile_with(SPEEDY, max_speed_m_s=speed)))
        assert predict_s(leg, SPEEDY) == pytest.approx(move + overhead)


def _legs(truth: VehicleProfile, speeds: tuple[float, ...]) -> list[CalibrationLeg]:
    out = []
    for k, (speed, length) in enumerate((s, d) for s in speeds for d in (30.0, 90.0, 160.0)):
        leg = CalibrationLeg("f", f"to {k}", "cruise", (0.0, 0.0, 50.0), (length, 0.0, 50.0),
                             speed, 0.0, 1.0)
        out.append(CalibrationLeg("f", leg.name, "cruise", leg.start_enu_m, leg.end_enu_m,
                                  speed, 0.0, predict_s(leg, truth)))
    return out


def test_the_fit_recovers_the_speed_term_from_legs_at_two_speeds_or_more() -> None:
    prior = profile_with(PROFILES["px4"], waypoint_speed_s_per_m_s=0.0)
    truth = profile_with(prior, waypoint_overhead_s=4.0, waypoint_speed_s_per_m_s=-0.3)
    fields = ("waypoint_overhead_s", "waypoint_speed_s_per_m_s")
    fit = fit_profile(_legs(truth, (6.0, 8.0, 10.0)), prior, fields)
    assert fit.profile.waypoint_speed_s_per_m_s == pytest.approx(-0.3, abs=0.01)
    assert fit.profile.waypoint_overhead_s == pytest.approx(4.0, abs=0.05)
    # at one speed the term and the overhead are one number: the term keeps the prior's
    one = fit_profile(_legs(truth, (8.0,)), prior, fields)
    assert one.profile.waypoint_speed_s_per_m_s == 0.0
    assert one.profile.waypoint_overhead_s == pytest.approx(4.0 - 0.3 * 8.0, abs=0.02)
