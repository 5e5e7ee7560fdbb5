"""gcqap-mission: the GC-QAP mission planner for UAV aerial base stations.

The import stays cheap: nothing here imports pymavlink or the MAVLink layer.

>>> from gcqap_mission import Scenario, plan
>>> p = plan(Scenario(), scheme="qap", seed=0)  # doctest: +SKIP
"""

from gcqap_mission.errors import (
    ConfigError,
    FormatError,
    GcqapError,
    LimitViolation,
    MavlinkError,
    MissionMismatch,
    MissionRejected,
    MissionTimeout,
)
from gcqap_mission.model.mobility import MobilityParams
from gcqap_mission.model.params import RadioParams
from gcqap_mission.model.radio import UplinkReport, evaluate_uplink
from gcqap_mission.model.scenario import (
    AnnealingParams,
    GeneratedUsers,
    GeoOrigin,
    GeoPolygon,
    GeoUsers,
    LearningParams,
    MissionParams,
    NoFlyZone,
    OracleParams,
    Scenario,
    SnrpParams,
    User,
)
from gcqap_mission.planner import SCHEMES, Plan, Trajectory, plan
from gcqap_mission.replan import Replan, replan, rolling_replan

__all__ = [
    "AnnealingParams",
    "ConfigError",
    "FormatError",
    "GcqapError",
    "GeneratedUsers",
    "GeoOrigin",
    "GeoPolygon",
    "GeoUsers",
    "LearningParams",
    "LimitViolation",
    "MavlinkError",
    "MissionMismatch",
    "MissionParams",
    "MissionRejected",
    "MissionTimeout",
    "MobilityParams",
    "NoFlyZone",
    "OracleParams",
    "Plan",
    "RadioParams",
    "Replan",
    "SCHEMES",
    "Scenario",
    "SnrpParams",
    "Trajectory",
    "UplinkReport",
    "User",
    "evaluate_uplink",
    "plan",
    "replan",
    "rolling_replan",
]
