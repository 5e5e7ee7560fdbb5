"""Upload benchmark: our MissionClient beside MAVSDK's MissionRaw against the same vehicles.

The vehicles are given as URLs, one per link condition (this module starts none: layering);
``python -m sim_vehicle.bench uploads`` starts simulated vehicles with 0 %, 20 % and 40 % loss (or
takes ``--vehicle LABEL=URL``) and calls :func:`run_upload_bench`.

Figures: for each condition and plan size, the upload time of each client (ours both until the
ACK and including the verifying read-back); and, on the lossiest condition, the success rate of
``trials`` uploads each, where success means the vehicle then holds exactly the plan (checked by
reading it back with our client, for MAVSDK too).
"""

from __future__ import annotations

import asyncio
import logging
import math
import statistics
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from gcqap_mission.bench.figures import Figure
from gcqap_mission.errors import MissionMismatch
from gcqap_mission.mavlink.client import ClientOptions, MissionClient, compare_plans
from gcqap_mission.mavlink.transport import UdpUrl
from gcqap_mission.mission.items import MavCmd, MavFrame, MissionItem

_log = logging.getLogger(__name__)

LAT0_E7, LON0_E7 = 473_977_420, 85_455_940


def mavsdk_items(items: Sequence[MissionItem]) -> list[Any]:
    """Our mission items as MAVSDK's ``mission_raw.MissionItem`` (the same fifteen fields; MAVSDK
    is imported here, on first use: only the comparison with it needs it)."""
    from mavsdk.plugins.mission_raw import MissionItem as RawItem

    return [
        RawItem(
            seq=it.seq,
            frame=it.frame,
            command=it.command,
            current=it.current,
            autocontinue=it.autocontinue,
            param1=it.param1,
            param2=it.param2,
            param3=it.param3,
            param4=it.param4,
            x=it.x,
            y=it.y,
            z=it.z,
            mission_type=it.mission_type,
        )
        for it in items
    ]


@dataclass(frozen=True, slots=True, kw_only=True)
class BenchVehicle:
    """One vehicle and the link condition it stands for (e.g. ``"20% loss"``)."""

    label: str
    url: str  # udpout:127.0.0.1:PORT
    system_id: int = 1


def upload_figure(
    *, client: str, condition: str, items: int, times_s: Sequence[float], runs: int
) -> Figure:
    """The median upload time of the successful runs of one client under one condition."""
    return Figure(
        f"{client}, {condition}, {items} items",
        statistics.median(times_s) if times_s else None,
        "s",
        note=f"{len(times_s)}/{runs} ok",
    )


def _success_rate(*, client: str, condition: str, items: int, ok: int, trials: int) -> Figure:
    return Figure(
        f"success rate, {condition}, {items} items: {client}",
        100.0 * ok / trials,
        "%",
        note=f"{ok}/{trials}",
    )


