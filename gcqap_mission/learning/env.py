"""The multi-UAV waypoint MDP, in PettingZoo's ParallelEnv dialect (without depending on it).

Agents ``"uav_0" .. "uav_{N-1}"``; each observes its own waypoint index; an action is the index of
the next waypoint, feasible only along a graph edge or as a stay (``infos[agent]["action_mask"]``).
Each step moves every UAV, draws nothing (the episode's fading was drawn at reset, as one
``(T, N, K)`` block, so that every engine consumes the same random stream), evaluates the slot's
uplink (docs/MODEL.md section 2) and hands each UAV its eq. (M9) reward (or the system reward under
``reward="team"``). Episodes are truncated after T slots; nothing terminates them.

Random stream contract (shared with the fast engine; changing it changes every plan):
``reset`` draws, from the env's generator, in order: the start waypoints
``rng.choice(M, N, replace=False)`` (unless ``options["start"]`` gives them), the fading block
``rng.standard_exponential((T, N, K))`` and, for ``interference="rb"``, the block-order keys
``rng.random((T, K))``.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from gcqap_mission._typing import BoolArray, FloatArray, IntArray
from gcqap_mission.condensation.graph import WaypointGraph
from gcqap_mission.errors import ConfigError
from gcqap_mission.model.params import RadioParams
from gcqap_mission.model.radio import evaluate_slots, path_loss_db


class StepResult(NamedTuple):
    observations: dict[str, int]
    rewards: dict[str, float]
    terminations: dict[str, bool]
    truncations: dict[str, bool]
    infos: dict[str, dict[str, Any]]


def agent_name(n: int) -> str:
    return f"uav_{n}"


class WaypointEnv:
    """N UAVs on a waypoint graph serving K ground users; see the module docstring."""

    metadata = {"name": "gcqap_waypoints_v0", "render_modes": []}

    def __init__(
        self,
        graph: WaypointGraph,
        user_xy_m: FloatArray,
        is_priority: BoolArray,
        *,
        num_uavs: int,
        radio: RadioParams,
        altitude_m: float,
        slots_per_episode: int,
        reward: str = "independent",
        seed: int | np.random.SeedSequence | None = None,
    ) -> None:
        if num_uavs > graph.size:
            raise ConfigError(
                f"{num_uavs} UAVs need at least as many waypoints (have {graph.size})",
                field="num_waypoints",
            )
        self.graph = graph
        self.user_xy_m = np.asarray(user_xy_m, dtype=np.float64)
        self.is_priority = np.asarray(is_priority, dtype=bool)
        self.radio = radio
        self.altitude_m = altitude_m
        self.num_uavs = num_uavs
        self.slots_per_episode = slots_per_episode
        self.team_reward = reward == "team"
        self.possible_agents = [agent_name(n) for n in range(num_uavs)]
        self.agents: list[str] = []
        # Large-scale loss of a UAV above every waypoint to every user: (M, K) dB.
        self.path_loss_table_db = path_loss_db(
            graph.points_m, self.user_xy_m, altitude_m=altitude_m, params=radio
        )
        self._feasible = [graph.neighbours(m) for m in range(graph.size)]
        self._rng = np.random.default_rng(seed)
        self.positions = np.zeros(num_uavs, dtype=np.int64)
        self.t = 0
        self.fading: FloatArray = np.empty((0,))
        self.rb_keys: FloatArray | None = None
        self.last_outage: dict[str, float] = {}

    # ---------------------------------------------------------------- ParallelEnv surface
    @property
    def num_agents(self) -> int:
        return len(self.agents)

    @property
    def max_num_agents(self) -> int:
        return self.num_uavs

    def feasible(self, node: int) -> IntArray:
        """Feasible next waypoints from ``node`` (ascending, includes the stay)."""
        return self._feasible[node]

    def action_mask(self, node: int) -> np.ndarray:
        return self.graph.adjacency[node].astype(np.int8)

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, int], dict[str, dict[str, Any]]]:
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        options = options or {}
        m, n, k, t = self.graph.size, self.num_uavs, self.user_xy_m.shape[0], self.slots_per_episode
        if "start" in options:
            start = np.asarray(options["start"], dtype=np.int64)
            if start.shape != (n,) or np.any((start < 0) | (start >= m)):
                raise ConfigError(f"start must be {n} waypoint indices in [0, {m})", field="start")
        else:
            start = self._rng.choice(m, size=n, replace=False).astype(np.int64)
        self.fading = self._rng.standard_exponential((t, n, k))
        self.rb_keys = self._rng.random((t, k)) if self.radio.interference == "rb" else None
        self.positions = start.copy()
        self.t = 0
        self.agents = list(self.possible_agents)
        obs = {a: int(self.positions[i]) for i, a in enumerate(self.agents)}
        infos = {
            a: {"action_mask": self.action_mask(int(self.positions[i]))}
            for i, a in enumerate(self.agents)
        }
        return obs, infos

    def step(self, actions: dict[str, int]) -> StepResult:
        if not self.agents:
            raise ConfigError("step() called on a finished episode: call reset()", field="actions")
        for i, a in enumerate(self.possible_agents):
            if a not in actions:
                raise ConfigError(f"no action for {a}", field="actions")
            nxt = int(actions[a])
            if not (0 <= nxt < self.graph.size) or not self.graph.adjacency[self.positions[i], nxt]:
                raise ConfigError(
                    f"{a}: waypoint {nxt} is not reachable from {int(self.positions[i])}",
                    field="actions",
                )
            self.positions[i] = nxt
        pl = self.path_loss_table_db[self.positions][None]  # (1, N, K)
        keys = None if self.rb_keys is None else self.rb_keys[self.t][None]
        out = evaluate_slots(
            pl, self.fading[self.t][None], self.is_priority, self.radio, rb_keys=keys
        )
        per_uav = out.reward[0]
        system = float(per_uav.sum())
        self.t += 1
        done = self.t >= self.slots_per_episode
        agents = self.possible_agents
        obs = {a: int(self.positions[i]) for i, a in enumerate(agents)}
        rewards = {
            a: (system if self.team_reward else float(per_uav[i])) for i, a in enumerate(agents)
        }
        self.last_outage = {
            "priority": float(out.outage_priority[0]),
            "non_priority": float(out.outage_non_priority[0]),
            "network": float(out.outage_network[0]),
        }
        infos = {
            a: {"action_mask": self.action_mask(int(self.positions[i])), "system_reward": system}
            for i, a in enumerate(agents)
        }
        if done:
            self.agents = []
        return StepResult(
            obs, rewards, dict.fromkeys(agents, False), dict.fromkeys(agents, done), infos
        )


__all__ = ["StepResult", "WaypointEnv", "agent_name"]
