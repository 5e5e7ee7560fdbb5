"""The kernels' block plan and per-block noise against the numpy reference, bit for bit."""

from __future__ import annotations

from itertools import combinations

import numpy as np
import pytest

from gcqap_mission import RadioParams
from gcqap_mission.learning.evaluate import (
    conditional_objective_samples,
    indicator_objective_scores,
)
from gcqap_mission.learning.fast import OracleScorer, oracle_scores_fast
from gcqap_mission.model.radio import path_loss_db

VARIANTS = [
    RadioParams(interference="rb", block_assignment="random"),
    RadioParams(interference="rb", block_assignment="random", rb_count=4, priority_first=True),
    RadioParams(interference="rb", block_assignment="coordinated", rb_count=30),
    RadioParams(interference="rb", block_assignment="coordinated", rb_count=7, priority_first=True),
    RadioParams(interference="rb", block_assignment="lowest", priority_first=True, rb_count=5),
    RadioParams(
        interference="rb",
        bandwidth_hz=18e6,
        block_bandwidth_hz=180e3,
        noise_figure_db=7.0,
        block_assignment="random",
        p0_dbm=-95.0,
        alpha_ol=0.7,
    ),
]


def _case(seed: int, k: int = 40, m: int = 8):
    rng = np.random.default_rng(seed)
    table = path_loss_db(
        rng.uniform(0, 800, (m, 2)),
        rng.uniform(0, 800, (k, 2)),
        altitude_m=100.0,
        params=RadioParams(),
    )
    return rng, table, rng.random(k) < 0.3


@pytest.mark.parametrize("radio", VARIANTS)
def test_oracle_scores_equal_the_numpy_scoring(radio):
    rng, table, is_pr = _case(11)
    m, k = table.shape
    fading = rng.standard_exponential((10, m, k))
    keys = rng.random((10, k))
    tuples = np.array(list(combinations(range(m), 3)), dtype=np.int64)
    ref = indicator_objective_scores(tuples, table, fading, keys, is_pr, radio)
    fast = oracle_scores_fast(tuples, table, fading, is_pr, radio, keys)
    assert np.array_equal(ref, fast)


@pytest.mark.parametrize("radio", VARIANTS)
def test_conditional_samples_equal_the_numpy_specification(radio):
    rng, table, is_pr = _case(12)
    m, k = table.shape
    fading = rng.standard_exponential((9, m, k))
    keys = rng.random((9, k))
    tuples = np.array([[0, 1, 2], [1, 4, 6], [2, 3, 5], [3, 3, 5]])
    fast = OracleScorer.build(table, is_pr, radio, 3).samples(tuples, fading, keys)
    ref = conditional_objective_samples(tuples, table, fading, keys, is_pr, radio)
    np.testing.assert_allclose(fast, ref, rtol=1e-12, atol=1e-12)


def test_coordinated_blocks_remove_the_interference_the_random_plan_leaves():
    rng, table, is_pr = _case(13, k=60)
    m, k = table.shape
    fading = rng.standard_exponential((64, m, k))
    keys = rng.random((64, k))
    tuples = np.array([[0, 3, 6]])
    base = {"interference": "rb", "rb_count": 60, "p0_dbm": -60.0}
    scores = {
        a: float(
            indicator_objective_scores(
                tuples, table, fading, keys, is_pr, RadioParams(**base, block_assignment=a)
            )[0]
        )
        for a in ("lowest", "random", "coordinated")
    }
    assert scores["coordinated"] <= scores["random"] < scores["lowest"]
