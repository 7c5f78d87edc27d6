"""users.yaml loading: a good file, and one parametrized test over broken files."""

from __future__ import annotations

import json
from pathlib import Path

import jsonschema
import pytest
import yaml

from planner.errors import ScenarioError
from planner.examples import paper_scenario
from planner.scenario import (
    load_scenario,
    scenario_from_dict,
    scenario_json_schema,
    scenario_to_dict,
)

DATA = Path(__file__).parent / "data"

BROKEN = {
    "duplicate_id.yaml": "users: duplicate user id(s): u1",
    "negative_data.yaml": "users[0](id=u1): data_mbit must be a positive number of mbit",
    "aerial_too_low.yaml": "users[0](id=drone).enu_m: aerial user at 20 m, below",
    "ground_in_air.yaml": "users[0](id=walker).enu_m: ground user at 12 m",
    "unknown_key.yaml": "uav.sped_m_s: unknown key",
    "wrong_unit.yaml": "unknown key(s) 'data_mb' (data size keys: data_kbit, data_mbit",
    "no_data.yaml": "give the requested data exactly once",
    "two_sizes.yaml": "give the requested data exactly once",
    "bad_kind.yaml": "users[0](id=u1).kind: Input should be 'ground' or 'aerial'",
    "missing_endurance.yaml": "users[0](id=u1).endurance_s: required field is missing",
    "zero_endurance.yaml": "users[0](id=u1).endurance_s: Input should be greater than 0",
    "geo_without_origin.yaml": "users[0](id=u1).geo: a geodetic position needs a top-level",
    "two_positions.yaml": "give exactly one position",
    "bad_latitude.yaml": "origin.lat_deg: Input should be greater than or equal to -90",
    "no_users.yaml": "users: List should have at least 1 item",
    "not_yaml.yaml": "not valid YAML",
    "not_a_mapping.yaml": "<top level>: expected a mapping",
    "bad_algorithm.yaml": "planner.algorithm: Input should be 'double-q'",
    "negative_speed.yaml": "uav.speed_m_s: Input should be greater than 0",
    "bad_gamma.yaml": "planner.gamma: Input should be less than 1",
    "position_not_3d.yaml": "users[0](id=u1).enu_m: a position needs 3 numbers [east, north, up]",
    "data_not_number.yaml": "data_mbit must be a number, got 'lots'",
    "bad_turbulence.yaml": "flight.turbulence: Input should be 'light', 'moderate' or 'severe'",
}


def test_every_broken_fixture_is_listed() -> None:
    assert sorted(p.name for p in (DATA / "broken").glob("*.yaml")) == sorted(BROKEN)


@pytest.mark.parametrize(("name", "message"), sorted(BROKEN.items()))
def test_broken_scenarios_raise_one_clear_line(name: str, message: str) -> None:
    path = DATA / "broken" / name
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    text = str(info.value)
    assert message in text
    assert all(line.startswith(f"{path}: ") for line in text.splitlines())


def test_good_scenario_units_and_geodetic_positions() -> None:
    sc = load_scenario(DATA / "good.yaml")
    by_id = {u.id: u for u in sc.users}
    assert by_id["g2"].data_mbit == pytest.approx(30.0)  # 30000 kbit
    assert by_id["a1"].data_mbit == pytest.approx(16.0)  # 2 MB = 16 Mbit
    # 0.000863 deg east = 0.000863 * 111320 m * cos(35.36 deg) = 78.35 m;
    # 0.000838 deg south = 0.000838 * 110950 m = 93.0 m
    e, n, u = by_id["a2"].enu_m
    assert e == pytest.approx(78.35, abs=0.3) and n == pytest.approx(-93.0, abs=0.3)
    assert u == pytest.approx(70.0, abs=0.01)
    assert sc.planner.seed == 3 and sc.planner.algorithm == "double-q"
    assert sc.radio.noise_dbm == -74.0  # Table I default
    assert sc.flight.wind_enu_m_s == (3.0, -1.0, 0.0) and sc.flight.turbulence == "light"


def test_missing_file_is_a_scenario_error(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match="cannot read the file"):
        load_scenario(tmp_path / "nope.yaml")


def test_schema_accepts_examples_and_rejects_unknown_keys() -> None:
    schema = scenario_json_schema()
    json.dumps(schema)
    for path in [DATA / "good.yaml", *Path("missions").glob("*.yaml")]:
        jsonschema.validate(yaml.safe_load(path.read_text()), schema)
    bad = yaml.safe_load((DATA / "broken" / "wrong_unit.yaml").read_text())
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(bad, schema)


def test_dict_round_trip_of_a_paper_example() -> None:
    sc = paper_scenario(8, 5)
    again = scenario_from_dict(yaml.safe_load(yaml.safe_dump(scenario_to_dict(sc))))
    assert [u.id for u in again.users] == [u.id for u in sc.users]
    for a, b in zip(again.users, sc.users, strict=True):
        assert a.enu_m == pytest.approx(b.enu_m, abs=1e-3)
        assert a.data_mbit == pytest.approx(b.data_mbit, abs=1e-3)


def test_paper_example_is_seedable_and_half_aerial() -> None:
    a, b = paper_scenario(20, 1), paper_scenario(20, 1)
    assert a == b
    assert sum(u.kind == "aerial" for u in a.users) == 10
    assert all(u.enu_m[0] ** 2 + u.enu_m[1] ** 2 <= 200.0**2 for u in a.users)
    assert paper_scenario(20, 2) != a
