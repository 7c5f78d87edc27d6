"""Benchmark: predicted against flown on ArduCopter SITL, over random arducopter scenarios.

Each scenario (seeded): 7 users (half aerial) in a 150 m disc, data 5-40 Mbit, endurance
40-200 s, c_U 6-10 m/s, H 40-60 m, the arducopter profile. It is planned with
`plan-mission` (the default double-q), then flown with `validate-mission --sitl`
(default copter.parm, speed-up 10). Per scenario: every served user's completion error,
users promised against satisfied when flown, the mission total error (to disarm), and
whether upload + verify exited 0. The baseline, computed in the same run from the same
plans: the users the previous planner (exact, fractional holds, which ArduPilot cuts to
whole seconds) would have promised and then cut short.

    ARDUPILOT_SITL=.../arducopter python bench/bench_sitl.py [--scenarios 10] [--out FILE]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import random
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import yaml

from planner.cli.plan import main as plan_main
from planner.cli.validate import main as validate_main
from planner.pipeline import plan
from planner.scenario import load_scenario


def scenario(seed: int) -> dict[str, Any]:
    """A random scenario of the benchmark's setting (seeded)."""
    rnd = random.Random(seed)
    users = []
    for k in range(7):
        r, a = 150.0 * math.sqrt(rnd.random()), rnd.uniform(0, 2 * math.pi)
        aerial = k % 2 == 1
        users.append({
            "id": f"u{k + 1}", "kind": "aerial" if aerial else "ground",
            "enu_m": [round(r * math.cos(a), 1), round(r * math.sin(a), 1),
                      round(rnd.uniform(50, 90), 1) if aerial else 0.0],
            "data_mbit": round(rnd.uniform(5, 40), 2),
            "endurance_s": round(rnd.uniform(40, 200), 1),
        })
    return {
        "origin": {"lat_deg": -35.363262, "lon_deg": 149.165237, "alt_amsl_m": 584.0},
        "uav": {"altitude_m": rnd.choice([40, 50, 60]), "speed_m_s": rnd.choice([6, 8, 10]),
                "profile": "arducopter"},
        "planner": {"seed": seed},
        "users": users,
    }


def run(seed: int, binary: str, folder: Path) -> dict[str, Any]:
    """Plan and fly one scenario; the numbers of its row."""
    src = folder / f"s{seed}.yaml"
    src.write_text(yaml.safe_dump(scenario(seed), sort_keys=False))
    mission = folder / f"s{seed}.plan"
    assert plan_main([str(src), "-o", str(mission), "-q"]) == 0
    t0 = time.perf_counter()
    report = folder / f"s{seed}.html"
    rc = validate_main([str(mission), "-o", str(report), "--sitl", binary, "-q"])
    wall = time.perf_counter() - t0
    data = json.loads(report.with_suffix(".json").read_text())
    errs = [abs(u["flown_done_s"] - u["planned_done_s"]) for u in data["users"]]
    rel = [e / u["planned_done_s"] for e, u in zip(errs, data["users"], strict=True)]
    within = all(e <= max(0.02 * u["planned_done_s"], 1.0)
                 for e, u in zip(errs, data["users"], strict=True))
    # baseline: the old planner's exact holds, cut by ArduPilot to whole seconds
    old = plan(load_scenario(src), autopilot="px4")
    cut = sum(1 for v in old.visits if v.satisfied and
              math.floor(old.data_s[v.index]) < old.data_s[v.index] - 1e-9)
    m = data["mission"]
    return {
        "seed": seed, "c_u": scenario(seed)["uav"]["speed_m_s"], "served": len(data["users"]),
        "promised": data["satisfied_planned"], "flown": data["satisfied_flown"],
        "max_err_s": max(errs, default=0.0), "max_err_pct": 100 * max(rel, default=0.0),
        "within": within, "total_err_pct": m["error_percent"],
        "upload_ok": bool(data["extra"]["upload"]["ok"] and data["extra"]["upload"]["verified"]),
        "rc": rc, "old_promised": old.satisfied, "old_cut_short": cut, "wall_s": wall,
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenarios", type=int, default=10)
    parser.add_argument("--first-seed", type=int, default=1)
    parser.add_argument("--out", type=Path, help="also write the table (markdown) here")
    args = parser.parse_args()
    binary = os.environ.get("ARDUPILOT_SITL")
    if not binary:
        print("set ARDUPILOT_SITL to an arducopter SITL binary (build-sitl builds one)",
              file=sys.stderr)
        return 2
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for seed in range(args.first_seed, args.first_seed + args.scenarios):
            row = run(seed, binary, Path(tmp))
            rows.append(row)
            print(f"seed {seed}: {row}", file=sys.stderr)
    head = ("| seed | c_U m/s | served | promised | satisfied flown | max completion error "
            "| within max(2 %, 1 s) | mission total error | upload + verify | exit | old "
            "planner: promised / cut short |\n|---|---|---|---|---|---|---|---|---|---|---|")
    lines = [head] + [
        f"| {r['seed']} | {r['c_u']} | {r['served']} | {r['promised']} | {r['flown']} | "
        f"{r['max_err_s']:.2f} s ({r['max_err_pct']:.2f} %) | {'yes' if r['within'] else 'NO'} "
        f"| {r['total_err_pct']:+.2f} % | {'exit 0' if r['upload_ok'] else 'FAILED'} | "
        f"{r['rc']} | {r['old_promised']} / {r['old_cut_short']} |" for r in rows]
    n = len(rows)
    summary = (
        f"\n{n} scenarios: completions within max(2 %, 1 s) in "
        f"{sum(r['within'] for r in rows)}/{n}; promised == satisfied when flown in "
        f"{sum(r['promised'] == r['flown'] for r in rows)}/{n}; mission total within 2 % in "
        f"{sum(abs(r['total_err_pct']) <= 2 for r in rows)}/{n}; upload + verify exit 0 in "
        f"{sum(r['upload_ok'] for r in rows)}/{n}. Baseline (same plans, fractional holds as "
        f"before): {sum(r['old_cut_short'] for r in rows)} of "
        f"{sum(r['old_promised'] for r in rows)} promised users cut short by ArduPilot's whole "
        f"seconds. Mean wall time per flight {sum(r['wall_s'] for r in rows) / max(n, 1):.1f} s.")
    text = "\n".join(lines) + "\n" + summary + "\n"
    print(text)
    if args.out:
        args.out.write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
