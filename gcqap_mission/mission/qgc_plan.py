"""QGroundControl ``.plan`` files (JSON): export a :class:`UavMission`, import back to items.

Layout (the fields QGC and MAVSDK's ``MissionRaw.import_qgroundcontrol_mission`` read)::

    {"fileType": "Plan", "version": 1, "groundStation": "gcqap-mission",
     "mission": {"version": 2, "firmwareType": 12, "vehicleType": 2, "cruiseSpeed": v,
                 "hoverSpeed": v, "globalPlanAltitudeMode": 1,
                 "plannedHomePosition": [lat, lon, amsl],
                 "items": [{"type": "SimpleItem", "autoContinue": true, "command": 22,
                            "doJumpId": 1, "frame": 6, "params": [p1, p2, p3, p4, lat, lon, alt],
                            "Altitude": alt, "AltitudeMode": 1, "AMSLAltAboveTerrain": null}, ...]},
     "geoFence": {"version": 2, "circles": [...], "polygons": [{"inclusion": true,
                  "polygon": [[lat, lon], ...], "version": 1}]},
     "rallyPoints": {"version": 2, "points": [[lat, lon, alt], ...]}}

Exactness. Latitude/longitude are written as ``lat_e7 / 1e7`` (the shortest float that reads back
to the same integer with ``round(lat * 1e7)``) and parameters as their float32 values; NaN (yaw
"unchanged") is ``null``. A ``.plan`` does not carry ``seq`` (the order), ``current``, nor the
frame/autocontinue of fence and rally items: the importer uses QGC's conventions, the same as
:mod:`gcqap_mission.mission.convert` writes (``current = 1`` on the first item of each plan;
fence vertices frame GLOBAL, autocontinue 0; rally points frame GLOBAL_RELATIVE_ALT,
autocontinue 0). Missions that follow them round-trip exactly. Fence polygons are written before
circles (QGC keeps them in separate lists).
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from gcqap_mission.errors import FormatError
from gcqap_mission.mission.convert import UavMission
from gcqap_mission.mission.geo import E7
from gcqap_mission.mission.items import MavCmd, MavFrame, MissionItem, MissionType

GLOBAL_FRAMES = frozenset({0, 3, 5, 6, 10, 11})  # frames whose x/y are latitude/longitude
FIRMWARE_PX4 = 12  # MAV_AUTOPILOT_PX4
FIRMWARE_ARDUPILOT = 3  # MAV_AUTOPILOT_ARDUPILOTMEGA
VEHICLE_QUADROTOR = 2  # MAV_TYPE_QUADROTOR
ALTITUDE_MODE_RELATIVE = 1  # QGC: altitude relative to home
_POLYGON = (MavCmd.NAV_FENCE_POLYGON_VERTEX_INCLUSION, MavCmd.NAV_FENCE_POLYGON_VERTEX_EXCLUSION)
_CIRCLE = (MavCmd.NAV_FENCE_CIRCLE_INCLUSION, MavCmd.NAV_FENCE_CIRCLE_EXCLUSION)


@dataclass(frozen=True, slots=True, kw_only=True)
class QgcPlan:
    """What a ``.plan`` file holds, as mission items."""

    mission: tuple[MissionItem, ...]
    fence: tuple[MissionItem, ...] = ()
    rally: tuple[MissionItem, ...] = ()
    home_lat_deg: float = 0.0
    home_lon_deg: float = 0.0
    home_amsl_m: float = 0.0
    cruise_speed_m_s: float = 0.0
    hover_speed_m_s: float = 0.0
    firmware_type: int = FIRMWARE_PX4
    vehicle_type: int = VEHICLE_QUADROTOR


# ----------------------------------------------------------------- export
def _num(value: float) -> float | None:
    return None if math.isnan(value) else value


def _check_finite(it: MissionItem) -> None:
    for name in ("param1", "param2", "param3", "param4", "z"):
        v = getattr(it, name)
        if math.isinf(v):
            raise FormatError(f"item {it.seq}: {name} is infinite, which JSON cannot hold")


def _simple_item(it: MissionItem) -> dict[str, Any]:
    _check_finite(it)
    if it.frame in GLOBAL_FRAMES:
        x: float = it.x / E7
        y: float = it.y / E7
    else:
        x, y = float(it.x), float(it.y)
    return {
        "AMSLAltAboveTerrain": None,
        "Altitude": _num(it.z),
        "AltitudeMode": ALTITUDE_MODE_RELATIVE,
        "autoContinue": bool(it.autocontinue),
        "command": int(it.command),
        "doJumpId": it.seq + 1,
        "frame": int(it.frame),
        "params": [
            _num(it.param1),
            _num(it.param2),
            _num(it.param3),
            _num(it.param4),
            x,
            y,
            _num(it.z),
        ],
        "type": "SimpleItem",
    }


def _fence_dict(items: Sequence[MissionItem]) -> dict[str, Any]:
    polygons: list[dict[str, Any]] = []
    circles: list[dict[str, Any]] = []
    i = 0
    while i < len(items):
        it = items[i]
        if it.command in _POLYGON:
            n = int(it.param1)
            group = items[i : i + n]
            if (
                n < 3
                or it.param1 != n
                or len(group) != n
                or any(g.command != it.command for g in group)
            ):
                raise FormatError(
                    f"fence item {it.seq}: a polygon of {it.param1} vertices is broken"
                )
            polygons.append(
                {
                    "inclusion": it.command == MavCmd.NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                    "polygon": [[g.x / E7, g.y / E7] for g in group],
                    "version": 1,
                }
            )
            i += n
        elif it.command in _CIRCLE:
            _check_finite(it)
            circles.append(
                {
                    "circle": {"center": [it.x / E7, it.y / E7], "radius": it.param1},
                    "inclusion": it.command == MavCmd.NAV_FENCE_CIRCLE_INCLUSION,
                    "version": 1,
                }
            )
            i += 1
        else:
            raise FormatError(f"fence item {it.seq}: command {it.command} has no .plan form")
    return {"circles": circles, "polygons": polygons, "version": 2}


def qgc_plan_dict(
    mission: UavMission,
    *,
    firmware_type: int = FIRMWARE_PX4,
    vehicle_type: int = VEHICLE_QUADROTOR,
    ground_station: str = "gcqap-mission",
) -> dict[str, Any]:
    """The ``.plan`` JSON object of one UAV's mission, fence and rally points."""
    for it in mission.rally:
        if it.command != MavCmd.NAV_RALLY_POINT:
            raise FormatError(f"rally item {it.seq}: command {it.command} has no .plan form")
    speed = float(mission.speed_m_s)
    return {
        "fileType": "Plan",
        "geoFence": _fence_dict(mission.fence),
        "groundStation": ground_station,
        "mission": {
            "cruiseSpeed": speed,
            "firmwareType": firmware_type,
            "globalPlanAltitudeMode": ALTITUDE_MODE_RELATIVE,
            "hoverSpeed": speed,
            "items": [_simple_item(it) for it in mission.mission],
            "plannedHomePosition": [
                mission.home_lat_e7 / E7,
                mission.home_lon_e7 / E7,
                float(mission.home_amsl_m),
            ],
            "vehicleType": vehicle_type,
            "version": 2,
        },
        "rallyPoints": {
            "points": [[it.x / E7, it.y / E7, it.z] for it in mission.rally],
            "version": 2,
        },
        "version": 1,
    }


