"""Re-planning (gcqap_mission.replan): lineage, warm == cold == the parent when nothing changed,
start positions, the trajectory diff, plan files of both versions, the periodic mode."""

from __future__ import annotations

import json

import numpy as np
import pytest

from gcqap_mission import ConfigError, GeneratedUsers, LearningParams, Plan, Scenario, User
from gcqap_mission.learning.evaluate import conditional_objective_samples, slot_path_loss_tables
from gcqap_mission.model.mobility import MobilityParams
from gcqap_mission.plan_file import Lineage
from gcqap_mission.planner import plan, plans_equal
from gcqap_mission.replan import replan, rolling_replan, slot_oracle


def _paths(p: Plan) -> list[tuple[int, ...]]:
    return [t.waypoint_indices for t in p.trajectories]


@pytest.fixture(scope="module")
def scenario() -> Scenario:
    """The test suite's small scenario, with the expected-reward learner (operational's)."""
    return Scenario(
        users=GeneratedUsers(count=40, priority_fraction=0.2, seed=3),
        num_waypoints=16,
        v_max_m_s=20.0,
        grid_spacing_m=50.0,
        radio={"interference": "rb"},
        learning=LearningParams(
            episodes=60,
            slots_per_episode=20,
            eval_rollouts=4,
            reward="objective",
            reward_samples=8,
            restarts=2,
            settle=True,
            epsilon_decay=0.95,
        ),
    )


@pytest.fixture(scope="module")
def parent(scenario: Scenario) -> Plan:
    return plan(scenario, seed=5, oracle=False)


@pytest.mark.parametrize("seed", [5, 6, 7])
def test_nothing_changed_warm_and_cold_give_the_cold_plan(scenario: Scenario, seed: int) -> None:
    """ "The same plan": the same waypoint per UAV and slot and the same evaluation (both follow
    from the trajectories, the users and the seed's streams), checked against a cold plan() of
    the same seed, for the expected-reward learner (the operational preset's)."""
    parent = plan(scenario, seed=seed, oracle=False)
    fresh = plan(scenario, seed=seed, oracle=False)  # a cold plan with the same seed
    for warm in (True, False):
        r = replan(parent, warm_start=warm)
        assert _paths(r.plan) == _paths(fresh)
        assert r.plan.evaluation == fresh.evaluation
        assert not r.changed and all(c.first_changed_slot is None for c in r.changes)
        assert r.warm_start is warm
    cold = replan(parent, warm_start=False)
    assert np.array_equal(cold.plan.q_tables, fresh.q_tables)  # cold is plan()'s run, bit for bit
    assert cold.episodes == scenario.learning.episodes and not cold.kept_parent


def test_letter_learner_too(scenario: Scenario) -> None:
    letter = Scenario(
        users=scenario.users,
        num_waypoints=16,
        v_max_m_s=20.0,
        grid_spacing_m=50.0,
        learning=LearningParams(episodes=40, slots_per_episode=20, eval_rollouts=4),
    )
    parent = plan(letter, seed=5, oracle=False)
    loaded = Plan.from_json(parent.to_json())  # what the service keeps
    for warm in (True, False):
        r = replan(loaded, warm_start=warm)
        assert _paths(r.plan) == _paths(parent) and r.plan.evaluation == parent.evaluation


@pytest.mark.parametrize("threshold", [0.0, 2.0, 1e6])
def test_warm_start_switches_only_for_a_clear_gain(parent: Plan, threshold: float) -> None:
    """From slot 3 on, with the users as they are: the warm run is trained, and the parent's
    continuation stays unless the trained trajectories gain more than threshold x SE."""
    warm = replan(parent, from_slot=3, switch_threshold_se=threshold)
    continued = [c.previous for c in warm.changes]
    gain = warm.objective_previous - warm.objective_trained
    assert warm.kept_parent is not (gain > threshold * warm.objective_gain_se)
    assert (_paths(warm.plan) == continued) is (warm.kept_parent or not warm.changed)
    assert warm.episodes == 15


