"""From planned trajectories to safe MAVLink missions, their validator and exchange formats.

- :mod:`.geo`: local plan metres <-> WGS84 (pymap3d) and MAVLink 1e-7 degree integers.
- :mod:`.items`: our frozen :class:`MissionItem` and the MAVLink enum values we use.
- :mod:`.limits`: :class:`FlightLimits` and the validator (corridor, fence, speed, schedule).
- :mod:`.geometry`: planar fence geometry (point in polygon, crossings, FENCE plan polygons),
  shared by the validator and the simulated vehicles.
- :mod:`.convert`: :func:`trajectory_to_mission` / :func:`plan_to_missions` -> :class:`UavMission`.
- :mod:`.qgc_plan`, :mod:`.wpl`, :mod:`.geojson`: QGroundControl .plan, QGC WPL 110, GeoJSON.
"""

from __future__ import annotations

from gcqap_mission.mission.convert import (
    Run,
    UavMission,
    fence_items,
    mission_for_uav,
    plan_to_missions,
    rally_items,
    slot_runs,
    trajectory_to_mission,
)
from gcqap_mission.mission.geo import (
    deg_to_e7,
    e7_to_deg,
    e7_to_local,
    geodetic_to_local,
    local_to_e7,
    local_to_geodetic,
)
from gcqap_mission.mission.geojson import (
    dumps_geojson,
    missions_geojson,
    place_features,
    write_geojson,
)
from gcqap_mission.mission.items import MavCmd, MavFrame, MissionItem, MissionResult, MissionType
from gcqap_mission.mission.kml import geojson_to_kml
from gcqap_mission.mission.limits import (
    FlightLimits,
    Violation,
    check_fence,
    check_mission,
    check_rally,
    fence_from_items,
    leg_time_s,
    reach_time_s,
    validate_mission,
)
from gcqap_mission.mission.qgc_plan import (
    QgcPlan,
    dumps_qgc_plan,
    loads_qgc_plan,
    qgc_plan_dict,
    read_qgc_plan,
    write_qgc_plan,
)
from gcqap_mission.mission.wpl import dumps_wpl, loads_wpl, read_wpl, write_wpl

__all__ = [
    "FlightLimits",
    "MavCmd",
    "MavFrame",
    "MissionItem",
    "MissionResult",
    "MissionType",
    "QgcPlan",
    "Run",
    "UavMission",
    "Violation",
    "check_fence",
    "check_mission",
    "check_rally",
    "deg_to_e7",
    "dumps_geojson",
    "dumps_qgc_plan",
    "dumps_wpl",
    "e7_to_deg",
    "e7_to_local",
    "fence_from_items",
    "fence_items",
    "geodetic_to_local",
    "geojson_to_kml",
    "leg_time_s",
    "loads_qgc_plan",
    "loads_wpl",
    "local_to_e7",
    "local_to_geodetic",
    "mission_for_uav",
    "missions_geojson",
    "place_features",
    "plan_to_missions",
    "qgc_plan_dict",
    "rally_items",
    "reach_time_s",
    "read_qgc_plan",
    "read_wpl",
    "slot_runs",
    "trajectory_to_mission",
    "validate_mission",
    "write_geojson",
    "write_qgc_plan",
    "write_wpl",
]
