"""users.yaml loading: a good file, one parametrized test over broken files, the ranges."""

from __future__ import annotations

import argparse
import copy
import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any, get_args

import jsonschema
import numpy as np
import pytest
import yaml

from planner.cli.plan import ALGORITHM_CHOICES
from planner.errors import ScenarioError
from planner.examples import paper_scenario
from planner.scenario import (
    ALGORITHMS,
    EXACT_MAX_USERS,
    SEED_MAX,
    Algorithm,
    load_scenario,
    scenario_from_dict,
    scenario_json_schema,
    scenario_to_dict,
)
from planner.wind import Wind

DATA = Path(__file__).parent / "data"

# Each broken fixture and a fragment of the message it must give (the file's own
# comment says why it is broken where the name does not).
BROKEN = {
    "duplicate_id.yaml": "users[1](id=u1).id: duplicate user id 'u1' (also users[0])",
    "negative_data.yaml": "users[0](id=u1).data_mbit: Input should be greater than 0, got -3",
    "aerial_too_low.yaml": "users[0](id=drone).enu_m: aerial user at 20 m, below",
    "ground_in_air.yaml": "users[0](id=walker).enu_m: ground user at 12 m",
    "unknown_key.yaml": "uav.sped_m_s: unknown key (did you mean speed_m_s?)",
    "wrong_unit.yaml": "users[0](id=u1).data_mb: unknown key (data size keys: data_kbit, data_mbit",
    "no_data.yaml": "users[0](id=u1): give the requested data exactly once",
    "two_sizes.yaml": "give the requested data exactly once, with its unit in the key, "
                      "e.g. data_mbit: 40 (found data_kbit, data_mbit)",
    "bad_kind.yaml": "users[0](id=u1).kind: Input should be 'ground' or 'aerial'",
    "missing_endurance.yaml": "users[0](id=u1).endurance_s: required field is missing",
    "zero_endurance.yaml": "users[0](id=u1).endurance_s: Input should be greater than 0",
    "geo_without_origin.yaml": "users[0](id=u1).geo: a geodetic position needs a top-level",
    "two_positions.yaml": "users[0](id=u1): give exactly one position",
    "bad_latitude.yaml": "origin.lat_deg: Input should be greater than or equal to -90",
    "no_users.yaml": "users: List should have at least 1 item",
    "not_yaml.yaml": "line 2, column 1: not valid YAML",
    "not_a_mapping.yaml": "<top level>: expected a mapping",
    "bad_algorithm.yaml": "planner.algorithm: Input should be 'double-q'",
    "negative_speed.yaml": "uav.speed_m_s: Input should be greater than or equal to 0.1, got -5",
    "bad_gamma.yaml": "planner.gamma: Input should be less than 1",
    "position_not_3d.yaml": "users[0](id=u1).enu_m: a position needs 3 numbers [east, north, up]",
    "data_not_number.yaml": "users[0](id=u1).data_mbit: Input should be a valid number, "
                            "unable to parse string as a number, got 'lots'",
    "bad_turbulence.yaml": "flight.turbulence: Input should be 'light', 'moderate' or 'severe'",
    # issue 11, item 1: tracebacks instead of messages
    "not_utf8.yaml": "line 2, column 13: not UTF-8 text (byte 0xe9); save the file as UTF-8",
    "binary.yaml": "line 1, column 1: not UTF-8 text (byte 0x89)",
    "control_character.yaml": "line 3, column 3: not valid YAML (character U+0007 is not allowed)",
    "bad_date.yaml": "not valid YAML (month must be in 1..12)",
    "too_deep.yaml": "not valid YAML (nested too deeply)",
    "huge_integer.yaml": "not valid YAML (Exceeds the limit (4300 digits)",
    "huge_position.yaml": "users[0](id=u1).enu_m[0]: Input should be less than or equal to "
                          "100000, got 1e+300",
    # item 2: values that overflowed and passed
    "huge_data.yaml": "users[0](id=u1).data_gbyte: Input should be less than or equal to "
                      "125000, got 1e+306",
    "huge_data_string.yaml": "users[0](id=u1).data_kbit: Input should be a finite number, "
                             "got '1e400'",
    "huge_noise.yaml": "radio.noise_dbm: Input should be less than or equal to 60, got 1e+300",
    "huge_tx_power.yaml": "radio.tx_power_w: Input should be less than or equal to 1000, "
                          "got 1e+308",
    "huge_speed.yaml": "uav.speed_m_s: Input should be less than or equal to 300, got 1e+300",
    "huge_altitude.yaml": "uav.altitude_m: Input should be less than or equal to 10000, "
                          "got 1e+300",
    "huge_wind.yaml": "wind.speed_m_s: Input should be less than or equal to 50, got 1e+300",
    "old_wind.yaml": "flight.wind_enu_m_s: no longer read: the wind is now one top-level "
                     "section for the planner, the flight check and SITL, wind: {speed_m_s: S, "
                     "from_deg: D} (D the direction it blows from, degrees clockwise from "
                     "north); for [-6, 0, ...] write wind: {speed_m_s: 6, from_deg: 90}",
    "wind_direction.yaml": "wind.from_deg: Input should be less than or equal to 360, got 450",
    "huge_seed.yaml": "planner.seed: Input should be a whole number in range, got 1e+300",
    "nan_endurance.yaml": "users[0](id=u1).endurance_s: Input should be a finite number, got nan",
    "inf_jerk.yaml": "uav.max_jerk_m_s3: Input should be a finite number, got inf",
    "boolean_number.yaml": "users[0](id=u1).data_mbit: expected a number, got true",
    "weak_link.yaml": "users[0](id=far): the link gives 0 bit/s at 10000 m, so serving 1 Mbit "
                      "would take longer than any number of seconds",
    "user_at_hover_point.yaml": "users[0](id=g): the link budget is not a finite number at 0 m",
    "geo_too_far.yaml": "users[0](id=u1).geo: 151 km from the origin; positions must be "
                        "within 100 km of it",
    "start_above_altitude.yaml": "uav.start_enu_m: the start (up 120 m) is above the service "
                                 "altitude uav.altitude_m = 100 m",
    "two_speeds.yaml": "uav.max_speed_m_s: give speed_m_s or max_speed_m_s",
    "id_with_newline.yaml": "users[0].id: an id is 1 to 64 letters, digits, '_', '.' or '-', "
                            "got 'a\\nb'",
    # item 3: every problem in one run (four lines: see the test below)
    "four_problems.yaml": "users[3](id=d1).enu_m: aerial user at 10 m, below",
    # issue 22: the battery and the power model
    "battery_two_capacities.yaml": "battery: give exactly one of capacity_mah and capacity_wh "
                                   "(got both)",
    "battery_no_capacity.yaml": "battery: give exactly one of capacity_mah and capacity_wh",
    "battery_no_voltage.yaml": "battery.voltage_v: required field is missing",
    "battery_full_reserve.yaml": "battery.reserve_pct: Input should be less than 100, got 100",
    "battery_negative_capacity.yaml": "battery.capacity_mah: Input should be greater than 0, "
                                      "got -5000",
    "power_unknown_term.yaml": "uav.power.hover_w: unknown key",
    # item 4: the exact solver's true limit
    "exact_max_users_too_big.yaml": "planner.exact_max_users: Input should be less than or "
                                    "equal to 24, got 25",
    # issue 23: priorities, availability windows and a mission time limit
    "zero_priority.yaml": "users[0](id=u1).priority: Input should be greater than 0, got 0",
    "negative_available_from.yaml": "users[0](id=u1).available_from_s: Input should be "
                                    "greater than or equal to 0, got -5",
    "available_after_endurance.yaml": "users[0](id=u1).available_from_s: 60 s is not before "
                                      "the user's endurance_s (50 s): it could never be served",
    "zero_mission_time_limit.yaml": "planner.mission_time_limit_s: Input should be greater "
                                    "than 0, got 0",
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
    assert sc.wind == Wind(3.0, 270.0, 1.0) and sc.flight.turbulence == "light"
    east, north = sc.wind.air_velocity_en_m_s  # from the west: the air moves east
    assert east == pytest.approx(3.0) and north == pytest.approx(0.0, abs=1e-12)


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


def _lines(doc: dict[str, Any]) -> list[str]:
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict(doc, source="u.yaml")
    return info.value.problems


def test_four_problems_are_reported_in_one_run() -> None:
    with pytest.raises(ScenarioError) as info:
        load_scenario(DATA / "broken" / "four_problems.yaml")
    lines = str(info.value).splitlines()
    assert len(lines) == 4, lines
    for line, fragment in zip(lines, [
        "users[0](id=u1).data_mbit: Input should be greater than 0, got -3",
        "users[1](id=u2).endurance_s: Input should be greater than 0, got 0",
        "users[2](id=u1).id: duplicate user id 'u1' (also users[0])",
        "users[3](id=d1).enu_m: aerial user at 10 m, below service.aerial_min_alt_m = 50 m",
    ], strict=True):
        assert fragment in line


def test_rules_are_checked_even_when_fields_of_the_same_part_are_bad() -> None:
    # pydantic skips a model's own checks after a bad field; the rules must not
    doc = {"service": {"aerial_min_alt_m": 60, "ground_alt_tolerance_m": -1},
           "uav": {"start_enu_m": [0, 0, 150], "altitude_m": 100, "speed_m_s": -1},
           "users": [{"id": "d1", "kind": "aerial", "enu_m": [0, 0, 10], "geo": None,
                      "data_mbit": -1, "endurance_s": 0, "colour": "red"}]}
    assert _lines(doc) == [
        "uav.speed_m_s: Input should be greater than or equal to 0.1, got -1",
        "uav.start_enu_m: the start (up 150 m) is above the service altitude "
        "uav.altitude_m = 100 m",
        "service.ground_alt_tolerance_m: Input should be greater than or equal to 0, got -1",
        "users[0](id=d1).data_mbit: Input should be greater than 0, got -1",
        "users[0](id=d1).endurance_s: Input should be greater than 0, got 0",
        "users[0](id=d1).colour: unknown key",
        "users[0](id=d1).enu_m: aerial user at 10 m, below service.aerial_min_alt_m = 60 m",
    ]


def test_numeric_strings_work_as_the_readme_says(tmp_path: Path) -> None:
    # YAML 1.1 reads 1e6 as the string '1e6'; pydantic's numbers take numeric strings
    path = tmp_path / "u.yaml"
    path.write_text("planner: {seed: '7', episodes: 1e3, exact_max_users: '24'}\n"
                    "uav: {speed_m_s: '12.5', altitude_m: 1e2}\n"
                    "users:\n"
                    "  - {id: u1, kind: ground, enu_m: ['1e2', 0, 0], data_kbit: 1e6,"
                    " endurance_s: 1e2}\n")
    assert yaml.safe_load(path.read_text())["users"][0]["data_kbit"] == "1e6"
    sc = load_scenario(path)
    assert sc.users[0].data_mbit == pytest.approx(1000.0)
    assert sc.users[0].enu_m == (100.0, 0.0, 0.0) and sc.users[0].endurance_s == 100.0
    assert (sc.planner.seed, sc.planner.episodes, sc.planner.exact_max_users) == (7, 1000, 24)
    assert (sc.uav.speed_m_s, sc.uav.altitude_m) == (12.5, 100.0)


def test_a_byte_order_mark_is_fine(tmp_path: Path) -> None:
    path = tmp_path / "u.yaml"
    path.write_bytes(b"\xef\xbb\xbf" + (DATA / "good.yaml").read_bytes())
    assert len(load_scenario(path).users) == 4


@pytest.mark.parametrize("algorithm", ALGORITHM_CHOICES)
def test_every_algorithm_of_the_cli_is_valid_in_yaml(algorithm: str) -> None:
    doc = yaml.safe_load((DATA / "good.yaml").read_text())
    doc["planner"]["algorithm"] = algorithm
    assert scenario_from_dict(doc).planner.algorithm == algorithm


def test_algorithm_names_agree_everywhere() -> None:
    from planner.solvers import ALGORITHMS as SOLVERS

    assert ALGORITHMS == get_args(Algorithm) == tuple(SOLVERS) == ALGORITHM_CHOICES
    enum = scenario_json_schema()["$defs"]["PlannerModel"]["properties"]["algorithm"]["enum"]
    assert tuple(enum) == ALGORITHMS


def test_exact_max_users_is_the_exact_solvers_true_limit() -> None:
    from planner.solvers.exact import MAX_USERS, exact_order
    from planner.timing import build_problem, timeline

    assert EXACT_MAX_USERS == MAX_USERS == 24
    schema = scenario_json_schema()["$defs"]["PlannerModel"]["properties"]["exact_max_users"]
    assert schema["maximum"] == MAX_USERS
    # the search runs at the limit (24 set bits + 5 for the last user: 29-bit keys)
    pb = build_problem(paper_scenario(24, 2), "paper")
    order = exact_order(pb.travel_s, pb.service_s, pb.deadline_s)
    assert len(order) >= 1 and all(v.satisfied for v in timeline(pb, order))


def _numbers(node: Any, where: str = "") -> Iterator[tuple[str, dict[str, Any]]]:
    """Every numeric (or integer) schema in a JSON Schema, with where it is."""
    if isinstance(node, dict):
        if node.get("type") in ("number", "integer"):
            yield where, node
        for key, child in node.items():
            yield from _numbers(child, f"{where}/{key}")
    elif isinstance(node, list):
        for i, child in enumerate(node):
            yield from _numbers(child, f"{where}/{i}")


def test_every_number_in_the_schema_has_a_range() -> None:
    found = list(_numbers(scenario_json_schema()))
    assert len(found) > 40
    for where, number in found:
        assert {"minimum", "exclusiveMinimum"} & set(number), where
        assert {"maximum", "exclusiveMaximum"} & set(number), where


def test_the_ranges_reject_just_outside_and_accept_the_bounds() -> None:
    good = yaml.safe_load((DATA / "good.yaml").read_text())
    for section, key, low, high in [
        ("uav", "speed_m_s", 0.1, 300.0), ("uav", "altitude_m", 1.0, 10_000.0),
        ("radio", "noise_dbm", -200.0, 60.0), ("radio", "tx_power_w", 1e-6, 1e3),
        ("radio", "bandwidth_hz", 1e3, 1e11), ("radio", "carrier_hz", 1e6, 1e12),
    ]:
        for value, ok in [(low, True), (high, True), (low * 0.999 if low > 0 else low - 1,
                                                      False), (high * 1.001, False)]:
            doc = copy.deepcopy(good)
            doc.setdefault(section, {})[key] = value
            if section == "uav" and key == "altitude_m" and value < 120:
                doc["users"] = [u for u in doc["users"] if u["kind"] == "ground"]
            if ok:
                scenario_from_dict(doc)
            else:
                assert any(line.startswith(f"{section}.{key}: ") for line in _lines(doc))


def test_wind_option_reads_speed_at_direction_within_the_file_ranges() -> None:
    from planner.cli.common import wind_argument

    assert wind_argument("6@90") == (6.0, 90.0)
    assert wind_argument(" 50 @ 360 ") == (50.0, 0.0)  # 360 is north, as 0
    assert wind_argument("0") == (0.0, 0.0)  # calm needs no direction
    for text in ("51@0", "6", "nan@0", "6@361", "-1@0", "6@90@3", "east"):
        with pytest.raises(argparse.ArgumentTypeError):
            wind_argument(text)


def test_link_check_does_not_change_valid_rates() -> None:
    from planner.radio import user_rates_bps

    sc = load_scenario(DATA / "good.yaml")
    rates = user_rates_bps(sc)
    assert np.all(np.isfinite(rates)) and np.all(rates > 0)
    assert rates[0] == pytest.approx(23.5819718e6, rel=1e-8)  # Table I, 100 m below


def test_paper_example_loads_back_and_refuses_what_a_file_could_not_hold() -> None:
    for seed in (0, SEED_MAX):
        doc = yaml.safe_load(yaml.safe_dump(scenario_to_dict(paper_scenario(5, seed))))
        assert scenario_from_dict(doc).planner.seed == seed
    with pytest.raises(ScenarioError, match=r"seed: an integer from 0 to 2147483647, got -1"):
        paper_scenario(5, -1)
    with pytest.raises(ScenarioError, match="seed: an integer from 0"):
        paper_scenario(5, SEED_MAX + 1)
    with pytest.raises(ScenarioError, match="users: at least 1 user, got 0"):
        paper_scenario(0)
