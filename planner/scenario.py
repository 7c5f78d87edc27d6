"""The scenario: who the users are, what the UAV and the radio are, how to plan.

`load_scenario(path)` reads a users.yaml file, validates it with pydantic v2 (one line
per problem, naming the file and the field) and returns a frozen `Scenario`.
`scenario_json_schema()` gives the JSON Schema of the file format for editors.
Defaults are the paper's Table I.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
import yaml
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    field_validator,
    model_validator,
)

from planner.errors import ScenarioError
from planner.geo import GeoPoint, geodetic_to_enu
from planner.profiles import PROFILES

Algorithm = Literal["double-q", "double-q-paper", "q-learning", "random", "exact"]
TimingMode = Literal["paper", "ruckig"]
ALGORITHMS: tuple[str, ...] = ("double-q", "double-q-paper", "q-learning", "random", "exact")

# Data-size keys a user may give, with their factor to megabits.
DATA_UNITS_TO_MBIT: dict[str, float] = {
    "data_kbit": 1e-3,
    "data_mbit": 1.0,
    "data_gbit": 1e3,
    "data_kbyte": 8e-3,
    "data_mbyte": 8.0,
    "data_gbyte": 8e3,
}

Finite = Annotated[float, Field(allow_inf_nan=False)]
Positive = Annotated[float, Field(gt=0, allow_inf_nan=False)]
NonNegative = Annotated[float, Field(ge=0, allow_inf_nan=False)]


# --------------------------------------------------------------------------- file schema


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class OriginModel(_Strict):
    """Geodetic home: where ENU (0, 0, 0) is; used for export to a map/autopilot."""

    lat_deg: Annotated[float, Field(ge=-90, le=90, description="latitude, degrees WGS-84")]
    lon_deg: Annotated[float, Field(ge=-180, le=180, description="longitude, degrees WGS-84")]
    alt_amsl_m: Finite = Field(description="ground altitude of the home, metres above MSL")


class GeoPositionModel(_Strict):
    """A user position in geodetic form (needs `origin`)."""

    lat_deg: Annotated[float, Field(ge=-90, le=90)]
    lon_deg: Annotated[float, Field(ge=-180, le=180)]
    alt_m: Finite = Field(0.0, description="metres above the origin's ground level")


class UavModel(_Strict):
    """The UAV base station (Table I: H = 100 m, c_U = 50 m/s)."""

    start_enu_m: tuple[Finite, Finite, Finite] = Field(
        (0.0, 0.0, 0.0), description="take-off point (ENU metres; z = 0 is on the ground)"
    )
    altitude_m: Positive = Field(100.0, description="service altitude H, metres above origin")
    speed_m_s: Positive = Field(50.0, description="cruise speed c_U, m/s")
    profile: str = Field(
        "arducopter",
        description="vehicle profile for ruckig timing: arducopter, px4 or paper (limits "
        "and autopilot overheads; the cruise speed is speed_m_s)",
    )
    max_speed_m_s: Positive | None = Field(
        None, description="same as speed_m_s (c_U, the most the vehicle flies); give one"
    )
    max_accel_m_s2: Positive | None = Field(None, description="override of the profile")
    max_jerk_m_s3: Positive | None = Field(None, description="override of the profile")
    climb_speed_m_s: Positive | None = Field(None, description="override of the profile")
    descent_speed_m_s: Positive | None = Field(None, description="override of the profile")

    @field_validator("profile")
    @classmethod
    def _known_profile(cls, name: str) -> str:
        if name not in PROFILES:
            raise ValueError(f"unknown profile {name!r}; known: {', '.join(sorted(PROFILES))}")
        return name

    @model_validator(mode="after")
    def _one_speed(self) -> UavModel:
        if self.max_speed_m_s is not None and "speed_m_s" in self.model_fields_set \
                and self.max_speed_m_s != self.speed_m_s:
            raise ValueError("give speed_m_s or max_speed_m_s (the same c_U), not two values")
        return self


class RadioModel(_Strict):
    """Channel and link parameters (Table I)."""

    tx_power_w: Positive = Field(5.0, description="UAV transmit power P, watts")
    bandwidth_hz: Positive = Field(1e6, description="bandwidth B, Hz")
    noise_dbm: Finite = Field(-74.0, description="noise power sigma^2, dBm")
    carrier_hz: Positive = Field(35e9, description="mmWave carrier f for aerial links, Hz")
    path_loss_exponent: Positive = Field(2.0, description="alpha, ground links")
    eta_nlos: Annotated[float, Field(gt=0, le=1)] = Field(
        0.3, description="NLoS attenuation factor (linear gain multiplier), ground links"
    )
    eta_los_db: Finite = Field(2.0, description="extra LoS attenuation of aerial links, dB")
    env_x: Positive = Field(11.95, description="environment parameter X of the LoS probability")
    env_y: Positive = Field(0.136, description="environment parameter Y of the LoS probability")
    elevation_unit: Literal["deg", "rad"] = Field(
        "deg", description="unit of the elevation angle in the LoS probability (X, Y fit degrees)"
    )


class ServiceModel(_Strict):
    """Where the UAV hovers while it serves, and the paper's altitude conventions."""

    aerial_min_separation_m: Positive = Field(
        20.0,
        description="least UAV-to-aerial-user distance while serving; the hover point is "
        "moved horizontally when |H - h_i| is smaller",
    )
    aerial_min_alt_m: NonNegative = Field(50.0, description="aerial users must fly at least this")
    ground_alt_tolerance_m: NonNegative = Field(
        0.0, description="ground users must be within this of z = 0"
    )


