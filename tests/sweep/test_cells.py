"""Cells: the product in order, one stable hash per full configuration."""

from __future__ import annotations

import json
import subprocess
import sys

from gcqap_mission.presets import preset_scenario
from gcqap_mission.sweep.cells import cell_hash, expand, scenario_cells
from gcqap_mission.sweep.spec import spec_from_dict

SPEC = {
    "preset": "letter",
    "grid": {"radio.mu_pr": [15, 40], "num_uavs": [2, 3]},
    "schemes": ["qap", "kmeans"],
    "seeds": 2,
}


def test_cells_are_the_product_in_grid_then_scheme_then_seed_order():
    cells = expand(spec_from_dict(SPEC))
    assert len(cells) == 2 * 2 * 2 * 2
    assert len({c.hash for c in cells}) == len(cells)
    first = cells[:4]
    assert [(c.scheme, c.seed) for c in first] == [
        ("qap", 0),
        ("qap", 1),
        ("kmeans", 0),
        ("kmeans", 1),
    ]
    assert first[0].params == (("radio.mu_pr", 15.0), ("num_uavs", 2))
    assert cells[-1].params == (("radio.mu_pr", 40.0), ("num_uavs", 3))
    sc = cells[-1].scenario()
    assert sc.radio.mu_pr == 40.0 and sc.num_uavs == 3 and sc.preset == "letter"
    assert sc.users.seed == cells[-1].seed  # vary_users: the seed draws the layout


def test_hash_covers_the_configuration_and_nothing_else():
    a = expand(spec_from_dict(SPEC))
    # the same values written differently (40 vs 40.0, other key order) are the same cells
    same = dict(SPEC, grid={"num_uavs": [2, 3], "radio.mu_pr": [15.0, 40.0]})
    assert {c.hash for c in expand(spec_from_dict(same))} == {c.hash for c in a}
    # a field set to its preset value explicitly changes nothing either
    explicit = dict(SPEC, scenario={"altitude_m": 100.0})
    assert [c.hash for c in expand(spec_from_dict(explicit))] == [c.hash for c in a]
    # any real change does
    for change in (
        {"oracle": False},
        {"vary_users": False},
        {"scenario": {"altitude_m": 90.0}},
        {"preset": "operational"},
    ):
        other = expand(spec_from_dict({**SPEC, **change}))
        assert not {c.hash for c in other} & {c.hash for c in a}, change
    c = a[0]
    assert (
        cell_hash(
            c.scenario_json, scheme=c.scheme, seed=c.seed, oracle=c.oracle, vary_users=c.vary_users
        )
        == c.hash
    )
    assert (
        cell_hash(
            c.scenario_json,
            scheme=c.scheme,
            seed=c.seed,
            oracle=c.oracle,
            vary_users=c.vary_users,
            version="9.9",
        )
        != c.hash
    )


def test_hash_is_the_same_in_another_process():
    cells = expand(spec_from_dict(SPEC))
    code = (
        "import json, sys; from gcqap_mission.sweep.cells import expand; "
        "from gcqap_mission.sweep.spec import spec_from_dict; "
        "print(json.dumps([c.hash for c in expand(spec_from_dict(json.loads(sys.argv[1])))]))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code, json.dumps(SPEC)], capture_output=True, text=True, check=True
    )
    assert json.loads(out.stdout) == [c.hash for c in cells]


def test_scenario_cells_match_a_one_point_spec():
    spec = spec_from_dict({"preset": "letter", "grid": {"num_uavs": [3]}, "seeds": 2})
    from_spec = expand(spec)
    direct = scenario_cells(preset_scenario("letter"), schemes=["qap"], seeds=[0, 1])
    assert [c.hash for c in direct] == [c.hash for c in from_spec]
    assert direct[0].params == ()


def test_a_cell_merges_its_scenario_and_grid_point_as_a_rest_body_merges():
    """The sweep's base scenario and a grid point merge onto the preset as the same partial
    scenario sent as a REST body (or a CLI file) does: objects key by key, lists replaced whole."""
    spec = spec_from_dict(
        {
            "preset": "operational",
            "scenario": {
                "radio": {"mu_pr": 15},
                "users": {"count": 30},
                "launch_points_m": [[10, 10], [20, 20], [30, 30]],
            },
            "grid": {
                "radio.mu_nr": [2.0],
                "launch_points_m": [[[50, 50], [60, 60]]],
                "num_uavs": [2],
            },
            "vary_users": False,
        }
    )
    (cell,) = expand(spec)
    body = {
        "radio": {"mu_pr": 15, "mu_nr": 2.0},
        "users": {"count": 30},
        "launch_points_m": [[50, 50], [60, 60]],
        "num_uavs": 2,
    }
    expected = preset_scenario("operational", body)
    assert cell.scenario() == expected
    assert expected.launch_points_m == ((50.0, 50.0), (60.0, 60.0))  # the grid's list, whole
    assert expected.radio.interference == "rb"  # the preset's radio, merged into, not replaced