def dumps_qgc_plan(mission: UavMission, **options: Any) -> str:
    """``.plan`` text (indented JSON) of :func:`qgc_plan_dict`."""
    return json.dumps(qgc_plan_dict(mission, **options), indent=4, allow_nan=False) + "\n"


def write_qgc_plan(path: str | Path, mission: UavMission, **options: Any) -> None:
    Path(path).write_text(dumps_qgc_plan(mission, **options))


# ----------------------------------------------------------------- import
def _get(obj: Any, key: str, where: str, kind: type | tuple[type, ...]) -> Any:
    if not isinstance(obj, dict) or key not in obj:
        raise FormatError(f"{where}: missing '{key}'")
    value = obj[key]
    numeric = kind in (int, float) or kind == (int, float)
    if not isinstance(value, kind) or (numeric and isinstance(value, bool)):
        raise FormatError(
            f"{where}.{key}: expected {getattr(kind, '__name__', kind)}, got {value!r}"
        )
    return value


def _float(value: Any, where: str) -> float:
    if value is None:
        return math.nan
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise FormatError(f"{where}: expected a number or null, got {value!r}")
    return float(value)


def _latlon_e7(value: Any, where: str, *, limit_deg: float) -> int:
    v = _float(value, where)
    if not -limit_deg <= v <= limit_deg:
        kind = "latitude" if limit_deg == 90.0 else "longitude"
        raise FormatError(f"{where}: {v} is not a {kind} in degrees")
    return round(v * E7)


