"""A second, independent mission reader: raw pymavlink over its own UDP socket (not our client).

The campaign checks what a vehicle holds with this reader, so a bug in our client cannot hide a bad
plan. It runs in a thread (blocking socket) and retries each request on its own timer.
"""

from __future__ import annotations

import asyncio
import socket
import time

from pymavlink.dialects.v20 import common as mav2

from gcqap_mission.errors import MissionTimeout
from gcqap_mission.mavlink.codec import item_from_message
from gcqap_mission.mission.items import MissionItem

HOST = "127.0.0.1"


def read_plan_blocking(
    port: int,
    mission_type: int,
    *,
    sysid: int = 1,
    key: bytes | None = None,
    timeout_s: float = 20.0,
    retry_s: float = 0.1,
) -> tuple[MissionItem, ...]:
    """The vehicle's plan of ``mission_type``, read item by item; MissionTimeout past ``timeout_s``."""
    mav = mav2.MAVLink(None, srcSystem=254, srcComponent=mav2.MAV_COMP_ID_MISSIONPLANNER)
    if key is not None:
        mav.signing.secret_key = key
        mav.signing.sign_outgoing = True
        mav.signing.link_id = 9
        mav.signing.timestamp = int((time.time() - 1_420_070_400) * 100_000)
    parser = mav2.MAVLink(None)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind((HOST, 0))
    deadline = time.monotonic() + timeout_s

    def send(msg: mav2.MAVLink_message) -> None:
        if key is not None:
            now = int((time.time() - 1_420_070_400) * 100_000)
            mav.signing.timestamp = max(mav.signing.timestamp, now)
        sock.sendto(msg.pack(mav), (HOST, port))

    def wait(kind: str, pred: object = None) -> mav2.MAVLink_message | None:
        end = min(deadline, time.monotonic() + retry_s)
        while (left := end - time.monotonic()) > 0:
            sock.settimeout(left)
            try:
                data, _ = sock.recvfrom(65535)
            except TimeoutError:
                return None
            for msg in parser.parse_buffer(data) or []:
                if (
                    msg.get_type() == kind
                    and msg.get_srcSystem() == sysid
                    and getattr(msg, "mission_type", mission_type) == mission_type
                    and (pred is None or pred(msg))  # type: ignore[operator]
                ):
                    return msg
        return None

    try:
        count_msg = None
        while count_msg is None:
            if time.monotonic() > deadline:
                raise MissionTimeout(f"raw reader: no MISSION_COUNT from port {port}")
            send(mav2.MAVLink_mission_request_list_message(sysid, 1, mission_type))
            count_msg = wait("MISSION_COUNT")
        items: list[MissionItem] = []
        while len(items) < count_msg.count:
            if time.monotonic() > deadline:
                raise MissionTimeout(f"raw reader: item {len(items)} did not come")
            seq = len(items)
            send(mav2.MAVLink_mission_request_int_message(sysid, 1, seq, mission_type))
            msg = wait("MISSION_ITEM_INT", lambda m, s=seq: m.seq == s)
            if msg is not None:
                items.append(item_from_message(msg))
        send(mav2.MAVLink_mission_ack_message(sysid, 1, 0, mission_type))
        return tuple(items)
    finally:
        sock.close()


async def read_plan(port: int, mission_type: int, **kwargs: object) -> tuple[MissionItem, ...]:
    """:func:`read_plan_blocking` in a thread."""
    return await asyncio.to_thread(read_plan_blocking, port, mission_type, **kwargs)  # type: ignore[arg-type]


__all__ = ["read_plan", "read_plan_blocking"]
