"""The validation report of `validate-mission`: figures, one self-contained HTML file, JSON.

- `render_figures(validation)` draws the plots (matplotlib, Agg canvas, imported here
  lazily) and returns them as PNG bytes: top view, altitude, speed against c_U, tilt
  and motor commands, and the service timeline.
- `report_data(validation, figures)` is the report as one JSON-ready dict (schema
  planner.validation/1). Numbers are rounded to the precision the HTML shows, so that
  the HTML and the JSON carry the same values.
- `render_html(data)` / `render_json(data)` turn that dict into text; the HTML embeds
  the figures as base64 PNG and needs no network, CSS or script from outside.
- `write_report(path, data)` writes ``path`` (.html) and the .json of the same stem
  beside it, each atomically. It is the only function here that touches disk.
- `validate-mission --runs N`: `montecarlo_report_data(data, montecarlo, figures)` adds a
  `monte_carlo` section (per user P(served in time) with its Wilson interval, the pass
  rate, the flown durations, every run) to the report of the first run, whose verdict
  becomes that of the runs together; `render_montecarlo_figures` draws its plots, and
  `render_html` shows the section above the first run's detail.
"""

from __future__ import annotations

import base64
import dataclasses
import html
import io
import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from planner.files import atomic_write_files
from planner.flight.validate import FlyableMission, Validation
from planner.flown.compare import FlownComparison
from planner.flown.logs import FlownMission
from planner.profiles import VehicleProfile
from planner.wind import Wind, from_air_velocity

if TYPE_CHECKING:
    from planner.flight.montecarlo import MonteCarlo

__all__ = [
    "DECIMALS",
    "FLOWN_SCHEMA",
    "REPORT_SCHEMA",
    "FigurePng",
    "flown_report_data",
    "fmt",
    "json_path_for",
    "montecarlo_report_data",
    "render_figures",
    "render_flown_figures",
    "render_flown_html",
    "render_html",
    "render_json",
    "render_montecarlo_figures",
    "report_data",
    "write_flown_report",
    "write_report",
]

REPORT_SCHEMA = "planner.validation/1"

DECIMALS: dict[str, int] = {
    "time": 2,  # s
    "distance": 1,  # m
    "error": 2,  # m
    "speed": 2,  # m/s
    "accel": 2,  # m/s^2
    "angle": 1,  # deg
    "percent": 1,  # %
    "probability": 3,  # 0..1
    "energy": 2,  # Wh
    "charge": 0,  # mAh
    "power": 0,  # W
}
"""Decimals per kind of number: the JSON is rounded to them and the HTML shows them."""

# colours (Okabe-Ito, readable by colour-blind readers)
_PLANNED = "#0072B2"
_FLOWN = "#E69F00"
_OK = "#009E73"
_BAD = "#D55E00"
_GREY = "#999999"
_SERVICE = "#56B4E9"


@dataclass(frozen=True)
class FigurePng:
    """One figure of the report: a short `name` (HTML id), a title, a caption, PNG bytes."""

    name: str
    title: str
    caption: str
    png: bytes


def fmt(value: float | int | None, kind: str) -> str:
    """A number as the report shows it: `DECIMALS[kind]` decimals, an en dash for None.

    A value that rounds to zero shows as 0, never -0 (a lag of -2 ms is "0.00").
    """
    if value is None:
        return "\u2013"
    return f"{round(float(value), DECIMALS[kind]) + 0.0:.{DECIMALS[kind]}f}"


def _r(value: float | None, kind: str) -> float | None:
    # + 0.0 turns -0.0 into 0.0, so the JSON never says -0.0 either
    return None if value is None else round(float(value), DECIMALS[kind]) + 0.0


def json_path_for(html_path: str | Path) -> Path:
    """The JSON beside an HTML report: report.html -> report.json."""
    return Path(html_path).with_suffix(".json")


# --- figures --------------------------------------------------------------------------

FIGURE_WIDTH_IN = 9.0
"""Every figure of the reports is this wide (inches, at 100 dpi: 900 px), so that they
line up on the page; only their heights differ."""


def _new_figure(height_in: float) -> Any:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(FIGURE_WIDTH_IN, height_in), dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _png(fig: Any) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", metadata={"Software": None})
    return buf.getvalue()


def _legend_above(fig: Any, handles: Sequence[Any], ncol: int) -> None:
    """The legend in a row above the axes, off the data (constrained layout makes room)."""
    fig.legend(handles=list(handles), loc="outside upper center", ncol=ncol, fontsize=8,
               frameon=False)


# point labels stay readable where they cross a path
_LABEL_BOX = {"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none", "alpha": 0.75}


def _keep_inside(fig: Any, ax: Any, labels: Sequence[Any], dx_pt: float = 7.0,
                 dy_pt: float = 6.0) -> None:
    """Move point labels (annotations up and right of their point) that would run out of
    the axes at the right or the top to the left of or below their point, so that every
    label stays inside the axes.

    The axes' limits are only final once the figure is drawn (equal aspect, data
    limits), hence the draw first.
    """
    fig.canvas.draw()
    box = ax.get_window_extent()
    for ann in labels:
        bb = ann.get_window_extent()
        x, y = dx_pt, dy_pt
        if bb.x1 > box.x1:
            ann.set_horizontalalignment("right")
            x = -dx_pt
        if bb.y1 > box.y1:
            ann.set_verticalalignment("top")
            y = -dy_pt
        ann.xyann = (x, y)


