"""The long-running kernels release the GIL: other threads (the REST service's event loop, other
plans) keep running while a plan computes. Checked from the kernels' compile flags, which is what
decides it, rather than by timing threads on a shared machine."""

from __future__ import annotations

import pytest

from gcqap_mission.condensation import _fast_facility as facility
from gcqap_mission.learning import _fast_kernels as kernels

LONG_RUNNING = [
    (kernels, "train_episode"),  # a training episode (the letter's learner)
    (kernels, "train_expected"),  # episodes of the expected-reward learner
    (kernels, "oracle_scores"),  # the oracle's indicator scoring
    (kernels, "conditional_scores"),  # the oracle's screening and race
    (kernels, "eval_slots"),  # a plan's evaluation
    (facility, "anneal_loop"),  # GC-QAP's annealing
]


@pytest.mark.parametrize(("module", "name"), LONG_RUNNING)
def test_long_running_kernel_is_compiled_without_the_gil(module, name) -> None:
    dispatcher = getattr(module, name)
    assert dispatcher.targetoptions.get("nogil") is True
    assert dispatcher.targetoptions.get("nopython") is True  # no object-mode fallback holding it


def test_every_kernel_that_loops_over_a_whole_run_is_listed() -> None:
    # a kernel that takes whole batches (tuples, episodes, rollouts) must be in LONG_RUNNING
    listed = {name for _, name in LONG_RUNNING}
    for module in (kernels, facility):
        for name, obj in vars(module).items():
            if hasattr(obj, "targetoptions") and obj.targetoptions.get("nogil"):
                assert name in listed, f"{name} releases the GIL but is not checked here"