def test_warm_start_trains_from_the_parent_tables_with_a_smaller_budget(parent: Plan) -> None:
    unchanged = replan(parent)
    assert unchanged.kept_parent and unchanged.episodes == 0  # nothing to re-plan
    assert np.array_equal(unchanged.plan.q_tables, parent.q_tables)
    warm = replan(parent, from_slot=1)
    assert warm.episodes == 15 and warm.restarts == 1  # a quarter, rounded up
    # the Q-tables the warm run ended with are not a cold run's of the same budget
    cold_small = replan(parent, from_slot=1, warm_start=False, episodes=15, restarts=1)
    assert not np.array_equal(warm.plan.q_tables, cold_small.plan.q_tables)
    assert not np.array_equal(warm.plan.q_tables, parent.q_tables)


def test_a_replan_takes_its_budget_from_the_fleets_runs(scenario: Scenario) -> None:
    """With restarts counted for a smaller fleet the default re-plan budget is the fleet's runs
    (a quarter warm); runs asked for explicitly are trained as asked, not scaled again."""
    learning = scenario.learning.model_copy(update={"restarts": 8, "restarts_fleet": 1})
    budgeted = scenario.model_copy(update={"learning": learning})
    parent = plan(budgeted, seed=5, oracle=False)
    assert budgeted.learning.runs(3) == 2
    assert replan(parent, from_slot=1, warm_start=False).restarts == 2
    assert replan(parent, from_slot=1).restarts == 1  # ceil(2 / 4)
    asked = replan(parent, from_slot=1, warm_start=False, episodes=15, restarts=3)
    assert asked.restarts == 3
    assert asked.plan.training_steps is not None
    assert asked.plan.training_steps > 2 * 15 * learning.slots_per_episode  # 3 runs, not 2


def test_lineage_and_plan_ids(parent: Plan) -> None:
    assert parent.lineage == Lineage()
    first = replan(parent, from_slot=4)
    second = replan(first.plan, from_slot=3)
    assert first.plan.lineage == Lineage(
        parent_id=parent.plan_id, root_id=parent.plan_id, version=2, start_slot=4, parent_slot=4
    )
    assert second.plan.lineage.version == 3 and second.plan.lineage.start_slot == 7
    assert second.plan.lineage.root_id == parent.plan_id
    assert second.plan.lineage.parent_id == first.plan.plan_id == first.plan.plan_id
    assert len({parent.plan_id, first.plan.plan_id, second.plan.plan_id}) == 3
    assert replan(parent, from_slot=4).plan.plan_id == first.plan.plan_id  # deterministic
    assert second.parent_id == first.plan.plan_id


def test_plan_files_round_trip_and_version_1_still_loads(parent: Plan) -> None:
    r = replan(parent, from_slot=2)
    back = Plan.from_json(r.plan.to_json())
    assert plans_equal(back, r.plan) and back.lineage == r.plan.lineage
    assert back.plan_id == r.plan.plan_id
    # the warm start from a loaded file is the warm start from memory (exact Q-tables in JSON)
    again = replan(back, from_slot=3)
    assert plans_equal(again.plan, replan(r.plan, from_slot=3).plan)
    old = json.loads(parent.to_json())
    old["version"] = 1
    del old["lineage"]
    loaded = Plan.from_dict(old)
    assert loaded.lineage == Lineage() and _paths(loaded) == _paths(parent)
    assert np.array_equal(loaded.q_tables, parent.q_tables)


def test_start_positions_are_respected(parent: Plan) -> None:
    graph = parent.graph
    far = [
        int(np.argmax(np.hypot(*(graph.points_m - graph.points_m[t.waypoint_indices[0]]).T)))
        for t in parent.trajectories
    ]
    by_index = replan(parent, start_positions=far)
    assert [t.waypoint_indices[0] for t in by_index.plan.trajectories] == far
    xy = [tuple(graph.points_m[w] + 3.0) for w in far]  # 3 m off: the nearest waypoint
    by_xy = replan(parent, start_positions=xy)
    assert [t.waypoint_indices[0] for t in by_xy.plan.trajectories] == far
    assert [c.start_waypoint for c in by_xy.changes] == far
    for c in by_index.changes:  # the continuation starts there too: the parent's policy from there
        assert c.previous[0] == c.new[0] == far[c.uav]
    for t in by_index.plan.trajectories:
        for a, b in zip(t.waypoint_indices[:-1], t.waypoint_indices[1:], strict=True):
            assert parent.adjacency[a, b]


