"""Telemetry and commands on a vehicle link, sans-IO: MAVLink 2 frames <-> a few messages.

The library's codec (:mod:`gcqap_mission.mavlink.codec`) decodes the mission protocol and
reports every other message by name only, and it encodes no commands. The service needs a
vehicle's state (HEARTBEAT mode and armed flag, GLOBAL_POSITION_INT, MISSION_CURRENT with the
plan ids, MISSION_ITEM_REACHED, STATUSTEXT, EXTENDED_SYS_STATE), COMMAND_LONG out and COMMAND_ACK
in. ``api`` may not import pymavlink (the import contracts pin it to the codec), so the frames of
these few messages are packed and parsed here from common.xml's layouts (fields by size, then
extensions in XML order; CRC-16/MCRF4XX seeded with CRC_EXTRA; MAVLink 2 truncates trailing zero
bytes). ``tests/api/test_api_telemetry.py`` checks every layout against pymavlink.

Signing: with a key, outgoing frames are signed (our own ``link_id``, so our timestamps never
collide with the mission client's stream) and incoming frames without a valid signature, or
replayed (timestamp not newer than the stream's last), are dropped.
"""

from __future__ import annotations

import hashlib
import struct
import time
from dataclasses import dataclass

MAGIC_V2 = 0xFD
HEADER_LEN = 10
SIGNATURE_LEN = 13
SIGNED_FLAG = 0x01
EPOCH_2015_S = 1_420_070_400
AUTOPILOT_COMPONENT = 1

# msgid: (CRC_EXTRA, struct format of the full payload with extensions)
HEARTBEAT, GLOBAL_POSITION_INT, MISSION_CURRENT = 0, 33, 42
MISSION_ITEM_REACHED, COMMAND_LONG, COMMAND_ACK = 46, 76, 77
EXTENDED_SYS_STATE, STATUSTEXT = 245, 253
LAYOUTS: dict[int, tuple[int, struct.Struct]] = {
    HEARTBEAT: (50, struct.Struct("<IBBBBB")),
    GLOBAL_POSITION_INT: (104, struct.Struct("<IiiiihhhH")),
    MISSION_CURRENT: (28, struct.Struct("<HHBBIII")),
    MISSION_ITEM_REACHED: (11, struct.Struct("<H")),
    COMMAND_LONG: (152, struct.Struct("<fffffffHBBB")),
    COMMAND_ACK: (143, struct.Struct("<HBBiBB")),
    EXTENDED_SYS_STATE: (130, struct.Struct("<BB")),
    STATUSTEXT: (83, struct.Struct("<B50sHB")),
}

MAV_MODE_FLAG_SAFETY_ARMED = 0x80
NO_MISSION_TOTAL = 0xFFFF  # MISSION_CURRENT.total (UINT16_MAX): no mission on the vehicle
MAV_CMD_NAV_RETURN_TO_LAUNCH = 20
MAV_CMD_NAV_LAND = 21
MAV_CMD_DO_SET_MODE = 176
MAV_CMD_MISSION_START = 300
MAV_CMD_COMPONENT_ARM_DISARM = 400
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 0x01

#: PX4's custom_mode convention (main mode << 16 | sub mode << 24), what the simulated vehicles
#: and PX4 report: AUTO (4) with sub modes.
PX4_AUTO = 4
PX4_AUTO_SUB = {2: "takeoff", 3: "hold", 4: "mission", 5: "rtl", 6: "land"}
PX4_SUB_OF = {name: sub for sub, name in PX4_AUTO_SUB.items()}
LANDED_STATES = {0: "undefined", 1: "on_ground", 2: "in_air", 3: "takeoff", 4: "landing"}
MAV_RESULTS = {0: "accepted", 1: "temporarily_rejected", 2: "denied", 3: "unsupported",
               4: "failed", 5: "in_progress", 6: "cancelled"}  # fmt: skip


def x25(data: bytes, crc: int = 0xFFFF) -> int:
    for b in data:
        tmp = (b ^ (crc & 0xFF)) & 0xFF
        tmp = (tmp ^ (tmp << 4)) & 0xFF
        crc = ((crc >> 8) ^ (tmp << 8) ^ (tmp << 3) ^ (tmp >> 4)) & 0xFFFF
    return crc


def mode_name(custom_mode: int) -> str:
    main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
    if main == PX4_AUTO and sub in PX4_AUTO_SUB:
        return PX4_AUTO_SUB[sub]
    return f"custom {custom_mode:#x}"


