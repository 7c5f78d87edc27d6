"""UAV base-station mission planner: service order by double Q-learning, flown as a mission.

Public API re-exports; see the README for the pipeline.
"""

from planner.errors import (
    FlightCheckError,
    InfeasibleTrajectory,
    MissionFileError,
    PlannerError,
    ScenarioError,
    UploadError,
)
from planner.scenario import Scenario, User, load_scenario
from planner.timing import Problem, Visit, build_problem, timeline

__all__ = [
    "FlightCheckError",
    "InfeasibleTrajectory",
    "MissionFileError",
    "PlannerError",
    "Problem",
    "Scenario",
    "ScenarioError",
    "UploadError",
    "User",
    "Visit",
    "build_problem",
    "load_scenario",
    "timeline",
]
