"""The power model, the battery and mission energy (issue 22), against hand computations."""

from __future__ import annotations

import dataclasses
import itertools
import math
from typing import Literal

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from planner.energy import (
    Battery,
    PowerModel,
    energy_matrix,
    legs_energy_wh,
    trajectory_energy,
)
from planner.motion import Stop, build_trajectory, leg_duration_s
from planner.power import GRAVITY_M_S2
from planner.profiles import SITL_QUAD_POWER, get_profile, profile_with
from planner.wind import Wind

# P0 = 100 W, Pi = 200 W, U_tip = 100 m/s, v0 = 5 m/s, k = 0.01 W/(m/s)^3
ZENG = PowerModel(100.0, 200.0, 100.0, 5.0, 0.01, climb_w_s_m=10.0, descent_w_s_m=8.0,
                  thrust_scaled=False)


def test_hover_is_blade_plus_induced_power() -> None:
    assert ZENG.hover_w == 300.0
    assert ZENG.level_w(0.0) == pytest.approx(300.0, abs=1e-12)
    assert SITL_QUAD_POWER.hover_w == pytest.approx(354.3)


def test_level_power_by_hand() -> None:
    # V = 10: blade 100 (1 + 3 * 100 / 100^2) = 103; x = V^2 / (2 v0^2) = 2, induced
    # 200 (sqrt(1 + 4) - 2)^(1/2) = 200 * 0.4858682718; parasite 0.01 * 1000 = 10
    assert ZENG.level_w(10.0) == pytest.approx(103.0 + 97.17365436 + 10.0, rel=1e-9)
    # V = v0 = 5: x = 1/2, induced 200 (sqrt(1.25) - 0.5)^(1/2) = 200 * 0.7861513778
    assert ZENG.level_w(5.0) == pytest.approx(100 * 1.0075 + 157.2302756 + 1.25, rel=1e-9)


@given(st.floats(0.0, 40.0))
def test_level_power_is_zengs_formula(v: float) -> None:
    # the module computes the induced term rationalised; it must be eq. (12) itself
    direct = (100 * (1 + 3 * v**2 / 100**2)
              + 200 * math.sqrt(math.sqrt(1 + v**4 / (4 * 5**4)) - v**2 / (2 * 5**2))
              + 0.01 * v**3)
    assert ZENG.level_w(v) == pytest.approx(direct, rel=1e-9, abs=1e-9)


def test_climb_descent_and_acceleration_terms() -> None:
    assert ZENG.power_w(0.0, 2.0) == pytest.approx(300.0 + 20.0)
    assert ZENG.power_w(0.0, -1.5) == pytest.approx(300.0 - 12.0)
    assert ZENG.power_w(0.0, -100.0) == 0.0  # never negative
    scaled = dataclasses.replace(ZENG, thrust_scaled=True)
    # |a + g| / g: a horizontal g doubles the thrust's square; a vertical -g cancels it
    assert scaled.power_w(0.0, 0.0, GRAVITY_M_S2, 0.0) == pytest.approx(300.0 * math.sqrt(2))
    assert scaled.power_w(0.0, 0.0, 0.0, -GRAVITY_M_S2) == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize("bad", [{"tip_speed_m_s": 0.0}, {"induced_w": -1.0},
                                 {"induced_velocity_m_s": math.inf},
                                 {"blade_profile_w": 0.0, "induced_w": 0.0},
                                 {"thrust_scaled": 1}])
def test_bad_power_models_are_refused(bad: dict[str, float]) -> None:
    with pytest.raises(ValueError, match=next(iter(bad)) if len(bad) == 1 else "hover"):
        dataclasses.replace(ZENG, **bad)


def test_battery_capacity_budget_and_charge_left() -> None:
    b = Battery.from_mah(5000, 11.1, 25)
    assert b.capacity_wh == pytest.approx(55.5)
    assert b.capacity_mah == pytest.approx(5000)
    assert b.budget_wh == pytest.approx(41.625)
    assert b.mah(11.1) == pytest.approx(1000)
    assert b.left_pct(55.5 / 2) == pytest.approx(50.0)
    for kwargs in ({"capacity_wh": 0.0}, {"voltage_v": -1.0}, {"reserve_pct": 100.0}):
        with pytest.raises(ValueError, match=next(iter(kwargs))):
            dataclasses.replace(b, **kwargs)