def _user_colour(u: Any) -> str:
    if not u.served:
        return _GREY
    return _OK if u.satisfied_flown else _BAD


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(first, last) index pairs of the True stretches of a boolean array."""
    idx = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(np.int8), [0]])))
    return [(int(a), int(b) - 1) for a, b in zip(idx[::2], idx[1::2], strict=True)]


def _shade_hovers(ax: Any, v: Validation) -> None:
    for h in v.mission.trajectory.hovers:
        ax.axvspan(h.start_s, h.end_s, color=_SERVICE, alpha=0.18, lw=0)


def _hold_patch() -> Any:
    from matplotlib.patches import Patch

    return Patch(color=_SERVICE, alpha=0.35, label="planned hold at a user")


def _top_view(v: Validation) -> Any:
    """The top view as a matplotlib Figure (drawn; `_fig_top_view` makes it a PNG)."""
    from matplotlib.lines import Line2D

    m, log = v.mission, v.log
    fig = _new_figure(6.4)
    ax = fig.add_subplot()
    _, pos, _, _ = m.trajectory.sample(0.1)
    ax.plot(log.pos_enu_m[:, 0], log.pos_enu_m[:, 1], "-", color=_FLOWN, lw=2.6, alpha=0.9,
            label="flown (JSBSim)")
    ax.plot(pos[:, 0], pos[:, 1], "--", color=_PLANNED, lw=1.3, label="planned (ruckig)")
    ax.plot(*m.start_enu_m[:2], "s", color="black", ms=9, label="start")
    results = {u.id: u for u in v.users}
    labels = []
    for u in m.users:
        r = results[u.id]
        marker = "o" if u.kind == "ground" else "^"
        colour = _user_colour(r)
        if u.hover_enu_m[:2] != u.enu_m[:2]:
            ax.plot([u.enu_m[0], u.hover_enu_m[0]], [u.enu_m[1], u.hover_enu_m[1]], ":",
                    color=colour, lw=1)
            ax.plot(*u.hover_enu_m[:2], "x", color=colour, ms=7)
        ax.plot(*u.enu_m[:2], marker, ms=11, mfc=colour, mec="black", mew=0.8)
        n = m.order.index(u.id) + 1 if u.id in m.order else None
        label = f"{n}. {u.id}" if n else f"{u.id} (not served)"
        labels.append(ax.annotate(label, u.enu_m[:2], xytext=(7, 6),
                                  textcoords="offset points", fontsize=9, bbox=_LABEL_BOX))
    handles, _ = ax.get_legend_handles_labels()
    handles += [
        Line2D([], [], ls="", marker="o", mfc="white", mec="black", ms=9, label="ground user"),
        Line2D([], [], ls="", marker="^", mfc="white", mec="black", ms=9, label="aerial user"),
        Line2D([], [], ls="", marker="x", color="black", ms=7, label="hover point (aerial)"),
        Line2D([], [], ls="", marker="s", color=_OK, ms=9, label="satisfied when flown"),
        Line2D([], [], ls="", marker="s", color=_BAD, ms=9, label="not satisfied when flown"),
        Line2D([], [], ls="", marker="s", color=_GREY, ms=9, label="not served"),
    ]
    fig.legend(handles=handles, loc="outside right upper", fontsize=8, frameon=False)
    ax.set_aspect("equal", adjustable="datalim")
    ax.margins(0.08)
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.grid(alpha=0.3)
    _keep_inside(fig, ax, labels)
    return fig


def _fig_top_view(v: Validation) -> FigurePng:
    return FigurePng(
        "top-view",
        "Top view",
        "Users by kind (circle ground, triangle aerial), coloured by whether they are "
        "satisfied when flown; planned path dashed, flown path solid.",
        _png(_top_view(v)),
    )


def _fig_altitude(v: Validation) -> FigurePng:
    from matplotlib.lines import Line2D

    log = v.log
    fig = _new_figure(3.6)
    ax = fig.add_subplot()
    _shade_hovers(ax, v)
    ax.plot(log.t_s, log.pos_enu_m[:, 2], "-", color=_FLOWN, lw=2.6, alpha=0.9)
    ax.plot(log.t_s, log.planned_pos_enu_m[:, 2], "--", color=_PLANNED, lw=1.3)
    _legend_above(fig, [Line2D([], [], color=_FLOWN, lw=2.6, label="flown"),
                        Line2D([], [], color=_PLANNED, ls="--", lw=1.3, label="planned"),
                        _hold_patch()], 3)
    ax.set_xlabel("time from mission start (s)")
    ax.set_ylabel("altitude (m)")
    ax.grid(alpha=0.3)
    return FigurePng("altitude", "Altitude", "Altitude over time; shaded: the planned hold "
                     "(hover) at each user.", _png(fig))


def _fig_speed(v: Validation) -> FigurePng:
    log = v.log
    fig = _new_figure(3.6)
    ax = fig.add_subplot()
    _shade_hovers(ax, v)
    ax.plot(log.t_s, np.linalg.norm(log.vel_enu_m_s, axis=1), "-", color=_FLOWN, lw=2.6,
            alpha=0.9, label="flown")
    ax.plot(log.t_s, np.linalg.norm(log.planned_vel_enu_m_s, axis=1), "--", color=_PLANNED,
            lw=1.3, label="planned")
    ax.axhline(v.mission.speed_m_s, color="black", ls="-.", lw=1,
               label=f"c_U {v.mission.speed_m_s:g} m/s")
    ax.axhline(v.envelope.max_speed_m_s, color=_BAD, ls=":", lw=1.4,
               label=f"{v.airframe} envelope {v.envelope.max_speed_m_s:.1f} m/s")
    handles, _ = ax.get_legend_handles_labels()
    _legend_above(fig, [*handles, _hold_patch()], 5)
    ax.set_ylim(bottom=min(0.0, ax.get_ylim()[0]))
    ax.set_xlabel("time from mission start (s)")
    ax.set_ylabel("speed (m/s)")
    ax.grid(alpha=0.3)
    return FigurePng("speed", "Speed", "Speed over time against the cruise speed c_U and the "
                     "airframe's envelope; shaded: the planned hold at each user.", _png(fig))


# one colour per motor (Okabe-Ito), each in its own panel
_MOTOR_COLOURS = ("#0072B2", "#E69F00", "#009E73", "#CC79A7", "#56B4E9", "#D55E00")


def _fig_tilt_motors(v: Validation) -> FigurePng:
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    log = v.log
    n = log.motor_cmd.shape[1]
    fig = _new_figure(2.6 + 1.05 * n)
    axes = fig.subplots(1 + n, 1, sharex=True,
                        gridspec_kw={"height_ratios": [2.2] + [1.0] * n})
    ax_t, motors = axes[0], axes[1:]
    limit = v.limits.max_tilt_deg if v.limits.max_tilt_deg is not None else v.envelope.max_tilt_deg
    ax_t.plot(log.t_s, log.tilt_deg, color=_FLOWN, lw=1.1)
    ax_t.axhline(limit, color=_BAD, ls="--", lw=1.2)
    ax_t.set_ylim(0.0, 1.12 * max(limit, float(np.max(log.tilt_deg, initial=0.0))))
    ax_t.set_ylabel("tilt (deg)")
    ax_t.grid(alpha=0.3)
    for k, ax in enumerate(motors):
        ax.plot(log.t_s, log.motor_cmd[:, k], lw=1.0, color=_MOTOR_COLOURS[k % 6])
        ax.set_ylim(-0.04, 1.04)
        ax.set_yticks([0.0, 0.5, 1.0])
        ax.set_ylabel(f"motor {k + 1}", fontsize=9)
        ax.grid(alpha=0.3)
    step_s = float(log.t_s[1] - log.t_s[0]) if len(log.t_s) > 1 else 0.05
    for a, b in _runs(np.asarray(log.saturated, bool)):
        for ax in axes:
            ax.axvspan(log.t_s[a] - step_s, log.t_s[b], color=_BAD, alpha=0.25, lw=0)
    motors[-1].set_xlabel("time from mission start (s)")
    _legend_above(fig, [
        Line2D([], [], color=_FLOWN, lw=1.1, label="tilt of the thrust axis"),
        Line2D([], [], color=_BAD, ls="--", lw=1.2, label=f"tilt limit {limit:g} deg"),
        Patch(color=_BAD, alpha=0.25, label="a motor limit changed the allocation"),
    ], 3)
    return FigurePng("tilt-motors", "Tilt and motor commands",
                     f"Tilt of the thrust axis against its limit, and below it the throttle "
                     f"command (0 to 1) of each of the {n} motors in a panel of its own; red "
                     "bands: a motor limit changed the allocation (saturation).", _png(fig))


def _fig_timeline(v: Validation) -> FigurePng:
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    m = v.mission
    results = {u.id: u for u in v.users}
    served = [results[i] for i in m.order]
    others = [u for u in v.users if not u.served]
    rows = served + others
    fig = _new_figure(1.5 + 0.6 * len(rows))
    ax = fig.add_subplot()
    legs_to = {lg.to_id: lg for lg in v.check.legs if lg.kind == "cruise"}
    prev_planned = 0.0
    prev_flown = 0.0
    right = 0.0
    for y, u in enumerate(rows):
        if u.served and u.planned_arrive_s is not None and u.planned_done_s is not None:
            ax.broken_barh([(prev_planned, u.planned_arrive_s - prev_planned)], (y - 0.38, 0.34),
                           color=_PLANNED, alpha=0.35)
            ax.broken_barh([(u.planned_arrive_s, u.planned_done_s - u.planned_arrive_s)],
                           (y - 0.38, 0.34), color=_PLANNED)
            prev_planned = u.planned_done_s
            right = max(right, u.planned_done_s)
            lg = legs_to.get(u.id)
            if u.flown_arrive_s is not None and u.flown_done_s is not None:
                # the first flight includes take-off and climb, as planned; later ones
                # leave when the plan leaves or when the vehicle arrived, whichever is later
                start = prev_flown
                if y > 0 and lg is not None:
                    start = lg.flown_start_s
                ax.broken_barh([(start, u.flown_arrive_s - start)], (y + 0.04, 0.34),
                               color=_FLOWN, alpha=0.35)
                ax.broken_barh([(u.flown_arrive_s, u.flown_done_s - u.flown_arrive_s)],
                               (y + 0.04, 0.34), color=_FLOWN)
                prev_flown = u.flown_done_s
                right = max(right, u.flown_done_s)
        # the deadline's value goes with the user's name, off the bars: no two labels
        # can meet, however close the deadlines of neighbouring rows are
        ax.plot([u.endurance_s, u.endurance_s], [y - 0.45, y + 0.45], color=_user_colour(u),
                lw=2.5)
        right = max(right, u.endurance_s)
    _legend_above(fig, [
        Patch(color=_PLANNED, alpha=0.35, label="planned flight"),
        Patch(color=_PLANNED, label="planned hold"),
        Patch(color=_FLOWN, alpha=0.35, label="flown flight"),
        Patch(color=_FLOWN, label="flown hold"),
        Line2D([], [], color=_OK, lw=2.5, label="deadline, met when flown"),
        Line2D([], [], color=_BAD, lw=2.5, label="deadline, missed when flown"),
        Line2D([], [], color=_GREY, lw=2.5, label="deadline of a user not served"),
    ], 4)
    ax.set_yticks(range(len(rows)))
    ax.set_yticklabels(
        [f"{k + 1}. {u.id}\ndeadline {u.endurance_s:g} s" for k, u in enumerate(served)]
        + [f"{u.id} (not served)\ndeadline {u.endurance_s:g} s" for u in others],
        fontsize=9)
    ax.set_ylim(len(rows) - 0.5, -0.5)  # the first served on top
    ax.set_xlabel("time from mission start (s)")
    ax.set_xlim(0.0, 1.03 * right if right > 0 else 1.0)
    ax.grid(axis="x", alpha=0.3)
    return FigurePng("timeline", "Service timeline",
                     "Flight and hold per user, planned (upper bar) and flown (lower bar), "
                     "with each user's endurance time (deadline, the vertical bar and the "
                     "value under its name), green when the flown hold ends in time.",
                     _png(fig))


def _fig_battery(mission: FlyableMission) -> FigurePng | None:
    """The planned battery over the mission (issue 22): the charge left (% of the
    battery, with its reserve) or, without a battery, the energy used (Wh); each user's
    hold shaded. None when the profile has no power model."""
    from planner.energy import energy_curve, trajectory_energy

    power = mission.profile.power
    if power is None:
        return None
    items = trajectory_energy(mission.trajectory, power)
    t, used = energy_curve(mission.trajectory, power, items)
    fig = _new_figure(3.2)
    ax = fig.add_subplot()
    for it in items:
        if it.kind == "hover":
            ax.axvspan(it.start_s, it.end_s, color=_PLANNED, alpha=0.12, lw=0)
    b = mission.battery
    if b is None:
        ax.plot(t, used, "-", color=_PLANNED, lw=2.0, label="planned energy used")
        ax.set_ylabel("energy used (Wh)")
        caption = (f"Energy the power model predicts ({used[-1]:.2f} Wh to the disarm; no "
                   "battery given); shaded: the holds.")
    else:
        left = 100.0 * (1.0 - used / b.capacity_wh)
        ax.plot(t, left, "-", color=_PLANNED, lw=2.0, label="planned charge left")
        ax.axhline(b.reserve_pct, color=_BAD, ls="--", lw=1.3, label="reserve")
        ax.set_ylim(0.0, 100.0)
        ax.set_ylabel("battery left (%)")
        caption = (f"Battery over the mission as planned: {b.mah(used[-1]):.0f} of "
                   f"{b.capacity_mah:.0f} mAh used, {left[-1]:.1f} % left at the disarm "
                   f"(reserve {b.reserve_pct:g} %); shaded: the holds.")
    handles, _ = ax.get_legend_handles_labels()
    _legend_above(fig, [*handles, _hold_patch()], 3)
    ax.set_xlim(0.0, float(t[-1]))
    ax.set_xlabel("time from mission start (s)")
    ax.grid(alpha=0.3)
    return FigurePng("battery", "Battery", caption, _png(fig))


def render_figures(validation: Validation) -> list[FigurePng]:
    """All figures of the report as PNG (matplotlib's Agg canvas; no pyplot, no display)."""
    figures = [
        _fig_top_view(validation),
        _fig_altitude(validation),
        _fig_speed(validation),
        _fig_tilt_motors(validation),
        _fig_timeline(validation),
    ]
    battery = _fig_battery(validation.mission)
    return figures if battery is None else [*figures, battery]


# --- the data -------------------------------------------------------------------------


def _profile_dict(p: VehicleProfile) -> dict[str, Any]:
    return {
        "name": p.name,
        "airframe": p.airframe,
        "max_speed_m_s": _r(p.max_speed_m_s, "speed"),
        "max_accel_m_s2": _r(p.max_accel_m_s2, "accel"),
        "max_jerk_m_s3": p.max_jerk_m_s3,
        "climb_speed_m_s": _r(p.climb_speed_m_s, "speed"),
        "descent_speed_m_s": _r(p.descent_speed_m_s, "speed"),
        "vertical_accel_m_s2": _r(p.vertical_accel_m_s2, "accel"),
        "vertical_jerk_m_s3": p.vertical_jerk_m_s3,
    }


def _origin_dict(m: FlyableMission) -> dict[str, float] | None:
    """Where ENU (0, 0, 0) is: degrees to 7 decimals (1 cm), as the HTML shows them."""
    o = m.origin
    return None if o is None else {"lat_deg": round(o.lat_deg, 7),
                                   "lon_deg": round(o.lon_deg, 7),
                                   "alt_amsl_m": round(o.alt_amsl_m, 2)}


def motor_energy_data(v: Validation) -> dict[str, Any]:
    """The JSBSim check's own motor energy: per planned leg and hold (the vehicle
    follows the plan's clock) and in all, from the model's motor power (`FlightLog.
    motor_power_w`); `available` false (and `why`) when the model gives none."""
    from planner.flight.simulate import motor_energy_wh

    log = v.log
    if log.motor_power_w is None or len(log.t_s) < 2:
        return {"available": False,
                "why": f"the {v.airframe} model gives no motor current and throttle "
                       "position (JSBSim brushless DC motor properties)"}
    spans: list[tuple[str, str, float, float]] = []
    legs = v.check.legs
    for k, lg in enumerate(legs):
        spans.append((lg.label, lg.kind, lg.planned_start_s, lg.planned_end_s))
        nxt = legs[k + 1].planned_start_s if k + 1 < len(legs) else None
        if nxt is not None and nxt - lg.planned_end_s > 1e-6:
            spans.append((f"hold at {lg.to_id}", "hover", lg.planned_end_s, nxt))
    segments = []
    for label, kind, a, b in spans:
        wh = motor_energy_wh(log, a, b) or 0.0
        segments.append({"label": label, "kind": kind, "start_s": _r(a, "time"),
                         "end_s": _r(b, "time"), "wh": _r(wh, "energy"),
                         "mean_power_w": _r(3600.0 * wh / (b - a), "power") if b > a
                         else None})
    end = min(float(log.t_s[-1]), v.mission.trajectory.duration_s)  # not the hold after
    total = motor_energy_wh(log, float(log.t_s[0]), end) or 0.0
    return {"available": True,
            "source": "JSBSim brushless DC motors: sum of maxvolts x throttle position x "
                      "current (no battery modelled)",
            "flown_wh": _r(total, "energy"), "to_s": _r(end, "time"),  # from the start
            "mean_power_w": _r(3600.0 * total / end, "power") if end > 0 else None,
            "segments": segments}


def report_data(
    validation: Validation,
    figures: Sequence[FigurePng] = (),
    *,
    input_path: str | None = None,
    requested_profile: VehicleProfile | None = None,
    margin: float | None = None,
) -> dict[str, Any]:
    """The report as a JSON-ready dict (schema planner.validation/1).

    `requested_profile` and `margin` describe a --within-envelope run (the profile
    before the caps, the share of the envelope used). Numbers are rounded to
    `DECIMALS`; the figures go in as base64 PNG.
    """
    v = validation
    m, ck, env, lim, log = v.mission, v.check, v.envelope, v.limits, v.log
    tilt_limit = lim.max_tilt_deg if lim.max_tilt_deg is not None else env.max_tilt_deg
    turb = log.turbulence
    return {
        "schema": REPORT_SCHEMA,
        "input": input_path if input_path is not None else m.source,
        "scenario": m.source,
        "verdict": v.verdict,
        "reasons": list(v.reasons),
        "envelope_reasons": list(v.envelope_reasons),
        "hint": v.hint,
        "notes": list(v.notes),
        "airframe": v.airframe,
        "algorithm": m.algorithm,
        "end": m.end,
        "origin": _origin_dict(m),
        "profile": _profile_dict(m.profile),
        "within_envelope": None
        if requested_profile is None
        else {"margin": margin, "requested_profile": _profile_dict(requested_profile)},
        "conditions": {
            "wind": dict(vars(dataclasses.replace(
                from_air_velocity(log.wind_enu_m_s[0], log.wind_enu_m_s[1], log.wind_height_m),
                turbulence_m_s=0.0 if log.gusts is None else log.gusts.sigma_m_s))),
            "planned_wind": dict(vars(m.wind)),
            "wind_enu_m_s": [float(c) for c in log.wind_enu_m_s],
            "wind_height_m": log.wind_height_m,
            "turbulence": None
            if turb is None
            else {
                "wind_20ft_m_s": _r(turb.wind_20ft_m_s, "speed"),
                "severity": turb.severity,
                "seed": turb.seed,
            },
        },
        "limits": {
            "max_tilt_deg": tilt_limit,
            "tilt_margin_deg": lim.tilt_margin_deg,
            "max_tilt_excess_s": lim.max_tilt_excess_s,
            "max_saturation_s": lim.max_saturation_s,
            "max_tracking_error_m": lim.max_tracking_error_m,
            "leg_time_tolerance": lim.leg_time_tolerance,
            "leg_time_slack_s": lim.leg_time_slack_s,
            "arrival_radius_m": lim.arrival_radius_m,
            "arrival_speed_m_s": lim.arrival_speed_m_s,
            # the hover circle in force: FlightLimits' None means the arrival radius
            "hover_radius_m": lim.hover_radius_m
            if lim.hover_radius_m is not None
            else lim.arrival_radius_m,
        },
        "envelope": {
            "airframe": env.airframe,
            "mass_kg": round(env.mass_kg, 3),
            "max_tilt_deg": env.max_tilt_deg,
            "max_speed_m_s": _r(env.max_speed_m_s, "speed"),
            "max_accel_m_s2": _r(env.max_accel_m_s2, "accel"),
            "max_climb_speed_m_s": _r(env.max_climb_speed_m_s, "speed"),
            "max_climb_accel_m_s2": _r(env.max_climb_accel_m_s2, "accel"),
            "thrust_to_weight": round(env.thrust_to_weight, 2),
            "hover_throttle": round(env.hover_throttle, 3),
            "speed_limited_by": env.speed_limited_by,
        },
        "key": {
            "users_total": len(v.users),
            "users_served": len(m.order),
            "satisfied_planned": v.satisfied_planned,
            "satisfied_flown": v.satisfied_flown,
            "speed_c_u_m_s": _r(m.speed_m_s, "speed"),
            "planned_duration_s": _r(m.trajectory.duration_s, "time"),
            "flown_duration_s": _r(v.flown_duration_s, "time"),
            "tracking_error_max_m": _r(ck.tracking_error_max_m, "error"),
            "tracking_error_rms_m": _r(ck.tracking_error_rms_m, "error"),
            "max_tilt_deg": _r(ck.max_tilt_deg, "angle"),
            "longest_tilt_excess_s": _r(ck.longest_tilt_excess_s, "time"),
            "saturation_share_pct": _r(100.0 * ck.saturation_share, "percent"),
            "longest_saturation_s": _r(ck.longest_saturation_s, "time"),
            "max_speed_m_s": _r(ck.max_speed_m_s, "speed"),
            "planned_max_speed_m_s": _r(ck.planned_max_speed_m_s, "speed"),
            "planned_max_accel_m_s2": _r(ck.planned_max_accel_m_s2, "accel"),
        },
        "legs": [
            {
                "index": lg.index,
                "label": lg.label,  # as a person names it: "leg start -> cafe", "landing"
                "kind": lg.kind,
                "from": lg.from_id,
                "to": lg.to_id,
                "distance_m": _r(lg.distance_m, "distance"),
                "planned_start_s": _r(lg.planned_start_s, "time"),
                "planned_s": _r(lg.planned_s, "time"),
                "flown_s": _r(lg.flown_s, "time"),
                "lag_s": _r(lg.lag_s, "time"),
                "status": lg.status,
            }
            for lg in v.legs
        ],
        "motor_energy": motor_energy_data(v),
        "users": [
            {
                "id": u.id,
                "kind": u.kind,
                "served": u.served,
                "position": m.order.index(u.id) + 1 if u.served else None,
                "endurance_s": _r(u.endurance_s, "time"),
                "data_s": _r(u.data_s, "time"),  # what the data needs (eq. (10))
                "hold_s": _r(u.hold_s, "time"),  # what the autopilot is commanded, flown
                "planned_arrive_s": _r(u.planned_arrive_s, "time"),
                "planned_done_s": _r(u.planned_done_s, "time"),
                "flown_arrive_s": _r(u.flown_arrive_s, "time"),
                "flown_done_s": _r(u.flown_done_s, "time"),
                "flown_margin_s": _r(u.flown_margin_s, "time"),
                "satisfied_planned": u.satisfied_planned,
                "satisfied_flown": u.satisfied_flown,
            }
            for u in v.users
        ],
        "figures": [
            {
                "name": f.name,
                "title": f.title,
                "caption": f.caption,
                "png_base64": base64.b64encode(f.png).decode("ascii"),
            }
            for f in figures
        ],
    }


def render_json(data: Mapping[str, Any]) -> str:
    """The report dict as JSON text (ends with a newline)."""
    return json.dumps(data, indent=2, allow_nan=False) + "\n"


# --- HTML -----------------------------------------------------------------------------

_CSS = """
:root { --ok: #1a7f37; --bad: #cf222e; --muted: #57606a; --line: #d0d7de; }
* { box-sizing: border-box; }
body { font: 15px/1.45 system-ui, -apple-system, "Segoe UI", Roboto, sans-serif;
       margin: 0; color: #1f2328; background: #f6f8fa; }
main { max-width: 1100px; margin: 0 auto; padding: 24px; }
header { background: white; border: 1px solid var(--line); border-radius: 10px;
         padding: 20px 24px; margin-bottom: 20px; }
header h1 { font-size: 18px; margin: 0 0 6px 0; font-weight: 600; }
.verdict { font-size: 56px; font-weight: 800; letter-spacing: 2px; margin: 4px 0; }
.verdict.pass { color: var(--ok); } .verdict.fail { color: var(--bad); }
.sub { color: var(--muted); }
section { background: white; border: 1px solid var(--line); border-radius: 10px;
          padding: 16px 24px; margin-bottom: 20px; }
h2 { font-size: 17px; margin: 4px 0 12px 0; }
.cards { display: grid; grid-template-columns: repeat(auto-fill, minmax(200px, 1fr));
         gap: 12px; }
.card { border: 1px solid var(--line); border-radius: 8px; padding: 10px 14px; }
.card .label { color: var(--muted); font-size: 13px; }
.card .value { font-size: 24px; font-weight: 700; }
.card .detail { color: var(--muted); font-size: 13px; }
.card.bad .value { color: var(--bad); }
ul.reasons li { color: var(--bad); margin-bottom: 4px; }
.hint { background: #fff8c5; border: 1px solid #d4a72c; border-radius: 8px;
        padding: 10px 14px; margin-top: 10px; }
table { border-collapse: collapse; width: 100%; font-size: 14px; }
th, td { border-bottom: 1px solid var(--line); padding: 5px 8px; text-align: left; }
th { background: #f6f8fa; font-weight: 600; }
td.num, th.num { text-align: right; font-variant-numeric: tabular-nums; }
td.ok { color: var(--ok); font-weight: 600; } td.bad { color: var(--bad); font-weight: 600; }
td.muted { color: var(--muted); }
figure { margin: 0 0 22px 0; } figure img { max-width: 100%; height: auto;
         border: 1px solid var(--line); border-radius: 6px; }
figcaption { color: var(--muted); font-size: 13px; margin-top: 4px; }
footer { color: var(--muted); font-size: 12px; text-align: center; padding: 8px; }
"""


def _e(text: Any) -> str:
    return html.escape(str(text), quote=True)


def _num(key: str, value: float | int | None, kind: str, cls: str = "num") -> str:
    """A table cell holding a number, tagged with its JSON path (data-key)."""
    return f'<td class="{cls}" data-key="{_e(key)}">{_e(fmt(value, kind))}</td>'


def _span(key: str, value: float | int | None, kind: str) -> str:
    return f'<span data-key="{_e(key)}">{_e(fmt(value, kind))}</span>'


def _card(label: str, value_html: str, detail_html: str = "", bad: bool = False) -> str:
    cls = "card bad" if bad else "card"
    return (
        f'<div class="{cls}"><div class="label">{_e(label)}</div>'
        f'<div class="value">{value_html}</div><div class="detail">{detail_html}</div></div>'
    )


def _conditions_text(data: Mapping[str, Any]) -> str:
    wind = Wind(**data["conditions"]["wind"])
    turb = data["conditions"]["turbulence"]
    parts = ["still air" if wind.calm else f"wind {wind.describe()}"]
    planned = Wind(**data["conditions"]["planned_wind"])
    if planned != wind:
        parts.append(f"planned in {planned.describe()}")
    if turb is not None:
        parts.append(f"Dryden turbulence W20 {turb['wind_20ft_m_s']:g} m/s, severity "
                     f"{turb['severity']}, seed {turb['seed']}")
    return "; ".join(parts)


def _html_header(data: Mapping[str, Any]) -> str:
    p = data["profile"]
    verdict = data["verdict"]
    within = data["within_envelope"]
    extra = ""
    if within is not None:
        req = within["requested_profile"]
        extra = (f" &middot; planned within {100 * within['margin']:g} % of the envelope "
                 f"(requested c_U {req['max_speed_m_s']:g} m/s)")
    c_u = _span("key.speed_c_u_m_s", data["key"]["speed_c_u_m_s"], "speed")
    return (
        f"<header><h1>Flight validation &mdash; {_e(data['input'])}</h1>"
        f'<div class="verdict {_e(verdict)}" data-key="verdict">{_e(verdict.upper())}</div>'
        f'<div class="sub">JSBSim airframe <b>{_e(data["airframe"])}</b> &middot; profile '
        f'<b>{_e(p["name"])}</b> &middot; c_U {c_u} m/s'
        f" &middot; {_e(_conditions_text(data))}{extra}</div></header>"
    )


def _html_reasons(data: Mapping[str, Any]) -> str:
    out = ["<section><h2>Verdict</h2>"]
    if data["reasons"]:
        out.append(f"<p>The mission <b>fails</b> for {len(data['reasons'])} reason(s):</p>")
        out.append('<ul class="reasons">')
        out += [f"<li>{_e(r)}</li>" for r in data["reasons"]]
        out.append("</ul>")
    else:
        out.append("<p>The mission <b>passes</b>: every leg arrived, no user lost its "
                   "deadline when flown, and tilt, saturation and tracking stayed within "
                   "the limits.</p>")
    if data["hint"]:
        out.append(f'<div class="hint"><b>Hint:</b> {_e(data["hint"])}</div>')
    if data["notes"]:
        out.append('<p class="sub">Notes: ' + "; ".join(_e(n) for n in data["notes"]) + "</p>")
    out.append("</section>")
    return "".join(out)


def _html_cards(data: Mapping[str, Any]) -> str:
    k, lim, env = data["key"], data["limits"], data["envelope"]
    lost = k["satisfied_flown"] < k["satisfied_planned"]
    cards = [
        _card("users satisfied when flown",
              f'<span data-key="key.satisfied_flown">{k["satisfied_flown"]}</span> / '
              f'<span data-key="key.users_total">{k["users_total"]}</span>',
              f'planned <span data-key="key.satisfied_planned">{k["satisfied_planned"]}</span>'
              f', served <span data-key="key.users_served">{k["users_served"]}</span>', lost),
        _card("mission duration",
              _span("key.flown_duration_s", k["flown_duration_s"], "time")
              + (" s" if k["flown_duration_s"] is not None else " (last leg never arrived)"),
              "flown (last arrival); planned "
              + _span("key.planned_duration_s", k["planned_duration_s"], "time") + " s",
              k["flown_duration_s"] is None),
        _card("tracking error max", _span("key.tracking_error_max_m", k["tracking_error_max_m"],
                                          "error") + " m",
              "RMS " + _span("key.tracking_error_rms_m", k["tracking_error_rms_m"], "error")
              + f" m; limit {lim['max_tracking_error_m']:g} m",
              k["tracking_error_max_m"] > lim["max_tracking_error_m"]),
        _card("highest tilt", _span("key.max_tilt_deg", k["max_tilt_deg"], "angle") + " deg",
              f"limit {lim['max_tilt_deg']:g} deg; above "
              f"{lim['max_tilt_deg'] + lim['tilt_margin_deg']:g} deg for at most "
              f"{lim['max_tilt_excess_s']:g} s at a stretch",
              k["longest_tilt_excess_s"] > lim["max_tilt_excess_s"]),
        _card("motors saturated",
              _span("key.saturation_share_pct", k["saturation_share_pct"], "percent") + " %",
              "longest " + _span("key.longest_saturation_s", k["longest_saturation_s"], "time")
              + f" s; limit {lim['max_saturation_s']:g} s at a stretch",
              k["longest_saturation_s"] > lim["max_saturation_s"]),
        _card("highest speed", _span("key.max_speed_m_s", k["max_speed_m_s"], "speed")
              + " m/s", "planned " + _span("key.planned_max_speed_m_s",
                                           k["planned_max_speed_m_s"], "speed")
              + " m/s; envelope " + _span("envelope.max_speed_m_s", env["max_speed_m_s"],
                                          "speed") + " m/s",
              bool(data["envelope_reasons"])),
    ]
    return '<section><h2>Key numbers</h2><div class="cards">' + "".join(cards) + "</div></section>"


def _flag(ok: bool, yes: str = "yes", no: str = "no") -> str:
    return f'<td class="ok">{yes}</td>' if ok else f'<td class="bad">{no}</td>'


def _html_users(data: Mapping[str, Any]) -> str:
    head = ("<tr><th>#</th><th>user</th><th>kind</th>"
            '<th class="num">endurance s</th><th class="num">data s</th>'
            '<th class="num">hold s</th>'
            '<th class="num">planned arrival s</th><th class="num">planned done s</th>'
            '<th class="num">flown arrival s</th><th class="num">flown done s</th>'
            '<th class="num">flown margin s</th><th>satisfied planned</th>'
            "<th>satisfied flown</th></tr>")
    rows = []
    users = sorted(enumerate(data["users"]),
                   key=lambda iu: (iu[1]["position"] is None, iu[1]["position"] or 0, iu[0]))
    for i, u in users:
        key = f"users.{i}"
        cells = [
            f"<td>{u['position'] if u['served'] else ''}</td>",
            f'<td data-key="{key}.id">{_e(u["id"])}</td>',
            f"<td>{_e(u['kind'])}</td>",
            _num(f"{key}.endurance_s", u["endurance_s"], "time"),
            _num(f"{key}.data_s", u.get("data_s"), "time"),
            # reports written before data_s called the hold service_s
            _num(f"{key}.hold_s" if "hold_s" in u else f"{key}.service_s",
                 u.get("hold_s", u.get("service_s")), "time"),
            _num(f"{key}.planned_arrive_s", u["planned_arrive_s"], "time"),
            _num(f"{key}.planned_done_s", u["planned_done_s"], "time"),
            _num(f"{key}.flown_arrive_s", u["flown_arrive_s"], "time"),
            _num(f"{key}.flown_done_s", u["flown_done_s"], "time"),
            _num(f"{key}.flown_margin_s", u["flown_margin_s"], "time"),
        ]
        if u["served"]:
            cells.append(_flag(u["satisfied_planned"]))
            cells.append(_flag(u["satisfied_flown"]))
        else:
            cells.append('<td class="muted" colspan="2">not served</td>')
        rows.append("<tr>" + "".join(cells) + "</tr>")
    lim = data["limits"]
    return ("<section><h2>Users</h2><p class=\"sub\">Flown arrival: the first time within "
            f"{lim['arrival_radius_m']:g} m of the hover point and below "
            f"{lim['arrival_speed_m_s']:g} m/s (at the point and at rest); the planned "
            "arrival comes after the waypoint overhead. From its arrival to the hover's "
            f"planned end the vehicle must stay within {_hover_radius(lim):g} m of the point. "
            "Data s: the transmission time the user's data needs; hold s: the hold the "
            "autopilot is commanded and flies, which covers it (ArduPilot: whole seconds). "
            "Flown done = flown arrival + hold; satisfied when done by the endurance "
            "time.</p><table>"
            + head + "".join(rows) + "</table></section>")


def _hover_radius(lim: Mapping[str, Any]) -> float:
    """The hover circle (m); reports written before it was in the JSON used the arrival
    radius."""
    return float(lim.get("hover_radius_m", lim["arrival_radius_m"]))


def _leg_name(lg: Mapping[str, Any]) -> str:
    """A leg's label; reports written before labels named it by kind and ends."""
    return str(lg.get("label") or f"{lg['kind']} {lg['from']} -> {lg['to']}")


def _html_legs(data: Mapping[str, Any]) -> str:
    lim = data["limits"]
    head = ("<tr><th>#</th><th>leg</th>"
            '<th class="num">distance m</th><th class="num">planned start s</th>'
            '<th class="num">planned s</th><th class="num">flown s</th>'
            '<th class="num">lag s</th><th>status</th></tr>')
    rows = []
    for i, lg in enumerate(data["legs"]):
        key = f"legs.{i}"
        status = lg["status"]
        cls = "bad" if status in ("late", "not arrived") else ("ok" if status == "ok" else "")
        rows.append(
            "<tr>"
            f"<td>{lg['index'] + 1}</td>"
            + (f'<td data-key="{key}.label">' if "label" in lg else "<td>")
            + f"{_e(_leg_name(lg))}</td>"
            + _num(f"{key}.distance_m", lg["distance_m"], "distance")
            + _num(f"{key}.planned_start_s", lg["planned_start_s"], "time")
            + _num(f"{key}.planned_s", lg["planned_s"], "time")
            + _num(f"{key}.flown_s", lg["flown_s"], "time")
            + _num(f"{key}.lag_s", lg["lag_s"], "time")
            + f'<td class="{cls}" data-key="{key}.status">{_e(status)}</td></tr>'
        )
    return (
        "<section><h2>Legs: planned (ruckig) and flown</h2><p class=\"sub\">Arrival: "
        f"within {lim['arrival_radius_m']:g} m of the leg's end point and below "
        f"{lim['arrival_speed_m_s']:g} m/s. The same test times the plan and the flight, so "
        "flown s runs to the same moment of the stop as planned s; lag = when the vehicle "
        "passed the test &minus; when the plan did. A leg is late (a failure) when flown "
        f"slower than planned by more than {100 * lim['leg_time_tolerance']:g} % and "
        f"{lim['leg_time_slack_s']:g} s; early legs are shown, no failure.</p><table>"
        + head + "".join(rows) + "</table></section>"
    )


def _html_where(origin: Mapping[str, Any] | None) -> str:
    """The line under the top view: where its east 0, north 0 is, and a link to the map
    (for a person to open; the page itself loads nothing)."""
    if origin is None:
        return ""
    lat, lon = origin["lat_deg"], origin["lon_deg"]
    osm = (f"https://www.openstreetmap.org/?mlat={lat:.6f}&mlon={lon:.6f}"
           f"#map=17/{lat:.6f}/{lon:.6f}")
    return (f'<p class="where">East 0, north 0 of the top view (the origin) is at latitude '
            f'<span data-key="origin.lat_deg">{lat}</span>, longitude '
            f'<span data-key="origin.lon_deg">{lon}</span> '
            f"({abs(lat):.6f}° {'N' if lat >= 0 else 'S'}, "
            f"{abs(lon):.6f}° {'E' if lon >= 0 else 'W'}), {origin['alt_amsl_m']:g} m AMSL: "
            f'<a href="{_e(osm)}">open it on OpenStreetMap</a>.</p>')


def _html_figures(data: Mapping[str, Any]) -> str:
    out = ["<section><h2>Figures</h2>"]
    for f in data["figures"]:
        out.append(
            f'<figure id="fig-{_e(f["name"])}"><h3>{_e(f["title"])}</h3>'
            f'<img src="data:image/png;base64,{f["png_base64"]}" alt="{_e(f["title"])}">'
            + (_html_where(data.get("origin")) if f["name"] == "top-view" else "")
            + f"<figcaption>{_e(f['caption'])}</figcaption></figure>"
        )
    out.append("</section>")
    return "".join(out)


def _html_details(data: Mapping[str, Any]) -> str:
    env, p = data["envelope"], data["profile"]
    rows = [
        ("airframe", _e(env["airframe"])),
        ("mass", f"{env['mass_kg']:g} kg; thrust-to-weight {env['thrust_to_weight']:g}; "
                 f"hover throttle {env['hover_throttle']:g}"),
        ("envelope speed",
         _span("envelope.max_speed_m_s", env["max_speed_m_s"], "speed")
         + f" m/s at {env['max_tilt_deg']:g} deg tilt (limited by {_e(env['speed_limited_by'])})"),
        ("envelope acceleration",
         _span("envelope.max_accel_m_s2", env["max_accel_m_s2"], "accel") + " m/s^2 horizontal; "
         + _span("envelope.max_climb_accel_m_s2", env["max_climb_accel_m_s2"], "accel")
         + " m/s^2 up"),
        ("envelope climb", _span("envelope.max_climb_speed_m_s", env["max_climb_speed_m_s"],
                                 "speed") + " m/s at full thrust"),
        ("profile flown", f"{_e(p['name'])}: {p['max_speed_m_s']:g} m/s, "
                          f"{p['max_accel_m_s2']:g} m/s^2, jerk {p['max_jerk_m_s3']:g} m/s^3; "
                          f"climb {p['climb_speed_m_s']:g} m/s, descent "
                          f"{p['descent_speed_m_s']:g} m/s, vertical "
                          f"{p['vertical_accel_m_s2']:g} m/s^2"),
        ("arrival test", _arrival_text(data["limits"])),
        ("mission end", _e(data["end"])),
        ("solver", _e(data["algorithm"] or "\u2013")),
        ("scenario", _e(data["scenario"])),
    ]
    body = "".join(f"<tr><th>{_e(k)}</th><td>{v}</td></tr>" for k, v in rows)
    return f"<section><h2>Airframe, envelope and profile</h2><table>{body}</table></section>"


def _arrival_text(lim: Mapping[str, Any]) -> str:
    return (f"within {lim['arrival_radius_m']:g} m and below {lim['arrival_speed_m_s']:g} m/s;"
            f" hover circle {_hover_radius(lim):g} m; a leg is late beyond "
            f"{100 * lim['leg_time_tolerance']:g} % and {lim['leg_time_slack_s']:g} s; "
            f"tracking error up to {lim['max_tracking_error_m']:g} m")


def render_html(data: Mapping[str, Any]) -> str:
    """The report as one self-contained HTML page (inline CSS, figures as base64 PNG).

    Numbers carry a ``data-key`` attribute with their path in the JSON
    (e.g. ``legs.2.flown_s``) and are shown with `fmt`.
    """
    title = f"{data['verdict'].upper()} - flight validation - {data['input']}"
    mc = data.get("monte_carlo")
    if mc is None:
        top = _html_header(data) + _html_reasons(data)
    else:
        title = f"{data['verdict'].upper()} - Monte Carlo flight validation - {data['input']}"
        top = _html_montecarlo_top(data)
    return (
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
        '<meta name="viewport" content="width=device-width, initial-scale=1">'
        f"<title>{_e(title)}</title><style>{_CSS}</style></head><body><main>"
        + top
        + _html_cards(data)
        + _html_users(data)
        + _html_legs(data)
        + _html_motor_energy(data.get("motor_energy"))
        + _html_figures(data)
        + _html_details(data)
        + f"<footer>validate-mission &middot; {_e(data['schema'])} &middot; the JSON beside "
        "this file holds the same numbers</footer></main></body></html>\n"
    )


def _html_motor_energy(en: Mapping[str, Any] | None) -> str:
    """The JSBSim check's motor energy: per planned leg and hold, and in all."""
    if en is None:
        return ""
    if not en["available"]:
        return f"<section><h2>Motor energy</h2><p>{_e(en['why'])}.</p></section>"
    rows = "".join(
        f"<tr><td>{_e(sg['label'])}</td><td>{_e(sg['kind'])}</td>"
        + _num(f"motor_energy.segments.{i}.start_s", sg["start_s"], "time")
        + _num(f"motor_energy.segments.{i}.end_s", sg["end_s"], "time")
        + _num(f"motor_energy.segments.{i}.wh", sg["wh"], "energy")
        + _num(f"motor_energy.segments.{i}.mean_power_w", sg["mean_power_w"], "power")
        + "</tr>" for i, sg in enumerate(en["segments"]))
    return ("<section><h2>Motor energy</h2><p class=\"sub\">The flight model's own: "
            f"{_e(en['source'])}; per planned leg and hold. In all "
            f"{_span('motor_energy.flown_wh', en['flown_wh'], 'energy')} Wh, mean "
            f"{_span('motor_energy.mean_power_w', en['mean_power_w'], 'power')} W.</p>"
            "<table><tr><th>segment</th><th>kind</th><th class=\"num\">start s</th>"
            "<th class=\"num\">end s</th><th class=\"num\">Wh</th>"
            f"<th class=\"num\">mean W</th></tr>{rows}</table></section>")


def write_report(path: str | Path, data: Mapping[str, Any]) -> tuple[Path, Path]:
    """Write the HTML report to `path` and its JSON beside it (same stem), atomically.

    Both texts are rendered before anything is written, and both files are replaced
    together or not at all. Returns (html path, json path).
    """
    html_path = Path(path)
    json_path = json_path_for(html_path)
    atomic_write_files([(json_path, render_json(data)), (html_path, render_html(data))])
    return html_path, json_path


# --- the report of a flight on a real autopilot (validate-mission --sitl) ----------------

FLOWN_SCHEMA = "planner.flown.compare/1"


def _rel(err: float | None, ref: float) -> float | None:
    return None if err is None or ref <= 0 else 100.0 * err / ref


def flown_energy_data(cmp: FlownComparison, flown: FlownMission) -> dict[str, Any]:
    """The report's `energy` block: flown per segment and per leg, and the plan's where
    the summary has them; `available` false (and `why`) without a battery."""
    from planner.flown.compare import energy_unavailable

    e = cmp.energy
    if e is None:
        return {"available": False, "why": energy_unavailable(flown)}
    p = e.planned

    def err(flown_wh: float, planned_wh: float | None) -> float | None:
        return None if planned_wh is None or planned_wh <= 0 else \
            _r(100 * (flown_wh / planned_wh - 1), "percent")

    return {
        "available": True,
        "source": e.source,
        "counted": e.counted,
        "clock": "s from the mission start (autopilot clock)",
        "flown_wh": _r(e.total_wh, "energy"),
        "flown_mah": _r(e.total_mah, "charge"),
        "flown_to_disarm": e.total_to_disarm,
        "planned_wh": None if p is None else _r(p.mission_wh, "energy"),
        "planned_mah": None if p is None else _r(p.mission_mah, "charge"),
        "error_percent": None if p is None else err(e.total_wh, p.mission_wh),
        "planned_battery_left_pct": None if p is None else p.battery_left_pct,
        "planned_reserve_pct": None if p is None else p.reserve_pct,
        "segments": [
            {"leg": sg.leg, "kind": sg.kind, "start_s": _r(sg.start_s, "time"),
             "end_s": _r(sg.end_s, "time"), "flown_wh": _r(sg.wh, "energy"),
             "flown_mah": _r(sg.mah, "charge"),
             "mean_power_w": _r(sg.mean_power_w, "power"),
             "planned_wh": _r(sg.planned_wh, "energy"),
             "planned_mah": _r(sg.planned_mah, "charge"),
             "error_percent": err(sg.wh, sg.planned_wh)}
            for sg in e.segments
        ],
        "legs": [{"name": name, "flown_wh": _r(wh, "energy"), "flown_mah": _r(mah, "charge"),
                  "planned_wh": _r(pwh, "energy"), "error_percent": err(wh, pwh)}
                 for name, wh, mah, pwh in e.legs()],
    }


def flown_report_data(cmp: FlownComparison, mission: FlyableMission, flown: FlownMission,
                      *, input_path: str, autopilot: str, tlog: str,
                      figures: Sequence[FigurePng] = (),
                      extra: Mapping[str, Any] | None = None,
                      notes: Sequence[str] = ()) -> dict[str, Any]:
    """The report of a real autopilot's flight as one JSON-ready dict (planner.flown.compare/1);
    `notes` how the plan was made or flown (validate-mission's, as in the JSBSim report)."""
    users = [
        {
            "id": u.id,
            "seq": u.seq,
            "data_s": _r(u.data_s, "time"),
            "hold_s": _r(u.hold_s, "time"),
            "deadline_s": _r(u.deadline_s, "time"),
            "planned_arrive_s": _r(u.planned_arrive_s, "time"),
            "planned_done_s": _r(u.planned_done_s, "time"),
            "flown_arrive_s": _r(u.flown_arrive_s, "time"),
            "flown_done_s": _r(u.flown_done_s, "time"),
            "error_s": _r(u.error_s, "time"),
            "error_percent": _r(_rel(u.error_s, u.planned_done_s), "percent"),
            "dwell_s": _r(u.dwell_s, "time"),
            "dwell_radius_m": u.dwell_radius_m,
            "service_covered": u.covered,
            "satisfied_planned": u.satisfied_planned,
            "satisfied_flown": u.satisfied_flown,
        }
        for u in cmp.users
    ]
    legs = [
        {
            "name": lg.name,
            "planned_s": _r(lg.planned_s, "time"),
            "flown_s": _r(lg.flown_s, "time"),
            "error_s": _r(lg.error_s, "time"),
            "error_percent": _r(_rel(lg.error_s, lg.planned_s), "percent"),
        }
        for lg in cmp.legs
    ]
    total_err = None if cmp.flown_total_s is None else cmp.flown_total_s - cmp.planned_total_s
    return {
        "schema": FLOWN_SCHEMA,
        "input": input_path,
        "autopilot": autopilot,
        "tlog": tlog,
        "verdict": "pass" if cmp.passed else "fail",
        "reasons": list(cmp.reasons),
        "notes": list(notes),
        "profile": _profile_dict(mission.profile),
        "speed_c_u_m_s": _r(mission.speed_m_s, "speed"),
        "satisfied_planned": cmp.satisfied_planned,
        "satisfied_flown": cmp.satisfied_flown,
        "mission": {
            "planned_s": _r(cmp.planned_total_s, "time"),
            "flown_s": _r(cmp.flown_total_s, "time"),
            "error_s": _r(total_err, "time"),
            "error_percent": _r(_rel(total_err, cmp.planned_total_s), "percent"),
            "landed_s": _r(flown.landed_s, "time"),
            "definition": "first mission item started -> disarmed after landing "
                          "(autopilot clock, time_boot_ms)",
        },
        "users": users,
        "legs": legs,
        "energy": flown_energy_data(cmp, flown),
        "extra": dict(extra or {}),
        "origin": _origin_dict(mission),
        "figures": [
            {"name": f.name, "title": f.title, "caption": f.caption,
             "png_base64": base64.b64encode(f.png).decode("ascii")}
            for f in figures
        ],
    }


def render_flown_figures(cmp: FlownComparison, mission: FlyableMission,
                         flown: FlownMission) -> list[FigurePng]:
    """Top view (planned and flown paths) and the service timeline, planned vs flown."""
    from matplotlib.lines import Line2D

    fig = _new_figure(6.4)
    ax = fig.add_subplot()
    _, pos, _, _ = mission.trajectory.sample(0.2)
    ax.plot(flown.pos_enu_m[:, 0], flown.pos_enu_m[:, 1], "-", color=_FLOWN, lw=2.6,
            alpha=0.9, label="flown (autopilot)")
    ax.plot(pos[:, 0], pos[:, 1], "--", color=_PLANNED, lw=1.3, label="planned (ruckig)")
    ax.plot(*mission.start_enu_m[:2], "s", color="black", ms=9, label="start")
    labels = []
    for u in cmp.users:
        mu = mission.user(u.id)
        colour = _OK if u.satisfied_flown and u.covered else _BAD
        ax.plot(*mu.hover_enu_m[:2], "o", ms=10, mfc=colour, mec="black")
        labels.append(ax.annotate(f"{mission.order.index(u.id) + 1}. {u.id}",
                                  mu.hover_enu_m[:2], xytext=(7, 6),
                                  textcoords="offset points", fontsize=9, bbox=_LABEL_BOX))
    handles, _ = ax.get_legend_handles_labels()
    handles += [
        Line2D([], [], ls="", marker="o", color=_OK, mec="black", ms=9,
               label="served in time when flown"),
        Line2D([], [], ls="", marker="o", color=_BAD, mec="black", ms=9,
               label="late or cut short when flown"),
    ]
    fig.legend(handles=handles, loc="outside right upper", fontsize=8, frameon=False)
    ax.set_aspect("equal", adjustable="datalim")
    ax.margins(0.08)
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.grid(alpha=0.3)
    _keep_inside(fig, ax, labels)
    top = FigurePng("top-view", "Top view", "Hover points coloured by whether the user was "
                    "served in time when flown; planned path dashed, flown path solid.",
                    _png(fig))
    fig = _new_figure(0.6 * len(cmp.users) + 1.8)
    ax = fig.add_subplot()
    for k, u in enumerate(cmp.users):
        y = len(cmp.users) - k
        ax.barh(y + 0.18, u.planned_done_s - u.planned_arrive_s, left=u.planned_arrive_s,
                height=0.32, color=_PLANNED, label="hold planned" if k == 0 else None)
        if u.flown_arrive_s is not None and u.flown_done_s is not None:
            ax.barh(y - 0.18, u.flown_done_s - u.flown_arrive_s, left=u.flown_arrive_s,
                    height=0.32, color=_FLOWN, label="hold flown" if k == 0 else None)
        ax.plot([u.deadline_s] * 2, [y - 0.4, y + 0.4], "-", color=_BAD, lw=2,
                label="deadline" if k == 0 else None)
    ax.set_yticks([len(cmp.users) - k for k in range(len(cmp.users))],
                  [u.id for u in cmp.users])
    ax.set_xlim(left=0.0)
    ax.set_xlabel("time from mission start (s)")
    handles, _ = ax.get_legend_handles_labels()
    _legend_above(fig, handles, 3)
    ax.grid(axis="x", alpha=0.3)
    timeline = FigurePng("timeline", "Service timeline", "Each served user's hold, planned "
                         "(blue) and flown (orange, from the autopilot's clock), against its "
                         "deadline (red).", _png(fig))
    battery = _fig_battery(mission)
    return [top, timeline] if battery is None else [top, timeline, battery]


def render_flown_html(data: Mapping[str, Any]) -> str:
    """The flight report as one self-contained HTML page."""
    m = data["mission"]
    verdict = data["verdict"]
    raw_wind = data.get("extra", {}).get("wind")  # --sitl: the wind SITL flew in
    wind = "" if raw_wind is None else f" &middot; wind {_e(Wind(**raw_wind).describe())}"
    head = (f"<header><h1>Flown on {_e(data['autopilot'])} &mdash; {_e(data['input'])}</h1>"
            f'<div class="verdict {_e(verdict)}" data-key="verdict">{_e(verdict.upper())}</div>'
            f'<div class="sub">profile <b>{_e(data["profile"]["name"])}</b> &middot; c_U '
            f'{_e(fmt(data["speed_c_u_m_s"], "speed"))} m/s{wind} &middot; telemetry '
            f'{_e(data["tlog"])}</div></header>')
    reasons = "<section><h2>Verdict</h2>"
    if data["reasons"]:
        reasons += "<ul class=\"reasons\">" + "".join(
            f"<li>{_e(r)}</li>" for r in data["reasons"]) + "</ul>"
    else:
        reasons += ("<p>Every user promised as satisfied was served in time, and the vehicle "
                    "stayed at each hover point as long as its data needs.</p>")
    if data.get("notes"):  # reports written before the notes have none
        reasons += '<p class="sub">Notes: ' + "; ".join(_e(n) for n in data["notes"]) + "</p>"
    reasons += "</section>"
    cards = ('<section class="cards">'
             + _card("satisfied flown / planned",
                     f"{data['satisfied_flown']} / {data['satisfied_planned']}",
                     bad=data["satisfied_flown"] < data["satisfied_planned"])
             + _card("mission flown s", _span("mission.flown_s", m["flown_s"], "time"),
                     f"planned {_e(fmt(m['planned_s'], 'time'))} s, error "
                     f"{_e(fmt(m['error_percent'], 'percent'))} %")
             + "</section>")
    head_u = ("<tr><th>user</th><th class=\"num\">data s</th><th class=\"num\">hold s</th>"
              "<th class=\"num\">deadline s</th><th class=\"num\">planned arrival s</th>"
              "<th class=\"num\">flown arrival s</th><th class=\"num\">planned done s</th>"
              "<th class=\"num\">flown done s</th><th class=\"num\">error %</th>"
              "<th class=\"num\">dwell s</th><th>satisfied planned</th>"
              "<th>satisfied flown</th></tr>")
    rows = []
    for i, u in enumerate(data["users"]):
        key = f"users.{i}"
        rows.append("<tr>" + "".join([
            f"<td>{_e(u['id'])}</td>",
            _num(f"{key}.data_s", u["data_s"], "time"),
            _num(f"{key}.hold_s", u["hold_s"], "time"),
            _num(f"{key}.deadline_s", u["deadline_s"], "time"),
            _num(f"{key}.planned_arrive_s", u["planned_arrive_s"], "time"),
            _num(f"{key}.flown_arrive_s", u["flown_arrive_s"], "time"),
            _num(f"{key}.planned_done_s", u["planned_done_s"], "time"),
            _num(f"{key}.flown_done_s", u["flown_done_s"], "time"),
            _num(f"{key}.error_percent", u["error_percent"], "percent"),
            _num(f"{key}.dwell_s", u["dwell_s"], "time"),
            _flag(u["satisfied_planned"]),
            _flag(u["satisfied_flown"] and u["service_covered"]),
        ]) + "</tr>")
    users = ("<section><h2>Users</h2><p class=\"sub\">Flown done: the autopilot's report "
             "that the waypoint is done (the end of its hold); flown arrival: that minus the "
             "hold. Dwell: the time the telemetry shows the vehicle within 2 m of the hover "
             "point and below 0.5 m/s; it must cover the data time.</p><table>"
             + head_u + "".join(rows) + "</table></section>")
    leg_rows = "".join(
        "<tr>" + f"<td>{_e(lg['name'])}</td>"
        + _num(f"legs.{i}.planned_s", lg["planned_s"], "time")
        + _num(f"legs.{i}.flown_s", lg["flown_s"], "time")
        + _num(f"legs.{i}.error_percent", lg["error_percent"], "percent") + "</tr>"
        for i, lg in enumerate(data["legs"]))
    legs = ("<section><h2>Legs</h2><table><tr><th>leg</th><th class=\"num\">planned s</th>"
            "<th class=\"num\">flown s</th><th class=\"num\">error %</th></tr>"
            + leg_rows + "</table></section>")
    figs = "".join(
        f'<section id="{_e(f["name"])}"><h2>{_e(f["title"])}</h2><img alt="{_e(f["title"])}" '
        f'src="data:image/png;base64,{f["png_base64"]}"><p class="sub">{_e(f["caption"])}'
        "</p>" + (_html_where(data.get("origin")) if f["name"] == "top-view" else "")
        + "</section>" for f in data["figures"])
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<title>{_e(verdict.upper())} - flown - {_e(data['input'])}</title>"
            f"<style>{_CSS}</style></head><body><main>" + head + reasons + cards + users
            + legs + _html_flown_energy(data.get("energy")) + figs
            + f"<footer>validate-mission --sitl &middot; {_e(data['schema'])}"
            " &middot; the JSON beside this file holds the same numbers</footer></main>"
            "</body></html>\n")


