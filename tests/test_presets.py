"""Presets: what each one is, that they round-trip, and that ``letter`` is the letter's planner."""

from __future__ import annotations

import pytest

from gcqap_mission import ConfigError, GeneratedUsers, LearningParams, Scenario
from gcqap_mission.cli.app import run
from gcqap_mission.planner import Plan, plan, plans_equal
from gcqap_mission.presets import (
    DEFAULT_PRESET,
    PRESET_NAMES,
    PRESET_NOTES,
    deep_merge,
    preset_scenario,
)

SMALL = {
    "users": {"count": 40, "priority_fraction": 0.2, "seed": 3},
    "num_waypoints": 16,
    "v_max_m_s": 20.0,
    "grid_spacing_m": 50.0,
    "learning": {"episodes": 30, "slots_per_episode": 20, "eval_rollouts": 4},
}


def test_every_preset_round_trips_through_json_and_records_its_name() -> None:
    for name in PRESET_NAMES:
        sc = preset_scenario(name)
        assert sc.preset == name
        assert Scenario.from_json(sc.to_json()) == sc
        assert PRESET_NOTES[name], "every preset documents its choices"


def test_letter_preset_is_the_letters_scenario_and_plans_the_same_plan() -> None:
    assert preset_scenario("letter").model_copy(update={"preset": None}) == Scenario()
    small = Scenario.model_validate(SMALL)
    a = plan(preset_scenario("letter", SMALL), scheme="qap", seed=5, oracle=False)
    b = plan(small, scheme="qap", seed=5, oracle=False)
    assert (a.q_tables == b.q_tables).all()
    assert (a.training_returns == b.training_returns).all()
    assert [t.waypoint_indices for t in a.trajectories] == [
        t.waypoint_indices for t in b.trajectories
    ]
    assert a.evaluation == b.evaluation


def test_operational_preset_is_the_regime_where_placement_matters() -> None:
    sc = preset_scenario("operational")
    assert DEFAULT_PRESET == "operational"
    assert sc.radio.interference == "rb"
    assert sc.learning.reward == "objective" and sc.learning.reward_samples
    # the letter's 300 m edges, flown rest to rest at 3 m/s^2 within one slot
    assert sc.max_accel_m_s2 == 3.0
    assert sc.step_limit_m == pytest.approx(300.0)


def test_overrides_deep_merge_and_name_the_bad_field() -> None:
    sc = preset_scenario("operational", {"radio": {"mu_pr": 15}, "users": {"count": 50}})
    assert sc.radio.mu_pr == 15 and sc.radio.interference == "rb"
    assert isinstance(sc.users, GeneratedUsers) and sc.users.count == 50
    with pytest.raises(ConfigError) as bad:
        preset_scenario("operational", {"radio": {"mu_pr": -1}})
    assert bad.value.field == "radio.mu_pr"
    with pytest.raises(ConfigError) as unknown:
        preset_scenario("fastest")
    assert unknown.value.field == "preset"
    with pytest.raises(ConfigError) as clash:
        preset_scenario("letter", {"preset": "operational"})
    assert clash.value.field == "preset"


def test_deep_merge_merges_objects_and_replaces_everything_else() -> None:
    base = {"radio": {"mu_pr": 40.0, "mu_nr": 1.0}, "launch_points_m": [[0, 0], [1, 1]], "n": 3}
    over = {"radio": {"mu_pr": 15}, "launch_points_m": [[5, 5]], "users": {"count": 9}, "n": None}
    merged = deep_merge(base, over)
    assert merged == {
        "radio": {"mu_pr": 15, "mu_nr": 1.0},  # nested objects merge key by key
        "launch_points_m": [[5, 5]],  # a list is replaced whole, not merged item by item
        "users": {"count": 9},  # an object where the base has none is taken as it is
        "n": None,
    }
    assert base == {
        "radio": {"mu_pr": 40.0, "mu_nr": 1.0},
        "launch_points_m": [[0, 0], [1, 1]],
        "n": 3,
    }
    assert deep_merge({"users": [[1, 2]]}, {"users": {"count": 4}}) == {"users": {"count": 4}}


def test_the_learner_settings_are_checked_together() -> None:
    with pytest.raises(ValueError, match="reward_samples"):
        LearningParams(reward="objective")
    with pytest.raises(ValueError, match="objective"):
        LearningParams(reward="team", reward_samples=8)
    with pytest.raises(ValueError, match="reward_samples"):
        LearningParams(restarts=4)
    # the fleet's share only lowers the runs: the letter's learner runs once at any fleet
    assert LearningParams(restarts_fleet=3).runs(12) == 1


def test_restarts_are_counted_for_a_fleet_and_larger_fleets_run_the_same_uav_runs() -> None:
    lp = LearningParams(reward="objective", reward_samples=4, restarts=12, restarts_fleet=3)
    fleets = (1, 3, 4, 5, 6, 7, 9, 12, 36, 37, 100)
    assert [lp.runs(n) for n in fleets] == [12, 12, 9, 7, 6, 5, 4, 3, 1, 1, 1]
    assert LearningParams(reward="objective", reward_samples=4, restarts=5).runs(12) == 5
    # an operator who asks for more restarts gets them at the fleet they are counted for
    more = lp.model_copy(update={"restarts": 20})
    assert (more.runs(3), more.runs(6), more.runs(12)) == (20, 10, 5)
    learning = preset_scenario("operational").learning
    assert (learning.runs(3), learning.runs(12)) == (12, 3)  # 12 runs at the letter's scale
    assert preset_scenario("letter-rb").learning.runs(12) == 12  # the earlier learner, kept


def test_plan_file_records_the_preset(tmp_path) -> None:
    p = plan(preset_scenario("operational", SMALL), scheme="kmeans", seed=1, oracle=False)
    path = tmp_path / "plan.json"
    p.save(path)
    back = Plan.load(path)
    assert back.scenario.preset == "operational"
    assert plans_equal(p, back)


def test_cli_plan_runs_the_operational_preset_by_default(tmp_path, capsys) -> None:
    scenario = tmp_path / "small.json"
    scenario.write_text(Scenario.model_validate(SMALL).model_dump_json(exclude={"preset"}))
    out = tmp_path / "p.json"
    code = run(["plan", "--scenario", str(scenario), "--no-oracle", "--output", str(out)])
    assert code == 0
    printed = capsys.readouterr().out
    assert "operational" in printed and "100 blocks of 180 kHz" in printed
    assert "radio plan: open-loop power (decided)" in printed
    assert Plan.load(out).scenario.preset == "operational"
    assert run(["plan", "--preset", "letter", "--scenario", str(scenario), "--no-oracle"]) == 0
    assert "letter" in capsys.readouterr().out


def test_cli_names_a_bad_preset(capsys) -> None:
    assert run(["plan", "--preset", "fastest"]) == 2
    assert "--preset" in capsys.readouterr().err
