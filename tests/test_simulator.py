"""planner.flown.simulator.fly_until_disarm: what the progress bar is told of a flight,
on a real LinkState advanced by a thread as the telemetry reader advances it."""

from __future__ import annotations

import threading
import time

import pytest

from planner.flown.simulator import LinkState, SitlError, flight_phase, fly_until_disarm


def test_the_phase_says_when_the_flight_runs_past_the_plan() -> None:
    assert flight_phase(0.0, 200.0) == "flying"
    assert flight_phase(200.4, 200.0) == "flying"  # within a second: on time
    assert flight_phase(200.9, 200.0) == "flying"  # never "0 s past"
    assert flight_phase(201.0, 200.0) == "flying, 1 s past the plan's end"
    assert flight_phase(203.0, 200.0) == "flying, 3 s past the plan's end"
    assert flight_phase(260.2, 200.0) == "flying, 60 s past the plan's end"


def test_a_late_flight_is_followed_to_the_disarm_and_said_to_be_late() -> None:
    state = LinkState()
    seen: list[tuple[str, float, float]] = []

    def autopilot() -> None:  # 14 s of boot clock in 0.7 s, then the disarm
        for k in range(1, 15):
            time.sleep(0.05)
            state.boot_s = float(k)
        time.sleep(0.15)
        state.landed_after_flight = True

    thread = threading.Thread(target=autopilot)
    thread.start()
    flown = fly_until_disarm(state, expected_s=10.0, wall_s_per_sim_s=1.0,
                             progress=lambda *a: seen.append(a))
    thread.join()
    assert flown == 14.0
    phases = [p for p, _, _ in seen]
    assert phases[0] == "flying" and phases[-1] == "flying, 4 s past the plan's end"
    assert all(total == 10.0 for _, _, total in seen)
    assert [d for _, d, _ in seen] == sorted(d for _, d, _ in seen)


def test_a_flight_that_does_not_end_is_given_up() -> None:
    state = LinkState()

    def autopilot() -> None:  # the clock runs past twice the plan + 2 min, no disarm
        time.sleep(0.2)
        state.boot_s = 2 * 10.0 + 120.0 + 1.0

    thread = threading.Thread(target=autopilot)
    thread.start()
    with pytest.raises(SitlError, match="did not end in a disarm within 140 s"):
        fly_until_disarm(state, expected_s=10.0, wall_s_per_sim_s=1.0)
    thread.join()
