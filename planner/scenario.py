"""The scenario: who the users are, what the UAV and the radio are, how to plan.

`load_scenario(path)` reads a users.yaml file, validates it and returns a frozen
`Scenario`. Validation has three layers, and every problem of the file is reported in
one go, one line each, naming the file and the field (`ScenarioError`):

1. types and ranges of every field (pydantic v2; the ranges below are in the schema);
2. rules across fields (one position, one data size, unique ids, the altitude
   conventions, geodetic positions need an origin), checked on every part of the file
   that is valid on its own, so a bad field elsewhere does not hide them;
3. the radio links: a rate and a service time A_i / c_i that are finite numbers.

`scenario_json_schema()` gives the JSON Schema of the file format for editors.
Defaults are the paper's Table I.
"""

from __future__ import annotations

import difflib
import functools
import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal, get_args

import numpy as np
import yaml
from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    TypeAdapter,
    ValidationError,
    field_validator,
)

from planner.errors import ScenarioError
from planner.geo import GeoPoint, geodetic_to_enu
from planner.power import Battery
from planner.profiles import PROFILES
from planner.wind import (
    CALM,
    HEIGHT_MAX_M,
    REFERENCE_HEIGHT_M,
    TURBULENCE_MAX_M_S,
    WIND_SPEED_MAX_M_S,
    Wind,
    from_air_velocity,
)

Algorithm = Literal[
    "double-q", "double-q-paper", "q-learning", "q-learning-paper", "random", "exact",
    "heuristic",
]
TIME_LIMIT_MAX_S = 86_400.0  # planner.time_limit_s: a day
PRIORITY_MAX = 1e6  # users[].priority: weights beyond a million to one are a typo
TimingMode = Literal["paper", "ruckig"]
ALGORITHMS: tuple[str, ...] = get_args(Algorithm)

# Data-size keys a user may give, with their factor to megabits.
DATA_UNITS_TO_MBIT: dict[str, float] = {
    "data_kbit": 1e-3,
    "data_mbit": 1.0,
    "data_gbit": 1e3,
    "data_kbyte": 8e-3,
    "data_mbyte": 8.0,
    "data_gbyte": 8e3,
}
_BITS_PER_UNIT = {"kbit": 1e3, "mbit": 1e6, "gbit": 1e9, "kbyte": 8e3, "mbyte": 8e6,
                  "gbyte": 8e9}

# Ranges of the physical quantities: generous, but physical. A value outside them is a
# typo or a unit mistake, and far enough out it would overflow the radio model, the
# timing or the mission file (1e300 m/s, 1e306 GB). pydantic enforces them and writes
# them into the JSON Schema.
HORIZONTAL_MAX_M = 100_000.0  # |east|, |north| of every position: 100 km from the origin
UP_RANGE_M = (-1_000.0, 10_000.0)  # up of every position, geo alt_m, origin alt_amsl_m
ALTITUDE_RANGE_M = (1.0, 10_000.0)  # service altitude H
SPEED_RANGE_M_S = (0.1, 300.0)  # c_U, climb and descent speeds
ACCEL_RANGE_M_S2 = (0.01, 1e4)  # 1e4 (and jerk 1e8): the paper profile's "unlimited"
JERK_RANGE_M_S3 = (0.01, 1e8)
DATA_MAX_BIT = 1e15  # A_i: 125 TB
ENDURANCE_MAX_S = 100_000.0  # T_i: 27.8 h
SEED_MAX = 2**31 - 1  # the learners use seeds modulo 2^31 - 1
EPISODES_MAX = 10_000_000  # learning episodes: beyond this a plan takes hours
EXACT_MAX_USERS = 24  # planner.solvers.exact.MAX_USERS: (set, last) keys fill 29 bits


def _not_bool(value: Any) -> Any:
    """Refuse a boolean where a number is due (YAML 1.1 reads yes/no/on/off as booleans)."""
    if isinstance(value, bool):
        raise ValueError(
            f"expected a number, got {str(value).lower()} (YAML reads yes, no, on, off, "
            "true and false as booleans)"
        )
    return value


def _whole(value: Any) -> Any:
    """Like _not_bool, and a numeric string of a whole number ('1e3') as an int."""
    value = _not_bool(value)
    if isinstance(value, str):
        try:
            return int(value)
        except ValueError:
            try:
                number = float(value)
            except ValueError:
                return value  # pydantic says what is wrong
            if math.isfinite(number) and number.is_integer() and abs(number) <= 2**63:
                return int(number)
    return value


_NUMBER = BeforeValidator(_not_bool)  # after Field(...), or the schema loses its ranges
_WHOLE = BeforeValidator(_whole)


def _real(lo: float | None = None, hi: float | None = None, *, lo_open: bool = False) -> Any:
    """Field constraints of a finite real in [lo, hi] (or (lo, hi] with lo_open)."""
    return Field(gt=lo if lo_open else None, ge=None if lo_open else lo, le=hi,
                 allow_inf_nan=False)


Horizontal = Annotated[float, _real(-HORIZONTAL_MAX_M, HORIZONTAL_MAX_M), _NUMBER]
Up = Annotated[float, _real(*UP_RANGE_M), _NUMBER]
Enu = tuple[Horizontal, Horizontal, Up]
Speed = Annotated[float, _real(*SPEED_RANGE_M_S), _NUMBER]
Accel = Annotated[float, _real(*ACCEL_RANGE_M_S2), _NUMBER]
Jerk = Annotated[float, _real(*JERK_RANGE_M_S3), _NUMBER]
Seed = Annotated[int, Field(ge=0, le=SEED_MAX), _WHOLE]
Unit = Annotated[float, _real(0.0, 1.0), _NUMBER]