class PlannerModel(_Strict):
    """Which solver, with which hyper-parameters (Table I: alpha 0.5, gamma 0.8, eps 0.5)."""

    algorithm: Algorithm = "double-q"
    timing: TimingMode = Field(
        "ruckig", description="ruckig: jerk-limited legs of the vehicle profile; paper: d / c_U"
    )
    seed: Annotated[int, Field(ge=0)] = 0
    episodes: Annotated[int, Field(ge=1, le=10_000_000)] | None = Field(
        None, description="learning episodes (default depends on the algorithm)"
    )
    alpha: Annotated[float, Field(gt=0, le=1)] = Field(0.5, description="learning rate alpha_L")
    gamma: Annotated[float, Field(ge=0, lt=1)] = Field(0.8, description="discount gamma")
    epsilon: Annotated[float, Field(ge=0, le=1)] | None = Field(
        None,
        description="exploration epsilon (null: 0.5 as in Table I for the paper variants; "
        "double-q and q-learning start at 0.1 and decay to 0)",
    )
    exact_max_users: Annotated[int, Field(ge=0, le=22)] = Field(
        20, description="compute the exact optimum up to this many users"
    )
    end: Literal["rtl", "land"] = Field("rtl", description="how the mission ends")


class FlightModel(_Strict):
    """Conditions of the JSBSim flight check (validate-mission); the command line overrides."""

    airframe: str | None = Field(None, description="JSBSim airframe; null: the profile's")
    wind_enu_m_s: tuple[Finite, Finite, Finite] = Field(
        (0.0, 0.0, 0.0), description="steady wind: velocity of the air, east/north/up m/s"
    )
    turbulence: Literal["light", "moderate", "severe"] | None = Field(
        None, description="Dryden turbulence (MIL-F-8785C), null for none"
    )
    turbulence_seed: Annotated[int, Field(ge=0)] = Field(1, description="turbulence seed")


