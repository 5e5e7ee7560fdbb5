"""Our own frozen mission item and the MAVLink enum values we use (no pymavlink import here).

A :class:`MissionItem` holds exactly what a ``MISSION_ITEM_INT`` carries. Parameters and ``z`` are
rounded to float32 on construction, because that is what the wire carries: an item read back from
a vehicle then compares equal to the one uploaded. Equality treats NaN as equal to NaN (yaw = NaN
means "unchanged" in MAVLink).
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass, field
from enum import IntEnum, IntFlag

from gcqap_mission.errors import ConfigError


class MissionType(IntEnum):
    """MAV_MISSION_TYPE."""

    MISSION = 0
    FENCE = 1
    RALLY = 2
    ALL = 255


class MavFrame(IntEnum):
    """MAV_FRAME values we read or write."""

    GLOBAL = 0
    MISSION = 2
    GLOBAL_RELATIVE_ALT = 3
    GLOBAL_INT = 5
    GLOBAL_RELATIVE_ALT_INT = 6


class MavCmd(IntEnum):
    """MAV_CMD values we read or write."""

    NAV_WAYPOINT = 16
    NAV_LOITER_TIME = 19
    NAV_RETURN_TO_LAUNCH = 20
    NAV_LAND = 21
    NAV_TAKEOFF = 22
    DO_SET_MODE = 176
    DO_CHANGE_SPEED = 178
    DO_FENCE_ENABLE = 207
    DO_SET_MISSION_CURRENT = 224
    MISSION_START = 300
    COMPONENT_ARM_DISARM = 400
    SET_MESSAGE_INTERVAL = 511
    NAV_FENCE_RETURN_POINT = 5000
    NAV_FENCE_POLYGON_VERTEX_INCLUSION = 5001
    NAV_FENCE_POLYGON_VERTEX_EXCLUSION = 5002
    NAV_FENCE_CIRCLE_INCLUSION = 5003
    NAV_FENCE_CIRCLE_EXCLUSION = 5004
    NAV_RALLY_POINT = 5100


class MissionResult(IntEnum):
    """MAV_MISSION_RESULT."""

    ACCEPTED = 0
    ERROR = 1
    UNSUPPORTED_FRAME = 2
    UNSUPPORTED = 3
    NO_SPACE = 4
    INVALID = 5
    INVALID_PARAM1 = 6
    INVALID_PARAM2 = 7
    INVALID_PARAM3 = 8
    INVALID_PARAM4 = 9
    INVALID_PARAM5_X = 10
    INVALID_PARAM6_Y = 11
    INVALID_PARAM7 = 12
    INVALID_SEQUENCE = 13
    DENIED = 14
    OPERATION_CANCELLED = 15


class MavResult(IntEnum):
    """MAV_RESULT: how a vehicle answered a command (COMMAND_ACK.result)."""

    ACCEPTED = 0
    TEMPORARILY_REJECTED = 1
    DENIED = 2
    UNSUPPORTED = 3
    FAILED = 4
    IN_PROGRESS = 5
    CANCELLED = 6


class MavModeFlag(IntFlag):
    """MAV_MODE_FLAG bits of HEARTBEAT.base_mode (and DO_SET_MODE's param1) we read or write."""

    CUSTOM_MODE_ENABLED = 0x01
    SAFETY_ARMED = 0x80


class LandedState(IntEnum):
    """MAV_LANDED_STATE (EXTENDED_SYS_STATE.landed_state)."""

    UNDEFINED = 0
    ON_GROUND = 1
    IN_AIR = 2
    TAKEOFF = 3
    LANDING = 4


#: The wire fields of a MISSION_ITEM_INT, in the order of :class:`MissionItem`'s comparison key.
FIELDS = (
    "seq",
    "command",
    "frame",
    "param1",
    "param2",
    "param3",
    "param4",
    "x",
    "y",
    "z",
    "mission_type",
    "current",
    "autocontinue",
)


def to_float32(value: float) -> float:
    """``value`` as the nearest float32, back in a Python float (what MAVLink carries)."""
    return float(struct.unpack("<f", struct.pack("<f", value))[0])


def _key(value: float) -> float | str:
    return "nan" if math.isnan(value) else value


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class MissionItem:
    """One mission item as MISSION_ITEM_INT carries it.

    Attributes:
        seq: Position in its plan, from 0.
        command: MAV_CMD (a :class:`MavCmd` for the ones we write; any int when read back).
        frame: MAV_FRAME; default GLOBAL_RELATIVE_ALT_INT (altitude above home).
        param1..param4: Command parameters (float32 on the wire; NaN allowed).
        x: Latitude in 1e-7 degrees (``lat_e7``) for global frames, else param5.
        y: Longitude in 1e-7 degrees (``lon_e7``) for global frames, else param6.
        z: Altitude in metres (``alt_m``) for global frames, else param7.
        mission_type: Which plan the item belongs to.
        current: 1 on the item to start from (WPL export), else 0.
        autocontinue: 1 to go on to the next item automatically.
    """

    seq: int
    command: int
    frame: int = MavFrame.GLOBAL_RELATIVE_ALT_INT
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: int = 0
    y: int = 0
    z: float = 0.0
    mission_type: int = MissionType.MISSION
    current: int = 0
    autocontinue: int = 1
    _cmp: tuple[object, ...] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        for name in ("param1", "param2", "param3", "param4", "z"):
            value = float(getattr(self, name))
            try:
                object.__setattr__(self, name, to_float32(value))
            except OverflowError:
                raise ConfigError(
                    f"{name} {value:g} of mission item {self.seq} is beyond what MAVLink's float32 "
                    "carries",
                    field=name,
                ) from None
        for name in (
            "seq",
            "command",
            "frame",
            "x",
            "y",
            "mission_type",
            "current",
            "autocontinue",
        ):
            object.__setattr__(self, name, int(getattr(self, name)))
        object.__setattr__(
            self,
            "_cmp",
            (
                self.seq,
                self.command,
                self.frame,
                _key(self.param1),
                _key(self.param2),
                _key(self.param3),
                _key(self.param4),
                self.x,
                self.y,
                _key(self.z),
                self.mission_type,
                self.current,
                self.autocontinue,
            ),
        )

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, MissionItem):
            return NotImplemented
        return self._cmp == other._cmp

    def __hash__(self) -> int:
        return hash(self._cmp)

    @property
    def lat_e7(self) -> int:
        return self.x

    @property
    def lon_e7(self) -> int:
        return self.y

    @property
    def alt_m(self) -> float:
        return self.z

    @property
    def lat_deg(self) -> float:
        return self.x * 1e-7

    @property
    def lon_deg(self) -> float:
        return self.y * 1e-7

    def differences(self, other: MissionItem) -> list[str]:
        """Names of the fields in which ``other`` differs (NaN equals NaN)."""
        return [n for n, a, b in zip(FIELDS, self._cmp, other._cmp, strict=True) if a != b]

    def replace(self, **changes: object) -> MissionItem:
        """A copy with some fields changed."""
        data: dict[str, object] = {n: getattr(self, n) for n in FIELDS}
        data.update(changes)
        return MissionItem(**data)  # type: ignore[arg-type]


__all__ = [
    "FIELDS",
    "LandedState",
    "MavCmd",
    "MavFrame",
    "MavModeFlag",
    "MavResult",
    "MissionItem",
    "MissionResult",
    "MissionType",
    "to_float32",
]
