"""The MAVLink face of one simulated vehicle, sans-IO: messages and ``now_s`` in, messages out.

:class:`SimAutopilot` joins the :class:`~sim_vehicle.mission_server.MissionServer` and the
:class:`~sim_vehicle.vehicle.SimVehicle` and answers commands; :meth:`SimAutopilot.tick` advances
the simulation by the wall-clock time since the last tick times ``config.speedup`` and returns the
streamed messages that are due. Messages without ``target_system`` are broadcasts; the link sends
them to every ground station it has heard from.

Custom-mode convention (PX4's, so MAVSDK's flight-mode telemetry and ``set_flight_mode`` read
sensibly): ``custom_mode = main_mode << 16 | sub_mode << 24`` with main mode AUTO (4) and sub mode
LOITER 3 (hold), TAKEOFF 2, MISSION 4, RTL 5, LAND 6. HEARTBEAT: ``MAV_TYPE_QUADROTOR``,
``MAV_AUTOPILOT_GENERIC`` (it is not PX4), ``base_mode`` = CUSTOM_MODE_ENABLED | STABILIZE |
GUIDED | AUTO (every mode here is an auto mode) | SAFETY_ARMED when armed, ``system_status``
STANDBY on the ground disarmed, ACTIVE when armed.

Commands (COMMAND_LONG and COMMAND_INT, answered with COMMAND_ACK): 400 arm/disarm (21196 in
param2 forces), 22 takeoff (param7 altitude above home, NaN = default), 21 land, 20 RTL,
300 MISSION_START (param1 first item), 176 DO_SET_MODE (param1 must have CUSTOM_MODE_ENABLED,
param2/3 the PX4 main/sub mode), 178 DO_CHANGE_SPEED, 224 DO_SET_MISSION_CURRENT, 511
SET_MESSAGE_INTERVAL, 512 REQUEST_MESSAGE, 520 REQUEST_AUTOPILOT_CAPABILITIES; anything else gets
MAV_RESULT_UNSUPPORTED. Rally points are stored and served but RTL returns home.

Parameters (PARAM_REQUEST_READ by name or index, PARAM_REQUEST_LIST; answered with PARAM_VALUE,
all REAL32; a name it does not have goes unanswered, as on PX4): the speed and acceleration
limits it flies by, under PX4's names (``config.param_names`` "px4": MPC_XY_VEL_MAX,
MPC_XY_CRUISE, MPC_ACC_HOR [m/s, m/s^2], MPC_Z_VEL_MAX_UP/DN, GF_MAX_VER_DIST 0 = no ceiling) or
ArduPilot's ("ardupilot": WPNAV_SPEED, WPNAV_ACCEL, WPNAV_SPEED_UP/DN in cm/s and cm/s^2).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mav2

from gcqap_mission.mavlink.codec import AUTOPILOT_COMPONENT_ID, MissionCurrentMsg
from gcqap_mission.mavlink.messages import (
    Px4AutoMode,
    px4_auto_mode,
    px4_custom_mode,
)
from gcqap_mission.mission.items import MavCmd, MissionItem, MissionType
from sim_vehicle.config import VehicleConfig
from sim_vehicle.mission_server import MissionServer, Peer
from sim_vehicle.vehicle import FlightMode, ItemReached, SimVehicle, StatusText

logger = logging.getLogger(__name__)

COMPONENT_ID = AUTOPILOT_COMPONENT_ID  # MAVSDK only takes an autopilot on component 1

PX4_SUB_MODE: dict[FlightMode, Px4AutoMode] = {
    FlightMode.TAKEOFF: Px4AutoMode.TAKEOFF,
    FlightMode.HOLD: Px4AutoMode.HOLD,
    FlightMode.MISSION: Px4AutoMode.MISSION,
    FlightMode.RTL: Px4AutoMode.RTL,
    FlightMode.LAND: Px4AutoMode.LAND,
}
_MODE_OF_SUB = {sub: mode for mode, sub in PX4_SUB_MODE.items()}

CAPABILITIES = (
    mav2.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    | mav2.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | mav2.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    | mav2.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
    | mav2.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
)

HEARTBEAT_INTERVAL_S = 1.0
MISSION_CURRENT_INTERVAL_S = 1.0
EXTENDED_SYS_STATE_INTERVAL_S = 1.0
FORCE_DISARM_MAGIC = 21196.0

_ID_HEARTBEAT = mav2.MAVLINK_MSG_ID_HEARTBEAT
_ID_GPI = mav2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
_ID_MISSION_CURRENT = mav2.MAVLINK_MSG_ID_MISSION_CURRENT
_ID_EXT_STATE = mav2.MAVLINK_MSG_ID_EXTENDED_SYS_STATE
_ID_HOME = mav2.MAVLINK_MSG_ID_HOME_POSITION
_ID_VERSION = mav2.MAVLINK_MSG_ID_AUTOPILOT_VERSION


def parameters(config: VehicleConfig) -> dict[str, float]:
    """The parameters the vehicle answers, in index order, under ``config.param_names``."""
    if config.param_names == "ardupilot":  # centimetres
        return {
            "WPNAV_SPEED": config.max_speed_m_s * 100.0,
            "WPNAV_ACCEL": config.max_accel_m_s2 * 100.0,
            "WPNAV_SPEED_UP": config.max_climb_m_s * 100.0,
            "WPNAV_SPEED_DN": config.max_descent_m_s * 100.0,
        }
    return {
        "MPC_XY_VEL_MAX": config.max_speed_m_s,
        "MPC_XY_CRUISE": config.cruise_speed_m_s,
        "MPC_ACC_HOR": config.max_accel_m_s2,
        "MPC_Z_VEL_MAX_UP": config.max_climb_m_s,
        "MPC_Z_VEL_MAX_DN": config.max_descent_m_s,
        "GF_MAX_VER_DIST": 0.0,
    }


def custom_mode_of(mode: FlightMode) -> int:
    """The PX4-style custom_mode the heartbeat reports for ``mode``."""
    return px4_custom_mode(PX4_SUB_MODE[mode])


@dataclass(slots=True)
class _Stream:
    interval_s: float  # <= 0: off
    next_s: float = 0.0


class SimAutopilot:
    """One vehicle's autopilot: mission server, vehicle, commands and telemetry streams.

    Args:
        config: The vehicle's settings.
        now_s: Start time on the driver's clock (monotonic seconds).
        first_plan_id: Plan id of the first accepted plan (the fleet draws it at random).
    """

    def __init__(self, config: VehicleConfig, *, now_s: float, first_plan_id: int = 1) -> None:
        self.config = config
        self.sysid = config.sysid
        self.vehicle = SimVehicle(config)
        self.mission = MissionServer(
            max_items=config.max_items,
            item_timeout_s=config.mission_item_timeout_s,
            max_retries=config.mission_max_retries,
            final_ack_repeats=config.mission_final_ack_repeats,
            first_plan_id=first_plan_id,
            on_plan_changed=self._plan_changed,
        )
        self._last_s = now_s
        self._streams: dict[int, _Stream] = {
            _ID_HEARTBEAT: _Stream(HEARTBEAT_INTERVAL_S, now_s),
            _ID_GPI: _Stream(1.0 / config.position_rate_hz, now_s),
            _ID_MISSION_CURRENT: _Stream(MISSION_CURRENT_INTERVAL_S, now_s),
            _ID_EXT_STATE: _Stream(EXTENDED_SYS_STATE_INTERVAL_S, now_s),
            _ID_HOME: _Stream(0.0, now_s),
        }
        self._defaults = {k: s.interval_s for k, s in self._streams.items()}
        self._last_reported_seq = -1
        self._pending: list[mav2.MAVLink_message] = []
        self._commands: dict[int, Callable[[list[float]], int]] = {
            mav2.MAV_CMD_COMPONENT_ARM_DISARM: self._cmd_arm,
            mav2.MAV_CMD_NAV_TAKEOFF: self._cmd_takeoff,
            mav2.MAV_CMD_NAV_LAND: lambda p: self._ok(self.vehicle.set_mode(FlightMode.LAND)),
            mav2.MAV_CMD_NAV_RETURN_TO_LAUNCH: lambda p: self._ok(
                self.vehicle.set_mode(FlightMode.RTL)
            ),
            mav2.MAV_CMD_MISSION_START: self._cmd_mission_start,
            mav2.MAV_CMD_DO_SET_MODE: self._cmd_set_mode,
            mav2.MAV_CMD_DO_CHANGE_SPEED: self._cmd_change_speed,
            mav2.MAV_CMD_DO_SET_MISSION_CURRENT: self._cmd_set_current,
            mav2.MAV_CMD_SET_MESSAGE_INTERVAL: self._cmd_message_interval,
            mav2.MAV_CMD_REQUEST_MESSAGE: self._cmd_request_message,
            mav2.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: lambda p: self._queue_message(_ID_VERSION),
        }

        self.params = parameters(config)

    # ---- readers -------------------------------------------------------------------------------

    def plan(self, mission_type: int) -> tuple[MissionItem, ...]:
        return self.mission.plan(mission_type)

    def plan_id(self, mission_type: int) -> int:
        return self.mission.plan_id(mission_type)

    def heartbeat(self) -> mav2.MAVLink_message:
        """A HEARTBEAT describing the current state."""
        return self._make(_ID_HEARTBEAT)

    # ---- input -----------------------------------------------------------------------------------

    def receive(
        self, msg: mav2.MAVLink_message, *, peer: Peer, now_s: float
    ) -> list[mav2.MAVLink_message]:
        """Handle one message addressed to this vehicle (the link filters on target_system)."""
        kind = msg.get_type()
        if kind.startswith("MISSION_") and kind not in ("MISSION_SET_CURRENT",):
            return self.mission.receive(msg, peer=peer, now_s=now_s)
        if kind == "COMMAND_LONG":
            params = [
                msg.param1,
                msg.param2,
                msg.param3,
                msg.param4,
                msg.param5,
                msg.param6,
                msg.param7,
            ]
            return self._command(int(msg.command), params, peer)
        if kind == "COMMAND_INT":
            params = [
                msg.param1,
                msg.param2,
                msg.param3,
                msg.param4,
                float(msg.x),
                float(msg.y),
                msg.z,
            ]
            return self._command(int(msg.command), params, peer)
        if kind == "MISSION_SET_CURRENT":
            if not self.vehicle.set_current(int(msg.seq)):  # the spec: say so in a STATUSTEXT
                text = f"no mission item {int(msg.seq)}".encode()
                return [mav2.MAVLink_statustext_message(mav2.MAV_SEVERITY_WARNING, text)]
            return [self._mission_current()]
        if kind == "SET_MODE":
            self._apply_custom_mode(int(msg.base_mode), int(msg.custom_mode))
            return []
        if kind == "PARAM_REQUEST_READ":
            index = int(msg.param_index)  # -1: by name
            name = dict(enumerate(self.params)).get(index, "") if index >= 0 else str(msg.param_id)
            return [self._param_value(name)] if name in self.params else []
        if kind == "PARAM_REQUEST_LIST":
            return [self._param_value(name) for name in self.params]
        return []

    def _param_value(self, name: str) -> mav2.MAVLink_message:
        names = list(self.params)
        return mav2.MAVLink_param_value_message(
            name.encode("ascii"),
            self.params[name],
            mav2.MAV_PARAM_TYPE_REAL32,
            len(names),
            names.index(name),
        )

    def tick(self, now_s: float) -> list[mav2.MAVLink_message]:
        """Advance the simulation to ``now_s`` and return due stream messages and events."""
        dt_s = max(0.0, now_s - self._last_s)
        self._last_s = now_s
        self.vehicle.step(dt_s * self.config.speedup)
        out = self._pending
        self._pending = []
        out += self.mission.poll(now_s)
        for event in self.vehicle.drain_events():
            if isinstance(event, ItemReached):
                out.append(mav2.MAVLink_mission_item_reached_message(event.seq))
            elif isinstance(event, StatusText):
                out.append(
                    mav2.MAVLink_statustext_message(event.severity, event.text.encode()[:50])
                )
        seq_changed = self.vehicle.current_seq != self._last_reported_seq
        for msgid, stream in self._streams.items():
            due = stream.interval_s > 0 and now_s >= stream.next_s
            if msgid == _ID_MISSION_CURRENT and seq_changed:
                due = True
            if due:
                out.append(self._make(msgid))
                if stream.interval_s > 0:
                    # Keep the phase, but never queue a burst after a stall.
                    stream.next_s = max(stream.next_s + stream.interval_s, now_s)
        return out

    # ---- commands --------------------------------------------------------------------------------

    def _command(self, command: int, params: list[float], peer: Peer) -> list[mav2.MAVLink_message]:
        handler = self._commands.get(command)
        result = mav2.MAV_RESULT_UNSUPPORTED if handler is None else handler(params)
        ack = mav2.MAVLink_command_ack_message(command, result, 0, 0, peer.system, peer.component)
        out = [ack]
        # A requested message goes after its ACK (MAVSDK waits for either).
        out += self._pending
        self._pending = []
        return out

    @staticmethod
    def _ok(done: bool) -> int:
        return mav2.MAV_RESULT_ACCEPTED if done else mav2.MAV_RESULT_DENIED

    def _cmd_arm(self, p: list[float]) -> int:
        if p[0] >= 0.5:
            return self._ok(self.vehicle.arm())
        return self._ok(self.vehicle.disarm(force=p[1] == FORCE_DISARM_MAGIC))

    def _cmd_takeoff(self, p: list[float]) -> int:
        return self._ok(self.vehicle.takeoff(p[6] if math.isfinite(p[6]) else None))

    def _cmd_mission_start(self, p: list[float]) -> int:
        first = int(p[0]) if math.isfinite(p[0]) and p[0] > 0 else None
        return self._ok(self.vehicle.start_mission(first))

    def _cmd_set_mode(self, p: list[float]) -> int:
        if not math.isfinite(p[0]) or not math.isfinite(p[1]) or not math.isfinite(p[2]):
            return mav2.MAV_RESULT_DENIED
        custom = (int(p[1]) << 16) | (int(p[2]) << 24)  # param2 main mode, param3 sub mode
        return self._apply_custom_mode(int(p[0]), custom)

    def _apply_custom_mode(self, base_mode: int, custom_mode: int) -> int:
        if not base_mode & mav2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return mav2.MAV_RESULT_UNSUPPORTED
        sub = px4_auto_mode(custom_mode)
        mode = None if sub is None else _MODE_OF_SUB.get(sub)
        if mode is None:
            return mav2.MAV_RESULT_UNSUPPORTED
        return self._ok(self.vehicle.set_mode(mode))

    def _cmd_change_speed(self, p: list[float]) -> int:
        item = MissionItem(seq=0, command=MavCmd.DO_CHANGE_SPEED, param1=p[0], param2=p[1])
        self.vehicle.change_speed(item)
        return mav2.MAV_RESULT_ACCEPTED

    def _cmd_set_current(self, p: list[float]) -> int:
        if not math.isfinite(p[0]) or not self.vehicle.set_current(int(p[0])):
            return mav2.MAV_RESULT_DENIED
        self._pending.append(self._mission_current())
        return mav2.MAV_RESULT_ACCEPTED

    def _cmd_message_interval(self, p: list[float]) -> int:
        msgid, interval_us = int(p[0]), p[1]
        stream = self._streams.get(msgid)
        if stream is None or msgid == _ID_HEARTBEAT:
            return mav2.MAV_RESULT_UNSUPPORTED
        if interval_us == 0:
            stream.interval_s = self._defaults[msgid]
        elif interval_us < 0:
            stream.interval_s = 0.0
        else:
            stream.interval_s = interval_us * 1e-6
        stream.next_s = self._last_s
        return mav2.MAV_RESULT_ACCEPTED

    def _cmd_request_message(self, p: list[float]) -> int:
        return self._queue_message(int(p[0]) if math.isfinite(p[0]) else -1)

    def _queue_message(self, msgid: int) -> int:
        if msgid not in self._streams and msgid != _ID_VERSION:
            return mav2.MAV_RESULT_UNSUPPORTED
        self._pending.append(self._make(msgid))
        return mav2.MAV_RESULT_ACCEPTED

    # ---- messages --------------------------------------------------------------------------------

    def _plan_changed(self, mission_type: int) -> None:
        if mission_type == MissionType.MISSION:
            self.vehicle.set_mission(self.mission.plan(MissionType.MISSION))
        elif mission_type == MissionType.FENCE:
            self.vehicle.set_fence(self.mission.plan(MissionType.FENCE))
        self._last_reported_seq = -1  # report the new plan ids at once

    def _make(self, msgid: int) -> mav2.MAVLink_message:
        v = self.vehicle
        cfg = self.config
        if msgid == _ID_HEARTBEAT:
            base = (
                mav2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
                | mav2.MAV_MODE_FLAG_STABILIZE_ENABLED
                | mav2.MAV_MODE_FLAG_GUIDED_ENABLED
                | mav2.MAV_MODE_FLAG_AUTO_ENABLED
                | (mav2.MAV_MODE_FLAG_SAFETY_ARMED if v.armed else 0)
            )
            status = mav2.MAV_STATE_ACTIVE if v.armed else mav2.MAV_STATE_STANDBY
            return mav2.MAVLink_heartbeat_message(
                mav2.MAV_TYPE_QUADROTOR,
                mav2.MAV_AUTOPILOT_GENERIC,
                base,
                custom_mode_of(v.mode),
                status,
                3,
            )
        if msgid == _ID_GPI:
            lat, lon, alt = v.position
            vn, ve, vu = v.velocity_neu_m_s
            hdg = (
                round(math.degrees(math.atan2(ve, vn)) % 360 * 100)
                if math.hypot(vn, ve) > 0.1
                else 65535
            )
            return mav2.MAVLink_global_position_int_message(
                round(v.t_s * 1000) & 0xFFFFFFFF,
                round(lat * 1e7),
                round(lon * 1e7),
                round((cfg.home_alt_m + alt) * 1000),
                round(alt * 1000),
                round(vn * 100),
                round(ve * 100),
                round(-vu * 100),
                hdg % 36000 if hdg != 65535 else hdg,
            )
        if msgid == _ID_MISSION_CURRENT:
            return self._mission_current()
        if msgid == _ID_EXT_STATE:
            if v.landed and not v.armed:
                landed = mav2.MAV_LANDED_STATE_ON_GROUND
            elif v.mode is FlightMode.TAKEOFF:
                landed = mav2.MAV_LANDED_STATE_TAKEOFF
            elif v.mode is FlightMode.LAND:
                landed = mav2.MAV_LANDED_STATE_LANDING
            else:
                landed = (
                    mav2.MAV_LANDED_STATE_ON_GROUND if v.landed else mav2.MAV_LANDED_STATE_IN_AIR
                )
            return mav2.MAVLink_extended_sys_state_message(mav2.MAV_VTOL_STATE_UNDEFINED, landed)
        if msgid == _ID_HOME:
            return mav2.MAVLink_home_position_message(
                round(cfg.home_lat_deg * 1e7),
                round(cfg.home_lon_deg * 1e7),
                round(cfg.home_alt_m * 1000),
                0.0,
                0.0,
                0.0,
                [1.0, 0.0, 0.0, 0.0],
                0.0,
                0.0,
                0.0,
            )
        if msgid == _ID_VERSION:
            return mav2.MAVLink_autopilot_version_message(
                CAPABILITIES,
                0x01000000,
                0,
                0,
                0,
                [0] * 8,
                [0] * 8,
                [0] * 8,
                0,
                0,
                0x53494D0000000000 | self.sysid,  # "SIM" + sysid: a stable, per-vehicle uid
            )
        raise ValueError(f"no message {msgid}")

    def _mission_current(self) -> mav2.MAVLink_message:
        v = self.vehicle
        self._last_reported_seq = v.current_seq
        total = len(v.mission) if v.mission else 0xFFFF  # UINT16_MAX: no mission on the vehicle
        return MissionCurrentMsg(
            v.current_seq,
            total,
            int(v.mission_state),
            1 if v.mode is FlightMode.MISSION else 2,
            self.mission.plan_id(MissionType.MISSION),
            self.mission.plan_id(MissionType.FENCE),
            self.mission.plan_id(MissionType.RALLY),
        )


__all__ = ["CAPABILITIES", "COMPONENT_ID", "PX4_SUB_MODE", "SimAutopilot", "custom_mode_of"]
