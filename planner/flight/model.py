"""JSBSim airframes for the flight check: where the models live, what they are, how to load them.

An airframe is a JSBSim multirotor model plus the few figures the controller and the
envelope need (mass, inertia, rotor layout, motor and propeller constants, drag area,
tilt limit). The figures are read from the model itself, so the XML stays the single
source of truth: mass, inertia and drag from a loaded JSBSim instance, the rotor layout
and the motor/propeller constants from the propulsion XML.

Built-in airframes (`AIRFRAMES`):

- ``quad_x``: our own 3 kg X quadrotor in ``aircraft/quad_x``, fitted to the quad that
  ArduCopter SITL flies (mass, drag per body axis, 30 deg tilt; see docs/flight.md).
- ``F450``: the DJI F450 model bundled with the jsbsim package (1.4 kg). Its own rate
  loops stay disengaged; the planner's controller drives its four ESC inputs.

The aircraft directory of the planner's own models is, in order: the environment
variable ``PLANNER_AIRCRAFT_DIR``, else ``planner/aircraft`` inside the installed package
(where a wheel puts the repository's ``aircraft/``), else ``aircraft/`` beside the
``planner`` package (the repository checkout; an editable install keeps it there).
"""

from __future__ import annotations

import contextlib
import functools
import math
import os
import xml.etree.ElementTree as ET
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import jsbsim

from planner.errors import FlightCheckError

__all__ = [
    "AIRFRAMES",
    "Airframe",
    "AirframeSpec",
    "Motor",
    "Propeller",
    "Rotor",
    "aircraft_dir",
    "load_airframe",
    "new_fdm",
    "quiet_jsbsim",
    "throttle_coefficients",
    "throttle_for_thrust",
]

G_M_S2 = 9.80665
RHO_SL_KG_M3 = 1.225  # ISA sea level, the density the envelope and the mixer assume

_FT = 0.3048
_LBF = 4.4482216152605
_SLUG = 14.59390294
_SLUG_FT2 = _SLUG * _FT * _FT

_LENGTH_M = {"M": 1.0, "FT": _FT, "IN": 0.0254}
_INERTIA_KG_M2 = {"KG*M2": 1.0, "SLUG*FT2": _SLUG_FT2}


@dataclass(frozen=True)
class AirframeSpec:
    """Where an airframe's JSBSim model lives and how the planner drives its motors.

    `source` is "planner" for models under the planner's aircraft directory and
    "jsbsim" for models bundled with the jsbsim package. `motor_properties` are the
    JSBSim properties that take each motor's throttle (0..1), in engine order.
    `properties` are set after loading, before the initial conditions are applied.
    """

    name: str
    source: Literal["planner", "jsbsim"]
    max_tilt_deg: float
    motor_properties: tuple[str, ...] = tuple(f"fcs/throttle-cmd-norm[{i}]" for i in range(4))
    properties: tuple[tuple[str, float], ...] = ()
    description: str = ""

    def __post_init__(self) -> None:
        if not 0.0 < self.max_tilt_deg < 80.0:
            raise ValueError(f"max_tilt_deg must be in (0, 80), got {self.max_tilt_deg!r}")
        if len(self.motor_properties) != 4:
            raise ValueError(
                f"motor_properties must name 4 properties, got {self.motor_properties!r}"
            )


AIRFRAMES: dict[str, AirframeSpec] = {
    "quad_x": AirframeSpec(
        name="quad_x",
        source="planner",
        # ArduCopter's ANGLE_MAX default, 3000 cdeg: the lean the SITL quad it is fitted
        # to flies at most (AC_PosControl limits its acceleration to it)
        max_tilt_deg=30.0,
        description="planner's 3 kg X quadrotor, fitted to ArduCopter SITL's quad "
        "(aircraft/quad_x)",
    ),
    "F450": AirframeSpec(
        name="F450",
        source="jsbsim",
        max_tilt_deg=35.0,
        # The F450's FCS adds fcs/cmd??_ext_nd to each ESC command after its own mixer.
        # With fcs/ScasEngage 0 (its default) its rate loops output nothing and
        # fcs/throttle-cmd-norm stays 0, so these inputs alone drive the ESCs.
        motor_properties=(
            "fcs/cmdFR_ext_nd",
            "fcs/cmdAL_ext_nd",
            "fcs/cmdFL_ext_nd",
            "fcs/cmdAR_ext_nd",
        ),
        properties=(("fcs/ScasEngage", 0.0),),
        description="DJI F450 model bundled with jsbsim, driven through its ESC inputs",
    ),
}


