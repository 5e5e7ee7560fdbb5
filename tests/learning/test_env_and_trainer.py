from __future__ import annotations

import numpy as np
import pytest

from gcqap_mission import ConfigError, LearningParams, RadioParams
from gcqap_mission.condensation import build_graph
from gcqap_mission.learning import (
    WaypointEnv,
    epsilon_at,
    greedy_rollout,
    start_waypoints,
    train_reference,
)
from gcqap_mission.model.radio import evaluate_uplink


def _env(seed=0, reward="independent", slots=5):
    pts = np.array([[100.0, 100.0], [300.0, 100.0], [500.0, 100.0], [500.0, 300.0]])
    graph = build_graph(pts, step_limit_m=250.0)
    rng = np.random.default_rng(1)
    users = rng.uniform(0, 600, (12, 2))
    prio = np.arange(12) < 3
    return WaypointEnv(
        graph,
        users,
        prio,
        num_uavs=2,
        radio=RadioParams(),
        altitude_m=100.0,
        slots_per_episode=slots,
        reward=reward,
        seed=seed,
    )


def test_parallel_env_contract_and_rewards_match_the_radio_model():
    env = _env()
    obs, infos = env.reset(options={"start": [0, 2]})
    assert env.agents == ["uav_0", "uav_1"] and obs == {"uav_0": 0, "uav_1": 2}
    assert infos["uav_0"]["action_mask"].tolist() == [1, 1, 0, 0]
    res = env.step({"uav_0": 1, "uav_1": 3})
    assert res.observations == {"uav_0": 1, "uav_1": 3}
    # The reward is eq. (M9) of the slot with the episode's first fading draw.
    rep = evaluate_uplink(
        env.graph.points_m[[1, 3]], env.user_xy_m, env.is_priority, fading=env.fading[0]
    )
    assert [res.rewards["uav_0"], res.rewards["uav_1"]] == pytest.approx(rep.reward.tolist())
    assert not any(res.terminations.values()) and not any(res.truncations.values())


def test_team_reward_gives_everyone_the_system_reward():
    env = _env(reward="team")
    env.reset(options={"start": [0, 2]})
    res = env.step({"uav_0": 0, "uav_1": 2})
    assert res.rewards["uav_0"] == res.rewards["uav_1"] == res.infos["uav_0"]["system_reward"]


def test_infeasible_move_is_rejected_and_episode_truncates():
    env = _env(slots=2)
    env.reset(options={"start": [0, 2]})
    with pytest.raises(ConfigError, match="not reachable"):
        env.step({"uav_0": 3, "uav_1": 2})
    env.reset(options={"start": [0, 2]})
    env.step({"uav_0": 0, "uav_1": 2})
    res = env.step({"uav_0": 0, "uav_1": 2})
    assert all(res.truncations.values()) and env.agents == []


def test_reset_seed_reproduces_the_episode():
    a, b = _env(), _env()
    a.reset(seed=5)
    b.reset(seed=5)
    assert np.array_equal(a.fading, b.fading) and np.array_equal(a.positions, b.positions)


def test_epsilon_schedule():
    p = LearningParams()
    assert epsilon_at(0, p) == 1.0
    assert epsilon_at(10, p) == pytest.approx(0.99**10)
    assert epsilon_at(399, p) == 0.05


def test_one_td_update_by_hand():
    # One episode of one slot, epsilon = 1 at episode 0: the move is the explored one, and
    # Q(s, a) = 0.9 * 0 + 0.1 * (r + 0.9 * 0) = 0.1 r.
    env = _env(slots=1)
    params = LearningParams(episodes=1, slots_per_episode=1)
    gens = [np.random.default_rng(10), np.random.default_rng(11)]
    res = train_reference(env, params, exploration=gens)
    # Replay the same draws.
    replay = _env(slots=1)
    obs, _ = replay.reset()
    acts = {}
    for agent, g in zip(
        replay.possible_agents,
        [np.random.default_rng(10), np.random.default_rng(11)],
        strict=True,
    ):
        g.random(1)  # u_explore (always < epsilon = 1)
        u = g.random(1)[0]
        feas = replay.feasible(obs[agent])
        acts[agent] = int(feas[int(u * len(feas))])
    step = replay.step(acts)
    for i, agent in enumerate(replay.possible_agents):
        expected = np.zeros((4, 4))
        expected[obs[agent], acts[agent]] = 0.1 * step.rewards[agent]
        assert np.array_equal(res.q_tables[i], expected)
    assert res.episode_returns[0] == pytest.approx(sum(step.rewards.values()))


def test_greedy_rollout_follows_argmax_with_lowest_index_ties():
    pts = np.array([[0.0, 0.0], [100.0, 0.0], [200.0, 0.0]])
    graph = build_graph(pts, step_limit_m=150.0)
    q = np.zeros((1, 3, 3))
    q[0, 0, 1] = 1.0  # from 0 prefer 1
    # from 1: all zero -> tie -> lowest feasible index (0)
    path = greedy_rollout(q, graph, np.array([0]), 4)
    assert path.tolist() == [[0, 1, 0, 1, 0]]


def test_start_waypoints_are_nearest_and_distinct():
    pts = np.array([[0.0, 0.0], [100.0, 0.0], [200.0, 0.0]])
    graph = build_graph(pts, step_limit_m=150.0)
    assert start_waypoints(graph, np.array([[10.0, 0.0], [5.0, 0.0]])).tolist() == [0, 1]


def test_pettingzoo_parallel_api_test_passes():
    pytest.importorskip("pettingzoo")
    from pettingzoo.test import parallel_api_test

    from gcqap_mission.learning.pettingzoo_env import PettingZooWaypointEnv

    parallel_api_test(PettingZooWaypointEnv(_env(slots=20)), num_cycles=50)
