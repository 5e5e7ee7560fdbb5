"""The service's admission control (:class:`api.core.middleware.LoadShed`) on a bare ASGI app whose
requests finish when the test says: places, the waiting queue, its bounds, released places."""

from __future__ import annotations

import asyncio
import json
from typing import Any

import pytest

from api.core.middleware import LoadShed, released_slot

pytestmark = pytest.mark.timeout(30)


class App:
    """Each request waits for its own event ('/wait' also gives its place back meanwhile)."""

    def __init__(self) -> None:
        self.started: list[str] = []
        self.gates: dict[str, asyncio.Event] = {}

    async def __call__(self, scope: dict[str, Any], receive: Any, send: Any) -> None:
        name = scope["query_string"].decode()
        self.started.append(name)
        gate = self.gates.setdefault(name, asyncio.Event())
        if scope["path"] == "/wait":
            async with released_slot(scope):
                await gate.wait()
        else:
            await gate.wait()
        await send({"type": "http.response.start", "status": 200, "headers": []})
        await send({"type": "http.response.body", "body": b"ok"})


async def call(shed: LoadShed, name: str, path: str = "/work") -> tuple[int, dict[str, Any]]:
    sent: list[dict[str, Any]] = []

    async def send(message: dict[str, Any]) -> None:
        sent.append(message)

    async def receive() -> dict[str, Any]:
        return {"type": "http.request", "body": b"", "more_body": False}

    scope = {"type": "http", "path": path, "query_string": name.encode(), "headers": []}
    await shed(scope, receive, send)
    body = b"".join(m.get("body", b"") for m in sent if m["type"] == "http.response.body")
    status = sent[0]["status"]
    return status, (json.loads(body) if status != 200 else {})


async def until(predicate: Any) -> None:
    async with asyncio.timeout(10):
        while not predicate():
            await asyncio.sleep(0)


async def one_place_taken(
    *, max_waiting: int, queue_timeout_s: float
) -> tuple[App, LoadShed, asyncio.Task[tuple[int, dict[str, Any]]]]:
    """A shed of one place, held by request "busy" until its gate is set."""
    app = App()
    shed = LoadShed(
        app,
        max_in_flight=1,
        rate_per_key=1e9,
        exempt=frozenset({"/health"}),
        max_waiting=max_waiting,
        queue_timeout_s=queue_timeout_s,
    )
    busy = asyncio.create_task(call(shed, "busy"))
    await until(lambda: shed.in_flight == 1)
    return app, shed, busy


async def test_a_request_past_the_places_waits_its_turn_and_is_served_first_come_first() -> None:
    app = App()
    shed = LoadShed(
        app,
        max_in_flight=2,
        rate_per_key=1e9,
        exempt=frozenset(),
        max_waiting=4,
        queue_timeout_s=20,
    )
    tasks = [asyncio.create_task(call(shed, f"r{i}")) for i in range(5)]
    await until(lambda: shed.waiting == 3)
    assert app.started == ["r0", "r1"] and shed.in_flight == 2
    app.gates["r1"].set()
    await until(lambda: len(app.started) == 3)
    assert app.started[2] == "r2" and shed.in_flight == 2  # the place passed on, first in line
    for name in ("r0", "r2", "r3", "r4"):
        app.gates.setdefault(name, asyncio.Event()).set()
    assert [s for s, _ in await asyncio.gather(*tasks)] == [200] * 5
    assert shed.in_flight == 0 and shed.waiting == 0 and shed.shed == 0


async def test_past_the_queue_or_past_its_wait_the_answer_is_429_with_the_limits() -> None:
    app, shed, busy = await one_place_taken(max_waiting=1, queue_timeout_s=0.2)
    queued = asyncio.create_task(call(shed, "queued"))
    await until(lambda: shed.waiting == 1)
    status, body = await call(shed, "over")  # the queue is full: at once
    assert status == 429 and body["error"] == "Busy"
    assert "limit 1 requests at once, 1 waiting" in body["reason"]
    status, body = await queued  # waited 0.2 s for the place: refused
    assert status == 429 and "at most 0.2 s" in body["reason"]
    assert "over" not in app.started and "queued" not in app.started  # no work done for them
    app.gates["busy"].set()
    assert (await busy)[0] == 200
    assert shed.in_flight == 0 and shed.waiting == 0 and shed.shed == 2


async def test_a_request_that_waits_on_something_else_gives_its_place_back() -> None:
    app = App()
    shed = LoadShed(
        app,
        max_in_flight=1,
        rate_per_key=1e9,
        exempt=frozenset(),
        max_waiting=0,
        queue_timeout_s=0.1,
    )
    waiting = asyncio.create_task(call(shed, "job", "/wait"))
    await until(lambda: "job" in app.started)
    assert shed.in_flight == 0  # released while it waits
    worker = asyncio.create_task(call(shed, "work"))
    await until(lambda: "work" in app.started)
    app.gates["job"].set()  # the wait ends while the other request holds the only place
    assert (await waiting)[0] == 200  # it finishes its answer (the limit passed for a moment)
    app.gates["work"].set()
    assert (await worker)[0] == 200
    assert shed.in_flight == 0


async def test_a_client_gone_while_waiting_leaves_no_place_taken() -> None:
    app, shed, busy = await one_place_taken(max_waiting=4, queue_timeout_s=20)
    gone = asyncio.create_task(call(shed, "gone"))
    await until(lambda: shed.waiting == 1)
    gone.cancel()
    with pytest.raises(asyncio.CancelledError):
        await gone
    app.gates["busy"].set()
    assert (await busy)[0] == 200
    assert shed.in_flight == 0
    app.gates["next"] = asyncio.Event()
    app.gates["next"].set()
    assert (await call(shed, "next"))[0] == 200 and shed.in_flight == 0


async def test_exempt_paths_are_neither_counted_nor_queued() -> None:
    app, shed, busy = await one_place_taken(max_waiting=0, queue_timeout_s=0.1)
    app.gates["h"] = asyncio.Event()
    app.gates["h"].set()
    assert (await call(shed, "h", "/health"))[0] == 200 and shed.in_flight == 1
    # the paths under an exempt prefix too (the console's files), but not its neighbours
    shed.exempt_prefixes = ("/console/",)
    assert (await call(shed, "h", "/console/js/app.js"))[0] == 200 and shed.in_flight == 1
    assert (await call(shed, "h", "/consoles"))[0] == 429
    app.gates["busy"].set()
    assert (await busy)[0] == 200