@dataclass(frozen=True)
class Rotor:
    """One rotor: hub position in body axes (x forward, y right, z down; metres from the
    CG) and `spin` +1 when its reaction torque yaws the body nose-right (a rotor turning
    counter-clockwise seen from above; JSBSim sense +1 on an upward thruster)."""

    x_m: float
    y_m: float
    z_m: float
    spin: float


@dataclass(frozen=True)
class Motor:
    """JSBSim brushless DC motor constants: Kv (rpm/V), winding resistance (ohm),
    no-load current (A) and the voltage at throttle 1 (V)."""

    kv_rpm_v: float
    resistance_ohm: float
    no_load_current_a: float
    max_volts: float

    @property
    def torque_constant_nm_a(self) -> float:
        """Kt = 60 / (2 pi Kv), N m per A."""
        return 60.0 / (2.0 * math.pi * self.kv_rpm_v)


@dataclass(frozen=True)
class Propeller:
    """Fixed-pitch propeller: diameter (m) and thrust/power coefficient tables over the
    advance ratio J = V_axial / (n D); thrust = CT rho n^2 D^4, power = CP rho n^3 D^5."""

    diameter_m: float
    j: tuple[float, ...]
    ct: tuple[float, ...]
    cp: tuple[float, ...]

    def ct_at(self, j: float) -> float:
        """Thrust coefficient at advance ratio `j` (linear, clamped like JSBSim)."""
        return _interp(j, self.j, self.ct)

    def cp_at(self, j: float) -> float:
        """Power coefficient at advance ratio `j` (linear, clamped like JSBSim)."""
        return _interp(j, self.j, self.cp)


