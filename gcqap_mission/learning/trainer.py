"""Independent Q-learning, one table per UAV, on the waypoint MDP (docs/MODEL.md section 4, (M14) and (M15)).

``Q_n`` is an (M, M) table: state = own waypoint, action = next waypoint (only feasible entries
are ever read or written). Q starts at 0; epsilon-greedy with ``epsilon = max(eps_min,
decay^episode)``; ``Q <- (1 - a) Q + a (r + g max_{a' feasible} Q(s', a'))``; greedy ties go to the
lowest waypoint index. Truncation at T is a time limit, not a terminal state, so the last step
bootstraps too.

Random stream contract (shared with the fast engine): UAV n's exploration generator draws, per
episode, ``u_explore = rng.random(T)`` then ``u_action = rng.random(T)``; at slot t the UAV explores
iff ``u_explore[t] < epsilon`` and then takes ``feasible[floor(u_action[t] * len(feasible))]``.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import numpy as np

from gcqap_mission._typing import FloatArray
from gcqap_mission.learning.env import WaypointEnv
from gcqap_mission.learning.training import (
    Engine,
    Progress,
    TrainingResult,
    epsilon_at,
    initial_tables,
)
from gcqap_mission.model.scenario import LearningParams


def train_reference(
    env: WaypointEnv,
    params: LearningParams,
    *,
    exploration: Sequence[np.random.Generator],
    progress: Progress | None = None,
    initial_q: FloatArray | None = None,
    epsilon_start: float = 1.0,
) -> TrainingResult:
    """The plain per-step numpy path: the env evaluates each slot, Python updates the tables.

    ``initial_q`` (N, M, M) and ``epsilon_start`` make a warm start (:func:`train`)."""
    n, m, t_max = env.num_uavs, env.graph.size, env.slots_per_episode
    q = initial_tables(initial_q, (n, m, m))
    returns = np.zeros(params.episodes)
    alpha, gamma = params.step_size, params.discount
    agents = env.possible_agents
    start = time.perf_counter()
    for episode in range(params.episodes):
        eps = epsilon_at(episode, params, epsilon_start)
        obs, _ = env.reset()
        u_explore = [g.random(t_max) for g in exploration]
        u_action = [g.random(t_max) for g in exploration]
        total = 0.0
        for t in range(t_max):
            actions: dict[str, int] = {}
            for i, agent in enumerate(agents):
                s = obs[agent]
                feas = env.feasible(s)
                if u_explore[i][t] < eps:
                    actions[agent] = int(feas[int(u_action[i][t] * len(feas))])
                else:
                    actions[agent] = int(feas[int(np.argmax(q[i, s, feas]))])
            nxt, rewards, _, _, infos = env.step(actions)
            for i, agent in enumerate(agents):
                s, a, s2 = obs[agent], actions[agent], nxt[agent]
                target = rewards[agent] + gamma * float(np.max(q[i, s2, env.feasible(s2)]))
                q[i, s, a] = (1.0 - alpha) * q[i, s, a] + alpha * target
            total += infos[agents[0]]["system_reward"]
            obs = nxt
        returns[episode] = total
        if progress is not None:
            progress(episode + 1, params.episodes)
    return TrainingResult(
        q_tables=q,
        episode_returns=returns,
        wall_time_s=time.perf_counter() - start,
        steps=params.episodes * t_max,
    )


def train(
    env: WaypointEnv,
    params: LearningParams,
    *,
    exploration: Sequence[np.random.Generator],
    progress: Progress | None = None,
    engine: Engine = "fast",
    initial_q: FloatArray | None = None,
    epsilon_start: float = 1.0,
) -> TrainingResult:
    """Train on ``engine``: "fast" (numba kernels) or "reference" (:func:`train_reference`).

    Both engines consume the same random streams and return the same result, bit for bit.
    A warm start begins from ``initial_q`` (N, M, M; default zeros) with exploration
    ``epsilon_start * decay^episode`` (default 1, the cold schedule of (M14)).
    """
    run = train_reference
    if engine != "reference":
        from gcqap_mission.learning.fast import train_fast  # numba loads only when asked for

        run = train_fast
    return run(
        env,
        params,
        exploration=exploration,
        progress=progress,
        initial_q=initial_q,
        epsilon_start=epsilon_start,
    )


__all__ = ["Engine", "Progress", "TrainingResult", "epsilon_at", "train", "train_reference"]
