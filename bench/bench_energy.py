"""Benchmark: predicted mission energy against ArduCopter SITL's battery (issue 22).

Each scenario is bench_sitl's (seeded: 7 users in a 150 m disc, c_U 6-10 m/s, H 40-60 m,
the arducopter profile) with a battery (12.6 V, SITL's pack voltage; 1800, 2200 or 3000
mAh; reserve 20 %). It is planned with `plan-mission` in calm air and in a 6 m/s wind from
a seeded direction, then flown with `validate-mission --sitl` in that wind. SITL's battery
is its default (SIM_BATT_CAP_AH 0: unlimited, a constant 12.6 V), so its consumed mAh is
the energy / 12.6 V, as the plan's mAh are.

From the tlog: the current (BATTERY_STATUS.current_battery, 10 Hz) integrated on the
autopilot's clock from the mission start (the first `Mission:` STATUSTEXT) to the disarm,
checked against BATTERY_STATUS.current_consumed. Per stretch (the summary's
`energy.per_leg`): the take-off to the end of the flown climb, each leg from the previous
flown completion to the flown arrival, each hover from arrival to completion, and the end
(RTL and landing) from the last completion to the disarm, all from the report's flown times.

    ARDUPILOT_SITL=.../arducopter python bench/bench_energy.py [--scenarios 10]
        [--first 1] [--speedup 10] [--out FILE] [--keep DIR]
"""

from __future__ import annotations

import argparse
import json
import os
import random
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_sitl import scenario as sitl_scenario

from planner.cli.plan import main as plan_main
from planner.cli.validate import main as validate_main

VOLTAGE_V = 12.6  # ArduPilot SITL's pack (SIM_BATT_VOLTAGE, 4.2 V x 3 cells)
WIND_M_S = 6.0


def scenario(seed: int) -> dict[str, Any]:
    """bench_sitl's scenario of `seed` with a battery."""
    sc = sitl_scenario(seed)
    rnd = random.Random(10_000 + seed)
    sc["battery"] = {"capacity_mah": rnd.choice([1800, 2200, 3000]), "voltage_v": VOLTAGE_V,
                     "reserve_pct": 20}
    return sc


def flown_battery(tlog: Path) -> tuple[np.ndarray, np.ndarray, float, float]:
    """From a SITL tlog: times (s from the mission start) and the mAh consumed since it
    (integrated current), the disarm time, and BATTERY_STATUS's own consumed mAh."""
    from pymavlink import mavutil

    log = mavutil.mavlink_connection(str(tlog))
    boot = None
    start = disarm = None
    armed = False
    t, amps, consumed = [], [], []
    while (msg := log.recv_match()) is not None:
        kind = msg.get_type()
        if hasattr(msg, "time_boot_ms"):
            boot = msg.time_boot_ms / 1000.0
        if boot is None:
            continue
        if kind == "STATUSTEXT" and start is None and msg.text.startswith("Mission: "):
            start = boot
        elif kind == "HEARTBEAT" and msg.get_srcComponent() == 1 and msg.type == 2:
            now = bool(msg.base_mode & 128)
            if armed and not now and start is not None and disarm is None:
                disarm = boot
            armed = now
        elif kind == "BATTERY_STATUS":
            t.append(boot)
            amps.append(msg.current_battery / 100.0)
            consumed.append(msg.current_consumed)
    if start is None or disarm is None:
        raise RuntimeError(f"{tlog}: no mission start or disarm in the log")
    ts, a = np.array(t), np.array(amps)
    mah = np.concatenate([[0.0], np.cumsum(0.5 * (a[1:] + a[:-1]) * np.diff(ts))]) / 3.6
    at = np.interp([start, disarm], ts, np.array(consumed, float))
    rel = ts - start
    base = float(np.interp(0.0, rel, mah))
    return rel, mah - base, disarm - start, float(at[1] - at[0])


def stretches(summary: dict[str, Any], report: dict[str, Any], end_s: float) -> list[
        tuple[str, str, float, float, float]]:
    """(label, kind, flown start, flown end, predicted mAh) of the plan's stretches,
    with the RTL and the landing as one ("end")."""
    flown = {u["id"]: u for u in report["users"]}
    climb = report["legs"][0]["flown_s"]
    per = summary["energy"]["per_leg"]
    out = []
    prev = climb
    end_mah = 0.0
    for item in per:
        kind = item["kind"]
        if kind == "takeoff":
            out.append((item["label"], kind, 0.0, climb, item["mah"]))
        elif kind == "leg":
            uid = item["label"].split(" -> ")[1]
            out.append((item["label"], kind, prev, flown[uid]["flown_arrive_s"], item["mah"]))
        elif kind == "hover":
            uid = item["label"].removeprefix("hover at ")
            u = flown[uid]
            out.append((item["label"], kind, u["flown_arrive_s"], u["flown_done_s"],
                        item["mah"]))
            prev = u["flown_done_s"]
        else:
            end_mah += item["mah"]
    out.append(("RTL and landing" if summary["order"] else "take-off to landing", "end",
                prev, end_s, end_mah))
    return out


