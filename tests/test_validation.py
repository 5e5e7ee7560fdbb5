"""Validation errors as a user reads them (gcqap_mission.validation): every problem, the field as
written, a suggestion for a misspelt one, no model class names; through the CLI too (exit 2)."""

from __future__ import annotations

import json

import pytest

from gcqap_mission.cli.app import run
from gcqap_mission.errors import ConfigError
from gcqap_mission.model.scenario import scenario_from_dict


def _problems(data: dict[str, object]) -> dict[str | None, str]:
    with pytest.raises(ConfigError) as caught:
        scenario_from_dict(data)
    return dict(caught.value.problems)


def test_every_misspelt_field_is_named_with_the_field_it_likely_meant():
    found = _problems(
        {
            "num_uav": 3,
            "users": {"count": 10, "priority_fractio": 0.2, "sed": 1},
            "radio": {"mu_prr": 3},
        }
    )
    assert found == {
        "num_uav": "unknown field (did you mean 'num_uavs'?)",
        "users.priority_fractio": "unknown field (did you mean 'priority_fraction'?)",
        "users.sed": "unknown field (did you mean 'seed'?)",
        "radio.mu_prr": "unknown field (did you mean 'mu_pr'?)",
    }


def test_a_union_member_is_not_named_and_only_the_meant_one_is_reported():
    """Pydantic's locations name the member (users.GeneratedUsers.count) and report the listed
    users' member too ("Input should be a valid tuple") for a mapping of generated users."""
    found = _problems({"users": {"count": 0}})
    assert list(found) == ["users.count"] and "greater than or equal to 1" in found["users.count"]
    found = _problems({"users": [{"x_m": 1, "y_m": 2, "priorty": True}]})
    assert found == {"users.0.priorty": "unknown field (did you mean 'priority'?)"}
    assert _problems({"users": 5}) == {"users": "should be an object or a list"}


def test_a_name_far_from_every_field_gets_no_suggestion():
    assert _problems({"zzzz": 1}) == {"zzzz": "unknown field"}


def test_the_message_lists_every_problem_and_renaming_keeps_them():
    with pytest.raises(ConfigError) as caught:
        scenario_from_dict({"num_uav": 3, "altitude_m": "high"})
    exc = caught.value
    assert len(exc.problems) == 2 and "(and" not in str(exc)
    assert str(exc) == "; ".join(f"{f}: {m}" for f, m in exc.problems)
    moved = exc.renamed(lambda f: f"scenario.{f}")
    assert [f for f, _ in moved.problems] == [f"scenario.{f}" for f, _ in exc.problems]


def test_cli_lists_every_misspelt_field_with_its_suggestion(tmp_path, capsys):
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"num_uav": 3, "users": {"count": 10, "priority_fractio": 0.2}}))
    assert run(["plan", "--scenario", str(bad)]) == 2
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert "num_uav: unknown field (did you mean 'num_uavs'?)" in line
    assert "users.priority_fractio: unknown field (did you mean 'priority_fraction'?)" in line
    assert "GeneratedUsers" not in line and "more)" not in line


def test_cli_sweep_spec_with_a_misspelt_grid_suggests_it(tmp_path, capsys):
    spec = tmp_path / "spec.yaml"
    spec.write_text("preset: letter\ngird: {num_uavs: [2]}\nseeds: 2\n")
    assert run(["sweep", str(spec), "--results", str(tmp_path / "r.parquet")]) == 2
    err = capsys.readouterr().err
    assert "gird: unknown field (did you mean 'grid'?)" in err
    spec.write_text("preset: letter\ngrid: {num_uav: [2]}\nseeds: 2\n")
    assert run(["sweep", str(spec), "--results", str(tmp_path / "r.parquet")]) == 2
    err = capsys.readouterr().err
    assert "did you mean 'num_uavs'" in err and "Scenario" not in err
