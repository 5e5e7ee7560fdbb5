"""User mobility (docs/MODEL.md section 7): deterministic per seed, speed respected, inside the area,
given tracks interpolated, static users unchanged, and the evaluation slot by slot."""

from __future__ import annotations

import json

import numpy as np
import pytest

from gcqap_mission import ConfigError, GeneratedUsers, LearningParams, Scenario, User
from gcqap_mission.learning.evaluate import evaluate_paths, slot_path_loss_tables
from gcqap_mission.model.mobility import MobilityParams, random_waypoint_knots
from gcqap_mission.model.radio import path_loss_db
from gcqap_mission.model.scenario import scenario_from_dict

RWP = MobilityParams(speed_m_s=1.5, pause_s=30.0)


def _moving(**mobility: object) -> Scenario:
    return Scenario(
        users=GeneratedUsers(count=30, seed=4), slot_s=25.0, mobility=MobilityParams(**mobility)
    )


def test_static_scenario_json_has_no_mobility_key() -> None:
    # every existing scenario (and so every plan file and sweep hash) keeps its bytes
    assert "mobility" not in Scenario().to_json()
    assert "mobility" not in json.loads(Scenario().to_json())
    moving = _moving(speed_m_s=2.0)
    assert Scenario.from_json(moving.to_json()) == moving


def test_random_waypoint_is_deterministic_per_seed_and_seeded_by_the_users() -> None:
    a = _moving().user_positions(60)
    assert np.array_equal(a, _moving().user_positions(60))
    assert not np.array_equal(a, _moving(seed=9).user_positions(60))
    other_users = Scenario(
        users=GeneratedUsers(count=30, seed=5), slot_s=25.0, mobility=MobilityParams()
    )
    assert not np.array_equal(a[1:], other_users.user_positions(60)[1:])


def test_positions_do_not_depend_on_the_horizon_asked_for() -> None:
    sc = _moving(pause_s=10.0)
    long = sc.user_positions(200)
    assert np.array_equal(sc.user_positions(40), long[:41])
    assert np.array_equal(sc.user_positions(120, first_slot=80), long[80:121])
    assert np.array_equal(sc.user_positions_at(77), long[77])


def test_slot_zero_is_the_layout_and_users_move() -> None:
    sc = _moving()
    pos = sc.user_positions(10)
    static_xy, priority = Scenario(users=GeneratedUsers(count=30, seed=4)).user_layout()
    assert np.array_equal(pos[0], static_xy)
    assert np.array_equal(sc.user_layout()[0], static_xy)
    assert np.array_equal(sc.user_layout()[1], priority)
    assert np.all(np.hypot(*(pos[10] - pos[0]).T) > 0)


@pytest.mark.parametrize("speed", [0.5, 1.5, 6.0])
def test_speed_respected_and_inside_the_area(speed: float) -> None:
    sc = _moving(speed_m_s=speed, pause_s=20.0)
    pos = sc.user_positions(300)
    d = np.diff(pos, axis=0)
    step = np.hypot(d[..., 0], d[..., 1])
    assert step.max() <= speed * sc.slot_s * (1 + 1e-9)
    # without pauses and with legs much longer than a slot, most slots are walked at full speed
    assert np.median(step) > 0.5 * speed * sc.slot_s
    assert pos.min() >= 0 and pos[..., 0].max() <= sc.width_m and pos[..., 1].max() <= sc.height_m


def test_random_waypoint_knots_walk_at_the_speed_and_pause() -> None:
    rngs = [np.random.default_rng(s) for s in range(3)]
    start = np.array([[0.0, 0.0], [500.0, 500.0], [1000.0, 0.0]])
    knots = random_waypoint_knots(
        start, width_m=1000, height_m=1000, speed_m_s=2.0, pause_s=5.0, until_s=2000.0, rngs=rngs
    )
    for t, xy in zip(knots.t_s, knots.xy_m, strict=True):
        assert t[0] == 0 and t[-1] >= 2000.0
        legs = np.hypot(*np.diff(xy, axis=0).T)
        dt = np.diff(t)
        walking = legs > 0
        assert np.allclose(legs[walking] / dt[walking], 2.0)
        assert np.allclose(dt[~walking], 5.0)  # every stay is a pause


def test_given_tracks_are_interpolated_and_held() -> None:
    users = (User(x_m=0, y_m=0, priority=True), User(x_m=10, y_m=10))
    tracks = (((0.0, 0.0, 0.0), (100.0, 100.0, 0.0)), ((50.0, 10.0, 10.0),))
    sc = Scenario(users=users, slot_s=25.0, mobility=MobilityParams(model="tracks", tracks=tracks))
    pos = sc.user_positions(6)
    assert np.allclose(pos[:, 0, 0], [0, 25, 50, 75, 100, 100, 100])
    assert np.allclose(pos[:, 0, 1], 0)
    assert np.allclose(pos[:, 1], [10, 10])  # one knot: held before and after
    assert sc.user_layout()[1].tolist() == [True, False]


