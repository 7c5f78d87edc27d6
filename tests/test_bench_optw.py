"""bench/bench_optw.py reads the OPTW format (Cordeau / Righini-Salani) into our Problem."""

from __future__ import annotations

import itertools
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest
from scripts import load_script

from planner.solvers.solve import solve
from planner.timing import served_value, skip_unsatisfiable

# k v N t; a line; the depot (closing 100); customers i x y d S f a list... O C. Customer
# 2's visit-combination list has two entries; customer 3 has no profit (dropped).
INSTANCE = """\
1 1 4 1
0 0
0 0.0 0.0 0.0 0 0 0 0 100
1 3.0 4.0 1.0 5 1 1 1 0 50
2 6.0 8.0 2.0 3 1 2 1 2 20 30
3 0.0 10.0 1.0 0 1 1 1 0 100
4 -3.0 -4.0 1.0 2 1 1 1 0 10
"""


def _bench() -> ModuleType:
    return load_script("bench/bench_optw.py", "bench_optw")


@pytest.fixture
def instance(tmp_path: Path) -> Path:
    p = tmp_path / "tiny.txt"
    p.write_text(INSTANCE)
    return p


def test_reads_the_format_by_hand(instance: Path) -> None:
    pb = _bench().read_optw(instance)
    assert pb.ids == ("1", "2", "4")  # 3 has no profit
    assert pb.travel_s[0, 1] == pytest.approx(5.0)  # Euclidean, unrounded
    assert pb.travel_s[1, 2] == pytest.approx(5.0)
    assert pb.travel_s[2, 3] == 15.0
    assert pb.travel_s[1, 3] == 10.0
    # legs truncated to one decimal, as the literature computes them; or not
    odd = instance.read_text().replace("-3.0 -4.0", "-3.0 -4.1")
    instance.write_text(odd)
    assert _bench().read_optw(instance).travel_s[1, 3] == 10.0  # hypot(6, 8.1) = 10.08
    assert _bench().read_optw(instance, "exact").travel_s[1, 3] == pytest.approx(
        np.hypot(6, 8.1))
    assert list(pb.priority) == [5, 3, 2]
    assert list(pb.release_s) == [0, 20, 0]
    assert list(pb.deadline_s) == [51, 32, 11]  # service starts by C: done by C + d
    assert pb.mission_time_limit_s == 100.0
    assert list(pb.end_s) == pytest.approx([0, 5, 10, 5])  # back to the depot


def test_values_on_the_instance_by_hand(instance: Path) -> None:
    pb = _bench().read_optw(instance)
    # 4 (done 6), 1 (done 6 + 10 + 1 = 17), 2 (arrive 22, opens 20: done 24): all, 10
    assert served_value(pb, (2, 0, 1)) == 10.0
    best = max(served_value(pb, o) for k in range(1, 4)
               for o in itertools.permutations(range(3), k) if skip_unsatisfiable(pb, o) == o)
    assert best == 10.0
    assert served_value(pb, solve(pb, "exact").order) == best
    assert served_value(pb, solve(pb, "heuristic", episodes=50).order) == best


