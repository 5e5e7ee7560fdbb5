"""Pure ASGI middleware of the service: Host allow-list, request body size, audit log.

- :class:`HostAllowList`: a request whose ``Host`` names no configured host gets 400 (a DNS
  rebinding page in a browser cannot reach the service through a name it does not know).
- :class:`BodyLimit`: a body over ``max_bytes`` gets 413 before the application reads it:
  at once from ``Content-Length``, or after ``max_bytes`` of a chunked body (never read whole).
- :class:`LoadShed`: at most ``max_in_flight`` requests are worked on at once; one more waits
  in a queue (first come, first served) of at most ``max_waiting`` for up to
  ``queue_timeout_s``. A request beyond the queue or past its wait, or one over ``rate_per_key``
  a second on average from one ``Authorization`` value (a token bucket, a burst of as many), gets
  429 with ``Retry-After`` before any work is done for it (no key check, no database, no thread),
  so a flood is refused at the cost of parsing its requests. A route that waits on something
  other than work (a plan job with ``?wait=true``) gives its slot back while it waits
  (:func:`released_slot`). ``/v1/health``, event streams and the console's page and files
  (static: a busy service still serves its console, whose API calls then queue like any other)
  are not counted, queued or refused.
- :class:`AuditLog`: every state-changing request (POST, PUT, PATCH, DELETE) is stored once
  answered: which key, which route, which target, the status, the time.
"""

from __future__ import annotations

import asyncio
import collections
import contextlib
import hashlib
import json
import logging
import time
from collections.abc import AsyncIterator
from typing import Any

import anyio.to_thread
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from api.core.auth import AUDIT_SCOPE_KEY
from api.core.problems import ErrorOut

_log = logging.getLogger(__name__)

STATE_CHANGING = frozenset({"POST", "PUT", "PATCH", "DELETE"})


async def send_error(
    send: Send, status: int, body: ErrorOut, headers: dict[str, str] | None = None
) -> None:
    payload = json.dumps(body.model_dump(exclude_none=True)).encode()
    raw = [(b"content-type", b"application/json"), (b"content-length", str(len(payload)).encode())]
    raw += [(k.encode(), v.encode()) for k, v in (headers or {}).items()]
    await send({"type": "http.response.start", "status": status, "headers": raw})
    await send({"type": "http.response.body", "body": payload})


def _header(scope: Scope, name: bytes) -> str | None:
    for key, value in scope.get("headers", ()):
        if key == name:
            return value.decode("latin-1")
    return None


def host_name(host_header: str) -> str:
    """``Host`` without its port, lower case (``[::1]:8000`` -> ``::1``)."""
    host = host_header.strip().lower()
    if host.startswith("["):
        return host[1:].split("]", 1)[0]
    return host.rsplit(":", 1)[0] if host.count(":") == 1 else host


class HostAllowList:
    def __init__(self, app: ASGIApp, *, hosts: list[str]) -> None:
        self.app = app
        self.any = "*" in hosts
        self.hosts = frozenset(hosts)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or self.any:
            await self.app(scope, receive, send)
            return
        host = _header(scope, b"host")
        if host is None or host_name(host) not in self.hosts:
            await send_error(
                send,
                400,
                ErrorOut(
                    error="HostNotAllowed",
                    message="this service does not answer to that Host",
                    field="host",
                ),
            )
            return
        await self.app(scope, receive, send)


class _TooLarge(Exception):
    pass


