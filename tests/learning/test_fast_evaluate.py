"""evaluate_paths: the numba slot kernel against evaluate_slots, the same Evaluation floats."""

from __future__ import annotations

import numpy as np
import pytest

from gcqap_mission import RadioParams
from gcqap_mission.learning.evaluate import evaluate_paths
from gcqap_mission.model.radio import path_loss_db


@pytest.mark.parametrize(
    ("seed", "n", "k", "prio", "rollouts", "slots"),
    [
        (0, 3, 100, 0.2, 5, 30),
        (1, 2, 200, 0.3, 3, 17),
        (2, 4, 25, 0.0, 2, 9),
        (3, 1, 30, 1.0, 4, 5),
    ],
)
def test_fast_evaluation_equals_reference(seed, n, k, prio, rollouts, slots):
    rng = np.random.default_rng(seed)
    m = 8
    radio = RadioParams()
    table = path_loss_db(
        rng.uniform(0, 800, (m, 2)), rng.uniform(0, 800, (k, 2)), altitude_m=100.0, params=radio
    )
    is_pr = rng.random(k) < prio
    paths = rng.integers(0, m, (n, slots + 1))
    kw = dict(rollouts=rollouts)
    fast = evaluate_paths(paths, table, is_pr, radio, rng=np.random.default_rng(9), **kw)
    ref = evaluate_paths(
        paths, table, is_pr, radio, rng=np.random.default_rng(9), engine="reference", **kw
    )
    assert repr(fast) == repr(ref)  # nan-aware, bit for bit


@pytest.mark.parametrize("assignment", ["lowest", "random", "coordinated"])
@pytest.mark.parametrize("priority_first", [False, True])
def test_rb_evaluation_equals_reference(assignment, priority_first):
    rng = np.random.default_rng(4)
    radio = RadioParams(
        interference="rb",
        bandwidth_hz=1.8e6,
        block_bandwidth_hz=180e3,
        block_assignment=assignment,
        priority_first=priority_first,
    )
    table = path_loss_db(
        rng.uniform(0, 800, (6, 2)), rng.uniform(0, 800, (40, 2)), altitude_m=100.0, params=radio
    )
    paths = rng.integers(0, 6, (3, 12))
    pr = rng.random(40) < 0.3
    kw = dict(rollouts=3)
    a = evaluate_paths(paths, table, pr, radio, rng=np.random.default_rng(1), **kw)
    b = evaluate_paths(
        paths, table, pr, radio, rng=np.random.default_rng(1), engine="reference", **kw
    )
    assert repr(a) == repr(b)  # 40 users on 10 blocks: cells share blocks, sums of several
