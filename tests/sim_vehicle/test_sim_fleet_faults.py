"""SimFleet lifecycle and ports, fault injection statistics, the package surface."""

from __future__ import annotations

import asyncio
import socket
from inspect import ismodule

import numpy as np
import pytest

import sim_vehicle
from api.demo.processes import free_udp_base_port
from gcqap_mission.errors import ConfigError, LinkError
from sim_vehicle import RawGcs, SimFleet, VehicleConfig
from sim_vehicle.faults import FaultInjector, injectors


async def test_async_fleet_on_base_port_has_consecutive_ports_and_sysids() -> None:
    base = free_udp_base_port(3)
    async with SimFleet(3, base_port=base) as fleet:
        assert fleet.ports == [base, base + 1, base + 2]
        assert [v.sysid for v in fleet.vehicles] == [1, 2, 3]
        assert fleet.vehicles[1].url == f"udpout://127.0.0.1:{base + 1}"
        loop = asyncio.get_running_loop()
        for v in fleet.vehicles:
            with RawGcs(v.port) as gcs:
                gcs.heartbeat()
                hb = await loop.run_in_executor(None, lambda g=gcs: g.expect("HEARTBEAT"))
                assert hb.get_srcSystem() == v.sysid


def test_sync_fleet_picks_free_ports_and_releases_them() -> None:
    with SimFleet(2).running() as fleet:
        ports = fleet.ports
        assert len(set(ports)) == 2 and all(p > 0 for p in ports)
    for port in ports:  # closed again: the ports can be bound
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.bind(("127.0.0.1", port))


def test_taken_port_is_a_link_error() -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
        with pytest.raises(LinkError), SimFleet(1, base_port=port).running():
            pass


def test_fleet_config_errors() -> None:
    with pytest.raises(ConfigError):
        SimFleet(0)
    with pytest.raises(ConfigError):
        SimFleet([VehicleConfig(sysid=4), VehicleConfig(sysid=4)])
    with pytest.raises(ConfigError):
        VehicleConfig(loss_in=1.5)
    with pytest.raises(ConfigError):
        VehicleConfig(signing_key=b"short")


def test_fault_injector_rates_match_probabilities() -> None:
    inj = FaultInjector(
        loss=0.2, duplicate=0.1, reorder=0.05, delay=0.3, delay_s=0.02, rng=np.random.default_rng(1)
    )
    fates = [inj.decide() for _ in range(20_000)]
    lost = sum(f.copies == 0 for f in fates) / len(fates)
    kept = [f for f in fates if f.copies]
    dup = sum(f.copies == 2 for f in kept) / len(kept)
    held = sum(f.hold for f in kept) / len(kept)
    delayed = sum(f.delay_s > 0 for f in kept) / len(kept)
    # 4 sigma of a binomial proportion at n = 20000 is below 0.012.
    assert abs(lost - 0.2) < 0.012 and abs(dup - 0.1) < 0.012
    assert abs(held - 0.05) < 0.012 and abs(delayed - 0.3) < 0.015


def test_same_seed_same_faults_and_directions_differ() -> None:
    def draws(seed: int) -> tuple[list[int], list[int]]:
        rx, tx = injectors(
            seed=seed, loss_in=0.3, loss_out=0.3, duplicate=0.0, reorder=0.0, delay=0.0, delay_s=0.0
        )
        return [rx.decide().copies for _ in range(200)], [tx.decide().copies for _ in range(200)]

    assert draws(5) == draws(5)
    rx, tx = draws(5)
    assert rx != tx and draws(6) != draws(5)


def test_no_faults_means_every_datagram_delivered_once() -> None:
    inj = FaultInjector(rng=np.random.default_rng(0))
    assert not inj.active and all(inj.decide().copies == 1 for _ in range(100))


def test_package_surface_is_sorted_and_complete() -> None:
    public = sorted(
        n
        for n, v in vars(sim_vehicle).items()
        if n[0] != "_" and not ismodule(v) and n != "annotations"  # from __future__
    )
    assert sim_vehicle.__all__ == public
