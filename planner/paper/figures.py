"""Matplotlib renderings of the paper's figures 2-8 from `planner.paper.experiments` results.

Each function returns a `matplotlib.figure.Figure` (Agg canvas, no pyplot state), so the
caller decides where it goes; nothing here touches disk.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from planner.paper.experiments import (
    CURVES,
    LABELS,
    SINGLE_RUN,
    Convergence,
    Example,
    Figure,
    SweepRow,
    TraceStats,
)
from planner.radio import hover_points
from planner.timing import timeline

if TYPE_CHECKING:
    from matplotlib.artist import Artist
    from matplotlib.figure import Figure as MplFigure
    from matplotlib.patches import Circle

STYLE: dict[str, dict[str, object]] = {
    "random": {"color": "tab:gray", "marker": "x", "linestyle": ":"},
    "random-all": {"color": "tab:brown", "marker": "+", "linestyle": ":"},
    "q-learning-paper": {"color": "tab:orange", "marker": "s", "linestyle": "--"},
    "double-q-paper": {"color": "tab:blue", "marker": "o", "linestyle": "-"},
    "double-q": {"color": "tab:green", "marker": "^", "linestyle": "-"},
    "exact": {"color": "black", "marker": "", "linestyle": "-", "linewidth": 2.5,
              "alpha": 0.6},
}


WIDTH_IN = 10.0
DPI = 120
"""Every figure is WIDTH_IN wide and saved at DPI: 1200 px, text readable at full size."""


def _new(height_in: float, ncols: int = 1) -> MplFigure:
    from matplotlib.figure import Figure as MplFigure

    fig = MplFigure(figsize=(WIDTH_IN, height_in), dpi=DPI, layout="constrained")
    fig.subplots(1, ncols, squeeze=False)
    return fig


def sweep_figure(fig_def: Figure, rows: Sequence[SweepRow]) -> MplFigure:
    """Satisfied users against the figure's x, one line per algorithm, with the 95 %
    confidence interval of its mean as error bars; the legend right of the axes."""
    fig = _new(5.8)
    ax = fig.axes[0]
    for alg in CURVES:
        pts = sorted((r for r in rows if r.algorithm == alg), key=lambda r: r.x)
        if not pts:
            continue
        x = np.array([r.x for r in pts])
        m = np.array([r.mean for r in pts])
        sem = np.array([r.std / np.sqrt(r.runs) for r in pts])
        runs = sorted({r.runs for r in pts})
        label = f"{LABELS[alg]} ({'/'.join(map(str, runs))} runs)"
        ax.errorbar(x, m, yerr=1.96 * sem, capsize=2, label=label, **STYLE[alg])  # type: ignore[arg-type]
    ax.set_xlabel(fig_def.x_label)
    ax.set_ylabel("satisfied users (mean over runs)")
    ax.set_title(f"Fig. {fig_def.number}: {fig_def.title}", fontsize=10)
    ax.grid(alpha=0.3)
    fig.legend(loc="outside right upper", fontsize=9, frameon=False,
               title="error bars: 95 % CI\nof the mean", title_fontsize=9,
               alignment="left")
    return fig


def convergence_figure(fig_def: Figure, traces: dict[tuple[int, str], TraceStats],
                       table: Sequence[Convergence]) -> MplFigure:
    """Top: mean max_a Q^A(s0, a) (solid) and Q^B (dashed) per episode, a dotted line at
    the convergence episode; bottom: satisfied users in each training episode. One column
    per algorithm.

    With a single U (fig. 6) and run SINGLE_RUN's own traces at hand, a middle row shows
    that run's Q^A and Q^B alone: the mean over runs makes the two tables equal by
    symmetry (either is updated with probability 1/2), one run shows them apart and
    meeting, as the paper's fig. 6 does. One legend for all panels, below them.
    """
    from matplotlib.figure import Figure as MplFigure
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    algs = sorted({a for _, a in traces}, key=lambda a: CURVES.index(a))
    ncols = max(1, len(algs))
    users = sorted({u for u, _ in traces})
    single = len(users) == 1
    one_run = single and any(st.single for st in traces.values())
    nrows = 3 if one_run else 2
    fig = MplFigure(figsize=(WIDTH_IN, 3.1 * nrows + 0.6), dpi=DPI, layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False, sharex="col")
    palette = ["tab:purple", "tab:blue", "tab:green", "tab:red", "tab:brown", "tab:olive"]
    colours = dict(zip(users, palette, strict=False))
    conv = {(c.n_users, c.algorithm): c for c in table}
    for col, alg in enumerate(algs):
        top, bottom = axes[0][col], axes[nrows - 1][col]
        for u in users:
            st = traces.get((u, alg))
            if st is None:
                continue
            c = conv.get((u, alg))
            ca, cb = ("tab:blue", "tab:red") if single else (colours[u], colours[u])
            tag = "" if single else f"U = {u}, "
            top.plot(st.episodes, st.mean["qa"], color=ca, label=f"{tag}$Q^A$")
            top.plot(st.episodes, st.mean["qb"], color=cb, linestyle="--", label=f"{tag}$Q^B$")
            bottom.plot(st.episodes, st.mean["ret"], color=colours[u] if not single
                        else "tab:green", label=f"U = {u}")
            if single:
                lo, hi = st.mean["qa"] - st.std["qa"], st.mean["qa"] + st.std["qa"]
                top.fill_between(st.episodes, lo, hi, color="tab:blue", alpha=0.12,
                                 linewidth=0, label="$Q^A$ +- 1 std over runs")
            if c is not None:
                top.axvline(c.converged_at, color=ca if not single else "gray",
                            linestyle=":", linewidth=1)
            if one_run and st.single:
                mid = axes[1][col]
                mid.plot(st.episodes, st.single["qa"], color="tab:blue", label="$Q^A$")
                mid.plot(st.episodes, st.single["qb"], color="tab:red", linestyle="--",
                         label="$Q^B$")
                mid.set_title(f"run {SINGLE_RUN} alone", fontsize=9)
                mid.set_ylabel(r"$\max_a Q(s_0, a)$, one run")
                mid.grid(alpha=0.3)
        runs = sorted({traces[k].runs for k in traces if k[1] == alg})
        top.set_title(f"{LABELS[alg]} ({'/'.join(map(str, runs))} runs)", fontsize=9)
        top.set_ylabel(r"mean of $\max_a Q(s_0, a)$")
        bottom.set_ylabel("satisfied users in the training episode")
        bottom.set_xlabel("episode (iteration)")
        for ax in (top, bottom):
            ax.grid(alpha=0.3)
    dotted = Line2D([], [], color="gray", linestyle=":", label="Q converged")
    if single:
        handles = [Line2D([], [], color="tab:blue", label="$Q^A$"),
                   Line2D([], [], color="tab:red", linestyle="--", label="$Q^B$"),
                   Patch(color="tab:blue", alpha=0.12, label="$Q^A$ +- 1 std over runs"),
                   Line2D([], [], color="tab:green", label=f"satisfied users (U = {users[0]})"),
                   dotted]
    else:
        handles = [Line2D([], [], color=colours[u], label=f"U = {u}") for u in users]
        handles += [Line2D([], [], color="black", label="$Q^A$"),
                    Line2D([], [], color="black", linestyle="--", label="$Q^B$"), dotted]
    fig.legend(handles=handles, loc="outside lower center", ncol=len(handles), fontsize=9,
               frameon=False)
    fig.suptitle(f"Fig. {fig_def.number}: {fig_def.title}  (dotted: Q converged, within "
                 "1 % of its final value)", fontsize=10)
    return fig


def trajectory_figure(example: Example) -> MplFigure:
    """Top view of the example: users by kind, served or not, the path as arrows.

    Arrows join the hover points the UAV serves from (above a ground user; beside an
    aerial user flying near the service altitude), numbered in service order. One
    legend for the panels, below them.
    """
    algs = list(example.orders)
    fig = _new(4.3, len(algs))
    sc = example.scenario
    xy = sc.positions_enu_m()[:, :2]
    hover = hover_points(sc)[:, :2]  # where the UAV serves from (offset near altitude H)
    aerial = np.array([u.kind == "aerial" for u in sc.users])
    start = np.asarray(sc.uav.start_enu_m[:2], float)
    r = 200.0
    for ax, alg in zip(fig.axes, algs, strict=True):
        order = example.orders[alg]
        served = np.zeros(len(sc.users), bool)
        served[list(order)] = True
        ax.add_patch(_circle(start, r))
        for kind, mask, marker in (("ground", ~aerial, "o"), ("aerial", aerial, "^")):
            for ok, face in ((True, None), (False, "none")):
                sel = mask & (served == ok)
                if sel.any():
                    ax.scatter(xy[sel, 0], xy[sel, 1], marker=marker, s=40,
                               facecolors=face or ("tab:green" if kind == "ground"
                                                   else "tab:purple"),
                               edgecolors="tab:green" if kind == "ground" else "tab:purple",
                               label=f"{kind}, {'served' if ok else 'not served'}")
        path = np.vstack([start, hover[list(order)]]) if order else start[None, :]
        for k in range(len(path) - 1):
            ax.annotate("", xy=tuple(path[k + 1]), xytext=tuple(path[k]),
                        arrowprops={"arrowstyle": "->", "color": "tab:blue", "lw": 1.1})
        for k, i in enumerate(order, 1):
            ax.text(hover[i, 0] + 5, hover[i, 1] + 5, str(k), fontsize=7, color="tab:blue")
        ax.plot(*start, marker="*", color="black", markersize=11, linestyle="none",
                label="start")
        visits = timeline(example.problem, order)
        n_aer = int(aerial[list(order)].sum()) if order else 0
        end = visits[-1].done_s if visits else 0.0
        ax.set_title(f"{LABELS.get(alg, alg)}\n{len(order)} served ({n_aer} aerial), done "
                     f"at {end:.1f} s", fontsize=9)
        ax.set_aspect("equal")
        ax.set_xlim(-1.1 * r, 1.1 * r)
        ax.set_ylim(-1.1 * r, 1.1 * r)
        ax.tick_params(labelsize=8)
        ax.set_xlabel("east (m)", fontsize=9)
        ax.set_ylabel("north (m)", fontsize=9)
        ax.grid(alpha=0.3)
    # every kind that occurs in any panel, once
    seen: dict[str, Artist] = {}
    for ax in fig.axes:
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            seen.setdefault(lab, h)
    fig.legend(list(seen.values()), list(seen), loc="outside lower center", ncol=len(seen),
               fontsize=9, frameon=False)
    s = example.setting
    fig.suptitle(f"Fig. 8: example trajectory (U = {s.n_users}, T = {s.endurance_s:g} s, "
                 f"{s.n_aerial} aerial, run {example.run})", fontsize=10)
    return fig


def _circle(centre: np.ndarray, radius_m: float) -> Circle:
    from matplotlib.patches import Circle

    return Circle(tuple(centre), radius_m, fill=False, linestyle=":", color="gray")


__all__ = ["convergence_figure", "sweep_figure", "trajectory_figure"]
