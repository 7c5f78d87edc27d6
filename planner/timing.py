"""The service problem and its timeline (eqs. (1)-(3), (11)-(13) of the paper).

A `Problem` holds what every solver needs, as arrays: the travel-time matrix (index 0 =
the start, i + 1 = user i; row = from), each user's service (transmission) time and
endurance deadline. `timeline(problem, order)` computes, for a service order, when the UAV
departs towards, arrives at and finishes each user, and whether the user is satisfied.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from planner.motion import (
    Stop,
    build_trajectory,
    paper_travel_time_matrix,
    travel_time_matrix,
    turn_cos,
)
from planner.power import PowerModel
from planner.profiles import VehicleProfile, get_profile, profile_with
from planner.radio import hover_points, transmission_delay_s, user_rates_bps
from planner.scenario import Scenario
from planner.wind import min_headway_m_s

# Completion times are compared with deadlines with this slack, everywhere (solvers too),
# so that a plan that is feasible in one place is feasible in all.
DEADLINE_SLACK_S = 1e-9
# The same for energy against the battery budget.
ENERGY_SLACK_WH = 1e-9


def _frozen(a: NDArray[np.float64]) -> NDArray[np.float64]:
    a = np.ascontiguousarray(a, dtype=np.float64)
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class Problem:
    """Solver input: travel (U+1, U+1), service (U,), deadlines (U,), all seconds.

    Energy (optional; issue 22): `energy_wh[i, j + 1]` is what flying from node i to user j
    and hovering there for its service costs, take-off included on row 0;
    `energy_wh[j + 1, 0]` is what ending the mission from user j costs (the RTL and
    landing, or landing there with `end: land`), `energy_wh[0, 0]` ending it with no user.
    An order is feasible when the sum of its legs and its ending is at most
    `energy_budget_wh` (the battery above its reserve). Without a matrix, energy is free.

    Orienteering terms (optional; issue 23), each defaulting to the paper's problem:
    `priority` (U,) the weight a served user adds to the objective (default 1: the
    paper's count, eq. (13)); `release_s` (U,) no service before it, the UAV waits
    (hovering) when it arrives early (default 0); `mission_time_limit_s` the time by
    which the mission must have ended from its last user (default inf), ending from node
    i taking `end_s[i]` (U+1,) (default `travel_s[:, 0]`, the flight back to the start;
    `end_s[0]`: ending with no user).

    The turn at a hover point (optional): a leg that reverses the heading of the one
    before takes `turn_s` longer than one that goes straight on (the autopilot turns
    the nose toward the next waypoint as a leg starts: `VehicleProfile.waypoint_turn_s`). `travel_s`
    holds the mean over headings; a leg from user j, reached along the unit track u_in
    and left along u_out, takes `-(turn_s / 2) (u_in . u_out)` more (`turn_extra_s`),
    the tracks from `nodes_en_m` (U+1, 2), the horizontal positions of the start and
    the hover points. The first leg (from the take-off) and the ending get no such term.
    With energy, `hover_w` (U+1,) is the power hovering at each node (W): the turn is
    spent hovering at user j and the mean's half comes off the arrival at the next user
    (`motion.build_trajectory`), so such a leg costs `turn_extra_wh` more than
    `energy_wh` says.
    """

    ids: tuple[str, ...]
    travel_s: NDArray[np.float64]
    service_s: NDArray[np.float64]
    deadline_s: NDArray[np.float64]
    timing: str = "ruckig"
    energy_wh: NDArray[np.float64] | None = None
    energy_budget_wh: float = math.inf
    priority: NDArray[np.float64] | None = None
    release_s: NDArray[np.float64] | None = None
    mission_time_limit_s: float = math.inf
    end_s: NDArray[np.float64] | None = None
    turn_s: float = 0.0
    nodes_en_m: NDArray[np.float64] | None = None
    hover_w: NDArray[np.float64] | None = None

    def __post_init__(self) -> None:
        u = len(self.ids)
        object.__setattr__(self, "travel_s", _frozen(self.travel_s))
        object.__setattr__(self, "service_s", _frozen(self.service_s))
        object.__setattr__(self, "deadline_s", _frozen(self.deadline_s))
        if self.travel_s.shape != (u + 1, u + 1):
            raise ValueError(f"travel_s must be ({u + 1}, {u + 1}), got {self.travel_s.shape}")
        if self.service_s.shape != (u,) or self.deadline_s.shape != (u,):
            raise ValueError("service_s and deadline_s must have one entry per user")
        if not (np.all(np.isfinite(self.travel_s)) and np.all(self.travel_s >= 0)):
            raise ValueError("travel_s must be finite and non-negative")
        for name in ("service_s", "deadline_s"):
            a = getattr(self, name)
            if not (np.all(np.isfinite(a)) and np.all(a >= 0)):
                raise ValueError(f"{name} must be finite and non-negative")
        if self.energy_wh is not None:
            object.__setattr__(self, "energy_wh", _frozen(self.energy_wh))
            if self.energy_wh.shape != (u + 1, u + 1):
                raise ValueError(f"energy_wh must be ({u + 1}, {u + 1}), "
                                 f"got {self.energy_wh.shape}")
            if not (np.all(np.isfinite(self.energy_wh)) and np.all(self.energy_wh >= 0)):
                raise ValueError("energy_wh must be finite and non-negative")
        if math.isnan(self.energy_budget_wh) or self.energy_budget_wh < 0:
            raise ValueError("energy_budget_wh must be non-negative (inf: no budget)")
        self._check_orienteering(u)
        if not (math.isfinite(self.turn_s) and self.turn_s >= 0.0):
            raise ValueError("turn_s must be finite and non-negative")
        if self.nodes_en_m is not None:
            object.__setattr__(self, "nodes_en_m", _frozen(self.nodes_en_m))
            if self.nodes_en_m.shape != (u + 1, 2) or not np.all(np.isfinite(self.nodes_en_m)):
                raise ValueError(f"nodes_en_m must be ({u + 1}, 2) finite positions")
        elif self.turn_s > 0.0:
            raise ValueError("turn_s needs nodes_en_m (the positions of the turns)")
        if self.hover_w is not None:
            object.__setattr__(self, "hover_w", _frozen(self.hover_w))
            if self.hover_w.shape != (u + 1,) or not np.all(np.isfinite(self.hover_w)):
                raise ValueError(f"hover_w must have {u + 1} finite entries")

    def _turn_cos(self, before: int, at: int, to: int) -> float | None:
        """cos of the heading change at node `at` (None: no turn term there)."""
        if self.turn_s == 0.0 or at == 0 or self.nodes_en_m is None:
            return None
        p = self.nodes_en_m
        return turn_cos(p[at] - p[before], p[to] - p[at])

    def turn_extra_s(self, before: int, at: int, to: int) -> float:
        """What the leg from node `at` to node `to` takes beyond `travel_s`, having come
        to `at` from node `before` (nodes: 0 the start, i + 1 user i): the turn term of
        the class docstring; 0 from the start, without a turn time or on a leg of
        length 0."""
        c = self._turn_cos(before, at, to)
        return 0.0 if c is None else -0.5 * self.turn_s * c

    def turn_extra_wh(self, before: int, at: int, to: int) -> float:
        """What the leg from node `at` to node `to` costs beyond `energy_wh` (Wh), come
        to `at` from `before`: the turn hovering at `at`, less the mean's half at `to`
        (0 without `hover_w`)."""
        c = self._turn_cos(before, at, to)
        if c is None or self.hover_w is None or to == 0:
            return 0.0
        w = self.hover_w
        return 0.5 * self.turn_s * (float(w[at]) * (1.0 - c) - float(w[to])) / 3600.0

    def leg_s(self, before: int, at: int, to: int) -> float:
        """The flight from node `at` to node `to` (s), come to `at` from `before`:
        `travel_s` plus the turn term."""
        return float(self.travel_s[at, to]) + self.turn_extra_s(before, at, to)

    def _check_orienteering(self, u: int) -> None:
        """Fill in and check the orienteering terms (before the arrays are frozen)."""
        prio = np.ones(u) if self.priority is None else self.priority
        object.__setattr__(self, "priority", _frozen(prio))
        rel = np.zeros(u) if self.release_s is None else self.release_s
        object.__setattr__(self, "release_s", _frozen(rel))
        end = (np.asarray(self.travel_s, np.float64)[:, 0] if self.end_s is None
               else self.end_s)
        object.__setattr__(self, "end_s", _frozen(end))
        assert self.priority is not None and self.release_s is not None
        assert self.end_s is not None
        if self.priority.shape != (u,) or self.release_s.shape != (u,):
            raise ValueError("priority and release_s must have one entry per user")
        if self.end_s.shape != (u + 1,):
            raise ValueError(f"end_s must have {u + 1} entries (start, then users)")
        if not (np.all(np.isfinite(self.priority)) and np.all(self.priority > 0)):
            raise ValueError("priority must be finite and positive")
        for name in ("release_s", "end_s"):
            a = getattr(self, name)
            if not (np.all(np.isfinite(a)) and np.all(a >= 0)):
                raise ValueError(f"{name} must be finite and non-negative")
        if math.isnan(self.mission_time_limit_s) or self.mission_time_limit_s < 0:
            raise ValueError("mission_time_limit_s must be non-negative (inf: no limit)")

    @property
    def n_users(self) -> int:
        return len(self.ids)

    @property
    def orienteering(self) -> bool:
        """Whether priorities, release times or a mission time limit depart from the
        paper's problem (weights 1, no release times, no limit)."""
        assert self.priority is not None and self.release_s is not None
        return bool(np.any(self.priority != 1.0) or np.any(self.release_s > 0.0)
                    or math.isfinite(self.mission_time_limit_s))

    @property
    def energy_bound(self) -> bool:
        """Whether energy constrains orders (a matrix and a finite budget)."""
        return self.energy_wh is not None and math.isfinite(self.energy_budget_wh)


@dataclass(frozen=True)
class Visit:
    """One user's times in a timeline (seconds from mission start)."""

    index: int
    id: str
    depart_s: float  # t^S: the UAV leaves the previous point (eq. (2))
    arrive_s: float  # t^S + t^F (eq. (3))
    done_s: float  # t_i = t^W + t^T (eq. (11))
    deadline_s: float  # T_i
    satisfied: bool  # 1{t_i <= T_i} (eq. (12))
    wait_s: float = 0.0  # hovering until the user's release time (issue 23; 0 in the paper)

    @property
    def margin_s(self) -> float:
        return self.deadline_s - self.done_s


# The step in which each autopilot stores a NAV_WAYPOINT's hold (param1). ArduPilot
# copies it into a uint16 of whole seconds (AP_Mission::mavlink_int_to_mission_cmd,
# `cmd.p1 = packet.param1`) and ArduCopter ends the hold when that many whole seconds
# have passed (ModeAuto::verify_nav_wp); a hold of 0 is no stop. PX4 keeps the float
# (MissionBlock, `time_inside`). docs/mavlink.md has the source lines.
HOLD_STEP_S: dict[str, float] = {"ardupilot": 1.0, "px4": 0.0}


def commanded_holds(service_s: NDArray[np.float64], autopilot: str) -> NDArray[np.float64]:
    """The hold each user gets from `autopilot`, covering its service time.

    ArduPilot: the service time rounded up to whole seconds, at least 1 s (a 0 s hold
    would fly through without stopping). PX4: the service time itself. A service time
    within 1 ns above a whole second is taken as that second (float noise, not data).
    """
    try:
        step = HOLD_STEP_S[autopilot]
    except KeyError:
        known = ", ".join(sorted(HOLD_STEP_S))
        raise ValueError(f"unknown autopilot {autopilot!r}; known: {known}") from None
    s = np.asarray(service_s, dtype=np.float64)
    if step == 0.0:
        return s.copy()
    return np.maximum(np.ceil((s - DEADLINE_SLACK_S) / step) * step, step)


def with_commanded_holds(problem: Problem, autopilot: str) -> Problem:
    """`problem` with each service time replaced by the hold `autopilot` really flies."""
    return dataclasses.replace(problem, service_s=commanded_holds(problem.service_s, autopilot))


def vehicle_profile(scenario: Scenario) -> VehicleProfile:
    """The scenario's vehicle profile, flying at c_U, with its explicit overrides (those
    of its power model too, `uav.power`). ValueError for overrides it cannot take."""
    base = get_profile(scenario.uav.profile)
    extra: dict[str, object] = {}
    if scenario.uav.power_overrides:
        terms: dict[str, Any] = dict(scenario.uav.power_overrides)
        try:
            power = (PowerModel(**terms) if base.power is None
                     else dataclasses.replace(base.power, **terms))
        except TypeError:
            raise ValueError(
                f"uav.power: the {base.name} profile has no power model to override; give "
                "all of blade_profile_w, induced_w, tip_speed_m_s, induced_velocity_m_s and "
                "parasite_w_s3_m3") from None
        extra["power"] = power
    return profile_with(base, max_speed_m_s=scenario.uav.speed_m_s,
                        **scenario.uav.overrides, **extra)


def build_problem(scenario: Scenario, timing: str | None = None) -> Problem:
    """Problem of a scenario: rates from the radio model, travel times by timing mode.

    `paper`: t^F = d / c_U (eq. (1)), the start taken at altitude H (no take-off), in
    still air as in the paper.
    `ruckig`: jerk-limited rest-to-rest legs under the vehicle profile's limits, with its
    autopilot overheads, the take-off climb included in the first leg, each at the ground
    speed the scenario's wind allows (`motion.wind_speeds`): an asymmetric matrix.
    """
    mode = timing or scenario.planner.timing
    pts = hover_points(scenario)
    rates = user_rates_bps(scenario, pts)
    service = transmission_delay_s([u.data_mbit for u in scenario.users], rates)
    start = np.asarray(scenario.uav.start_enu_m, float)
    if mode not in ("paper", "ruckig"):
        raise ValueError(f"unknown timing {mode!r}; use 'paper' or 'ruckig'")
    if mode == "paper":
        travel_s = paper_travel_time_matrix(start, pts, scenario.uav.altitude_m,
                                            scenario.uav.speed_m_s)
    turn_s, nodes = 0.0, None
    if mode == "ruckig":
        profile = vehicle_profile(scenario)
        travel_s = travel_time_matrix(start, pts, scenario.uav.altitude_m, profile,
                                      scenario.wind, min_headway_m_s(scenario.wind))
        if profile.waypoint_turn_s > 0.0:
            turn_s = profile.waypoint_turn_s
            nodes = np.vstack([start[:2], pts[:, :2]]) if len(pts) else start[None, :2]
    limit = scenario.planner.mission_time_limit_s
    end_s = None
    if limit is not None and mode == "ruckig":
        end_s = ending_times_s(scenario, pts)
    return Problem(
        ids=tuple(u.id for u in scenario.users),
        travel_s=travel_s,
        service_s=service,
        deadline_s=np.array([u.endurance_s for u in scenario.users]),
        timing=mode,
        priority=np.array([u.priority for u in scenario.users]),
        release_s=np.array([u.available_from_s for u in scenario.users]),
        mission_time_limit_s=math.inf if limit is None else float(limit),
        end_s=end_s,
        turn_s=turn_s,
        nodes_en_m=nodes,
    )


def ending_times_s(scenario: Scenario, pts: NDArray[np.float64]) -> NDArray[np.float64]:
    """(U+1,) how long ending the mission takes from each hover point (index 0: from
    the start, with no user: 0), as `motion.build_trajectory` flies it: with `end: rtl`
    the climb to the RTL altitude, the flight home, its loiter and the landing; with
    `end: land` the landing there. Each ending starts at rest, so it does not depend on
    the users before it but for the nose an RTL that keeps its heading returns with
    (`VehicleProfile.rtl_keeps_heading`): it is timed with the slowest nose, so the
    solvers' ending is never shorter than the trajectory's (`slowest_rtl_nose`)."""
    profile = vehicle_profile(scenario)
    out = np.zeros(len(pts) + 1)
    for j, p in enumerate(pts):
        traj = build_trajectory(scenario.uav.start_enu_m,
                                [Stop("u", (float(p[0]), float(p[1]), float(p[2])), 0.0)],
                                scenario.uav.altitude_m, profile, scenario.planner.end,
                                scenario.wind, slowest_rtl_nose=True)
        out[j + 1] = traj.duration_s - traj.arrivals["u"]
    return out


def timeline(problem: Problem, order: tuple[int, ...] | list[int]) -> tuple[Visit, ...]:
    """Times of every user in `order` (user indices), served back to back.

    A user reached before its release time is served from then on (the UAV hovers):
    done = max(arrive, release) + service; without release times, eq. (11)'s sum.
    """
    assert problem.release_s is not None
    t = 0.0
    before = pos = 0
    out = []
    for i in order:
        arrive = t + problem.leg_s(before, pos, i + 1)
        wait = max(0.0, float(problem.release_s[i]) - arrive)
        done = arrive + wait + float(problem.service_s[i])
        deadline = float(problem.deadline_s[i])
        out.append(
            Visit(i, problem.ids[i], t, arrive, done, deadline,
                  done <= deadline + DEADLINE_SLACK_S, wait)
        )
        t, before, pos = done, pos, i + 1
    return tuple(out)


def mission_end_s(problem: Problem, order: tuple[int, ...] | list[int]) -> float:
    """When the mission flying `order` (late users included) has ended: the last user's
    finish plus `end_s` from it."""
    assert problem.end_s is not None
    visits = timeline(problem, order)
    if not visits:
        return float(problem.end_s[0])
    return visits[-1].done_s + float(problem.end_s[visits[-1].index + 1])


def within_time_limit(problem: Problem, order: tuple[int, ...] | list[int]) -> bool:
    """Whether the mission flying `order` ends by `mission_time_limit_s`."""
    return mission_end_s(problem, order) <= problem.mission_time_limit_s + DEADLINE_SLACK_S


def served_value(problem: Problem, order: tuple[int, ...] | list[int]) -> float:
    """The summed priority of the users of `order` that finish in time (issue 23's
    objective; with unit priorities the count of (13)). 0 when the order breaks the
    mission time limit: it cannot be flown at all."""
    assert problem.priority is not None
    if not within_time_limit(problem, order):
        return 0.0
    return float(sum(problem.priority[v.index] for v in timeline(problem, order)
                     if v.satisfied))


def skip_unsatisfiable(problem: Problem, order: tuple[int, ...] | list[int]) -> tuple[int, ...]:
    """Keep, in order, only users that can still be finished in time (others not flown to).

    With an energy budget, a user is also skipped when serving it would leave too little
    energy to end the mission from it: the kept order always fits the budget (as long as
    ending the mission with no user does). Likewise with a mission time limit: a user is
    skipped when the mission could not end by the limit from it. A user reached before
    its release time is served from then on.
    """
    assert problem.release_s is not None and problem.end_s is not None
    t = 0.0
    e = 0.0
    before = pos = 0
    kept = []
    energy = problem.energy_wh if problem.energy_bound else None
    limit = problem.mission_time_limit_s + DEADLINE_SLACK_S
    for i in order:
        arrive = t + problem.leg_s(before, pos, i + 1)
        done = max(arrive, float(problem.release_s[i])) + float(problem.service_s[i])
        if done > problem.deadline_s[i] + DEADLINE_SLACK_S:
            continue
        if done + float(problem.end_s[i + 1]) > limit:
            continue
        if energy is not None:
            spent = e + float(energy[pos, i + 1]) + problem.turn_extra_wh(before, pos, i + 1)
            if spent + float(energy[i + 1, 0]) > problem.energy_budget_wh + ENERGY_SLACK_WH:
                continue
            e = spent
        kept.append(int(i))
        t, before, pos = done, pos, i + 1
    return tuple(kept)


def order_energy_wh(problem: Problem, order: tuple[int, ...] | list[int]) -> float:
    """Energy of flying `order` and ending the mission (0 without an energy matrix)."""
    if problem.energy_wh is None:
        return 0.0
    nodes = [0, 0, *(int(i) + 1 for i in order), 0]  # a leading 0: "come from" the start
    return float(sum(problem.energy_wh[a, b] + problem.turn_extra_wh(z, a, b)
                     for z, a, b in zip(nodes, nodes[1:], nodes[2:], strict=False)))


def within_energy(problem: Problem, order: tuple[int, ...] | list[int]) -> bool:
    """Whether `order`, ended from its last user, fits the energy budget."""
    return order_energy_wh(problem, order) <= problem.energy_budget_wh + ENERGY_SLACK_WH


def satisfied_count(problem: Problem, order: tuple[int, ...] | list[int]) -> int:
    """Number of satisfied users (the objective of (13)) when serving `order`."""
    return sum(v.satisfied for v in timeline(problem, order))