@dataclass(frozen=True)
class Airframe:
    """A loadable JSBSim multirotor with the figures the controller and envelope use.

    Units: kg, kg m^2, m, m^2, N. `rotors` are in the JSBSim engine order (the index
    of ``fcs/throttle-cmd-norm[i]``). `drag_area_m2` is CD * S of the model's
    ``aero/coefficient/CD`` (along the air velocity, or on each body axis as quad_x
    has it). `momentum_drag_coef` (N per m/s per sqrt(N), its ``aero/coefficient/CDm``;
    0 when it has none) is the rotors' linear drag as ArduPilot SITL models it: on each
    body axis, -CDm v sum_k sqrt(T_k) for the air velocity v along it and the rotor
    thrusts T_k. `drag_on_body_axes` is True when the model's aerodynamics act on the
    body axes (X, Y, Z), False when along the air velocity (DRAG).
    `ground_clearance_m` is how far the CG sits above the lowest contact point.
    """

    spec: AirframeSpec
    root_dir: str
    aircraft_path: str
    engine_path: str
    systems_path: str
    mass_kg: float
    inertia_kg_m2: tuple[float, float, float]
    rotors: tuple[Rotor, ...]
    motor: Motor
    propeller: Propeller
    drag_area_m2: float
    ground_clearance_m: float
    momentum_drag_coef: float = 0.0
    drag_on_body_axes: bool = False

    @property
    def name(self) -> str:
        """The airframe's registry name (also the JSBSim model name)."""
        return self.spec.name

    @property
    def max_tilt_deg(self) -> float:
        """The tilt limit the controller enforces and the envelope assumes, degrees."""
        return self.spec.max_tilt_deg

    @property
    def weight_n(self) -> float:
        """Weight at standard gravity, N."""
        return self.mass_kg * G_M_S2

    @property
    def yaw_torque_per_thrust_m(self) -> float:
        """Static reaction torque per unit thrust of one rotor, N m / N (= m)."""
        p = self.propeller
        return p.cp_at(0.0) * p.diameter_m / (2.0 * math.pi * p.ct_at(0.0))

    def rotor_thrust_n(
        self, throttle: float, *, axial_speed_m_s: float = 0.0, rho_kg_m3: float = RHO_SL_KG_M3
    ) -> float:
        """Steady thrust of one rotor at `throttle` (0..1), N.

        Solves the JSBSim brushless DC motor balance rpm = (throttle V - I R) Kv with
        I = Q / Kt + I0 against the propeller torque at the advance ratio that
        `axial_speed_m_s` (inflow along the rotor axis, m/s) gives.
        """
        m, p = self.motor, self.propeller
        d = p.diameter_m
        kt = m.torque_constant_nm_a
        volts = min(max(throttle, 0.0), 1.0) * m.max_volts - m.no_load_current_a * m.resistance_ohm
        if volts <= 0.0:
            return 0.0
        # rpm is the fixed point of n = (V - R Q(n) / Kt) Kv / 60, Q decreasing in J;
        # bisection on n (rev/s) is robust for any table shape.
        lo, hi = 0.0, volts * m.kv_rpm_v / 60.0
        for _ in range(60):
            n = 0.5 * (lo + hi)
            j = axial_speed_m_s / (n * d) if n > 0.0 else 0.0
            torque = p.cp_at(j) * rho_kg_m3 * n * n * d**5 / (2.0 * math.pi)
            if n * 60.0 / m.kv_rpm_v + m.resistance_ohm * torque / kt < volts:
                lo = n
            else:
                hi = n
        n = lo
        j = axial_speed_m_s / (n * d) if n > 0.0 else 0.0
        return max(p.ct_at(j) * rho_kg_m3 * n * n * d**4, 0.0)

    def max_thrust_n(self, *, rho_kg_m3: float = RHO_SL_KG_M3) -> float:
        """Static thrust of all rotors at full throttle, N."""
        return len(self.rotors) * self.rotor_thrust_n(1.0, rho_kg_m3=rho_kg_m3)

    def thrust_to_weight(self) -> float:
        """Static full-throttle thrust over weight at sea level."""
        return self.max_thrust_n() / self.weight_n

    def hover_throttle(self) -> float:
        """Throttle (0..1) at which the rotors carry the weight, static, sea level."""
        return throttle_for_thrust(self, self.weight_n / len(self.rotors))


def throttle_for_thrust(
    airframe: Airframe, thrust_n: float, *, rho_kg_m3: float = RHO_SL_KG_M3
) -> float:
    """Static throttle (unclipped) at which one rotor gives `thrust_n`, closed form."""
    a, b, c = throttle_coefficients(airframe, rho_kg_m3=rho_kg_m3)
    t = max(thrust_n, 0.0)
    return a * math.sqrt(t) + b * t + c


def throttle_coefficients(
    airframe: Airframe, *, rho_kg_m3: float = RHO_SL_KG_M3
) -> tuple[float, float, float]:
    """(a, b, c) with static throttle = a sqrt(T) + b T + c for one rotor's thrust T (N).

    From rpm = (throttle V - I R) Kv, I = Q / Kt + I0, T = CT0 rho n^2 D^4 and
    Q = CP0 rho n^2 D^5 / (2 pi): n = sqrt(T / (CT0 rho D^4)), Q = CP0 D T / (2 pi CT0).
    """
    m, p = airframe.motor, airframe.propeller
    d = p.diameter_m
    ct0, cp0 = p.ct_at(0.0), p.cp_at(0.0)
    a = 60.0 / (m.kv_rpm_v * math.sqrt(ct0 * rho_kg_m3 * d**4)) / m.max_volts
    b = m.resistance_ohm * cp0 * d / (2.0 * math.pi * ct0 * m.torque_constant_nm_a) / m.max_volts
    c = m.resistance_ohm * m.no_load_current_a / m.max_volts
    return a, b, c


