"""The vehicle's state on the wire and the commands to it, as the codec decodes and encodes them.

Sans-IO records, one per MAVLink message, with the message's own fields and units (MAVLink's
integer scalings kept, named by suffix: ``_e7`` degrees x 1e7, ``_mm``, ``_cm_s``, ``_cdeg``).
:class:`~gcqap_mission.mavlink.codec.Codec` turns them into frames and back; what they *mean* to a
ground station (flight mode names, link state) is its reader's business.

The mission protocol's records (MISSION_COUNT ... MISSION_ACK, MISSION_CURRENT, COMMAND_ACK) live
in :mod:`gcqap_mission.mavlink.protocol`, the parameter protocol's in
:mod:`gcqap_mission.mavlink.params`.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

from gcqap_mission.errors import ConfigError


@dataclass(frozen=True, slots=True, kw_only=True)
class Heartbeat:
    """HEARTBEAT: what the sender is and its state.

    Attributes:
        type: MAV_TYPE.
        autopilot: MAV_AUTOPILOT.
        system_status: MAV_STATE.
        base_mode: MAV_MODE_FLAG bits (:class:`~gcqap_mission.mission.items.MavModeFlag`).
        custom_mode: The autopilot's own mode number (PX4: main mode << 16 | sub mode << 24).
    """

    type: int
    autopilot: int
    system_status: int
    base_mode: int = 0
    custom_mode: int = 0


@dataclass(frozen=True, slots=True, kw_only=True)
class GlobalPosition:
    """GLOBAL_POSITION_INT: the fused position and velocity.

    Attributes:
        time_boot_ms: The vehicle's clock (ms since its boot).
        lat_e7, lon_e7: WGS84 position.
        alt_mm: Altitude above mean sea level; ``relative_alt_mm`` above home.
        vx_cm_s, vy_cm_s, vz_cm_s: Ground speed north, east, down.
        hdg_cdeg: Heading in centidegrees (UINT16_MAX: unknown).
    """

    time_boot_ms: int
    lat_e7: int
    lon_e7: int
    alt_mm: int
    relative_alt_mm: int
    vx_cm_s: int = 0
    vy_cm_s: int = 0
    vz_cm_s: int = 0
    hdg_cdeg: int = 0


@dataclass(frozen=True, slots=True, kw_only=True)
class ItemReached:
    """MISSION_ITEM_REACHED: the vehicle reached item ``seq`` of its mission."""

    seq: int


@dataclass(frozen=True, slots=True, kw_only=True)
class StatusText:
    """STATUSTEXT: a message for the operator (``severity`` a MAV_SEVERITY, 0 the gravest)."""

    severity: int
    text: str


@dataclass(frozen=True, slots=True, kw_only=True)
class ExtendedSysState:
    """EXTENDED_SYS_STATE: ``landed_state`` a :class:`~gcqap_mission.mission.items.LandedState`."""

    vtol_state: int
    landed_state: int


@dataclass(frozen=True, slots=True, kw_only=True)
class Command:
    """COMMAND_LONG: ``command`` (a :class:`~gcqap_mission.mission.items.MavCmd`) with up to
    seven parameters (the rest 0); ``confirmation`` counts the resends of one command."""

    command: int
    params: tuple[float, ...] = ()
    confirmation: int = 0

    def __post_init__(self) -> None:
        if len(self.params) > 7:
            raise ConfigError(f"COMMAND_LONG takes 7 parameters, not {len(self.params)}")


#: PX4's custom_mode convention (``main_mode << 16 | sub_mode << 24``), what PX4 and the simulated
#: vehicles report and what DO_SET_MODE takes (param2 main, param3 sub mode): main mode AUTO.
PX4_MAIN_MODE_AUTO = 4


class Px4AutoMode(IntEnum):
    """PX4's AUTO sub modes (``PX4_CUSTOM_SUB_MODE_AUTO_*``; LOITER is what MAVSDK calls Hold)."""

    TAKEOFF = 2
    HOLD = 3
    MISSION = 4
    RTL = 5
    LAND = 6


def px4_custom_mode(sub_mode: Px4AutoMode) -> int:
    """The custom_mode of AUTO with ``sub_mode``."""
    return PX4_MAIN_MODE_AUTO << 16 | int(sub_mode) << 24


def px4_auto_mode(custom_mode: int) -> Px4AutoMode | None:
    """The AUTO sub mode a custom_mode names (None: another main mode or an unknown sub mode)."""
    main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
    if main != PX4_MAIN_MODE_AUTO or sub not in Px4AutoMode._value2member_map_:
        return None
    return Px4AutoMode(sub)


TelemetryEvent = Heartbeat | GlobalPosition | ItemReached | StatusText | ExtendedSysState

__all__ = [
    "Command",
    "ExtendedSysState",
    "GlobalPosition",
    "Heartbeat",
    "ItemReached",
    "PX4_MAIN_MODE_AUTO",
    "Px4AutoMode",
    "StatusText",
    "TelemetryEvent",
    "px4_auto_mode",
    "px4_custom_mode",
]
