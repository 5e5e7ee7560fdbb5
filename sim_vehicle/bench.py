"""Measured figures of the simulated vehicles: ``python -m sim_vehicle.bench``.

1. MAVSDK 4.x ``MissionRaw.upload_mission`` time for 100 and 500 items, lossless and with 20%
   loss each way (median of a few runs; failures counted). Lossy runs use a vehicle that allows
   12 re-requests per item (``mission_max_retries``); the re-request interval is reported, as it
   sets the lossy upload time.
2. How many idle vehicles one process holds at 1 Hz HEARTBEAT and 10 Hz GLOBAL_POSITION_INT
   (plus 1 Hz MISSION_CURRENT and EXTENDED_SYS_STATE) while staying under one core: the fleet's
   CPU time (``time.process_time()``) over a window, divided by the wall time. The ground side
   that keeps the vehicles talking and counts what they send runs in a separate process
   (``--peer``), so it is not charged to the vehicles.

Options: ``--quick`` (fewer runs and sizes), ``--window S`` (CPU window, default 5 s).
"""

from __future__ import annotations

import argparse
import asyncio
import dataclasses
import math
import socket
import statistics
import subprocess
import sys
import time
from collections.abc import Sequence

import typer
from pymavlink.dialects.v20 import common as mav2

from sim_vehicle.config import VehicleConfig
from sim_vehicle.fleet import SimFleet
from sim_vehicle.link import HOST


def _mavsdk_upload_s(n_items: int, cfg: VehicleConfig) -> float | None:
    """Seconds MAVSDK takes to upload ``n_items`` to a fresh vehicle (None if it failed)."""
    from mavsdk import ComponentType, Configuration, Mavsdk  # optional: only the bench needs it
    from mavsdk.plugins.mission_raw import MissionItem, MissionRaw, MissionRawError

    items = [
        MissionItem(
            seq=i,
            frame=6,
            command=16,
            current=1 if i == 0 else 0,
            autocontinue=1,
            param1=0.0,
            param2=2.0,
            param3=0.0,
            param4=math.nan,
            x=473_977_420 + 100 * i,
            y=85_455_940,
            z=20.0,
            mission_type=0,
        )  # fmt: skip
        for i in range(n_items)
    ]
    with SimFleet([cfg]).running() as fleet:
        sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        try:
            sdk.add_any_connection(fleet.vehicles[0].url)
            system = sdk.first_autopilot(10.0)
            if system is None:
                return None
            raw = MissionRaw(system)
            t0 = time.perf_counter()
            try:
                raw.upload_mission(items)
            except MissionRawError:
                return None
            elapsed = time.perf_counter() - t0
            return elapsed if len(fleet.vehicles[0].plan(0)) == n_items else None
        finally:
            sdk.destroy()


def bench_uploads(*, runs_lossless: int, runs_lossy: int, sizes: Sequence[int]) -> list[str]:
    lines = ["MAVSDK 4.x upload_mission (median of runs; wall seconds)"]
    cases = [
        ("lossless", VehicleConfig(), runs_lossless),
        ("20% loss each way, re-request 0.25 s",
         VehicleConfig(loss_in=0.2, loss_out=0.2, mission_max_retries=12), runs_lossy),
        ("20% loss each way, re-request 0.05 s",
         VehicleConfig(loss_in=0.2, loss_out=0.2, mission_max_retries=12,
                       mission_item_timeout_s=0.05), runs_lossy),
    ]  # fmt: skip
    for label, base, runs in cases:
        for n in sizes:
            times = []
            for run in range(runs):
                cfg = dataclasses.replace(base, fault_seed=100 + run)
                t = _mavsdk_upload_s(n, cfg)
                if t is not None:
                    times.append(t)
            med = f"{statistics.median(times):8.3f} s" if times else "     n/a"
            lines.append(
                f"  {n:4d} items, {label:38s}: {med}  ({len(times)}/{runs} succeeded"
                + (f", min {min(times):.3f} max {max(times):.3f}" if times else "")
                + ")"
            )
    return lines


