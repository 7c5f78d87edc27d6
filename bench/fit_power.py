"""Fit the power model's terms (planner.power.PowerModel) to SITL flights' battery logs.

Each TLOG is a tlog of `validate-mission --sitl` (BATTERY_STATUS at 10 Hz, GLOBAL_POSITION_INT
at 20 Hz), with the wind it was flown in (SPEED@FROM, 0 for calm). Power = current x
voltage; the airspeed is the ground velocity minus the wind at the sample's height
(planner.wind's boundary layer); the accelerations are the smoothed derivatives of the
velocity. In flight (above 1 m, from 4 s after arming) the model

    P = (P0 (1 + 3 V^2 / U_tip^2) + Pi (sqrt(1 + V^4 / (4 v0^4)) - V^2 / (2 v0^2))^(1/2)
         + k V^3 + c_up max(v_z, 0) + c_down min(v_z, 0)) |a + g| / g

is linear in P0, Pi, k, c_up, c_down for given U_tip and v0: U_tip is fixed (SITL's
motors draw power in proportion to thrust, which cannot tell the blade and induced terms
apart; Zeng et al. 2019 use 120 m/s) and v0 is searched on a grid, least squares for the
rest. The ground terms are the mean power over the take-off overhead after arming and
over the landing detection before the disarm.

    python bench/fit_power.py calm.tlog:0 wind.tlog:6@60 [--tip-speed 120]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from planner.power import GRAVITY_M_S2, PowerModel
from planner.profiles import get_profile
from planner.wind import Wind, parse_wind


def read(path: Path) -> dict[str, np.ndarray | float]:
    """Battery power and motion of a tlog, on the autopilot's clock (s)."""
    from pymavlink import mavutil

    log = mavutil.mavlink_connection(str(path))
    bat, pos = [], []
    arm = disarm = None
    armed = False
    boot = None
    while (m := log.recv_match(type=["BATTERY_STATUS", "GLOBAL_POSITION_INT",
                                     "HEARTBEAT"])) is not None:
        kind = m.get_type()
        if kind == "GLOBAL_POSITION_INT":
            boot = m.time_boot_ms / 1000.0
            pos.append((boot, m.vx / 100, m.vy / 100, m.vz / 100, m.relative_alt / 1000))
        elif boot is None:
            continue
        elif kind == "BATTERY_STATUS":
            bat.append((boot, m.current_battery / 100 * m.voltages[0] / 1000))
        elif m.get_srcComponent() == 1 and m.type == 2:
            now = bool(m.base_mode & 128)
            if now and not armed and arm is None:
                arm = boot
            if armed and not now and disarm is None:
                disarm = boot
            armed = now
    if arm is None or disarm is None:
        raise SystemExit(f"{path}: no arming and disarm in the log")
    b, p = np.array(bat), np.array(pos)
    return {"t": b[:, 0], "power_w": b[:, 1], "pt": p[:, 0], "vn": p[:, 1], "ve": p[:, 2],
            "vd": p[:, 3], "alt": p[:, 4], "arm": arm, "disarm": disarm}


def samples(log: dict[str, np.ndarray | float], wind: Wind) -> dict[str, np.ndarray]:
    """In-flight samples: power, airspeed, climb rate, accelerations."""
    pt = np.asarray(log["pt"])

    def deriv(x: np.ndarray) -> np.ndarray:
        return np.gradient(np.convolve(x, np.ones(5) / 5, "same"), pt)

    t = np.asarray(log["t"])
    at = {k: np.interp(t, pt, np.asarray(log[k])) for k in ("vn", "ve", "vd", "alt")}
    acc = {k: np.interp(t, pt, deriv(np.asarray(log[k]))) for k in ("vn", "ve", "vd")}
    air = np.asarray(wind.air_velocity_en_m_s) * wind.factor_at(np.maximum(at["alt"], 0))[
        :, None]
    v_air = np.hypot(at["ve"] - air[:, 0], at["vn"] - air[:, 1])
    keep = (t > float(log["arm"]) + 4.0) & (t < float(log["disarm"])) & (at["alt"] > 1.0)
    return {"P": np.asarray(log["power_w"])[keep], "V": v_air[keep], "vz": -at["vd"][keep],
            "ah": np.hypot(acc["vn"], acc["ve"])[keep], "az": -acc["vd"][keep]}


def columns(d: dict[str, np.ndarray], tip: float, v0: float) -> np.ndarray:
    v2 = d["V"] ** 2
    x = v2 / (2 * v0 * v0)
    cols = np.stack([1 + 3 * v2 / tip**2, np.sqrt(1 / (np.sqrt(1 + x * x) + x)), d["V"] ** 3,
                     np.maximum(d["vz"], 0), np.minimum(d["vz"], 0)], axis=1)
    return cols * (np.hypot(d["ah"], GRAVITY_M_S2 + d["az"]) / GRAVITY_M_S2)[:, None]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("tlogs", nargs="+", help="TLOG:WIND, WIND as SPEED@FROM or 0")
    ap.add_argument("--tip-speed", type=float, default=120.0)
    args = ap.parse_args()
    logs, parts = [], []
    for arg in args.tlogs:
        path, _, wind_text = arg.rpartition(":")
        log = read(Path(path))
        logs.append(log)
        parts.append(samples(log, parse_wind(wind_text)))
    d = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
    best = None
    for v0 in np.arange(2.0, 20.0, 0.25):
        a = columns(d, args.tip_speed, float(v0))
        x, *_ = np.linalg.lstsq(a, d["P"], rcond=None)
        if (x < 0).any():
            continue
        rms = float(np.sqrt(np.mean((a @ x - d["P"]) ** 2)))
        if best is None or rms < best[0]:
            best = (rms, float(v0), x)
    if best is None:
        print("no fit with non-negative terms", file=sys.stderr)
        return 1
    rms, v0, x = best
    overhead = get_profile("arducopter")
    takeoff, landing = [], []
    for log in logs:
        t, p = np.asarray(log["t"]), np.asarray(log["power_w"])
        for out, a, b in ((takeoff, float(log["arm"]),
                           float(log["arm"]) + overhead.takeoff_overhead_s),
                          (landing, float(log["disarm"]) - overhead.land_detect_s,
                           float(log["disarm"]))):
            tt = np.linspace(a, b, 2000)
            out.append(float(np.trapezoid(np.interp(tt, t, p), tt) / (b - a)))
    model = PowerModel(float(x[0]), float(x[1]), args.tip_speed, v0, float(x[2]),
                       float(x[3]), float(x[4]), float(np.mean(takeoff)),
                       float(np.mean(landing)))
    print(f"{len(d['P'])} samples, rms {rms:.2f} W")
    print(model)
    print("P(V) W:", ", ".join(f"{v:g} m/s {float(model.level_w(v)):.1f}"
                               for v in (0, 2, 4, 6, 8, 10)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
