"""The Monte Carlo flight check of `validate-mission --runs N`: pieces, runs, aggregate.

One mission is flown N times in JSBSim under the same steady wind, with Dryden turbulence
seeded `seed, seed + 1, ..., seed + N - 1`. Each flight is one deterministic piece:

    FlightPiece (small, frozen, picklable) --fly_piece--> RunResult (compact)
    [RunResult, ...] --aggregate--> MonteCarlo (per user P(served in time), pass rate, ...)

`fly_piece` is a module-level function of a frozen dataclass, so that `planner.engine`
can run it here, in spawned local processes or on a Dask cluster; the piece carries the
mission, its trajectory included. `aggregate` sorts the runs by seed first, so where a
run was flown, and in which order the runs came back, never changes the result.

Served in time: the user's flown completion (flown arrival + service time) is by its
endurance time, the flown reading of eq. (3)'s satisfaction (`UserResult.satisfied_flown`).
Probabilities carry a Wilson score interval (`wilson_interval`), which stays inside [0, 1]
and is not degenerate at 0 or N successes, unlike the normal approximation.

Nothing here reads or writes files.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from planner.flight import FlightLimits, FlightLog, Gusts, Turbulence
from planner.flight.validate import FlyableMission, Validation, evaluate, fly_mission
from planner.timing import DEADLINE_SLACK_S

__all__ = [
    "DEFAULT_TURBULENCE",
    "Z_95",
    "FlightPiece",
    "MonteCarlo",
    "RunResult",
    "RunUser",
    "UserOdds",
    "aggregate",
    "detailed_validation",
    "flight_code_fingerprint",
    "fly_piece",
    "fly_piece_fingerprinted",
    "pieces",
    "run_result",
    "wilson_interval",
]

DEFAULT_TURBULENCE = "light"
"""The turbulence preset of `--runs` when neither the command line nor the scenario names
one: without turbulence every seed flies the same flight."""

Z_95 = 1.959963984540054
"""The standard normal quantile of 97.5 %: a two-sided 95 % interval."""


def wilson_interval(successes: int, n: int, z: float = Z_95) -> tuple[float, float]:
    """The Wilson score interval (low, high) of a binomial proportion successes / n.

    (p + z^2/2n -+ z sqrt(p(1-p)/n + z^2/4n^2)) / (1 + z^2/n) with p = successes / n;
    exactly 0 below at 0 successes and exactly 1 above at n. Raises ValueError unless
    0 <= successes <= n and n >= 1.
    """
    if n < 1 or not 0 <= successes <= n:
        raise ValueError(f"need 0 <= successes <= n and n >= 1, got {successes} of {n}")
    p = successes / n
    z2 = z * z
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = z / (1 + z2 / n) * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n))
    low = 0.0 if successes == 0 else max(0.0, centre - half)
    high = 1.0 if successes == n else min(1.0, centre + half)
    return low, high


# --- one run --------------------------------------------------------------------------


@dataclass(frozen=True)
class FlightPiece:
    """One seeded flight of the mission: everything `fly_piece` needs, and picklable.

    The mission (its trajectory included); the airframe, steady wind (m/s ENU), Dryden
    intensity (`wind_20ft_m_s`, `severity`; None: no Dryden turbulence), SITL's gusts
    (`gusts_m_s`, `planner.flight.simulate.Gusts`) and this run's `seed` of both; the
    limits the flight is judged by. `keep_log`: return the flight log too.
    """

    mission: FlyableMission
    airframe: str
    wind_enu_m_s: tuple[float, float, float]
    wind_20ft_m_s: float | None
    severity: int
    seed: int
    limits: FlightLimits
    dt_s: float = 0.005
    keep_log: bool = False
    gusts_m_s: float = 0.0
    wind_height_m: float = 0.0

    @property
    def turbulence(self) -> Turbulence | None:
        """This run's Dryden turbulence, if any."""
        if self.wind_20ft_m_s is None:
            return None
        return Turbulence(wind_20ft_m_s=self.wind_20ft_m_s, severity=self.severity,
                          seed=self.seed)

    @property
    def gusts(self) -> Gusts | None:
        """This run's SITL gusts, if any."""
        return Gusts(self.gusts_m_s, self.seed) if self.gusts_m_s > 0.0 else None


