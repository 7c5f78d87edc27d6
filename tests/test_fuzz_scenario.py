"""Hostile users.yaml files through the real `plan-mission` entry point, in-process.

Every broken fixture, and random mutations of a small valid scenario (values replaced by
huge, negative, non-finite, string, boolean or nested ones; keys dropped or added; bytes
of the file corrupted), must end in exit 0 or 2, never in a traceback or a numpy
RuntimeWarning, never with a summary that is not JSON (Infinity, NaN) and never with a
partial or temporary file left in the output folder.
"""

from __future__ import annotations

import contextlib
import copy
import io
import json
import math
import tempfile
import warnings
from pathlib import Path
from typing import Any

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from planner.cli.plan import main

BROKEN = Path(__file__).parent / "data" / "broken"
OUTPUTS = {"m.plan", "m.summary.json"}

BASE: dict[str, Any] = {
    "origin": {"lat_deg": -35.363262, "lon_deg": 149.165237, "alt_amsl_m": 584.0},
    "uav": {"start_enu_m": [0, 0, 0], "altitude_m": 60, "speed_m_s": 10,
            "profile": "arducopter", "max_accel_m_s2": 2.5},
    "radio": {"tx_power_w": 5, "noise_dbm": -74, "bandwidth_hz": 1.0e6, "carrier_hz": 35.0e9,
              "path_loss_exponent": 2, "eta_los_db": 2},
    "service": {"aerial_min_separation_m": 20, "aerial_min_alt_m": 50},
    "planner": {"seed": 1, "timing": "ruckig", "exact_max_users": 20, "end": "rtl"},
    "wind": {"speed_m_s": 3, "from_deg": 270, "turbulence_m_s": 1},
    "flight": {"turbulence": "light"},
    "users": [
        {"id": "g1", "kind": "ground", "enu_m": [80, 30, 0], "data_mbit": 20,
         "endurance_s": 60},
        {"id": "a1", "kind": "aerial", "enu_m": [-60, 40, 80], "data_kbit": 30000,
         "endurance_s": 90},
        {"id": "g2", "kind": "ground", "geo": {"lat_deg": -35.3641, "lon_deg": 149.1661},
         "data_mbyte": 2, "endurance_s": 120},
    ],
}

_SCALARS = st.one_of(
    st.sampled_from([0, -1, -0.0, 1e300, -1e300, 1.0e308, 1.7976931348623157e308, 5e-324,
                     1e-300, 10**30, 2**63, -(2**63), math.nan, math.inf, -math.inf]),
    st.sampled_from(["", "1e6", "-5", "nan", "inf", "1e400", "0x10", "abc", "x" * 300,
                     "caf\u00e9", "\u202e", "a\nb", "yes"]),
    st.booleans(),
    st.none(),
    st.floats(),
    st.integers(min_value=-(10**20), max_value=10**20),
)
SCALES = (-1.0, 0.0, 1e-6, 1e-3, 0.1, 0.5, 2.0, 10.0, 1e3, 1e6, 1e9)
HOSTILE = st.recursive(
    _SCALARS,
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(
        st.sampled_from(["id", "kind", "enu_m", "x", "data_mbit", "1"]), inner, max_size=3),
    max_leaves=6,
)


