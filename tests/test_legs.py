"""planner.legs: each leg of a trajectory named as a person would, never "start -> start"."""

from __future__ import annotations

import pytest

from planner.legs import leg_label, leg_labels
from planner.motion import Stop, build_trajectory
from planner.profiles import PROFILES

STOPS = [Stop("cafe", (100.0, 0.0, 50.0), 3.0), Stop("pits", (100.0, 100.0, 50.0), 2.0)]


def test_rtl_mission_from_take_off_to_landing() -> None:
    # ArduCopter: RTL at no less than 15 m, LAND_ALT_LOW 10 m above the ground
    traj = build_trajectory((0.0, 0.0, 0.0), STOPS, 50.0, PROFILES["arducopter"])
    assert leg_labels(traj.legs, 0.0) == (
        "take-off climb", "leg start -> cafe", "leg cafe -> pits", "return home",
        "descent to 10 m", "landing")


def test_rtl_climb_when_the_last_user_is_below_the_rtl_altitude() -> None:
    low = [Stop("cafe", (100.0, 0.0, 20.0), 3.0), Stop("kiosk", (50.0, 50.0, 5.0), 1.0)]
    traj = build_trajectory((0.0, 0.0, 0.0), low, 20.0, PROFILES["arducopter"])
    assert [lg.kind for lg in traj.legs][:4] == ["climb", "cruise", "cruise", "climb"]
    assert leg_labels(traj.legs, 0.0) == (
        "take-off climb", "leg start -> cafe", "leg cafe -> kiosk", "RTL climb",
        "return home", "descent to 10 m", "landing")


def test_land_at_the_last_user_and_a_start_above_sea_level() -> None:
    # the ground is the start's height: a start at 584 m still descends "to 10 m"
    start = (0.0, 0.0, 584.0)
    stops = [Stop(s.id, (s.pos_enu_m[0], s.pos_enu_m[1], 634.0), s.hover_s) for s in STOPS]
    traj = build_trajectory(start, stops, 634.0, PROFILES["arducopter"], end="land")
    assert leg_labels(traj.legs, 584.0) == (
        "take-off climb", "leg start -> cafe", "leg cafe -> pits", "descent to 10 m",
        "landing")


def test_no_two_legs_of_a_mission_share_a_name() -> None:
    traj = build_trajectory((0.0, 0.0, 0.0), STOPS, 50.0, PROFILES["arducopter"])
    labels = leg_labels(traj.legs, 0.0)
    assert len(set(labels)) == len(labels)
    assert not any("start -> start" in x for x in labels)


def test_one_leg() -> None:
    assert leg_label("climb", "start", "start", after_cruise=False, end_height_m=30.0) \
        == "take-off climb"
    assert leg_label("cruise", "a", "start", after_cruise=True, end_height_m=30.0) \
        == "return home"
    assert leg_label("descent", "b", "b", after_cruise=True, end_height_m=12.25) \
        == "descent to 12.2 m"
    assert leg_label("descent", "b", "b", after_cruise=True, end_height_m=0.0) == "landing"
    with pytest.raises(ValueError, match="unknown leg kind 'hover'"):
        leg_label("hover", "a", "a", after_cruise=False, end_height_m=0.0)
