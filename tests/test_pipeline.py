"""The pure pipeline: scenario -> problem -> order -> trajectory -> mission."""

from __future__ import annotations

from pathlib import Path

import pytest

from planner.pipeline import mission_plan, plan
from planner.scenario import load_scenario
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