class BodyLimit:
    def __init__(self, app: ASGIApp, *, max_bytes: int) -> None:
        self.app = app
        self.max_bytes = max_bytes

    def _too_large(self) -> ErrorOut:
        return ErrorOut(
            error="BodyTooLarge",
            message=f"the request body is over this service's limit of {self.max_bytes} bytes",
            field="body",
        )

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        length = _header(scope, b"content-length")
        if length is not None:
            try:
                too_large = int(length) > self.max_bytes
            except ValueError:
                too_large = False
            if too_large:
                await send_error(send, 413, self._too_large(), {"connection": "close"})
                return
            await self.app(scope, receive, send)
            return
        # No Content-Length (chunked): read at most max_bytes, then hand the body on.
        chunks: list[Message] = []
        size = 0
        while True:
            message = await receive()
            chunks.append(message)
            if message["type"] != "http.request":
                break
            size += len(message.get("body", b""))
            if size > self.max_bytes:
                await send_error(send, 413, self._too_large(), {"connection": "close"})
                return
            if not message.get("more_body", False):
                break

        async def replay() -> Message:
            return chunks.pop(0) if chunks else await receive()

        await self.app(scope, replay, send)


#: Scope key of the request's :class:`Slot` (``released_slot`` gives it back during long waits).
SLOT_SCOPE_KEY = "gcqap.slot"


class Slot:
    """A request's place among the ``max_in_flight`` being answered; held from admission to the
    end of the answer, except while the route waits on something that is not work
    (``async with slot.released():`` around a job's or a vehicle's answer)."""

    def __init__(self, shed: LoadShed) -> None:
        self._shed = shed
        self.held = True

    @contextlib.asynccontextmanager
    async def released(self) -> AsyncIterator[None]:
        if not self.held:
            yield
            return
        self._shed._release()
        self.held = False
        try:
            yield
        finally:
            self._shed._reclaim()
            self.held = True


@contextlib.asynccontextmanager
async def released_slot(scope: Scope) -> AsyncIterator[None]:
    """Give the request's work slot back while the body waits (a no-op without one)."""
    slot = scope.get(SLOT_SCOPE_KEY)
    if slot is None:
        yield
        return
    async with slot.released():
        yield