def _lat_e7(value: Any, where: str) -> int:
    return _latlon_e7(value, where, limit_deg=90.0)


def _lon_e7(value: Any, where: str) -> int:
    return _latlon_e7(value, where, limit_deg=180.0)


def _point(value: Any, n: int, where: str) -> list[Any]:
    if not isinstance(value, list) or len(value) != n:
        raise FormatError(f"{where}: expected a list of {n} numbers, got {value!r}")
    return value


def _mission_item(seq: int, raw: Any) -> MissionItem:
    where = f"mission.items[{seq}]"
    kind = _get(raw, "type", where, str)
    if kind != "SimpleItem":
        raise FormatError(f"{where}: {kind} items are not supported (only SimpleItem)")
    command = _get(raw, "command", where, int)
    frame = _get(raw, "frame", where, int)
    params = _point(_get(raw, "params", where, list), 7, f"{where}.params")
    auto = _get(raw, "autoContinue", where, bool)
    jump = raw.get("doJumpId")
    if jump is not None and jump != seq + 1:
        raise FormatError(f"{where}: doJumpId {jump} out of order (expected {seq + 1})")
    p = [_float(v, f"{where}.params[{k}]") for k, v in enumerate(params)]
    if frame in GLOBAL_FRAMES:
        x, y = (
            _lat_e7(params[4], f"{where}.params[4]"),
            _lon_e7(params[5], f"{where}.params[5]"),
        )
    else:
        x, y = (0 if math.isnan(v) else round(v) for v in p[4:6])
    try:
        return MissionItem(
            seq=seq,
            command=command,
            frame=frame,
            param1=p[0],
            param2=p[1],
            param3=p[2],
            param4=p[3],
            x=x,
            y=y,
            z=p[6],
            mission_type=MissionType.MISSION,
            current=1 if seq == 0 else 0,
            autocontinue=int(auto),
        )
    except (OverflowError, ValueError) as exc:
        raise FormatError(f"{where}: {exc}") from None


def _fence_items(raw: Any) -> tuple[MissionItem, ...]:
    if raw is None:
        return ()
    items: list[MissionItem] = []

    def add(command: int, x: int, y: int, p1: float) -> None:
        items.append(
            MissionItem(
                seq=len(items),
                command=command,
                frame=MavFrame.GLOBAL,
                param1=p1,
                x=x,
                y=y,
                mission_type=MissionType.FENCE,
                current=1 if not items else 0,
                autocontinue=0,
            )
        )

    for k, poly in enumerate(_get(raw, "polygons", "geoFence", list)):
        where = f"geoFence.polygons[{k}]"
        inclusion = _get(poly, "inclusion", where, bool)
        vertices = _get(poly, "polygon", where, list)
        if len(vertices) < 3:
            raise FormatError(f"{where}: a polygon needs at least 3 vertices")
        cmd = _POLYGON[0] if inclusion else _POLYGON[1]
        for j, v in enumerate(vertices):
            lat, lon = _point(v, 2, f"{where}.polygon[{j}]")
            add(
                cmd,
                _lat_e7(lat, f"{where}.polygon[{j}]"),
                _lon_e7(lon, f"{where}.polygon[{j}]"),
                len(vertices),
            )
    for k, circ in enumerate(_get(raw, "circles", "geoFence", list)):
        where = f"geoFence.circles[{k}]"
        inclusion = _get(circ, "inclusion", where, bool)
        body = _get(circ, "circle", where, dict)
        lat, lon = _point(
            _get(body, "center", f"{where}.circle", list), 2, f"{where}.circle.center"
        )
        radius = _float(
            _get(body, "radius", f"{where}.circle", (int, float)), f"{where}.circle.radius"
        )
        cmd = _CIRCLE[0] if inclusion else _CIRCLE[1]
        add(cmd, _lat_e7(lat, where), _lon_e7(lon, where), radius)
    return tuple(items)


