"""The only pymavlink importer: protocol events and :class:`MissionItem` <-> MAVLink 2 bytes.

Besides the mission protocol: commands out (COMMAND_LONG: DO_SET_MISSION_CURRENT and any
:class:`~gcqap_mission.mavlink.messages.Command`), COMMAND_ACK and MISSION_CURRENT (with its plan-id
extensions) in; the parameter protocol's PARAM_REQUEST_READ / PARAM_REQUEST_LIST out, PARAM_VALUE
in (:mod:`gcqap_mission.mavlink.params`); and the vehicle's telemetry in (HEARTBEAT,
GLOBAL_POSITION_INT, MISSION_ITEM_REACHED, STATUSTEXT, EXTENDED_SYS_STATE:
:mod:`gcqap_mission.mavlink.messages`). The ground station of the service and the simulated
vehicles use the same codec, so every MAVLink byte of the project goes through here.

One :class:`Codec` per link owns one ``mav2.MAVLink`` (its sequence number and signing state);
nothing here touches ``mavutil`` globals or environment variables.

Plan ids: pymavlink 2.4.x's ``common`` dialect predates the ``opaque_id`` extension of
``MISSION_COUNT`` and ``MISSION_ACK`` (uint32, after ``mission_type``) and the ``mission_id``,
``fence_id``, ``rally_points_id`` extensions of ``MISSION_CURRENT``. Extensions follow the base
payload in XML order and are not covered by CRC_EXTRA, so :class:`MissionCountMsg`,
:class:`MissionAckMsg` and :class:`MissionCurrentMsg` append them when packing and
:func:`opaque_id_of` / :func:`mission_current_ids` read them back from the raw frame; peers that do
not know the fields truncate them away.

Signing (MAVLink 2, 32-byte key; :mod:`gcqap_mission.mavlink.signing`): outgoing frames are
signed with the key, our link id and a timestamp in 10 us units since 2015-01-01 that follows the
wall clock (raised to it before every frame, never lowered, so it stays strictly increasing; a
timestamp that only counted frames would fall behind by the link's uptime and peers would drop the
stream as stale after a minute). Incoming frames must carry a valid, fresh signature unless their
message name is in ``allow_unsigned`` and they come unsigned. The signature is checked by the
:class:`~gcqap_mission.mavlink.signing.SignatureGuard` the simulated vehicles use too, *before*
pymavlink sees the frame (it parses with a key-less ``mav2.MAVLink``): pymavlink records a
stream's timestamp before it compares the signature, so one forged frame with a far-future
timestamp would otherwise block that stream; a correctly signed frame more than
:data:`~gcqap_mission.mavlink.signing.FUTURE_SLACK_TICKS` (one minute) ahead of our clock is
dropped too, or it would become the stream's floor.
"""

from __future__ import annotations

import logging
import struct
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

from pymavlink.dialects.v20 import common as mav2

from gcqap_mission.errors import ConfigError
from gcqap_mission.mavlink.messages import (
    Command,
    ExtendedSysState,
    GlobalPosition,
    Heartbeat,
    ItemReached,
    StatusText,
    TelemetryEvent,
)
from gcqap_mission.mavlink.params import ParamRequestList, ParamRequestRead, ParamValue
from gcqap_mission.mavlink.protocol import (
    Ack,
    ClearAll,
    CommandAck,
    Count,
    Current,
    CurrentEvent,
    ItemInt,
    MissionEvent,
    RequestInt,
    RequestList,
    SetCurrent,
)
from gcqap_mission.mavlink.signing import (
    FUTURE_SLACK_TICKS,
    MAGIC_V2,
    SIGNATURE_BLOCK_LEN,
    SignatureGuard,
    Signing,
    Verdict,
    signing_timestamp_at,
    signing_timestamp_now,
)
from gcqap_mission.mission.items import MavCmd, MissionItem

_log = logging.getLogger(__name__)