def _html_flown_energy(en: Mapping[str, Any] | None) -> str:
    """The Energy section of the flight report: per segment flown (and planned)."""
    if en is None:
        return ""
    if not en["available"]:
        return f"<section><h2>Energy</h2><p>No flown energy: {_e(en['why'])}.</p></section>"
    planned = en["planned_wh"] is not None
    head = ("<tr><th>leg</th><th>part</th><th class=\"num\">start s</th>"
            "<th class=\"num\">end s</th><th class=\"num\">flown Wh</th>"
            "<th class=\"num\">flown mAh</th><th class=\"num\">mean W</th>"
            + ("<th class=\"num\">planned Wh</th><th class=\"num\">error %</th>"
               if planned else "") + "</tr>")
    rows = []
    for i, sg in enumerate(en["segments"]):
        key = f"energy.segments.{i}"
        rows.append("<tr>" + f"<td>{_e(sg['leg'])}</td><td>{_e(sg['kind'])}</td>"
                    + _num(f"{key}.start_s", sg["start_s"], "time")
                    + _num(f"{key}.end_s", sg["end_s"], "time")
                    + _num(f"{key}.flown_wh", sg["flown_wh"], "energy")
                    + _num(f"{key}.flown_mah", sg["flown_mah"], "charge")
                    + _num(f"{key}.mean_power_w", sg["mean_power_w"], "power")
                    + ((_num(f"{key}.planned_wh", sg["planned_wh"], "energy")
                        + _num(f"{key}.error_percent", sg["error_percent"], "percent"))
                       if planned else "") + "</tr>")
    how = "counted by the autopilot" if en["counted"] else "integrated from voltage x current"
    span = "mission start to disarm" if en["flown_to_disarm"] else \
        "mission start to the last segment the log completes"
    total = (f"Flown {_span('energy.flown_wh', en['flown_wh'], 'energy')} Wh, "
             f"{_span('energy.flown_mah', en['flown_mah'], 'charge')} mAh ({span})")
    if planned:
        total += (f"; planned {_span('energy.planned_wh', en['planned_wh'], 'energy')} Wh "
                  f"({_e(fmt(en['error_percent'], 'percent'))} %)")
    return (f"<section><h2>Energy</h2><p class=\"sub\">From the log's {_e(en['source'])} "
            f"({_e(how)}), on the autopilot's clock; each leg split into its flight and "
            f"its hold (the last hold_s before the waypoint's completion). {total}.</p>"
            f"<table>{head}{''.join(rows)}</table></section>")


