"""The oracle's numba scoring against its numpy scoring: the same floats, the same winner."""

from __future__ import annotations

from itertools import combinations

import numpy as np
import pytest

from gcqap_mission import RadioParams
from gcqap_mission.learning.evaluate import indicator_objective_scores
from gcqap_mission.learning.fast import oracle_scores_fast
from gcqap_mission.model.radio import path_loss_db


@pytest.mark.parametrize(
    ("seed", "n", "k", "prio"),
    [(0, 3, 40, 0.2), (1, 2, 150, 0.3), (2, 4, 25, 0.0), (3, 1, 30, 1.0)],
)
def test_fast_oracle_scores_equal_numpy_scores(seed, n, k, prio):
    rng = np.random.default_rng(seed)
    m, s = 9, 16
    radio = RadioParams()
    table = path_loss_db(
        rng.uniform(0, 800, (m, 2)), rng.uniform(0, 800, (k, 2)), altitude_m=100.0, params=radio
    )
    is_pr = rng.random(k) < prio
    fading = rng.standard_exponential((s, m, k))
    tuples = np.array(list(combinations(range(m), n)), dtype=np.int64)
    ref = indicator_objective_scores(tuples, table, fading, None, is_pr, radio)
    fast = oracle_scores_fast(tuples, table, fading, is_pr, radio)
    assert np.array_equal(ref, fast)
    assert int(np.argmin(ref)) == int(np.argmin(fast))


@pytest.mark.parametrize(
    ("seed", "n", "k", "rb_count"),
    [(0, 3, 40, None), (1, 2, 150, None), (2, 4, 25, 3), (3, 3, 60, 2)],
)
def test_fast_oracle_scores_equal_numpy_scores_under_rb(seed, n, k, rb_count):
    rng = np.random.default_rng(seed)
    m, s = 9, 12
    radio = RadioParams(interference="rb", rb_count=rb_count)
    table = path_loss_db(
        rng.uniform(0, 800, (m, 2)), rng.uniform(0, 800, (k, 2)), altitude_m=100.0, params=radio
    )
    is_pr = rng.random(k) < 0.25
    fading = rng.standard_exponential((s, m, k))
    keys = rng.random((s, k))
    tuples = np.array(list(combinations(range(m), n)), dtype=np.int64)
    ref = indicator_objective_scores(tuples, table, fading, keys, is_pr, radio)
    fast = oracle_scores_fast(tuples, table, fading, is_pr, radio, keys)
    assert np.array_equal(ref, fast)


def test_static_oracle_under_rb_matches_the_numpy_scoring():
    """The whole oracle under "rb" (kernel scoring) picks the numpy scoring's winner."""
    from gcqap_mission import Scenario
    from gcqap_mission.learning.evaluate import static_oracle
    from gcqap_mission.planner import condense, training_env

    sc = Scenario(radio=RadioParams(interference="rb"))
    env, _ = training_env(sc, condense(sc, scheme="qap", seed=0), seed=0)
    rng = np.random.default_rng(7)
    res = static_oracle(
        env.graph,
        env.path_loss_table_db,
        env.is_priority,
        sc.radio,
        num_uavs=sc.num_uavs,
        params=sc.oracle,
        slots=10,
        rollouts=2,
        rng=rng,
    )
    rng = np.random.default_rng(7)
    m, k = env.path_loss_table_db.shape
    fading = rng.standard_exponential((sc.oracle.fading_samples, m, k))
    keys = rng.random((sc.oracle.fading_samples, k))
    tuples = np.array(list(combinations(range(m), sc.num_uavs)), dtype=np.int64)
    ref = indicator_objective_scores(
        tuples, env.path_loss_table_db, fading, keys, env.is_priority, sc.radio
    )
    assert res.exhaustive
    assert res.waypoints == tuple(int(v) for v in tuples[int(np.argmin(ref))])


def test_fast_oracle_under_rb_needs_the_keys():
    with pytest.raises(ValueError, match="keys"):
        oracle_scores_fast(
            np.zeros((1, 1), dtype=np.int64),
            np.zeros((1, 1)),
            np.ones((1, 1, 1)),
            np.zeros(1, dtype=bool),
            RadioParams(interference="rb"),
        )
