"""GC-QAP annealing with its numba facility kernels.

The annealing loop runs in a numba kernel that calls numpy's own BLAS dot (so its sums are numpy's),
with a Python loop as the fallback where that dot cannot be reached: both must give the same
selection, cost and level count, bit for bit, and the returned cost must be the cost (M13) of the
returned selection, recomputed from the cost matrix.
"""

from __future__ import annotations

import numpy as np
import pytest

from gcqap_mission import GeneratedUsers, Scenario
from gcqap_mission.condensation import _fast_facility as ff
from gcqap_mission.condensation.annealing import (
    AnnealingCondenser,
    cost_matrix,
    local_neighbourhoods,
)
from gcqap_mission.condensation.base import CandidateGrid, CondenseInput

CASES = {
    "weighted-0": ("weighted", 0, 20),
    "geo-1": ("geo", 1, 20),
    "snr-2": ("snr", 2, 20),
    "letter": ("weighted", 7, 33),
}


def _case(key: str, path: str, monkeypatch):  # type: ignore[no-untyped-def]
    if path == "python loop":  # the fallback when numpy's BLAS dot cannot be reached
        monkeypatch.setattr(ff, "numpy_ddot_address", lambda: None)
    cost, seed, budget = CASES[key]
    sc = (
        Scenario()
        if key == "letter"
        else Scenario(users=GeneratedUsers(count=50, seed=seed), grid_spacing_m=50.0)
    )
    xy, pr = sc.user_layout()
    data = CondenseInput(
        grid=CandidateGrid.for_scenario(sc), user_xy_m=xy, is_priority=pr, scenario=sc
    )
    c = AnnealingCondenser(cost=cost).condense(data, budget=budget, rng=np.random.default_rng(seed))
    return c, data, cost


@pytest.mark.parametrize("key", sorted(CASES))
def test_numba_and_python_loops_agree_bit_for_bit(key, monkeypatch):
    fast, _, _ = _case(key, "numba loop", monkeypatch)
    slow, _, _ = _case(key, "python loop", monkeypatch)
    assert fast.grid_indices.tolist() == slow.grid_indices.tolist()
    assert fast.cost.hex() == slow.cost.hex()
    assert fast.iterations == slow.iterations


@pytest.mark.parametrize("key", sorted(CASES))
def test_the_returned_cost_is_the_cost_of_the_returned_selection(key, monkeypatch):
    c, data, cost = _case(key, "numba loop", monkeypatch)
    sel = np.asarray(c.grid_indices)
    assert len(set(sel.tolist())) == sel.size == CASES[key][2]  # M distinct grid points
    d, w = cost_matrix(data, cost, 4.0)
    expected = float(w @ d[:, sel].min(axis=1))
    assert c.cost == pytest.approx(expected, rel=1e-12)
    # the annealing is a search: its set beats the k-means++-style spread of a random M-subset
    rng = np.random.default_rng(99)
    randoms = [
        float(w @ d[:, rng.choice(d.shape[1], sel.size, replace=False)].min(axis=1))
        for _ in range(20)
    ]
    assert c.cost < min(randoms)


@pytest.mark.parametrize("radius", [10.0, 75.0, 140.0, 1e4])
def test_neighbourhoods_csr_equals_local_neighbourhoods(radius):
    rng = np.random.default_rng(int(radius))
    for pts in (CandidateGrid.for_scenario(Scenario()).points_m, rng.uniform(0, 500, (300, 2))):
        ptr, idx = ff.neighbourhoods_csr(pts, radius)
        ref = local_neighbourhoods(pts, radius)
        for v, r in enumerate(ref):
            assert np.array_equal(idx[ptr[v] : ptr[v + 1]], r)


def test_best_two_matches_stable_argsort():
    rng = np.random.default_rng(0)
    d = rng.integers(0, 5, (200, 30)).astype(np.float64)  # many ties
    for m in (1, 2, 7):
        sel = rng.choice(30, m, replace=False).astype(np.int64)
        bp, b, s = np.empty(200, np.int64), np.empty(200), np.empty(200)
        ff.best_two(d, sel, bp, b, s)
        cols = d[:, sel]
        order = np.argsort(cols, axis=1, kind="stable")
        rows = np.arange(200)
        assert np.array_equal(bp, order[:, 0])
        assert np.array_equal(b, cols[rows, order[:, 0]])
        exp_s = cols[rows, order[:, 1]] if m > 1 else np.full(200, np.inf)
        assert np.array_equal(s, exp_s)


def test_numpy_blas_dot_is_found_and_exact():
    addr = ff.numpy_ddot_address()
    if addr is None:
        pytest.skip("numpy here does not bundle scipy-openblas: the Python loop is used")
    rng = np.random.default_rng(3)
    for n in (2, 50, 100, 1600):
        w, x = rng.random(n), rng.random(n) * 1e6
        assert ff.blas_dot(addr, w, x) == float(w @ x)