def pieces(mission: FlyableMission, airframe: str, *, wind_enu_m_s: Sequence[float],
           turbulence: Turbulence | None, runs: int, limits: FlightLimits,
           dt_s: float = 0.005, gusts_m_s: float = 0.0, seed: int = 1,
           wind_height_m: float = 0.0) -> list[FlightPiece]:
    """The `runs` pieces of `mission`, seeds seed (turbulence.seed with Dryden), +1, ...;
    the first keeps its log. Raises ValueError for runs < 1, or for neither turbulence
    nor gusts (every seed would fly the same flight).
    """
    if runs < 1:
        raise ValueError(f"runs must be >= 1, got {runs!r}")
    if turbulence is None and not gusts_m_s > 0.0:
        raise ValueError("a Monte Carlo check needs turbulence or gusts: without either "
                         "every run flies the same flight")
    w = tuple(float(c) for c in wind_enu_m_s)
    first = turbulence.seed if turbulence is not None else seed
    return [
        FlightPiece(mission=mission, airframe=airframe, wind_enu_m_s=(w[0], w[1], w[2]),
                    wind_20ft_m_s=None if turbulence is None else turbulence.wind_20ft_m_s,
                    severity=0 if turbulence is None else turbulence.severity,
                    seed=first + k, limits=limits, dt_s=dt_s, keep_log=k == 0,
                    gusts_m_s=gusts_m_s, wind_height_m=wind_height_m)
        for k in range(runs)
    ]


@dataclass(frozen=True)
class RunUser:
    """One user in one run: served in time when flown, and when its service was done (s)."""

    id: str
    served_in_time: bool
    flown_done_s: float | None


@dataclass(frozen=True)
class RunResult:
    """What one seeded flight says, compactly: the verdict, its reasons, the flown
    duration (last arrival, s; None if the last leg never arrived) and per served user
    whether it was served in time. `log` is the flight log of the piece that kept it."""

    seed: int
    passed: bool
    reasons: tuple[str, ...]
    flown_duration_s: float | None
    users: tuple[RunUser, ...]
    log: FlightLog | None = None


def run_result(seed: int, validation: Validation) -> RunResult:
    """The compact result of a judged flight (`Validation`), for users the plan serves."""
    return RunResult(
        seed=seed,
        passed=validation.passed,
        reasons=validation.reasons,
        flown_duration_s=validation.flown_duration_s,
        users=tuple(RunUser(u.id, u.satisfied_flown, u.flown_done_s)
                    for u in validation.users if u.served),
    )


def fly_piece(piece: FlightPiece) -> RunResult:
    """Fly one piece in JSBSim and judge it (deterministic: same piece, same result)."""
    v = fly_mission(piece.mission, piece.airframe, wind_enu_m_s=piece.wind_enu_m_s,
                    turbulence=piece.turbulence, limits=piece.limits, dt_s=piece.dt_s,
                    gusts=piece.gusts, wind_height_m=piece.wind_height_m)
    result = run_result(piece.seed, v)
    return dataclasses.replace(result, log=v.log) if piece.keep_log else result


# The sources that determine a flight and its judgement (under planner/), and the aircraft.
_FLIGHT_SOURCES = ("flight", "motion.py", "profiles.py", "timing.py", "geo.py")


def flight_code_fingerprint() -> str:
    """Short hash of what determines a run's result: the flight, motion, profile and
    timing sources, the aircraft files and the JSBSim version. A Dask worker must give
    the same value as this process (`planner.engine.require_same`), or its flights
    would differ from a local run's. (It reads those files; it writes nothing.)"""
    import jsbsim

    from planner.engine import hash_files
    from planner.flight.model import aircraft_dir

    h = hashlib.blake2b(digest_size=6)
    # the report draws, it does not fly
    hash_files(h, Path(__file__).resolve().parents[1], _FLIGHT_SOURCES, skip={"report.py"})
    hash_files(h, aircraft_dir(), ["."], pattern="*")
    h.update(str(jsbsim.__version__).encode())
    return h.hexdigest()


@functools.cache
def _process_fingerprint() -> str:
    return flight_code_fingerprint()


def fly_piece_fingerprinted(piece: FlightPiece) -> tuple[str, RunResult]:
    """What a Dask worker runs: `fly_piece`, with the fingerprint of the code that flew it
    (a worker that joined after the check may run other code)."""
    return _process_fingerprint(), fly_piece(piece)


def detailed_validation(mission: FlyableMission, result: RunResult, limits: FlightLimits,
                        notes: Sequence[str] = ()) -> Validation:
    """The full judgement of the run that kept its log (for the report's detail)."""
    if result.log is None:
        raise ValueError(f"run {result.seed} kept no flight log")
    return evaluate(mission, result.log, limits, notes=notes)


# --- the aggregate --------------------------------------------------------------------


@dataclass(frozen=True)
class UserOdds:
    """One user served by the plan, over the runs.

    `served_in_time` of `runs` flights had it done by `endurance_s`; `p_served` their
    share with its Wilson 95 % interval (`p_low`, `p_high`). `done_s` the flown
    completion times of the runs that reached it (sorted by seed), `margins_s` the
    endurance time minus each of them (negative: late).
    """

    id: str
    kind: str
    endurance_s: float
    satisfied_planned: bool
    planned_done_s: float
    served_in_time: int
    runs: int
    p_served: float
    p_low: float
    p_high: float
    done_s: tuple[float | None, ...]

    @property
    def margins_s(self) -> tuple[float | None, ...]:
        """Endurance time minus flown completion per run (s); None: never reached."""
        return tuple(None if d is None else self.endurance_s - d for d in self.done_s)


