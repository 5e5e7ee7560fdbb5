"""SPEC validation: every mistake is a ConfigError naming the SPEC field."""

from __future__ import annotations

import json

import pytest

from gcqap_mission.errors import ConfigError
from gcqap_mission.sweep.cells import expand
from gcqap_mission.sweep.spec import (
    MAX_CELLS_WITHOUT_CONFIRMATION,
    check_size,
    load_spec,
    parse_spec,
    spec_from_dict,
)


def _field(data: object) -> str | None:
    with pytest.raises(ConfigError) as err:
        spec = spec_from_dict(data)
        expand(spec)
    return err.value.field


@pytest.mark.parametrize(
    ("data", "field"),
    [
        ({"grid": {"radio.mu_prr": [1]}}, "grid.radio.mu_prr"),
        ({"grid": {"num_uav": [1]}}, "grid.num_uav"),
        ({"grid": {"num_uavs.count": [1]}}, "grid.num_uavs.count"),
        ({"grid": {"preset": ["letter"]}}, "grid.preset"),
        ({"grid": {"num_uavs": 3}}, "grid.num_uavs"),
        ({"grid": {"num_uavs": []}}, "grid.num_uavs"),
        ({"grid": {"num_uavs": [2, 2]}}, "grid.num_uavs"),
        ({"grid": {"num_uavs": ["three"]}}, "grid.num_uavs"),
        ({"grid": {"radio.mu_pr": [-1]}}, "grid.radio.mu_pr"),
        ({"grid": {"radio": [{}], "radio.mu_pr": [1]}}, "grid.radio.mu_pr"),
        ({"grid": {"users.seed": [1, 2]}}, "grid.users.seed"),
        ({"grid": {}}, "grid"),
        ({"seeds": 3}, "grid"),
        ({"grid": {"num_uavs": [2]}, "seeds": "five"}, "seeds"),
        ({"grid": {"num_uavs": [2]}, "seeds": 0}, "seeds"),
        ({"grid": {"num_uavs": [2]}, "seeds": [1, 1]}, "seeds"),
        ({"grid": {"num_uavs": [2]}, "seeds": [-1]}, "seeds"),
        ({"grid": {"num_uavs": [2]}, "seeds": True}, "seeds"),
        ({"grid": {"num_uavs": [2]}, "seeds": 10**16}, "seeds"),  # refused before any list
        ({"grid": {"num_uavs": [2]}, "schemes": ["qaap"]}, "schemes.0"),
        ({"grid": {"num_uavs": [2]}, "schemes": []}, "schemes"),
        ({"grid": {"num_uavs": [2]}, "schemes": ["qap", "qap"]}, "schemes"),
        ({"grid": {"num_uavs": [2]}, "schemes": ["qap", {}]}, "schemes.1"),
        ({"grid": {"num_uavs": [2]}, "oracle": "yes"}, "oracle"),
        ({"grid": {"num_uavs": [2]}, "preset": "paper"}, "preset"),
        (
            {"grid": {"num_uavs": [2]}, "scenario": {"radio": {"mu_prr": 1}}},
            "scenario.radio.mu_prr",
        ),
        ({"grid": {"num_uavs": [2]}, "seed": 3}, "seed"),
        ([1, 2], "spec"),
    ],
)
def test_bad_spec_names_the_field(data, field):
    assert _field(data) == field


def test_too_many_cells_need_confirmation():
    big = {
        "grid": {"radio.mu_pr": list(range(1000)), "num_uavs": list(range(1, 11))},
        "seeds": 1000,
    }
    spec = spec_from_dict(big)
    assert spec.cell_count == 10**7
    with pytest.raises(ConfigError) as err:
        check_size(spec)
    assert err.value.field == "grid" and "--yes" in str(err.value)
    ok = spec_from_dict({"grid": {"num_uavs": [2]}, "seeds": MAX_CELLS_WITHOUT_CONFIRMATION})
    assert check_size(ok) == MAX_CELLS_WITHOUT_CONFIRMATION
    over = spec_from_dict({"grid": {"num_uavs": [2]}, "seeds": MAX_CELLS_WITHOUT_CONFIRMATION + 1})
    with pytest.raises(ConfigError):
        check_size(over)
    assert check_size(over, confirmed=True) == MAX_CELLS_WITHOUT_CONFIRMATION + 1


def test_seeds_count_or_list_and_defaults():
    a = spec_from_dict({"grid": {"num_uavs": [2]}, "seeds": 3})
    assert a.seeds == (0, 1, 2) and a.schemes == ("qap",) and a.oracle is True
    b = spec_from_dict({"grid": {"num_uavs": [2]}, "seeds": [7, 3], "schemes": "kmeans"})
    assert b.seeds == (7, 3) and b.schemes == ("kmeans",)


def test_yaml_and_json_files_give_the_same_spec(tmp_path):
    data = {
        "preset": "letter",
        "grid": {"radio.mu_pr": [15, 40, 60], "num_uavs": [2, 3]},
        "schemes": ["qap", "kmeans"],
        "seeds": 5,
        "oracle": True,
    }
    j = tmp_path / "s.json"
    j.write_text(json.dumps(data))
    y = tmp_path / "s.yaml"
    y.write_text(
        "preset: letter\ngrid:\n  radio.mu_pr: [15, 40, 60]\n  num_uavs: [2, 3]\n"
        "schemes: [qap, kmeans]\nseeds: 5\noracle: true\n"
    )
    assert load_spec(j) == load_spec(y)
    assert load_spec(j).cell_count == 3 * 2 * 2 * 5


def test_unreadable_and_malformed_spec_name_spec(tmp_path):
    with pytest.raises(ConfigError) as err:
        load_spec(tmp_path / "missing.yaml")
    assert err.value.field == "spec"
    with pytest.raises(ConfigError) as err:
        parse_spec("{grid: [", suffix=".yaml")
    assert err.value.field == "spec"
    with pytest.raises(ConfigError) as err:
        parse_spec("{", suffix=".json")
    assert err.value.field == "spec"
