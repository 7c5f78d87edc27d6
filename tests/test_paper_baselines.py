"""The paper's baselines as it writes them: random-all (eq. (13) literally) beside the
skipping random, both readings in the claims, and fig. 6's single-run traces."""

from __future__ import annotations

import csv
import itertools
import json
import re
from pathlib import Path

import numpy as np
import pytest

from planner.cli.reproduce import claims_markdown, claims_text, main, range_text
from planner.paper.experiments import (
    CURVES,
    PAPER_ONLY,
    SINGLE_RUN,
    ChunkResult,
    ResultStore,
    Task,
    Variant,
    base_setting,
    evaluate_chunk,
    paper_gain,
)
from planner.solvers import ALGORITHMS, solve
from planner.solvers.random_order import random_order, random_order_all
from planner.timing import Problem, satisfied_count, skip_unsatisfiable, timeline

REPO = Path(__file__).resolve().parents[1]


def _three_users() -> Problem:
    """Start S and users 0, 1, 2; travel times obey the triangle inequality.

    S-0 10 s, S-1 2 s, S-2 3 s, 0-1 9 s, 0-2 9 s, 1-2 2 s; 1 s of service each;
    deadlines 12, 6, 8 s.
    """
    legs = {(0, 1): 10.0, (0, 2): 2.0, (0, 3): 3.0, (1, 2): 9.0, (1, 3): 9.0, (2, 3): 2.0}
    travel = np.zeros((4, 4))
    for (a, b), t in legs.items():
        travel[a, b] = travel[b, a] = t
    return Problem(("u0", "u1", "u2"), travel, np.ones(3), np.array([12.0, 6.0, 8.0]),
                   "paper")


# By hand, for every order: satisfied users flying to all, and the users the skipping
# reading keeps. Only (1, 0, 2) differs: flying to late user 0 (done at 13 s > 12 s)
# makes user 2 late (23 s > 8 s); skipping user 0 serves user 2 at 3 + 2 + 1 = 6 s.
FLY_ALL = {(0, 1, 2): 1, (0, 2, 1): 1, (1, 0, 2): 1, (1, 2, 0): 2, (2, 0, 1): 1,
           (2, 1, 0): 1}
SKIP_KEPT = {(0, 1, 2): (0,), (0, 2, 1): (0,), (1, 0, 2): (1, 2), (1, 2, 0): (1, 2),
             (2, 0, 1): (2,), (2, 1, 0): (2,)}


def test_hand_computed_three_users_both_readings() -> None:
    p = _three_users()
    for order in itertools.permutations(range(3)):
        assert satisfied_count(p, order) == FLY_ALL[order], order
        assert skip_unsatisfiable(p, order) == SKIP_KEPT[order], order
    # the timeline of (1, 0, 2) flown to all: done at 3, 13, 23 s
    assert [v.done_s for v in timeline(p, (1, 0, 2))] == [3.0, 13.0, 23.0]
    assert [v.satisfied for v in timeline(p, (1, 0, 2))] == [True, False, False]


def test_random_all_flies_every_user_and_pairs_with_random() -> None:
    p = _three_users()
    seen = set()
    for seed in range(200):
        order = random_order_all(p, seed)
        seen.add(order)
        assert sorted(order) == [0, 1, 2]
        kept = random_order(p, seed)
        assert kept == SKIP_KEPT[order]  # the same permutation, late users skipped
        assert satisfied_count(p, order) == FLY_ALL[order]
        assert satisfied_count(p, kept) == len(SKIP_KEPT[order])
    assert seen == set(FLY_ALL)  # every order occurs


def test_skipping_never_serves_fewer_on_paper_scenarios() -> None:
    # paper timing d / c_U obeys the triangle inequality: skipping a late user lets every
    # later one finish no later than when flying to all
    s = base_setting(20)
    for run in range(40):
        p, seed = s.problem(run), s.seed(run)
        assert satisfied_count(p, random_order_all(p, seed)) <= satisfied_count(
            p, random_order(p, seed))


def test_random_all_is_a_paper_only_curve_counted_by_the_timeline() -> None:
    assert "random-all" in CURVES
    assert "random-all" in PAPER_ONLY
    assert "random-all" not in ALGORITHMS
    with pytest.raises(ValueError, match="unknown algorithm"):
        solve(_three_users(), "random-all")
    s = base_setting(10)
    chunk = evaluate_chunk(Task(s, Variant("random-all"), 0, 6))
    expect = [satisfied_count(s.problem(k), random_order_all(s.problem(k), s.seed(k)))
              for k in range(6)]
    assert list(chunk.satisfied) == expect
    assert Variant("random-all").episodes_for(s) is None


def test_both_readings_get_the_papers_random_claim() -> None:
    assert paper_gain(3, "double-q-paper", "random") == pytest.approx(0.194)
    assert paper_gain(3, "double-q-paper", "random-all") == pytest.approx(0.194)
    assert paper_gain(4, "double-q-paper", "q-learning-paper") == pytest.approx(0.067)
    assert paper_gain(3, "double-q", "random-all") is None
    assert paper_gain(2, "double-q-paper", "random") is None


def _gain(fig: int, base: str, up: float) -> dict[str, object]:
    return {"figure": fig, "learner": "double-q-paper", "baseline": base, "max_gain": up,
            "at_x": 10.0, "ci95": 0.01, "min_gain": 0.0, "min_at_x": 20.0, "runs": 5,
            "paper": paper_gain(fig, "double-q-paper", base)}


