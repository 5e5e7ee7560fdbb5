"""MAVLink 2 wire helpers the vehicle needs beyond what pymavlink 2.4.x generates.

pymavlink 2.4.50's ``common`` dialect predates the plan-id extension fields of the current
common.xml: ``MISSION_COUNT.opaque_id``, ``MISSION_ACK.opaque_id`` and
``MISSION_CURRENT.mission_id / fence_id / rally_points_id`` (all ``uint32``). Extension fields are
serialised after the base payload in XML order and are not part of CRC_EXTRA, so the subclasses
below only append them to the payload pymavlink packs; receivers that do not know them (older
pymavlink, MAVProxy) truncate them away. :func:`opaque_id_of` and :func:`mission_current_ids`
read them back from a received frame (pymavlink's decoder drops them).

:func:`encode` packs one message into one datagram with a link's own :class:`mav2.MAVLink` (its
sequence number and optional signing state), never the ``mavutil.mavlink`` global.
"""

from __future__ import annotations

import struct
from typing import NamedTuple

from pymavlink.dialects.v20 import common as mav2

# One frame splitter for both ends of the link (re-exported for sim_vehicle.link).
from gcqap_mission.mavlink.codec import split_frames

_HEADER_LEN_V2 = 10
_MAGIC_V2 = 0xFD
_U32 = struct.Struct("<I")
_U32X3 = struct.Struct("<III")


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


def _payload(msg: mav2.MAVLink_message, full_len: int) -> bytes:
    """The received payload of ``msg``, zero-extended to ``full_len`` (MAVLink 2 trims zeros)."""
    buf = bytes(msg.get_msgbuf())
    if not buf or buf[0] != _MAGIC_V2:
        return bytes(full_len)
    mlen = buf[1]
    payload = buf[_HEADER_LEN_V2 : _HEADER_LEN_V2 + mlen]
    return payload + bytes(max(0, full_len - len(payload)))


def opaque_id_of(msg: mav2.MAVLink_message) -> int:
    """The ``opaque_id`` extension of a received MISSION_COUNT or MISSION_ACK (0 if absent)."""
    if isinstance(msg, MissionCountMsg | MissionAckMsg):
        return int(msg.opaque_id)
    base = msg.unpacker.size
    return int(_U32.unpack_from(_payload(msg, base + _U32.size), base)[0])


def mission_current_ids(msg: mav2.MAVLink_message) -> PlanIds:
    """The plan-id extensions of a received MISSION_CURRENT (zeros if absent)."""
    if isinstance(msg, MissionCurrentMsg):
        return PlanIds(msg.mission_id, msg.fence_id, msg.rally_points_id)
    base = msg.unpacker.size
    return PlanIds(*_U32X3.unpack_from(_payload(msg, base + _U32X3.size), base))


def encode(mav: mav2.MAVLink, msg: mav2.MAVLink_message) -> bytes:
    """Pack ``msg`` as one MAVLink 2 frame from ``mav``'s system/component, then bump its seq."""
    frame = msg.pack(mav)
    mav.seq = (mav.seq + 1) % 256
    return frame


__all__ = [
    "MissionAckMsg",
    "MissionCountMsg",
    "MissionCurrentMsg",
    "PlanIds",
    "encode",
    "mission_current_ids",
    "opaque_id_of",
    "split_frames",
]
