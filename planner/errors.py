"""Exception hierarchy: every error a user can cause or meet derives from PlannerError.

The command-line front ends catch PlannerError and print its message (no traceback);
anything else is a bug.
"""

from __future__ import annotations


class PlannerError(Exception):
    """Base class of every error the planner reports to a user."""


class ScenarioError(PlannerError):
    """A scenario file is malformed; `problems` holds one line per problem."""

    def __init__(self, path: str, problems: list[str]) -> None:
        self.path = path
        self.problems = list(problems)
        super().__init__("\n".join(f"{path}: {p}" for p in self.problems))


class InfeasibleTrajectory(PlannerError):
    """A motion segment cannot be computed within the vehicle limits."""


class MissionFileError(PlannerError):
    """A mission file (.plan / .waypoints) cannot be read or is invalid."""


class UploadError(PlannerError):
    """The mission protocol with an autopilot failed (timeout, rejection, mismatch)."""


class FlightCheckError(PlannerError):
    """The JSBSim flight check could not be run (model missing, bad airframe...)."""


class OutputError(PlannerError):
    """An output file cannot be written (disk full, a directory in the way, no permission).

    The message names the file the user asked for, not the temporary file beside it.
    """


class OverwriteError(PlannerError):
    """An output would replace one of the command's inputs (or another of its outputs)."""
