"""The battery in planning (issue 22): the budget, the summary's energy, who is left out."""

from __future__ import annotations

import copy
import dataclasses
import json
from pathlib import Path
from typing import Any

import pytest
import yaml

from planner.cli.plan import main
from planner.energy import ENERGY_ALLOWANCE
from planner.errors import ScenarioError
from planner.pipeline import PlannedMission, plan, summary_dict
from planner.scenario import load_scenario, scenario_from_dict
from planner.timing import order_energy_wh, skip_unsatisfiable, timeline

REPO = Path(__file__).resolve().parents[1]
EXAMPLE = yaml.safe_load((REPO / "missions" / "example.yaml").read_text())


def _doc(capacity_mah: float | None, **uav: Any) -> dict[str, Any]:
    doc = copy.deepcopy(EXAMPLE)
    doc["planner"]["algorithm"] = "exact"
    doc["uav"].update(uav)
    if capacity_mah is not None:
        doc["battery"] = {"capacity_mah": capacity_mah, "voltage_v": 12.6, "reserve_pct": 20}
    return doc


def _plan(doc: dict[str, Any]) -> PlannedMission:
    return plan(scenario_from_dict(doc, "example-battery.yaml"))


@pytest.fixture(scope="module")
def roomy() -> PlannedMission:
    return _plan(_doc(3000))


@pytest.fixture(scope="module")
def tight() -> PlannedMission:
    return _plan(_doc(1800))


def test_summary_energy_follows_the_timeline(roomy: PlannedMission) -> None:
    energy = summary_dict(roomy)["energy"]
    legs = energy["per_leg"]
    assert energy["mission_wh"] == pytest.approx(sum(x["wh"] for x in legs))
    assert energy["mission_mah"] == pytest.approx(energy["mission_wh"] / 12.6 * 1000)
    # 3000 mAh at 12.6 V = 37.8 Wh
    assert energy["battery_left_pct"] == pytest.approx(100 * (1 - energy["mission_wh"] / 37.8))
    assert energy["reserve_pct"] == 20
    assert all(x["mah"] == pytest.approx(x["wh"] / 12.6 * 1000) for x in legs)
    # take-off, then per user its leg (to the arrival) and hover (to the completion), RTL,
    # landing; from 0 to the disarm, back to back
    kinds = [x["kind"] for x in legs]
    assert kinds == ["takeoff"] + ["leg", "hover"] * len(roomy.visits) + ["rtl", "land"]
    for k, v in enumerate(roomy.visits):
        leg, hover = legs[1 + 2 * k], legs[2 + 2 * k]
        assert leg["label"].endswith(f"-> {v.id}") and hover["label"] == f"hover at {v.id}"
        # the first leg of the timeline (eq. (2)) holds the take-off: split off before it
        start = legs[0]["end_s"] if k == 0 else v.depart_s
        assert leg["start_s"] == pytest.approx(start, abs=1e-6)
        assert leg["end_s"] == pytest.approx(v.arrive_s, abs=1e-6)
        assert hover["end_s"] == pytest.approx(v.done_s, abs=1e-6)
    assert legs[0]["start_s"] == 0.0
    assert legs[-1]["end_s"] == pytest.approx(roomy.trajectory.duration_s)  # type: ignore[union-attr]
    # the plan's matrix and the flown trajectory's integration agree
    assert order_energy_wh(roomy.problem, roomy.solution.order) == pytest.approx(
        energy["mission_wh"], rel=1e-5)
    assert energy["left_out_for_energy"] == []
    json.dumps(energy, allow_nan=False)


def _insertions(order: tuple[int, ...], u: int) -> list[tuple[int, ...]]:
    return [(*order[:k], u, *order[k:]) for k in range(len(order) + 1)]