class UserModel(_Strict):
    """One user: where, what it downloads, how long it waits."""

    model_config = ConfigDict(extra="allow", frozen=True)  # data_<unit> keys are checked below

    id: Annotated[str, Field(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9_.\-]+$")]
    kind: Literal["ground", "aerial"]
    enu_m: tuple[Finite, Finite, Finite] | None = Field(None, description="east, north, up metres")
    geo: GeoPositionModel | None = None
    endurance_s: Positive = Field(description="endurance time T_i, seconds from mission start")

    @model_validator(mode="after")
    def _one_position_one_size(self) -> UserModel:
        if (self.enu_m is None) == (self.geo is None):
            raise ValueError("give exactly one position: enu_m: [e, n, u] or geo: {lat_deg, ...}")
        extra = dict(self.model_extra or {})
        sizes = {k: v for k, v in extra.items() if k in DATA_UNITS_TO_MBIT}
        unknown = sorted(set(extra) - set(sizes))
        if unknown:
            hint = ""
            if any(k.startswith("data") for k in unknown):
                hint = f" (data size keys: {', '.join(DATA_UNITS_TO_MBIT)})"
            raise ValueError(f"unknown key(s) {', '.join(map(repr, unknown))}{hint}")
        if len(sizes) != 1:
            raise ValueError(
                "give the requested data exactly once, with its unit in the key, e.g. data_mbit: 40"
            )
        ((key, value),) = sizes.items()
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ValueError(f"{key} must be a number, got {value!r}")
        if not math.isfinite(value) or value <= 0:
            raise ValueError(f"{key} must be a positive number of {key[5:]}, got {value!r}")
        return self

    def data_mbit(self) -> float:
        ((key, value),) = ((k, v) for k, v in (self.model_extra or {}).items())
        return float(value) * DATA_UNITS_TO_MBIT[key]


class ScenarioModel(_Strict):
    """A users.yaml file."""

    origin: OriginModel | None = None
    uav: UavModel = UavModel()
    radio: RadioModel = RadioModel()
    service: ServiceModel = ServiceModel()
    planner: PlannerModel = PlannerModel()
    flight: FlightModel = FlightModel()
    users: list[UserModel] = Field(min_length=1)

    @field_validator("users")
    @classmethod
    def _unique_ids(cls, users: list[UserModel]) -> list[UserModel]:
        seen: set[str] = set()
        dups = [u.id for u in users if u.id in seen or seen.add(u.id)]  # type: ignore[func-returns-value]
        if dups:
            raise ValueError(f"duplicate user id(s): {', '.join(sorted(set(dups)))}")
        return users


# --------------------------------------------------------------------------- frozen domain


@dataclass(frozen=True)
class User:
    """A user of the UAV base station; position in ENU metres from the origin."""

    id: str
    kind: Literal["ground", "aerial"]
    enu_m: tuple[float, float, float]
    data_mbit: float
    endurance_s: float


@dataclass(frozen=True)
class Uav:
    start_enu_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    altitude_m: float = 100.0
    speed_m_s: float = 50.0
    profile: str = "arducopter"
    overrides: dict[str, float] = field(default_factory=dict)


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


@dataclass(frozen=True)
class Flight:
    airframe: str | None = None
    wind_enu_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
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

    def positions_enu_m(self) -> np.ndarray:
        """(U, 3) array of user positions."""
        return np.array([u.enu_m for u in self.users], dtype=float).reshape(-1, 3)


# --------------------------------------------------------------------------- loading


def _format_loc(loc: tuple[Any, ...], data: Any) -> str:
    """Render a pydantic error location as users[3].data_mbit (with the id when known)."""
    out = ""
    node = data
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
            try:
                node = node[part]
                if isinstance(node, dict) and "id" in node:
                    out += f"(id={node['id']})"
            except (IndexError, KeyError, TypeError):
                node = None
        else:
            out += f".{part}" if out else str(part)
            try:
                node = node[part] if isinstance(node, dict) else None
            except (KeyError, TypeError):
                node = None
    return out or "<top level>"


def _messages(exc: ValidationError, data: Any) -> list[str]:
    lines = []
    for err in exc.errors(include_url=False):
        loc = tuple(p for p in err["loc"] if p not in ("function-after", "tagged-union"))
        msg = err["msg"].removeprefix("Value error, ")
        if err["type"] == "extra_forbidden":
            msg = "unknown key"
        elif err["type"] == "missing" and loc and isinstance(loc[-1], int):
            msg = "a position needs 3 numbers [east, north, up] in metres"
            loc = loc[:-1]
        elif err["type"] == "missing":
            msg = "required field is missing"
        lines.append(f"{_format_loc(loc, data)}: {msg}")
    return lines


def _check_conventions(model: ScenarioModel) -> list[str]:
    """Checks that need the whole file: geodetic positions need an origin; altitudes."""
    problems = []
    svc = model.service
    for i, u in enumerate(model.users):
        where = f"users[{i}](id={u.id})"
        if u.geo is not None and model.origin is None:
            problems.append(f"{where}.geo: a geodetic position needs a top-level 'origin'")
            continue
        z = u.enu_m[2] if u.enu_m is not None else u.geo.alt_m  # type: ignore[union-attr]
        key = "enu_m" if u.enu_m is not None else "geo.alt_m"
        if u.kind == "ground" and abs(z) > svc.ground_alt_tolerance_m:
            problems.append(
                f"{where}.{key}: ground user at {z:g} m; ground users stand at 0 m "
                f"(tolerance service.ground_alt_tolerance_m = {svc.ground_alt_tolerance_m:g})"
            )
        if u.kind == "aerial" and z < svc.aerial_min_alt_m:
            problems.append(
                f"{where}.{key}: aerial user at {z:g} m, below "
                f"service.aerial_min_alt_m = {svc.aerial_min_alt_m:g} m"
            )
    uav = model.uav
    if uav.start_enu_m[2] > uav.altitude_m:
        problems.append("uav.start_enu_m: the start is above the service altitude uav.altitude_m")
    return problems


def scenario_from_dict(data: Any, source: str = "<memory>") -> Scenario:
    """Validate a parsed users.yaml mapping; raise ScenarioError listing every problem."""
    if not isinstance(data, dict):
        raise ScenarioError(source, ["<top level>: expected a mapping with a 'users' list"])
    try:
        model = ScenarioModel.model_validate(data)
    except ValidationError as exc:
        raise ScenarioError(source, _messages(exc, data)) from None
    problems = _check_conventions(model)
    if problems:
        raise ScenarioError(source, problems)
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
            assert u.geo is not None and origin is not None
            g = GeoPoint(u.geo.lat_deg, u.geo.lon_deg, origin.alt_amsl_m + u.geo.alt_m)
            enu = tuple(float(v) for v in geodetic_to_enu(g, origin))
        users.append(User(u.id, u.kind, enu, u.data_mbit(), float(u.endurance_s)))  # type: ignore[arg-type]
    overrides = {
        k: float(v)
        for k in ("max_accel_m_s2", "max_jerk_m_s3", "climb_speed_m_s", "descent_speed_m_s")
        if (v := getattr(model.uav, k)) is not None
    }
    speed = model.uav.max_speed_m_s or model.uav.speed_m_s
    return Scenario(
        users=tuple(users),
        uav=Uav(
            start_enu_m=tuple(float(v) for v in model.uav.start_enu_m),  # type: ignore[arg-type]
            altitude_m=model.uav.altitude_m,
            speed_m_s=speed,
            profile=model.uav.profile,
            overrides=overrides,
        ),
        radio=Radio(**model.radio.model_dump()),
        service=Service(**model.service.model_dump()),
        planner=PlannerConfig(**model.planner.model_dump()),
        origin=origin,
        source=source,
        flight=Flight(
            airframe=model.flight.airframe,
            wind_enu_m_s=tuple(float(v) for v in model.flight.wind_enu_m_s),  # type: ignore[arg-type]
            turbulence=model.flight.turbulence,
            turbulence_seed=model.flight.turbulence_seed,
        ),
    )


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a users.yaml file; raise ScenarioError naming file and field."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ScenarioError(str(p), [f"cannot read the file: {exc.strerror or exc}"]) from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark else ""
        problem = getattr(exc, "problem", exc)
        raise ScenarioError(str(p), [f"{where}not valid YAML ({problem})"]) from None
    return scenario_from_dict(data, source=str(p))


def scenario_json_schema() -> dict[str, Any]:
    """JSON Schema of the users.yaml format (for editors and external checks)."""
    schema = ScenarioModel.model_json_schema()
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    schema["title"] = "users.yaml (UAV mission planner scenario)"
    user = schema["$defs"]["UserModel"]
    user["additionalProperties"] = False
    for key in DATA_UNITS_TO_MBIT:
        user["properties"][key] = {
            "type": "number",
            "exclusiveMinimum": 0,
            "description": f"requested data A_i in {key[5:]} (give exactly one data_* key)",
        }
    user["oneOf"] = [{"required": [k]} for k in DATA_UNITS_TO_MBIT]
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
    d["uav"] = uav
    d["radio"] = dict(vars(sc.radio))
    d["service"] = dict(vars(sc.service))
    d["planner"] = {k: v for k, v in vars(sc.planner).items() if v is not None}
    if sc.flight != Flight():
        d["flight"] = {k: (list(v) if isinstance(v, tuple) else v)
                       for k, v in vars(sc.flight).items()}
    d["users"] = [
        {
            "id": u.id,
            "kind": u.kind,
            "enu_m": [round(c, 3) for c in u.enu_m],
            "data_mbit": round(u.data_mbit, 3),
            "endurance_s": u.endurance_s,
        }
        for u in sc.users
    ]
    return d