@dataclass(frozen=True)
class MonteCarlo:
    """N seeded flights of one mission, aggregated (runs sorted by seed).

    `passed` of `runs` flights passed every check (`pass_rate` with its Wilson interval);
    `durations_s` the flown mission durations (None where the last leg never arrived);
    `users` one `UserOdds` per user the plan serves, in the plan's order.
    """

    seeds: tuple[int, ...]
    results: tuple[RunResult, ...]
    passed: int
    pass_low: float
    pass_high: float
    durations_s: tuple[float | None, ...]
    users: tuple[UserOdds, ...]

    @property
    def runs(self) -> int:
        return len(self.seeds)

    @property
    def pass_rate(self) -> float:
        return self.passed / self.runs

    @property
    def all_passed(self) -> bool:
        return self.passed == self.runs

    def duration_stats(self) -> dict[str, float | int | None]:
        """min, 5 %, median, mean, 95 %, max and standard deviation of the flown durations
        (s, numpy's linear percentiles; population std), and how many runs have none."""
        d = np.array([x for x in self.durations_s if x is not None], dtype=float)
        missing = sum(x is None for x in self.durations_s)
        if d.size == 0:
            return {"min": None, "p5": None, "median": None, "mean": None, "p95": None,
                    "max": None, "std": None, "missing": missing}
        p5, median, p95 = np.percentile(d, [5.0, 50.0, 95.0])
        return {"min": float(d.min()), "p5": float(p5), "median": float(median),
                "mean": float(d.mean()), "p95": float(p95), "max": float(d.max()),
                "std": float(d.std()), "missing": missing}

    def reasons(self) -> list[str]:
        """One sentence per failure of the ensemble: failed runs, users at risk."""
        out = []
        failed = [r.seed for r in self.results if not r.passed]
        if failed:
            shown = ", ".join(str(s) for s in failed[:12]) + (", ..." if len(failed) > 12
                                                              else "")
            told = [r for r in self.results if not r.passed and r.reasons][:3]
            why = "; ".join(f"seed {r.seed}: " + ", ".join(r.reasons) for r in told)
            out.append(f"{len(failed)} of {self.runs} runs fail (seeds {shown})"
                       + (f"; {why}" if why else ""))
        for u in self.users:
            if u.satisfied_planned and u.served_in_time < u.runs:
                out.append(f"user {u.id} is served in time in {u.served_in_time} of {u.runs} "
                           f"runs (P {u.p_served:.2f}, 95 % interval {u.p_low:.2f}-"
                           f"{u.p_high:.2f}), though the plan satisfies it")
        return out


def aggregate(results: Iterable[RunResult], mission: FlyableMission) -> MonteCarlo:
    """The Monte Carlo of `results` (any order: they are sorted by seed) of `mission`.

    Raises ValueError for no results, a seed twice, or a run whose users are not the
    ones the mission serves.
    """
    runs = sorted(results, key=lambda r: r.seed)
    if not runs:
        raise ValueError("no runs to aggregate")
    seeds = tuple(r.seed for r in runs)
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"a seed appears twice among {seeds}")
    hovers = {h.id: h for h in mission.trajectory.hovers}
    users = []
    for uid in mission.order:
        flags: list[bool] = []
        done: list[float | None] = []
        for r in runs:
            found = [ru for ru in r.users if ru.id == uid]
            if len(found) != 1:
                raise ValueError(f"run {r.seed} has no result for user {uid!r}")
            flags.append(found[0].served_in_time)
            done.append(found[0].flown_done_s)
        k, n = sum(flags), len(flags)
        low, high = wilson_interval(k, n)
        mu = mission.user(uid)
        planned_done = float(hovers[uid].end_s)
        users.append(UserOdds(
            id=uid, kind=mu.kind, endurance_s=mu.endurance_s,
            satisfied_planned=planned_done <= mu.endurance_s + DEADLINE_SLACK_S,
            planned_done_s=planned_done, served_in_time=k, runs=n, p_served=k / n,
            p_low=low, p_high=high, done_s=tuple(done)))
    passed = sum(r.passed for r in runs)
    plow, phigh = wilson_interval(passed, len(runs))
    return MonteCarlo(
        seeds=seeds,
        # without logs: the aggregate stays small
        results=tuple(dataclasses.replace(r, log=None) for r in runs),
        passed=passed, pass_low=plow, pass_high=phigh,
        durations_s=tuple(r.flown_duration_s for r in runs),
        users=tuple(users),
    )