def run(seed: int, wind: bool, binary: str, folder: Path, speedup: float) -> dict[str, Any]:
    """Plan and fly one scenario; the predicted and flown mAh, in all and per stretch."""
    sc = scenario(seed)
    rnd = random.Random(20_000 + seed)
    tag = f"s{seed}-{'wind' if wind else 'calm'}"
    if wind:
        sc["wind"] = {"speed_m_s": WIND_M_S, "from_deg": float(rnd.randrange(0, 360, 15))}
    path = folder / f"{tag}.yaml"
    path.write_text(yaml.safe_dump(sc, sort_keys=False))
    mission = folder / f"{tag}.plan"
    rc = plan_main([str(path), "-o", str(mission), "-q"])
    row: dict[str, Any] = {"seed": seed, "wind": sc.get("wind"), "plan_rc": rc,
                           "capacity_mah": sc["battery"]["capacity_mah"]}
    if rc != 0:
        return row
    summary = json.loads(mission.with_suffix(".summary.json").read_text())
    report_path = mission.with_suffix(".html")
    argv = [str(mission), "-o", str(report_path), "--sitl", binary, "-q",
            "--speedup", f"{speedup:g}"]
    for _attempt in range(2):  # SITL now and then fails to start or arm on a loaded machine
        row["fly_rc"] = validate_main(argv)
        if report_path.with_suffix(".json").exists():
            break
    else:
        row["fly_error"] = "no report: the SITL flight failed twice"
        return row
    report = json.loads(report_path.with_suffix(".json").read_text())
    rel, mah, end_s, consumed = flown_battery(Path(report["tlog"]))
    energy = summary["energy"]
    flown_total = float(np.interp(end_s, rel, mah))
    row.update(
        users=len(summary["order"]), left_out=energy["left_out_for_energy"],
        planned_s=summary["mission_duration_s"], flown_s=end_s,
        predicted_mah=energy["mission_mah"], flown_mah=flown_total,
        consumed_mah=consumed, predicted_left_pct=energy["battery_left_pct"],
        flown_left_pct=100.0 * (1.0 - consumed / sc["battery"]["capacity_mah"]),
        error_pct=100.0 * (energy["mission_mah"] - flown_total) / flown_total,
    )
    legs = []
    for label, kind, t0, t1, pred in stretches(summary, report, end_s):
        got = float(np.interp(t1, rel, mah) - np.interp(t0, rel, mah))
        legs.append({"label": label, "kind": kind, "flown_start_s": t0, "flown_end_s": t1,
                     "predicted_mah": pred, "flown_mah": got,
                     "error_pct": 100.0 * (pred - got) / got if got > 0 else None})
    row["per_leg"] = legs
    return row


def table(rows: list[dict[str, Any]]) -> str:
    """The markdown table of the runs and the per-stretch error statistics."""
    lines = ["| seed | wind | battery mAh | users | left out for energy | predicted mAh | "
             "SITL mAh | error % | left % predicted / SITL | legs within 10 % | worst leg % |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    errs: dict[str, list[float]] = {}
    for r in rows:
        w = r["wind"]
        wind = "calm" if not w else f"{w['speed_m_s']:g}@{w['from_deg']:g}"
        if r["plan_rc"] != 0 or "fly_error" in r:
            why = r.get("fly_error") or f"refused (exit {r['plan_rc']})"
            lines.append(f"| {r['seed']} | {wind} | {r['capacity_mah']} | {why} | | | | | | | |")
            continue
        legs = [x for x in r["per_leg"] if x["error_pct"] is not None]
        for x in legs:
            errs.setdefault(x["kind"], []).append(x["error_pct"])
        ok = sum(abs(x["error_pct"]) <= 10.0 for x in legs)
        worst = max(legs, key=lambda x: abs(x["error_pct"]))["error_pct"] if legs else 0.0
        lines.append(
            f"| {r['seed']} | {wind} | {r['capacity_mah']} | {r['users']} | "
            f"{', '.join(r['left_out']) or '-'} | {r['predicted_mah']:.0f} | "
            f"{r['flown_mah']:.0f} | {r['error_pct']:+.1f} | {r['predicted_left_pct']:.1f} / "
            f"{r['flown_left_pct']:.1f} | {ok}/{len(legs)} | {worst:+.1f} |")
    lines += ["", "| stretch | n | mean error % | sd % | worst % | within 10 % |",
              "|---|---|---|---|---|---|"]
    for kind, e in sorted(errs.items()):
        a = np.array(e)
        lines.append(f"| {kind} | {len(a)} | {a.mean():+.2f} | {a.std():.2f} | "
                     f"{a[np.argmax(np.abs(a))]:+.1f} | {int(np.sum(np.abs(a) <= 10))}/{len(a)} |")
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", type=int, default=10)
    ap.add_argument("--first", type=int, default=1, help="first seed")
    ap.add_argument("--speedup", type=float, default=10.0)
    ap.add_argument("--calm-only", action="store_true")
    ap.add_argument("--out", type=Path, help="write the rows as JSON here")
    ap.add_argument("--keep", type=Path, help="keep plans, reports and tlogs here")
    args = ap.parse_args()
    binary = os.environ.get("ARDUPILOT_SITL")
    if not binary:
        print("set ARDUPILOT_SITL to the arducopter SITL binary", file=sys.stderr)
        return 2
    folder = args.keep or Path(tempfile.mkdtemp(prefix="bench-energy-"))
    folder.mkdir(parents=True, exist_ok=True)
    rows = []
    for seed in range(args.first, args.first + args.scenarios):
        for wind in (False,) if args.calm_only else (False, True):
            row = run(seed, wind, binary, folder, args.speedup)
            rows.append(row)
            print(json.dumps({k: v for k, v in row.items() if k != "per_leg"}), flush=True)
            if args.out:
                args.out.write_text(json.dumps(rows, indent=1))
    print(table(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