def aircraft_dir() -> Path:
    """The directory holding the planner's own JSBSim models (``<name>/<name>.xml``).

    ``PLANNER_AIRCRAFT_DIR`` if set, else the installed copy ``planner/aircraft`` (a
    wheel's), else ``aircraft/`` beside the ``planner`` package (a checkout's). The
    installed copy comes first: beside an installed package is site-packages, where an
    ``aircraft`` directory would be some other distribution's.
    Raises FlightCheckError when none exists.
    """
    env = os.environ.get("PLANNER_AIRCRAFT_DIR")
    if env:
        path = Path(env).expanduser().resolve()
        if not path.is_dir():
            raise FlightCheckError(f"PLANNER_AIRCRAFT_DIR={env!r} is not a directory")
        return path
    package = Path(__file__).resolve().parents[1]  # planner/flight/model.py -> planner/
    for path in (package / "aircraft", package.parent / "aircraft"):
        if path.is_dir():
            return path
    raise FlightCheckError(
        f"no aircraft directory in {package} nor beside it (an incomplete install?); "
        "reinstall the package, or set PLANNER_AIRCRAFT_DIR to the repository's aircraft/"
    )


def _model_paths(spec: AirframeSpec) -> tuple[str, str, str, str]:
    """(root_dir, aircraft_path, engine_path, systems_path) for JSBSim."""
    if spec.source == "jsbsim":
        root = Path(jsbsim.get_default_root_dir())
        return str(root), "aircraft", "engine", "systems"
    adir = aircraft_dir()
    model = adir / spec.name
    return (
        str(adir.parent),
        str(adir),
        str(model / "Engines"),
        str(model / "Systems"),
    )


class _CapturingLogger(jsbsim.FGLogger):
    """Keeps JSBSim's warnings and errors for error messages; drops its chatter."""

    def __init__(self) -> None:
        super().__init__()
        self._level = 0
        self._parts: list[str] = []
        self.problems: list[str] = []

    def set_level(self, level: Any) -> None:
        self._level = int(level)
        self._parts = []

    def file_location(self, filename: str, line: int) -> None:
        pass

    def message(self, message: str) -> None:
        self._parts.append(message)

    def format(self, format: Any) -> None:
        pass

    def flush(self) -> None:
        text = "".join(self._parts).strip()
        if text and jsbsim.LogLevel.WARN <= self._level <= jsbsim.LogLevel.FATAL:
            self.problems.append(text)
        self._parts = []


@contextlib.contextmanager
def quiet_jsbsim() -> Iterator[_CapturingLogger]:
    """Route JSBSim's console output to a capturing logger for the duration."""
    previous = jsbsim.get_logger()
    logger = _CapturingLogger()
    jsbsim.set_logger(logger)
    try:
        yield logger
    finally:
        jsbsim.set_logger(previous)


def _spec(name: str) -> AirframeSpec:
    try:
        return AIRFRAMES[name]
    except KeyError:
        known = ", ".join(sorted(AIRFRAMES))
        raise FlightCheckError(f"unknown airframe {name!r}; known airframes: {known}") from None


def new_fdm(airframe: str | Airframe, dt_s: float) -> jsbsim.FGFDMExec:
    """A fresh JSBSim instance with the airframe loaded, step `dt_s` seconds.

    Each call builds a new FGFDMExec: JSBSim cannot load a second model into one
    instance. Call inside `quiet_jsbsim()` to keep JSBSim's output off the console.
    Raises FlightCheckError when the model is missing or does not load.
    """
    spec = airframe.spec if isinstance(airframe, Airframe) else _spec(airframe)
    root, acft, eng, sysp = _model_paths(spec)
    xml_path = Path(acft) if Path(acft).is_absolute() else Path(root) / acft
    xml_path = xml_path / spec.name / f"{spec.name}.xml"
    if not xml_path.is_file():
        raise FlightCheckError(f"airframe {spec.name!r}: no JSBSim model at {xml_path}")
    with quiet_jsbsim() as log:
        fdm = jsbsim.FGFDMExec(root, None)
        fdm.set_debug_level(0)
        fdm.set_aircraft_path(acft)
        fdm.set_engine_path(eng)
        fdm.set_systems_path(sysp)
        ok = fdm.load_model(spec.name)
    if not ok:
        detail = "; ".join(log.problems) or "no detail from JSBSim"
        raise FlightCheckError(
            f"airframe {spec.name!r}: JSBSim could not load {xml_path}: {detail}"
        )
    fdm.set_dt(dt_s)
    for prop, value in spec.properties:
        fdm[prop] = value
    return fdm


