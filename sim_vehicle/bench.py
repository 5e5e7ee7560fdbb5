"""Benchmarks that start simulated vehicles: ``python -m sim_vehicle.bench COMMAND`` (``make bench-mavlink``).

They live here rather than in :mod:`gcqap_mission.bench` because they start ``sim_vehicle``
fleets, and ``gcqap_mission`` never imports ``sim_vehicle`` (the import layers). Every figure is a
:class:`~gcqap_mission.bench.figures.Figure`, printed as one table.

``vehicles``:

1. MAVSDK 4.x ``MissionRaw.upload_mission`` time for 100 and 500 items, lossless and with 20%
   loss each way (median of a few runs; failures counted). Lossy runs use a vehicle that allows
   12 re-requests per item (``mission_max_retries``); the re-request interval is reported, as it
   sets the lossy upload time.
2. How many idle vehicles one process holds at 1 Hz HEARTBEAT and 10 Hz GLOBAL_POSITION_INT
   (plus 1 Hz MISSION_CURRENT and EXTENDED_SYS_STATE) while staying under one core: the fleet's
   CPU time (``time.process_time()``) over a window, divided by the wall time. The ground side
   that keeps the vehicles talking and counts what they send runs in a separate process
   (the hidden ``peer`` command), so it is not charged to the vehicles.

``uploads``: our client beside MAVSDK (:func:`gcqap_mission.bench.mavlink.run_upload_bench`) on
simulated vehicles with 0 %, 20 % and 40 % loss, or on the vehicles given with ``--vehicle``. Loss is
applied by each vehicle to every datagram in both directions (so "20 %" loses about 36 % of
request/answer round trips). The vehicles re-request after 50 ms and our client resends after 50 ms
(COUNT after 300 ms): loopback timers; the protocol's 250 ms / 1.5 s radio timers scale the lossy
figures by about 5x for both clients alike.
"""

from __future__ import annotations

import asyncio
import dataclasses
import logging
import math
import socket
import statistics
import subprocess
import sys
import time
from collections.abc import Sequence
from typing import Annotated

import typer
from pymavlink.dialects.v20 import common as mav2

from gcqap_mission.bench.figures import Figure, format_table
from gcqap_mission.bench.mavlink import BenchVehicle, run_upload_bench
from gcqap_mission.cli.app import run_app
from gcqap_mission.errors import ConfigError
from gcqap_mission.mavlink.client import ClientOptions, MissionClient
from gcqap_mission.mission.items import MavCmd, MavFrame, MissionItem, MissionType
from sim_vehicle.config import VehicleConfig
from sim_vehicle.fleet import SimFleet
from sim_vehicle.link import HOST

LOSSES = (0.0, 0.2, 0.4)  # the link conditions of ``uploads``