def test_leg_energy_by_hand_integration() -> None:
    # P(V) = P0 (1 + 3 V^2 / U^2) alone (Pi = k = 0): E = P0 (T + 3/U^2 int v^2 dt). With
    # jerk unlimited the speed is a trapezoid: up at a for v/a, cruise, down: int v^2 dt
    # = v d - v^3 / (3 a), T = d / v + v / a. d = 200 m, v = 10 m/s, a = 2.5 m/s^2.
    power = PowerModel(100.0, 0.0, 20.0, 5.0, 0.0, thrust_scaled=False)
    prof = profile_with(get_profile("arducopter"), max_jerk_m_s3=1e8)
    d, v, a = 200.0, 10.0, 2.5
    want_j = 100.0 * ((d / v + v / a) + 3.0 / 20.0**2 * (v * d - v**3 / (3 * a)))
    got = float(legs_energy_wh(np.array([d, 0.0, 0.0]), prof, power))
    assert got == pytest.approx(want_j / 3600.0, rel=1e-5)


def test_acceleration_costs_by_hand() -> None:
    # constant P = Pi (v0 huge, P0 = k = 0), thrust-scaled: the ramps cost
    # Pi sqrt(1 + (a/g)^2) for v/a each, the cruise Pi for d/v - v/a.
    power = PowerModel(0.0, 100.0, 100.0, 1e6, 0.0, thrust_scaled=True)
    prof = profile_with(get_profile("arducopter"), max_jerk_m_s3=1e8)
    d, v, a = 200.0, 10.0, 2.5
    ramps = 2 * (v / a) * math.hypot(1.0, a / GRAVITY_M_S2)
    want_j = 100.0 * (ramps + d / v - v / a)
    got = float(legs_energy_wh(np.array([0.0, d, 0.0]), prof, power))
    assert got == pytest.approx(want_j / 3600.0, rel=1e-5)


def test_climb_energy_by_hand() -> None:
    # a 40 m climb at 2.5 m/s (vertical jerk unlimited, 1 m/s^2): P(0) + c_up v_z
    # integrates to P(0) T + c_up * 40 m
    prof = profile_with(get_profile("arducopter"), vertical_jerk_m_s3=1e8)
    t = float(leg_duration_s((0.0, 0.0, 40.0), prof))
    got = float(legs_energy_wh(np.array([0.0, 0.0, 40.0]), prof, ZENG))
    assert got == pytest.approx((300.0 * t + 10.0 * 40.0) / 3600.0, rel=1e-5)
    down = float(legs_energy_wh(np.array([0.0, 0.0, -40.0]), prof, ZENG))
    t_down = float(leg_duration_s((0.0, 0.0, -40.0), prof))
    assert down == pytest.approx((300.0 * t_down - 8.0 * 40.0) / 3600.0, rel=1e-5)


@settings(max_examples=10, deadline=None)
@given(st.floats(-300, 300), st.floats(-300, 300), st.floats(-30, 30),
       st.floats(0, 8), st.floats(0, 359))
def test_closed_form_leg_energy_matches_the_sampled_trajectory(
        x: float, y: float, dz: float, wind_m_s: float, from_deg: float) -> None:
    # two independent integrations of one leg: the closed-form speed profile with
    # Gauss-Legendre ramps, and ruckig's trajectory sampled every 20 ms (Simpson)
    assume(math.hypot(x, y, dz) > 1.0)
    prof, wind = get_profile("arducopter"), Wind(wind_m_s, from_deg, height_m=0.0)
    a, b = (0.0, 0.0, 50.0), (x, y, 50.0 + dz)
    traj = build_trajectory((0.0, 0.0, 0.0), [Stop("u", a, 0.0), Stop("v", b, 0.0)], 50.0,
                            prof, "land", wind)
    leg = next(item for item in trajectory_energy(traj, prof.power, dt_s=0.02)
               if item.label == "u -> v")
    closed = float(legs_energy_wh(np.subtract(b, a), prof, prof.power, wind, height_m=0.0))
    # the hover at its end: the waypoint overhead and, into the wind, the headwind term
    # (the air moves toward from_deg + 180: its part against the track, by hand)
    rad = math.radians(from_deg)
    h = math.hypot(x, y)
    against = 0.0 if h == 0.0 else wind_m_s * (math.sin(rad) * x + math.cos(rad) * y) / h
    wait_s = prof.waypoint_overhead_s + prof.headwind_s_per_m_s * max(against, 0.0)
    overhead = wait_s * prof.power.level_w(wind_m_s) / 3600.0
    assert closed + overhead == pytest.approx(leg.wh, rel=2e-4, abs=1e-6)


