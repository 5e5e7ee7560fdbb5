"""The fast engine against the reference: same streams in, the same numbers out, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from gcqap_mission import GeneratedUsers, LearningParams, RadioParams, Scenario, plan
from gcqap_mission.condensation import build_graph
from gcqap_mission.learning import WaypointEnv, train_reference
from gcqap_mission.learning._fast_kernels import pairwise_sum
from gcqap_mission.learning.fast import train_fast
from gcqap_mission.learning.trainer import train
from gcqap_mission.planner import plans_equal
from gcqap_mission.rng import spawn_generators, streams


def _env(seed: int, *, radio: RadioParams, reward: str, k: int = 60, n: int = 3, m: int = 12):
    rng = np.random.default_rng(100 + seed)
    pts = rng.uniform(0, 800, (m, 2))
    graph = build_graph(pts, step_limit_m=2000.0)  # connected whatever the draw
    # thin the graph a little so that feasible sets differ in size
    adj = graph.adjacency.copy()
    far = np.hypot(*(pts[:, None, :] - pts[None, :, :]).transpose(2, 0, 1)) > 500.0
    adj[far] = False
    graph = type(graph)(graph.points_m, adj, graph.step_limit_m)
    users = rng.uniform(0, 800, (k, 2))
    prio = rng.random(k) < 0.25
    return WaypointEnv(
        graph,
        users,
        prio,
        num_uavs=n,
        radio=radio,
        altitude_m=100.0,
        slots_per_episode=25,
        reward=reward,
        seed=seed,
    )


def _run(fn, seed, radio, reward, **kw):
    env = _env(seed, radio=radio, reward=reward, **kw)
    params = LearningParams(episodes=30, slots_per_episode=25, reward=reward, epsilon_decay=0.9)
    gens = spawn_generators(streams(seed)["exploration"], env.num_uavs)
    return fn(env, params, exploration=gens), env


@pytest.mark.parametrize("interference", ["full", "rb"])
@pytest.mark.parametrize("reward", ["independent", "team"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_fast_engine_equals_reference_bit_for_bit(interference, reward, seed):
    radio = RadioParams(interference=interference)
    ref, env_a = _run(train_reference, seed, radio, reward)
    fast, env_b = _run(train_fast, seed, radio, reward)
    assert np.array_equal(ref.q_tables, fast.q_tables)
    assert np.array_equal(ref.episode_returns, fast.episode_returns)
    assert ref.steps == fast.steps
    # the env's generator was consumed identically (next draws agree)
    assert env_a._rng.random() == env_b._rng.random()


@pytest.mark.parametrize(
    "radio",
    [
        RadioParams(interference="rb", rb_count=3),  # several users per block
        RadioParams(sinr_threshold_db=-5.0, mu_pr=10.0),
        RadioParams(alpha_ol=0.8, resource_blocks=2, kappa_mixing="db"),
        RadioParams(interference="rb", block_assignment="random", rb_count=40),
        RadioParams(
            interference="rb",
            block_assignment="coordinated",
            rb_count=25,
            priority_first=True,
            noise_figure_db=7.0,
        ),
    ],
)
def test_fast_engine_equals_reference_other_radio_options(radio):
    ref, _ = _run(train_reference, 3, radio, "independent")
    fast, _ = _run(train_fast, 3, radio, "independent")
    assert np.array_equal(ref.q_tables, fast.q_tables)
    assert np.array_equal(ref.episode_returns, fast.episode_returns)


def test_fast_engine_large_user_count_uses_pairwise_halving():
    # K > 128: numpy's pairwise sum splits the interference sum; the kernel must split alike.
    radio = RadioParams()
    ref, _ = _run(train_reference, 4, radio, "independent", k=300, n=4)
    fast, _ = _run(train_fast, 4, radio, "independent", k=300, n=4)
    assert np.array_equal(ref.q_tables, fast.q_tables)
    assert np.array_equal(ref.episode_returns, fast.episode_returns)


def test_dispatch_follows_engine_and_progress_is_reported():
    calls = []
    env = _env(0, radio=RadioParams(), reward="independent")
    params = LearningParams(episodes=4, slots_per_episode=25)
    res = train(
        env,
        params,
        exploration=spawn_generators(streams(0)["exploration"], 3),
        progress=lambda i, n: calls.append((i, n)),
        engine="fast",
    )
    assert calls == [(1, 4), (2, 4), (3, 4), (4, 4)]
    assert res.q_tables.shape == (3, 12, 12) and res.steps == 100
    ref = train(
        _env(0, radio=RadioParams(), reward="independent"),
        params,
        exploration=spawn_generators(streams(0)["exploration"], 3),
        engine="reference",
    )
    assert np.array_equal(ref.q_tables, res.q_tables)


@pytest.mark.parametrize("seed", [0, 5])
def test_whole_plan_identical_across_engines(small_scenario, seed):
    fast = plan(small_scenario, scheme="qap", seed=seed, oracle=False)
    ref = plan(small_scenario, scheme="qap", seed=seed, oracle=False, engine="reference")
    assert np.array_equal(fast.q_tables, ref.q_tables)
    assert np.array_equal(fast.training_returns, ref.training_returns)
    assert [t.waypoint_indices for t in fast.trajectories] == [
        t.waypoint_indices for t in ref.trajectories
    ]
    assert fast.evaluation == ref.evaluation  # outage, rate, reward: same floats
    assert plans_equal(fast, ref)  # everything but the timings is the same
    assert plans_equal(fast, plan(small_scenario, scheme="qap", seed=seed, oracle=False))


def test_team_reward_plan_identical_across_engines():
    sc = Scenario(
        users=GeneratedUsers(count=30, seed=1),
        num_waypoints=12,
        grid_spacing_m=50.0,
        v_max_m_s=30.0,
        learning=LearningParams(episodes=15, slots_per_episode=10, eval_rollouts=2, reward="team"),
    )
    a = plan(sc, scheme="snrp", seed=2, oracle=False)
    b = plan(sc, scheme="snrp", seed=2, oracle=False, engine="reference")
    assert np.array_equal(a.q_tables, b.q_tables)
    assert a.evaluation == b.evaluation


@pytest.mark.parametrize("n", [1, 2, 7, 8, 9, 15, 16, 17, 100, 127, 128, 129, 256, 300, 1000, 4099])
def test_pairwise_sum_is_numpys(n):
    rng = np.random.default_rng(n)
    x = rng.standard_exponential(n) * 10.0 ** rng.uniform(-15, -5, n)
    x[rng.random(n) < 0.3] = 0.0
    assert pairwise_sum(x, 0, n) == x.sum()
    if n > 3:
        assert pairwise_sum(x, 2, n - 3) == x[2 : n - 1].sum()


def test_fast_engine_single_block_rb_agrees_on_these_seeds():
    # With one block per cell numpy's einsum sums the block with CPU-specific SIMD lanes while the
    # kernel sums in user order: an interference sum may differ in its last bit, which would only
    # matter if it flipped an outage decision. On these seeds it flips none (documented caveat).
    radio = RadioParams(interference="rb", rb_count=1)
    for seed in (0, 1):
        ref, _ = _run(train_reference, seed, radio, "independent")
        fast, _ = _run(train_fast, seed, radio, "independent")
        assert np.array_equal(ref.q_tables, fast.q_tables)
        assert np.array_equal(ref.episode_returns, fast.episode_returns)