_HEADER_V2 = 10
_U32 = struct.Struct("<I")
_U32X3 = struct.Struct("<III")
_STATUSTEXT_LEN = 50  # STATUSTEXT.text: char[50], after the uint8 severity

GCS_SYSTEM_ID = 255  # conventional ground-station system id
GCS_COMPONENT_ID = mav2.MAV_COMP_ID_MISSIONPLANNER  # 190, what MAVSDK/QGC use
AUTOPILOT_COMPONENT_ID = mav2.MAV_COMP_ID_AUTOPILOT1  # 1


@dataclass(frozen=True, slots=True, kw_only=True)
class Other:
    """Any other message (telemetry...): only its name; it shows that the sender is alive."""

    name: str


@dataclass(frozen=True, slots=True, kw_only=True)
class Received:
    """One decoded frame with its addressing (``target_*`` None for broadcast-only messages)."""

    src_system: int
    src_component: int
    target_system: int | None
    target_component: int | None
    event: MissionEvent | CurrentEvent | ParamValue | TelemetryEvent | Other
    signed: bool


def message_id(name: str) -> int:
    """The MAVLink message id of ``name`` (e.g. ``"HEARTBEAT"``: 0; ConfigError if unknown)."""
    msgid = getattr(mav2, f"MAVLINK_MSG_ID_{name.upper()}", None)
    if msgid is None:
        raise ConfigError(f"unknown MAVLink message {name!r}", field="message")
    return int(msgid)


class MissionCountMsg(mav2.MAVLink_mission_count_message):
    """MISSION_COUNT with the ``opaque_id`` extension (the plan id of the counted plan)."""

    def __init__(
        self,
        target_system: int,
        target_component: int,
        count: int,
        mission_type: int = 0,
        opaque_id: int = 0,
    ) -> None:
        super().__init__(target_system, target_component, count, mission_type)
        self.opaque_id = opaque_id
        self._fieldnames = [*mav2.MAVLink_mission_count_message.fieldnames, "opaque_id"]

    def pack(self, mav: mav2.MAVLink, force_mavlink1: bool = False) -> bytes:
        base = self.unpacker.pack(
            self.count, self.target_system, self.target_component, self.mission_type
        )
        return self._pack(mav, self.crc_extra, base + _U32.pack(self.opaque_id), force_mavlink1)


class MissionAckMsg(mav2.MAVLink_mission_ack_message):
    """MISSION_ACK with the ``opaque_id`` extension (the new plan id on an accepted upload)."""

    def __init__(
        self,
        target_system: int,
        target_component: int,
        type: int,  # noqa: A002 - the MAVLink field name
        mission_type: int = 0,
        opaque_id: int = 0,
    ) -> None:
        super().__init__(target_system, target_component, type, mission_type)
        self.opaque_id = opaque_id
        self._fieldnames = [*mav2.MAVLink_mission_ack_message.fieldnames, "opaque_id"]

    def pack(self, mav: mav2.MAVLink, force_mavlink1: bool = False) -> bytes:
        base = self.unpacker.pack(
            self.target_system, self.target_component, self.type, self.mission_type
        )
        return self._pack(mav, self.crc_extra, base + _U32.pack(self.opaque_id), force_mavlink1)


class MissionCurrentMsg(mav2.MAVLink_mission_current_message):
    """MISSION_CURRENT with the ``mission_id``, ``fence_id`` and ``rally_points_id`` extensions."""

    def __init__(
        self,
        seq: int,
        total: int = 0,
        mission_state: int = 0,
        mission_mode: int = 0,
        mission_id: int = 0,
        fence_id: int = 0,
        rally_points_id: int = 0,
    ) -> None:
        super().__init__(seq, total, mission_state, mission_mode)
        self.mission_id = mission_id
        self.fence_id = fence_id
        self.rally_points_id = rally_points_id
        self._fieldnames = [
            *mav2.MAVLink_mission_current_message.fieldnames,
            "mission_id",
            "fence_id",
            "rally_points_id",
        ]

    def pack(self, mav: mav2.MAVLink, force_mavlink1: bool = False) -> bytes:
        base = self.unpacker.pack(self.seq, self.total, self.mission_state, self.mission_mode)
        ids = _U32X3.pack(self.mission_id, self.fence_id, self.rally_points_id)
        return self._pack(mav, self.crc_extra, base + ids, force_mavlink1)


