"""The oracle is the best placement to within its stated error; the learner reaches it."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from gcqap_mission.learning.evaluate import static_oracle
from gcqap_mission.learning.fast import OracleScorer
from gcqap_mission.planner import condense, plan, training_env
from gcqap_mission.presets import preset_scenario


def _world(seed: int):  # type: ignore[no-untyped-def]
    sc = preset_scenario("operational", {"users": {"seed": seed}})
    prep = condense(sc, scheme="qap", seed=seed)
    env, _ = training_env(sc, prep, seed=seed)
    return sc, prep, env


def _coordinate_descent(scorer, m, n, fading, keys, rng, restarts):  # type: ignore[no-untyped-def]
    """An independent search: outage indicators, its own draws, random restarts."""
    best, best_score = None, np.inf
    for _ in range(restarts):
        cur = list(rng.choice(m, n, replace=False))
        score = float(scorer.score(np.array([sorted(cur)]), fading, keys)[0])
        improved = True
        while improved:
            improved = False
            for i in range(n):
                cands = [c for c in range(m) if c not in cur]
                trial = np.array([sorted(cur[:i] + [c] + cur[i + 1 :]) for c in cands])
                sc = scorer.score(trial, fading, keys)
                j = int(np.argmin(sc))
                if sc[j] < score - 1e-12:
                    cur, score, improved = list(trial[j]), float(sc[j]), True
        if score < best_score:
            best, best_score = tuple(sorted(int(v) for v in cur)), score
    return best


@pytest.mark.parametrize("seed", [400, 401])
def test_oracle_placement_is_best_within_its_error_against_an_independent_search(
    seed: int,
) -> None:
    sc, prep, env = _world(seed)
    table, is_pr, radio = env.path_loss_table_db, env.is_priority, sc.radio
    orc = static_oracle(
        prep.graph,
        table,
        is_pr,
        radio,
        num_uavs=3,
        params=sc.oracle,
        slots=10,
        rollouts=2,
        rng=np.random.default_rng(seed),
    )
    assert orc.exhaustive and orc.candidates_raced == sc.oracle.race_candidates
    assert 0 < orc.objective_se < 0.05 * orc.objective
    assert orc.runner_up_gap >= 0
    m, k = table.shape
    scorer = OracleScorer.build(table, is_pr, radio, 3)
    rng = np.random.default_rng(10_000 + seed)
    found = _coordinate_descent(
        scorer, m, 3, rng.standard_exponential((256, m, k)), rng.random((256, k)), rng, 6
    )
    # both placements judged on 2,048 further draws, paired, by counting outages
    judge_f, judge_k = rng.standard_exponential((2048, m, k)), rng.random((2048, k))
    per = np.stack(
        [
            scorer.score(np.array([t]), judge_f[i : i + 1], judge_k[i : i + 1])
            for t in (orc.waypoints, found)
            for i in range(0, 2048)
        ]
    ).reshape(2, 2048)
    diff = per[0] - per[1]  # oracle minus the independent search: <= 0 up to noise
    assert diff.mean() <= 3 * diff.std(ddof=1) / np.sqrt(diff.size)
    # and the race's own estimate of the winner agrees with counting outages on fresh draws
    assert abs(per[0].mean() - orc.objective) < 4 * per[0].std(ddof=1) / np.sqrt(2048) + 0.1


def test_exhaustive_screening_scores_every_tuple() -> None:
    sc, prep, env = _world(402)
    orc = static_oracle(
        prep.graph,
        env.path_loss_table_db,
        env.is_priority,
        sc.radio,
        num_uavs=3,
        params=sc.oracle.model_copy(update={"race_candidates": 4, "race_samples": 64}),
        slots=5,
        rollouts=1,
        rng=np.random.default_rng(0),
    )
    assert orc.tuples_scored == len(list(itertools.combinations(range(prep.graph.size), 3)))
    assert orc.candidates_raced == 4


@pytest.mark.parametrize("seeds", [(600, 601, 602)])
def test_operational_learner_comes_within_the_target_of_the_oracle(seeds: tuple[int, ...]) -> None:
    learned, oracle = [], []
    for seed in seeds:
        p = plan(preset_scenario("operational", {"users": {"seed": seed}}), scheme="qap", seed=seed)
        assert p.oracle is not None
        learned.append((p.evaluation.outage_network, p.evaluation.outage_priority))
        oracle.append((p.oracle.evaluation.outage_network, p.oracle.evaluation.outage_priority))
    lr, orc = np.array(learned), np.array(oracle)
    assert (lr.mean(axis=0) <= 1.05 * orc.mean(axis=0)).all(), (lr, orc)
    assert (lr <= 1.15 * orc).all(), (lr, orc)


def test_reference_oracle_picks_the_same_placement_as_the_kernel(small_scenario) -> None:
    sc = preset_scenario("operational", small_scenario.model_dump(exclude={"preset", "radio"}))
    prep = condense(sc, scheme="kmeans", seed=1)
    env, _ = training_env(sc, prep, seed=1)
    args = (prep.graph, env.path_loss_table_db, env.is_priority, sc.radio)
    kw = {"num_uavs": 3, "params": sc.oracle, "slots": 5, "rollouts": 2}
    fast = static_oracle(*args, **kw, rng=np.random.default_rng(3), engine="fast")
    ref = static_oracle(*args, **kw, rng=np.random.default_rng(3), engine="reference")
    assert fast.waypoints == ref.waypoints
    assert fast.objective == pytest.approx(ref.objective, rel=1e-12)
    assert fast.evaluation == ref.evaluation


def test_old_plan_files_with_an_engine_field_still_load(small_scenario) -> None:
    from gcqap_mission.planner import Plan

    p = plan(small_scenario, scheme="kmeans", seed=0, oracle=False)
    data = p.to_dict()
    data["scenario"]["learning"]["engine"] = "reference"
    assert Plan.from_dict(data).scenario == p.scenario