def _data_size(key: str) -> Any:
    """Field constraints of one data_<unit> key: positive, at most DATA_MAX_BIT in that unit."""
    hi = DATA_MAX_BIT / _BITS_PER_UNIT[key.removeprefix("data_")]
    return _real(0.0, hi, lo_open=True)


# --------------------------------------------------------------------------- file schema


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class OriginModel(_Strict):
    """Geodetic home: where ENU (0, 0, 0) is; used for export to a map/autopilot."""

    lat_deg: Annotated[float, _real(-90, 90), _NUMBER] = Field(
        description="latitude, degrees WGS-84")
    lon_deg: Annotated[float, _real(-180, 180), _NUMBER] = Field(
        description="longitude, degrees WGS-84")
    alt_amsl_m: Up = Field(description="ground altitude of the home, metres above MSL")


class GeoPositionModel(_Strict):
    """A user position in geodetic form (needs `origin`; within 100 km of it)."""

    lat_deg: Annotated[float, _real(-90, 90), _NUMBER]
    lon_deg: Annotated[float, _real(-180, 180), _NUMBER]
    alt_m: Up = Field(0.0, description="metres above the origin's ground level")


CAPACITY_MAX_MAH = 1_000_000.0  # a 1000 Ah pack: far beyond any multirotor's
CAPACITY_MAX_WH = 100_000.0
VOLTAGE_MAX_V = 1_000.0
POWER_MAX_W = 1e6
Power = Annotated[float, _real(0.0, POWER_MAX_W), _NUMBER]


class PowerOverrideModel(_Strict):
    """Overrides of the vehicle profile's power model (planner.power.PowerModel): the
    rotary-wing terms of Zeng et al. 2019 eq. (12), climb and descent; docs/energy.md."""

    blade_profile_w: Power | None = Field(None, description="blade profile power P0, W")
    induced_w: Power | None = Field(None, description="induced power in hover Pi, W")
    tip_speed_m_s: Speed | None = Field(None, description="rotor blade tip speed U_tip, m/s")
    induced_velocity_m_s: Speed | None = Field(
        None, description="mean rotor induced velocity in hover v0, m/s")
    parasite_w_s3_m3: Power | None = Field(
        None, description="parasite coefficient d0 rho s A / 2, W per (m/s)^3")
    climb_w_s_m: Power | None = Field(None, description="power added per m/s of climb, W s/m")
    descent_w_s_m: Power | None = Field(
        None, description="power saved per m/s of descent, W s/m")
    takeoff_ground_w: Power | None = Field(
        None, description="mean power on the ground during the take-off overhead, W")
    landing_ground_w: Power | None = Field(
        None, description="mean power on the ground from touchdown to the disarm, W")


class BatteryModel(_Strict):
    """The battery (issue 22): give exactly one of capacity_mah and capacity_wh. Without
    a battery: no energy constraint (the summary still reports the predicted energy)."""

    capacity_mah: Annotated[float, _real(0.0, CAPACITY_MAX_MAH, lo_open=True),
                            _NUMBER] | None = Field(None, description="capacity, mAh")
    capacity_wh: Annotated[float, _real(0.0, CAPACITY_MAX_WH, lo_open=True),
                           _NUMBER] | None = Field(None, description="capacity, Wh")
    voltage_v: Annotated[float, _real(0.0, VOLTAGE_MAX_V, lo_open=True), _NUMBER] = Field(
        description="nominal pack voltage, V (mAh = Wh / V)")
    reserve_pct: Annotated[float, Field(ge=0.0, lt=100.0, allow_inf_nan=False),
                           _NUMBER] = Field(
        20.0, description="charge that must be left at landing, % of the capacity")


class UavModel(_Strict):
    """The UAV base station (Table I: H = 100 m, c_U = 50 m/s)."""

    start_enu_m: Enu = Field(
        (0.0, 0.0, 0.0), description="take-off point (ENU metres; z = 0 is on the ground)"
    )
    altitude_m: Annotated[float, _real(*ALTITUDE_RANGE_M), _NUMBER] = Field(
        100.0, description="service altitude H, metres above origin")
    speed_m_s: Speed = Field(50.0, description="cruise speed c_U, m/s")
    profile: str = Field(
        "arducopter",
        description="vehicle profile for ruckig timing: arducopter, px4 or paper (limits "
        "and autopilot overheads; the cruise speed is speed_m_s)",
    )
    max_speed_m_s: Speed | None = Field(
        None, description="same as speed_m_s (c_U, the most the vehicle flies); give one"
    )
    max_accel_m_s2: Accel | None = Field(None, description="override of the profile, m/s^2")
    max_jerk_m_s3: Jerk | None = Field(None, description="override of the profile, m/s^3")
    climb_speed_m_s: Speed | None = Field(None, description="override of the profile, m/s")
    descent_speed_m_s: Speed | None = Field(None, description="override of the profile, m/s")
    max_airspeed_m_s: Speed | None = Field(
        None, description="override of the profile: the fastest the vehicle flies through "
        "the air (its lean-angle limit against its drag), m/s; sets its ground speed in wind")
    power: PowerOverrideModel | None = Field(
        None, description="overrides of the profile's power model (docs/energy.md)")

    @field_validator("profile")
    @classmethod
    def _known_profile(cls, name: str) -> str:
        if name not in PROFILES:
            raise ValueError(f"unknown profile {name!r}; known: {', '.join(sorted(PROFILES))}")
        return name


