"""The oracle's numba scoring against its numpy scoring: the same floats, the same winner."""

from __future__ import annotations

from itertools import combinations

import numpy as np
import pytest

from gcqap_mission import RadioParams
from gcqap_mission.learning.evaluate import _score_tuples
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
    ref = _score_tuples(tuples, table, fading, None, is_pr, radio)
    fast = oracle_scores_fast(tuples, table, fading, is_pr, radio)
    assert np.array_equal(ref, fast)
    assert int(np.argmin(ref)) == int(np.argmin(fast))


def test_fast_oracle_refuses_rb():
    with pytest.raises(ValueError, match="full"):
        oracle_scores_fast(
            np.zeros((1, 1), dtype=np.int64),
            np.zeros((1, 1)),
            np.ones((1, 1, 1)),
            np.zeros(1, dtype=bool),
            RadioParams(interference="rb"),
        )