def _run_peer(ports: Sequence[int], seconds: float) -> None:
    """Child process: greet every vehicle each second, count datagrams, print the rate."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind((HOST, 0))
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
    mav = mav2.MAVLink(None, srcSystem=255, srcComponent=190)
    hb = mav2.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3).pack(mav)
    received = 0
    start = time.monotonic()
    next_hb = start
    sock.settimeout(0.05)
    count_from = start + 1.5  # skip the warm-up
    counted = 0
    while (now := time.monotonic()) < start + seconds:
        if now >= next_hb:
            for port in ports:
                sock.sendto(hb, (HOST, port))
            next_hb += 1.0
        try:
            sock.recvfrom(4096)
        except TimeoutError:
            continue
        received += 1
        if now >= count_from:
            counted += 1
    typer.echo(f"{counted / max(1e-9, start + seconds - count_from):.1f}")


def bench_capacity(counts: Sequence[int], *, window_s: float) -> list[str]:
    lines = [
        "Vehicles in one process (1 Hz HEARTBEAT, 10 Hz GLOBAL_POSITION_INT, 1 Hz MISSION_CURRENT"
        " and EXTENDED_SYS_STATE each; CPU = process_time / wall over the window)"
    ]
    best = 0
    for n in counts:
        fleets = [SimFleet(min(255, n - k), config=VehicleConfig()) for k in range(0, n, 255)]
        cpu, rate = asyncio.run(_measure(fleets, window_s=window_s))
        expected = n * 13.0
        lines.append(
            f"  N = {n:4d}: CPU {cpu * 100:6.1f}% of one core; peer received {rate:8.0f} msg/s"
            f" ({rate / expected * 100:5.1f}% of the {expected:.0f}/s due)"
        )
        if cpu < 1.0 and rate >= 0.99 * expected:
            best = n
        if cpu >= 1.0:
            break
    lines.append(
        f"  -> {best} vehicles at >= 99% of their rates under one core (largest N tried); a rate"
        " falling while CPU stays below 100% is the receiving peer (one Python socket) saturating"
    )
    return lines


async def _measure(fleets: list[SimFleet], *, window_s: float) -> tuple[float, float]:
    for f in fleets:
        await f.start()
    try:
        ports = [p for f in fleets for p in f.ports]
        duration = window_s + 2.5
        peer = await asyncio.create_subprocess_exec(
            sys.executable, "-m", "sim_vehicle.bench", "--peer", str(duration),
            *map(str, ports), stdout=subprocess.PIPE,
        )  # fmt: skip
        await asyncio.sleep(1.5)  # warm-up: every vehicle has been greeted and is streaming
        cpu0, wall0 = time.process_time(), time.perf_counter()
        await asyncio.sleep(window_s)
        cpu = (time.process_time() - cpu0) / (time.perf_counter() - wall0)
        out, _ = await peer.communicate()
        return cpu, float(out.decode().strip() or 0.0)
    finally:
        for f in fleets:
            await f.stop()


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m sim_vehicle.bench", description=__doc__)
    parser.add_argument("--quick", action="store_true", help="fewer runs and sizes")
    parser.add_argument("--window", type=float, default=5.0, help="CPU window, s")
    parser.add_argument("--skip-upload", action="store_true")
    parser.add_argument("--skip-capacity", action="store_true")
    parser.add_argument("--peer", nargs="+", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.peer:
        _run_peer([int(p) for p in args.peer[1:]], float(args.peer[0]))
        return 0
    if not args.skip_upload:
        runs = (3, 1) if args.quick else (5, 3)
        for line in bench_uploads(runs_lossless=runs[0], runs_lossy=runs[1], sizes=(100, 500)):
            typer.echo(line)
    if not args.skip_capacity:
        counts = (
            (10, 50) if args.quick else (10, 25, 50, 100, 200, 400, 750, 1000, 1500, 2000, 2500)
        )
        for line in bench_capacity(counts, window_s=args.window):
            typer.echo(line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