def _mavsdk_upload_s(n_items: int, cfg: VehicleConfig) -> float | None:
    """Seconds MAVSDK takes to upload ``n_items`` to a fresh vehicle (None if it failed)."""
    from mavsdk import ComponentType, Configuration, Mavsdk  # optional: only the bench needs it
    from mavsdk.plugins.mission_raw import MissionItem, MissionRaw, MissionRawError

    items = [
        MissionItem(
            seq=i,
            frame=MavFrame.GLOBAL_RELATIVE_ALT_INT,
            command=MavCmd.NAV_WAYPOINT,
            current=1 if i == 0 else 0,
            autocontinue=1,
            param1=0.0,
            param2=2.0,
            param3=0.0,
            param4=math.nan,
            x=473_977_420 + 100 * i,
            y=85_455_940,
            z=20.0,
            mission_type=MissionType.MISSION,
        )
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


def bench_uploads(*, runs_lossless: int, runs_lossy: int, sizes: Sequence[int]) -> list[Figure]:
    """MAVSDK's upload time to fresh vehicles, lossless and lossy (median of the runs that held)."""
    figures = []
    cases = [
        ("lossless", VehicleConfig(), runs_lossless),
        (
            "20% loss each way, re-request 0.25 s",
            VehicleConfig(loss_in=0.2, loss_out=0.2, mission_max_retries=12),
            runs_lossy,
        ),
        (
            "20% loss each way, re-request 0.05 s",
            VehicleConfig(
                loss_in=0.2, loss_out=0.2, mission_max_retries=12, mission_item_timeout_s=0.05
            ),
            runs_lossy,
        ),
    ]
    for label, base, runs in cases:
        for n in sizes:
            times = []
            for run in range(runs):
                cfg = dataclasses.replace(base, fault_seed=100 + run)
                t = _mavsdk_upload_s(n, cfg)
                if t is not None:
                    times.append(t)
            spread = f", min {min(times):.3f} max {max(times):.3f}" if times else ""
            figures.append(
                Figure(
                    f"MAVSDK 4.x upload_mission, {n} items, {label}",
                    statistics.median(times) if times else None,
                    "s",
                    note=f"{len(times)}/{runs} succeeded{spread}",
                )
            )
    return figures


def _run_peer(ports: Sequence[int], seconds: float) -> None:
    """Child process: greet every vehicle each second, count datagrams, print the rate."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind((HOST, 0))
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
    mav = mav2.MAVLink(None, srcSystem=255, srcComponent=190)
    hb = mav2.MAVLink_heartbeat_message(
        mav2.MAV_TYPE_GCS, mav2.MAV_AUTOPILOT_INVALID, 0, 0, mav2.MAV_STATE_ACTIVE, 3
    ).pack(mav)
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


def bench_capacity(counts: Sequence[int], *, window_s: float) -> list[Figure]:
    """Fleet CPU and delivered message rate for each vehicle count, until one core is used up."""
    figures = []
    best = 0
    for n in counts:
        fleets = [SimFleet(min(255, n - k), config=VehicleConfig()) for k in range(0, n, 255)]
        cpu, rate = asyncio.run(_measure(fleets, window_s=window_s))
        expected = n * 13.0
        figures.append(
            Figure(
                f"N = {n:4d} vehicles: fleet CPU",
                cpu * 100,
                "% of one core",
                note=f"peer received {rate:.0f} msg/s, {rate / expected * 100:.1f}% of the"
                f" {expected:.0f}/s due",
            )
        )
        if cpu < 1.0 and rate >= 0.99 * expected:
            best = n
        if cpu >= 1.0:
            break
    figures.append(
        Figure(
            "vehicles at >= 99% of their rates under one core",
            best,
            "vehicles",
            note="largest N tried",
        )
    )
    return figures


async def _measure(fleets: list[SimFleet], *, window_s: float) -> tuple[float, float]:
    for f in fleets:
        await f.start()
    try:
        ports = [p for f in fleets for p in f.ports]
        duration = window_s + 2.5
        peer = await asyncio.create_subprocess_exec(
            sys.executable,
            "-m",
            "sim_vehicle.bench",
            "peer",
            str(duration),
            *map(str, ports),
            stdout=subprocess.PIPE,
        )
        await asyncio.sleep(1.5)  # warm-up: every vehicle has been greeted and is streaming
        cpu0, wall0 = time.process_time(), time.perf_counter()
        await asyncio.sleep(window_s)
        cpu = (time.process_time() - cpu0) / (time.perf_counter() - wall0)
        out, _ = await peer.communicate()
        return cpu, float(out.decode().strip() or 0.0)
    finally:
        for f in fleets:
            await f.stop()


app = typer.Typer(
    name="python -m sim_vehicle.bench",
    help="Benchmarks that start simulated vehicles (capacity, mission uploads).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
)

_CAPACITY_NOTE = (
    "(1 Hz HEARTBEAT, 10 Hz GLOBAL_POSITION_INT, 1 Hz MISSION_CURRENT and EXTENDED_SYS_STATE per"
    " vehicle; CPU = process_time / wall over the window; a rate falling while CPU stays below"
    " 100% is the receiving peer, one Python socket, saturating)"
)


@app.command("vehicles")
def vehicles_cmd(
    quick: Annotated[bool, typer.Option("--quick", help="fewer runs and sizes")] = False,
    window_s: Annotated[float, typer.Option("--window", min=0.5, help="CPU window, s")] = 5.0,
    skip_upload: Annotated[bool, typer.Option("--skip-upload", help="no MAVSDK uploads")] = False,
    skip_capacity: Annotated[
        bool, typer.Option("--skip-capacity", help="no vehicles-per-process figure")
    ] = False,
) -> None:
    """MAVSDK upload times to simulated vehicles; how many vehicles one process holds."""
    figures: list[Figure] = []
    if not skip_upload:
        _quiet_mavsdk()
        runs = (3, 1) if quick else (5, 3)
        figures += bench_uploads(runs_lossless=runs[0], runs_lossy=runs[1], sizes=(100, 500))
    if not skip_capacity:
        counts = (10, 50) if quick else (10, 25, 50, 100, 200, 400, 750, 1000, 1500, 2000, 2500)
        figures += bench_capacity(counts, window_s=window_s)
    if figures:
        typer.echo(format_table(figures))
    if not skip_capacity:
        typer.echo(_CAPACITY_NOTE)


def _parse_vehicle(spec: str) -> BenchVehicle:
    label, sep, rest = spec.partition("=")
    url, _, sysid = rest.partition("@")
    if not sep or not label or not url:
        raise ConfigError(f"expected LABEL=URL[@SYSID], got {spec!r}", field="--vehicle")
    try:
        system_id = int(sysid or 1)
    except ValueError:
        raise ConfigError(f"system id of {spec!r} is not an integer", field="--vehicle") from None
    return BenchVehicle(label=label, url=url, system_id=system_id)


def _parse_sizes(text: str) -> list[int]:
    try:
        sizes = [int(s) for s in text.split(",")]
    except ValueError:
        raise ConfigError(
            f"expected comma-separated integers, got {text!r}", field="--sizes"
        ) from None
    if any(n < 2 for n in sizes):
        raise ConfigError(f"plan sizes must be >= 2 items, got {text!r}", field="--sizes")
    return sizes


def _quiet_mavsdk() -> None:
    try:  # MAVSDK logs every mission change at debug level to stdout
        from mavsdk import LogLevel, log_subscribe

        log_subscribe(lambda level, message, file, line: level.value < LogLevel.WARN.value)
    except (ImportError, AttributeError, TypeError):
        pass


@app.command("uploads")
def uploads_cmd(
    vehicle: Annotated[
        list[str] | None,
        typer.Option(
            "--vehicle",
            help="LABEL=udpout:127.0.0.1:PORT[@SYSID] of a running vehicle (repeatable); default:"
            " start simulated vehicles at 0, 20 and 40 % loss",
        ),
    ] = None,
    sizes: Annotated[str, typer.Option(help="plan sizes to time, comma-separated")] = "100,500",
    trials: Annotated[int, typer.Option(min=0, help="success-rate uploads per client")] = 10,
    trial_items: Annotated[int, typer.Option(min=2, help="plan size of those uploads")] = 100,
    repeats: Annotated[int, typer.Option(min=1, help="timed uploads per figure (median)")] = 1,
    quick: Annotated[
        bool, typer.Option("--quick", help="sizes 20,50; 3 trials of 30 items")
    ] = False,
    no_mavsdk: Annotated[bool, typer.Option("--no-mavsdk", help="our client only")] = False,
) -> None:
    """Mission uploads of our client beside MAVSDK's under 0, 20 and 40 % loss."""
    plan_sizes = [20, 50] if quick else _parse_sizes(sizes)
    trials, trial_items = (3, 30) if quick else (trials, trial_items)
    if not no_mavsdk:
        _quiet_mavsdk()

    def progress(message: str) -> None:
        typer.echo(f"... {message}", err=True)

    if vehicle:
        figures = run_upload_bench(
            [_parse_vehicle(v) for v in vehicle],
            sizes=plan_sizes,
            repeats=repeats,
            trials=trials,
            trial_items=trial_items,
            mavsdk=not no_mavsdk,
            log=progress,
        )
    else:
        base = VehicleConfig(mission_item_timeout_s=0.05, position_rate_hz=1.0)
        configs = [
            dataclasses.replace(base, sysid=i + 1, loss_in=p, loss_out=p, fault_seed=7 + i)
            for i, p in enumerate(LOSSES)
        ]
        with SimFleet(configs).running() as fleet:
            sims = [
                BenchVehicle(label=f"{int(p * 100)}% loss", url=v.pymavlink_url, system_id=v.sysid)
                for p, v in zip(LOSSES, fleet.vehicles, strict=True)
            ]
            figures = run_upload_bench(
                sims,
                sizes=plan_sizes,
                repeats=repeats,
                trials=trials,
                trial_items=trial_items,
                options=ClientOptions(timeout_s=0.3, item_timeout_s=0.05),
                mavsdk=not no_mavsdk,
                log=progress,
            )
    typer.echo(format_table(figures))


def _lossy_mission(n_items: int) -> tuple[MissionItem, ...]:
    return tuple(
        MissionItem(
            seq=i,
            command=MavCmd.NAV_WAYPOINT,
            frame=MavFrame.GLOBAL_RELATIVE_ALT_INT,
            x=473977420 + 50 * i,
            y=85455940 + 30 * (i % 7),
            z=20.0 + i % 5,
        )
        for i in range(n_items)
    )


async def _lossy_runs(
    cfg: VehicleConfig, options: ClientOptions, *, items: int, runs: int
) -> list[tuple[bool, float, int]]:
    """(accepted, seconds, resends) of ``runs`` verified uploads, alternating two plans."""
    plans = (_lossy_mission(items), _lossy_mission(items)[::-1])
    plans = (plans[0], tuple(dataclasses.replace(it, seq=i) for i, it in enumerate(plans[1])))
    out: list[tuple[bool, float, int]] = []
    async with SimFleet([cfg]) as fleet:
        v = fleet.vehicles[0]
        client = await MissionClient.connect(v.pymavlink_url, options=options)
        async with client:
            for run in range(runs):
                plan = plans[run % 2]
                start = time.monotonic()
                result = await client.upload(plan)
                took = time.monotonic() - start
                ok = result.accepted and v.plan(MissionType.MISSION) == plan
                out.append((ok, took, result.retries))
                typer.echo(f"... upload {run + 1}/{runs}: {took:.1f} s, ok={ok}", err=True)
    return out


@app.command("lossy")
def lossy_cmd(
    items: Annotated[int, typer.Option(min=1, help="mission items")] = 104,
    loss: Annotated[float, typer.Option(min=0.0, max=1.0, help="loss each way")] = 0.3,
    duplicate: Annotated[float, typer.Option(min=0.0, max=1.0)] = 0.1,
    reorder: Annotated[float, typer.Option(min=0.0, max=1.0)] = 0.1,
    runs: Annotated[int, typer.Option(min=1, help="verified uploads")] = 9,
    seed: Annotated[int, typer.Option(help="fault seed")] = 11,
    fixed_timeout: Annotated[
        bool,
        typer.Option(
            "--fixed-timeout",
            help="resend only on the spec's 250 ms item timeout (no per-exchange timeout)",
        ),
    ] = False,
) -> None:
    """Verified uploads of our client at the protocol's default timers under loss (a table)."""
    cfg = VehicleConfig(
        loss_in=loss,
        loss_out=loss,
        duplicate=duplicate,
        reorder=reorder,
        fault_seed=seed,
        position_rate_hz=1.0,
    )
    options = ClientOptions(adaptive_timeout=not fixed_timeout)
    results = asyncio.run(_lossy_runs(cfg, options, items=items, runs=runs))
    times = sorted(t for ok, t, _ in results if ok)
    ok_n = len(times)
    label = (
        f"{items} items, {loss:.0%} loss each way, {duplicate:.0%} dup, {reorder:.0%} reorder, "
        f"vehicle re-request {cfg.mission_item_timeout_s * 1000:.0f} ms"
        f"{', fixed 250 ms client timeout' if fixed_timeout else ''}"
    )
    figures = [
        Figure(
            f"upload, {label}: median",
            statistics.median(times) if times else None,
            "s",
            "<= 20 s",
            ok=(statistics.median(times) <= 20.0) if times else False,
            note=f"{ok_n}/{runs} verified",
        ),
        Figure("  min", times[0] if times else None, "s"),
        Figure("  max", times[-1] if times else None, "s"),
        Figure("  resends per upload (median)", statistics.median(r for _, _, r in results), "x"),
    ]
    typer.echo(format_table(figures))


@app.command("peer", hidden=True)
def peer_cmd(seconds: float, ports: list[int]) -> None:
    """Ground side of the capacity figure, in its own process (not charged to the vehicles)."""
    _run_peer(ports, seconds)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark command line on ``argv``; returns the exit code (as ``gcqap-mission``)."""
    logging.basicConfig(level=logging.WARNING)
    return run_app(app, argv, prog_name="python -m sim_vehicle.bench")


if __name__ == "__main__":
    sys.exit(main())