@functools.cache
def _load_airframe_cached(name: str, root: str, acft: str, eng: str, sysp: str) -> Airframe:
    """Parse the propulsion and gear XML, then read mass, inertia and drag from JSBSim."""
    spec = _spec(name)
    xml_path = Path(acft) if Path(acft).is_absolute() else Path(root) / acft
    model_dir = xml_path / name
    config = _read_xml(model_dir / f"{name}.xml")
    propulsion = _section(config, "propulsion", model_dir)
    ground = _section(config, "ground_reactions", model_dir)
    aero_axes = {a.get("name") for a in _section(config, "aerodynamics", model_dir).iter("axis")}
    engine_dirs = [model_dir / d for d in ("Engines", "engines", "Engine", "engine")]
    engine_dirs.append(Path(eng) if Path(eng).is_absolute() else Path(root) / eng)

    rotors: list[Rotor] = []
    motors: list[Motor] = []
    props: list[Propeller] = []
    for engine in propulsion.findall("engine"):
        thruster = engine.find("thruster")
        if thruster is None:
            raise FlightCheckError(f"airframe {name!r}: an engine has no thruster")
        motors.append(_read_motor(_find_file(engine.get("file", ""), engine_dirs), name))
        props.append(_read_propeller(_find_file(thruster.get("file", ""), engine_dirs), name))
        x, y, z = _location_m(thruster.find("location"))
        orient = thruster.find("orient")
        pitch = _float(orient.findtext("pitch") if orient is not None else None, 0.0)
        if abs(pitch - 90.0) > 1e-6:
            raise FlightCheckError(f"airframe {name!r}: thrusters must point up (pitch 90)")
        sense = _float(thruster.findtext("sense"), 1.0)
        # structural (x aft, y right, z up, metres) -> body (x fwd, y right, z down)
        rotors.append(Rotor(x_m=-x, y_m=y, z_m=-z, spin=1.0 if sense > 0 else -1.0))
    if len(rotors) != 4 or len(set(motors)) != 1 or len(set(props)) != 1:
        raise FlightCheckError(
            f"airframe {name!r}: need four identical motor/propeller pairs, got {len(rotors)}"
        )
    contacts_z = [_location_m(c.find("location"))[2] for c in ground.findall("contact")]
    clearance = -min(contacts_z) if contacts_z else 0.0

    with quiet_jsbsim():
        fdm = new_fdm(spec.name, 0.005)
        fdm["ic/h-agl-ft"] = 10.0
        fdm.run_ic()
        mass = fdm["inertia/mass-slugs"] * _SLUG
        inertia = (
            fdm["inertia/ixx-slugs_ft2"] * _SLUG_FT2,
            fdm["inertia/iyy-slugs_ft2"] * _SLUG_FT2,
            fdm["inertia/izz-slugs_ft2"] * _SLUG_FT2,
        )
        area = fdm["metrics/Sw-sqft"] * _FT * _FT
        pm = fdm.get_property_manager()
        cd = fdm["aero/coefficient/CD"] if pm.hasNode("aero/coefficient/CD") else 0.0
        cdm = fdm["aero/coefficient/CDm"] if pm.hasNode("aero/coefficient/CDm") else 0.0
        del fdm
    return Airframe(
        spec=spec,
        root_dir=root,
        aircraft_path=acft,
        engine_path=eng,
        systems_path=sysp,
        mass_kg=mass,
        inertia_kg_m2=inertia,
        rotors=tuple(rotors),
        motor=motors[0],
        propeller=props[0],
        drag_area_m2=cd * area,
        ground_clearance_m=clearance,
        momentum_drag_coef=cdm,
        drag_on_body_axes=bool(aero_axes & {"X", "Y", "Z"}),
    )


def load_airframe(name: str) -> Airframe:
    """The airframe called `name`, its figures read from its JSBSim model (cached).

    Raises FlightCheckError for an unknown name or a model that is missing or not a
    four-rotor brushless-motor multirotor.
    """
    spec = _spec(name)
    root, acft, eng, sysp = _model_paths(spec)
    return _load_airframe_cached(name, root, acft, eng, sysp)


