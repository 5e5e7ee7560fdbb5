"""Independent Q-learning on the condensed waypoint graph, rollouts and their evaluation."""

from gcqap_mission.learning.env import StepResult, WaypointEnv
from gcqap_mission.learning.evaluate import (
    Evaluation,
    OracleResult,
    evaluate_paths,
    greedy_rollout,
    start_waypoints,
    static_oracle,
)
from gcqap_mission.learning.trainer import TrainingResult, epsilon_at, train_reference

__all__ = [
    "Evaluation",
    "OracleResult",
    "StepResult",
    "TrainingResult",
    "WaypointEnv",
    "epsilon_at",
    "evaluate_paths",
    "greedy_rollout",
    "start_waypoints",
    "static_oracle",
    "train_reference",
]