class PlanIds(NamedTuple):
    """The three plan ids a MISSION_CURRENT carries."""

    mission_id: int
    fence_id: int
    rally_points_id: int


def _payload(frame: bytes, full_len: int) -> bytes:
    """The payload of a v2 ``frame``, zero-extended to ``full_len`` (MAVLink 2 trims zeros)."""
    if not frame or frame[0] != MAGIC_V2:
        return bytes(full_len)
    payload = frame[_HEADER_V2 : _HEADER_V2 + frame[1]]
    return payload + bytes(max(0, full_len - len(payload)))


def opaque_id_of(msg: mav2.MAVLink_message) -> int:
    """The ``opaque_id`` extension of a received MISSION_COUNT or MISSION_ACK (0 if absent)."""
    if isinstance(msg, MissionCountMsg | MissionAckMsg):
        return int(msg.opaque_id)
    base = msg.unpacker.size
    return int(_U32.unpack_from(_payload(bytes(msg.get_msgbuf()), base + _U32.size), base)[0])


def mission_current_ids(msg: mav2.MAVLink_message) -> PlanIds:
    """The plan-id extensions of a received MISSION_CURRENT (zeros if absent)."""
    if isinstance(msg, MissionCurrentMsg):
        return PlanIds(msg.mission_id, msg.fence_id, msg.rally_points_id)
    base = msg.unpacker.size
    return PlanIds(*_U32X3.unpack_from(_payload(bytes(msg.get_msgbuf()), base + _U32X3.size), base))


def pack_frame(
    mav: mav2.MAVLink, msg: mav2.MAVLink_message, *, unix_s: float | None = None
) -> bytes:
    """``msg`` as one MAVLink 2 frame from ``mav``'s system/component, then ``mav``'s sequence
    number moved on. With ``unix_s`` (a signing link's wall clock), the outgoing signing timestamp
    is first raised to it (never lowered: it stays strictly increasing)."""
    if unix_s is not None:
        now = signing_timestamp_at(unix_s)
        if now > mav.signing.timestamp:
            mav.signing.timestamp = now
    frame = bytes(msg.pack(mav))
    mav.seq = (mav.seq + 1) % 256
    return frame


def split_frames(datagram: bytes) -> list[bytes]:
    """The whole MAVLink frames of a datagram (v2 and v1), in order; stops at garbage."""
    frames: list[bytes] = []
    i = 0
    while i + 2 <= len(datagram):
        magic = datagram[i]
        if magic == MAGIC_V2:
            if i + _HEADER_V2 > len(datagram):
                break
            signed = datagram[i + 2] & mav2.MAVLINK_IFLAG_SIGNED
            size = _HEADER_V2 + datagram[i + 1] + 2 + (SIGNATURE_BLOCK_LEN if signed else 0)
        elif magic == mav2.PROTOCOL_MARKER_V1:
            size = 6 + datagram[i + 1] + 2
        else:
            break
        if i + size > len(datagram):
            break
        frames.append(datagram[i : i + size])
        i += size
    return frames


def _extension_u32(frame: bytes, base_size: int) -> int:
    """The uint32 extension right after a v2 frame's ``base_size``-byte payload (0 if trimmed)."""
    return int(_U32.unpack_from(_payload(frame, base_size + _U32.size), base_size)[0])


def _statustext(frame: bytes) -> str:
    """STATUSTEXT's text, read as UTF-8 from the frame (pymavlink decodes it byte by byte)."""
    raw = _payload(frame, 1 + _STATUSTEXT_LEN)[1 : 1 + _STATUSTEXT_LEN]
    return raw.split(b"\x00", 1)[0].decode("utf-8", "replace")