def write_flown_report(path: str | Path, data: Mapping[str, Any]) -> tuple[Path, Path]:
    """Write the flight report (HTML) and its JSON beside it, atomically."""
    html_path = Path(path)
    json_path = json_path_for(html_path)
    atomic_write_files([(json_path, json.dumps(data, indent=1, allow_nan=False) + "\n"),
                        (html_path, render_flown_html(data))])
    return html_path, json_path


# --- the Monte Carlo of validate-mission --runs -------------------------------------------


def _fig_mc_users(mc: MonteCarlo) -> FigurePng:
    users = mc.users
    fig = _new_figure(1.4 + 0.45 * max(len(users), 1))
    ax = fig.add_subplot()
    ys = np.arange(len(users))
    p = np.array([u.p_served for u in users])
    err = np.array([[u.p_served - u.p_low for u in users], [u.p_high - u.p_served
                                                             for u in users]])
    colours = [_OK if u.served_in_time == u.runs else _BAD for u in users]
    ax.barh(ys, p, color=colours, alpha=0.75, height=0.6)
    ax.errorbar(p, ys, xerr=err, fmt="none", ecolor="#1f2328", capsize=4, lw=1.2)
    ax.set_yticks(ys)
    ax.set_yticklabels([f"{k + 1}. {u.id}" + ("" if u.satisfied_planned else " (late in plan)")
                        for k, u in enumerate(users)])
    ax.invert_yaxis()
    ax.set_xlim(0.0, 1.02)
    ax.set_xlabel(f"P(served in time) over {mc.runs} runs, with the Wilson 95 % interval")
    ax.grid(axis="x", alpha=0.3)
    return FigurePng("mc-users", "Probability of being served in time",
                     f"Per user served by the plan (in its order), the share of the "
                     f"{mc.runs} flights in which its service was done by its endurance "
                     "time, and the 95 % Wilson score interval of that probability; green "
                     "when every run served it in time.", _png(fig))


