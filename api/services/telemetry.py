"""What the service makes of a vehicle's telemetry: flight-mode, landed-state and result names.

The frames themselves are the library codec's (:mod:`gcqap_mission.mavlink.codec`): it decodes
HEARTBEAT, GLOBAL_POSITION_INT, MISSION_CURRENT, MISSION_ITEM_REACHED, STATUSTEXT,
EXTENDED_SYS_STATE and COMMAND_ACK into records and encodes COMMAND_LONG, signed or not, for the
service as for the mission client and the simulated vehicles. :mod:`api.services.links` reads the records
into a vehicle's state with the names below.
"""

from __future__ import annotations

from gcqap_mission.mavlink.codec import AUTOPILOT_COMPONENT_ID, message_id
from gcqap_mission.mavlink.messages import PX4_MAIN_MODE_AUTO, Px4AutoMode, px4_auto_mode
from gcqap_mission.mission.items import LandedState, MavResult

NO_MISSION_TOTAL = 0xFFFF  # MISSION_CURRENT.total (UINT16_MAX): no mission on the vehicle

#: PX4's custom_mode convention (the library's :class:`Px4AutoMode`), what the simulated vehicles
#: and PX4 report: AUTO (4) with sub modes, named as the service reports them.
PX4_AUTO = PX4_MAIN_MODE_AUTO
PX4_AUTO_SUB = {int(m): m.name.lower() for m in Px4AutoMode}
PX4_SUB_OF = {name: sub for sub, name in PX4_AUTO_SUB.items()}

# The message the flights ask their vehicles to stream (commands are the library's MavCmd).
AUTOPILOT_COMPONENT = AUTOPILOT_COMPONENT_ID
GLOBAL_POSITION_INT = message_id("GLOBAL_POSITION_INT")


def mode_name(custom_mode: int) -> str:
    """``"mission"``, ``"rtl"``, ... for PX4's AUTO sub modes; ``"custom 0x..."`` otherwise."""
    mode = px4_auto_mode(custom_mode)
    return f"custom {custom_mode:#x}" if mode is None else mode.name.lower()


def landed_state_name(landed_state: int) -> str:
    """``"on_ground"``, ``"in_air"``, ... (``"undefined"`` for values MAVLink does not define)."""
    try:
        return LandedState(landed_state).name.lower()
    except ValueError:
        return LandedState.UNDEFINED.name.lower()


def result_name(result: int) -> str:
    """A COMMAND_ACK result as the service reports it: ``"accepted"``, ``"denied"``, ... (the
    number itself for values MAVLink does not define)."""
    try:
        return MavResult(result).name.lower()
    except ValueError:
        return str(result)


__all__ = [
    "AUTOPILOT_COMPONENT",
    "GLOBAL_POSITION_INT",
    "NO_MISSION_TOTAL",
    "PX4_AUTO",
    "PX4_AUTO_SUB",
    "PX4_SUB_OF",
    "landed_state_name",
    "mode_name",
    "result_name",
]