def _command_long(
    ts: int, tc: int, command: int, params: tuple[float, ...], confirmation: int
) -> mav2.MAVLink_message:
    p = [*params, *([0.0] * (7 - len(params)))]
    return mav2.MAVLink_command_long_message(ts, tc, command, confirmation, *p)


def item_to_message(
    item: MissionItem, *, target_system: int, target_component: int
) -> mav2.MAVLink_message:
    """The pymavlink MISSION_ITEM_INT of ``item`` (for tests and peers)."""
    return mav2.MAVLink_mission_item_int_message(
        target_system,
        target_component,
        item.seq,
        item.frame,
        item.command,
        item.current,
        item.autocontinue,
        item.param1,
        item.param2,
        item.param3,
        item.param4,
        item.x,
        item.y,
        item.z,
        item.mission_type,
    )


def item_from_message(msg: mav2.MAVLink_message) -> MissionItem:
    """Our :class:`MissionItem` from a pymavlink MISSION_ITEM_INT."""
    return MissionItem(
        seq=msg.seq,
        command=msg.command,
        frame=msg.frame,
        param1=msg.param1,
        param2=msg.param2,
        param3=msg.param3,
        param4=msg.param4,
        x=msg.x,
        y=msg.y,
        z=msg.z,
        mission_type=msg.mission_type,
        current=msg.current,
        autocontinue=msg.autocontinue,
    )