class RadioModel(_Strict):
    """Channel and link parameters (Table I)."""

    tx_power_w: Annotated[float, _real(1e-6, 1e3), _NUMBER] = Field(
        5.0, description="UAV transmit power P, watts")
    bandwidth_hz: Annotated[float, _real(1e3, 1e11), _NUMBER] = Field(
        1e6, description="bandwidth B, Hz")
    noise_dbm: Annotated[float, _real(-200.0, 60.0), _NUMBER] = Field(
        -74.0, description="noise power sigma^2, dBm")
    carrier_hz: Annotated[float, _real(1e6, 1e12), _NUMBER] = Field(
        35e9, description="mmWave carrier f for aerial links, Hz")
    path_loss_exponent: Annotated[float, _real(1.0, 8.0), _NUMBER] = Field(
        2.0, description="alpha, ground links")
    eta_nlos: Annotated[float, _real(0.0, 1.0, lo_open=True), _NUMBER] = Field(
        0.3, description="NLoS attenuation factor (linear gain multiplier), ground links"
    )
    eta_los_db: Annotated[float, _real(0.0, 100.0), _NUMBER] = Field(
        2.0, description="extra LoS attenuation of aerial links, dB")
    env_x: Annotated[float, _real(0.0, 100.0, lo_open=True), _NUMBER] = Field(
        11.95, description="environment parameter X of the LoS probability")
    env_y: Annotated[float, _real(0.0, 2.0, lo_open=True), _NUMBER] = Field(
        0.136, description="environment parameter Y of the LoS probability")
    elevation_unit: Literal["deg", "rad"] = Field(
        "deg", description="unit of the elevation angle in the LoS probability (X, Y fit degrees)"
    )


class ServiceModel(_Strict):
    """Where the UAV hovers while it serves, and the paper's altitude conventions."""

    aerial_min_separation_m: Annotated[float, _real(1.0, 1000.0), _NUMBER] = Field(
        20.0,
        description="least UAV-to-aerial-user distance while serving; the hover point is "
        "moved horizontally when |H - h_i| is smaller",
    )
    aerial_min_alt_m: Annotated[float, _real(0.0, UP_RANGE_M[1]), _NUMBER] = Field(
        50.0, description="aerial users must fly at least this")
    ground_alt_tolerance_m: Annotated[float, _real(0.0, 100.0), _NUMBER] = Field(
        0.0, description="ground users must be within this of z = 0"
    )


class PlannerModel(_Strict):
    """Which solver, with which hyper-parameters (Table I: alpha 0.5, gamma 0.8, eps 0.5)."""

    algorithm: Algorithm = "double-q"
    timing: TimingMode = Field(
        "ruckig", description="ruckig: jerk-limited legs of the vehicle profile; paper: d / c_U"
    )
    seed: Seed = 0
    episodes: Annotated[int, Field(ge=1, le=EPISODES_MAX), _WHOLE] | None = Field(
        None, description="learning episodes (default depends on the algorithm)"
    )
    alpha: Annotated[float, _real(0.0, 1.0, lo_open=True), _NUMBER] = Field(
        0.5, description="learning rate alpha_L")
    gamma: Annotated[float, Field(ge=0, lt=1, allow_inf_nan=False), _NUMBER] = Field(
        0.8, description="discount gamma")
    epsilon: Unit | None = Field(
        None,
        description="exploration epsilon (null: 0.5 as in Table I for the paper variants; "
        "double-q and q-learning start at 0.1 and decay to 0)",
    )
    exact_max_users: Annotated[int, Field(ge=0, le=EXACT_MAX_USERS), _WHOLE] = Field(
        20, description="compute the exact optimum up to this many users (the exact "
        f"solver's limit is {EXACT_MAX_USERS})"
    )
    end: Literal["rtl", "land"] = Field("rtl", description="how the mission ends")
    time_limit_s: Annotated[float, _real(0.0, TIME_LIMIT_MAX_S, lo_open=True),
                            _NUMBER] | None = Field(
        None, description="seconds the heuristic may search (the heuristic, and double-q "
        "above 100 users); null: its iteration count alone; --time-limit overrides")
    confidence: Annotated[float, Field(ge=0.5, lt=1.0, allow_inf_nan=False),
                          _NUMBER] | None = Field(
        None, description="plan so that each promised user is served in time with at least "
        "this probability under the wind's gusts (0.5 to 0.999...); null: the mean leg "
        "times; --confidence overrides")
    margin_s: Annotated[float, Field(ge=0, le=600, allow_inf_nan=False),
                        _NUMBER] | None = Field(
        None, description="with ruckig timing, a user is promised only if it finishes at "
        "least this many seconds before its deadline, or margin_percent of its finish "
        "time if that is more: what the timing model is off by on a real autopilot "
        "(docs/wind.md); null: the vehicle profile's promise_margin_s (arducopter 1.5 s, "
        "px4 4.5 s); 0 and 0: promise up to the deadline")
    margin_percent: Annotated[float, Field(ge=0, le=50, allow_inf_nan=False),
                              _NUMBER] = Field(
        3.0, description="see margin_s: percent of the user's finish time")
    mission_time_limit_s: Annotated[float, _real(0.0, ENDURANCE_MAX_S, lo_open=True),
                                    _NUMBER] | None = Field(
        None, description="the mission must have ended by then, seconds from the start: "
        "back home and landed (or landed at the last user with end: land); users it could "
        "not end from in time are not served. Not time_limit_s (the solver's compute time); "
        "null: no limit")