def test_a_binding_battery_leaves_users_out_and_names_them(
        roomy: PlannedMission, tight: PlannedMission) -> None:
    # what the solvers saw: the predicted energies with their allowance (calm: no margins
    # on the travel times)
    pb = dataclasses.replace(tight.problem,
                             energy_wh=tight.problem.energy_wh * (1 + ENERGY_ALLOWANCE))
    order = tight.solution.order
    assert pb.energy_bound and len(order) < len(roomy.solution.order)
    assert order_energy_wh(pb, order) <= pb.energy_budget_wh
    assert skip_unsatisfiable(pb, order) == order
    left = set(tight.left_out_for_energy)
    assert left, "the 1800 mAh battery binds on the example"
    # brute force, independently of the pipeline's O(U) insertion test: a user is left
    # out for energy when some insertion keeps everyone in time, and none fits the battery
    for u in range(pb.n_users):
        if u in order:
            continue
        in_time = [o for o in _insertions(order, u) if all(v.satisfied for v in timeline(pb, o))]
        fits = [o for o in in_time if skip_unsatisfiable(pb, o) == o]
        assert (pb.ids[u] in left) == (bool(in_time) and not fits), pb.ids[u]
    assert summary_dict(tight)["energy"]["left_out_for_energy"] == list(
        tight.left_out_for_energy)
    # the mean prediction lands above the reserve by at least the allowance
    energy = summary_dict(tight)["energy"]
    assert energy["battery_left_pct"] >= 20.0 + ENERGY_ALLOWANCE * 100 * (
        energy["mission_wh"] / energy["battery_wh"]) - 1e-9


def test_a_battery_too_small_to_take_off_and_land_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match=r"battery: the take-off and the end of the "
                       r"mission alone need 8\.\d\d Wh"):
        _plan(_doc(600))
    path = tmp_path / "small.yaml"
    path.write_text(yaml.safe_dump(_doc(600)))
    out = tmp_path / "out" / "m.plan"
    out.parent.mkdir()
    assert main([str(path), "-o", str(out), "-q"]) == 2
    assert list(out.parent.iterdir()) == []


def test_without_a_battery_the_energy_is_reported_not_checked() -> None:
    result = _plan(_doc(None))
    energy = summary_dict(result)["energy"]
    assert not result.problem.energy_bound
    assert energy["mission_wh"] > 0 and energy["mission_mah"] is None
    assert energy["battery_left_pct"] is None and energy["left_out_for_energy"] == []


def test_power_overrides_from_users_yaml() -> None:
    # 100 W more of induced power: every second of the mission costs 100 W more hovering
    base = _plan(_doc(None))
    more = _plan(_doc(None, power={"induced_w": 132.3}))
    assert more.profile.power is not None and more.profile.power.hover_w == pytest.approx(454.3)
    hover = [x for x in summary_dict(base)["energy"]["per_leg"] if x["kind"] == "hover"]
    hover2 = [x for x in summary_dict(more)["energy"]["per_leg"] if x["kind"] == "hover"]
    for a, b in zip(hover, hover2, strict=True):
        assert b["wh"] - a["wh"] == pytest.approx(100 * (a["end_s"] - a["start_s"]) / 3600,
                                                  rel=1e-6)


def test_a_battery_needs_a_power_model() -> None:
    doc = _doc(3000, profile="paper", speed_m_s=10)
    with pytest.raises(ScenarioError, match="battery: the paper profile has no power model"):
        _plan(doc)


def test_cli_prints_the_energy(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "b.yaml"
    path.write_text(yaml.safe_dump(_doc(1800)))
    assert main([str(path), "-o", str(tmp_path / "m.plan")]) == 0
    out = capsys.readouterr().out
    assert "% left at landing (reserve 20 %)" in out
    assert "left out for energy" in out
    assert all(len(x) <= 80 for x in out.splitlines() if not x.startswith("wrote "))
    summary = json.loads((tmp_path / "m.summary.json").read_text())
    assert set(summary["energy"]) >= {"mission_wh", "mission_mah", "battery_left_pct",
                                      "reserve_pct", "per_leg", "left_out_for_energy"}


def test_a_summary_gives_back_its_profile_and_battery(roomy: PlannedMission) -> None:
    # validate-mission rebuilds the flyable mission from the summary alone: the power
    # model comes back from its JSON, and the battery from the energy block
    from planner.flight.validate import _summary_battery
    from planner.profiles import VehicleProfile

    summary = json.loads(json.dumps(summary_dict(roomy)))
    assert VehicleProfile(**summary["profile"]) == roomy.profile
    assert _summary_battery(summary) == roomy.scenario.battery
    assert _summary_battery({"energy": None}) is None


def test_in_wind_the_promise_keeps_the_energy_allowance() -> None:
    # the wind's travel-time margins and the energy allowance together: the order the
    # solvers promise fits the battery with 3 % to spare (without the allowance this
    # plan promised 5 users and SITL landed it at 19.4 % against a 20 % reserve)
    result = plan(load_scenario(REPO / "tests" / "data" / "energy_tight_wind.yaml"))
    pb = result.problem
    assert pb.energy_bound and result.left_out_for_energy
    used = order_energy_wh(pb, result.solution.order)
    assert used * (1 + ENERGY_ALLOWANCE) <= pb.energy_budget_wh + 1e-9
