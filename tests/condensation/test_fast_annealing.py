"""GC-QAP annealing with its numba facility kernels: the same selections and costs as before.

GOLDEN holds (sorted grid indices, cost as float.hex, levels) produced by the plain numpy
implementation (argsort best/second, where/minimum trial, per-point hypot neighbourhoods) before the
kernels replaced it, on this repository's commit a6be0af.
"""

from __future__ import annotations

import numpy as np
import pytest

from gcqap_mission import GeneratedUsers, Scenario
from gcqap_mission.condensation import _fast_facility as ff
from gcqap_mission.condensation.annealing import AnnealingCondenser, local_neighbourhoods
from gcqap_mission.condensation.base import CandidateGrid, CondenseInput

GOLDEN = {
    "weighted-0": [
        [
            17,
            24,
            40,
            67,
            95,
            131,
            153,
            165,
            178,
            215,
            245,
            273,
            282,
            309,
            320,
            357,
            368,
            372,
            383,
            399,
        ],
        "0x1.6876ac2db244bp+17",
        225,
    ],
    "weighted-1": [
        [
            5,
            10,
            23,
            56,
            73,
            105,
            112,
            115,
            165,
            181,
            196,
            243,
            299,
            306,
            312,
            323,
            352,
            356,
            383,
            389,
        ],
        "0x1.90d71873d693bp+17",
        225,
    ],
    "weighted-2": [
        [
            6,
            10,
            22,
            51,
            67,
            77,
            104,
            141,
            147,
            173,
            179,
            217,
            226,
            234,
            249,
            312,
            318,
            320,
            365,
            388,
        ],
        "0x1.077431163faeep+18",
        225,
    ],
    "geo-0": [
        [
            28,
            33,
            42,
            58,
            86,
            111,
            116,
            141,
            165,
            178,
            189,
            194,
            242,
            267,
            272,
            277,
            342,
            352,
            367,
            377,
        ],
        "0x1.9fa6400000000p+21",
        185,
    ],
    "geo-1": [
        [
            32,
            42,
            47,
            57,
            102,
            132,
            147,
            157,
            202,
            210,
            215,
            246,
            258,
            281,
            293,
            309,
            346,
            357,
            362,
            372,
        ],
        "0x1.a1c9200000000p+21",
        195,
    ],
    "geo-2": [
        [
            22,
            36,
            46,
            51,
            98,
            122,
            133,
            149,
            165,
            177,
            221,
            233,
            249,
            265,
            277,
            321,
            333,
            349,
            365,
            377,
        ],
        "0x1.a39de00000000p+21",
        207,
    ],
    "snr-0": [
        [
            17,
            40,
            46,
            95,
            131,
            165,
            178,
            194,
            217,
            245,
            273,
            282,
            288,
            309,
            321,
            356,
            368,
            372,
            383,
            399,
        ],
        "0x1.917e2e6e19c12p+12",
        225,
    ],
    "snr-1": [
        [
            5,
            11,
            23,
            29,
            76,
            93,
            104,
            127,
            162,
            165,
            196,
            200,
            243,
            306,
            312,
            323,
            352,
            356,
            383,
            390,
        ],
        "0x1.91ba4c79b87b1p+12",
        225,
    ],
    "snr-2": [
        [
            6,
            10,
            22,
            51,
            67,
            78,
            100,
            104,
            147,
            161,
            173,
            179,
            217,
            230,
            234,
            268,
            312,
            318,
            320,
            366,
        ],
        "0x1.929f39be24bb9p+12",
        225,
    ],
    "letter-weighted-7": [
        [
            64,
            74,
            81,
            157,
            250,
            255,
            378,
            394,
            430,
            502,
            522,
            626,
            637,
            653,
            889,
            912,
            919,
            942,
            1027,
            1044,
            1091,
            1161,
            1222,
            1275,
            1296,
            1321,
            1370,
            1472,
            1495,
            1499,
            1526,
            1546,
            1558,
        ],
        "0x1.3f8398f87e61ap+18",
        225,
    ],
}


def _case(sc, cost, seed, budget):
    xy, pr = sc.user_layout()
    data = CondenseInput(
        grid=CandidateGrid.for_scenario(sc), user_xy_m=xy, is_priority=pr, scenario=sc
    )
    c = AnnealingCondenser(cost=cost).condense(data, budget=budget, rng=np.random.default_rng(seed))
    return [c.grid_indices.tolist(), c.cost.hex(), c.iterations]


@pytest.mark.parametrize("path", ["numba loop", "python loop"])
@pytest.mark.parametrize("key", sorted(GOLDEN))
def test_annealing_reproduces_the_numpy_implementation(key, path, monkeypatch):
    if path == "python loop":  # the fallback when numpy's BLAS dot cannot be reached
        monkeypatch.setattr(ff, "numpy_ddot_address", lambda: None)
    if key.startswith("letter"):
        got = _case(Scenario(), "weighted", 7, 33)
    else:
        cost, seed = key.split("-")
        sc = Scenario(users=GeneratedUsers(count=50, seed=int(seed)), grid_spacing_m=50.0)
        got = _case(sc, cost, int(seed), 20)
    assert got == GOLDEN[key]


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