def _fig_mc_margins(mc: MonteCarlo) -> FigurePng:
    users = mc.users
    fig = _new_figure(1.4 + 0.45 * max(len(users), 1))
    ax = fig.add_subplot()
    # each user on the same scale: flown completion - planned completion (s); the user's
    # deadline sits at its planned slack (endurance - planned completion)
    lags = [[d - u.planned_done_s for d in u.done_s if d is not None] for u in users]
    flat = [x for row in lags for x in row]
    lo, hi = (min(0.0, *flat), max(0.0, *flat)) if flat else (-1.0, 1.0)  # the plan in view
    pad = max(0.25 * (hi - lo), 0.5)
    lo, hi = lo - pad, hi + pad
    for y, (u, row) in enumerate(zip(users, lags, strict=True)):
        slack = u.endurance_s - u.planned_done_s
        if row:
            # a deterministic spread of the points over the row, by run index
            k = np.arange(len(row))
            jitter = 0.3 * (((k * 0.618034) % 1.0) - 0.5)
            colours = [_OK if x <= slack else _BAD for x in row]
            ax.scatter(row, y + jitter, s=14, c=colours, alpha=0.7, linewidths=0)
            ax.plot([float(np.median(row))] * 2, [y - 0.3, y + 0.3], color="#1f2328", lw=1.5)
        if lo <= slack <= hi:
            ax.plot([slack, slack], [y - 0.42, y + 0.42], color=_BAD, lw=2.0)
        else:
            ax.annotate(f"deadline {slack:+.1f} s {'->' if slack > hi else '<-'}",
                        (hi if slack > hi else lo, y), xytext=(-4 if slack > hi else 4, 0),
                        textcoords="offset points", fontsize=8, color=_BAD, va="center",
                        ha="right" if slack > hi else "left")
    ax.axvline(0.0, color=_PLANNED, lw=1.0, ls="--")
    ax.set_xlim(lo, hi)
    ax.set_yticks(range(len(users)))
    ax.set_yticklabels([f"{k + 1}. {u.id}" for k, u in enumerate(users)])
    ax.invert_yaxis()
    ax.set_xlabel("flown completion - planned completion (s)")
    ax.grid(axis="x", alpha=0.3)
    return FigurePng("mc-margins", "Flown completion against the plan, every run",
                     "Per user, one point per run: when its service was done when flown "
                     "(arrival at the hover point + hold) minus when the plan has "
                     "it done; the black bar is the median, the dashed line the plan, the "
                     "red bar (or arrow) the user's deadline. Points right of the red bar "
                     "are late. Runs that never reached the point are not drawn.", _png(fig))