def test_main_prints_one_line_per_instance(instance: Path, tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    optima = tmp_path / "optima.txt"
    optima.write_text("# name value (source)\ntiny 10\n")
    _bench().main([str(instance), "--time-limit", "0.2", "--no-pyvrp",
                   "--optima", str(optima)])
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("tiny value=10 optimum=10 gap=0.00% time=")
    assert lines[1].startswith("mean value=10.00 gap=0.00% max gap=0.00%")


@pytest.mark.parametrize("text", ["", "1 1 3 1\n0 0\n0 0 0 0 0 0 0 0 100\n",
                                  "1 1 1 1\n0 0\n0 0 0 0 0 0 0 0 100\n2 1 1 1 1 1 1 1 0 9\n"])
def test_malformed_files_raise(tmp_path: Path, text: str) -> None:
    p = tmp_path / "bad.txt"
    p.write_text(text)
    with pytest.raises(ValueError, match=r"bad\.txt"):
        _bench().read_optw(p)


DATA = Path(__file__).parent / "data" / "optw8.txt"  # 8 customers, written for the tests


def _brute_force(pb) -> float:  # type: ignore[no-untyped-def]
    """The greatest value of any order, by trying every order whose prefixes all serve."""
    best = 0.0
    stack: list[tuple[int, ...]] = [()]
    while stack:
        order = stack.pop()
        best = max(best, served_value(pb, order))
        for j in range(pb.n_users):
            if j not in order:
                nxt = (*order, j)
                if skip_unsatisfiable(pb, nxt) == nxt:
                    stack.append(nxt)
    return best


def test_prove_finds_the_brute_force_optimum() -> None:
    from planner.solvers.windows import prove_window_order, window_bound

    pb = _bench().read_optw(DATA)
    args = (pb.travel_s, pb.service_s, pb.deadline_s, pb.release_s, pb.priority, pb.end_s,
            pb.mission_time_limit_s)
    best = _brute_force(pb)
    greedy = served_value(pb, solve(pb, "heuristic", episodes=1).order)
    assert greedy < best  # the instance is not one the construction solves
    order, proven, bound = prove_window_order(*args)
    assert proven and served_value(pb, order) == best
    assert skip_unsatisfiable(pb, order) == order
    assert bound >= best and bound == window_bound(*args)[2]
    # from a worse incumbent too, and the DP over sets agrees
    order, proven, _ = prove_window_order(*args, incumbent=solve(pb, "heuristic",
                                                                 episodes=1).order)
    assert proven and served_value(pb, order) == best
    assert served_value(pb, solve(pb, "exact").order) == best


@pytest.mark.parametrize("seed", range(60))
def test_prove_agrees_with_the_dp_over_sets(seed: int) -> None:
    """Random instances (release times, deadlines, a limit, priorities; legs asymmetric
    and off any grid for some): the branch and bound's value is the DP's, and its bound
    is never below it."""
    from planner.solvers.windows import exact_window_order, prove_window_order

    rng = np.random.default_rng(seed)
    u = int(rng.integers(1, 10))
    xy = rng.uniform(0, 50, (u + 1, 2))
    travel = np.linalg.norm(xy[:, None] - xy[None], axis=2)
    if seed % 3 == 0:
        travel = np.floor(travel * 10) / 10
    if seed % 4 == 1:
        travel = travel * rng.uniform(0.7, 1.3, travel.shape)
    service = rng.uniform(0.2, 10, u) if seed % 2 else np.full(u, 10.0)
    release = rng.uniform(0, 100, u) * (rng.random(u) < 0.7)
    deadline = release + service + rng.uniform(0, 80, u)
    prio = rng.integers(1, 30, u).astype(float)
    args = (travel, service, deadline, release, prio, travel[:, 0].copy(),
            float(rng.uniform(40, 200)))
    exact = prio[list(exact_window_order(*args))].sum()
    order, proven, bound = prove_window_order(*args)
    assert proven and prio[list(order)].sum() == exact and bound >= exact


def test_prove_stops_unproven_when_told() -> None:
    from planner.solvers.windows import prove_window_order

    rng = np.random.default_rng(0)
    u = 40  # wide windows: the relaxation is weak, the search long
    xy = rng.uniform(0, 50, (u + 1, 2))
    travel = np.floor(np.linalg.norm(xy[:, None] - xy[None], axis=2) * 10) / 10
    args = (travel, np.full(u, 1.0), np.full(u, 1e3), np.zeros(u), np.ones(u),
            travel[:, 0].copy(), 300.0)
    control = np.array([1, 0], np.int64)  # stop at the first look
    order, proven, bound = prove_window_order(*args, control=control)
    assert not proven and control[1] == 4096
    assert len(order) <= bound


def test_main_proves_the_optimum(capsys: pytest.CaptureFixture[str]) -> None:
    best = _brute_force(_bench().read_optw(DATA))
    _bench().main([str(DATA), "--time-limit", "0.2", "--no-pyvrp", "--prove", "30"])
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith(f"optw8 value={best:g} optimum={best:g} (proven here in ")
    assert "gap=0.00%" in lines[0]
    assert lines[1].endswith("; optimum proven here on 1/1")


def test_main_says_when_not_proven(instance: Path, capsys: pytest.CaptureFixture[str],
                                   monkeypatch: pytest.MonkeyPatch) -> None:
    bench = _bench()
    monkeypatch.setattr(bench, "prove", lambda pb, inc, s: (10.0, False, 12.0, s))
    bench.main([str(instance), "--time-limit", "0.2", "--no-pyvrp", "--prove", "1"])
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("tiny value=10 optimum=- (not proven in 1 s; between 10 "
                               "and 12) gap=-%")


def test_held_users_go_back_last() -> None:
    """A ruin's users wait in the recreate until no other user fits: of two users that
    exclude each other, the one of lower priority then gets in."""
    from planner.solvers import windows

    travel = np.array([[0.0, 10.0, 10.0], [10.0, 0.0, 30.0], [10.0, 30.0, 0.0]])
    service, due = np.array([1.0, 1.0]), np.array([12.0, 12.0])
    pb = (travel, service, due, np.zeros(2), np.array([10.0, 1.0]), travel[:, 0].copy(),
          100.0, np.zeros((1, 2)), 0.0)  # no turn term
    for hold, want in ((False, 0), (True, 1)):
        route, inroute = np.empty(3, np.int64), np.zeros(2, np.bool_)
        arr, wait, done, ms = np.empty(3), np.empty(3), np.empty(3), np.empty(4)
        held = np.array([hold, False])
        windows._times(route, 0, pb, arr, wait, done, ms)
        n = windows._recreate(route, 0, inroute, pb, arr, wait, done, ms, 0.0, np.ones(2),
                              held)
        assert list(route[:n]) == [want] and not held.any()
