"""UDP transports over 127.0.0.1 (udpout sends first, udpin answers whoever wrote) and memory pairs."""

from __future__ import annotations

import asyncio
import socket

import pytest

from gcqap_mission.errors import LinkError
from gcqap_mission.mavlink.transport import UdpTransport, memory_pair


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


async def test_udpout_to_udpin_and_back() -> None:
    port = free_port()
    server = await UdpTransport.open(f"udpin:127.0.0.1:{port}")
    server.send(b"nobody yet")  # no peer known: dropped, not an error
    client = await UdpTransport.open(f"udpout://127.0.0.1:{port}")
    try:
        client.send(b"hello")
        assert await asyncio.wait_for(server.recv(), 2.0) == b"hello"
        server.send(b"world")
        assert await asyncio.wait_for(client.recv(), 2.0) == b"world"
        assert server.local_address == ("127.0.0.1", port)
    finally:
        client.close()
        server.close()
    await asyncio.sleep(0)
    with pytest.raises(LinkError):
        client.send(b"closed")


async def test_udpin_on_a_taken_address_is_a_link_error() -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
        with pytest.raises(LinkError, match="cannot open"):
            await UdpTransport.open(f"udpin:127.0.0.1:{port}")


async def test_memory_pair() -> None:
    a, b = memory_pair()
    a.send(b"x")
    b.send(b"y")
    assert await b.recv() == b"x" and await a.recv() == b"y"
    b.close()
    a.send(b"lost")  # the other end is closed: dropped
    a.close()
    with pytest.raises(LinkError):
        a.send(b"z")