def _fig_mc_durations(mc: MonteCarlo) -> FigurePng:
    fig = _new_figure(2.8)
    ax = fig.add_subplot()
    d = [x for x in mc.durations_s if x is not None]
    if d:
        ax.hist(d, bins=min(30, max(5, len(d) // 4)), color=_FLOWN, alpha=0.85)
    ax.set_xlabel("flown mission duration (s, to the last arrival)")
    ax.set_ylabel("runs")
    ax.grid(alpha=0.3)
    return FigurePng("mc-durations", "Flown mission duration",
                     f"Histogram of the flown mission duration (the last leg's arrival) "
                     f"over the {mc.runs} runs.", _png(fig))


def render_montecarlo_figures(mc: MonteCarlo) -> list[FigurePng]:
    """The Monte Carlo plots as PNG: per-user P(served in time) with intervals, the flown
    margins of every run, the histogram of flown durations."""
    return [_fig_mc_users(mc), _fig_mc_margins(mc), _fig_mc_durations(mc)]


def _stats(values: Sequence[float | None]) -> dict[str, float | None]:
    v = [x for x in values if x is not None]
    if not v:
        return {"min": None, "median": None, "max": None}
    return {"min": _r(min(v), "time"), "median": _r(float(np.median(v)), "time"),
            "max": _r(max(v), "time")}


def _p(value: float) -> float:
    return round(float(value), DECIMALS["probability"]) + 0.0


def montecarlo_report_data(data: Mapping[str, Any], mc: MonteCarlo,
                           figures: Sequence[FigurePng] = ()) -> dict[str, Any]:
    """The report of the first run (`data`, from `report_data`) with the Monte Carlo added.

    The top-level `verdict` and `reasons` become those of the runs together (pass when
    every run passes); the first run's own go to `monte_carlo.detailed_run`. Numbers
    are rounded as in the rest of the report (probabilities to 3 decimals).
    """
    turb = data["conditions"]["turbulence"]
    d = mc.duration_stats()
    out = dict(data)
    out["verdict"] = "pass" if mc.all_passed else "fail"
    out["reasons"] = mc.reasons()
    out["monte_carlo"] = {
        "runs": mc.runs,
        "seeds": list(mc.seeds),
        "wind_enu_m_s": list(data["conditions"]["wind_enu_m_s"]),
        "gusts_m_s": data["conditions"]["wind"]["turbulence_m_s"],
        "turbulence": None if turb is None else {
            "wind_20ft_m_s": turb["wind_20ft_m_s"], "severity": turb["severity"]},
        "interval": "wilson",
        "confidence": 0.95,
        "passed": mc.passed,
        "pass_rate": _p(mc.pass_rate),
        "pass_rate_interval": [_p(mc.pass_low), _p(mc.pass_high)],
        "flown_duration_s": {k: (v if k == "missing" or v is None else _r(v, "time"))
                             for k, v in d.items()},
        "detailed_run": {"seed": mc.seeds[0], "verdict": data["verdict"],
                         "reasons": list(data["reasons"])},
        "users": [
            {
                "id": u.id,
                "kind": u.kind,
                "endurance_s": _r(u.endurance_s, "time"),
                "planned_done_s": _r(u.planned_done_s, "time"),
                "satisfied_planned": u.satisfied_planned,
                "served_in_time": u.served_in_time,
                "runs": u.runs,
                "p_served": _p(u.p_served),
                "p_interval": [_p(u.p_low), _p(u.p_high)],
                "never_reached": sum(x is None for x in u.done_s),
                "flown_done_s": _stats(u.done_s),
                "flown_margin_s": _stats(u.margins_s),
            }
            for u in mc.users
        ],
        "per_run": [
            {
                "seed": r.seed,
                "passed": r.passed,
                "flown_duration_s": _r(r.flown_duration_s, "time"),
                "reasons": list(r.reasons),
                "flown_done_s": {ru.id: _r(ru.flown_done_s, "time") for ru in r.users},
                "served_in_time": {ru.id: ru.served_in_time for ru in r.users},
            }
            for r in mc.results
        ],
        "figures": [
            {"name": f.name, "title": f.title, "caption": f.caption,
             "png_base64": base64.b64encode(f.png).decode("ascii")}
            for f in figures
        ],
    }
    return out


def _seed_range(seeds: Sequence[int]) -> str:
    return str(seeds[0]) if len(seeds) == 1 else f"{seeds[0]}\u2013{seeds[-1]}"


def _html_montecarlo_top(data: Mapping[str, Any]) -> str:
    """Header, Monte Carlo section and verdict of a --runs report, then the first run's
    heading and its own verdict (the cards, users, legs and figures follow)."""
    mc = data["monte_carlo"]
    seeds = mc["seeds"]
    turb = data["conditions"]["turbulence"]
    shown = dict(data)
    if turb is not None:  # the header names the seeds of all runs
        shown["conditions"] = {**data["conditions"],
                               "turbulence": {**turb, "seed": _seed_range(seeds)}}
    header = _html_header(shown).replace(
        "<h1>Flight validation &mdash;",
        f"<h1>Monte Carlo flight validation ({mc['runs']} runs) &mdash;", 1)
    dur = mc["flown_duration_s"]
    cards = [
        _card("runs that pass",
              f'<span data-key="monte_carlo.passed">{mc["passed"]}</span> / '
              f'<span data-key="monte_carlo.runs">{mc["runs"]}</span>',
              f"rate {mc['pass_rate']:.3f}, 95 % interval "
              f"{mc['pass_rate_interval'][0]:.3f}\u2013{mc['pass_rate_interval'][1]:.3f}",
              mc["passed"] < mc["runs"]),
        _card("flown duration, median",
              _span("monte_carlo.flown_duration_s.median", dur["median"], "time") + " s",
              "5\u201395 % " + _span("monte_carlo.flown_duration_s.p5", dur["p5"], "time")
              + "\u2013" + _span("monte_carlo.flown_duration_s.p95", dur["p95"], "time")
              + " s; planned " + _span("key.planned_duration_s",
                                       data["key"]["planned_duration_s"], "time") + " s"
              + (f"; {dur['missing']} run(s) never finished" if dur["missing"] else ""),
              bool(dur["missing"])),
        _card("seeds", _e(_seed_range(seeds)), "turbulence and gust seed of each run, one "
              "per run"),
    ]
    head = ("<tr><th>#</th><th>user</th><th>kind</th>"
            '<th class="num">endurance s</th><th class="num">planned done s</th>'
            '<th>satisfied planned</th><th class="num">served in time</th>'
            '<th class="num">P(served in time)</th><th class="num">95 % interval</th>'
            '<th class="num">flown done s (min / median / max)</th>'
            '<th class="num">flown margin s, min</th></tr>')
    rows = []
    for i, u in enumerate(mc["users"]):
        key = f"monte_carlo.users.{i}"
        fd, fm = u["flown_done_s"], u["flown_margin_s"]
        all_in = u["served_in_time"] == u["runs"]
        rows.append(
            f"<tr><td>{i + 1}</td><td data-key=\"{key}.id\">{_e(u['id'])}</td>"
            f"<td>{_e(u['kind'])}</td>"
            + _num(f"{key}.endurance_s", u["endurance_s"], "time")
            + _num(f"{key}.planned_done_s", u["planned_done_s"], "time")
            + _flag(u["satisfied_planned"])
            + f'<td class="num">{u["served_in_time"]} / {u["runs"]}</td>'
            + _num(f"{key}.p_served", u["p_served"], "probability",
                   "num ok" if all_in else "num bad")
            + f'<td class="num">{_e(fmt(u["p_interval"][0], "probability"))}\u2013'
            f'{_e(fmt(u["p_interval"][1], "probability"))}</td>'
            + f'<td class="num">{_e(fmt(fd["min"], "time"))} / {_e(fmt(fd["median"], "time"))}'
            f' / {_e(fmt(fd["max"], "time"))}</td>'
            + _num(f"{key}.flown_margin_s.min", fm["min"], "time")
            + "</tr>")
    runs_rows = "".join(
        f"<tr><td class=\"num\">{r['seed']}</td>{_flag(r['passed'], 'pass', 'fail')}"
        f"<td class=\"num\">{_e(fmt(r['flown_duration_s'], 'time'))}</td>"
        f"<td>{'; '.join(_e(x) for x in r['reasons']) or '&ndash;'}</td></tr>"
        for r in mc["per_run"])
    figs = "".join(
        f'<figure id="fig-{_e(f["name"])}"><h3>{_e(f["title"])}</h3>'
        f'<img src="data:image/png;base64,{f["png_base64"]}" alt="{_e(f["title"])}">'
        f"<figcaption>{_e(f['caption'])}</figcaption></figure>"
        for f in mc["figures"])
    section = (
        f"<section><h2>Monte Carlo: {mc['runs']} flights</h2><p class=\"sub\">The same "
        "mission flown once per seed in the same steady wind, its turbulence or gusts "
        "seeded differently each run. Served in time: the flown completion (arrival + hold) "
        "by the user's endurance time. Intervals: Wilson score, 95 %.</p>"
        f'<div class="cards">{"".join(cards)}</div><h3>Users</h3><table>{head}'
        f'{"".join(rows)}</table>{figs}<details><summary>Every run</summary><table>'
        "<tr><th class=\"num\">seed</th><th>verdict</th><th class=\"num\">flown duration s"
        f"</th><th>reasons</th></tr>{runs_rows}</table></details></section>"
    )
    detail = mc["detailed_run"]
    own = {**data, "verdict": detail["verdict"], "reasons": detail["reasons"]}
    return (header + section + _html_mc_verdict(data)
            + f"<h2>Run 1 of {mc['runs']} in detail (seed {detail['seed']}): "
            f"{_e(detail['verdict'].upper())}</h2>" + _html_reasons(own))


def _html_mc_verdict(data: Mapping[str, Any]) -> str:
    """The verdict of the runs together (the first run's notes come with its detail)."""
    runs = data["monte_carlo"]["runs"]
    out = ["<section><h2>Verdict of the runs</h2>"]
    if data["reasons"]:
        out.append(f"<p>The mission <b>fails</b> the Monte Carlo check for "
                   f"{len(data['reasons'])} reason(s):</p><ul class=\"reasons\">")
        out += [f"<li>{_e(r)}</li>" for r in data["reasons"]]
        out.append("</ul>")
    else:
        out.append(f"<p>The mission <b>passes</b> in all {runs} runs: in every one each leg "
                   "arrived, no user lost its deadline when flown, and tilt, saturation and "
                   "tracking stayed within the limits.</p>")
    if data["hint"]:
        out.append(f'<div class="hint"><b>Hint:</b> {_e(data["hint"])}</div>')
    out.append("</section>")
    return "".join(out)