class LoadShed:
    #: Token buckets kept at most (one per Authorization value seen); the idlest go first.
    MAX_BUCKETS = 10_000

    def __init__(
        self,
        app: ASGIApp,
        *,
        max_in_flight: int,
        rate_per_key: float,
        exempt: frozenset[str],
        max_waiting: int,
        queue_timeout_s: float,
        exempt_prefixes: tuple[str, ...] = (),
    ) -> None:
        self.app = app
        self.max_in_flight = max_in_flight
        self.max_waiting = max_waiting
        self.queue_timeout_s = queue_timeout_s
        self.rate = rate_per_key
        self.exempt = exempt  # paths neither counted nor refused
        self.exempt_prefixes = exempt_prefixes  # and the paths under these
        self.in_flight = 0
        self.shed = 0
        self._waiting: collections.deque[asyncio.Future[None]] = collections.deque()
        self._buckets: dict[bytes, tuple[float, float]] = {}  # digest -> (tokens, at)

    @property
    def waiting(self) -> int:
        return len(self._waiting)

    def _take(self, authorization: str) -> bool:
        """One token from the bucket of this Authorization value; False if it is empty."""
        digest = hashlib.blake2b(authorization.encode("latin-1"), digest_size=16).digest()
        now = time.monotonic()
        tokens, at = self._buckets.get(digest, (self.rate, now))
        tokens = min(self.rate, tokens + (now - at) * self.rate)
        if len(self._buckets) >= self.MAX_BUCKETS and digest not in self._buckets:
            idle = sorted(self._buckets.items(), key=lambda kv: kv[1][1])
            for key, _ in idle[: self.MAX_BUCKETS // 10]:
                del self._buckets[key]
        self._buckets[digest] = (tokens - 1.0 if tokens >= 1.0 else tokens, now)
        return tokens >= 1.0

    async def _refuse(self, send: Send, message: str, reason: str) -> None:
        self.shed += 1
        body = ErrorOut(error="Busy", message=message, reason=reason)
        await send_error(send, 429, body, {"retry-after": "1"})

    def _release(self) -> None:
        """A slot is free: hand it to the first waiter still waiting, or count it free."""
        while self._waiting:
            waiter = self._waiting.popleft()
            if not waiter.done():
                waiter.set_result(None)  # the slot passes to it: in_flight unchanged
                return
        self.in_flight -= 1

    def _reclaim(self) -> None:
        """A released slot is taken again at once (the limit may be passed for a moment:
        that request's work has already been admitted)."""
        self.in_flight += 1

    async def _admit(self) -> bool:
        """A slot now, or after waiting in the queue; False when the queue is full or the
        wait exceeds ``queue_timeout_s``."""
        if self.in_flight < self.max_in_flight and not self._waiting:
            self.in_flight += 1
            return True
        if len(self._waiting) >= self.max_waiting:
            return False
        waiter: asyncio.Future[None] = asyncio.get_running_loop().create_future()
        self._waiting.append(waiter)
        try:
            await asyncio.wait_for(asyncio.shield(waiter), self.queue_timeout_s)
            return True
        except TimeoutError:
            if waiter.done():  # handed a slot just as the wait ended: keep it
                return True
            waiter.cancel()
            return False
        except asyncio.CancelledError:
            if waiter.done() and not waiter.cancelled():
                self._release()  # handed a slot, but the client went away
            else:
                waiter.cancel()
            raise

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        path = scope.get("path", "")
        if scope["type"] != "http" or path in self.exempt or path.startswith(self.exempt_prefixes):
            await self.app(scope, receive, send)
            return
        authorization = _header(scope, b"authorization")
        if authorization is not None and not self._take(authorization):
            await self._refuse(
                send,
                "this key is over its request rate; retry after the Retry-After seconds",
                f"limit {self.rate:g} requests a second per key",
            )
            return
        if not await self._admit():
            await self._refuse(
                send,
                f"the service is answering {self.in_flight} requests and {len(self._waiting)} "
                "are waiting; retry after the Retry-After seconds",
                f"limit {self.max_in_flight} requests at once, {self.max_waiting} waiting "
                f"at most {self.queue_timeout_s:g} s",
            )
            return
        slot = Slot(self)
        scope[SLOT_SCOPE_KEY] = slot
        try:
            await self.app(scope, receive, send)
        finally:
            if slot.held:  # always, once released() has reclaimed it
                self._release()


class AuditLog:
    def __init__(self, app: ASGIApp, *, audit_of: Any, prefix: str = "") -> None:
        self.app = app
        self.audit_of = audit_of  # () -> AuditStore | None (it opens in the lifespan)
        self.prefix = prefix  # of the included routers (their routes' paths may lack it)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or scope["method"] not in STATE_CHANGING:
            await self.app(scope, receive, send)
            return
        ctx: dict[str, Any] = scope.setdefault(AUDIT_SCOPE_KEY, {})
        status = 500

        async def send_status(message: Message) -> None:
            nonlocal status
            if message["type"] == "http.response.start":
                status = int(message["status"])
            await send(message)

        try:
            await self.app(scope, receive, send_status)
        finally:
            audit = self.audit_of()
            if audit is not None:
                route = scope.get("route")
                route_path = getattr(route, "path", None)
                if route_path is None:
                    route_path = scope.get("path", "")
                elif not route_path.startswith(self.prefix):
                    route_path = self.prefix + route_path
                params = scope.get("path_params") or {}
                target = ctx.get("target") or next(iter(params.values()), None)
                try:
                    await anyio.to_thread.run_sync(
                        lambda: audit.add(
                            key=ctx.get("key"),
                            method=scope["method"],
                            path=scope.get("path", ""),
                            action=ctx.get("action") or f"{scope['method']} {route_path}",
                            target=None if target is None else str(target),
                            status=status,
                        )
                    )
                except Exception:
                    _log.exception("could not write the audit record")


__all__ = [
    "SLOT_SCOPE_KEY",
    "AuditLog",
    "BodyLimit",
    "HostAllowList",
    "LoadShed",
    "Slot",
    "host_name",
    "released_slot",
    "send_error",
]
