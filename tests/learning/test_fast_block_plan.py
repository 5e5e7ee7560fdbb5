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


@pytest.mark.parametrize("radio", VARIANTS)
@pytest.mark.parametrize("n_uav", [3, 8])
def test_the_objectives_interference_is_the_slots_bit_for_bit(radio, n_uav):
    """The conditional objective's interference (per user at its serving UAV; from 7 UAVs on
    under coordinated blocks summed over the user's block-mates) is what slot() forms from its
    per-block sums, the same floats, and its strongest other gain is the numpy maximum."""
    from gcqap_mission.learning import _fast_kernels as kern
    from gcqap_mission.learning.fast import SlotTables, block_keys, block_orders

    rng, table, is_pr = _case(13, k=60, m=10)
    m, k = table.shape
    tables = SlotTables.build(table, is_pr, radio, n_uav)
    work = tables.scratch(n_uav)
    fading = rng.standard_exponential((6, m, k))
    raw_keys = rng.random((6, k))
    orders, keys = block_orders(raw_keys, k, True), block_keys(raw_keys, k, True)
    rows = np.empty(n_uav, dtype=np.int64)
    other = np.empty(k)
    placements = [rng.choice(m, n_uav, replace=False) for _ in range(4)]
    placements.append(np.array([1, 1] + list(range(3, n_uav + 1))))  # two UAVs on one waypoint
    for pos in placements:
        pos = np.ascontiguousarray(pos, dtype=np.int64)
        kern.fading_rows_into(pos, m, rows)
        for s in range(fading.shape[0]):
            kern.slot_interference(pos, fading[s], rows, tables, orders[s], keys[s], work)
            sv = work.serving.copy()
            own = work.rx[sv, np.arange(k)]
            expected = np.maximum(work.per_block[sv, work.block] - own, 0.0)
            blocks, gain = work.block.copy(), work.gain.copy()
            kern.serving_interference(pos, fading[s], rows, tables, orders[s], keys[s], work, other)
            assert np.array_equal(work.serving, sv) and np.array_equal(work.block, blocks)
            assert np.array_equal(work.sinr, expected)
            others = np.where(np.arange(n_uav)[:, None] == sv[None, :], -np.inf, gain)
            assert np.array_equal(other, others.max(axis=0))


def test_conditional_samples_of_a_large_fleet_equal_the_numpy_specification():
    radio = RadioParams(interference="rb", block_assignment="coordinated", rb_count=50)
    rng, table, is_pr = _case(14, k=60, m=12)
    m, k = table.shape
    fading = rng.standard_exponential((5, m, k))
    keys = rng.random((5, k))
    tuples = np.array([rng.choice(m, 9, replace=False) for _ in range(3)] + [[0] * 2 + [2] * 7])
    fast = OracleScorer.build(table, is_pr, radio, 9).samples(tuples, fading, keys)
    ref = conditional_objective_samples(tuples, table, fading, keys, is_pr, radio)
    np.testing.assert_allclose(fast, ref, rtol=1e-12, atol=1e-12)
