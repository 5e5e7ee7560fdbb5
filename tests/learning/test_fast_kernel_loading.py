"""Kernels are loaded before the clocks start, with the real calls' types (one specialisation)."""

from __future__ import annotations

import pytest

from gcqap_mission import RadioParams, plan
from gcqap_mission.condensation import _fast_facility as ff
from gcqap_mission.learning import _fast_kernels as kern


@pytest.mark.parametrize("interference", ["full", "rb"])
def test_warm_up_calls_share_the_real_calls_specialisation(small_scenario, interference):
    sc = small_scenario.with_updates(radio=RadioParams(interference=interference).model_dump())
    p = plan(sc, scheme="qap", seed=0, oracle=False)
    assert p.timings_s["training"] > 0
    # a warm-up with other types would compile (and cache) a second machine-code version
    assert len(kern.train_episode.signatures) == 1, kern.train_episode.signatures
    if ff.load_kernels():
        assert len(ff.anneal_loop.signatures) == 1, ff.anneal_loop.signatures


@pytest.mark.parametrize("interference", ["full", "rb"])
def test_oracle_warm_up_shares_the_real_specialisation(small_scenario, interference):
    sc = small_scenario.with_updates(radio=RadioParams(interference=interference).model_dump())
    p = plan(sc, scheme="kmeans", seed=1, oracle=True)
    assert p.oracle is not None and p.oracle.tuples_scored > 0
    assert len(kern.oracle_scores.signatures) == 1, kern.oracle_scores.signatures
