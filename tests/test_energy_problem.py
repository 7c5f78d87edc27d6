"""The energy terms of `Problem`: validation, an order's energy, energy-aware skipping."""

import math

import numpy as np
import pytest

from planner.timing import Problem, order_energy_wh, skip_unsatisfiable, within_energy


def _problem(budget: float) -> Problem:
    # Two users 10 s away; hand-set energies: reaching user 0 costs 3 Wh, user 1 4 Wh,
    # 0 -> 1 costs 2 Wh, ending from user 0 costs 1 Wh, from user 1 5 Wh.
    travel = np.array([[0, 10, 10], [10, 0, 10], [10, 10, 0]], float)
    energy = np.array([[0.5, 3, 4], [1, 0, 2], [5, 2, 0]], float)
    return Problem(("a", "b"), travel, np.array([1.0, 1.0]), np.array([100.0, 100.0]),
                   energy_wh=energy, energy_budget_wh=budget)


def test_order_energy_is_the_sum_of_legs_and_the_ending() -> None:
    p = _problem(math.inf)
    assert order_energy_wh(p, ()) == 0.5
    assert order_energy_wh(p, (0,)) == 3 + 1
    assert order_energy_wh(p, (0, 1)) == 3 + 2 + 5
    assert order_energy_wh(p, (1, 0)) == 4 + 2 + 1


def test_skipping_keeps_the_order_within_the_budget() -> None:
    # Budget 7: (0, 1) needs 10 Wh, so user 1 is skipped.
    p = _problem(7.0)
    assert skip_unsatisfiable(p, (0, 1)) == (0,)
    assert within_energy(p, (1, 0)) and not within_energy(p, (0, 1))
    # (1, 0) needs 7 Wh in all, but after user 1 the UAV could not end the mission from
    # there (4 + 5 > 7): every prefix must be able to go home, so user 1 is skipped.
    assert skip_unsatisfiable(p, (1, 0)) == (0,)
    assert skip_unsatisfiable(_problem(9.0), (1, 0)) == (1, 0)
    # No budget: nothing is skipped for energy.
    assert skip_unsatisfiable(_problem(math.inf), (0, 1)) == (0, 1)


@pytest.mark.parametrize("bad", [np.full((3, 3), -1.0), np.full((3, 3), np.nan), np.ones((2, 2))])
def test_bad_energy_matrices_are_refused(bad: np.ndarray) -> None:
    with pytest.raises(ValueError, match="energy_wh"):
        Problem(("a", "b"), np.zeros((3, 3)), np.ones(2), np.ones(2), energy_wh=bad)
