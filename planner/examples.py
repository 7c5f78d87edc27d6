"""Random scenarios in the paper's setting (section IV), for examples and experiments."""

from __future__ import annotations

import numpy as np

from planner.errors import ScenarioError
from planner.geo import GeoPoint
from planner.scenario import SEED_MAX, PlannerConfig, Scenario, Uav, User

# ArduPilot SITL's default home (Canberra Model Aircraft Club), also the flight log's.
DEFAULT_ORIGIN = GeoPoint(-35.363262, 149.165237, 584.0)


def paper_scenario(
    n_users: int = 20,
    seed: int = 0,
    *,
    radius_m: float = 200.0,
    endurance_s: float = 50.0,
    n_aerial: int | None = None,
    speed_m_s: float = 50.0,
    altitude_m: float = 100.0,
    data_mbit: tuple[float, float] = (5.0, 50.0),
    aerial_alt_m: tuple[float, float] = (50.0, 150.0),
    origin: GeoPoint | None = DEFAULT_ORIGIN,
    planner: PlannerConfig | None = None,
) -> Scenario:
    """U users uniform in a disc of radius r around the start, half of them aerial.

    The paper gives neither data sizes nor aerial altitudes: A_i is uniform in
    `data_mbit` and aerial users fly uniformly in `aerial_alt_m` (its "typically greater
    than 50 m"). Seedable: the same arguments give the same scenario.

    Raises ScenarioError for arguments a users.yaml could not hold (so that
    `plan-mission --example paper` always prints a file that loads): fewer than one user,
    n_aerial outside 0..n_users, a seed outside 0..SEED_MAX.
    """
    source = f"paper example (U={n_users}, seed={seed})"
    k_aerial = n_users // 2 if n_aerial is None else n_aerial
    problems = []
    if n_users < 1:
        problems.append(f"users: at least 1 user, got {n_users}")
    if not 0 <= k_aerial <= n_users:
        problems.append(f"n_aerial: between 0 and the {n_users} users, got {k_aerial}")
    if not 0 <= seed <= SEED_MAX:
        problems.append(f"seed: an integer from 0 to {SEED_MAX}, got {seed}")
    if problems:
        raise ScenarioError(source, problems)
    rng = np.random.default_rng(seed)
    aerial = np.zeros(n_users, bool)
    aerial[rng.choice(n_users, k_aerial, replace=False)] = True
    r = radius_m * np.sqrt(rng.random(n_users))
    theta = 2 * np.pi * rng.random(n_users)
    z = np.where(aerial, rng.uniform(*aerial_alt_m, n_users), 0.0)
    data = rng.uniform(*data_mbit, n_users)
    users = tuple(
        User(
            id=f"{'a' if aerial[i] else 'g'}{i + 1:02d}",
            kind="aerial" if aerial[i] else "ground",
            enu_m=(float(r[i] * np.cos(theta[i])), float(r[i] * np.sin(theta[i])), float(z[i])),
            data_mbit=float(data[i]),
            endurance_s=float(endurance_s),
        )
        for i in range(n_users)
    )
    return Scenario(
        users=users,
        uav=Uav(altitude_m=altitude_m, speed_m_s=speed_m_s, profile="paper"),
        planner=planner or PlannerConfig(seed=seed, timing="paper"),
        origin=origin,
        source=source,
    )