class Codec:
    """Encoder/decoder of one MAVLink 2 link (own sequence numbers and signing state).

    Args:
        system_id: Our system id (255 for a GCS by convention).
        component_id: Our component id (190, MAV_COMP_ID_MISSIONPLANNER).
        signing: Sign outgoing and require signed incoming frames; None = no signing.
        wall_clock: Unix time in seconds, for signing timestamps (injected for tests).
    """

    def __init__(
        self,
        *,
        system_id: int = GCS_SYSTEM_ID,
        component_id: int = GCS_COMPONENT_ID,
        signing: Signing | None = None,
        wall_clock: Callable[[], float] = time.time,
    ) -> None:
        if not 1 <= system_id <= 255:
            raise ConfigError(f"system id {system_id} not in 1..255", field="system_id")
        if not 0 <= component_id <= 255:
            raise ConfigError(f"component id {component_id} not in 0..255", field="component_id")
        self.system_id = system_id
        self.component_id = component_id
        self._mav = mav2.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
        # Frames are parsed without a key: the guard has judged their signatures already.
        self._rx = mav2.MAVLink(None)
        self._rx.robust_parsing = True
        self._signing = signing
        self._guard: SignatureGuard | None = None
        self._wall_clock = wall_clock
        self.rejected = 0  # frames dropped: bad or missing signature, MAVLink 1, undecodable
        if signing is not None:
            s = self._mav.signing
            s.secret_key = signing.key
            s.link_id = signing.link_id
            s.timestamp = (
                signing.initial_timestamp
                if signing.initial_timestamp is not None
                else signing_timestamp_at(wall_clock())
            )
            s.sign_outgoing = True
            allowed = frozenset(message_id(name) for name in signing.allow_unsigned)
            self._guard = SignatureGuard(signing.key, allow_ids=allowed, wall_clock=wall_clock)

    # --- encoding -------------------------------------------------------------------------

    @property
    def outgoing_timestamp(self) -> int:
        """The signing timestamp the next outgoing frame carries (0 without signing)."""
        return int(self._mav.signing.timestamp) if self._signing is not None else 0

    def _pack(self, msg: mav2.MAVLink_message) -> bytes:
        unix_s = self._wall_clock() if self._signing is not None else None
        return pack_frame(self._mav, msg, unix_s=unix_s)

    def encode(
        self,
        event: MissionEvent | SetCurrent | Command | ParamRequestRead | ParamRequestList,
        *,
        target_system: int,
        target_component: int,
    ) -> bytes:
        """One MAVLink 2 frame carrying ``event`` to ``target_system``/``target_component``."""
        ts, tc = target_system, target_component
        msg: mav2.MAVLink_message
        if isinstance(event, SetCurrent):
            params = (float(event.seq),)  # param2 0: keep the mission's state
            msg = _command_long(ts, tc, MavCmd.DO_SET_MISSION_CURRENT, params, event.confirmation)
        elif isinstance(event, Command):
            msg = _command_long(ts, tc, event.command, event.params, event.confirmation)
        elif isinstance(event, Count):
            msg = MissionCountMsg(ts, tc, event.count, event.mission_type, event.opaque_id)
        elif isinstance(event, Ack):
            msg = MissionAckMsg(ts, tc, event.result, event.mission_type, event.opaque_id)
        elif isinstance(event, ItemInt):
            msg = item_to_message(event.item, target_system=ts, target_component=tc)
        elif isinstance(event, RequestInt):
            msg = mav2.MAVLink_mission_request_int_message(ts, tc, event.seq, event.mission_type)
        elif isinstance(event, RequestList):
            msg = mav2.MAVLink_mission_request_list_message(ts, tc, event.mission_type)
        elif isinstance(event, ClearAll):
            msg = mav2.MAVLink_mission_clear_all_message(ts, tc, event.mission_type)
        elif isinstance(event, ParamRequestRead):  # by name: param_index -1
            msg = mav2.MAVLink_param_request_read_message(ts, tc, event.name.encode("ascii"), -1)
        elif isinstance(event, ParamRequestList):
            msg = mav2.MAVLink_param_request_list_message(ts, tc)
        else:
            raise TypeError(f"cannot encode {event!r}")
        return self._pack(msg)

    def heartbeat(self) -> bytes:
        """A ground-station HEARTBEAT (MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID, active)."""
        return self._pack(
            mav2.MAVLink_heartbeat_message(
                mav2.MAV_TYPE_GCS, mav2.MAV_AUTOPILOT_INVALID, 0, 0, mav2.MAV_STATE_ACTIVE, 3
            )
        )

    # --- decoding -------------------------------------------------------------------------

    def _accepts(self, frame: bytes, *, signed: bool) -> bool:
        """Whether the guard lets ``frame`` through: a good, fresh signature, or none at all on
        a message of the allow-list (a signed frame must carry a good one: a forgery of an
        allowed message is still a forgery)."""
        if self._guard is None:
            return True
        verdict = self._guard.check(frame)
        return verdict is Verdict.SIGNED or (verdict is Verdict.ALLOWED and not signed)

    def decode(self, datagram: bytes) -> list[Received]:
        """The messages in ``datagram``: mission events, heartbeats, and :class:`Other` for the rest.

        Dropped (and counted in :attr:`rejected`): MAVLink 1 frames (they lose mission_type), frames
        with a bad CRC, and, with signing on, unsigned, wrongly signed, replayed or far-future
        frames (pymavlink passes unsigned frames of unknown message ids through even with a key,
        "UNKNOWN_n": the guard does not, or a stranger could make a silent vehicle look alive).
        """
        out: list[Received] = []
        for frame in split_frames(datagram):
            if frame[0] != MAGIC_V2:
                self.rejected += 1
                continue
            signed = bool(frame[2] & mav2.MAVLINK_IFLAG_SIGNED)
            if not self._accepts(frame, signed=signed):
                self.rejected += 1
                continue
            try:
                msgs = self._rx.parse_buffer(frame) or []
            except mav2.MAVError:
                msgs = []
            for msg in msgs:
                if msg.get_type() == "BAD_DATA":
                    self.rejected += 1
                    continue
                out.append(self._received(msg, frame, signed))
        return out

    def _received(self, msg: mav2.MAVLink_message, frame: bytes, signed: bool) -> Received:
        kind = msg.get_type()
        event: MissionEvent | CurrentEvent | ParamValue | TelemetryEvent | Other
        if kind == "MISSION_COUNT":
            opaque = _extension_u32(frame, msg.unpacker.size)
            event = Count(count=msg.count, mission_type=msg.mission_type, opaque_id=opaque)
        elif kind == "MISSION_ACK":
            opaque = _extension_u32(frame, msg.unpacker.size)
            event = Ack(result=msg.type, mission_type=msg.mission_type, opaque_id=opaque)
        elif kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            event = RequestInt(seq=msg.seq, mission_type=msg.mission_type)
        elif kind == "MISSION_ITEM_INT":
            event = ItemInt(item=item_from_message(msg))
        elif kind == "MISSION_REQUEST_LIST":
            event = RequestList(mission_type=msg.mission_type)
        elif kind == "MISSION_CLEAR_ALL":
            event = ClearAll(mission_type=msg.mission_type)
        elif kind == "COMMAND_ACK":
            event = CommandAck(command=msg.command, result=msg.result)
        elif kind == "MISSION_CURRENT":  # its plan-id extensions follow what pymavlink knows
            size = msg.unpacker.size
            ids = PlanIds(*_U32X3.unpack_from(_payload(frame, size + _U32X3.size), size))
            event = Current(
                seq=msg.seq,
                total=msg.total,
                mission_state=msg.mission_state,
                mission_mode=msg.mission_mode,
                mission_id=ids.mission_id,
                fence_id=ids.fence_id,
                rally_points_id=ids.rally_points_id,
            )
        elif kind == "PARAM_VALUE":  # as sent: the limit parameters are REAL32 on PX4 and ArduPilot
            event = ParamValue(
                name=msg.param_id,
                value=float(msg.param_value),
                param_type=msg.param_type,
                count=msg.param_count,
                index=msg.param_index,
            )
        elif kind == "HEARTBEAT":
            event = Heartbeat(
                type=msg.type,
                autopilot=msg.autopilot,
                system_status=msg.system_status,
                base_mode=msg.base_mode,
                custom_mode=msg.custom_mode,
            )
        elif kind == "GLOBAL_POSITION_INT":
            event = GlobalPosition(
                time_boot_ms=msg.time_boot_ms,
                lat_e7=msg.lat,
                lon_e7=msg.lon,
                alt_mm=msg.alt,
                relative_alt_mm=msg.relative_alt,
                vx_cm_s=msg.vx,
                vy_cm_s=msg.vy,
                vz_cm_s=msg.vz,
                hdg_cdeg=msg.hdg,
            )
        elif kind == "MISSION_ITEM_REACHED":
            event = ItemReached(seq=msg.seq)
        elif kind == "STATUSTEXT":
            event = StatusText(severity=msg.severity, text=_statustext(frame))
        elif kind == "EXTENDED_SYS_STATE":
            event = ExtendedSysState(vtol_state=msg.vtol_state, landed_state=msg.landed_state)
        else:
            event = Other(name=kind)
        return Received(
            src_system=msg.get_srcSystem(),
            src_component=msg.get_srcComponent(),
            target_system=getattr(msg, "target_system", None),
            target_component=getattr(msg, "target_component", None),
            event=event,
            signed=signed,
        )


__all__ = [
    "AUTOPILOT_COMPONENT_ID",
    "FUTURE_SLACK_TICKS",
    "GCS_COMPONENT_ID",
    "GCS_SYSTEM_ID",
    "Codec",
    "MissionAckMsg",
    "MissionCountMsg",
    "MissionCurrentMsg",
    "Other",
    "PlanIds",
    "Received",
    "Signing",
    "item_from_message",
    "item_to_message",
    "message_id",
    "mission_current_ids",
    "opaque_id_of",
    "pack_frame",
    "signing_timestamp_at",
    "signing_timestamp_now",
    "split_frames",
]