class WindModel(_Strict):
    """The one steady wind of the mission: planner, flight check and SITL all fly in it."""

    speed_m_s: Annotated[float, _real(0.0, WIND_SPEED_MAX_M_S), _NUMBER] = Field(
        0.0, description="mean wind speed, m/s")
    from_deg: Annotated[float, _real(0.0, 360.0), _NUMBER] = Field(
        0.0, description="the direction the wind blows from, degrees clockwise from north "
        "(meteorological, as SIM_WIND_DIR): 90 is a wind from the east")
    turbulence_m_s: Annotated[float, _real(0.0, TURBULENCE_MAX_M_S), _NUMBER] = Field(
        0.0, description="standard deviation of the gusts, m/s (SIM_WIND_TURB)")
    height_m: Annotated[float, _real(0.0, HEIGHT_MAX_M), _NUMBER] = Field(
        REFERENCE_HEIGHT_M, description="the height above the take-off point where the "
        "wind blows at speed_m_s (and above it); below, it weakens as sqrt(height / "
        "height_m), as in ArduPilot SITL (SIM_WIND_T_ALT); 0: the same wind at every height")


class FlightModel(_Strict):
    """Conditions of the JSBSim flight check (validate-mission); the command line overrides."""

    airframe: str | None = Field(None, description="JSBSim airframe; null: the profile's")
    turbulence: Literal["light", "moderate", "severe"] | None = Field(
        None, description="Dryden turbulence (MIL-F-8785C), null for none"
    )
    turbulence_seed: Seed = Field(1, description="turbulence seed")


