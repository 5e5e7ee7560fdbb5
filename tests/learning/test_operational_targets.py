"""The operational learner's targets over 20 seeds (slow: ~2 minutes with 2 workers)."""

from __future__ import annotations

import numpy as np
import pytest

from gcqap_mission.cli.compare import run_compare
from gcqap_mission.presets import preset_scenario


@pytest.mark.slow
def test_twenty_seeds_within_five_percent_of_the_oracle_none_beyond_fifteen() -> None:
    results = run_compare(preset_scenario("operational"), seeds=20, jobs=2)
    for scheme, r in results.items():
        for cls in ("outage_network", "outage_priority"):
            learned, oracle = np.array(r[cls]), np.array(r[f"oracle_{cls}"])
            assert learned.mean() <= 1.05 * oracle.mean(), (scheme, cls)
            assert (learned <= 1.15 * oracle).all(), (scheme, cls, learned / oracle)
