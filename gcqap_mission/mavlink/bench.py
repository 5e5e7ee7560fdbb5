"""Upload benchmark: our MissionClient beside MAVSDK's MissionRaw against the same vehicles.

The vehicles are given as URLs, one per link condition (this module starts none: layering); see
``deploy/bench_upload.py`` for a driver that starts simulated vehicles with 0 %, 20 % and 40 % loss
and calls :func:`run_upload_bench`. Run it as::

    python deploy/bench_upload.py            # or: python -m gcqap_mission.mavlink.bench --help

Figures: for each condition and plan size, the upload time of each client (ours both until the
ACK and including the verifying read-back); and, on the lossiest condition, the success rate of
``trials`` uploads each, where success means the vehicle then holds exactly the plan (checked by
reading it back with our client, for MAVSDK too).
"""

from __future__ import annotations

import argparse
import asyncio
import logging
import math
import statistics
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from gcqap_mission.errors import MissionMismatch
from gcqap_mission.mavlink.client import ClientOptions, MissionClient, compare_plans
from gcqap_mission.mavlink.transport import UdpUrl
from gcqap_mission.mission.items import MavCmd, MavFrame, MissionItem

_log = logging.getLogger(__name__)

LAT0_E7, LON0_E7 = 473_977_420, 85_455_940


@dataclass(frozen=True, slots=True, kw_only=True)
class BenchVehicle:
    """One vehicle and the link condition it stands for (e.g. ``"20% loss"``)."""

    label: str
    url: str  # udpout:127.0.0.1:PORT
    system_id: int = 1


@dataclass(frozen=True, slots=True, kw_only=True)
class Figure:
    """One measured figure with its condition."""

    client: str  # "ours" / "ours (verified)" / "MAVSDK"
    condition: str
    items: int
    seconds: float | None  # median over successful runs; None when none succeeded
    successes: int
    runs: int

    def line(self) -> str:
        time_text = f"{self.seconds:8.3f} s" if self.seconds is not None else "  failed  "
        return (
            f"{self.client:<16} {self.condition:<12} {self.items:>4} items  {time_text}  "
            f"({self.successes}/{self.runs} ok)"
        )


@dataclass(kw_only=True)
class BenchReport:
    """All figures of one run."""

    figures: list[Figure] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    def lines(self) -> list[str]:
        return [f.line() for f in self.figures] + self.notes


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
        from mavsdk.plugins.mission_raw import MissionItem as RawItem
        from mavsdk.plugins.mission_raw import MissionRawError

        raw = [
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
        try:
            self._raw.upload_mission(raw)
        except MissionRawError as exc:
            _log.info("MAVSDK upload failed: %s", exc)
            return False
        return True

    def close(self) -> None:
        self._sdk.destroy()


def _median(values: list[float]) -> float | None:
    return statistics.median(values) if values else None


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
) -> BenchReport:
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
    """
    opts = options if options is not None else ClientOptions()
    report = BenchReport()
    tag = 0
    for vehicle in vehicles:
        sdk = _Mavsdk(vehicle) if mavsdk else None
        try:
            for n in sizes:
                transfer: list[float] = []
                verified: list[float] = []
                sdk_times: list[float] = []
                sdk_ok = 0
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
                            sdk_ok += 1
                            sdk_times.append(elapsed)
                for client, times, ok in (
                    ("ours", transfer, len(transfer)),
                    ("ours (verified)", verified, len(verified)),
                    *((("MAVSDK", sdk_times, sdk_ok),) if sdk is not None else ()),
                ):
                    report.figures.append(
                        Figure(
                            client=client,
                            condition=vehicle.label,
                            items=n,
                            seconds=_median(times),
                            successes=ok,
                            runs=repeats,
                        )
                    )
            if vehicle is vehicles[-1] and trials > 0:
                ours_ok = sdk_ok = 0
                ours_t: list[float] = []
                sdk_t: list[float] = []
                for k in range(trials):
                    tag += 1
                    items = bench_plan(trial_items, tag=tag)
                    log(f"success trial {k + 1}/{trials}, {vehicle.label}")
                    result = asyncio.run(_ours(vehicle, items, opts))
                    if result.accepted:
                        ours_ok += 1
                        ours_t.append(result.duration_s)
                    if sdk is not None:
                        tag += 1
                        items = bench_plan(trial_items, tag=tag)
                        start = time.monotonic()
                        ok = sdk.upload(items)
                        elapsed = time.monotonic() - start
                        if ok and asyncio.run(_holds(vehicle, items, opts)):
                            sdk_ok += 1
                            sdk_t.append(elapsed)
                label = f"{vehicle.label} x{trials}"
                report.figures.append(
                    Figure(
                        client="ours (verified)",
                        condition=label,
                        items=trial_items,
                        seconds=_median(ours_t),
                        successes=ours_ok,
                        runs=trials,
                    )
                )
                report.notes.append(
                    f"success rate at {vehicle.label}, {trial_items} items: ours "
                    f"{ours_ok}/{trials} = {100 * ours_ok / trials:.0f} %"
                    + (
                        f", MAVSDK {sdk_ok}/{trials} = {100 * sdk_ok / trials:.0f} %"
                        if sdk is not None
                        else ""
                    )
                )
                if sdk is not None:
                    report.figures.append(
                        Figure(
                            client="MAVSDK",
                            condition=label,
                            items=trial_items,
                            seconds=_median(sdk_t),
                            successes=sdk_ok,
                            runs=trials,
                        )
                    )
        finally:
            if sdk is not None:
                sdk.close()
    return report


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m gcqap_mission.mavlink.bench LABEL=URL ...``: print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("vehicles", nargs="+", help="LABEL=udpout:127.0.0.1:PORT[@SYSID]")
    parser.add_argument("--sizes", default="100,500")
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--trials", type=int, default=10)
    parser.add_argument("--trial-items", type=int, default=100)
    parser.add_argument("--no-mavsdk", action="store_true")
    args = parser.parse_args(argv)
    vehicles = []
    for spec in args.vehicles:
        label, _, rest = spec.partition("=")
        url, _, sysid = rest.partition("@")
        vehicles.append(BenchVehicle(label=label, url=url, system_id=int(sysid or 1)))
    report = run_upload_bench(
        vehicles,
        sizes=[int(s) for s in args.sizes.split(",")],
        repeats=args.repeats,
        trials=args.trials,
        trial_items=args.trial_items,
        mavsdk=not args.no_mavsdk,
        log=lambda m: print(f"... {m}", flush=True),  # noqa: T201 - a CLI's progress
    )
    for line in report.lines():
        print(line)  # noqa: T201 - the benchmark's output
    return 0


if __name__ == "__main__":
    raise SystemExit(main())


__all__ = ["BenchReport", "BenchVehicle", "Figure", "bench_plan", "main", "run_upload_bench"]
