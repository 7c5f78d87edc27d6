"""Benchmark: predicted against flown on ArduCopter SITL or PX4 SIH, over random scenarios.

Each scenario (seeded): 7 users (half aerial) in a 150 m disc, data 5-40 Mbit, endurance
40-200 s, c_U 6-10 m/s, H 40-60 m, the arducopter profile. It is planned with
`plan-mission` (the default double-q), then flown with `validate-mission --sitl`
(default copter.parm, speed-up 10). Per scenario: every served user's completion error,
users promised against satisfied when flown, the mission total error (to disarm), and
whether upload + verify exited 0. The baseline, computed in the same run from the same
plans: the users the previous planner (exact, fractional holds, which ArduPilot cuts to
whole seconds) would have promised and then cut short.

With --autopilot px4 the same scenarios get the px4 profile and are planned in the px4
dialect at PX4 SIH's default home (Montreal, sih_params.c), then flown on PX4 SIH
(PX4_SITL_DIR, the build folder; speed-up 10) and reported from PX4's ULog, in the same
table. Its baseline column: the promised users the part-1 plan (the hold exactly the
data time, no hold lead) would have cut short, from each flight's dwell (dwell - lead <
data); the ArduCopter column's whole-second baseline means nothing there.

With --winds the same scenarios are planned and flown in each steady wind (m/s) from
each of --directions (degrees, where it blows from), SITL's SIM_WIND_* set to it, with
--gusts (SIM_WIND_TURB, m/s) on top. A plan that plan-mission refuses (a wind beyond
the vehicle) is counted as refused and not flown. The wind baseline, from the same run:
the calm plan of each scenario flown in that wind (what the planner promised before it
knew about wind).

    ARDUPILOT_SITL=.../arducopter python bench/bench_sitl.py [--scenarios 10] [--out FILE]
    PX4_SITL_DIR=.../build/px4_sitl_default python bench/bench_sitl.py --autopilot px4 \
        [--scenarios 10] [--keep DIR] [--out FILE]
    ARDUPILOT_SITL=... python bench/bench_sitl.py --scenarios 4 --winds 0,4,6,8 \
        --directions 0,90,180,270 [--gusts 2 --confidence 0.95] [--speedup 20] [--keep DIR]
    python bench/bench_sitl.py --compare-jsbsim DIR    # the JSBSim check against SITL
    ARDUPILOT_SITL=... python bench/bench_sitl.py --compare-mc DIR --repeats 5 --runs 50
        # SITL's frequencies over repeated flights against the JSBSim Monte Carlo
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
from planner.flown.compare import DWELL_RESOLUTION_S
from planner.pipeline import plan
from planner.profiles import get_profile
from planner.scenario import load_scenario

# PX4 SIH's default home (sih_params.c: SIH_LOC_LAT0 454671160, LON0 -737578370, H0 32.34)
PX4_ORIGIN = {"lat_deg": 45.467116, "lon_deg": -73.757837, "alt_amsl_m": 32.34}
ARDUPILOT_ORIGIN = {"lat_deg": -35.363262, "lon_deg": 149.165237, "alt_amsl_m": 584.0}


def scenario(seed: int, autopilot: str = "ardupilot") -> dict[str, Any]:
    """A random scenario of the benchmark's setting (seeded); `autopilot` picks the
    profile and the home (the users are the same for both)."""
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
    px4 = autopilot == "px4"
    return {
        "origin": PX4_ORIGIN if px4 else ARDUPILOT_ORIGIN,
        "uav": {"altitude_m": rnd.choice([40, 50, 60]), "speed_m_s": rnd.choice([6, 8, 10]),
                "profile": "px4" if px4 else "arducopter"},
        "planner": {"seed": seed},
        "users": users,
    }


def fly(mission: Path, binary: str, speedup: float, wind: str | None = None,
        gusts: float | None = None, ulog: Path | None = None,
        dataflash: Path | None = None) -> tuple[int, dict[str, Any], float]:
    """validate-mission --sitl on a plan (in another wind than planned if given; PX4's
    ULog kept as `ulog`, ArduCopter's dataflash log as `dataflash`): its exit code,
    report and wall time. A flight that wrote no
    report (the SITL did not come up: on a loaded machine its GPS or EKF can miss the
    start-up timeout) is tried once more, then raises RuntimeError."""
    report = mission.with_suffix(".html")
    argv = [str(mission), "-o", str(report), "--sitl", binary, "-q", "--speedup", f"{speedup:g}"]
    if ulog is not None:
        argv += ["--ulog", str(ulog)]
    if dataflash is not None:
        argv += ["--dataflash", str(dataflash)]
    if wind is not None:
        argv += ["--wind", wind]
    if gusts is not None:
        argv += ["--gusts", f"{gusts:g}"]
    for attempt in (1, 2):
        report.with_suffix(".json").unlink(missing_ok=True)  # no stale report counts
        t0 = time.perf_counter()
        rc = validate_main(argv)
        wall = time.perf_counter() - t0
        if report.with_suffix(".json").exists():
            return rc, json.loads(report.with_suffix(".json").read_text()), wall
        print(f"{mission.name}: no report (exit {rc}, attempt {attempt} of 2)",
              file=sys.stderr, flush=True)
    raise RuntimeError(f"{mission}: validate-mission --sitl wrote no report twice")


def judged(data: dict[str, Any], pct: float, floor_s: float) -> dict[str, Any]:
    """A flown report's numbers: completion errors against max(pct %, floor_s)."""
    users = [u for u in data["users"] if u["flown_done_s"] is not None]
    errs = [abs(u["flown_done_s"] - u["planned_done_s"]) for u in users]
    within = len(users) == len(data["users"]) and all(
        e <= max(pct / 100 * u["planned_done_s"], floor_s)
        for e, u in zip(errs, users, strict=True))
    promised = [u for u in data["users"] if u["satisfied_planned"]]
    kept = sum(1 for u in promised if u["satisfied_flown"] and u["service_covered"])
    legs = [lg for lg in data["legs"] if lg["error_percent"] is not None]
    return {"max_err_s": max(errs, default=0.0), "within": within,
            "promised": len(promised), "kept": kept,
            "total_err_pct": data["mission"]["error_percent"],
            "worst_leg_pct": max((abs(lg["error_percent"]) for lg in legs), default=0.0)}


def run_wind(seed: int, binary: str, folder: Path, speed: float, from_deg: float,
             gusts: float, confidence: float | None, speedup: float,
             baseline: bool = True, dataflash: bool = False) -> dict[str, Any]:
    """One scenario planned in one wind (refused or flown), and (`baseline`) its calm
    plan flown in it; `dataflash`: the plan's flight keeps ArduCopter's log beside it
    (.BIN)."""
    src = folder / f"s{seed}.yaml"
    src.write_text(yaml.safe_dump(scenario(seed), sort_keys=False))
    wind = f"{speed:g}@{from_deg:g}" if speed > 0 else "0"
    tag = f"s{seed}-w{speed:g}-d{from_deg:g}"
    mission = folder / f"{tag}.plan"
    argv = [str(src), "-o", str(mission), "-q", "--wind", wind, "--gusts", f"{gusts:g}"]
    if confidence is not None:
        argv += ["--confidence", f"{confidence:g}"]
    row: dict[str, Any] = {"seed": seed, "wind": speed, "from": from_deg, "gusts": gusts}
    if plan_main(argv) == 2:
        row["refused"] = True
        return row
    row["refused"] = False
    rc, data, wall = fly(mission, binary, speedup,
                         dataflash=mission.with_suffix(".BIN") if dataflash else None)
    row |= judged(data, 3.0, 1.5) | {"rc": rc, "wall_s": wall,
                                     "planned_s": data["mission"]["planned_s"]}
    calm = folder / f"s{seed}-calm.plan"
    if not calm.exists():
        assert plan_main([str(src), "-o", str(calm), "-q"]) == 0
    if speed > 0 and baseline:  # the baseline: planned in still air, flown in this wind
        _, base, _ = fly(calm, binary, speedup, wind, gusts)
        b = judged(base, 3.0, 1.5)
        row |= {"calm_plan_promised": b["promised"], "calm_plan_kept": b["kept"],
                "calm_plan_total_err_pct": b["total_err_pct"]}
    return row


def wind_table(rows: list[dict[str, Any]]) -> str:
    """The wind sweep as markdown, with the targets' counts."""
    head = ("| seed | wind m/s | from deg | gusts | promised | kept when flown | worst completion "
            "error | within max(3 %, 1.5 s) | mission total | worst leg | calm plan in this "
            "wind: promised / kept |\n|---|---|---|---|---|---|---|---|---|---|---|")
    lines = [head]
    for r in rows:
        if r["refused"]:
            lines.append(f"| {r['seed']} | {r['wind']:g} | {r['from']:g} | {r['gusts']:g} | "
                         "refused before flight | | | | | | |")
            continue
        base = (f"{r['calm_plan_promised']} / {r['calm_plan_kept']}" if "calm_plan_kept" in r
                else "-")
        lines.append(
            f"| {r['seed']} | {r['wind']:g} | {r['from']:g} | {r['gusts']:g} | {r['promised']} | "
            f"{r['kept']} | {r['max_err_s']:.2f} s | {'yes' if r['within'] else 'NO'} | "
            f"{r['total_err_pct']:+.2f} % | {r['worst_leg_pct']:.1f} % | {base} |")
    flown = [r for r in rows if not r["refused"]]
    n = len(flown)
    promised = sum(r["promised"] for r in flown)
    kept = sum(r["kept"] for r in flown)
    windy = [r for r in flown if "calm_plan_kept" in r]
    summary = (
        f"\n{len(rows)} plans, {len(rows) - n} refused before flight, {n} flown: completions "
        f"within max(3 %, 1.5 s) in {sum(r['within'] for r in flown)}/{n}; mission total "
        f"within 3 % in {sum(abs(r['total_err_pct']) <= 3 for r in flown)}/{n}; promised users "
        f"kept {kept}/{promised} ({100 * kept / max(promised, 1):.1f} %). "
        + ("Baseline, the calm plans flown in the same winds: promised users kept "
           f"{sum(r['calm_plan_kept'] for r in windy)}/"
           f"{sum(r['calm_plan_promised'] for r in windy)}. " if windy else
           "Baseline not flown. ")
        + f"Mean wall time per flight {sum(r['wall_s'] for r in flown) / max(n, 1):.1f} s.")
    return "\n".join(lines) + "\n" + summary + "\n"


def run(seed: int, binary: str, folder: Path, autopilot: str = "ardupilot",
        speedup: float = 10.0) -> dict[str, Any]:
    """Plan and fly one scenario; the numbers of its row."""
    src = folder / f"s{seed}.yaml"
    sc = scenario(seed, autopilot)
    src.write_text(yaml.safe_dump(sc, sort_keys=False))
    mission = folder / f"s{seed}.plan"
    assert plan_main([str(src), "-o", str(mission), "-q", "--autopilot", autopilot]) == 0
    px4 = autopilot == "px4"
    try:
        rc, data, wall = fly(mission, binary, speedup,
                             ulog=mission.with_suffix(".ulg") if px4 else None)
    except FileNotFoundError:  # no report: the flight did not happen (upload, start)
        return {"seed": seed, "c_u": sc["uav"]["speed_m_s"], "failed": True}
    errs = [abs(u["flown_done_s"] - u["planned_done_s"]) for u in data["users"]]
    rel = [e / u["planned_done_s"] for e, u in zip(errs, data["users"], strict=True)]
    within = all(e <= max(0.02 * u["planned_done_s"], 1.0)
                 for e, u in zip(errs, data["users"], strict=True))
    if px4:  # baseline: part 1's hold of the data time alone, started while braking
        lead = get_profile("px4").hold_lead_s
        old_promised = data["satisfied_planned"]
        cut = sum(1 for u in data["users"] if u["satisfied_planned"] and (
            u["dwell_s"] is None or u["dwell_s"] - lead + DWELL_RESOLUTION_S < u["data_s"]))
    else:  # baseline: the old planner's exact holds, cut by ArduPilot to whole seconds
        old = plan(load_scenario(src), autopilot="px4")
        old_promised = old.satisfied
        cut = sum(1 for v in old.visits if v.satisfied and
                  math.floor(old.data_s[v.index]) < old.data_s[v.index] - 1e-9)
    m = data["mission"]
    return {
        "seed": seed, "c_u": sc["uav"]["speed_m_s"], "served": len(data["users"]),
        "promised": data["satisfied_planned"], "flown": data["satisfied_flown"],
        "max_err_s": max(errs, default=0.0), "max_err_pct": 100 * max(rel, default=0.0),
        "within": within, "total_err_pct": m["error_percent"],
        "upload_ok": bool(data["extra"]["upload"]["ok"] and data["extra"]["upload"]["verified"]),
        "rc": rc, "old_promised": old_promised, "old_cut_short": cut, "wall_s": wall,
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenarios", type=int, default=10)
    parser.add_argument("--first-seed", type=int, default=1)
    parser.add_argument("--out", type=Path, help="also write the table (markdown) here")
    parser.add_argument("--winds", help="comma-separated steady wind speeds, m/s: the sweep")
    parser.add_argument("--directions", default="0,90,180,270",
                        help="comma-separated directions the wind blows from, degrees")
    parser.add_argument("--gusts", type=float, default=0.0, help="SIM_WIND_TURB, m/s")
    parser.add_argument("--no-baseline", action="store_true",
                        help="with --winds: do not fly the calm plans in each wind (half "
                        "the flights)")
    parser.add_argument("--confidence", type=float, help="plan-mission --confidence")
    parser.add_argument("--speedup", type=float, default=10.0, help="SITL speed-up")
    parser.add_argument("--autopilot", choices=("ardupilot", "px4"), default="ardupilot",
                        help="ArduCopter SITL ($ARDUPILOT_SITL) or PX4 SIH ($PX4_SITL_DIR)")
    parser.add_argument("--compare-jsbsim", type=Path, metavar="DIR",
                        help="no flights: compare the JSBSim check with the SITL reports "
                        "of the plans a sweep left in DIR (--keep)")
    parser.add_argument("--keep", type=Path, metavar="DIR",
                        help="keep the sweep's plans and reports in DIR")
    parser.add_argument("--dataflash", action="store_true",
                        help="with --winds --keep: keep each plan's ArduCopter dataflash log "
                        "beside it (.BIN, ~13 MB each) for bench/sitl_legs.py")
    parser.add_argument("--compare-mc", type=Path, metavar="DIR",
                        help="fly the plans a sweep left in DIR --repeats times on SITL and "
                        "--runs times in the JSBSim Monte Carlo; compare per user")
    parser.add_argument("--repeats", type=int, default=5,
                        help="with --compare-mc: SITL flights per plan (default 5)")
    parser.add_argument("--runs", type=int, default=50,
                        help="with --compare-mc: JSBSim Monte Carlo runs per plan (default 50; 0: "
                        "only fly SITL)")
    parser.add_argument("--plans", help="with --compare-mc: a glob of the plans to take "
                        "(default s*-w*-d*.plan)")
    args = parser.parse_args()
    if args.compare_jsbsim:
        text = compare_jsbsim(args.compare_jsbsim)
        print(text)
        if args.out:
            args.out.write_text(text)
        return 0
    px4 = args.autopilot == "px4"
    binary = os.environ.get("PX4_SITL_DIR" if px4 else "ARDUPILOT_SITL")
    if not binary:
        print("set PX4_SITL_DIR to PX4's build/px4_sitl_default" if px4 else
              "set ARDUPILOT_SITL to an arducopter SITL binary (build-sitl builds one)",
              file=sys.stderr)
        return 2
    if args.compare_mc:
        text = compare_mc(args.compare_mc, binary, args.repeats, args.runs, args.speedup,
                          args.plans)
        print(text)
        if args.out:
            args.out.write_text(text)
        return 0
    if args.dataflash and not (args.winds and args.keep):
        print("--dataflash needs --winds and --keep DIR (the logs are kept beside the plans)",
              file=sys.stderr)
        return 2
    if args.winds:
        if px4:
            print("--winds: PX4 SIH flies no wind here (docs/sitl.md)", file=sys.stderr)
            return 2
        return sweep(args, binary)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        folder = args.keep or Path(tmp)
        folder.mkdir(parents=True, exist_ok=True)
        for seed in range(args.first_seed, args.first_seed + args.scenarios):
            row = run(seed, binary, folder, args.autopilot, args.speedup)
            rows.append(row)
            print(f"seed {seed}: {row}", file=sys.stderr, flush=True)
    text = table(rows, px4)
    print(text)
    if args.out:
        args.out.write_text(text)
    return 0


def table(rows: list[dict[str, Any]], px4: bool) -> str:
    """The flights as markdown with the targets' counts; a flight without a report (its
    upload or start failed) is a row of its own and fails every target."""
    base = ("part-1 plan (no hold lead): promised / cut short" if px4 else
            "old planner: promised / cut short")
    head = ("| seed | c_U m/s | served | promised | satisfied flown | max completion error "
            f"| within max(2 %, 1 s) | mission total error | upload + verify | exit | {base} |"
            "\n|---|---|---|---|---|---|---|---|---|---|---|")
    lines = [head]
    for r in rows:
        if r.get("failed"):
            lines.append(f"| {r['seed']} | {r['c_u']} | not flown: no report | | | | NO | | "
                         "FAILED | | |")
            continue
        lines.append(
            f"| {r['seed']} | {r['c_u']} | {r['served']} | {r['promised']} | {r['flown']} | "
            f"{r['max_err_s']:.2f} s ({r['max_err_pct']:.2f} %) | "
            f"{'yes' if r['within'] else 'NO'} | {r['total_err_pct']:+.2f} % | "
            f"{'exit 0' if r['upload_ok'] else 'FAILED'} | {r['rc']} | "
            f"{r['old_promised']} / {r['old_cut_short']} |")
    n = len(rows)
    ok = [r for r in rows if not r.get("failed")]
    summary = (
        f"\n{n} scenarios: completions within max(2 %, 1 s) in "
        f"{sum(r['within'] for r in ok)}/{n}; promised == satisfied when flown in "
        f"{sum(r['promised'] == r['flown'] for r in ok)}/{n}; mission total within 2 % in "
        f"{sum(abs(r['total_err_pct']) <= 2 for r in ok)}/{n}; upload + verify exit 0 in "
        f"{sum(r['upload_ok'] for r in ok)}/{n}. Baseline ("
        + ("part 1's holds of the data time alone, started inside NAV_ACC_RAD while braking"
           if px4 else "same plans, fractional holds as before")
        + f"): {sum(r['old_cut_short'] for r in ok)} of "
        f"{sum(r['old_promised'] for r in ok)} promised users cut short"
        + ("" if px4 else " by ArduPilot's whole seconds")
        + f". Mean wall time per flight {sum(r['wall_s'] for r in ok) / max(len(ok), 1):.1f} s.")
    return "\n".join(lines) + "\n" + summary + "\n"


def compare_jsbsim(folder: Path) -> str:
    """The JSBSim check against SITL on the same plans: for every plan in `folder` with a
    SITL report beside it (s*-w*-d*.plan, .json), fly it in JSBSim in the wind it was
    planned in and compare the time between successive served users' completions (the
    legs with their holds) with SITL's, and the mission's last completion."""
    errs: list[float] = []
    rows = []
    for plan_path in sorted(folder.glob("s*-w*-d*.plan")):
        sitl = json.loads(plan_path.with_suffix(".json").read_text())
        out = folder / "jsbsim" / plan_path.with_suffix(".html").name
        out.parent.mkdir(exist_ok=True)
        validate_main([str(plan_path), "-o", str(out), "-q"])
        jsb = json.loads(out.with_suffix(".json").read_text())
        done_j = {u["id"]: u["flown_done_s"] for u in jsb["users"]}
        prev_s = prev_j = 0.0
        worst = 0.0
        for u in sitl["users"]:  # in service order
            fs, fj = u["flown_done_s"], done_j.get(u["id"])
            if fs is None or fj is None:
                continue
            leg_s, leg_j = fs - prev_s, fj - prev_j
            e = leg_j / leg_s - 1.0
            errs.append(e)
            worst = max(worst, abs(e))
            prev_s, prev_j = fs, fj
        rows.append(f"| {plan_path.stem} | {len(sitl['users'])} | {100 * worst:.1f} % |")
    n = len(errs)
    within = sum(abs(e) <= 0.03 for e in errs)
    head = "| plan | users | worst leg, JSBSim against SITL |\n|---|---|---|"
    return (head + "\n" + "\n".join(rows) + f"\n\n{n} legs (completion to completion): "
            f"JSBSim within 3 % of SITL on {within} ({100 * within / max(n, 1):.0f} %); "
            f"mean {100 * sum(errs) / max(n, 1):+.2f} %, worst "
            f"{100 * max((abs(e) for e in errs), default=0.0):.1f} %.\n")


def compare_mc(folder: Path, binary: str, repeats: int, runs: int, speedup: float,
               only: str | None = None) -> str:
    """The JSBSim Monte Carlo against SITL's frequencies on the same plans: every plan in
    `folder` (s*-w*-d*.plan; `only` a glob to pick some) flown `repeats` times on SITL
    (the kept report beside it, if any, is the first; the others go to folder/repeat/),
    and `runs` times in JSBSim (validate-mission --runs, in the plan's wind and gusts).
    Per served user: the share of SITL flights that served it in time (satisfied when
    flown) against the Monte Carlo's p_served. SITL's gusts (SIM_WIND_TURB) draw from
    rand() with no seed to set, so the SITL flights differ only by the timing of the
    link; a user is compared only when both sides flew it."""
    rows, diffs = [], []
    plans = sorted(folder.glob(only or "s*-w*-d*.plan"))
    rep = folder / "repeat"
    rep.mkdir(exist_ok=True)
    flown: dict[Path, list[dict[str, Any]]] = {}
    for plan_path in plans:  # SITL first: a rerun reuses the flights kept in repeat/
        kept = plan_path.with_suffix(".json")
        flights = [json.loads(kept.read_text())] if kept.exists() else []
        for k in range(len(flights), repeats):
            copy = rep / f"{plan_path.stem}-r{k}.plan"
            if copy.with_suffix(".json").exists():
                flights.append(json.loads(copy.with_suffix(".json").read_text()))
                continue
            copy.write_bytes(plan_path.read_bytes())
            summary = plan_path.with_suffix(".summary.json")
            if summary.exists():  # the plan's sidecar (its wind, gusts and timeline)
                copy.with_suffix(".summary.json").write_bytes(summary.read_bytes())
            for attempt in range(3):  # a loaded machine can miss SITL's start-up
                try:
                    _, data, wall = fly(copy, binary, speedup)
                    break
                except FileNotFoundError:
                    print(f"{plan_path.stem} SITL flight {k + 1}: no report (attempt "
                          f"{attempt + 1})", file=sys.stderr, flush=True)
            else:
                continue
            flights.append(data)
            print(f"{plan_path.stem} SITL flight {k + 1}/{repeats}: {wall:.0f} s",
                  file=sys.stderr, flush=True)
        flown[plan_path] = flights
    if runs <= 0:
        return f"{len(plans)} plans flown {repeats} times on SITL; reports in {rep}\n"
    for plan_path in plans:
        flights = flown[plan_path]
        out = folder / "mc" / f"{plan_path.stem}.html"
        out.parent.mkdir(exist_ok=True)
        done = out.with_suffix(".json")
        if not (done.exists() and all(u["runs"] == runs for u in
                                      json.loads(done.read_text())["monte_carlo"]["users"])):
            validate_main([str(plan_path), "-o", str(out), "-q", "--runs", str(runs),
                           "--jobs", "1"])
        mc = json.loads(done.read_text())["monte_carlo"]
        for u in mc["users"]:
            if u["planned_done_s"] is None:
                continue
            got = [next((x for x in f["users"] if x["id"] == u["id"]), None) for f in flights]
            got = [x for x in got if x is not None]
            if not got:
                continue
            freq = sum(bool(x["satisfied_flown"]) for x in got) / len(got)
            d = u["p_served"] - freq
            diffs.append(d)
            promised = "yes" if u["satisfied_planned"] else "no"
            rows.append(f"| {plan_path.stem} | {u['id']} | {promised}"
                        f" | {sum(bool(x['satisfied_flown']) for x in got)}/{len(got)} "
                        f"({freq:.2f}) | {u['p_served']:.2f} ({u['served_in_time']}/{u['runs']}) "
                        f"| {d:+.2f} |")
    n = len(diffs)
    within = sum(abs(d) <= 0.1 + 1e-9 for d in diffs)
    head = ("| plan | user | promised | SITL: served in time | JSBSim Monte Carlo p_served "
            "| difference |\n|---|---|---|---|---|---|")
    return (head + "\n" + "\n".join(rows) + f"\n\n{n} users: the Monte Carlo within 0.1 of "
            f"SITL's frequency for {within} ({100 * within / max(n, 1):.0f} %); largest "
            f"difference {max((abs(d) for d in diffs), default=0.0):.2f}; SITL {repeats} "
            f"flights per plan, JSBSim {runs} runs.\n")


def sweep(args: argparse.Namespace, binary: str) -> int:
    """The wind sweep: every scenario x wind x direction (calm once per scenario)."""
    winds = [float(w) for w in args.winds.split(",")]
    dirs = [float(d) for d in args.directions.split(",")]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        folder = args.keep or Path(tmp)
        folder.mkdir(parents=True, exist_ok=True)
        for seed in range(args.first_seed, args.first_seed + args.scenarios):
            for speed in winds:
                for from_deg in dirs if speed > 0 else [0.0]:
                    row = run_wind(seed, binary, folder, speed, from_deg, args.gusts,
                                   args.confidence, args.speedup, not args.no_baseline,
                                   args.dataflash)
                    rows.append(row)
                    print(f"{row}", file=sys.stderr, flush=True)
    text = wind_table(rows)
    print(text)
    if args.out:
        args.out.write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