@dataclass(frozen=True, slots=True)
class Message:
    """One parsed frame: its msgid, source and unpacked payload fields (a tuple)."""

    msgid: int
    src_system: int
    src_component: int
    fields: tuple[object, ...]


class TelemetryCodec:
    """Parse the messages of :data:`LAYOUTS` out of datagrams; pack COMMAND_LONG.

    Args:
        system_id, component_id: Ours (a ground station: 255 / 190).
        key: 32-byte signing key, or None for an unsigned link.
        link_id: The link id of our signatures.
    """

    def __init__(
        self, *, system_id: int = 255, component_id: int = 190, key: bytes | None = None,
        link_id: int = 1,
    ) -> None:  # fmt: skip
        self.system_id, self.component_id = system_id, component_id
        self.key, self.link_id = key, link_id
        self._seq = 0
        self._timestamp = 0
        self._last_seen: dict[tuple[int, int, int], int] = {}
        self.rejected = 0

    # --- out -----------------------------------------------------------------------------------
    def _next_timestamp(self) -> int:
        now = int((time.time() - EPOCH_2015_S) * 100_000)
        self._timestamp = max(self._timestamp + 1, now)
        return self._timestamp

    def pack(self, msgid: int, *values: object) -> bytes:
        crc_extra, layout = LAYOUTS[msgid]
        payload = layout.pack(*values).rstrip(b"\x00") or b"\x00"
        flags = SIGNED_FLAG if self.key is not None else 0
        header = struct.pack(
            "<BBBBBBBHB", MAGIC_V2, len(payload), flags, 0, self._seq, self.system_id,
            self.component_id, msgid & 0xFFFF, msgid >> 16,
        )  # fmt: skip
        self._seq = (self._seq + 1) & 0xFF
        crc = x25(bytes([crc_extra]), x25(header[1:] + payload))
        frame = header + payload + struct.pack("<H", crc)
        if self.key is not None:
            ts = self._next_timestamp()
            block = bytes([self.link_id]) + ts.to_bytes(6, "little")
            frame += block + hashlib.sha256(self.key + frame + block).digest()[:6]
        return frame

    def command_long(
        self, target_system: int, command: int, params: tuple[float, ...] = (),
        *, confirmation: int = 0, target_component: int = AUTOPILOT_COMPONENT,
    ) -> bytes:  # fmt: skip
        p = [*params, *([0.0] * (7 - len(params)))]
        return self.pack(COMMAND_LONG, *p, command, target_system, target_component, confirmation)

    # --- in ------------------------------------------------------------------------------------
    def _signature_ok(self, frame: bytes) -> bool:
        assert self.key is not None
        body, block = frame[:-SIGNATURE_LEN], frame[-SIGNATURE_LEN:]
        if hashlib.sha256(self.key + body + block[:7]).digest()[:6] != block[7:]:
            return False
        ts = int.from_bytes(block[1:7], "little")
        stream = (block[0], frame[5], frame[6])
        if ts <= self._last_seen.get(stream, -1):
            return False  # a replay
        self._last_seen[stream] = ts
        return True

    def parse(self, datagram: bytes) -> list[Message]:
        """The known messages in ``datagram`` (others, and frames that fail CRC or signature,
        are skipped)."""
        out: list[Message] = []
        i = 0
        while i + HEADER_LEN + 2 <= len(datagram):
            if datagram[i] != MAGIC_V2:
                i += 1
                continue
            length, flags = datagram[i + 1], datagram[i + 2]
            end = i + HEADER_LEN + length + 2 + (SIGNATURE_LEN if flags & SIGNED_FLAG else 0)
            if end > len(datagram):
                break
            frame = datagram[i:end]
            i = end
            msgid = frame[7] | frame[8] << 8 | frame[9] << 16
            layout = LAYOUTS.get(msgid)
            if layout is None:
                continue
            crc_extra, fmt = layout
            body_end = HEADER_LEN + length
            crc = x25(bytes([crc_extra]), x25(frame[1:body_end]))
            if struct.unpack_from("<H", frame, body_end)[0] != crc:
                self.rejected += 1
                continue
            if self.key is not None and (not flags & SIGNED_FLAG or not self._signature_ok(frame)):
                self.rejected += 1
                continue
            payload = frame[HEADER_LEN:body_end].ljust(fmt.size, b"\x00")[: fmt.size]
            out.append(Message(msgid, frame[5], frame[6], fmt.unpack(payload)))
        return out


__all__ = [
    "LANDED_STATES",
    "LAYOUTS",
    "MAV_RESULTS",
    "PX4_AUTO",
    "PX4_SUB_OF",
    "Message",
    "TelemetryCodec",
    "mode_name",
    "x25",
]
