"""Flight, start, waiting and total times, and satisfaction (eqs. (1)-(3), (11)-(12))."""

from __future__ import annotations

import numpy as np
import pytest

from planner.scenario import Scenario, Uav, User
from planner.timing import Problem, build_problem, satisfied_count, skip_unsatisfiable, timeline


def _line_problem() -> Problem:
    # start, u0 at 100 m, u1 at 300 m on a line at altitude H; c_U = 50 m/s
    users = (
        User("u0", "ground", (100.0, 0.0, 0.0), 47.163943, 10.0),
        User("u1", "ground", (300.0, 0.0, 0.0), 47.163943, 7.0),
    )
    return build_problem(Scenario(users=users), "paper")


def test_ruckig_timing_hand_computed_for_arducopter() -> None:
    """Long legs take d/v + v/a + a/j; the first leg adds take-off overhead and the climb."""
    users = (User("u0", "ground", (100.0, 0.0, 0.0), 10.0, 100.0),)
    p = build_problem(Scenario(users=users, uav=Uav(speed_m_s=10.0, profile="arducopter")))
    assert p.timing == "ruckig"
    leg = 100 / 10 + 10 / 2.5 + 2.5 / 1.0 + 0.83  # 16.5 s + 0.83 s waypoint overhead
    climb = 100 / 2.5 + 2.5 / 1.0 + 1.0 / 5.0  # 42.7 s at 2.5 m/s, 1 m/s^2, 5 m/s^3
    assert p.travel_s[0, 1] == pytest.approx(3.63 + climb + leg)
    assert p.travel_s[1, 0] == pytest.approx(leg)


def test_paper_flight_time_is_distance_over_speed() -> None:
    p = _line_problem()
    assert p.travel_s[0, 1] == pytest.approx(2.0)  # 100 m / 50 m/s, start taken at H
    assert p.travel_s[1, 2] == pytest.approx(4.0)
    assert p.travel_s[0, 2] == pytest.approx(6.0)
    assert np.allclose(p.travel_s, p.travel_s.T)
    assert p.service_s == pytest.approx([2.0, 2.0], rel=1e-6)  # A / c = 47.16 / 23.58


def test_timeline_start_waiting_total_times() -> None:
    p = _line_problem()
    v0, v1 = timeline(p, [0, 1])
    # (2): first user starts at 0; (3): t^W = t^F + t^S; (11): t = t^T + t^W
    assert (v0.depart_s, v0.arrive_s, v0.done_s) == pytest.approx((0.0, 2.0, 4.0), rel=1e-6)
    assert (v1.depart_s, v1.arrive_s, v1.done_s) == pytest.approx((4.0, 8.0, 10.0), rel=1e-6)
    assert v0.satisfied and not v1.satisfied  # (12): 10 s > T = 7 s
    assert satisfied_count(p, [0, 1]) == 1
    # the other way round: u1 done at 6 + 2 = 8 > 7, then u0 at 8 + 4 + 2 = 14 > 10
    assert satisfied_count(p, [1, 0]) == 0


def test_skip_unsatisfiable_does_not_fly_to_late_users() -> None:
    p = _line_problem()
    assert skip_unsatisfiable(p, [0, 1]) == (0,)
    assert skip_unsatisfiable(p, [1, 0]) == (0,)  # u1 alone ends at 8 s > 7 s


def test_problem_rejects_bad_shapes() -> None:
    with pytest.raises(ValueError, match="travel_s"):
        Problem(("a",), np.zeros((3, 3)), np.ones(1), np.ones(1))
    with pytest.raises(ValueError, match="non-negative"):
        Problem(("a",), -np.ones((2, 2)), np.ones(1), np.ones(1))


def test_commanded_holds_by_hand() -> None:
    from planner.timing import commanded_holds

    service = np.array([0.0, 0.2, 1.0, 1.0 + 1e-12, 2.39, 4.0001])
    assert commanded_holds(service, "ardupilot").tolist() == [1, 1, 1, 1, 3, 5]
    assert commanded_holds(service, "px4").tolist() == service.tolist()
    with pytest.raises(ValueError, match="unknown autopilot 'inav'"):
        commanded_holds(service, "inav")
