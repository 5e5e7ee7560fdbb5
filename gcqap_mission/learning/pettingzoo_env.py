"""A real PettingZoo ``ParallelEnv`` over :class:`WaypointEnv` (needs the ``pettingzoo`` extra).

Observations follow PettingZoo's masked-action convention: ``{"observation": waypoint,
"action_mask": int8[M]}``, so ``action_space(agent).sample(mask=...)`` only draws feasible moves
and other learners can be tried on exactly the MDP that GC-QAP's Q-learning sees.
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from gcqap_mission.learning.env import WaypointEnv


class PettingZooWaypointEnv(ParallelEnv):
    """PettingZoo view of a :class:`WaypointEnv`."""

    metadata = {"name": "gcqap_waypoints_v0", "render_modes": []}

    def __init__(self, env: WaypointEnv) -> None:
        self.env = env
        self.possible_agents = list(env.possible_agents)
        self.agents: list[str] = []
        m = env.graph.size
        self._obs_space = spaces.Dict(
            {
                "observation": spaces.Discrete(m),
                "action_mask": spaces.Box(0, 1, (m,), dtype=np.int8),
            }
        )
        self._act_space = spaces.Discrete(m)
        self.render_mode = None

    @functools.cache  # noqa: B019 - the same space object per agent, as the API asks
    def observation_space(self, agent: str) -> spaces.Space:
        return self._obs_space

    @functools.cache  # noqa: B019
    def action_space(self, agent: str) -> spaces.Space:
        return self._act_space

    def _wrap(self, obs: dict[str, int]) -> dict[str, dict[str, Any]]:
        return {
            a: {"observation": o, "action_mask": self.env.action_mask(o)} for a, o in obs.items()
        }

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, Any], dict[str, Any]]:
        obs, infos = self.env.reset(seed=seed, options=options)
        self.agents = list(self.env.agents)
        return self._wrap(obs), infos

    def step(self, actions: dict[str, int]) -> tuple[dict[str, Any], ...]:
        obs, rew, term, trunc, infos = self.env.step({a: int(v) for a, v in actions.items()})
        self.agents = list(self.env.agents)
        return self._wrap(obs), rew, term, trunc, infos

    def render(self) -> None:
        return None

    def close(self) -> None:
        return None

    def state(self) -> np.ndarray:
        """Global state: every UAV's waypoint."""
        return self.env.positions.copy()


__all__ = ["PettingZooWaypointEnv"]
