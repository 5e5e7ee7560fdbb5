"""Shared fixtures: small scenarios that keep the suite fast."""

from __future__ import annotations

import os

import pytest
from hypothesis import settings

from gcqap_mission import GeneratedUsers, LearningParams, Scenario

# Property tests: `make test` draws the same examples on every run, so a run is repeatable and a
# red run is reproducible; `make test-explore` (profile "explore") draws fresh examples each run
# to search for new counterexamples.
settings.register_profile("repeatable", derandomize=True, print_blob=True)
settings.register_profile("explore", derandomize=False, print_blob=True)
settings.load_profile(os.environ.get("GCQAP_HYPOTHESIS_PROFILE", "repeatable"))


@pytest.fixture
def small_scenario() -> Scenario:
    """A scaled-down letter scenario: 40 users, 16 waypoints 400 m apart at most, 30 x 20 slots."""
    return Scenario(
        users=GeneratedUsers(count=40, priority_fraction=0.2, seed=3),
        num_waypoints=16,
        v_max_m_s=20.0,
        grid_spacing_m=50.0,
        learning=LearningParams(episodes=30, slots_per_episode=20, eval_rollouts=4),
    )
