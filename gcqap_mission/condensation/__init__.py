"""Graph condensation: dense candidate grid -> M waypoints -> waypoint graph."""

from gcqap_mission.condensation.annealing import AnnealingCondenser
from gcqap_mission.condensation.base import (
    CandidateGrid,
    CondensedSet,
    CondenseInput,
    Condenser,
)
from gcqap_mission.condensation.graph import WaypointGraph, build_graph
from gcqap_mission.condensation.kmeans import KMeansCondenser
from gcqap_mission.condensation.snrp import SnrRankCondenser

__all__ = [
    "AnnealingCondenser",
    "CandidateGrid",
    "CondenseInput",
    "CondensedSet",
    "Condenser",
    "KMeansCondenser",
    "SnrRankCondenser",
    "WaypointGraph",
    "build_graph",
]
