"""The service's event stream: every plan, upload, vehicle, flight and sweep event, numbered.

:class:`EventBus` keeps the last ``retention`` events in memory with increasing ids; publishers
on any thread call :meth:`EventBus.publish`; ``GET /v1/events`` (server-sent events) replays the
retained events after the client's ``Last-Event-ID`` and then follows new ones, so a client that
reconnects misses nothing that is still retained.
"""

from __future__ import annotations

import asyncio
import datetime as dt
import itertools
import threading
import time
from collections import deque
from collections.abc import AsyncIterator, Callable
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True, slots=True)
class Event:
    id: int
    time: dt.datetime
    kind: str  # plan.progress, upload.done, vehicle.link_lost, flight.state, ...
    plan_id: str | None
    vehicle_id: str | None
    flight_id: str | None
    upload_id: str | None
    data: dict[str, Any]
    sweep_id: str | None = None

    def json(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "id": self.id,
            "time": self.time.isoformat().replace("+00:00", "Z"),
            "kind": self.kind,
        }
        for name in ("plan_id", "vehicle_id", "flight_id", "upload_id", "sweep_id"):
            value = getattr(self, name)
            if value is not None:
                out[name] = value
        out["data"] = self.data
        return out


class EventBus:
    def __init__(self, *, retention: int = 2000) -> None:
        self._events: deque[Event] = deque(maxlen=retention)
        # Ids keep growing across restarts (they start from the wall clock in microseconds), so a
        # client's Last-Event-ID from before a restart is older than every new event: it gets a
        # gap event and then everything new, never a silent skip.
        self._first_id = int(time.time() * 1_000_000)
        self._ids = itertools.count(self._first_id)
        self._lock = threading.Lock()
        self._loop: asyncio.AbstractEventLoop | None = None
        self._waiters: set[asyncio.Event] = set()
        self._taps: list[Callable[[Event], None]] = []
        self.closed = False

    def bind(self, loop: asyncio.AbstractEventLoop) -> None:
        """The loop the subscribers run on (publishers on other threads wake them through it)."""
        self._loop = loop

    def tap(self, callback: Callable[[Event], None]) -> None:
        """Call ``callback`` with every event, on the publisher's thread (metrics)."""
        self._taps.append(callback)

    def publish(
        self,
        kind: str,
        data: dict[str, Any] | None = None,
        *,
        plan_id: str | None = None,
        vehicle_id: str | None = None,
        flight_id: str | None = None,
        upload_id: str | None = None,
        sweep_id: str | None = None,
    ) -> Event:
        with self._lock:
            event = Event(
                next(self._ids),
                dt.datetime.now(dt.UTC),
                kind,
                plan_id,
                vehicle_id,
                flight_id,
                upload_id,
                dict(data or {}),
                sweep_id,
            )
            self._events.append(event)
        for tap in self._taps:
            tap(event)
        self._wake()
        return event

    def _wake(self) -> None:
        loop = self._loop
        if loop is None or loop.is_closed():
            return

        def wake() -> None:
            for w in list(self._waiters):
                w.set()

        try:
            running = asyncio.get_running_loop()
        except RuntimeError:
            running = None
        if running is loop:
            wake()
        else:
            loop.call_soon_threadsafe(wake)

    def close(self) -> None:
        self.closed = True
        self._wake()

    def since(self, last_id: int) -> list[Event]:
        with self._lock:
            return [e for e in self._events if e.id > last_id]

    @property
    def oldest_id(self) -> int:
        with self._lock:
            return self._events[0].id if self._events else 0

    @property
    def newest_id(self) -> int:
        """The id of the newest event published (one below the first id while there is none):
        following from it gives only the events published afterwards."""
        with self._lock:
            return self._events[-1].id if self._events else self._first_id - 1

    async def follow(
        self, last_id: int, *, keepalive_s: float = 15.0
    ) -> AsyncIterator[Event | None]:
        """Retained events after ``last_id``, then new ones as they come; None = keep-alive."""
        waiter = asyncio.Event()
        self._waiters.add(waiter)
        try:
            while not self.closed:
                waiter.clear()
                events = self.since(last_id)
                for e in events:
                    yield e
                    last_id = e.id
                if events:
                    continue
                try:
                    await asyncio.wait_for(waiter.wait(), keepalive_s)
                except TimeoutError:
                    yield None
        finally:
            self._waiters.discard(waiter)


__all__ = ["Event", "EventBus"]