def test_moved_users_change_the_plan_and_the_diff_says_where(parent: Plan) -> None:
    xy = parent.user_xy_m.copy()
    xy = 1000.0 - xy  # every user mirrored through the area's centre: the parent's cells are stale
    r = replan(parent, users=xy, from_slot=6, switch_threshold_se=0.0)
    assert r.plan.scenario.mobility is None
    assert np.array_equal(r.plan.user_xy_m, xy)
    assert np.array_equal(r.plan.is_priority, parent.is_priority)
    assert not r.kept_parent and r.changed
    assert r.objective_trained < r.objective_previous
    for c in r.changes:
        previous = np.array(c.previous)
        new = np.array(c.new)
        differ = np.flatnonzero(previous != new)
        assert c.first_changed_slot == (int(differ[0]) if differ.size else None)
        assert c.changed_slots == differ.size
        # the continuation is the parent's trajectory from slot 6, held at its end
        w = parent.trajectories[c.uav].waypoint_indices
        assert c.previous == tuple(w[min(6 + j, len(w) - 1)] for j in range(len(c.previous)))
    listed = replan(parent, users=[User(x_m=500, y_m=500, priority=True)])
    assert listed.plan.is_priority.tolist() == [True]


def test_moving_users_are_followed_from_the_replan_slot() -> None:
    sc = Scenario(
        users=GeneratedUsers(count=30, seed=1),
        num_waypoints=12,
        v_max_m_s=20.0,
        grid_spacing_m=50.0,
        mobility=MobilityParams(speed_m_s=1.5),
        learning=LearningParams(episodes=20, slots_per_episode=10, eval_rollouts=2),
    )
    p = plan(sc, seed=0, oracle=False)
    r = replan(p, from_slot=7)
    assert r.plan.scenario.mobility is not None and r.plan.scenario.mobility.start_slot == 7
    assert np.array_equal(r.plan.user_xy_m, sc.user_positions_at(7))
    assert np.array_equal(r.plan.scenario.user_positions(5), sc.user_positions(12, first_slot=7))


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"from_slot": -1}, "from_slot"),
        ({"seed": -2}, "seed"),
        ({"users": np.zeros((3, 2))}, "users"),
        ({"users": [User(x_m=5000, y_m=5)]}, "users"),
        ({"start_positions": [0]}, "start_positions"),
        ({"start_positions": [0, 1, 99]}, "start_positions"),
        ({"start_positions": [0, 1, (np.nan, 3.0)]}, "start_positions"),
        ({"episodes": 0}, "episodes"),
        ({"epsilon_start": 1.5}, "epsilon_start"),
        ({"switch_threshold_se": -1.0}, "switch_threshold_se"),
    ],
)
def test_bad_arguments_name_the_field(parent: Plan, kwargs: dict, field: str) -> None:
    with pytest.raises(ConfigError) as info:
        replan(parent, **kwargs)
    assert info.value.field == field


@pytest.fixture(scope="module")
def moving_parent(scenario: Scenario) -> Plan:
    moving = scenario.with_updates(mobility={"speed_m_s": 3.0})
    return plan(moving, seed=2, oracle=False)


def test_rolling_replan_flies_segments_against_moving_users(moving_parent: Plan) -> None:
    p = moving_parent
    none = rolling_replan(p, every_slots=None)
    assert none.evaluation == p.evaluation  # the plan's own evaluation follows the users too
    assert [list(r) for r in none.paths] == [list(t.waypoint_indices) for t in p.trajectories]
    every = rolling_replan(p, every_slots=6, horizon_slots=26)
    assert every.paths.shape == (3, 27) and len(every.replans) == 4
    assert [r.plan.lineage.start_slot for r in every.replans] == [6, 12, 18, 24]
    assert [r.plan.lineage.version for r in every.replans] == [2, 3, 4, 5]
    for r, s in zip(every.replans, [6, 12, 18, 24], strict=True):
        # each re-plan starts where the flight is, for the users where they are then
        assert [t.waypoint_indices[0] for t in r.plan.trajectories] == list(every.paths[:, s])
        assert np.array_equal(r.plan.user_xy_m, p.scenario.user_positions_at(s))
        end = min(s + 6, 26)
        assert np.array_equal(every.paths[:, s : end + 1], _array(r.plan)[:, : end - s + 1])
    for row in every.paths:
        assert all(p.adjacency[a, b] for a, b in zip(row[:-1], row[1:], strict=True))
    again = rolling_replan(p, every_slots=6, horizon_slots=26)
    assert np.array_equal(again.paths, every.paths) and again.evaluation == every.evaluation
    long = rolling_replan(p, every_slots=None, horizon_slots=26)
    assert np.all(long.paths[:, 20:] == long.paths[:, 20:21])  # held past the parent's end