@pytest.mark.parametrize("end", ["rtl", "land"])
@pytest.mark.parametrize("wind", [Wind(), Wind(6.0, 60.0)])
def test_energy_matrix_sums_to_the_mission_energy(wind: Wind, end: Literal["rtl", "land"],
                                                  ) -> None:
    # the matrix (closed form, the endings computed leg by leg) against the sampled
    # trajectory of whole missions; an aerial user above H returns on a sloped leg. The
    # matrix ends the RTL as slow as any nose makes it (it cannot know the last leg):
    # exactly the trajectory flown so, and no less than the one with the nose the last
    # leg leaves (0.5 % more here, in 6 m/s)
    prof = get_profile("arducopter")
    pts = np.array([[120.0, 40.0, 60.0], [-80.0, 150.0, 60.0], [60.0, -120.0, 80.0]])
    holds = np.array([3.0, 5.0, 2.0])
    e = energy_matrix((0.0, 0.0, 0.0), pts, 60.0, holds, prof, prof.power, end, wind)
    for order in ([0, 1, 2], [2, 0], [1], []):
        stops = [Stop(f"u{i}", tuple(pts[i]), float(holds[i])) for i in order]
        traj = build_trajectory((0.0, 0.0, 0.0), stops, 60.0, prof, end, wind,
                                slowest_rtl_nose=True)
        items = trajectory_energy(traj, prof.power)
        held = build_trajectory((0.0, 0.0, 0.0), stops, 60.0, prof, end, wind)
        held_wh = sum(it.wh for it in trajectory_energy(held, prof.power))
        slow_wh = sum(it.wh for it in items)
        assert slow_wh * 0.98 <= held_wh <= slow_wh + 1e-9
        nodes = [0, *(i + 1 for i in order), 0]
        total = sum(e[p, q] for p, q in itertools.pairwise(nodes))
        # the matrix holds the mean turn at each hover point; the trajectory turns by the
        # heading change: hovering (1 - cos) / 2 of the reversal's time at the user left,
        # half of it less at the next (profiles.VehicleProfile.waypoint_turn_s)
        seq = [np.array([0.0, 0.0]), *(pts[i, :2] for i in order)]
        for k in range(1, len(order)):
            h_in = math.atan2(*(seq[k] - seq[k - 1])[::-1])
            h_out = math.atan2(*(seq[k + 1] - seq[k])[::-1])
            w_here, w_next = (prof.power.level_w(wind.speed_m_s * float(wind.factor_at(z)))
                              for z in (pts[order[k - 1], 2], pts[order[k], 2]))
            turn = prof.waypoint_turn_s
            total += (w_here * turn * (1 - math.cos(h_out - h_in)) / 2 - w_next * turn / 2) / 3600
        assert total == pytest.approx(sum(it.wh for it in items), rel=1e-5)
        # the stretches tile the mission in time, take-off to disarm
        assert items[0].start_s == 0.0 and items[-1].end_s == pytest.approx(traj.duration_s)
        assert all(p.end_s == pytest.approx(q.start_s) for p, q in itertools.pairwise(items))
        ending = ["rtl", "land"] if end == "rtl" else ["land"]
        assert [it.kind for it in items] == (["takeoff"] + ["leg", "hover"] * len(order)
                                             + ending)


def test_wind_costs_energy_hovering() -> None:
    prof = get_profile("arducopter")
    pts = np.array([[100.0, 0.0, 60.0]])
    calm = energy_matrix((0, 0, 0), pts, 60.0, np.array([30.0]), prof, prof.power, "rtl")
    windy = energy_matrix((0, 0, 0), pts, 60.0, np.array([30.0]), prof, prof.power, "rtl",
                          Wind(6.0, 90.0))
    # 30 s more of hold cost 30 s of P(wind speed at 60 m) = P(6) more than calm P(0)
    more = energy_matrix((0, 0, 0), pts, 60.0, np.array([60.0]), prof, prof.power, "rtl",
                         Wind(6.0, 90.0))
    assert more[0, 1] - windy[0, 1] == pytest.approx(30 * prof.power.level_w(6.0) / 3600)
    assert windy[0, 1] - calm[0, 1] > 0.0