def test_given_slot_positions_are_held_after_the_last() -> None:
    users = (User(x_m=0, y_m=0),)
    rows = (((1.0, 2.0), (3.0, 4.0)),)
    sc = Scenario(
        users=users,
        mobility=MobilityParams(model="tracks", slot_positions_m=rows, start_slot=1),
    )
    assert np.allclose(sc.user_positions(2)[:, 0], [[3, 4], [3, 4], [3, 4]])
    assert np.allclose(sc.user_layout()[0], [[3, 4]])


@pytest.mark.parametrize(
    ("mobility", "field", "words"),
    [
        ({"speed_m_s": 0}, "mobility.speed_m_s", "greater than 0"),
        ({"model": "tracks"}, "mobility", "exactly one"),
        ({"model": "tracks", "tracks": [[[0, 5, 5]]]}, "mobility", "1 tracks for 2 users"),
        ({"tracks": [[[0, 5, 5]], [[0, 5, 5]]]}, "mobility", "belong to model"),
        ({"model": "tracks", "tracks": [[[5, 5, 5], [5, 6, 6]], []]}, "mobility", "ascending"),
        (
            {"model": "tracks", "slot_positions_m": [[[5, 5]], [[5, 2000]]]},
            "mobility",
            "leaves the area",
        ),
        ({"pause_s": -1}, "mobility.pause_s", "greater than or equal"),
    ],
)
def test_bad_mobility_names_the_field(mobility: dict, field: str, words: str) -> None:
    users = [{"x_m": 1, "y_m": 1}, {"x_m": 2, "y_m": 2}]
    with pytest.raises(ConfigError, match=words) as info:
        scenario_from_dict({"users": users, "mobility": mobility})
    # a check across fields (count, area) names the block in its message
    assert info.value.field == field or (
        info.value.field is None and str(info.value).startswith(field)
    )


def test_evaluation_with_users_that_do_not_move_equals_the_static_evaluation() -> None:
    sc = Scenario(
        users=GeneratedUsers(count=25, seed=2),
        learning=LearningParams(slots_per_episode=12, eval_rollouts=3),
    )
    xy, pr = sc.user_layout()
    points = np.array([[100.0, 100.0], [500.0, 500.0], [900.0, 300.0], [300.0, 800.0]])
    rng = np.random.default_rng(0)
    paths = rng.integers(0, 4, size=(2, 13))
    table = path_loss_db(points, xy, altitude_m=sc.altitude_m, params=sc.radio)
    # the same users at every slot, as given tracks of one knot each
    held = Scenario(
        users=sc.users,
        mobility=MobilityParams(model="tracks", tracks=tuple(((0.0, x, y),) for x, y in xy)),
    )
    slot_tables = slot_path_loss_tables(
        points, held.user_positions(12), altitude_m=sc.altitude_m, radio=sc.radio
    )
    for radio in (sc.radio, sc.radio.model_copy(update={"interference": "rb"})):
        kwargs = {"rollouts": 3, "engine": "reference"}
        static = evaluate_paths(paths, table, pr, radio, rng=np.random.default_rng(5), **kwargs)
        moving = evaluate_paths(
            paths, slot_tables, pr, radio, rng=np.random.default_rng(5), **kwargs
        )
        assert static == moving


def test_moving_users_change_the_evaluation_slot_by_slot() -> None:
    sc = _moving(speed_m_s=5.0)
    xy, pr = sc.user_layout()
    points = np.array([[200.0, 200.0], [800.0, 800.0]])
    paths = np.zeros((1, 21), dtype=np.int64)
    pos = sc.user_positions(20)
    tables = slot_path_loss_tables(points, pos, altitude_m=sc.altitude_m, radio=sc.radio)
    for t in (0, 7, 20):
        expected = path_loss_db(points, pos[t], altitude_m=sc.altitude_m, params=sc.radio)
        assert np.array_equal(tables[t], expected)
    kwargs = {"rollouts": 2, "engine": "reference"}
    moving = evaluate_paths(paths, tables, pr, sc.radio, rng=np.random.default_rng(1), **kwargs)
    static = evaluate_paths(paths, tables[0], pr, sc.radio, rng=np.random.default_rng(1), **kwargs)
    assert moving != static
    with pytest.raises(ValueError, match="slot tables"):
        evaluate_paths(paths, tables[:5], pr, sc.radio, rng=np.random.default_rng(1), **kwargs)


def test_plan_with_moving_users_is_made_for_slot_0_and_evaluated_slot_by_slot(
    small_scenario: Scenario,
) -> None:
    from gcqap_mission.planner import plan

    small = small_scenario.with_updates(oracle={"race_candidates": 4, "race_samples": 64})
    static = plan(small, seed=1)
    moving = plan(small.with_updates(mobility={"speed_m_s": 3.0}), seed=1)
    # the same users at slot 0: the same training, trajectories and oracle placement ...
    assert np.array_equal(static.q_tables, moving.q_tables)
    assert [t.waypoint_indices for t in static.trajectories] == [
        t.waypoint_indices for t in moving.trajectories
    ]
    assert static.oracle is not None and moving.oracle is not None
    assert static.oracle.waypoints == moving.oracle.waypoints
    # ... measured where the users are at each slot
    assert moving.evaluation != static.evaluation
    assert moving.oracle.evaluation != static.oracle.evaluation