def test_slot_oracle_places_each_slot_for_its_users(moving_parent: Plan) -> None:
    p = moving_parent
    oracle = slot_oracle(p, horizon_slots=8)
    assert oracle.paths.shape == (3, 9)
    none = rolling_replan(p, every_slots=None, horizon_slots=8)
    assert oracle.evaluation.objective(40, 1) < none.evaluation.objective(40, 1)
    # slot by slot, the oracle's placement beats the plan's own for that slot's users
    sc = p.scenario
    tables = slot_path_loss_tables(
        p.waypoints_m, sc.user_positions(8), altitude_m=sc.altitude_m, radio=sc.radio
    )
    rng = np.random.default_rng(0)
    wins = 0
    for t in range(1, 9):
        fading = rng.standard_exponential((256, *tables[t].shape))
        keys = rng.random((256, tables.shape[2]))
        both = np.stack([oracle.paths[:, t], none.paths[:, t]])
        score = conditional_objective_samples(
            both, tables[t], fading, keys, p.is_priority, sc.radio
        ).mean(axis=1)
        wins += score[0] <= score[1] + 1e-12
    assert wins >= 7


def _array(p: Plan) -> np.ndarray:
    return np.array([t.waypoint_indices for t in p.trajectories])


def test_rolling_replan_rejects_bad_intervals(moving_parent: Plan) -> None:
    with pytest.raises(ConfigError) as info:
        rolling_replan(moving_parent, every_slots=0)
    assert info.value.field == "every_slots"
    with pytest.raises(ConfigError) as info:
        rolling_replan(moving_parent, every_slots=3, horizon_slots=0)
    assert info.value.field == "horizon_slots"


def test_recondense_plans_cold_on_a_new_graph(parent: Plan) -> None:
    xy = parent.user_xy_m.copy()
    xy[:, 1] = 1000.0 - xy[:, 1]
    r = replan(parent, users=xy, from_slot=2, recondense=True)
    assert r.recondensed and not r.warm_start and not r.kept_parent
    assert not np.array_equal(r.plan.waypoints_m, parent.waypoints_m)
    assert r.episodes == parent.scenario.learning.episodes
    g = r.plan.graph
    for c in r.changes:  # the diff compares positions across the two graphs
        before = parent.graph.points_m[list(c.previous)]
        after = g.points_m[list(c.new)]
        moved = np.flatnonzero(np.any(before != after, axis=1))
        assert c.changed_slots == moved.size
        # each UAV starts at the new waypoint nearest to where it is
        here = parent.graph.points_m[parent.trajectories[c.uav].waypoint_indices[2]]
        assert c.start_waypoint == g.nearest(here)
    assert Plan.from_json(r.plan.to_json()).plan_id == r.plan.plan_id


def test_compare_cold_reports_the_cold_plan_of_the_same_problem(parent: Plan) -> None:
    r = replan(parent, from_slot=2, compare_cold=True)
    cold = replan(parent, from_slot=2, warm_start=False)
    assert r.cold is not None and r.cold_planning_time_s is not None
    assert r.cold_planning_time_s > 0 and r.planning_time_s > 0
    assert _paths(r.cold) == _paths(cold.plan) and r.cold.evaluation == cold.plan.evaluation
    assert r.cold.lineage == r.plan.lineage  # both re-plan the same parent from the same slot
    assert replan(parent, from_slot=2).cold is None
