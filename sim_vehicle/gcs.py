"""A minimal blocking pymavlink ground station for driving vehicles message by message in tests.

Unlike MAVSDK it does exactly what it is told, which is what the failure-case tests need (drop the
first response, send a wrong sequence, stop before the last item, ...). It talks MAVLink 2 through
its own ``mav2.MAVLink`` object, optionally signed.

Example::

    with RawGcs(port) as gcs:
        gcs.send(mav2.MAVLink_mission_request_list_message(1, 1, 0))
        count = gcs.expect("MISSION_COUNT", timeout_s=1.0)
"""

from __future__ import annotations

import socket
import time
from collections.abc import Callable
from types import TracebackType

from pymavlink.dialects.v20 import common as mav2

from gcqap_mission.errors import MissionTimeout
from gcqap_mission.mavlink.codec import pack_frame, signing_timestamp_at
from sim_vehicle.link import HOST


class RawGcs:
    """A UDP socket talking to one vehicle at ``127.0.0.1:port``.

    Args:
        port: The vehicle's port.
        sysid, compid: This ground station's ids (MAVSDK's defaults are 245/190).
        signing_key: Sign outgoing messages with this 32-byte key (None: unsigned).
        link_id: Link id in the signatures.
    """

    def __init__(
        self,
        port: int,
        *,
        sysid: int = 255,
        compid: int = mav2.MAV_COMP_ID_MISSIONPLANNER,
        signing_key: bytes | None = None,
        link_id: int = 1,
    ) -> None:
        self.address = (HOST, port)
        self.mav = mav2.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        if signing_key is not None:
            self.mav.signing.secret_key = signing_key
            self.mav.signing.sign_outgoing = True
            self.mav.signing.link_id = link_id
            self.mav.signing.timestamp = signing_timestamp_at(time.time())
        self._parser = mav2.MAVLink(None)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((HOST, 0))
        self.received: list[mav2.MAVLink_message] = []

    def close(self) -> None:
        self.sock.close()

    def __enter__(self) -> RawGcs:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def send(self, msg: mav2.MAVLink_message) -> bytes:
        """Encode and send one message; returns the frame (for replay tests)."""
        unix_s = time.time() if self.mav.signing.sign_outgoing else None
        frame = pack_frame(self.mav, msg, unix_s=unix_s)
        self.sock.sendto(frame, self.address)
        return frame

    def send_raw(self, frame: bytes) -> None:
        self.sock.sendto(frame, self.address)

    def heartbeat(self) -> None:
        self.send(
            mav2.MAVLink_heartbeat_message(
                mav2.MAV_TYPE_GCS, mav2.MAV_AUTOPILOT_INVALID, 0, 0, mav2.MAV_STATE_ACTIVE, 3
            )
        )

    def recv(self, timeout_s: float) -> list[mav2.MAVLink_message]:
        """Messages of datagrams arriving within ``timeout_s`` (at least one datagram waited for)."""
        self.sock.settimeout(max(1e-3, timeout_s))
        try:
            data, _ = self.sock.recvfrom(65535)
        except TimeoutError:
            return []
        msgs = self._parser.parse_buffer(data) or []
        self.received.extend(msgs)
        return msgs

    def expect(
        self,
        kind: str,
        *,
        timeout_s: float = 2.0,
        where: Callable[[mav2.MAVLink_message], bool] | None = None,
    ) -> mav2.MAVLink_message:
        """The next message of type ``kind`` (matching ``where``); raises MissionTimeout."""
        deadline = time.monotonic() + timeout_s
        while (left := deadline - time.monotonic()) > 0:
            for msg in self.recv(left):
                if msg.get_type() == kind and (where is None or where(msg)):
                    return msg
        raise MissionTimeout(f"no {kind} within {timeout_s} s")

    def collect_until(self, kind: str, *, timeout_s: float) -> list[mav2.MAVLink_message]:
        """Everything received up to and including the first ``kind``; raises MissionTimeout."""
        out: list[mav2.MAVLink_message] = []
        deadline = time.monotonic() + timeout_s
        while (left := deadline - time.monotonic()) > 0:
            for msg in self.recv(left):
                out.append(msg)
                if msg.get_type() == kind:
                    return out
        raise MissionTimeout(f"no {kind} within {timeout_s} s")

    def collect(self, seconds: float) -> list[mav2.MAVLink_message]:
        """Everything received during ``seconds``."""
        out: list[mav2.MAVLink_message] = []
        deadline = time.monotonic() + seconds
        while (left := deadline - time.monotonic()) > 0:
            out += self.recv(left)
        return out


__all__ = ["RawGcs"]