def bench_plan(n: int, *, tag: int = 0) -> tuple[MissionItem, ...]:
    """A takeoff, a speed change and ``n - 2`` waypoints (fields vary; ``tag`` changes them)."""
    items = [
        MissionItem(
            seq=0,
            command=MavCmd.NAV_TAKEOFF,
            param4=math.nan,
            x=LAT0_E7,
            y=LON0_E7,
            z=30.0,
            current=1,
        ),
        MissionItem(
            seq=1,
            command=MavCmd.DO_CHANGE_SPEED,
            frame=MavFrame.MISSION,
            param1=1,
            param2=8,
            param3=-1,
        ),
    ]
    for i in range(2, n):
        items.append(
            MissionItem(
                seq=i,
                command=MavCmd.NAV_WAYPOINT,
                param1=float(i % 3),
                param2=2.0,
                param4=math.nan,
                x=LAT0_E7 + 37 * (i % 50) + tag,
                y=LON0_E7 + 53 * (i // 50),
                z=30.0 + (i % 7) * 0.5,
            )
        )
    return tuple(items)


async def _ours(vehicle: BenchVehicle, items: tuple[MissionItem, ...], options: ClientOptions):
    client = await MissionClient.connect(
        vehicle.url, target_system=vehicle.system_id, options=options
    )
    async with client:
        return await client.upload(items)


async def _holds(vehicle: BenchVehicle, items: tuple[MissionItem, ...], options: ClientOptions):
    client = await MissionClient.connect(
        vehicle.url, target_system=vehicle.system_id, options=options
    )
    async with client:
        held = await client.download()
    try:
        compare_plans(items, held.items)
    except MissionMismatch as exc:
        _log.info("vehicle does not hold the plan: %s", exc)
        return False
    return True


class _Mavsdk:
    """A MAVSDK ground station connected to one vehicle (blocking API)."""

    def __init__(self, vehicle: BenchVehicle, *, discover_s: float = 10.0) -> None:
        from mavsdk import ComponentType, Configuration, Mavsdk  # optional comparison client
        from mavsdk.plugins.mission_raw import MissionRaw

        url = UdpUrl.parse(vehicle.url)
        self._sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        result = self._sdk.add_any_connection(f"udpout://{url.host}:{url.port}")
        if result.name != "SUCCESS":
            raise RuntimeError(f"MAVSDK could not connect: {result}")
        end = time.monotonic() + discover_s
        system = None
        while system is None and time.monotonic() < end:
            for s in self._sdk.get_systems():
                if s.get_system_id() == vehicle.system_id and s.has_autopilot():
                    system = s
            time.sleep(0.02)
        if system is None:
            self._sdk.destroy()
            raise RuntimeError(f"MAVSDK found no autopilot {vehicle.system_id} at {vehicle.url}")
        self._raw = MissionRaw(system)

    def upload(self, items: Sequence[MissionItem]) -> bool:
        from mavsdk.plugins.mission_raw import MissionRawError

        raw = mavsdk_items(items)
        try:
            self._raw.upload_mission(raw)
        except MissionRawError as exc:
            _log.info("MAVSDK upload failed: %s", exc)
            return False
        return True

    def close(self) -> None:
        self._sdk.destroy()


def run_upload_bench(
    vehicles: Sequence[BenchVehicle],
    *,
    sizes: Sequence[int] = (100, 500),
    repeats: int = 1,
    trials: int = 10,
    trial_items: int = 100,
    options: ClientOptions | None = None,
    mavsdk: bool = True,
    log: Callable[[str], None] = lambda message: None,
) -> list[Figure]:
    """Measure uploads on every vehicle with our client and MAVSDK; blocking.

    Args:
        vehicles: One vehicle per condition; the success-rate trials run on the last one.
        sizes: Plan sizes to time.
        repeats: Timed uploads per (client, condition, size); the median is reported.
        trials: Uploads per client for the success rate on the last condition (0 = skip).
        trial_items: Plan size of those uploads.
        options: Our client's settings (default: spec timeouts).
        mavsdk: Also measure MAVSDK (needs the ``mavsdk`` package).
        log: Progress messages.

    Returns:
        Per condition and size, one figure per client (``"ours, 20% loss, 100 items"``: median
        seconds of the successful runs, ``"k/n ok"``); then, on the last condition, the trials'
        times (condition ``"<label> xN"``) and success rates in percent.
    """
    opts = options if options is not None else ClientOptions()
    figures: list[Figure] = []
    tag = 0
    for vehicle in vehicles:
        sdk = _Mavsdk(vehicle) if mavsdk else None
        try:
            for n in sizes:
                transfer: list[float] = []
                verified: list[float] = []
                sdk_times: list[float] = []
                for _ in range(repeats):
                    tag += 1
                    items = bench_plan(n, tag=tag)
                    log(f"ours, {vehicle.label}, {n} items")
                    result = asyncio.run(_ours(vehicle, items, opts))
                    if result.accepted:
                        transfer.append(result.transfer_s)
                        verified.append(result.duration_s)
                    if sdk is not None:
                        tag += 1
                        items = bench_plan(n, tag=tag)
                        log(f"MAVSDK, {vehicle.label}, {n} items")
                        start = time.monotonic()
                        ok = sdk.upload(items)
                        elapsed = time.monotonic() - start
                        if ok and asyncio.run(_holds(vehicle, items, opts)):
                            sdk_times.append(elapsed)
                for client, times in (
                    ("ours", transfer),
                    ("ours (verified)", verified),
                    *((("MAVSDK", sdk_times),) if sdk is not None else ()),
                ):
                    figures.append(
                        upload_figure(
                            client=client,
                            condition=vehicle.label,
                            items=n,
                            times_s=times,
                            runs=repeats,
                        )
                    )
            if vehicle is vehicles[-1] and trials > 0:
                ours_t: list[float] = []
                sdk_t: list[float] = []
                for k in range(trials):
                    tag += 1
                    items = bench_plan(trial_items, tag=tag)
                    log(f"success trial {k + 1}/{trials}, {vehicle.label}")
                    result = asyncio.run(_ours(vehicle, items, opts))
                    if result.accepted:
                        ours_t.append(result.duration_s)
                    if sdk is not None:
                        tag += 1
                        items = bench_plan(trial_items, tag=tag)
                        start = time.monotonic()
                        ok = sdk.upload(items)
                        elapsed = time.monotonic() - start
                        if ok and asyncio.run(_holds(vehicle, items, opts)):
                            sdk_t.append(elapsed)
                label = f"{vehicle.label} x{trials}"
                trial_runs = [("ours (verified)", ours_t)]
                if sdk is not None:
                    trial_runs.append(("MAVSDK", sdk_t))
                for client, times in trial_runs:
                    figures.append(
                        upload_figure(
                            client=client,
                            condition=label,
                            items=trial_items,
                            times_s=times,
                            runs=trials,
                        )
                    )
                for client, times in trial_runs:
                    figures.append(
                        _success_rate(
                            client=client.removesuffix(" (verified)"),
                            condition=vehicle.label,
                            items=trial_items,
                            ok=len(times),
                            trials=trials,
                        )
                    )
        finally:
            if sdk is not None:
                sdk.close()
    return figures


__all__ = ["BenchVehicle", "bench_plan", "mavsdk_items", "run_upload_bench", "upload_figure"]
