"""Datagram transports for MAVLink: the :class:`Transport` protocol, asyncio UDP, an in-memory pair.

URLs (MAVProxy / pymavlink style, MAVSDK's ``udpout://`` spelling accepted too):

- ``udpout:HOST:PORT``: we send first to a vehicle listening on HOST:PORT; it replies to our
  (ephemeral) address.
- ``udpin:HOST:PORT``: we listen on HOST:PORT; we reply to whoever last sent to us.

HOST must be an IP address (or ``localhost``): no name resolution, no wildcard destination.
"""

from __future__ import annotations

import asyncio
import ipaddress
import logging
from dataclasses import dataclass
from typing import Protocol

from gcqap_mission.errors import ConfigError, LinkError

_log = logging.getLogger(__name__)


class Transport(Protocol):
    """A datagram link: ``send`` never blocks, ``recv`` waits for the next datagram."""

    def send(self, data: bytes) -> None: ...

    async def recv(self) -> bytes: ...

    def close(self) -> None: ...


@dataclass(frozen=True, slots=True, kw_only=True)
class UdpUrl:
    """A parsed ``udpout:`` / ``udpin:`` URL."""

    mode: str  # "udpout" or "udpin"
    host: str
    port: int

    @classmethod
    def parse(cls, url: str, *, field: str = "--url") -> UdpUrl:
        """Parse ``url``; ConfigError naming ``field`` if it is not a usable UDP address."""
        text = url.strip()
        mode, sep, rest = text.partition(":")
        if not sep or mode not in ("udpout", "udpin"):
            raise ConfigError(f"{url!r}: expected udpout:HOST:PORT or udpin:HOST:PORT", field=field)
        rest = rest.removeprefix("//")
        host, sep, port_text = rest.rpartition(":")
        if not sep or not host:
            raise ConfigError(f"{url!r}: missing host or port", field=field)
        if host == "localhost":
            host = "127.0.0.1"
        try:
            address = ipaddress.ip_address(host.strip("[]"))
        except ValueError as exc:
            raise ConfigError(f"{url!r}: host must be an IP address", field=field) from exc
        if mode == "udpout" and address.is_unspecified:
            raise ConfigError(f"{url!r}: cannot send to a wildcard address", field=field)
        try:
            port = int(port_text)
        except ValueError as exc:
            raise ConfigError(f"{url!r}: port is not a number", field=field) from exc
        if not 1 <= port <= 65535:
            raise ConfigError(f"{url!r}: port {port} not in 1..65535", field=field)
        return cls(mode=mode, host=str(address), port=port)


class _Datagrams(asyncio.DatagramProtocol):
    def __init__(self, queue: asyncio.Queue[bytes]) -> None:
        self.queue = queue
        self.peer: tuple[str, int] | None = None
        self.closed = asyncio.Event()

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        self.peer = addr
        self.queue.put_nowait(data)

    def error_received(self, exc: Exception) -> None:
        # ICMP port unreachable while the vehicle is not up yet: retries will cover it.
        _log.debug("udp error: %s", exc)

    def connection_lost(self, exc: Exception | None) -> None:
        self.closed.set()


class UdpTransport:
    """asyncio UDP for one vehicle (or one fleet port). Open with :meth:`open`."""

    def __init__(
        self, transport: asyncio.DatagramTransport, protocol: _Datagrams, url: UdpUrl
    ) -> None:
        self._transport = transport
        self._protocol = protocol
        self.url = url

    @classmethod
    async def open(cls, url: str | UdpUrl) -> UdpTransport:
        """Open ``url``; LinkError if the socket cannot be opened."""
        parsed = url if isinstance(url, UdpUrl) else UdpUrl.parse(url)
        loop = asyncio.get_running_loop()
        queue: asyncio.Queue[bytes] = asyncio.Queue()
        try:
            if parsed.mode == "udpout":
                transport, protocol = await loop.create_datagram_endpoint(
                    lambda: _Datagrams(queue), remote_addr=(parsed.host, parsed.port)
                )
            else:
                transport, protocol = await loop.create_datagram_endpoint(
                    lambda: _Datagrams(queue), local_addr=(parsed.host, parsed.port)
                )
        except OSError as exc:
            raise LinkError(
                f"cannot open {parsed.mode}:{parsed.host}:{parsed.port}: {exc}"
            ) from exc
        return cls(transport, protocol, parsed)

    @property
    def local_address(self) -> tuple[str, int]:
        return self._transport.get_extra_info("sockname")[:2]

    def send(self, data: bytes) -> None:
        if self._transport.is_closing():
            raise LinkError("transport closed")
        if self.url.mode == "udpout":
            self._transport.sendto(data)
        elif self._protocol.peer is not None:
            self._transport.sendto(data, self._protocol.peer)
        else:
            _log.debug("udpin: no peer yet, datagram dropped")

    async def recv(self) -> bytes:
        return await self._protocol.queue.get()

    def close(self) -> None:
        self._transport.close()


class MemoryTransport:
    """One end of an in-memory datagram pair (see :func:`memory_pair`)."""

    def __init__(self) -> None:
        self._inbox: asyncio.Queue[bytes] = asyncio.Queue()
        self.peer: MemoryTransport | None = None
        self.closed = False

    def send(self, data: bytes) -> None:
        if self.closed:
            raise LinkError("transport closed")
        if self.peer is not None and not self.peer.closed:
            self.peer._inbox.put_nowait(bytes(data))

    async def recv(self) -> bytes:
        return await self._inbox.get()

    @property
    def pending(self) -> int:
        """Datagrams delivered to this end and not read yet."""
        return self._inbox.qsize()

    def close(self) -> None:
        self.closed = True


def memory_pair() -> tuple[MemoryTransport, MemoryTransport]:
    """Two connected in-memory transports (lossless, in order)."""
    a, b = MemoryTransport(), MemoryTransport()
    a.peer, b.peer = b, a
    return a, b


__all__ = ["MemoryTransport", "Transport", "UdpTransport", "UdpUrl", "memory_pair"]
