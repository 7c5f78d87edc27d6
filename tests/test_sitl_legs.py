"""bench/sitl_legs.py: a leg's start and the vehicle's state when its hold ends, from a
position-controller log made by hand."""

from __future__ import annotations

from types import ModuleType

import numpy as np
import pytest
from scripts import load_script


def _bench() -> ModuleType:
    return load_script("bench/sitl_legs.py", "sitl_legs")


def _log() -> np.ndarray:
    """10 Hz: the target goes 20 m east at 4 m/s from t 10.5 s, and back from 21.5 s; the
    vehicle is on the target but for 20-21.5 s, 0.3 m beyond it moving back at 0.1 m/s."""
    t = np.round(np.arange(9.0, 32.0, 0.1), 6)
    east = np.where(t < 21.5, np.clip(4.0 * (t - 10.5), 0.0, 20.0),
                    np.clip(20.0 - 4.0 * (t - 21.5), 0.0, 20.0))
    pos = np.where((t >= 20.0) & (t < 21.5), 20.3, east)
    vel = np.where((t >= 20.0) & (t < 21.5), -0.1, 0.0)
    zero = np.zeros_like(t)
    return np.column_stack([t, zero, east, zero, pos, zero, vel])


def test_a_leg_is_timed_from_the_completion_to_the_target_one_metre_along() -> None:
    report = {"users": [
        {"id": "a", "seq": 3, "hold_s": 1, "planned_done_s": 10.0},
        {"id": "b", "seq": 4, "hold_s": 2, "planned_done_s": 20.0},
        {"id": "c", "seq": 5, "hold_s": 1, "planned_done_s": 30.0}]}
    rows = _bench().legs(report, {3: 10.0, 4: 21.0, 5: 30.5}, _log())
    assert [r["leg"] for r in rows] == ["a->b", "b->c"]
    ab, bc = rows
    # 1 m at 4 m/s after 10.5 s: 10.75 s, 0.75 s after a's completion
    assert ab["start_s"] == pytest.approx(0.75, abs=1e-9)
    assert ab["length_m"] == pytest.approx(20.0)
    assert np.isnan(ab["cos"])  # no leg before it in the log
    assert ab["flown_minus_planned_s"] == pytest.approx(1.0)
    # back west: a reversal; 0.3 m beyond the start is 0.3 m behind it along the new
    # leg, moving back at 0.1 m/s is 0.1 m/s along it
    assert bc["cos"] == pytest.approx(-1.0)
    assert bc["hold_before_s"] == 2.0
    assert bc["offset_m"] == pytest.approx(-0.3)
    assert bc["speed_m_s"] == pytest.approx(0.1)
    assert bc["x"] == pytest.approx(-0.2)
    assert bc["start_s"] == pytest.approx(0.75, abs=1e-9)
    assert bc["flown_minus_planned_s"] == pytest.approx(-0.5)


def test_the_summary_splits_turning_back_from_going_on() -> None:
    rows = [{"hold_before_s": 1.0, "cos": -0.9, "start_s": 2.5, "flown_minus_planned_s": 0.3},
            {"hold_before_s": 1.0, "cos": -0.5, "start_s": 2.3, "flown_minus_planned_s": 0.1},
            {"hold_before_s": 1.0, "cos": 0.8, "start_s": 2.0, "flown_minus_planned_s": 0.0},
            {"hold_before_s": 8.0, "cos": 0.9, "start_s": 2.2, "flown_minus_planned_s": 0.6},
            {"hold_before_s": 8.0, "cos": float("nan"), "start_s": 9.0,
             "flown_minus_planned_s": 9.0}]
    text = _bench().summary(rows)
    assert "| 1 s | 2, 2.40 s, +0.20 s | 1, 2.00 s, +0.00 s |" in text
    assert "| 8 s | - | 1, 2.20 s, +0.60 s |" in text
