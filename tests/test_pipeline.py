"""The pure pipeline: scenario -> problem -> order -> trajectory -> mission."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from planner.errors import PlannerError
from planner.pipeline import mission_plan, plan, summary_dict
from planner.scenario import Scenario, load_scenario
from planner.timing import timeline

EXAMPLE = Path(__file__).resolve().parents[1] / "missions" / "example.yaml"


def test_trajectory_arrivals_equal_the_timeline() -> None:
    result = plan(load_scenario(EXAMPLE))
    assert result.trajectory is not None
    for v in result.visits:
        assert result.trajectory.arrive_s(v.id) == pytest.approx(v.arrive_s, abs=1e-6)
    # the hover at each user lasts exactly its service time
    hovers = {h.id: h for h in result.trajectory.hovers}
    for v in result.visits:
        assert hovers[v.id].end_s - hovers[v.id].start_s == pytest.approx(v.done_s - v.arrive_s)


def test_paper_order_is_checked_under_real_flight_times() -> None:
    result = plan(load_scenario(EXAMPLE))
    order, flown = result.paper_order_check
    assert flown == sum(v.satisfied for v in timeline(result.problem, order))
    assert result.satisfied >= flown  # planning on the real times never does worse here


def test_mission_items_follow_the_order() -> None:
    result = plan(load_scenario(EXAMPLE))
    mission = mission_plan(result)
    wps = [it for it in mission.items if it.command == 16]
    assert len(wps) == len(result.visits)
    for it, v in zip(wps, result.visits, strict=True):
        assert it.params[0] == pytest.approx(result.problem.service_s[v.index])
        assert it.z == pytest.approx(result.scenario.uav.altitude_m)


def test_ardupilot_holds_are_whole_seconds_and_the_plan_uses_them() -> None:
    # ArduPilot stores param1 as whole seconds: the planner commands the service time
    # rounded up (at least 1 s) and plans with it; PX4 keeps the exact time
    ardu = plan(load_scenario(EXAMPLE))
    assert ardu.autopilot == "ardupilot"
    for i in range(len(ardu.data_s)):
        hold = float(ardu.problem.service_s[i])
        assert hold == int(hold) >= 1 and 0.0 <= hold - ardu.data_s[i] < 1.0
    # the example's served users need 2.39 / 1.60 / 4.59 / 4.64 s: holds 3 / 2 / 5 / 5
    assert [float(ardu.problem.service_s[v.index]) for v in ardu.visits] == [3, 2, 5, 5]
    for v in ardu.visits:
        assert v.done_s == pytest.approx(v.arrive_s + float(ardu.problem.service_s[v.index]))
    px4 = plan(load_scenario(EXAMPLE), autopilot="px4")
    assert list(px4.problem.service_s) == list(px4.data_s) == list(ardu.data_s)
    wps = [it for it in mission_plan(ardu).items if it.command == 16]
    assert [it.params[0] for it in wps] == [3, 2, 5, 5]


def test_px4_holds_carry_the_braking_lead_and_the_acceptance_radius() -> None:
    # PX4 starts a hold on entering the acceptance radius, still braking: with the px4
    # profile each waypoint is written with NAV_ACC_RAD (2 m) as param2 and its service
    # time plus the profile's 3.0 s lead as param1; the timeline counts the service alone
    sc = load_scenario(EXAMPLE)
    sc = dataclasses.replace(sc, uav=dataclasses.replace(sc.uav, profile="px4"))
    px4 = plan(sc, autopilot="px4")
    wps = [it for it in mission_plan(px4, "px4").items if it.command == 16]
    assert len(wps) == len(px4.visits) >= 4
    for it, v in zip(wps, px4.visits, strict=True):
        data = float(px4.data_s[v.index])
        assert it.params[0] == pytest.approx(data + 3.0, abs=1e-12)
        assert it.params[1] == 2.0
        assert v.done_s == pytest.approx(v.arrive_s + data)
    # the same lead on ArduPilot's whole-second holds: ceil(hold + 3.0)
    ardu_px4 = plan(sc)
    wps = [it for it in mission_plan(ardu_px4, "ardupilot").items if it.command == 16]
    assert [it.params[0] for it in wps] == [
        math.ceil(float(ardu_px4.problem.service_s[v.index]) + 3.0) for v in ardu_px4.visits]
    # the arducopter profile leaves the radius to the vehicle (0) and adds no lead
    ardu = [it for it in mission_plan(plan(load_scenario(EXAMPLE), autopilot="px4"),
                                      "px4").items if it.command == 16]
    assert [it.params[1] for it in ardu] == [0.0] * 4
    assert [it.params[0] for it in ardu] == pytest.approx([2.39465, 1.59644, 4.58727,
                                                           4.63893], abs=1e-5)


def test_c_u_beyond_the_profile_and_airframe_is_a_warning(tmp_path: Path) -> None:
    fast = tmp_path / "fast.yaml"
    fast.write_text(EXAMPLE.read_text().replace("speed_m_s: 10 ", "speed_m_s: 50 "))
    result = plan(load_scenario(fast))
    assert len(result.warnings) == 2
    assert "above the arducopter profile's cruise speed (10 m/s)" in result.warnings[0]
    assert "beyond the quad_x airframe's envelope (it holds 10.3 m/s" in result.warnings[1]
    assert plan(load_scenario(EXAMPLE)).warnings == ()


@pytest.mark.parametrize(("speed", "capped"), [(8.0, False), (12.0, False), (12.5, True)])
def test_px4_warns_only_beyond_mpc_xy_vel_max(tmp_path: Path, speed: float,
                                              capped: bool) -> None:
    """PX4 flies a DO_CHANGE_SPEED above MPC_XY_CRUISE (5 m/s, the px4 profile's cruise)
    as commanded and caps it at MPC_XY_VEL_MAX, 12 m/s by default
    (FlightTaskAuto::_evaluateTriplets): the warning is about the cap, not the cruise."""
    import yaml

    doc = yaml.safe_load(EXAMPLE.read_text())
    doc["uav"] |= {"profile": "px4", "speed_m_s": speed}
    src = tmp_path / "px4.yaml"
    src.write_text(yaml.safe_dump(doc))
    warnings = [w for w in plan(load_scenario(src), autopilot="px4").warnings
                if "airframe" not in w]
    if capped:
        assert warnings == [f"c_U = {speed:g} m/s is above PX4's MPC_XY_VEL_MAX (12 m/s, its "
                            "default): PX4 caps the mission's DO_CHANGE_SPEED there, so every "
                            "leg would be flown slower than planned; plan with a "
                            "uav.speed_m_s of at most 12 (or raise MPC_XY_VEL_MAX on the "
                            "vehicle)"]
    else:
        assert warnings == []
    # the same scenario for ArduPilot: its cruise is the profile's 5 m/s, and no clamp
    ardu = plan(load_scenario(src), autopilot="ardupilot").warnings
    assert any("above the px4 profile's cruise speed (5 m/s)" in w for w in ardu)


@pytest.mark.parametrize(("profile", "autopilot", "warned"), [
    ("arducopter", "px4", True), ("px4", "ardupilot", True), ("px4", "px4", False),
    ("arducopter", "ardupilot", False), ("paper", "px4", False)])
def test_a_profile_of_another_autopilot_is_warned(tmp_path: Path, profile: str,
                                                  autopilot: str, warned: bool) -> None:
    """The profile times the plan as its own autopilot flies it (px4's legs are seconds
    longer, its margin 4.5 s against 1.5): a mission for the other autopilot says so."""
    import yaml

    doc = yaml.safe_load(EXAMPLE.read_text())
    doc["uav"] |= {"profile": profile, "speed_m_s": 8}
    src = tmp_path / "u.yaml"
    src.write_text(yaml.safe_dump(doc))
    said = [w for w in plan(load_scenario(src), autopilot=autopilot).warnings
            if "uav.profile" in w]
    own = {"px4": "px4", "ardupilot": "arducopter"}[autopilot]
    assert said == ([f"uav.profile is {profile} but the mission is for {autopilot} "
                     f"(--autopilot): its times, holds and promise margin are the {profile} "
                     f"profile's, not the autopilot's that flies it; set uav.profile: {own} "
                     f"in {src}"] if warned else [])


def _with_terms(limit_s: float | None, algorithm: str = "heuristic",
                **user_fields: object) -> Scenario:
    """The example with priorities 1..8 (and `user_fields` on every user) and a limit."""
    sc = load_scenario(EXAMPLE)
    users = tuple(dataclasses.replace(u, priority=float(k + 1), **user_fields)  # type: ignore[arg-type]
                  for k, u in enumerate(sc.users))
    return dataclasses.replace(sc, users=users, planner=dataclasses.replace(
        sc.planner, algorithm=algorithm, mission_time_limit_s=limit_s))


def test_mission_time_limit_and_priorities_end_to_end() -> None:
    free = plan(_with_terms(None))
    assert free.trajectory is not None
    limit = 0.6 * free.trajectory.duration_s
    result = plan(_with_terms(limit))
    traj, pb = result.trajectory, result.problem
    assert traj is not None and pb.end_s is not None and pb.priority is not None
    assert traj.duration_s <= limit  # landed by the limit
    assert result.satisfied < free.satisfied  # and the limit binds
    # the problem's ending from the last user is what the full trajectory flies
    last = result.visits[-1]
    assert traj.duration_s == pytest.approx(last.done_s + pb.end_s[last.index + 1], abs=1e-6)
    # the objective is the summed priority; the exact programme's optimum bounds it
    assert result.value == sum(pb.priority[v.index] for v in result.visits)
    assert result.optimum is not None and result.value <= result.optimum
    exact = plan(_with_terms(limit, "exact"))
    assert exact.value == exact.optimum == result.optimum
    summary = summary_dict(result)
    assert summary["served_value"] == result.value
    assert summary["mission_time_limit_s"] == limit
    assert [u["priority"] for u in summary["users"]] == [float(k) for k in range(1, 9)]
    assert all(t["wait_s"] == 0.0 for t in summary["timeline"])


def test_solvers_without_the_new_terms_are_refused_by_name() -> None:
    # asked for by name (plan-mission --algorithm); the scenario's own planner.algorithm
    # gives way to the heuristic with a warning (the test below)
    with pytest.raises(PlannerError, match=r"double-q does not take priorities.*use exact, "
                                           "heuristic, random"):
        plan(_with_terms(None, "double-q"), algorithm="double-q")


def test_available_from_is_refused_until_the_mission_commands_the_wait() -> None:
    with pytest.raises(PlannerError, match="available_from_s"):
        plan(_with_terms(None, available_from_s=5.0))


def test_priorities_plan_with_the_heuristic_unless_a_learner_is_asked_for() -> None:
    """The default solver (double-q) does not take priorities yet: a scenario with them
    is planned with the heuristic, said in a warning; asking for double-q by name is an
    error naming the solvers that do (issue 23)."""
    sc = load_scenario(EXAMPLE)
    first = dataclasses.replace(sc.users[0], priority=5.0)
    sc = dataclasses.replace(sc, users=(first, *sc.users[1:]))
    assert sc.planner.algorithm == "double-q"
    result = plan(sc)
    assert result.solution.algorithm == "heuristic"
    assert any("planned with the heuristic" in w for w in result.warnings)
    # the priority-5 user is served (the value counts it five times)
    assert 0 in result.solution.order
    with pytest.raises(PlannerError, match="double-q does not take priorities"):
        plan(sc, algorithm="double-q")


def test_promise_deadlines_keep_the_larger_margin() -> None:
    from planner.pipeline import promise_deadlines_s

    d = np.array([0.5, 40.0, 100.0, 1000.0])
    # max(1.5 s, 3 % of the finish) to spare: T - 1.5 while 3 % of it is under 1.5 s
    # (finish below 50 s), T / 1.03 above; never below 0
    np.testing.assert_allclose(promise_deadlines_s(d, 1.5, 3.0),
                               [0.0, 38.5, 100.0 / 1.03, 1000.0 / 1.03])
    np.testing.assert_allclose(promise_deadlines_s(d, 0.0, 0.0), d)


@pytest.mark.parametrize("spare_s", [0.5, 2.0])
def test_a_user_is_promised_only_with_the_margin_to_spare(spare_s: float) -> None:
    """One user, its endurance `spare_s` after the finish the timeline predicts: promised
    with 2.0 s to spare (a finish near 50 s: 3 % is about 1.5 s), not with 0.5 s (a
    promise the model's error could break: one was kept by 0.05 s and flown 1.35 s late),
    unless the scenario asks for no margin (0 and 0)."""
    sc = load_scenario(EXAMPLE)
    one = dataclasses.replace(sc, users=sc.users[:1], planner=dataclasses.replace(
        sc.planner, margin_s=0.0, margin_percent=0.0, algorithm="exact"))
    done = plan(one).visits[0].done_s
    user = dataclasses.replace(one.users[0], endurance_s=done + spare_s)
    bare = dataclasses.replace(one, users=(user,))
    kept = dataclasses.replace(bare, planner=dataclasses.replace(
        bare.planner, margin_s=1.5, margin_percent=3.0))
    assert plan(bare).satisfied == 1  # no margin asked: promised up to the deadline
    need = max(1.5, 0.03 * done)
    assert plan(kept).satisfied == (1 if spare_s >= need else 0)
    assert (spare_s >= need) == (spare_s == 2.0)  # the two cases are one of each


@pytest.mark.parametrize("profile", ["arducopter", "px4"])
def test_the_default_margin_is_the_vehicle_profiles(profile: str) -> None:
    """Without planner.margin_s a user is promised only with the profile's
    promise_margin_s to spare: 1.5 s on ArduCopter, 4.5 s on PX4 (its take-off alone
    varies by -1.3 to +3.4 s on SIH). A user 3 s early is promised on the first, not on
    the second, unless the scenario gives its own margin."""
    from planner.profiles import get_profile

    sc = load_scenario(EXAMPLE)
    one = dataclasses.replace(
        sc, users=sc.users[:1], uav=dataclasses.replace(sc.uav, profile=profile),
        planner=dataclasses.replace(sc.planner, margin_s=0.0, margin_percent=0.0,
                                    algorithm="exact"))
    done = plan(one).visits[0].done_s
    assert 0.03 * done < 3.0  # 3 % of the finish is below the 3 s spare: margin_s decides
    user = dataclasses.replace(one.users[0], endurance_s=done + 3.0)
    default = dataclasses.replace(one, users=(user,), planner=dataclasses.replace(
        one.planner, margin_s=None, margin_percent=3.0))
    result = plan(default)
    expected = {"arducopter": 1.5, "px4": 4.5}[profile]
    assert get_profile(profile).promise_margin_s == expected
    assert result.promise_margin == (expected, 3.0)
    assert result.satisfied == (1 if profile == "arducopter" else 0)
    assert summary_dict(result, "m.plan")["promise_margin"] == {"s": expected, "percent": 3.0}
    own = dataclasses.replace(default, planner=dataclasses.replace(default.planner,
                                                                  margin_s=1.5))
    assert plan(own).satisfied == 1  # the scenario's own margin wins over the profile's
    assert load_scenario(EXAMPLE).planner.margin_s is None  # the file leaves it to the profile
