"""Tests of planner.motion and planner.profiles: closed form, ruckig legs, matrices, Trajectory."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from planner.errors import InfeasibleTrajectory
from planner.motion import (
    PROFILES,
    Stop,
    Trajectory,
    VehicleProfile,
    build_trajectory,
    get_profile,
    leg_duration_s,
    paper_travel_time_matrix,
    path_limits,
    profile_with,
    rest_to_rest_duration,
    ruckig_segment,
    travel_time_matrix,
)

REL = 1e-6  # relative tolerance on limits
distances = st.floats(min_value=0.0, max_value=5000.0, allow_subnormal=False)
speeds = st.floats(min_value=0.3, max_value=60.0)
accels = st.floats(min_value=0.2, max_value=30.0)
jerks = st.floats(min_value=0.2, max_value=200.0)
slow = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
many = settings(max_examples=400, deadline=None)


def _profile(v: float, a: float, j: float, **extra: float) -> VehicleProfile:
    base = dict(
        name="test",
        max_speed_m_s=v,
        max_accel_m_s2=a,
        max_jerk_m_s3=j,
        climb_speed_m_s=v / 2,
        descent_speed_m_s=v / 3,
        vertical_accel_m_s2=a / 2,
        vertical_jerk_m_s3=j,
    )
    base.update(extra)
    return VehicleProfile(**base)  # type: ignore[arg-type]


# --- closed form ------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("d", "v", "a", "j", "expected"),
    [
        # v and a reached: d/v + v/a + a/j
        (126.49, 10.0, 2.5, 1.0, 12.649 + 4.0 + 2.5),
        # v reached, a not (v < a^2/j): d/v + 2 sqrt(v/j)
        (5.0, 1.0, 10.0, 1.0, 5.0 + 2.0),
        # a reached, v not: v_p = (-a^2/j + sqrt(a^4/j^2 + 4 d a)) / 2, T = 2 (v_p/a + a/j)
        (1.0, 10.0, 1.0, 10.0, 2.0 * ((-0.1 + math.sqrt(0.01 + 4.0)) / 2.0 + 0.1)),
        # neither: (32 d / j)^(1/3)
        (1.0, 10.0, 10.0, 1.0, 32.0 ** (1.0 / 3.0)),
        (0.0, 10.0, 2.5, 1.0, 0.0),
    ],
)
def test_closed_form_hand_values(d: float, v: float, a: float, j: float, expected: float) -> None:
    assert rest_to_rest_duration(d, v, a, j) == pytest.approx(expected, rel=1e-12, abs=1e-12)


def test_closed_form_is_vectorised_and_scalar_in_scalar_out() -> None:
    d = np.array([[0.0, 1.0], [100.0, 1000.0]])
    out = rest_to_rest_duration(d, 10.0, 2.5, 1.0)
    assert isinstance(out, np.ndarray) and out.shape == (2, 2)
    assert isinstance(rest_to_rest_duration(3.0, 10.0, 2.5, 1.0), float)
    for (i, k), dist in np.ndenumerate(d):
        assert out[i, k] == rest_to_rest_duration(float(dist), 10.0, 2.5, 1.0)


@pytest.mark.parametrize(
    ("d", "v", "a", "j"),
    [
        (-1.0, 1, 1, 1),
        (math.nan, 1, 1, 1),
        (math.inf, 1, 1, 1),
        (1.0, 0, 1, 1),
        (1.0, 1, -1, 1),
        (1.0, 1, 1, math.nan),
        (1.0, 1, 1, math.inf),
    ],
)
def test_closed_form_rejects_bad_input(d: float, v: float, a: float, j: float) -> None:
    with pytest.raises(ValueError, match="must be") as plain:
        rest_to_rest_duration(d, v, a, j)
    with pytest.raises(ValueError, match="must be") as array:  # the vectorised path
        rest_to_rest_duration(np.array([d]), v, a, j)
    assert str(plain.value) == str(array.value)


@given(distances, speeds, accels, jerks)
@many
def test_closed_form_on_plain_numbers_is_the_vectorised_one_to_the_bit(
        d: float, v: float, a: float, j: float) -> None:
    one = rest_to_rest_duration(d, v, a, j)
    assert isinstance(one, float)
    assert one == rest_to_rest_duration(np.array([d, d]), np.float64(v), a, j)[1]


def _assert_agree(closed: float, ruck: float) -> None:
    """Closed form vs ruckig: the spec asks 1 ms; they agree to ~1e-12 s, except that
    ruckig returns 0 for moves it would finish in under ~1e-5 s."""
    assert abs(closed - ruck) <= 1e-3
    assert abs(closed - ruck) <= 1e-6 or (ruck == 0.0 and closed < 1e-4)


@given(distances, speeds, accels, jerks)
@many
def test_closed_form_matches_ruckig(d: float, v: float, a: float, j: float) -> None:
    closed = rest_to_rest_duration(d, v, a, j)
    ruck = ruckig_segment(d, v, a, j).duration if d > 0.0 else 0.0
    _assert_agree(closed, ruck)
    assert closed >= d / v * (1.0 - 1e-12)


@given(st.floats(min_value=0.0, max_value=1.0e5))
@settings(max_examples=40, deadline=None)
def test_closed_form_matches_ruckig_for_paper_profile(d: float) -> None:
    p = PROFILES["paper"]
    closed = rest_to_rest_duration(d, p.max_speed_m_s, p.max_accel_m_s2, p.max_jerk_m_s3)
    ruck = ruckig_segment(d, p.max_speed_m_s, p.max_accel_m_s2, p.max_jerk_m_s3).duration
    _assert_agree(closed, ruck)
    assert closed == pytest.approx(d / p.max_speed_m_s, abs=6e-3)  # "effectively" d / c_U


@given(distances, speeds, accels, jerks)
@slow
def test_long_leg_formula_where_it_applies(d: float, v: float, a: float, j: float) -> None:
    assume(v >= a * a / j and d >= v * (v / a + a / j))
    expected = d / v + v / a + a / j
    assert rest_to_rest_duration(d, v, a, j) == pytest.approx(expected, rel=1e-12)
    assert ruckig_segment(d, v, a, j).duration == pytest.approx(expected, rel=1e-9)


# --- ruckig segments stay within limits -------------------------------------------------


@given(st.floats(min_value=1e-3, max_value=3000.0), speeds, accels, jerks)
@slow
def test_ruckig_segment_within_limits_and_rest_to_rest(
    d: float, v: float, a: float, j: float
) -> None:
    traj = ruckig_segment(d, v, a, j)
    prof = traj.profiles[0][0]
    assert max(abs(x) for x in prof.j) <= j * (1 + REL)  # ruckig's own jerk
    # Sample on a fine grid plus the phase boundaries, where extrema sit.
    t = np.unique(np.concatenate([np.linspace(0.0, traj.duration, 2001), np.cumsum(prof.t)[:-1]]))
    t = t[(t >= 0.0) & (t <= traj.duration)]
    states = np.array([[x[0] for x in traj.at_time(ti)] for ti in t])
    pos, vel, acc = states.T
    assert np.all(np.abs(vel) <= v * (1 + REL))
    assert np.all(np.abs(acc) <= a * (1 + REL))
    dt = np.diff(t)
    keep = dt > 1e-9 * max(1.0, traj.duration)
    fd_jerk = np.abs(np.diff(acc))[keep] / dt[keep]
    assert np.all(fd_jerk <= j * (1 + REL) + 1e-9 * a / dt[keep])
    assert pos[0] == 0.0 and vel[0] == 0.0 and acc[0] == 0.0
    assert pos[-1] == pytest.approx(d, rel=1e-9, abs=1e-9)
    assert abs(vel[-1]) <= 1e-9 * v and abs(acc[-1]) <= 1e-9 * a
    assert traj.duration >= d / v * (1 - 1e-12)


def test_ruckig_errors_become_infeasible_trajectory() -> None:
    with pytest.raises(InfeasibleTrajectory, match=r"test leg .*check that the vehicle"):
        ruckig_segment(10.0, 0.0, 1.0, 1.0, what="test leg")


# --- path limits and leg durations ------------------------------------------------------


def test_path_limits_level_vertical_and_sloped() -> None:
    p = PROFILES["arducopter"]
    assert path_limits(100.0, 0.0, p) == (10.0, 2.5, 1.0)
    v, a, j = (float(x) for x in path_limits(0.0, 50.0, p))
    assert (v, a, j) == (2.5, 1.0, 5.0)
    v, a, j = (float(x) for x in path_limits(0.0, -50.0, p))
    assert (v, a, j) == (1.5, 1.0, 5.0)
    # 45 degree climb: the vertical component binds speed and accel, horizontal the jerk.
    v, a, j = (float(x) for x in path_limits(10.0, 10.0, p))
    assert v == pytest.approx(2.5 * math.sqrt(2)) and a == pytest.approx(math.sqrt(2))
    assert j == pytest.approx(math.sqrt(2))


def test_leg_duration_uses_vertical_limits_for_a_climb() -> None:
    p = PROFILES["arducopter"]
    assert leg_duration_s((0.0, 0.0, 50.0), p) == pytest.approx(50 / 2.5 + 2.5 / 1.0 + 1.0 / 5.0)
    assert leg_duration_s((60.0, 80.0, 0.0), p) == pytest.approx(10.0 + 4.0 + 2.5)
    assert leg_duration_s(np.zeros((4, 3)), p).shape == (4,)


# --- travel-time matrices ---------------------------------------------------------------


def test_travel_time_matrix_structure_by_hand() -> None:
    p = PROFILES["arducopter"]
    hover = [(100.0, 0.0, 50.0), (100.0, 100.0, 50.0)]
    m = travel_time_matrix((0.0, 0.0, 0.0), hover, 50.0, p)
    climb = 50 / 2.5 + 2.5 + 0.2
    leg100 = 10.0 + 4.0 + 2.5
    leg141 = math.sqrt(2) * 10.0 + 4.0 + 2.5
    wo = p.waypoint_overhead_s
    up = p.takeoff_overhead_s + climb
    expected = [
        [0.0, up + leg100 + wo, up + leg141 + wo],
        [leg100 + wo, 0.0, leg100 + wo],
        [leg141 + wo, leg100 + wo, 0.0],
    ]
    np.testing.assert_allclose(m, expected, rtol=1e-12)


def test_travel_time_matrix_zero_length_legs_cost_nothing() -> None:
    p = PROFILES["arducopter"]
    m = travel_time_matrix((5.0, 5.0, 0.0), [(5.0, 5.0, 30.0), (5.0, 5.0, 30.0)], 30.0, p)
    assert m[1, 2] == 0.0 and m[2, 1] == 0.0 and m[1, 0] == 0.0
    assert m[0, 1] == pytest.approx(p.takeoff_overhead_s + leg_duration_s((0, 0, 30.0), p))


def test_travel_time_matrix_u1000() -> None:
    rng = np.random.default_rng(7)
    hover = np.column_stack([rng.uniform(-2000, 2000, (1000, 2)), np.full(1000, 100.0)])
    m = travel_time_matrix((0.0, 0.0, 0.0), hover, 100.0, PROFILES["arducopter"])
    assert m.shape == (1001, 1001) and np.isfinite(m).all()
    assert np.all(np.diag(m) == 0.0)
    np.testing.assert_allclose(m[1:, 1:], m[1:, 1:].T, rtol=0, atol=1e-12)
    assert np.all(m[0, 1:] > m[1:, 0])  # leaving includes take-off and climb
    # spot-check against ruckig
    for i, k in [(0, 1), (1, 2), (500, 999), (1000, 0)]:
        a = np.array([0.0, 0.0, 100.0]) if i == 0 else hover[i - 1]
        b = np.array([0.0, 0.0, 100.0]) if k == 0 else hover[k - 1]
        d = float(np.linalg.norm(b - a))
        t = ruckig_segment(d, 10.0, 2.5, 1.0).duration + 0.83
        if i == 0:
            t += 3.63 + ruckig_segment(100.0, 2.5, 1.0, 5.0).duration
        assert m[i, k] == pytest.approx(t, abs=1e-6)


def test_paper_travel_time_matrix_by_hand() -> None:
    m = paper_travel_time_matrix(
        (0.0, 0.0, 0.0), [(30.0, 40.0, 100.0), (30.0, 40.0, 0.0)], 100.0, 50.0
    )
    np.testing.assert_allclose(
        m,
        [[0, 1.0, math.hypot(50, 100) / 50], [1.0, 0, 2.0], [math.hypot(50, 100) / 50, 2.0, 0]],
        rtol=1e-12,
    )


@pytest.mark.parametrize(
    ("start", "hover", "altitude"),
    [
        ((0, 0), [(1, 1, 1)], 10.0),
        ((0, 0, 0), [(1, 1)], 10.0),
        ((0, 0, 0), [(1, 1, math.nan)], 10.0),
        ((0, 0, 20.0), [(1, 1, 10)], 10.0),
    ],
)
def test_travel_time_matrix_rejects_bad_input(start: tuple, hover: list, altitude: float) -> None:
    with pytest.raises(ValueError, match="must be"):
        travel_time_matrix(start, hover, altitude, PROFILES["px4"])


# --- profiles ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("name", ""),
        ("max_speed_m_s", 0.0),
        ("max_accel_m_s2", -1.0),
        ("max_jerk_m_s3", math.inf),
        ("climb_speed_m_s", math.nan),
        ("descent_speed_m_s", "fast"),
        ("vertical_accel_m_s2", 0),
        ("vertical_jerk_m_s3", True),
        ("waypoint_overhead_s", -0.1),
        ("takeoff_overhead_s", math.inf),
        ("hold_lead_s", -0.5),
        ("acceptance_radius_m", 0.0),
        ("acceptance_radius_m", math.nan),
        ("airframe", ""),
    ],
)
def test_profile_validation_names_the_field(field: str, value: object) -> None:
    with pytest.raises(ValueError, match=f"^{field} must"):
        dataclasses.replace(PROFILES["arducopter"], **{field: value})


def test_profiles_and_overrides() -> None:
    assert set(PROFILES) >= {"paper", "arducopter", "px4"}
    assert PROFILES["paper"].max_speed_m_s == 50.0 and PROFILES["paper"].airframe is None
    assert PROFILES["arducopter"].airframe == PROFILES["px4"].airframe == "quad_x"
    fast = profile_with(PROFILES["px4"], max_speed_m_s=8.0)
    assert fast.max_speed_m_s == 8.0 and PROFILES["px4"].max_speed_m_s == 5.0
    assert fast.max_accel_m_s2 == PROFILES["px4"].max_accel_m_s2
    with pytest.raises(ValueError, match="unknown VehicleProfile field"):
        profile_with(fast, top_speed=3.0)
    with pytest.raises(ValueError, match="max_speed_m_s must"):
        profile_with(fast, max_speed_m_s=-1.0)
    assert get_profile("px4") is PROFILES["px4"]
    with pytest.raises(ValueError, match="known profiles: arducopter, paper, px4"):
        get_profile("dji")


# --- Trajectory -------------------------------------------------------------------------


def _timeline(m: np.ndarray, order: list[int], hover_s: list[float],
              nodes_en: np.ndarray | None = None, turn_s: float = 0.0,
              ) -> tuple[list[float], float]:
    """Arrival times from a travel-time matrix: the planner's timeline, with the turn at
    each hover point (a leg from one: -turn_s/2 cos of its heading change, the headings
    by atan2 of the node positions `nodes_en`, row 0 the start)."""
    t, before, here, arrivals = 0.0, 0, 0, []
    for node, h in zip(order, hover_s, strict=True):
        t += m[here, node]
        if turn_s and here != 0 and nodes_en is not None:
            a, b = nodes_en[here] - nodes_en[before], nodes_en[node] - nodes_en[here]
            if np.any(a) and np.any(b):
                t -= 0.5 * turn_s * math.cos(math.atan2(b[1], b[0]) - math.atan2(a[1], a[0]))
        arrivals.append(t)
        t += h
        before, here = here, node
    return arrivals, t + m[here, 0]


@given(
    st.lists(
        st.tuples(st.floats(-800, 800), st.floats(-800, 800), st.floats(0.0, 60.0)),
        min_size=1,
        max_size=6,
    ),
    st.sampled_from(["arducopter", "px4", "paper"]),
    st.floats(min_value=10.0, max_value=150.0),
    st.randoms(use_true_random=False),
)
@settings(max_examples=40, deadline=None)
def test_trajectory_arrivals_equal_matrix_timeline(
    users: list[tuple[float, float, float]], profile_name: str, altitude: float, rnd: object
) -> None:
    profile = PROFILES[profile_name]
    start = (12.0, -7.0, 0.0)
    hover = np.array([(x, y, altitude) for x, y, _ in users]).reshape(-1, 3)
    m = travel_time_matrix(start, hover, altitude, profile)
    order = list(range(len(users)))
    rnd.shuffle(order)  # type: ignore[attr-defined]
    stops = [Stop(f"u{i}", tuple(hover[i]), users[i][2]) for i in order]
    traj = build_trajectory(start, stops, altitude, profile, end="rtl")
    nodes = np.vstack([np.array(start[:2]), hover[:, :2]])
    arrivals, back = _timeline(m, [i + 1 for i in order], [users[i][2] for i in order],
                               nodes, profile.waypoint_turn_s)
    for stop, expected in zip(stops, arrivals, strict=True):
        assert traj.arrive_s(stop.id) == pytest.approx(expected, abs=1e-6)
    if altitude >= profile.rtl_alt_m:  # the return leg is the matrix's leg home
        assert traj.arrive_s("start") == pytest.approx(back, abs=1e-6)
    assert traj.duration_s == pytest.approx(traj.arrive_s("start") + _landing_s(
        max(altitude, profile.rtl_alt_m), profile), abs=1e-6)
    _check_tiling(traj)


def _landing_s(height_m: float, profile: VehicleProfile) -> float:
    """RTL loiter, descent to LAND_ALT_LOW, land-speed descent, landing detection."""
    low = min(height_m, profile.land_alt_low_m)
    slow = profile_with(profile, descent_speed_m_s=profile.land_speed_m_s
                        or profile.descent_speed_m_s)
    total = profile.rtl_loiter_s + leg_duration_s((0.0, 0.0, low - height_m), profile)
    if low > 0.0:
        total += leg_duration_s((0.0, 0.0, -low), slow)
    return total + profile.land_detect_s


def test_arducopter_landing_phases_by_hand() -> None:
    # RTL from 50 m: 5 s loiter, 40 m at 1.5 m/s, 10 m at 0.5 m/s (vertical accel
    # 1 m/s^2 and jerk 5 m/s^3 cost v/a + a/j over d/v: the acceleration limit is
    # reached at both speeds, as sqrt(v j) > 1 m/s^2), then the landing detection.
    p = PROFILES["arducopter"]
    traj = build_trajectory((0, 0, 0), [Stop("a", (0.0, 100.0, 50.0), 2.0)], 50.0, p)
    fast = 40.0 / 1.5 + 1.5 / 1.0 + 1.0 / 5.0
    slow = 10.0 / 0.5 + 0.5 / 1.0 + 1.0 / 5.0
    expected = 5.0 + fast + slow + p.land_detect_s
    assert traj.duration_s - traj.arrive_s("start") == pytest.approx(expected, abs=1e-6)
    assert [o.kind for o in traj.overheads][-2:] == ["loiter", "landing"]
    # below RTL_ALT the RTL climbs to it first (ArduCopter's RTL_ALT 15 m)
    low = build_trajectory((0, 0, 0), [Stop("a", (0.0, 100.0, 8.0), 2.0)], 8.0, p)
    climbs = [lg for lg in low.legs if lg.kind == "climb"]
    assert climbs[-1].from_id == "a" and climbs[-1].end_enu_m[2] == 15.0


def _check_tiling(traj: Trajectory) -> None:
    """Legs, overheads and hovers are contiguous, in order, and sum to the duration."""
    spans = sorted([(x.start_s, x.end_s) for x in (*traj.legs, *traj.overheads, *traj.hovers)])
    t = 0.0
    for a, b in spans:
        assert a == pytest.approx(t, abs=1e-9) and b >= a
        t = b
    assert t == pytest.approx(traj.duration_s, abs=1e-9)
    for hover in traj.hovers:
        assert hover.start_s == traj.arrive_s(hover.id)


def test_trajectory_structure_rtl_and_land() -> None:
    p = PROFILES["arducopter"]
    stops = [Stop("a", (100.0, 0.0, 50.0), 5.0), Stop("b", (100.0, 100.0, 50.0), 0.0)]
    rtl = build_trajectory((0.0, 0.0, 0.0), stops, 50.0, p)
    assert [(x.kind, x.from_id, x.to_id) for x in rtl.legs] == [
        ("climb", "start", "start"),
        ("cruise", "start", "a"),
        ("cruise", "a", "b"),
        ("cruise", "b", "start"),
        ("descent", "start", "start"),
        ("descent", "start", "start"),
    ]
    assert [x.kind for x in rtl.overheads] == [
        "takeoff", "waypoint", "turn", "waypoint", "waypoint", "loiter", "landing"]
    # a turns the nose by 90 deg toward b: half the reversal's 0.9 s, taken off b's arrival
    turn, at_b = rtl.overheads[2], rtl.overheads[3]
    assert (turn.id, turn.pos_enu_m) == ("b", (100.0, 0.0, 50.0))
    assert turn.end_s - turn.start_s == pytest.approx(0.45, abs=1e-12)
    assert at_b.end_s - at_b.start_s == pytest.approx(0.83 - 0.45, abs=1e-12)
    assert turn.start_s == pytest.approx(rtl.hovers[0].end_s, abs=1e-12)
    assert [h.id for h in rtl.hovers] == ["a", "b"]
    assert rtl.hovers[0].end_s - rtl.hovers[0].start_s == 5.0
    np.testing.assert_allclose(rtl.state_at(rtl.duration_s)[0], [0, 0, 0], atol=1e-9)
    land = build_trajectory((0.0, 0.0, 0.0), stops, 50.0, p, end="land")
    assert land.legs[-1].kind == "descent" and land.legs[-1].from_id == "b"
    np.testing.assert_allclose(land.state_at(1e9)[0], [100, 100, 0], atol=1e-9)
    assert "start" not in land.arrivals
    with pytest.raises(KeyError, match="no stop 'zz'"):
        land.arrive_s("zz")
    _check_tiling(rtl)
    _check_tiling(land)


@given(
    st.floats(min_value=1.0, max_value=2000.0),
    st.floats(0, 2 * math.pi),
    speeds,
    accels,
    jerks,
)
@slow
def test_trajectory_samples_within_limits(
    d: float, heading: float, v: float, a: float, j: float
) -> None:
    profile = _profile(v, a, j, takeoff_overhead_s=1.0, waypoint_overhead_s=0.5)
    end = (d * math.cos(heading), d * math.sin(heading), 20.0)
    traj = build_trajectory((0.0, 0.0, 0.0), [Stop("u", end, 2.0)], 20.0, profile)
    t, pos, vel, acc = traj.sample(traj.duration_s / 4000)
    speed = np.linalg.norm(vel, axis=1)
    accel = np.linalg.norm(acc, axis=1)
    horizontal = np.abs(pos[:, 2] - 20.0) < 1e-9  # at altitude: the cruise legs and rests
    assert np.all(speed[horizontal] <= v * (1 + REL))
    assert np.all(accel[horizontal] <= a * (1 + REL))
    assert np.all(
        np.abs(vel[:, 2]) <= max(profile.climb_speed_m_s, profile.descent_speed_m_s) * (1 + REL)
    )
    assert np.all(np.abs(acc[:, 2]) <= profile.vertical_accel_m_s2 * (1 + REL))
    dt = np.diff(t)
    ok = dt > 1e-9
    jerk = np.linalg.norm(np.diff(acc, axis=0), axis=1)[ok] / dt[ok]
    assert np.all(jerk <= max(j, profile.vertical_jerk_m_s3) * (1 + REL) + 1e-9 / dt[ok])
    for leg in traj.legs:  # every leg starts and ends at rest
        for ts in (leg.start_s, leg.end_s):
            _, v_, a_ = traj.state_at(ts)
            # ruckig's float residue scales with the largest limit in play (a vertical
            # leg's is the vertical one): d = 1229 m, a = 0.375 left 3.9e-10 m/s^2
            scale = max(a, profile.vertical_accel_m_s2, 1.0)
            assert np.linalg.norm(v_) <= 1e-9 * v and np.linalg.norm(a_) <= 1e-9 * scale
        assert leg.end_s - leg.start_s >= leg.distance_m / v * (1 - 1e-12)


def test_state_at_matches_ruckig_and_sample_matches_state_at() -> None:
    p = PROFILES["px4"]
    traj = build_trajectory((0.0, 0.0, 0.0), [Stop("u", (300.0, 400.0, 40.0), 3.0)], 40.0, p)
    leg = traj.legs[1]
    seg = ruckig_segment(leg.distance_m, p.max_speed_m_s, p.max_accel_m_s2, p.max_jerk_m_s3)
    unit = np.array([0.6, 0.8, 0.0])
    for tau in np.linspace(0.0, seg.duration, 37):
        s, sv, sa = (x[0] for x in seg.at_time(tau))
        pos, vel, acc = traj.state_at(leg.start_s + tau)
        np.testing.assert_allclose(pos, np.array([0, 0, 40.0]) + unit * s, atol=1e-9)
        np.testing.assert_allclose(vel, unit * sv, atol=1e-9)
        np.testing.assert_allclose(acc, unit * sa, atol=1e-9)
    t, pos, vel, acc = traj.sample(0.05)
    assert t[0] == 0.0 and t[-1] == traj.duration_s and np.all(np.diff(t) > 0)
    for i in range(0, len(t), 97):
        for got, want in zip((pos[i], vel[i], acc[i]), traj.state_at(t[i]), strict=True):
            np.testing.assert_allclose(got, want, atol=1e-12)
    np.testing.assert_array_equal(traj.state_at(-5.0)[0], [0.0, 0.0, 0.0])
    np.testing.assert_allclose(traj.state_at(1e9)[0], [0.0, 0.0, 0.0], atol=1e-9)


def test_build_trajectory_is_deterministic_and_handles_no_stops() -> None:
    p = PROFILES["arducopter"]
    stops = [Stop("a", (50.0, 60.0, 30.0), 1.0)]
    one = build_trajectory((0, 0, 0), stops, 30.0, p)
    two = build_trajectory((0, 0, 0), stops, 30.0, p)
    assert one.legs == two.legs and one.hovers == two.hovers and one.duration_s == two.duration_s
    empty = build_trajectory((0, 0, 0), [], 30.0, p)
    assert [x.kind for x in empty.legs] == ["climb", "cruise", "descent", "descent"]
    assert empty.legs[1].distance_m == 0.0
    assert empty.duration_s == pytest.approx(
        p.takeoff_overhead_s + leg_duration_s((0, 0, 30), p) + _landing_s(30.0, p)
    )


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"stops": [Stop("a", (0, 0, 9), 1), Stop("a", (1, 0, 9), 1)]}, "duplicate stop id"),
        ({"end": "hover"}, "end must be"),
        ({"altitude_m": -1.0}, "altitude_m must be"),
        ({"start_enu_m": (0.0, 0.0)}, "start_enu_m must be"),
    ],
)
def test_build_trajectory_rejects_bad_input(kwargs: dict, match: str) -> None:
    args: dict = {
        "start_enu_m": (0.0, 0.0, 0.0),
        "stops": [],
        "altitude_m": 10.0,
        "profile": PROFILES["px4"],
    }
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        build_trajectory(**args)


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (("start", (0, 0, 0), 1.0), "reserved"),
        (("", (0, 0, 0), 1.0), "id must be"),
        (("a", (0, 0), 1.0), "pos_enu_m must be"),
        (("a", (0, 0, 0), -1.0), "hover_s must be"),
    ],
)
def test_stop_validation(args: tuple, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        Stop(*args)


def test_arducopter_rtl_returns_at_wpnav_speed_whatever_c_u() -> None:
    # RTL_SPEED 0 means WPNAV_SPEED (10 m/s): a mission flown at 6 m/s returns at 10
    p = profile_with(PROFILES["arducopter"], max_speed_m_s=6.0)
    traj = build_trajectory((0, 0, 0), [Stop("a", (0.0, 200.0, 50.0), 1.0)], 50.0, p)
    out, back = (lg for lg in traj.legs if lg.kind == "cruise")
    assert out.end_s - out.start_s == pytest.approx(leg_duration_s((0.0, 200.0, 0.0), p))
    fast = profile_with(p, max_speed_m_s=10.0)
    assert back.end_s - back.start_s == pytest.approx(leg_duration_s((0.0, -200.0, 0.0), fast))
