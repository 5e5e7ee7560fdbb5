from __future__ import annotations

import json

import numpy as np
import pytest

from gcqap_mission import ConfigError, FormatError, Plan, Scenario, plan
from gcqap_mission.planner import plans_equal


@pytest.mark.parametrize("scheme", ["kmeans", "snrp", "qap"])
def test_same_seed_same_plan_bit_for_bit(small_scenario, scheme):
    a = plan(small_scenario, scheme=scheme, seed=7)
    b = plan(small_scenario, scheme=scheme, seed=7)
    assert plans_equal(a, b)
    assert np.array_equal(a.q_tables, b.q_tables)
    assert a.evaluation == b.evaluation


def test_different_seed_different_training(small_scenario):
    a = plan(small_scenario, scheme="qap", seed=1, oracle=False)
    b = plan(small_scenario, scheme="qap", seed=2, oracle=False)
    assert not np.array_equal(a.training_returns, b.training_returns)


def test_trajectories_follow_graph_edges(small_scenario):
    p = plan(small_scenario, scheme="qap", seed=0, oracle=False)
    limit = small_scenario.step_limit_m
    assert len(p.trajectories) == small_scenario.num_uavs
    for t in p.trajectories:
        assert len(t.waypoint_indices) == small_scenario.learning.slots_per_episode + 1
        assert t.positions_m.shape == (len(t.waypoint_indices), 2)
        for a, b in zip(t.waypoint_indices[:-1], t.waypoint_indices[1:], strict=True):
            assert p.adjacency[a, b]
        steps = np.hypot(*np.diff(t.positions_m, axis=0).T)
        assert np.all(steps <= limit + 1e-9)
    starts = [t.waypoint_indices[0] for t in p.trajectories]
    assert len(set(starts)) == len(starts)


def test_plan_json_round_trip(tmp_path, small_scenario):
    p = plan(small_scenario, scheme="snrp", seed=3)
    path = tmp_path / "plan.json"
    p.save(path)
    q = Plan.load(path)
    assert q.to_json() == p.to_json()
    assert q.scenario == p.scenario
    assert q.trajectories[0].waypoint_indices == p.trajectories[0].waypoint_indices


def test_plan_load_rejects_garbage(tmp_path):
    bad = tmp_path / "x.json"
    bad.write_text("{not json")
    with pytest.raises(FormatError):
        Plan.load(bad)
    bad.write_text(json.dumps({"format": "other"}))
    with pytest.raises(FormatError, match="gcqap plan"):
        Plan.load(bad)


def test_evaluation_and_oracle_present(small_scenario):
    p = plan(small_scenario, scheme="kmeans", seed=0)
    for e in (p.evaluation, p.oracle.evaluation):
        assert 0.0 <= e.outage_network <= 1.0
        assert 0.0 <= e.outage_priority <= 1.0
        assert e.mean_rate_bps > 0
    assert p.oracle.exhaustive and p.oracle.tuples_scored == 560  # C(16, 3)
    assert len(p.training_returns) == small_scenario.learning.episodes
    assert {"condensation", "training", "evaluation", "oracle", "total"} <= set(p.timings_s)


def test_corridor_that_excludes_altitude_is_an_error(small_scenario):
    sc = small_scenario.with_updates(min_alt_m=110.0, max_alt_m=120.0)
    with pytest.raises(ConfigError) as err:
        plan(sc, seed=0)
    assert err.value.field == "altitude_m"


def test_disconnected_graph_names_v_max(small_scenario):
    sc = small_scenario.with_updates(v_max_m_s=2.0)
    with pytest.raises(ConfigError) as err:
        plan(sc, seed=0)
    assert err.value.field == "v_max_m_s"


def test_unknown_scheme(small_scenario):
    with pytest.raises(ConfigError) as err:
        plan(small_scenario, scheme="magic")
    assert err.value.field == "scheme"


def test_scenario_json_round_trip_and_validation():
    sc = Scenario()
    assert Scenario.from_json(sc.to_json()) == sc
    with pytest.raises(ConfigError) as err:
        Scenario.from_json('{"num_uavs": 0}')
    assert err.value.field == "num_uavs"
    with pytest.raises(ConfigError) as err:
        Scenario.from_json('{"radio": {"noise_dbm": "loud"}}')
    assert err.value.field == "radio.noise_dbm"
    with pytest.raises(ConfigError, match="corridor"):
        Scenario.from_json('{"min_alt_m": 130}')


def test_generated_users_exact_priority_share():
    xy, pr = Scenario().user_layout()
    assert xy.shape == (100, 2) and pr.sum() == 20
    assert np.all((xy >= 0) & (xy <= 1000))


def test_acceleration_limits_the_graph_edges():
    # With a = 3 m/s^2 a rest-to-rest leg within 20 s reaches 15 (20 - 5) = 225 m, not 300 m.
    sc = Scenario(max_accel_m_s2=3.0)
    assert sc.step_limit_m == pytest.approx(225.0)
    assert Scenario(max_accel_m_s2=1.0, v_max_m_s=15.0, slot_s=20.0).step_limit_m == pytest.approx(
        100.0
    )
    assert Scenario().step_limit_m == 300.0


def test_missions_of_an_accelerating_fleet_hold_every_slot(small_scenario):
    from gcqap_mission.mission import plan_to_missions, validate_mission
    from gcqap_mission.mission.limits import FlightLimits

    sc = small_scenario.with_updates(max_accel_m_s2=3.0, num_waypoints=24)
    p = plan(sc, scheme="qap", seed=0, oracle=False)
    assert all(p.graph.edge_length_m(a, b) <= sc.step_limit_m + 1e-9 for a, b in p.graph.edges())
    limits = FlightLimits.from_scenario(sc)
    assert limits.max_accel_m_s2 == 3.0
    for m in plan_to_missions(p):
        validate_mission(m.mission, limits=limits, origin=sc.origin)


def test_plans_over_a_place_keep_every_leg_out_of_its_zones() -> None:
    """The docs' example place (an irregular area, two no-fly zones): no waypoint in a zone, no
    graph edge and so no flown leg that meets one, and the missions pass the validator."""
    import json
    from pathlib import Path

    from shapely.geometry import LineString, Point, Polygon

    from gcqap_mission.mission.convert import plan_to_missions
    from gcqap_mission.presets import preset_scenario

    place = json.loads((Path(__file__).parents[1] / "docs/examples/zurich-place.json").read_text())
    small = {
        "users": {"count": 40, "seed": 4},
        "learning": {"episodes": 20, "slots_per_episode": 20, "eval_rollouts": 2},
        "mission": {"end_action": "land"},
    }
    for preset in ("letter", "operational"):
        sc = preset_scenario(preset, {**place, **small})
        zones = [Polygon(z.vertices_m) for z in sc.local_zones()]
        assert len(zones) == 2
        p = plan(sc, scheme="qap", seed=1, oracle=False)
        for a, b in p.graph.edges():
            leg = LineString([p.waypoints_m[a], p.waypoints_m[b]])
            assert not any(z.intersects(leg) for z in zones), (preset, a, b)
        for w in p.waypoints_m:
            assert not any(z.contains(Point(w)) for z in zones)
        for t in p.trajectories:
            for a, b in zip(t.waypoint_indices[:-1], t.waypoint_indices[1:], strict=True):
                assert a == b or p.adjacency[a, b]
        assert len(plan_to_missions(p)) == sc.num_uavs  # the validator refuses a leg into a zone
