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


def test_rb_evaluation_uses_the_reference_path(monkeypatch):
    import gcqap_mission.learning.fast as fast

    def no_kernel(*args, **kwargs):
        raise AssertionError("the full-reuse kernel ran under rb")

    monkeypatch.setattr(fast, "eval_slots_fast", no_kernel)
    rng = np.random.default_rng(0)
    radio = RadioParams(interference="rb")
    table = path_loss_db(
        rng.uniform(0, 800, (5, 2)), rng.uniform(0, 800, (20, 2)), altitude_m=100.0, params=radio
    )
    paths = rng.integers(0, 5, (2, 6))
    pr = np.zeros(20, dtype=bool)
    a = evaluate_paths(paths, table, pr, radio, rollouts=2, rng=np.random.default_rng(1))
    b = evaluate_paths(
        paths, table, pr, radio, rollouts=2, rng=np.random.default_rng(1), engine="reference"
    )
    assert repr(a) == repr(b)
