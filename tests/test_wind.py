"""The wind: its convention, the wind triangle, legs and plans in wind, gusts."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.errors import ScenarioError
from planner.flight.simulate import Gusts
from planner.flown.sitl import sitl_wind_params
from planner.motion import (
    UNFLYABLE_S,
    Stop,
    build_trajectory,
    get_profile,
    leg_duration_s,
    profile_with,
    travel_time_matrix,
    travel_time_sd_matrix,
    weathervaned_heading_deg,
)
from planner.pipeline import plan, served_probabilities
from planner.scenario import Scenario, load_scenario, scenario_from_dict
from planner.timing import ending_times_s, timeline
from planner.wind import (
    CALM,
    Wind,
    compass,
    effective_airspeed_m_s,
    from_air_velocity,
    ground_speed_limit,
    ground_speed_limit_nose,
    headwind_m_s,
    leg_time_sd_s,
    min_headway_m_s,
    parse_wind,
)

EXAMPLE = Path(__file__).resolve().parents[1] / "missions" / "example.yaml"
ARDU = get_profile("arducopter")  # 10 m/s commanded, 10.3 m/s top airspeed


def test_a_wind_from_the_east_moves_the_air_west() -> None:
    e, n = Wind(6.0, 90.0).air_velocity_en_m_s
    assert e == pytest.approx(-6.0) and n == pytest.approx(0.0, abs=1e-12)
    e, n = Wind(4.0, 225.0).air_velocity_en_m_s  # from the south-west: to the north-east
    assert e == pytest.approx(4.0 / math.sqrt(2)) and n == pytest.approx(4.0 / math.sqrt(2))
    assert compass(90.0) == "E" and compass(337.5) == "NNW" and compass(359.0) == "N"
    assert Wind(6.0, 90.0).describe() == "6 m/s from 90 deg (E) at 60 m"
    assert Wind(6.0, 90.0, height_m=0.0).describe() == "6 m/s from 90 deg (E)"
    assert CALM.describe() == "calm" and CALM.calm


def test_the_wind_weakens_below_its_height_as_sitl_has_it() -> None:
    w = Wind(6.0, 90.0)  # 6 m/s at 60 m and above
    assert w.factor_at([0.0, 15.0, 60.0, 200.0]).tolist() == [0.0, 0.5, 1.0, 1.0]
    assert Wind(6.0, 90.0, height_m=0.0).factor_at([0.0, 15.0]).tolist() == [1.0, 1.0]
    # a 200 m leg east at 15 m: into 3 m/s, at 60 m: into 6 m/s
    low = travel_time_matrix((0, 0, 0), [[200.0, 0.0, 15.0]], 15.0, ARDU, w)[0, 1]
    high = travel_time_matrix((0, 0, 0), [[200.0, 0.0, 60.0]], 60.0, ARDU, w)[0, 1]
    three = travel_time_matrix((0, 0, 0), [[200.0, 0.0, 15.0]], 15.0, ARDU,
                               Wind(3.0, 90.0, height_m=0.0))[0, 1]
    assert low == pytest.approx(three) and high > low


def test_old_vectors_translate_to_speed_and_direction() -> None:
    assert from_air_velocity(-6.0, 0.0) == Wind(6.0, 90.0, height_m=0.0)  # at every height
    assert from_air_velocity(-6.0, 0.0, 60.0) == Wind(6.0, 90.0)
    w = from_air_velocity(3.0, -1.0)  # air to the east-south-east: from west-north-west
    assert w.speed_m_s == pytest.approx(math.hypot(3, 1))
    assert w.from_deg == pytest.approx(math.degrees(math.atan2(-3.0, 1.0)) + 360.0)
    assert from_air_velocity(0.0, 0.0).calm


@pytest.mark.parametrize(("text", "wind"), [
    ("6@90", Wind(6.0, 90.0)), ("0", CALM), ("12.5@360", Wind(12.5, 0.0)),
])
def test_parse_wind(text: str, wind: Wind) -> None:
    assert parse_wind(text) == wind


@pytest.mark.parametrize("text", ["6", "-1@0", "60@0", "6@400", "6@east", ""])
def test_parse_wind_refuses(text: str) -> None:
    with pytest.raises(ValueError, match=r"expected SPEED|direction|within"):
        parse_wind(text)


def test_wind_triangle_by_hand() -> None:
    air = Wind(6.0, 90.0).air_velocity_en_m_s
    tracks = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 5.0], [0.0, 0.0]])
    u = ground_speed_limit(tracks, air, 10.6)
    assert u[0] == pytest.approx(4.6)  # into the wind: 10.6 - 6
    assert u[1] == pytest.approx(16.6)  # with it: 10.6 + 6
    assert u[2] == pytest.approx((10.6**2.7 - 6.0**2.7) ** (1 / 2.7))  # across it: 9.64 m/s
    assert u[3] == math.inf  # no track, no limit
    assert np.all(ground_speed_limit(tracks, air, None) == math.inf)
    assert np.all(ground_speed_limit(tracks, (0.0, 0.0), 10.6) == math.inf)


@settings(max_examples=200, deadline=None)
@given(speed=st.floats(0.1, 10.5), from_deg=st.floats(0.0, 360.0),
       heading=st.floats(0.0, 2 * math.pi), va=st.floats(10.6, 20.0))
def test_the_ground_speed_limit_is_the_fastest_within_the_airspeed(
        speed: float, from_deg: float, heading: float, va: float) -> None:
    air = np.array(Wind(speed, from_deg).air_velocity_en_m_s)
    t = np.array([math.sin(heading), math.cos(heading)])
    u = float(ground_speed_limit(t[None, :], (air[0], air[1]), va)[0])
    assert u > 0.0  # a wind below the top airspeed leaves headway in every direction
    a = u * t - air  # the air meeting the vehicle, nose along t: along and across it
    along, across = abs(float(a @ t)), abs(float(a[0] * t[1] - a[1] * t[0]))
    assert (along**2.7 + across**2.7) ** (1 / 2.7) == pytest.approx(va, rel=1e-9, abs=1e-9)
    assert ((along + 1e-6) ** 2.7 + across**2.7) ** (1 / 2.7) > va


def test_a_leg_into_the_wind_by_hand() -> None:
    # 200 m east into 6 m/s from the east: cruise at 10.3 - 6 = 4.3 m/s ground speed;
    # a* = min(2.5, sqrt(4.3 * 1)) = 2.0736 m/s^2, so T = d/v + v/a* + a*/j
    v = 4.3
    a = math.sqrt(v * 1.0)
    expected = 200.0 / v + v / a + a / 1.0
    got = leg_duration_s((200.0, 0.0, 0.0), ARDU, Wind(6.0, 90.0))
    assert got == pytest.approx(expected, rel=1e-12)
    # downwind the commanded 10 m/s stays: a* = 2.5, T = 20 + 4 + 2.5
    assert leg_duration_s((-200.0, 0.0, 0.0), ARDU, Wind(6.0, 90.0)) == pytest.approx(26.5)
    # a vertical leg does not care
    assert leg_duration_s((0.0, 0.0, 40.0), ARDU, Wind(6.0, 90.0)) == pytest.approx(
        leg_duration_s((0.0, 0.0, 40.0), ARDU))


def _points(rng: np.random.Generator, n: int) -> np.ndarray:
    pts = rng.uniform(-300.0, 300.0, size=(n, 3))
    pts[:, 2] = rng.uniform(50.0, 120.0, size=n)
    return pts


def test_the_matrix_in_wind_is_asymmetric_and_calm_is_symmetric() -> None:
    pts = _points(np.random.default_rng(3), 8)
    pts[:, 2] = 60.0  # level legs: in calm air only climbs and descents differ
    calm = travel_time_matrix((0, 0, 0), pts, 60.0, ARDU)
    windy = travel_time_matrix((0, 0, 0), pts, 60.0, ARDU, Wind(7.0, 45.0))
    inner_c, inner_w = calm[1:, 1:], windy[1:, 1:]
    assert np.allclose(inner_c, inner_c.T)
    assert not np.allclose(inner_w, inner_w.T)
    assert np.all(windy >= calm - 1e-9)  # a wind never helps beyond the commanded speed
    # round trips cost more in wind than in calm air (the headwind half loses more)
    assert np.all((inner_w + inner_w.T) >= (inner_c + inner_c.T) - 1e-9)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), speed=st.floats(0.0, 9.0),
       from_deg=st.floats(0.0, 360.0))
def test_the_matrix_in_wind_keeps_the_triangle_inequality(
        seed: int, speed: float, from_deg: float) -> None:
    pts = _points(np.random.default_rng(seed), 6)
    m = travel_time_matrix((0, 0, 0), pts, 60.0, ARDU, Wind(speed, from_deg))
    inner = m[1:, 1:]
    via = inner[:, :, None] + inner[None, :, :]  # i -> k -> j
    assert np.all(inner[:, None, :] <= via.transpose(0, 2, 1) + 1e-9)


def test_trajectory_arrivals_are_the_matrix_timeline_in_wind() -> None:
    pts = _points(np.random.default_rng(5), 5)
    wind = Wind(6.5, 120.0)
    m = travel_time_matrix((0, 0, 0), pts, 60.0, ARDU, wind)
    order = [3, 0, 4, 1]
    stops = [Stop(f"u{i}", (float(pts[i, 0]), float(pts[i, 1]), float(pts[i, 2])), 2.0)
             for i in order]
    traj = build_trajectory((0, 0, 0), stops, 60.0, ARDU, "rtl", wind)
    t, pos, heading = 0.0, 0, None
    xy = np.vstack([[0.0, 0.0], pts[:, :2]])
    for i in order:
        # the matrix's leg, and from a hover point -turn/2 cos of the heading change
        go = math.atan2(xy[i + 1, 1] - xy[pos, 1], xy[i + 1, 0] - xy[pos, 0])
        t += m[pos, i + 1] + (0.0 if heading is None
                              else -0.5 * ARDU.waypoint_turn_s * math.cos(go - heading))
        assert traj.arrive_s(f"u{i}") == pytest.approx(t, abs=1e-6)
        t += 2.0
        pos, heading = i + 1, go
    assert traj.wind == wind


def test_legs_without_headway_cost_unflyable() -> None:
    pts = np.array([[200.0, 0.0, 60.0], [-200.0, 0.0, 60.0]])
    wind = Wind(10.0, 90.0)  # 0.6 m/s of headway eastwards, below 1 m/s
    m = travel_time_matrix((0, 0, 0), pts, 60.0, ARDU, wind, min_headway_m_s(wind))
    assert m[0, 1] == UNFLYABLE_S and m[2, 0] == UNFLYABLE_S and m[2, 1] == UNFLYABLE_S
    assert m[0, 2] < 100.0 and m[1, 0] < 100.0  # downwind is fine
    assert min_headway_m_s(Wind(5.0, 0.0, 2.0)) == 2.0 and min_headway_m_s(Wind(5.0, 0.0)) == 1.0


def _example(wind: Wind) -> Scenario:
    return dataclasses.replace(load_scenario(EXAMPLE), wind=wind)


def test_the_plan_in_wind_times_every_user_as_the_matrix_does() -> None:
    wind = Wind(6.0, 90.0)
    result = plan(_example(wind))
    calm = plan(_example(CALM))
    assert result.trajectory is not None and result.trajectory.wind == wind
    for v in result.visits:
        assert result.trajectory.arrive_s(v.id) == pytest.approx(v.arrive_s, abs=1e-6)
    assert [v.id for v in result.visits] == [v.id for v in timeline(
        result.problem, result.solution.order)]
    # the still-air order, flown in this wind, finishes every user later than in calm air
    late = timeline(result.problem, calm.solution.order)
    assert all(w.done_s >= c.done_s - 1e-9 for w, c in zip(late, calm.visits, strict=True))
    assert any(w.done_s > c.done_s + 1.0 for w, c in zip(late, calm.visits, strict=True))
    assert result.satisfied <= calm.satisfied


def test_legs_at_the_lean_limit_keep_an_allowance_before_a_promise() -> None:
    """The promise keeps WIND_LIMITED_ALLOWANCE of every wind-limited leg as margin."""
    from planner.motion import wind_limited_legs
    from planner.radio import hover_points
    from planner.wind import WIND_LIMITED_ALLOWANCE

    sc = _example(Wind(6.0, 90.0))
    result = plan(sc)
    limited, _ = wind_limited_legs(sc.uav.start_enu_m, hover_points(sc),
                                   sc.uav.altitude_m, result.profile, sc.wind)
    assert limited.any()
    extra, pos = 0.0, 0
    for v in result.visits:
        if limited[pos, v.index + 1]:
            extra += WIND_LIMITED_ALLOWANCE * result.problem.travel_s[pos, v.index + 1]
        assert v.margin_s >= extra - 1e-9, v
        pos = v.index + 1


def test_a_wind_that_eats_half_a_margin_is_a_warning() -> None:
    from planner.pipeline import wind_warnings
    from planner.timing import Visit

    windy = (Visit(0, "a", 0.0, 40.0, 46.0, 50.0, True),
             Visit(1, "b", 46.0, 60.0, 62.0, 90.0, True))
    calm = (Visit(0, "a", 0.0, 30.0, 36.0, 50.0, True),
            Visit(1, "b", 36.0, 50.0, 52.0, 90.0, True))
    warnings = wind_warnings(_example(Wind(6.0, 90.0)), windy, calm)
    # a: 14 s calm, 4 s in wind: 10 s lost (71 %); b: 38 -> 28 s (26 %), no warning
    assert len(warnings) == 1 and "takes 10.0 s of a's 14.0 s margin (71 %)" in warnings[0]


def test_a_wind_above_the_top_airspeed_is_refused_naming_it() -> None:
    with pytest.raises(ScenarioError, match=r"wind: 12 m/s from 90 deg \(E\) at 60 m is at or "
                       r"above the arducopter profile's top airspeed 10\.3 m/s"):
        plan(_example(Wind(12.0, 90.0)))


def test_a_return_leg_without_headway_is_refused_naming_the_leg() -> None:
    """Out west with the wind behind, home into it with the nose along the wind's axis
    (RTL): the headway is V_a - w = 0.5 m/s, under the 1 m/s a leg needs."""
    va = ARDU.max_airspeed_m_s
    assert va is not None
    sc = scenario_from_dict({
        "origin": {"lat_deg": -35.36, "lon_deg": 149.16, "alt_amsl_m": 584.0},
        "uav": {"altitude_m": 60, "speed_m_s": 10, "profile": "arducopter"},
        "wind": {"speed_m_s": va - 0.5, "from_deg": 90, "height_m": 0},
        "users": [{"id": "west", "kind": "ground", "enu_m": [-300, 0, 0], "data_mbit": 1,
                   "endurance_s": 500}]})
    with pytest.raises(ScenarioError, match=r"less than 1 m/s of ground speed on "
                       r"'west' -> home \(0\.5 m/s\)"):
        plan(sc)


def test_a_leg_flown_with_the_nose_elsewhere() -> None:
    air = Wind(6.0, 90.0).air_velocity_en_m_s
    va = 10.3
    for track in ((1.0, 0.0), (0.6, 0.8), (0.0, -1.0)):
        along_track = float(ground_speed_limit(np.array([track]), air, va)[0])
        assert ground_speed_limit_nose(track, air, track, va) == pytest.approx(along_track)
        back = (-track[0], -track[1])  # the air meets the tail: the same drag
        assert ground_speed_limit_nose(track, air, back, va) == pytest.approx(along_track)
    # east into the wind with the nose north: the air is all across the nose, u + 6 <= V_a
    assert ground_speed_limit_nose((1.0, 0.0), air, (0.0, 1.0), va) == pytest.approx(va - 6.0)
    assert ground_speed_limit_nose((1.0, 0.0), (-11.0, 0.0), (1.0, 0.0), va) == 0.0


def test_sitl_wind_parameters() -> None:
    assert sitl_wind_params(Wind(6.0, 90.0, 2.0)) == {
        "SIM_WIND_SPD": 6.0, "SIM_WIND_DIR": 90.0, "SIM_WIND_TURB": 2.0, "SIM_WIND_T": 0,
        "SIM_WIND_T_ALT": 60.0}  # SITL's own square-root boundary layer below 60 m
    assert sitl_wind_params(Wind(6.0, 90.0, height_m=0.0)) == {
        "SIM_WIND_SPD": 6.0, "SIM_WIND_DIR": 90.0, "SIM_WIND_TURB": 0.0, "SIM_WIND_T": 1}


def test_gusts_have_the_sitl_standard_deviation_and_no_mean() -> None:
    step = Gusts(2.0, seed=4).stepper(0.005)
    g = np.array([step() for _ in range(40_000)])
    horizontal = np.hypot(g[:, 0], g[:, 1])
    assert np.sqrt(np.mean(horizontal**2)) == pytest.approx(2.0, rel=0.1)
    assert np.std(g[:, 2]) == pytest.approx(2.0, rel=0.15)
    assert abs(np.mean(g[:, 0])) < 0.1 and abs(np.mean(g[:, 1])) < 0.1
    assert Gusts(2.0, seed=1).stepper(0.005)(airborne=False) == (0.0, 0.0, 0.0)
    a = [Gusts(1.0, seed=9).stepper(0.005)() for _ in range(3)]
    assert a == [Gusts(1.0, seed=9).stepper(0.005)() for _ in range(3)]


def test_gusts_cost_top_airspeed_and_spread_limited_legs_most() -> None:
    gusty = Wind(6.0, 90.0, 2.0)
    # drag ~ airspeed^2: gusts of sd 2 m/s (2 m^2/s^2 on each horizontal axis) leave
    # sqrt(10.6^2 - 2) of the top airspeed
    assert effective_airspeed_m_s(10.6, gusty) == pytest.approx(math.sqrt(112.36 - 2.0))
    assert effective_airspeed_m_s(10.6, Wind(6.0, 90.0)) == 10.6
    # 40 s at 4 m/s: sd = 2 sqrt(40 / 400 / 2) / 4 = 0.1118 s
    assert float(leg_time_sd_s(40.0, 4.0, gusty)) == pytest.approx(
        2.0 * math.sqrt(40.0 / 400.0 / 2.0) / 4.0)
    assert float(leg_time_sd_s(0.0, 4.0, gusty)) == 0.0
    pts = np.array([[200.0, 0.0, 60.0], [-200.0, 0.0, 60.0]])
    still = dataclasses.replace(ARDU, gust_leg_sd_s_per_m_s=0.0)
    sd = travel_time_sd_matrix((0, 0, 0), pts, 60.0, still, gusty)
    assert sd[0, 1] > 0.0 and sd[2, 1] > 0.0  # eastwards, into the wind: at the limit
    assert sd[0, 2] == 0.0 and sd[1, 2] == 0.0  # westwards: the commanded 10 m/s holds
    assert np.all(travel_time_sd_matrix((0, 0, 0), pts, 60.0, ARDU, Wind(6.0, 90.0)) == 0)
    # with the arducopter profile's measured 0.035 s per m/s on every leg to a user:
    # 0.07 s in gusts of 2 m/s, its variance added to the limit's
    jittered = travel_time_sd_matrix((0, 0, 0), pts, 60.0, ARDU, gusty)
    assert ARDU.gust_leg_sd_s_per_m_s == 0.035
    assert jittered[0, 2] == pytest.approx(0.07) and jittered[1, 2] == pytest.approx(0.07)
    assert jittered[0, 1] == pytest.approx(math.sqrt(sd[0, 1] ** 2 + 0.07**2))
    assert np.array_equal(jittered[:, 0], sd[:, 0])  # the return home serves no one
    assert jittered[1, 1] == 0.0


def test_served_probabilities_add_the_spreads_of_the_legs_flown() -> None:
    from planner.timing import Visit

    visits = (Visit(1, "a", 0.0, 10.0, 12.0, 13.0, True),
              Visit(0, "b", 12.0, 20.0, 22.0, 22.0, True))
    sd = np.zeros((3, 3))
    sd[0, 2], sd[2, 1] = 0.5, 0.5 * math.sqrt(3.0)  # start -> a, a -> b
    p = served_probabilities(visits, sd)
    assert p[0] == pytest.approx(0.5 + 0.5 * math.erf(1.0 / 0.5 / math.sqrt(2)))  # 2 sd
    assert p[1] == pytest.approx(0.5)  # no margin: a coin toss, sd 1 s
    assert served_probabilities(visits, np.zeros((3, 3))) == (1.0, 1.0)


def test_confidence_plans_on_quantiles_and_reports_each_probability() -> None:
    sc = _example(Wind(8.0, 90.0, 2.0))
    result = plan(sc, confidence=0.95)
    assert result.confidence == 0.95 and result.p_served is not None
    assert len(result.p_served) == len(result.visits)
    assert all(p >= 0.95 for p, v in zip(result.p_served, result.visits, strict=True)
               if v.satisfied)
    assert plan(sc).p_served is None  # without --confidence no probabilities


def test_the_flight_check_says_no_to_a_plan_that_asks_more_air_than_the_vehicle_has() -> None:
    from planner.flight.validate import airspeed_reasons

    wind = Wind(6.0, 90.0)
    calm = plan(_example(CALM)).trajectory
    windy = plan(_example(wind)).trajectory
    assert calm is not None and windy is not None
    reasons = airspeed_reasons(calm, wind)
    # its first leg, east-north-east at 10 m/s into 6 m/s from the east: about 15.7 m/s
    assert reasons and reasons[0].startswith("leg 'start' -> 'cafe' asks up to 15.")
    assert "the arducopter profile flies at most 10.3 m/s" in reasons[0]
    assert airspeed_reasons(windy, wind) == []  # planned in it: within the vehicle
    assert airspeed_reasons(calm, CALM) == []


def test_the_wind_is_judged_at_the_height_the_mission_flies() -> None:
    """11 m/s at 60 m is beyond the vehicle there; at a 40 m service altitude it blows
    11 sqrt(40 / 60) = 8.98 m/s, which the vehicle flies in."""
    sc = _example(Wind(11.0, 90.0))
    with pytest.raises(ScenarioError, match=r"at or above the arducopter profile's top "
                       r"airspeed 10\.3 m/s at the service altitude"):
        plan(sc)
    low = dataclasses.replace(sc, uav=dataclasses.replace(sc.uav, altitude_m=40.0))
    result = plan(low)
    assert result.satisfied >= 1 and result.trajectory is not None
    # no leg it flies is without headway, and every one keeps at least the 1 m/s
    assert all(lg.wind_speed_m_s is None or lg.wind_speed_m_s >= 1.0
               for lg in result.trajectory.legs if lg.kind == "cruise")


def test_the_headwind_along_a_track_by_hand() -> None:
    # the air moving west at 6 m/s: 6 against a track east, 0 west (with it) and north
    # (across), 6 cos 60 = 3 against a track 60 deg off east; 0 for no track
    air = (-6.0, 0.0)
    tracks = [(10.0, 0.0), (-10.0, 0.0), (0.0, 5.0), (math.cos(math.pi / 3), math.sin(math.pi / 3)),
              (0.0, 0.0)]
    np.testing.assert_allclose(headwind_m_s(tracks, air), [6.0, 0.0, 0.0, 3.0, 0.0],
                               atol=1e-12)


def test_legs_into_the_wind_take_the_headwind_term() -> None:
    """The matrix and the trajectory both add headwind_s_per_m_s per m/s of headwind to
    a leg into the wind (measured on SITL, docs/wind.md), none with the wind, none on the
    return (the RTL), none in calm air; the timeline and the trajectory agree."""
    prof = get_profile("arducopter")
    assert prof.headwind_s_per_m_s == pytest.approx(0.067)
    none = profile_with(prof, headwind_s_per_m_s=0.0)
    wind = Wind(5.0, 90.0, height_m=0.0)  # from the east: the air moves west at 5 m/s
    start, pts = (0.0, 0.0, 0.0), [(100.0, 0.0, 40.0), (100.0, 80.0, 40.0)]
    with_term = travel_time_matrix(start, pts, 40.0, prof, wind)
    without = travel_time_matrix(start, pts, 40.0, none, wind)
    extra = with_term - without
    assert extra[0, 1] == pytest.approx(0.067 * 5.0)  # east, into the wind
    assert extra[1, 2] == pytest.approx(0.0, abs=1e-12)  # north, across it
    # from (100, 80) back to (100, 0) is south (across), to the start is the RTL
    assert extra[2, 1] == pytest.approx(0.0, abs=1e-12)
    assert np.all(extra[:, 0] == 0.0)
    assert np.all(travel_time_matrix(start, pts, 40.0, prof) ==
                  travel_time_matrix(start, pts, 40.0, none))  # calm: nothing
    stops = [Stop("a", pts[0], 2.0), Stop("b", pts[1], 2.0)]
    late = build_trajectory(start, stops, 40.0, prof, "rtl", wind).arrive_s("a")
    early = build_trajectory(start, stops, 40.0, none, "rtl", wind).arrive_s("a")
    assert late - early == pytest.approx(0.067 * 5.0, abs=1e-9)
    assert late == pytest.approx(with_term[0, 1], abs=1e-6)


# --------------------------------------------------------------------------------------
# The RTL's nose: the last leg's heading, swung side-on to the wind in the hover
# --------------------------------------------------------------------------------------


@settings(max_examples=60, deadline=None)
@given(heading=st.floats(0.0, 359.9), from_deg=st.floats(0.0, 359.9),
       speed=st.floats(1.0, 10.0), duration=st.floats(0.0, 20.0))
def test_the_hover_swings_the_nose_as_its_rate_law_integrates(
        heading: float, from_deg: float, speed: float, duration: float) -> None:
    """Against the rate law integrated numerically (dphi/dt = k w^2 sin 2 phi, small
    Euler steps): the closed form lands where the steps do, never past side-on, and
    the nose only ever turns toward the nearer side-on heading."""
    wind = Wind(speed, from_deg, height_m=0.0)
    k = 0.11
    got = weathervaned_heading_deg(heading, wind, 60.0, k, duration)
    phi = math.radians(heading - from_deg)
    steps = 20_000
    for _ in range(steps):
        phi += math.radians(k * speed**2 * math.sin(2.0 * phi)) * duration / steps
    expect = (math.degrees(phi) + from_deg) % 360.0
    assert abs((got - expect + 180.0) % 360.0 - 180.0) < 0.05
    rel0 = (heading - from_deg) % 180.0  # 0: into the wind or out of it, 90: side-on
    rel1 = (got - from_deg) % 180.0
    assert abs(rel1 - 90.0) <= abs(rel0 - 90.0) + 1e-6
    # it does not swing past side-on: sin(2 phi), the rate's sign, keeps its sign
    phi0, phi1 = (math.radians(h - from_deg) for h in (heading, got))
    assert math.sin(2.0 * phi0) * math.sin(2.0 * phi1) >= -1e-9


def test_a_nose_into_the_wind_or_side_on_stays_and_calm_swings_nothing() -> None:
    wind = Wind(8.0, 90.0, height_m=0.0)
    for heading in (90.0, 270.0, 0.0, 180.0):  # into, out of, and side-on to the wind
        assert weathervaned_heading_deg(heading, wind, 60.0, 0.11, 30.0) == \
            pytest.approx(heading)
    assert weathervaned_heading_deg(45.0, CALM, 60.0, 0.11, 30.0) == 45.0
    assert weathervaned_heading_deg(45.0, wind, 60.0, 0.0, 30.0) == 45.0
    # by hand: 45 deg off the wind, 1 s in 8 m/s at k 0.11: tan(phi) = exp(2 k w^2 t)
    phi = math.degrees(math.atan(math.exp(2.0 * math.radians(0.11) * 64.0)))
    assert weathervaned_heading_deg(45.0, wind, 60.0, 0.11, 1.0) == pytest.approx(90.0 - phi)
    # in the boundary layer (at 15 m of 60: half the speed) it swings a quarter as fast
    sheared = Wind(8.0, 90.0, height_m=60.0)
    assert weathervaned_heading_deg(45.0, sheared, 15.0, 0.11, 4.0) == pytest.approx(
        weathervaned_heading_deg(45.0, wind, 60.0, 0.11, 1.0))


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), speed=st.floats(2.0, 8.0), from_deg=st.floats(0.0, 359.0))
def test_the_solvers_ending_is_never_shorter_than_the_flown_one(
        seed: int, speed: float, from_deg: float) -> None:
    """The solvers end each order with the slowest RTL nose (`ending_times_s`): the
    trajectory, with the nose the last leg and the hover really leave, ends no later."""
    rng = np.random.default_rng(seed)
    scenario = load_scenario(EXAMPLE)
    wind = Wind(speed, from_deg)
    scenario = dataclasses.replace(scenario, wind=wind)
    pts = np.column_stack([rng.uniform(-150, 150, (4, 2)), np.full(4, 60.0)])
    ends = ending_times_s(scenario, pts)
    order = list(rng.permutation(4)[: rng.integers(1, 5)])
    stops = [Stop(f"u{i}", tuple(float(c) for c in pts[i]), float(rng.uniform(0, 8)))
             for i in order]
    traj = build_trajectory(scenario.uav.start_enu_m, stops, scenario.uav.altitude_m, ARDU,
                            "rtl", wind)
    flown_end = traj.duration_s - traj.hovers[-1].end_s
    assert flown_end <= ends[order[-1] + 1] + 1e-6
    slow = build_trajectory(scenario.uav.start_enu_m, stops, scenario.uav.altitude_m, ARDU,
                            "rtl", wind, slowest_rtl_nose=True)
    assert slow.duration_s - slow.hovers[-1].end_s == pytest.approx(ends[order[-1] + 1])
