"""Fuzz the .plan / .waypoints loaders and upload-mission's file checking with hypothesis.

Mutations of a valid plan (fence and rally included): huge numbers (beyond float32, beyond
double, 400-digit integers), wrong types, deep nesting, deleted and extra keys. Whatever
the document, `load_mission` returns a plan or raises MissionFileError, and
`upload-mission` exits 0 or 2 with a one-line-per-problem message and no traceback; a
file it refuses never gets as far as the network (the upload itself is replaced by a stub
that records whether it was called).
"""

from __future__ import annotations

import contextlib
import io
import json
import tempfile
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from planner.errors import MissionFileError
from planner.geo import GeoPoint
from planner.mavlink import (
    FenceCircle,
    FencePolygon,
    MissionPlan,
    Waypoint,
    build_mission,
    load_mission,
    plan_to_dict,
    plan_to_waypoints_text,
)

HOME = GeoPoint(47.397742, 8.545594, 488.0)
_DEEP = "@@DEEP@@"


def _base_doc() -> dict[str, Any]:
    plan = build_mission(HOME, 20.0, 5.0, [Waypoint(47.398, 8.546, 30.0, 10.0),
                                           Waypoint(47.399, 8.547, 40.0, 2.5)])
    plan = MissionPlan(plan.home, plan.items, plan.autopilot, 5.0, 5.0,
                       fence_circles=(FenceCircle(47.3977, 8.5456, 300.0, True),),
                       fence_polygons=(FencePolygon(((47.39, 8.54), (47.40, 8.54),
                                                     (47.40, 8.55)), False),),
                       rally_points=(GeoPoint(47.398, 8.544, 538.0),))
    return plan_to_dict(plan)


def _paths(doc: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    out = [prefix]
    if isinstance(doc, dict):
        for k, v in doc.items():
            out += _paths(v, (*prefix, k))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            out += _paths(v, (*prefix, i))
    return out


BASE = _base_doc()
PATHS = [p for p in _paths(BASE) if p]

HUGE = [1e308, -1e308, 3.5e38, 1e39, 10**400, -(10**400), 2**64, 2**31, -(2**31) - 1, 65536,
        1e-320, 0, -1, 0.5]
WRONG = ["x", "", [], {}, None, True, False, [1, 2], {"a": 1}, "1e308", [None] * 7]

mutation = st.one_of(
    st.tuples(st.just("set"), st.sampled_from(PATHS), st.sampled_from(HUGE + WRONG)),
    st.tuples(st.just("set"), st.sampled_from(PATHS),
              st.floats(allow_nan=False, allow_infinity=False)),
    st.tuples(st.just("set"), st.sampled_from(PATHS), st.integers()),
    st.tuples(st.just("delete"), st.sampled_from(PATHS), st.none()),
    st.tuples(st.just("extra"), st.sampled_from(PATHS), st.sampled_from(HUGE + WRONG)),
    st.tuples(st.just("deep"), st.sampled_from(PATHS), st.sampled_from([50, 900, 5000, 100_000])),
)


def _apply(doc: Any, mut: tuple[str, tuple[Any, ...], Any]) -> Any:
    kind, path, value = mut
    parent: Any = doc
    for k in path[:-1]:
        try:
            parent = parent[k]
        except (KeyError, IndexError, TypeError):
            return doc  # an earlier mutation removed or replaced this branch
    last = path[-1]
    if not isinstance(parent, (dict, list)):
        return doc
    if isinstance(parent, list) and not (isinstance(last, int) and last < len(parent)):
        return doc
    if isinstance(parent, dict) and last not in parent:
        return doc
    if kind == "set":
        parent[last] = value
    elif kind == "delete":
        del parent[last]
    elif kind == "extra":
        if isinstance(parent, dict):
            parent["unexpected"] = value
        else:
            parent.append(value)
    else:
        parent[last] = f"{_DEEP}{value}"
    return doc


def _text(doc: Any) -> str:
    text = json.dumps(doc)
    # Deep nesting is spliced into the text: building it as objects would itself recurse.
    while _DEEP in text:
        start = text.index(f'"{_DEEP}')
        end = text.index('"', start + 1)
        depth = int(text[start + len(_DEEP) + 1:end])
        text = text[:start] + "[" * depth + "]" * depth + text[end + 1:]
    return text


@settings(max_examples=300, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(muts=st.lists(mutation, min_size=1, max_size=3))
def test_mutated_plan_loads_or_is_refused_cleanly(monkeypatch: pytest.MonkeyPatch,
                                                  muts: list[Any]) -> None:
    import planner.mavlink.upload as upload_mod
    from planner.cli.upload import upload_main

    doc = json.loads(json.dumps(BASE))
    for m in muts:
        doc = _apply(doc, m)
    text = _text(doc)
    called: list[bool] = []

    def stub(conn_url: str, plan: MissionPlan, **_: Any) -> Any:
        called.append(True)
        raise upload_mod.UploadError("stub: no vehicle in the fuzz test")

    monkeypatch.setattr(upload_mod, "upload_mission", stub)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "fuzz.plan"
        path.write_text(text)
        try:
            plan = load_mission(path)
        except MissionFileError as exc:
            loaded = False
            assert all(line.startswith(str(path)) for line in str(exc).splitlines()), exc
        else:
            loaded = True
            assert isinstance(plan, MissionPlan)
        err = io.StringIO()
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            code = upload_main([str(path), "--connect", "udpout:127.0.0.1:9"])
    # 1 is the stub's "no vehicle": the file passed and the upload was reached.
    assert code == (1 if loaded else 2), err.getvalue()
    assert bool(called) == loaded
    assert "Traceback" not in err.getvalue()
    if not loaded:
        assert err.getvalue().startswith(f"error: {path}")


_WPL_FIELD = st.sampled_from(["0", "1", "-1", "nan", "inf", "-inf", "1e308", "1e39", "3.5e38",
                              "99999999999999999999", "x", "", "16", "3", "65536", "256"])


@settings(max_examples=150, deadline=None)
@given(line=st.integers(1, 4), field=st.integers(0, 11), value=_WPL_FIELD)
def test_mutated_waypoints_load_or_are_refused_cleanly(line: int, field: int,
                                                       value: str) -> None:
    plan = build_mission(HOME, 20.0, 5.0, [Waypoint(47.398, 8.546, 30.0, 10.0)])
    lines = plan_to_waypoints_text(plan).splitlines()
    fields = lines[line].split("\t")
    fields[field] = value
    lines[line] = "\t".join(fields)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "fuzz.waypoints"
        path.write_text("\n".join(lines) + "\n")
        try:
            load_mission(path)
        except MissionFileError as exc:
            assert str(path) in str(exc)
