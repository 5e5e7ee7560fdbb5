"""Which vehicle addresses the service may talk to.

A vehicle URL (``udpout:HOST:PORT`` or ``udpin:HOST:PORT``) must name a host inside the
configured allow-list (``GCQAP_VEHICLE_HOSTS``: IP addresses or networks in CIDR notation,
``localhost`` meaning 127.0.0.0/8 and ::1; loopback only by default). Whatever the list says,
a wildcard (``udpin:0.0.0.0:PORT`` would listen on every interface and hand the mission to
whoever sends a HEARTBEAT), multicast or broadcast address is refused.
"""

from __future__ import annotations

import ipaddress
from collections.abc import Sequence

from gcqap_mission.errors import ConfigError
from gcqap_mission.mavlink.transport import UdpUrl

Network = ipaddress.IPv4Network | ipaddress.IPv6Network


def networks(hosts: Sequence[str]) -> list[Network]:
    """The allow-list as networks; ConfigError naming ``vehicle_hosts`` for a bad entry."""
    out: list[Network] = []
    for h in hosts:
        if h == "localhost":
            out += [ipaddress.ip_network("127.0.0.0/8"), ipaddress.ip_network("::1/128")]
            continue
        try:
            out.append(ipaddress.ip_network(h, strict=False))
        except ValueError:
            raise ConfigError(
                f"{h!r} is not an IP address or network", field="vehicle_hosts"
            ) from None
    return out


def check_vehicle_url(url: str, allowed: Sequence[str], *, field: str = "url") -> UdpUrl:
    """``url`` parsed, if the service may use it; else ConfigError naming ``field``."""
    parsed = UdpUrl.parse(url, field=field)
    address = ipaddress.ip_address(parsed.host)
    if address.is_unspecified:
        raise ConfigError(
            f"{url!r}: a wildcard address would listen on every interface; name the host",
            field=field,
        )
    if address.is_multicast or (
        isinstance(address, ipaddress.IPv4Address)
        and address == ipaddress.IPv4Address("255.255.255.255")
    ):
        raise ConfigError(f"{url!r}: multicast and broadcast addresses are refused", field=field)
    if not any(address in net for net in networks(allowed)):
        raise ConfigError(
            f"{url!r}: host {address} is not on this service's vehicle allow-list "
            f"(GCQAP_VEHICLE_HOSTS: {', '.join(allowed)})",
            field=field,
        )
    return parsed


__all__ = ["check_vehicle_url", "networks"]
