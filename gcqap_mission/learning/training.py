"""What both training engines share: the result record, the progress callback, the epsilon schedule.

A leaf of the learning package: the reference trainer (:mod:`~gcqap_mission.learning.trainer`), the
fast engine (:mod:`~gcqap_mission.learning.fast`) and the expected-reward learner
(:mod:`~gcqap_mission.learning.expected`) import it; it imports none of them.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np

from gcqap_mission._typing import FloatArray
from gcqap_mission.errors import ConfigError
from gcqap_mission.model.scenario import LearningParams

Progress = Callable[[int, int], None]

# How a computation runs (never what it computes): "fast", the numba kernels, or "reference", the
# plain numpy specification they reproduce (same random streams; the same floats wherever the
# kernels' docs say so). A keyword of train, evaluate_paths, static_oracle and plan.
Engine = Literal["fast", "reference"]
ENGINES: tuple[Engine, ...] = ("fast", "reference")


@dataclass(frozen=True, slots=True)
class TrainingResult:
    q_tables: FloatArray  # (N, M, M)
    episode_returns: FloatArray  # (E,) system reward summed over the episode's slots
    wall_time_s: float
    steps: int


def epsilon_at(episode: int, params: LearningParams, start: float = 1.0) -> float:
    """(M14) ``max(eps_min, start * decay^episode)``; ``start`` < 1 for a warm start (re-planning
    from Q-tables that already know the graph), 1 otherwise (the same floats as without it)."""
    return max(params.epsilon_min, start * params.epsilon_decay**episode)


def initial_tables(initial_q: FloatArray | None, shape: tuple[int, int, int]) -> FloatArray:
    """Q-tables a run starts from: zeros (eq. (M15)), or a copy of ``initial_q`` (a warm start)."""
    if initial_q is None:
        return np.zeros(shape)
    if initial_q.shape != shape:
        raise ConfigError(
            f"warm-start Q-tables have shape {initial_q.shape}, the graph needs {shape}",
            field="initial_q",
        )
    return np.array(initial_q, dtype=np.float64)


__all__ = ["ENGINES", "Engine", "Progress", "TrainingResult", "epsilon_at", "initial_tables"]
