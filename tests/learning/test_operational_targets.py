"""The operational preset's targets over seeds 0-19 (slow: GC-QAP plans with their joint oracle).

Run with ``make test-slow`` (or ``pytest -m slow tests/learning/test_operational_targets.py``).
The planner's settings were developed on seeds from 1000 upward; these seeds judge them.
"""

from __future__ import annotations

import numpy as np
import pytest

from gcqap_mission.presets import preset_scenario
from gcqap_mission.sweep import LocalBackend, run_cells, scenario_cells

SEEDS = range(20)
# a relative target on an outage near 0 needs an absolute floor: 0.002 is 0.2 % of the users
FLOOR = 0.002


def _rows(overrides: dict) -> dict[str, np.ndarray]:
    cells = scenario_cells(
        preset_scenario("operational", overrides), schemes=["qap"], seeds=SEEDS, oracle=True
    )
    with LocalBackend(jobs=2) as backend:
        outcome = run_cells(cells, backend=backend)
    outcome.raise_for_errors()
    rows = outcome.rows.sort_values("seed", kind="stable")
    cols = ("outage_network", "outage_priority", "oracle_outage_network", "oracle_outage_priority")
    return {c: rows[c].to_numpy(dtype=float) for c in cols}


@pytest.mark.slow
def test_operational_meets_the_outage_targets_and_stays_near_its_joint_oracle() -> None:
    r = _rows({})
    assert r["outage_priority"].mean() <= 0.06
    assert r["outage_network"].mean() <= 0.12
    for cls in ("outage_network", "outage_priority"):
        learned, oracle = r[cls], r[f"oracle_{cls}"]
        assert learned.mean() <= 1.03 * oracle.mean() + FLOOR, cls
        assert (learned <= 1.10 * oracle + FLOOR).all(), (cls, learned, oracle)
