"""N simulated vehicles in one process, driven by one asyncio loop.

Use it from async code::

    async with SimFleet(3, config=VehicleConfig(speedup=20.0)) as fleet:
        fleet.ports  # [p0, p1, p2]; vehicle i has sysid i + 1

or from blocking code (MAVSDK's blocking calls, plain pytest functions) with the loop in a
background thread::

    with SimFleet(2).running() as fleet:
        url = fleet.vehicles[0].url  # "udpout://127.0.0.1:PORT"

With ``base_port`` vehicle i binds ``base_port + i``; without it every vehicle binds a free port.
One timer ticks every vehicle every :data:`TICK_S`, so an idle vehicle costs a few microseconds
per tick plus its telemetry.
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import logging
import secrets
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from types import TracebackType

from gcqap_mission.errors import ConfigError, LinkError
from sim_vehicle.config import VehicleConfig
from sim_vehicle.link import VehicleLink

logger = logging.getLogger(__name__)

TICK_S = 0.025  # 40 Hz: streams up to 20 Hz, re-request timeouts at 25 ms resolution
THREAD_START_TIMEOUT_S = 10.0


class SimFleet:
    """Start and stop a fleet of simulated vehicles.

    Args:
        vehicles: A count N (vehicle i gets ``config`` with ``sysid = i + 1``) or one
            :class:`VehicleConfig` per vehicle (sysids as given; they must differ).
        config: Template settings when ``vehicles`` is a count.
        base_port: First UDP port; vehicle i binds ``base_port + i``. None: free ports.
        clock: Monotonic clock (seconds) for the vehicles.
        wall_clock: Unix time (seconds) for the vehicles' signing timestamps.
    """

    def __init__(
        self,
        vehicles: int | Sequence[VehicleConfig],
        *,
        config: VehicleConfig | None = None,
        base_port: int | None = None,
        clock: Callable[[], float] = time.monotonic,
        wall_clock: Callable[[], float] = time.time,
    ) -> None:
        if isinstance(vehicles, int):
            if not 1 <= vehicles <= 255:
                raise ConfigError(f"{vehicles} vehicles: need 1..255", field="vehicles")
            template = config or VehicleConfig()
            configs = [dataclasses.replace(template, sysid=i + 1) for i in range(vehicles)]
        else:
            configs = list(vehicles)
            if not configs:
                raise ConfigError("no vehicles", field="vehicles")
        if len({c.sysid for c in configs}) != len(configs):
            raise ConfigError("system ids must differ", field="sysid")
        paths = [c.state_path for c in configs if c.state_path is not None]
        if len(set(paths)) != len(paths):
            raise ConfigError("vehicles cannot share one state file", field="state_path")
        if base_port is not None and not 1 <= base_port <= 65535 - len(configs) + 1:
            raise ConfigError(f"base port {base_port} out of range", field="base_port")
        self.configs: tuple[VehicleConfig, ...] = tuple(configs)
        self.base_port = base_port
        self._clock = clock
        self._wall_clock = wall_clock
        self.vehicles: list[VehicleLink] = []
        self._ticker: asyncio.Task[None] | None = None

    # ---- async API -------------------------------------------------------------------------------

    async def start(self) -> None:
        """Bind every vehicle and start ticking."""
        links = []
        try:
            for i, cfg in enumerate(self.configs):
                first_id = cfg.first_plan_id or secrets.randbelow(0x7FFFFFFF) + 1
                port = 0 if self.base_port is None else self.base_port + i
                link = VehicleLink(
                    cfg,
                    port=port,
                    first_plan_id=first_id,
                    clock=self._clock,
                    wall_clock=self._wall_clock,
                )
                await link.open()
                links.append(link)
        except LinkError:
            for link in links:
                link.close()
            raise
        self.vehicles = links
        self._ticker = asyncio.create_task(self._tick_forever(), name="sim-fleet-ticker")
        logger.info("fleet of %d vehicles on ports %s", len(links), self.ports)

    async def restart(self, index: int, *, kill: bool = True) -> VehicleLink:
        """Restart vehicle ``index`` on its port: killed (nothing saved) or closed cleanly.

        With a ``state_path`` it comes back with its stored plans and signing streams.
        """
        old = self.vehicles[index]
        port = old.port
        if kill:
            old.abort()
        else:
            old.close()
        cfg = old.config
        first_id = cfg.first_plan_id or secrets.randbelow(0x7FFFFFFF) + 1
        link = VehicleLink(
            cfg, port=port, first_plan_id=first_id, clock=self._clock, wall_clock=self._wall_clock
        )
        for attempt in range(100):  # the old socket closes on a later loop iteration
            try:
                await link.open()
                break
            except LinkError:
                if attempt == 99:
                    raise
                await asyncio.sleep(0.01)
        self.vehicles[index] = link
        return link

    async def stop(self) -> None:
        """Stop ticking and close every socket."""
        if self._ticker is not None:
            self._ticker.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._ticker
            self._ticker = None
        for link in self.vehicles:
            link.close()

    async def __aenter__(self) -> SimFleet:
        await self.start()
        return self

    async def __aexit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        await self.stop()

    async def _tick_forever(self) -> None:
        next_s = self._clock()
        while True:
            now = self._clock()
            for link in self.vehicles:
                try:
                    link.tick(now)
                except Exception:  # one broken vehicle must not stop the others
                    logger.exception("vehicle %d tick failed", link.sysid)
            next_s = max(next_s + TICK_S, now)
            await asyncio.sleep(max(0.0, next_s - self._clock()))

    # ---- sync API --------------------------------------------------------------------------------

    @contextlib.contextmanager
    def running(self) -> Iterator[SimFleet]:
        """Run the fleet on its own event loop in a background thread for the ``with`` block."""
        loop = asyncio.new_event_loop()
        started = threading.Event()
        failure: list[BaseException] = []

        def run() -> None:
            asyncio.set_event_loop(loop)
            try:
                loop.run_until_complete(self.start())
            except BaseException as exc:  # reported to the caller below
                failure.append(exc)
                started.set()
                loop.close()
                return
            started.set()
            loop.run_forever()
            loop.run_until_complete(self.stop())
            loop.close()

        thread = threading.Thread(target=run, name="sim-fleet", daemon=True)
        thread.start()
        if not started.wait(THREAD_START_TIMEOUT_S):
            raise LinkError("fleet did not start")
        if failure:
            thread.join()
            raise failure[0]
        try:
            yield self
        finally:
            loop.call_soon_threadsafe(loop.stop)
            thread.join(THREAD_START_TIMEOUT_S)

    # ---- accessors -------------------------------------------------------------------------------

    @property
    def ports(self) -> list[int]:
        """The UDP port of each vehicle, in vehicle order."""
        return [link.port for link in self.vehicles]

    def __len__(self) -> int:
        return len(self.configs)


def wait_until(
    predicate: Callable[[], bool], *, timeout_s: float, interval_s: float = 0.02
) -> bool:
    """Poll ``predicate`` (blocking) until it is true or ``timeout_s`` passes; returns the last value.

    For sync tests against a fleet run with :meth:`SimFleet.running`.
    """
    deadline = time.monotonic() + timeout_s
    while True:
        if predicate():
            return True
        if time.monotonic() >= deadline:
            return bool(predicate())
        time.sleep(interval_s)


__all__ = ["TICK_S", "SimFleet", "wait_until"]
