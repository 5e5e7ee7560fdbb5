"""The expected-reward learner and its conditional outage estimator."""

from __future__ import annotations

import numpy as np
import pytest

from gcqap_mission.learning.evaluate import conditional_objective_samples
from gcqap_mission.learning.expected import settle
from gcqap_mission.learning.fast import OracleScorer
from gcqap_mission.model.params import RadioParams
from gcqap_mission.model.radio import conditional_outage_probability, evaluate_slots, path_loss_db
from gcqap_mission.planner import condense, plan, plans_equal, training_env
from gcqap_mission.presets import preset_scenario

SMALL = {
    "users": {"count": 40, "priority_fraction": 0.2, "seed": 3},
    "num_waypoints": 16,
    "v_max_m_s": 20.0,
    "grid_spacing_m": 50.0,
    "learning": {"episodes": 60, "slots_per_episode": 20, "eval_rollouts": 4, "restarts": 2},
}


def _layout(rng: np.random.Generator, n: int = 3, k: int = 30) -> tuple[np.ndarray, np.ndarray]:
    uav = rng.uniform(0, 1000, (n, 2))
    users = rng.uniform(0, 1000, (k, 2))
    return path_loss_db(uav, users, altitude_m=100.0, params=RadioParams()), rng.random(k) < 0.3


@pytest.mark.parametrize("interference", ["full", "rb"])
def test_conditional_outage_has_the_indicators_mean_and_less_spread(interference: str) -> None:
    rng = np.random.default_rng(11)
    pl, _ = _layout(rng)
    radio = RadioParams(interference=interference, p0_dbm=-70.0)
    b = 20_000
    fading = rng.standard_exponential((b, 3, pl.shape[1]))
    keys = rng.random((b, pl.shape[1]))
    batch = np.broadcast_to(pl, (b, *pl.shape))
    p = conditional_outage_probability(batch, fading, radio, rb_keys=keys)
    ind = evaluate_slots(batch, fading, np.zeros(pl.shape[1], bool), radio, rb_keys=keys).outage
    assert ((p >= 0) & (p <= 1)).all()
    # per user: the same expectation (5 standard errors), never more spread than the indicator
    se = ind.std(axis=0) / np.sqrt(b) + 1e-12
    assert (np.abs(p.mean(axis=0) - ind.mean(axis=0)) < 5 * se + 1e-3).all()
    assert (p.std(axis=0) <= ind.std(axis=0) + 1e-3).all()  # Rao-Blackwell, up to sampling
    assert p.std(axis=0).sum() < 0.9 * ind.std(axis=0).sum()