def test_claims_table_sets_the_paper_beside_both_readings() -> None:
    ups = {"random": 0.01, "random-all": 0.10, "q-learning-paper": -0.02}
    gains = [_gain(f, b, ups[b] + f / 1000) for f in (3, 4, 5) for b in ups]
    md = claims_markdown({"gains": gains, "optimality": [], "convergence": []})
    assert ("| 3 | 19.4 % | +10.3 % (+-1.0) at 10 | +1.3 % (+-1.0) at 10 | 14.1 % | "
            "-1.7 % (+-1.0) at 10 |") in md
    assert ("Over random, the paper claims 19.4 to 22.1 % (figs. 3-5). The literal double "
            "Q's largest gain in each figure is +10.3 to +10.5 % over the random order that "
            "flies to every user and +1.3 to +1.5 % over the one that skips late users") in md
    assert ("Over Q-learning the paper claims 6.7 to 14.1 %; the literal double Q's largest "
            "gain in each figure is -1.7 to -1.5 %.") in md
    assert "read both ways" not in md


def test_claims_of_one_figure_say_one_value() -> None:
    """With one figure a range is one value: '19.4 %', never '19.4 to 19.4 %'."""
    ups = {"random": 0.184, "random-all": 0.286, "q-learning-paper": 0.125}
    md = claims_markdown({"gains": [_gain(3, b, u) for b, u in ups.items()],
                          "optimality": [], "convergence": []})
    assert ("Over random, the paper claims 19.4 % (fig. 3). The literal double Q's largest "
            "gain is +28.6 % over the random order that flies to every user and +18.4 % over "
            "the one that skips late users. Over Q-learning the paper claims 14.1 %; the "
            "literal double Q's largest gain is +12.5 %.") in md
    assert re.search(r"\d %? to [+-]?\d", md) is None  # no "19.4 to 19.4 %"


def test_range_text() -> None:
    assert range_text([19.4]) == "19.4 %"
    assert range_text([22.1, 19.4, 20.1]) == "19.4 to 22.1 %"
    assert range_text([28.61, 28.64], "+.1f") == "+28.6 %"  # the same once rounded
    assert range_text([0.5, 2.0], ".0f", " s") == "0 to 2 s"
    with pytest.raises(ValueError, match="at least one value"):
        range_text([])


def test_claims_on_the_terminal_fit_100_columns() -> None:
    """The committed summary of a full run, as reproduce-paper prints it: plain aligned
    tables that fit 100 columns; the file claims.md stays Markdown."""
    summary = json.loads((REPO / "docs" / "results" / "summary.json").read_text())
    text = claims_text(summary)
    lines = text.splitlines()
    assert max(len(x) for x in lines) <= 100
    assert not any(x.startswith("|") for x in lines)
    gains = next(k for k, x in enumerate(lines) if x.startswith("fig.  double Q"))
    # a table row: every number right-aligned under its title
    assert lines[gains + 1].split()[:5] == ["2", "double", "Q,", "literal", "random,"]
    title = lines[gains]
    ends = {title.index("CI)") + 3, title.index("down to") + 7, title.rindex("at x") + 4,
            len(title)}
    for row in lines[gains + 1:gains + 1 + len(summary["gains"])]:
        assert {m.end() for m in re.finditer(r"\S+", row)} >= ends, row
    assert (REPO / "docs" / "results" / "claims.md").read_text() == claims_markdown(summary)


def test_single_run_traces_are_kept_for_run_0_only() -> None:
    s = base_setting(5)
    v = Variant("double-q-paper", 100, traces=True)
    first = evaluate_chunk(Task(s, v, 0, 3))
    later = evaluate_chunk(Task(s, v, 3, 5))
    assert later.single_run == {}
    sol = solve(s.problem(SINGLE_RUN), "double-q-paper", seed=s.seed(SINGLE_RUN), episodes=100)
    assert sol.qa_trace is not None and sol.qb_trace is not None
    eps = np.array(first.trace_episodes)
    assert first.single_run["qa"] == pytest.approx(np.asarray(sol.qa_trace)[eps - 1])
    assert first.single_run["qb"] == pytest.approx(np.asarray(sol.qb_trace)[eps - 1])
    again = ChunkResult.from_dict(json.loads(json.dumps(first.to_dict())))
    assert again.single_run == first.single_run
    st = ResultStore([again]).traces(s, v, 3)  # runs 0..2: one chunk of the grid
    assert st is not None and st.runs == 3
    assert np.array_equal(st.single["qb"], np.array(first.single_run["qb"]))


@pytest.mark.parametrize("record", [
    {"single_run": []},
    {"single_run": {"qa": [1.0]}},  # not one value per trace episode
    {"single_run": {"qa": [1.0, float("nan")]}},
])
def test_single_run_records_are_checked(record: dict[str, object]) -> None:
    base = {"setting": "U5-T50-A2-v50", "variant": "double-q-paper@100+traces", "first": 0,
            "satisfied": [5], "elapsed_s": [0.1], "trace_episodes": [1, 2],
            "trace_sums": {}}
    with pytest.raises((ValueError, TypeError)):
        ChunkResult.from_dict(base | record)


def test_fig6_csv_and_png_carry_run_0(tmp_path: Path) -> None:
    assert main(["--runs", "2", "--figures", "6", "-o", str(tmp_path), "--jobs", "1",
                 "-q"]) == 0
    with (tmp_path / "fig6.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert list(rows[0]) == ["episode", "algorithm", "table", "mean", "std", "runs",
                             f"run_{SINGLE_RUN}"]
    qa = [r for r in rows if (r["algorithm"], r["table"]) == ("double-q-paper", "QA")]
    qb = [r for r in rows if (r["algorithm"], r["table"]) == ("double-q-paper", "QB")]
    assert all(r["runs"] == "2" and r["run_0"] != "" for r in qa + qb)
    # one run's two tables differ somewhere; each run's value is within the 2-run range
    assert any(a["run_0"] != b["run_0"] for a, b in zip(qa, qb, strict=True))
    assert (tmp_path / "fig6.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