def _paths(node: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    """Every key path of a document (mappings and lists), outermost first."""
    out = []
    items = node.items() if isinstance(node, dict) else enumerate(node) \
        if isinstance(node, list) else ()
    for key, child in items:
        out.append((*prefix, key))
        out += _paths(child, (*prefix, key))
    return out


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _parent(doc: Any, path: tuple[Any, ...]) -> Any:
    for key in path[:-1]:
        doc = doc[key]
    return doc


@st.composite
def hostile_files(draw: st.DrawFn) -> bytes:
    """A users.yaml: the base scenario with 1-3 mutations, then maybe corrupted bytes."""
    doc = copy.deepcopy(BASE)
    for _ in range(draw(st.integers(1, 3))):
        action = draw(st.sampled_from(["replace", "replace", "scale", "scale", "scale",
                                       "drop", "add"]))
        paths = _paths(doc)
        if action == "scale":  # in range or just out: corners to survive, not only reject
            paths = [p for p in paths if _is_number(_parent(doc, p)[p[-1]])]
        if not paths:
            continue
        path = draw(st.sampled_from(paths))
        parent = _parent(doc, path)
        if action == "scale":
            parent[path[-1]] = parent[path[-1]] * draw(st.sampled_from(SCALES))
        elif action == "replace":
            parent[path[-1]] = draw(HOSTILE)
        elif action == "drop":
            del parent[path[-1]]
        elif isinstance(parent, dict):
            parent[draw(st.sampled_from(["extra", "data_mb", "sped_m_s", "enu"]))] = draw(HOSTILE)
        else:
            parent.append(draw(HOSTILE))
    text = yaml.safe_dump(doc, allow_unicode=True).encode()
    if draw(st.integers(0, 4)) == 0:  # one time in five: damage the bytes
        at = draw(st.integers(0, len(text)))
        junk = draw(st.binary(min_size=1, max_size=4) | st.sampled_from(
            [b"\xff", b"\x00", b"\xe9", b"[", b"{", b": :", b"\t", b"&a *a"]))
        cut = draw(st.integers(0, 4))
        text = text[:at] + junk + text[at + cut:]
    return text


def _refuse(name: str) -> float:
    raise AssertionError(f"{name} in the summary: not JSON")


def _plan(src: Path, out: Path) -> tuple[int, str]:
    """plan-mission in-process (random order: fast); exit code and stderr."""
    err = io.StringIO()
    with warnings.catch_warnings(), contextlib.redirect_stderr(err), \
            contextlib.redirect_stdout(io.StringIO()):
        warnings.simplefilter("error", RuntimeWarning)  # as under python -W error
        code = main([str(src), "-o", str(out / "m.plan"), "-q", "--algorithm", "random"])
    return code, err.getvalue()


def _check_outcome(code: int, err: str, out: Path) -> None:
    assert code in (0, 2), err
    assert "Traceback" not in err
    files = {p.name for p in out.iterdir()}
    assert files <= OUTPUTS, files  # no temporary or stray file
    if code == 2:
        assert files == set(), files  # bad input: nothing written
        assert err.startswith("error: ") and all(line.strip() for line in err.splitlines())
    else:
        assert files == OUTPUTS
        json.loads((out / "m.summary.json").read_text(), parse_constant=_refuse)


@pytest.mark.parametrize("name", sorted(p.name for p in BROKEN.iterdir()))
def test_every_broken_file_exits_2_with_nothing_written(name: str, tmp_path: Path) -> None:
    out = tmp_path / "out"
    out.mkdir()
    code, err = _plan(BROKEN / name, out)
    assert code == 2, err
    _check_outcome(code, err, out)
    assert str(BROKEN / name) in err


def _corner(**sections: Any) -> dict[str, Any]:
    """The base scenario with some sections updated (users replaced)."""
    doc = copy.deepcopy(BASE)
    for name, values in sections.items():
        doc[name] = values if isinstance(values, list) else doc.get(name, {}) | values
    return doc


FAR = [{"id": f"u{i}", "kind": kind, "enu_m": [e, n, z], "data_mbit": 1.0e9,
        "endurance_s": 1.0e5}
       for i, (kind, e, n, z) in enumerate([("ground", 1e5, 1e5, 0), ("ground", -1e5, -1e5, 0),
                                            ("aerial", 1e5, -1e5, 1e4)])]
CORNERS = {
    "slowest vehicle, 100 km apart, highest altitude": _corner(
        uav={"speed_m_s": 0.1, "max_accel_m_s2": 0.01, "max_jerk_m_s3": 0.01,
             "climb_speed_m_s": 0.1, "descent_speed_m_s": 0.1, "altitude_m": 1e4,
             "start_enu_m": [0, 0, -1000]},
        users=FAR),
    "fastest vehicle": _corner(
        uav={"speed_m_s": 300, "max_accel_m_s2": 1e4, "max_jerk_m_s3": 1e8,
             "climb_speed_m_s": 300, "descent_speed_m_s": 300, "profile": "paper"},
        users=FAR),
    "radio at its extremes": _corner(
        radio={"tx_power_w": 1e3, "noise_dbm": -200, "bandwidth_hz": 1e11, "carrier_hz": 1e12,
               "path_loss_exponent": 8, "eta_los_db": 100, "env_x": 100, "env_y": 2,
               "eta_nlos": 1e-6, "elevation_unit": "rad"},
        service={"aerial_min_separation_m": 1000, "aerial_min_alt_m": 0}),
    "paper timing, lowest altitude": _corner(
        uav={"altitude_m": 1, "speed_m_s": 0.1}, planner={"timing": "paper"},
        users=[u for u in BASE["users"] if u["kind"] == "ground"]),
}


@pytest.mark.parametrize("name", sorted(CORNERS))
def test_corners_of_the_ranges_plan_to_finite_numbers(name: str, tmp_path: Path) -> None:
    src, out = tmp_path / "users.yaml", tmp_path / "out"
    src.write_text(yaml.safe_dump(CORNERS[name]))
    out.mkdir()
    code, err = _plan(src, out)
    assert code == 0, err
    _check_outcome(code, err, out)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(hostile_files())
def test_hostile_scenarios_exit_0_or_2_cleanly(text: bytes) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        src, out = Path(tmp) / "users.yaml", Path(tmp) / "out"
        src.write_bytes(text)
        out.mkdir()
        code, err = _plan(src, out)
        _check_outcome(code, err, out)