def _rally_items(raw: Any) -> tuple[MissionItem, ...]:
    if raw is None:
        return ()
    points = _get(raw, "points", "rallyPoints", list)
    out = []
    for k, pt in enumerate(points):
        where = f"rallyPoints.points[{k}]"
        lat, lon, alt = _point(pt, 3, where)
        out.append(
            MissionItem(
                seq=k,
                command=MavCmd.NAV_RALLY_POINT,
                frame=MavFrame.GLOBAL_RELATIVE_ALT,
                x=_lat_e7(lat, where),
                y=_lon_e7(lon, where),
                z=_float(alt, where),
                mission_type=MissionType.RALLY,
                current=1 if k == 0 else 0,
                autocontinue=0,
            )
        )
    return tuple(out)


def loads_qgc_plan(text: str | bytes) -> QgcPlan:
    """Parse ``.plan`` text; anything malformed raises :class:`FormatError` saying where."""
    try:
        data = json.loads(text)
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise FormatError(f"not a .plan file: invalid JSON ({exc})") from None
    if not isinstance(data, dict) or data.get("fileType") != "Plan":
        raise FormatError('not a .plan file: fileType is not "Plan"')
    if data.get("version") != 1:
        raise FormatError(f"unsupported .plan version {data.get('version')!r} (expected 1)")
    mission = _get(data, "mission", "plan", dict)
    if mission.get("version") != 2:
        raise FormatError(f"unsupported mission version {mission.get('version')!r} (expected 2)")
    raw_items = _get(mission, "items", "mission", list)
    home = _point(
        _get(mission, "plannedHomePosition", "mission", list), 3, "mission.plannedHomePosition"
    )
    home_f = [_float(v, "mission.plannedHomePosition") for v in home]
    return QgcPlan(
        mission=tuple(_mission_item(i, raw) for i, raw in enumerate(raw_items)),
        fence=_fence_items(data.get("geoFence")),
        rally=_rally_items(data.get("rallyPoints")),
        home_lat_deg=home_f[0],
        home_lon_deg=home_f[1],
        home_amsl_m=home_f[2],
        cruise_speed_m_s=_float(mission.get("cruiseSpeed", 0.0), "mission.cruiseSpeed"),
        hover_speed_m_s=_float(mission.get("hoverSpeed", 0.0), "mission.hoverSpeed"),
        firmware_type=int(mission.get("firmwareType", FIRMWARE_PX4)),
        vehicle_type=int(mission.get("vehicleType", VEHICLE_QUADROTOR)),
    )


def read_qgc_plan(path: str | Path) -> QgcPlan:
    try:
        text = Path(path).read_text()
    except OSError as exc:
        raise FormatError(f"cannot read {path}: {exc.strerror}") from None
    except UnicodeDecodeError:
        raise FormatError(f"{path} is not a text file") from None
    return loads_qgc_plan(text)


__all__ = [
    "FIRMWARE_ARDUPILOT",
    "FIRMWARE_PX4",
    "QgcPlan",
    "VEHICLE_QUADROTOR",
    "dumps_qgc_plan",
    "loads_qgc_plan",
    "qgc_plan_dict",
    "read_qgc_plan",
    "write_qgc_plan",
]