@pytest.mark.parametrize("assignment", ["lowest", "random"])
def test_co_located_uavs_are_scored_as_two_uavs(assignment: str) -> None:
    """Two UAVs on one waypoint fade independently: the conditional scoring of such a placement
    has the mean of its outage indicators, as for any other (with one fading row for both, the
    copy's gain counted as the user's own and the outage came out far too low)."""
    rng = np.random.default_rng(1003)
    m, k = 6, 40
    table = path_loss_db(
        rng.uniform(0, 800, (m, 2)),
        rng.uniform(0, 800, (k, 2)),
        altitude_m=100.0,
        params=RadioParams(),
    )
    is_pr = rng.random(k) < 0.3
    radio = RadioParams(interference="rb", rb_count=40, p0_dbm=-60.0, block_assignment=assignment)
    tuples = np.array([[1, 1, 4], [2, 2, 2]])
    s = 4000
    fading = rng.standard_exponential((s, m, k))
    keys = rng.random((s, k))
    cond = conditional_objective_samples(tuples, table, fading, keys, is_pr, radio)
    for c, tup in enumerate(tuples):
        # the same placement with independent fading per UAV, outage counted
        pl = np.broadcast_to(table[tup], (s, 3, k))
        own = rng.standard_exponential((s, 3, k))
        out = evaluate_slots(pl, own, is_pr, radio, rb_keys=keys)
        per = radio.mu_pr * out.outage_priority + radio.mu_nr * out.outage_non_priority
        se = per.std() / np.sqrt(s)
        assert abs(cond[c].mean() - per.mean()) < 5 * se, (tup, cond[c].mean(), per.mean())
    fast = OracleScorer.build(table, is_pr, radio, 3).samples(tuples, fading, keys)
    np.testing.assert_allclose(fast, cond, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("interference", ["full", "rb"])
def test_kernel_scores_are_the_numpy_specification(interference: str) -> None:
    rng = np.random.default_rng(5)
    m, k, n = 7, 25, 3
    table = path_loss_db(
        rng.uniform(0, 800, (m, 2)),
        rng.uniform(0, 800, (k, 2)),
        altitude_m=90.0,
        params=RadioParams(),
    )
    is_pr = rng.random(k) < 0.25
    radio = RadioParams(interference=interference)
    tuples = np.array([[0, 1, 2], [1, 4, 6], [2, 3, 5], [3, 3, 5]])  # a shared waypoint too
    fading = rng.standard_exponential((9, m, k))
    keys = rng.random((9, k)) if interference == "rb" else None
    scorer = OracleScorer.build(table, is_pr, radio, n)
    fast = scorer.samples(tuples, fading, keys)
    ref = conditional_objective_samples(tuples, table, fading, keys, is_pr, radio)
    np.testing.assert_allclose(fast, ref, rtol=1e-12, atol=1e-12)


class _Rewards:
    """Placement rewards for the settling rule, by sorted placement."""

    def __init__(self, table: dict[tuple[int, ...], float]) -> None:
        self.table = table

    def reward(self, placement: np.ndarray) -> float:
        return self.table[tuple(sorted(int(v) for v in placement))]


def _oscillating() -> np.ndarray:
    # UAV 0 flies 0 -> 2 and then back and forth between 2 and 3; UAV 1 holds 5
    u0 = [0, 1, 2] + [3, 2] * 4
    return np.array([u0, [5] * len(u0)])


def test_settle_holds_the_best_placement_of_a_back_and_forth() -> None:
    paths = _oscillating()
    values = _Rewards({(0, 5): -9.0, (1, 5): -8.0, (2, 5): -1.0, (3, 5): -3.0})
    out = settle(paths, values)  # type: ignore[arg-type]
    assert out[:, :3].tolist() == paths[:, :3].tolist()  # the approach is kept
    assert (out[0, 2:] == 2).all() and (out[1] == 5).all()  # then it holds at the better end


def test_settle_leaves_a_rollout_that_ends_holding() -> None:
    paths = np.array([[0, 1, 2, 2, 2], [5, 5, 5, 5, 5]])
    values = _Rewards({})  # no placement needs scoring
    assert (settle(paths, values) == paths).all()  # type: ignore[arg-type]
    no_repeat = np.array([[0, 1, 2, 3], [5, 5, 5, 5]])
    assert (settle(no_repeat, values) == no_repeat).all()  # type: ignore[arg-type]


def test_operational_plans_are_deterministic_and_their_trajectories_settle() -> None:
    sc = preset_scenario("operational", SMALL)
    a = plan(sc, scheme="qap", seed=2, oracle=False)
    b = plan(sc, scheme="qap", seed=2, oracle=False)
    assert plans_equal(a, b)
    paths = np.array([t.waypoint_indices for t in a.trajectories])
    # the joint greedy rollout ends holding one placement: no back-and-forth at the end
    last_move = max(
        (t for t in range(1, paths.shape[1]) if (paths[:, t] != paths[:, t - 1]).any()),
        default=0,
    )
    assert (paths[:, last_move:] == paths[:, [-1]]).all()
    assert last_move < paths.shape[1] - 1


def test_the_expected_learner_refuses_fleets_it_cannot_key() -> None:
    from gcqap_mission.errors import ConfigError
    from gcqap_mission.learning.expected import PlacementValues

    sc = preset_scenario("operational", SMALL | {"num_uavs": 16, "num_waypoints": 16})
    prep = condense(sc, scheme="kmeans", seed=0)
    env, _ = training_env(sc, prep, seed=0)
    with pytest.raises(ConfigError) as exc:
        PlacementValues(env, np.ones((1, 16, 40)), np.zeros((1, 40)), capacity=10)
    assert exc.value.field == "learning.reward_samples"


def _small_env(num_uavs: int = 3):  # type: ignore[no-untyped-def]
    sc = preset_scenario("operational", SMALL | {"num_uavs": num_uavs})
    prep = condense(sc, scheme="kmeans", seed=0)
    env, _ = training_env(sc, prep, seed=0)
    return sc, env


def test_the_hash_store_holds_what_the_dense_store_holds(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every joint placement of a small graph, visited in a shuffled order with repeats (so that
    placements are refined), filling the hash store to its capacity: the same values, draw for
    draw, as the dense store indexed by the key itself."""
    from itertools import combinations_with_replacement

    from gcqap_mission.learning import expected

    _, env = _small_env()
    m, k = env.graph.size, env.user_xy_m.shape[0]
    rng = np.random.default_rng(8)
    fading = rng.standard_exponential((8, m, k))
    keys = rng.random((8, k))
    placements = [np.array(c) for c in combinations_with_replacement(range(m), 3)]
    visits = [placements[i] for i in rng.integers(0, len(placements), 3 * len(placements))]
    visits += placements  # every placement at least once
    dense = expected.PlacementValues(env, fading, keys, capacity=len(placements))
    monkeypatch.setattr(expected, "_DENSE_LIMIT", 0)
    hashed = expected.PlacementValues(env, fading, keys, capacity=len(placements))
    assert dense.store.dense and not hashed.store.dense
    for pos in visits:
        order = rng.permutation(pos)  # a placement is the same in any order
        assert hashed.reward(order) == dense.reward(pos)
    assert hashed.evaluated == dense.evaluated == len(placements)
    assert hashed.draws_used == dense.draws_used
    assert int(hashed.store.counter[0]) == len(placements)


def test_a_plan_on_the_hash_store_is_the_plan_on_the_dense_store(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from gcqap_mission.learning import expected

    sc = preset_scenario("operational", SMALL)
    dense = plan(sc, scheme="qap", seed=4, oracle=False)
    monkeypatch.setattr(expected, "_DENSE_LIMIT", 0)
    assert plans_equal(plan(sc, scheme="qap", seed=4, oracle=False), dense)


def test_a_plan_records_the_steps_its_learner_trained(tmp_path) -> None:  # type: ignore[no-untyped-def]
    import dataclasses
    import json

    from gcqap_mission.plan_file import Plan

    sc = preset_scenario("operational", SMALL | {"learning": SMALL["learning"] | {"restarts": 3}})
    p = plan(sc, scheme="qap", seed=1, oracle=False)
    run = sc.learning.episodes * sc.learning.slots_per_episode
    assert p.training_steps is not None and p.training_steps % run == 0
    assert run <= p.training_steps <= 3 * run
    p.save(tmp_path / "p.json")
    assert Plan.load(tmp_path / "p.json").training_steps == p.training_steps
    # files written before the steps were recorded load without them, under the same id
    data = json.loads((tmp_path / "p.json").read_text())
    del data["training_steps"]
    old = Plan.from_dict(data)
    assert old.training_steps is None and old.plan_id == p.plan_id
    assert plans_equal(old, p) and dataclasses.replace(p, training_steps=None).plan_id == p.plan_id
    letter_learning = {"episodes": 60, "slots_per_episode": 20, "eval_rollouts": 4}
    letter_sc = preset_scenario("letter", SMALL | {"learning": letter_learning})
    letter = plan(letter_sc, scheme="qap", seed=1, oracle=False)
    assert letter.training_steps == run  # the letter's learner: one run


def test_a_larger_fleet_runs_the_same_uav_runs() -> None:
    """Six restarts counted for one UAV are two for 3 UAVs (the same UAV-runs): the plan of the
    first two runs, the same as two restarts counted for any fleet; without the fleet the same
    scenario trains more than two runs."""
    learning = SMALL["learning"] | {"episodes": 20}
    capped = preset_scenario(
        "operational", SMALL | {"learning": learning | {"restarts": 6, "restarts_fleet": 1}}
    )
    assert capped.learning.runs(3) == 2
    run = capped.learning.episodes * capped.learning.slots_per_episode
    p = plan(capped, scheme="qap", seed=1, oracle=False)
    assert p.training_steps == 2 * run  # both runs ran: none earned the bound
    two = preset_scenario(
        "operational", SMALL | {"learning": learning | {"restarts": 2, "restarts_fleet": None}}
    )
    q = plan(two, scheme="qap", seed=1, oracle=False)  # another scenario: compare what it planned
    assert [t.waypoint_indices for t in q.trajectories] == [
        t.waypoint_indices for t in p.trajectories
    ]
    assert np.array_equal(q.q_tables, p.q_tables) and q.evaluation == p.evaluation
    assert q.training_steps == p.training_steps
    uncapped = preset_scenario(
        "operational", SMALL | {"learning": learning | {"restarts": 6, "restarts_fleet": None}}
    )
    more = plan(uncapped, scheme="qap", seed=1, oracle=False)
    assert more.training_steps is not None and more.training_steps > 2 * run