# --- small XML helpers --------------------------------------------------------------


def _read_xml(path: Path) -> ET.Element:
    try:
        return ET.parse(path).getroot()
    except (OSError, ET.ParseError) as exc:
        raise FlightCheckError(f"cannot read JSBSim file {path}: {exc}") from exc


def _section(config: ET.Element, tag: str, model_dir: Path) -> ET.Element:
    """A top-level section, following its ``file=`` attribute when it has one."""
    elem = config.find(tag)
    if elem is None:
        return ET.Element(tag)
    ref = elem.get("file")
    if ref:
        path = model_dir / (ref if ref.endswith(".xml") else f"{ref}.xml")
        return _read_xml(path)
    return elem


def _find_file(ref: str, dirs: list[Path]) -> ET.Element:
    name = ref if ref.endswith(".xml") else f"{ref}.xml"
    for d in dirs:
        if (d / name).is_file():
            return _read_xml(d / name)
    raise FlightCheckError(f"JSBSim engine file {name!r} not found in {[str(d) for d in dirs]}")


def _float(text: str | None, default: float) -> float:
    return float(text.split()[0]) if text and text.strip() else default


def _location_m(elem: ET.Element | None) -> tuple[float, float, float]:
    if elem is None:
        return 0.0, 0.0, 0.0
    scale = _LENGTH_M[elem.get("unit", "IN").upper()]
    return tuple(_float(elem.findtext(a), 0.0) * scale for a in "xyz")  # type: ignore[return-value]


def _read_motor(root: ET.Element, name: str) -> Motor:
    if root.tag != "brushless_dc_motor":
        raise FlightCheckError(
            f"airframe {name!r}: engine type {root.tag!r} unsupported (need brushless_dc_motor)"
        )
    return Motor(
        kv_rpm_v=_float(root.findtext("velocityconstant"), 0.0),
        resistance_ohm=_float(root.findtext("coilresistance"), 0.0),
        no_load_current_a=_float(root.findtext("noloadcurrent"), 0.0),
        max_volts=_float(root.findtext("maxvolts"), 0.0),
    )


def _read_propeller(root: ET.Element, name: str) -> Propeller:
    if root.tag != "propeller":
        raise FlightCheckError(f"airframe {name!r}: thruster {root.tag!r} is not a propeller")
    diam = root.find("diameter")
    diameter = (
        _float(diam.text if diam is not None else None, 0.0)
        * _LENGTH_M[(diam.get("unit", "IN") if diam is not None else "IN").upper()]
    )
    tables = {t.get("name"): t for t in root.findall("table")}
    try:
        ct_rows = _table(tables["C_THRUST"])
        cp_rows = _table(tables["C_POWER"])
    except KeyError:
        raise FlightCheckError(f"airframe {name!r}: propeller lacks C_THRUST/C_POWER") from None
    js = tuple(sorted({j for j, _ in ct_rows} | {j for j, _ in cp_rows}))
    ct = tuple(_interp(j, *zip(*ct_rows, strict=True)) for j in js)
    cp = tuple(_interp(j, *zip(*cp_rows, strict=True)) for j in js)
    return Propeller(diameter_m=diameter, j=js, ct=ct, cp=cp)


def _table(elem: ET.Element) -> list[tuple[float, float]]:
    data = elem.findtext("tableData") or ""
    values = [float(v) for v in data.split()]
    return list(zip(values[0::2], values[1::2], strict=True))


def _interp(x: float, xs: Sequence[float], ys: Sequence[float]) -> float:
    """Piecewise-linear lookup, clamped at both ends (as JSBSim's tables)."""
    if x <= xs[0]:
        return ys[0]
    if x >= xs[-1]:
        return ys[-1]
    lo, hi = 0, len(xs) - 1
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if xs[mid] <= x:
            lo = mid
        else:
            hi = mid
    f = (x - xs[lo]) / (xs[hi] - xs[lo])
    return ys[lo] + f * (ys[hi] - ys[lo])
