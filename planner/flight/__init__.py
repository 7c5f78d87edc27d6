"""JSBSim flight check: our multirotor model, a cascaded controller, the closed loop."""

from planner.flight.controller import CascadeController, Gains, Mixer
from planner.flight.model import AIRFRAMES, Airframe, AirframeSpec, aircraft_dir, load_airframe
from planner.flight.simulate import (
    Envelope,
    FlightCheck,
    FlightLimits,
    FlightLog,
    Gusts,
    HoverCheck,
    LegCheck,
    Trajectory,
    Turbulence,
    airframe_envelope,
    check_flight,
    check_plan,
    fly,
    steady_speed_at_tilt,
)

__all__ = [
    "AIRFRAMES",
    "Airframe",
    "AirframeSpec",
    "CascadeController",
    "Envelope",
    "FlightCheck",
    "FlightLimits",
    "FlightLog",
    "Gains",
    "Gusts",
    "HoverCheck",
    "LegCheck",
    "Mixer",
    "Trajectory",
    "Turbulence",
    "aircraft_dir",
    "airframe_envelope",
    "check_flight",
    "check_plan",
    "fly",
    "load_airframe",
    "steady_speed_at_tilt",
]