class UserModel(_Strict):
    """One user: where, what it downloads, how long it waits.

    Exactly one of enu_m / geo and exactly one data_<unit> key: checked by the rules of
    `scenario_from_dict`, so that they are reported even when a field is bad.
    """

    id: Annotated[str, Field(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9_.\-]+$")]
    kind: Literal["ground", "aerial"]
    enu_m: Enu | None = Field(None, description="east, north, up metres")
    geo: GeoPositionModel | None = None
    data_kbit: Annotated[float, _data_size("data_kbit"), _NUMBER] | None = None
    data_mbit: Annotated[float, _data_size("data_mbit"), _NUMBER] | None = None
    data_gbit: Annotated[float, _data_size("data_gbit"), _NUMBER] | None = None
    data_kbyte: Annotated[float, _data_size("data_kbyte"), _NUMBER] | None = None
    data_mbyte: Annotated[float, _data_size("data_mbyte"), _NUMBER] | None = None
    data_gbyte: Annotated[float, _data_size("data_gbyte"), _NUMBER] | None = None
    endurance_s: Annotated[float, _real(0.0, ENDURANCE_MAX_S, lo_open=True), _NUMBER] = Field(
        description="endurance time T_i, seconds from mission start")
    priority: Annotated[float, _real(0.0, PRIORITY_MAX, lo_open=True), _NUMBER] = Field(
        1.0, description="the weight of serving this user in the objective (the summed "
        "priority of users served in time; 1 for all: the paper's count)")
    available_from_s: Annotated[float, _real(0.0, ENDURANCE_MAX_S), _NUMBER] = Field(
        0.0, description="no service before this, seconds from mission start: the UAV "
        "waits, hovering, if it arrives early")

    def size_mbit(self) -> float:
        """The requested data A_i in Mbit (the one data_<unit> key given)."""
        ((key, value),) = ((k, getattr(self, k)) for k in DATA_UNITS_TO_MBIT
                           if getattr(self, k) is not None)
        return float(value) * DATA_UNITS_TO_MBIT[key]


class ScenarioModel(_Strict):
    """A users.yaml file."""

    origin: OriginModel | None = None
    uav: UavModel = UavModel()
    radio: RadioModel = RadioModel()
    service: ServiceModel = ServiceModel()
    planner: PlannerModel = PlannerModel()
    wind: WindModel = WindModel()
    battery: BatteryModel | None = None
    flight: FlightModel = FlightModel()
    users: list[UserModel] = Field(min_length=1)


SECTIONS: dict[str, type[BaseModel]] = {
    "origin": OriginModel, "uav": UavModel, "radio": RadioModel, "service": ServiceModel,
    "planner": PlannerModel, "wind": WindModel, "battery": BatteryModel,
    "flight": FlightModel, "users": UserModel,
}


# --------------------------------------------------------------------------- frozen domain


@dataclass(frozen=True)
class User:
    """A user of the UAV base station; position in ENU metres from the origin."""

    id: str
    kind: Literal["ground", "aerial"]
    enu_m: tuple[float, float, float]
    data_mbit: float
    endurance_s: float
    priority: float = 1.0  # the weight of serving it (issue 23)
    available_from_s: float = 0.0  # no service before this (s from mission start)


@dataclass(frozen=True)
class Uav:
    start_enu_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    altitude_m: float = 100.0
    speed_m_s: float = 50.0
    profile: str = "arducopter"
    overrides: dict[str, float] = field(default_factory=dict)
    # uav.power: overrides of the profile's power model (planner.power.PowerModel fields)
    power_overrides: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class Radio:
    tx_power_w: float = 5.0
    bandwidth_hz: float = 1e6
    noise_dbm: float = -74.0
    carrier_hz: float = 35e9
    path_loss_exponent: float = 2.0
    eta_nlos: float = 0.3
    eta_los_db: float = 2.0
    env_x: float = 11.95
    env_y: float = 0.136
    elevation_unit: Literal["deg", "rad"] = "deg"


@dataclass(frozen=True)
class Service:
    aerial_min_separation_m: float = 20.0
    aerial_min_alt_m: float = 50.0
    ground_alt_tolerance_m: float = 0.0


@dataclass(frozen=True)
class PlannerConfig:
    algorithm: str = "double-q"
    timing: str = "ruckig"
    seed: int = 0
    episodes: int | None = None
    alpha: float = 0.5
    gamma: float = 0.8
    epsilon: float | None = None
    exact_max_users: int = 20
    end: Literal["rtl", "land"] = "rtl"
    time_limit_s: float | None = None
    confidence: float | None = None
    mission_time_limit_s: float | None = None  # the mission ends by then (issue 23)
    # promise a user only with max(margin_s, margin_percent % of its finish) to spare;
    # margin_s None: the vehicle profile's promise_margin_s
    margin_s: float | None = None
    margin_percent: float = 3.0


@dataclass(frozen=True)
class Flight:
    airframe: str | None = None
    turbulence: Literal["light", "moderate", "severe"] | None = None
    turbulence_seed: int = 1


@dataclass(frozen=True)
class Scenario:
    """A validated scenario; immutable, variants via dataclasses.replace."""

    users: tuple[User, ...]
    uav: Uav = Uav()
    radio: Radio = Radio()
    service: Service = Service()
    planner: PlannerConfig = PlannerConfig()
    origin: GeoPoint | None = None
    source: str = "<memory>"
    flight: Flight = Flight()
    wind: Wind = CALM
    battery: Battery | None = None

    def positions_enu_m(self) -> np.ndarray:
        """(U, 3) array of user positions."""
        return np.array([u.enu_m for u in self.users], dtype=float).reshape(-1, 3)


# --------------------------------------------------------------------------- loading

_Loc = tuple[Any, ...]
_Problem = tuple[_Loc, str]  # where (a pydantic-style location) and what

# pydantic error types whose message gains ", got <the value>"
_SHOW_INPUT = {"greater_than", "greater_than_equal", "less_than", "less_than_equal",
               "finite_number", "float_parsing", "int_parsing", "float_type", "int_type",
               "string_too_long", "string_type", "dict_type", "list_type", "tuple_type"}


def _short(value: Any, limit: int = 40) -> str:
    """A value for a message: its repr, on one line and cut to `limit` characters."""
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _key_text(part: Any) -> str:
    """A key of a location as typed in the file, quoted when it is not a plain name."""
    if isinstance(part, str) and part.replace("_", "a").replace("-", "a").isalnum():
        return part
    return _short(part)


def _format_loc(loc: _Loc, data: Any) -> str:
    """Render a location as users[3](id=g04).data_mbit (with the id when it is readable)."""
    out = ""
    node = data
    for part in loc:
        if isinstance(part, int) and isinstance(node, list):
            out += f"[{part}]"
            node = node[part] if 0 <= part < len(node) else None
            uid = node.get("id") if isinstance(node, dict) else None
            if isinstance(uid, str) and uid and len(uid) <= 64 and uid.isprintable():
                out += f"(id={uid})"
        elif isinstance(part, int) and not isinstance(node, dict):
            out += f"[{part}]"  # an item of a tuple, e.g. enu_m[2]
            node = None
        else:
            key = _key_text(part)
            out += f".{key}" if out else key
            node = node.get(part) if isinstance(node, dict) else None
    return out or "<top level>"


def _unknown_key_hint(loc: _Loc) -> str:
    """' (did you mean ...?)' for a misspelt key, or the list of the data size keys."""
    key = loc[-1]
    section = loc[0] if len(loc) >= 2 and isinstance(loc[0], str) else None
    model: type[BaseModel] | None
    if len(loc) == 1:
        model = ScenarioModel
    elif section is None or (section == "users" and len(loc) != 3):
        model = None
    else:
        model = SECTIONS.get(section)
    if model is None or not isinstance(key, str):
        return ""
    if model is UserModel and key.startswith("data"):
        return f" (data size keys: {', '.join(DATA_UNITS_TO_MBIT)})"
    close = difflib.get_close_matches(key, list(model.model_fields), n=1)
    return f" (did you mean {close[0]}?)" if close else ""


def _old_wind_message(value: Any) -> str:
    """What to write instead of the old flight.wind_enu_m_s (the air's velocity vector)."""
    text = ("no longer read: the wind is now one top-level section for the planner, the "
            "flight check and SITL, wind: {speed_m_s: S, from_deg: D} (D the direction it "
            "blows from, degrees clockwise from north)")
    try:
        e, n = float(value[0]), float(value[1])
        w = from_air_velocity(e, n)
    except (TypeError, ValueError, IndexError, KeyError):
        return text
    return (f"{text}; for [{e:g}, {n:g}, ...] write wind: {{speed_m_s: "
            f"{round(w.speed_m_s, 3):g}, from_deg: {round(w.from_deg, 1):g}}}")


def _pydantic_problems(exc: ValidationError) -> list[_Problem]:
    """One problem per pydantic error, in words a user of the file understands."""
    out: list[_Problem] = []
    for err in exc.errors(include_url=False):
        loc = tuple(p for p in err["loc"] if p not in ("function-after", "tagged-union"))
        msg = err["msg"].removeprefix("Value error, ")
        kind = err["type"]
        if kind == "extra_forbidden" and loc == ("flight", "wind_enu_m_s"):
            msg = _old_wind_message(err.get("input"))
        elif kind == "extra_forbidden":
            msg = "unknown key" + _unknown_key_hint(loc)
        elif kind == "missing" and len(loc) > 1 and isinstance(loc[-1], int):
            loc = loc[:-1]
            msg = "a position needs 3 numbers [east, north, up] in metres"
        elif kind == "missing":
            msg = "required field is missing"
        elif kind == "model_type":
            msg = f"expected a mapping (key: value, ...), got {_short(err.get('input'))}"
        elif kind == "int_parsing_size":
            msg = f"Input should be a whole number in range, got {_short(err.get('input'))}"
        elif kind == "string_pattern_mismatch" and loc[-1:] == ("id",):
            msg = ("an id is 1 to 64 letters, digits, '_', '.' or '-', got "
                   f"{_short(err.get('input'))}")
        elif kind in _SHOW_INPUT:
            msg = f"{msg}, got {_short(err.get('input'))}"
        out.append((loc, msg))
    return out


_INVALID: Any = object()  # a field that is invalid (reported by the whole-file validation)


@functools.cache
def _adapter(model: type[BaseModel], name: str) -> TypeAdapter[Any]:
    info = model.model_fields[name]
    ann = info.annotation
    if ann is None:  # pydantic gives every field of a model an annotation
        raise TypeError(f"{model.__name__}.{name} has no annotation")
    # a type form built at run time: nothing a static checker can follow
    form: Any = Annotated[ann, *info.metadata] if info.metadata else ann
    return TypeAdapter(form)


def _checked(model: type[BaseModel], name: str, section: Any) -> Any:
    """Field `name` of a raw `section` of `model`, validated alone; its default when
    absent; _INVALID when it is bad, required and missing, or the section is no mapping.

    The rules read fields one by one like this, so that a bad field elsewhere in the same
    section does not hide them; the errors themselves come from the whole-file validation.
    """
    info = model.model_fields[name]
    if section is None or (isinstance(section, dict) and name not in section):
        return _INVALID if info.is_required() else info.get_default(call_default_factory=True)
    if not isinstance(section, dict):
        return _INVALID
    try:
        return _adapter(model, name).validate_python(section[name])
    except ValidationError:
        return _INVALID


def _valid(*values: Any) -> bool:
    return all(v is not _INVALID for v in values)


def _user_problems(i: int, raw: dict[str, Any], data: dict[str, Any]) -> list[_Problem]:
    """The rules of one user: one position, one data size, altitudes, an origin for geo."""
    loc: _Loc = ("users", i)
    out: list[_Problem] = []
    positions = [k for k in ("enu_m", "geo") if raw.get(k) is not None]
    sizes = [k for k in DATA_UNITS_TO_MBIT if raw.get(k) is not None]
    unknown = [k for k in raw if isinstance(k, str) and k not in UserModel.model_fields]
    # a misspelt key is reported as unknown already, with the names to use
    if not positions and any(k.startswith(("enu", "geo")) for k in unknown):
        positions = ["<misspelt>"]
    if not sizes and any(k.startswith("data") for k in unknown):
        sizes = ["<misspelt>"]
    if len(positions) != 1:
        out.append((loc, "give exactly one position: enu_m: [e, n, u] or "
                         "geo: {lat_deg, lon_deg, alt_m}"))
    if len(sizes) != 1:
        found = f" (found {', '.join(sizes)})" if sizes else ""
        out.append((loc, "give the requested data exactly once, with its unit in the key, "
                         f"e.g. data_mbit: 40{found}"))
    if positions not in (["enu_m"], ["geo"]):
        return out
    kind = _checked(UserModel, "kind", raw)
    place = _checked(UserModel, positions[0], raw)
    if not _valid(place):
        return out
    z = place[2] if positions == ["enu_m"] else place.alt_m
    if positions == ["geo"]:
        origin_raw = data.get("origin")
        if origin_raw is None:
            return [*out, ((*loc, "geo"), "a geodetic position needs a top-level 'origin'")]
        origin = _part(OriginModel, origin_raw)
        if origin is not None:
            e, n, _ = _geo_to_enu(place, origin)
            if max(abs(e), abs(n)) > HORIZONTAL_MAX_M:
                out.append(((*loc, "geo"), f"{math.hypot(e, n) / 1e3:.0f} km from the origin; "
                            f"positions must be within {HORIZONTAL_MAX_M / 1e3:g} km of it "
                            "(east and north)"))
    where = (*loc, "enu_m" if positions == ["enu_m"] else "geo.alt_m")
    service = data.get("service")
    tolerance = _checked(ServiceModel, "ground_alt_tolerance_m", service)
    if kind == "ground" and _valid(tolerance) and abs(z) > tolerance:
        out.append((where, f"ground user at {z:g} m; ground users stand at 0 m (tolerance "
                           f"service.ground_alt_tolerance_m = {tolerance:g})"))
    lowest = _checked(ServiceModel, "aerial_min_alt_m", service)
    if kind == "aerial" and _valid(lowest) and z < lowest:
        out.append((where, f"aerial user at {z:g} m, below service.aerial_min_alt_m = "
                           f"{lowest:g} m"))
    return out


def _part(model: type[BaseModel], raw: Any) -> Any:
    """A whole section validated alone, or None when it has errors."""
    try:
        return model.model_validate(raw)
    except ValidationError:
        return None


def _rule_problems(data: dict[str, Any]) -> list[_Problem]:
    """Rules across fields, on every field that is valid on its own.

    pydantic runs a model's own checks only once all its fields are valid; these run
    regardless, so that one run reports every problem of the file.
    """
    out: list[_Problem] = []
    uav = data.get("uav")
    speed, top = _checked(UavModel, "speed_m_s", uav), _checked(UavModel, "max_speed_m_s", uav)
    if _valid(speed, top) and top is not None and isinstance(uav, dict) \
            and "speed_m_s" in uav and top != speed:
        out.append((("uav", "max_speed_m_s"), "give speed_m_s or max_speed_m_s (the same "
                    "c_U), not two values"))
    start, altitude = _checked(UavModel, "start_enu_m", uav), _checked(UavModel, "altitude_m", uav)
    if _valid(start, altitude) and start[2] > altitude:
        out.append((("uav", "start_enu_m"), f"the start (up {start[2]:g} m) is above the "
                    f"service altitude uav.altitude_m = {altitude:g} m"))
    battery = data.get("battery")
    if isinstance(battery, dict):
        given = [k for k in ("capacity_mah", "capacity_wh") if battery.get(k) is not None]
        if len(given) != 1:
            out.append((("battery",), "give exactly one of capacity_mah and capacity_wh"
                        + (" (got both)" if given else "")))
    users = data.get("users")
    if not isinstance(users, list):
        return out
    first: dict[str, int] = {}
    for i, raw in enumerate(users):
        if not isinstance(raw, dict):
            continue
        uid = raw.get("id")
        if isinstance(uid, str) and uid in first:
            out.append((("users", i, "id"), f"duplicate user id {_short(uid)} "
                        f"(also users[{first[uid]}])"))
        elif isinstance(uid, str):
            first[uid] = i
        start, end = raw.get("available_from_s"), raw.get("endurance_s")
        if (isinstance(start, int | float) and isinstance(end, int | float)
                and not isinstance(start, bool) and not isinstance(end, bool)
                and start >= end):
            out.append((("users", i, "available_from_s"), f"{start:g} s is not before the "
                        f"user's endurance_s ({end:g} s): it could never be served"))
        out += _user_problems(i, raw, data)
    return out


def _sort_key(problem: _Problem) -> tuple[int, int]:
    """File order: top-level keys, then the sections, then the users by index."""
    loc = problem[0]
    head = list(SECTIONS).index(loc[0]) + 1 if loc and loc[0] in SECTIONS else 0
    user = loc[1] if loc[0] == "users" and len(loc) > 1 and isinstance(loc[1], int) else -1
    return head, user


def _lines(problems: Iterable[_Problem], data: Any) -> list[str]:
    """The problems as `location: message` lines, in file order, each once and on one
    line (a short tuple gives one pydantic error per missing item)."""
    lines = (" ".join(f"{_format_loc(loc, data)}: {msg}".split())
             for loc, msg in sorted(problems, key=_sort_key))
    return list(dict.fromkeys(lines))


def _geo_to_enu(geo: GeoPositionModel, origin: OriginModel) -> tuple[float, float, float]:
    g = GeoPoint(geo.lat_deg, geo.lon_deg, origin.alt_amsl_m + geo.alt_m)
    o = GeoPoint(origin.lat_deg, origin.lon_deg, origin.alt_amsl_m)
    e, n, u = (float(v) for v in geodetic_to_enu(g, o))
    return e, n, u


def scenario_from_dict(data: Any, source: str = "<memory>") -> Scenario:
    """Validate a parsed users.yaml mapping; raise ScenarioError listing every problem.

    Also checks the radio link of every user (a finite rate and service time), so that
    a Scenario returned here never makes the planner compute with infinities.
    """
    if not isinstance(data, dict):
        raise ScenarioError(source, ["<top level>: expected a mapping with a 'users' list"])
    problems: list[_Problem] = []
    model = None
    try:
        model = ScenarioModel.model_validate(data)
    except ValidationError as exc:
        problems += _pydantic_problems(exc)
    problems += _rule_problems(data)
    if problems or model is None:
        raise ScenarioError(source, _lines(problems, data))
    scenario = _build(model, source)
    from planner.radio import user_rates_bps  # radio builds on this module's dataclasses

    user_rates_bps(scenario)  # raises ScenarioError for a link that overflows
    return scenario


def _build(model: ScenarioModel, source: str) -> Scenario:
    """The frozen Scenario of a model that passed every check."""
    origin = (
        GeoPoint(model.origin.lat_deg, model.origin.lon_deg, model.origin.alt_amsl_m)
        if model.origin
        else None
    )
    users = []
    for u in model.users:
        if u.enu_m is not None:
            enu = tuple(float(v) for v in u.enu_m)
        else:
            assert u.geo is not None and model.origin is not None
            enu = _geo_to_enu(u.geo, model.origin)
        users.append(User(u.id, u.kind, enu, u.size_mbit(), float(u.endurance_s),  # type: ignore[arg-type]
                          float(u.priority), float(u.available_from_s)))
    overrides = {
        k: float(v)
        for k in ("max_accel_m_s2", "max_jerk_m_s3", "climb_speed_m_s", "descent_speed_m_s",
                  "max_airspeed_m_s")
        if (v := getattr(model.uav, k)) is not None
    }
    speed = model.uav.max_speed_m_s or model.uav.speed_m_s
    power = {} if model.uav.power is None else {
        k: float(v) for k, v in model.uav.power.model_dump().items() if v is not None}
    battery = None
    if (b := model.battery) is not None:
        battery = (Battery(b.capacity_wh, b.voltage_v, b.reserve_pct)
                   if b.capacity_wh is not None
                   else Battery.from_mah(float(b.capacity_mah or 0.0), b.voltage_v,
                                         b.reserve_pct))
    return Scenario(
        users=tuple(users),
        uav=Uav(
            start_enu_m=tuple(float(v) for v in model.uav.start_enu_m),  # type: ignore[arg-type]
            altitude_m=model.uav.altitude_m,
            speed_m_s=speed,
            profile=model.uav.profile,
            overrides=overrides,
            power_overrides=power,
        ),
        radio=Radio(**model.radio.model_dump()),
        service=Service(**model.service.model_dump()),
        planner=PlannerConfig(**model.planner.model_dump()),
        origin=origin,
        source=source,
        flight=Flight(
            airframe=model.flight.airframe,
            turbulence=model.flight.turbulence,
            turbulence_seed=model.flight.turbulence_seed,
        ),
        wind=Wind(model.wind.speed_m_s, model.wind.from_deg, model.wind.turbulence_m_s,
                  model.wind.height_m),
        battery=battery,
    )


def _yaml_problem(exc: yaml.YAMLError, text: str) -> str:
    """One line for a YAML error: where (line, column) and what."""
    mark = getattr(exc, "problem_mark", None)
    if isinstance(exc, yaml.reader.ReaderError):
        before = text[: exc.position]
        line, col = before.count("\n") + 1, exc.position - before.rfind("\n")
        char = exc.character if isinstance(exc.character, str) else chr(exc.character)
        return (f"line {line}, column {col}: not valid YAML (character U+{ord(char):04X} "
                "is not allowed)")
    where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark else ""
    problem = getattr(exc, "problem", None) or getattr(exc, "context", None) or exc
    return f"{where}not valid YAML ({problem})"


def _decode(raw: bytes, path: Path) -> str:
    """The file as UTF-8 text (a BOM is allowed); ScenarioError naming the first bad byte."""
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        before = raw[: exc.start]
        line, col = before.count(b"\n") + 1, exc.start - before.rfind(b"\n")
        raise ScenarioError(str(path), [
            f"line {line}, column {col}: not UTF-8 text (byte 0x{raw[exc.start]:02x}); "
            "save the file as UTF-8"]) from None


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a users.yaml file; raise ScenarioError naming file and field."""
    p = Path(path)
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise ScenarioError(str(p), [f"cannot read the file: {exc.strerror or exc}"]) from None
    text = _decode(raw, p)
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ScenarioError(str(p), [" ".join(_yaml_problem(exc, text).split())]) from None
    except RecursionError:
        raise ScenarioError(str(p), ["not valid YAML (nested too deeply)"]) from None
    except (ValueError, OverflowError) as exc:  # e.g. a date 2024-13-45, a 5000-digit integer
        raise ScenarioError(str(p), [f"not valid YAML ({' '.join(str(exc).split())})"]) from None
    return scenario_from_dict(data, source=str(p))


def scenario_json_schema() -> dict[str, Any]:
    """JSON Schema of the users.yaml format (for editors and external checks)."""
    schema = ScenarioModel.model_json_schema()
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    schema["title"] = "users.yaml (UAV mission planner scenario)"
    user = schema["$defs"]["UserModel"]
    for key in DATA_UNITS_TO_MBIT:
        number = next(s for s in user["properties"][key]["anyOf"] if s.get("type") == "number")
        user["properties"][key] = number | {
            "description": f"requested data A_i in {key[5:]} (give exactly one data_* key)",
        }
    user["allOf"] = [
        {"oneOf": [{"required": [k]} for k in DATA_UNITS_TO_MBIT]},
        {"oneOf": [{"required": ["enu_m"]}, {"required": ["geo"]}]},
    ]
    return schema


def scenario_to_dict(sc: Scenario) -> dict[str, Any]:
    """Render a Scenario as a users.yaml mapping (inverse of scenario_from_dict)."""
    d: dict[str, Any] = {}
    if sc.origin is not None:
        d["origin"] = {
            "lat_deg": sc.origin.lat_deg,
            "lon_deg": sc.origin.lon_deg,
            "alt_amsl_m": sc.origin.alt_amsl_m,
        }
    uav: dict[str, Any] = {
        "start_enu_m": list(sc.uav.start_enu_m),
        "altitude_m": sc.uav.altitude_m,
        "speed_m_s": sc.uav.speed_m_s,
    }
    uav["profile"] = sc.uav.profile
    uav.update(sc.uav.overrides)
    if sc.uav.power_overrides:
        uav["power"] = dict(sc.uav.power_overrides)
    d["uav"] = uav
    d["radio"] = dict(vars(sc.radio))
    d["service"] = dict(vars(sc.service))
    d["planner"] = {k: v for k, v in vars(sc.planner).items() if v is not None}
    if sc.wind != CALM:
        d["wind"] = dict(vars(sc.wind))
    if sc.battery is not None:
        d["battery"] = {"capacity_wh": sc.battery.capacity_wh, "voltage_v": sc.battery.voltage_v,
                        "reserve_pct": sc.battery.reserve_pct}
    if sc.flight != Flight():
        d["flight"] = dict(vars(sc.flight))
    d["users"] = [
        {
            "id": u.id,
            "kind": u.kind,
            "enu_m": [round(c, 3) for c in u.enu_m],
            "data_mbit": round(u.data_mbit, 3),
            "endurance_s": u.endurance_s,
            **({"priority": u.priority} if u.priority != 1.0 else {}),
            **({"available_from_s": u.available_from_s} if u.available_from_s else {}),
        }
        for u in sc.users
    ]
    return d
