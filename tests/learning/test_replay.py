"""The slot-by-slot replay of a plan: the plan's own evaluation draws, slot by slot."""

from __future__ import annotations

import numpy as np
import pytest

from gcqap_mission import Scenario
from gcqap_mission.learning.evaluate import replay_paths
from gcqap_mission.model.params import RadioParams
from gcqap_mission.model.radio import evaluate_slots
from gcqap_mission.planner import plan, slot_replay


@pytest.mark.parametrize(
    ("interference", "mobility"),
    [("full", None), ("rb", None), ("rb", {"speed_m_s": 8.0})],
    ids=["full", "rb", "rb-moving-users"],
)
def test_replay_averages_to_the_plans_evaluation(
    small_scenario: Scenario, interference: str, mobility: dict[str, float] | None
) -> None:
    sc = small_scenario.with_updates(radio={"interference": interference}, mobility=mobility)
    p = plan(sc, scheme="qap", seed=4, oracle=False)
    r = slot_replay(p)
    slots = sc.learning.slots_per_episode
    k = len(p.is_priority)
    assert r.serving.shape == r.outage.shape == r.serving_share.shape == (slots, k)
    assert r.outage_network.shape == (slots,) and r.rollouts == sc.learning.eval_rollouts
    e = p.evaluation
    assert np.isclose(r.outage_network.mean(), e.outage_network, rtol=1e-12, atol=0)
    assert np.isclose(r.outage_priority.mean(), e.outage_priority, rtol=1e-12, atol=0)
    assert np.isclose(r.outage_non_priority.mean(), e.outage_non_priority, rtol=1e-12, atol=0)
    # per user: the class outages are the means of the users' outage fractions
    assert np.allclose(r.outage.mean(axis=1), r.outage_network, rtol=1e-12)
    assert np.allclose(r.outage[:, p.is_priority].mean(axis=1), r.outage_priority, rtol=1e-12)
    assert set(np.unique(r.serving)) <= set(range(sc.num_uavs))
    assert np.all((r.serving_share >= 1 / sc.num_uavs) & (r.serving_share <= 1))
    assert slot_replay(p).serving.tolist() == r.serving.tolist()  # deterministic


def test_replay_association_by_hand() -> None:
    # two UAVs at waypoints 0 and 1, three users; slot 1 of the paths: UAV 0 at 1, UAV 1 at 0
    table = np.array([[80.0, 120.0, 95.0], [120.0, 80.0, 97.0]])
    paths = np.array([[0, 1], [1, 0]])
    prio = np.array([True, False, False])
    radio = RadioParams()
    rollouts = 50
    r = replay_paths(paths, table, prio, radio, rollouts=rollouts, rng=np.random.default_rng(9))
    # the same draws, slot by slot, straight from the radio model
    rng = np.random.default_rng(9)
    fading = rng.standard_exponential((rollouts, 2, 3))
    pl = np.broadcast_to(table[paths[:, 1]], (rollouts, 2, 3))
    batch = evaluate_slots(pl, fading, prio, radio)
    counts = np.stack([(batch.serving == i).sum(axis=0) for i in range(2)], axis=-1)
    assert r.serving.tolist() == [counts.argmax(axis=-1).tolist()]
    # user 0 is 40 dB closer to the UAV above waypoint 0 (UAV 1 at slot 1): served by it always
    assert r.serving[0, 0] == 1 and r.serving_share[0, 0] == 1.0
    assert r.serving[0, 1] == 0 and r.serving_share[0, 1] == 1.0
    assert np.allclose(r.outage[0], batch.outage.mean(axis=0))
    assert np.isclose(r.outage_priority[0], batch.outage[:, 0].mean())
