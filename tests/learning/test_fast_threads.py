"""The scoring kernels spread over threads: the same numbers as on one thread, the thread count
a worker asks for, and no hang in a process forked after the threads ran (the service's planning
workers fork from a warmed server)."""

from __future__ import annotations

import multiprocessing

import numpy as np
import pytest

import gcqap_mission.learning.fast as fast
from gcqap_mission.learning.radio_plan import decide_radio
from gcqap_mission.model.params import RadioParams, RadioPlanParams
from gcqap_mission.planner import plan
from gcqap_mission.presets import preset_scenario

SMALL = {
    "users": {"count": 40, "priority_fraction": 0.2, "seed": 3},
    "num_waypoints": 16,
    "grid_spacing_m": 50.0,
    "learning": {"episodes": 30, "slots_per_episode": 20, "eval_rollouts": 4},
}


def test_map_threads_keeps_the_items_order():
    items = list(range(37))
    assert fast.map_threads(lambda x: x * x, items) == [x * x for x in items]
    assert fast.map_threads(lambda x: x, []) == []


def test_a_worker_asking_for_one_thread_gets_one(monkeypatch):
    monkeypatch.setenv("NUMBA_NUM_THREADS", "1")
    assert fast.kernel_threads() == 1
    monkeypatch.delenv("NUMBA_NUM_THREADS")
    assert 1 <= fast.kernel_threads() <= 4


def _decide(rng_seed: int):
    rng = np.random.default_rng(rng_seed)
    points = rng.uniform(0, 900, (14, 2))
    users = rng.uniform(0, 900, (60, 2))
    radio = RadioParams(
        interference="rb", bandwidth_hz=3.6e6, block_bandwidth_hz=180e3, block_assignment="random"
    )
    return decide_radio(
        points,
        users,
        rng.random(60) < 0.25,
        radio,
        RadioPlanParams(samples=16),
        num_uavs=3,
        altitude_m=100.0,
        corridor_m=(60.0, 140.0),
        rng=np.random.default_rng(rng_seed + 1),
    )


def test_the_radio_step_decides_the_same_on_one_thread_and_on_four(monkeypatch):
    monkeypatch.setattr(fast, "kernel_threads", lambda: 4)
    spread = _decide(1000)
    monkeypatch.setattr(fast, "kernel_threads", lambda: 1)
    alone = _decide(1000)
    assert spread.setting == alone.setting and spread.placement == alone.placement
    assert spread.objective == alone.objective  # bit for bit
    assert spread.settings_scored == alone.settings_scored


def test_a_plan_is_the_same_on_one_thread_and_on_four(monkeypatch):
    from gcqap_mission.plan_file import plans_equal

    scenario = preset_scenario("operational", SMALL)
    monkeypatch.setattr(fast, "kernel_threads", lambda: 4)
    spread = plan(scenario, seed=1001, oracle=True)
    monkeypatch.setattr(fast, "kernel_threads", lambda: 1)
    alone = plan(scenario, seed=1001, oracle=True)
    assert spread.oracle is not None
    assert plans_equal(spread, alone)  # the oracle's result and the radio plan too


def _child(queue) -> None:
    queue.put(fast.map_threads(lambda x: x + 1, [1, 2, 3, 4]))


@pytest.mark.skipif(
    "fork" not in multiprocessing.get_all_start_methods(), reason="no fork on this platform"
)
def test_a_process_forked_after_the_threads_ran_still_spreads_its_work(monkeypatch):
    monkeypatch.setattr(fast, "kernel_threads", lambda: 2)
    assert fast.map_threads(lambda x: x, [1, 2]) == [1, 2]  # the parent's pool runs
    ctx = multiprocessing.get_context("fork")
    queue = ctx.Queue()
    child = ctx.Process(target=_child, args=(queue,))
    child.start()
    try:
        assert queue.get(timeout=120) == [2, 3, 4, 5]  # would wait forever on the parent's pool
    finally:
        child.join(timeout=30)
        if child.is_alive():
            child.kill()
