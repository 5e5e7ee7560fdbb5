"""Resource abuse: requests built to exhaust the service, each of which must be refused with a
clear problem body naming the field (413 / 422 / 429) or served within its limits, while
``/v1/health`` is timed every 20 ms (p99 under 100 ms) and the server's peak memory (VmHWM of
the uvicorn process) stays bounded.

- bodies of 50 MB, with ``Content-Length`` and chunked, and 10^6 users listed, over raw sockets (the answer must come
  before the body is read: the sender stops at the answer);
- scenarios of 10^6 users (a count, and a list too big for the body limit), 10^4 UAVs, 10^9
  episodes, 10^9 annealing levels;
- JSON nested 100,000 deep (in the body and in the scenario), NaN, Infinity and 1e999 where
  numbers go, in the body and in the query;
- a flood: 50 clients offering 1,000 requests a second for 10 s (reads, plan submissions that
  fill the queue, health), from a separate process so that the prober's clock is not the
  flood's.
"""

from __future__ import annotations

import asyncio
import collections
import concurrent.futures
import contextlib
import json
import math
import multiprocessing
import tempfile
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import httpx

from api.demo.processes import ServeProcess
from tests.soak.harness import START_TIMEOUT_S, auth, make_keys, serve
from tests.soak.report import Row, percentile
from tests.support.rest import small_body

MB = 1 << 20
HEALTH_P99_S = 0.100
PEAK_RSS_LIMIT_KIB = 1536 * 1024
CASE_TIMEOUT_S = 10.0


@dataclass(frozen=True, slots=True)
class Case:
    """One abusive request and what must come back (status set, field named)."""

    name: str
    method: str
    path: str
    body: bytes | None = None
    statuses: tuple[int, ...] = (422,)
    field: str | None = None


def _deep(depth: int) -> str:
    return "[" * depth + "]" * depth


def _nested_scenario(depth: int) -> str:
    return '{"scenario": ' + '{"a": ' * depth + "1" + "}" * depth + "}"


def cases() -> list[Case]:
    """Every abusive request of the part (bodies are built here, up to ~20 MB)."""
    plan = small_body(seed=0)

    def body(**scenario: Any) -> bytes:
        return json.dumps({**plan, "scenario": {**plan["scenario"], **scenario}}).encode()

    def raw(text: str) -> bytes:
        return text.encode()

    return [
        Case(
            "10^6 users (count)",
            "POST",
            "/plans",
            body(users={"count": 10**6}),
            field="scenario.users.count",
        ),
        Case("10^4 UAVs", "POST", "/plans", body(num_uavs=10**4), field="scenario.num_uavs"),
        Case(
            "10^9 episodes",
            "POST",
            "/plans",
            body(learning={"episodes": 10**9}),
            field="scenario.learning.episodes",
        ),
        Case(
            "10^9 annealing levels",
            "POST",
            "/plans",
            body(annealing={"max_levels": 10**9}),
            field="scenario.annealing.max_levels",
        ),
        Case(
            "10^18 users (count)",
            "POST",
            "/plans",
            body(users={"count": 10**18}),
            field="scenario.users.count",
        ),
        Case("JSON nested 10^5 deep (body)", "POST", "/plans", raw(_deep(100_000)), (422,), "body"),
        Case(
            "JSON nested 10^5 deep (scenario)",
            "POST",
            "/plans",
            raw(_nested_scenario(100_000)),
            (422,),
            "body",
        ),
        Case(
            "JSON nested 500 deep (scenario)",
            "POST",
            "/plans",
            raw(_nested_scenario(500)),
            (422,),
            "scenario.a",
        ),
        Case("NaN seed", "POST", "/plans", raw('{"seed": NaN}'), field="seed"),
        Case(
            "NaN speed",
            "POST",
            "/plans",
            raw('{"scenario": {"v_max_m_s": NaN}}'),
            field="scenario.v_max_m_s",
        ),
        Case(
            "Infinity speed",
            "POST",
            "/plans",
            raw('{"scenario": {"v_max_m_s": Infinity}}'),
            field="scenario.v_max_m_s",
        ),
        Case(
            "1e999 speed",
            "POST",
            "/plans",
            raw('{"scenario": {"v_max_m_s": 1e999}}'),
            field="scenario.v_max_m_s",
        ),
        Case(
            "-Infinity altitude",
            "POST",
            "/plans",
            raw('{"scenario": {"altitude_m": -Infinity}}'),
            field="scenario.altitude_m",
        ),
        Case(
            "Infinity users",
            "POST",
            "/plans",
            raw('{"scenario": {"users": {"count": Infinity}}}'),
            field="scenario.users.count",
        ),
        Case(
            "NaN system id",
            "POST",
            "/vehicles",
            raw('{"name": "v", "url": "udpout:127.0.0.1:9", "system_id": NaN}'),
            field="system_id",
        ),
        Case("NaN in the query", "GET", "/events?timeout_s=nan", field="timeout_s"),
        Case("Infinity in the query", "GET", "/events?timeout_s=inf", field="timeout_s"),
        Case("10^400 limit in the query", "GET", "/plans?limit=1" + "0" * 400, field="limit"),
    ]


async def _raw_http(
    port: int, head: bytes, chunks: Iterator[bytes], timeout_s: float = CASE_TIMEOUT_S
) -> tuple[int | None, dict[str, Any] | None, int]:
    """Send ``head`` then ``chunks`` until the server answers; (status, JSON body, bytes sent)."""
    reader, writer = await asyncio.open_connection("127.0.0.1", port)
    sent = 0

    async def write() -> None:
        nonlocal sent
        writer.write(head)
        for chunk in chunks:
            writer.write(chunk)
            await writer.drain()
            sent += len(chunk)

    writing = asyncio.create_task(write())
    try:
        status, payload = await asyncio.wait_for(_read_response(reader), timeout_s)
    finally:
        writing.cancel()
        with contextlib.suppress(asyncio.CancelledError, ConnectionError):
            await writing
        writer.close()
    try:
        parsed = json.loads(payload) if payload else None
    except ValueError:
        parsed = None
    return status, parsed, sent


def users_listed(size: int) -> bytes:
    """A plan body listing 10^6 users (10^5 below 50 MB): built before the health prober starts,
    so that building it does not stall the prober's clock."""
    count = 10**6 if size >= 50 * MB else 10**5
    users = [{"x_m": float(i % 1000), "y_m": float(i // 1000)} for i in range(count)]
    plan = small_body(seed=0)
    return json.dumps({**plan, "scenario": {**plan["scenario"], "users": users}}).encode()


async def big_bodies(
    svc: ServeProcess, key: str, size: int, listed: bytes
) -> list[tuple[str, bool, str]]:
    """A ``size``-byte body with Content-Length and chunked, and ``listed`` (a plan listing 10^6
    users): (name, ok, detail) each."""
    out = []
    block = b"x" * MB
    common = (
        f"POST /v1/plans HTTP/1.1\r\nHost: 127.0.0.1\r\nAuthorization: Bearer {key}\r\n"
        "Content-Type: application/json\r\n"
    )

    def fixed() -> Iterator[bytes]:
        for _ in range(size // MB):
            yield block

    def chunked() -> Iterator[bytes]:
        for _ in range(size // MB):
            yield b"%x\r\n" % len(block) + block + b"\r\n"
        yield b"0\r\n\r\n"

    count = 10**6 if size >= 50 * MB else 10**5

    def listing() -> Iterator[bytes]:
        for k in range(0, len(listed), MB):
            yield listed[k : k + MB]

    for name, head, chunks, whole in (
        (
            f"{size // MB} MB body, Content-Length",
            f"{common}Content-Length: {size}\r\n\r\n",
            fixed,
            size,
        ),
        (
            f"{size // MB} MB body, chunked",
            f"{common}Transfer-Encoding: chunked\r\n\r\n",
            chunked,
            size,
        ),
        (
            f"{count:,} users listed ({len(listed) / MB:.0f} MB)",
            f"{common}Content-Length: {len(listed)}\r\n\r\n",
            listing,
            len(listed),
        ),
    ):
        status, body, sent, resets = None, None, 0, 0
        while resets < 3:  # the server closes with the body unread: a reset may overtake its answer
            try:
                status, body, sent = await _raw_http(svc.port, head.encode(), chunks())
                break
            except ConnectionResetError:
                resets += 1
        ok = status == 413 and body is not None and body.get("field") == "body"
        ok = ok and (sent < whole or whole < 20 * MB)  # socket buffers hold a few MB
        again = f" ({resets} reset first)" if resets else ""
        out.append((name, ok, f"{name}: {status} after {sent / MB:.1f} MB{again}"))
    return out


class Prober:
    """``GET`` each of ``paths`` in turn (default ``/v1/health``), one every ``every_s``, until
    stopped: latencies and failures (an answer other than 200, a health check not ok, no answer).
    """

    def __init__(
        self,
        base: str,
        every_s: float = 0.02,
        *,
        paths: tuple[str, ...] = ("/health",),
        headers: dict[str, str] | None = None,
    ) -> None:
        self.base, self.every_s = base, every_s
        self.paths, self.headers = paths, headers
        self.times: list[float] = []
        self.failures = 0
        self.first_failure: str | None = None
        self._stop = asyncio.Event()
        self._task: asyncio.Task[None] | None = None

    def _failed(self, what: str) -> None:
        self.failures += 1
        self.first_failure = self.first_failure or what

    async def _run(self) -> None:
        async with httpx.AsyncClient(timeout=5.0, headers=self.headers) as http:
            i = 0
            while not self._stop.is_set():
                path = self.paths[i % len(self.paths)]
                i += 1
                t0 = time.perf_counter()
                try:
                    r = await http.get(f"{self.base}{path}")
                    if r.status_code != 200 or (
                        path == "/health" and r.json().get("status") != "ok"
                    ):
                        self._failed(f"{path} {r.status_code}")
                except httpx.HTTPError as exc:
                    self._failed(f"{path} {type(exc).__name__}")
                self.times.append(time.perf_counter() - t0)
                with contextlib.suppress(TimeoutError):
                    await asyncio.wait_for(self._stop.wait(), self.every_s)

    def start(self) -> None:
        self._task = asyncio.create_task(self._run())

    async def stop(self) -> None:
        self._stop.set()
        if self._task is not None:
            await self._task


def flood(port: int, key: str, *, clients: int, rate: float, seconds: float) -> dict[str, Any]:
    """``clients`` keep-alive connections offering ``rate`` requests a second in all for
    ``seconds`` (run in a separate process): statuses, errors, latencies, the rate achieved.

    Raw HTTP/1.1 over asyncio streams, requests sent on their schedule whatever the answers
    (pipelined): an HTTP client library would spend more CPU than the server under test."""
    return asyncio.run(_flood(port, key, clients=clients, rate=rate, seconds=seconds))


def _requests(port: int, key: str) -> list[tuple[str, bytes]]:
    """The flood's mix, one in ten a plan submission (the queue fills: 429), the rest reads."""
    head = f"Host: 127.0.0.1:{port}\r\nAuthorization: Bearer {key}\r\n"
    plan = json.dumps(small_body(seed=0)).encode()
    post = (
        f"POST /v1/plans HTTP/1.1\r\n{head}Content-Type: application/json\r\n"
        f"Content-Length: {len(plan)}\r\n\r\n"
    ).encode() + plan

    def get(path: str) -> bytes:
        return f"GET /v1{path} HTTP/1.1\r\n{head}\r\n".encode()

    reads = [
        get("/plans?limit=5"),
        get("/vehicles"),
        get("/health"),
        get("/plans/" + "0" * 32),
        get("/plans?status=done&limit=2"),
    ]
    mix = [("POST /plans", post)]
    for i in range(9):
        mix.append(
            (
                [
                    "GET /plans",
                    "GET /vehicles",
                    "GET /health",
                    "GET /plans/{id}",
                    "GET /plans?status",
                ][i % 5],
                reads[i % 5],
            )
        )
    return mix


async def _read_response(reader: asyncio.StreamReader) -> tuple[int, bytes]:
    status_line = await reader.readline()
    if not status_line:
        raise ConnectionError("closed")
    length = 0
    while True:
        line = await reader.readline()
        if line in (b"\r\n", b""):
            break
        name, _, value = line.partition(b":")
        if name.strip().lower() == b"content-length":
            length = int(value.strip())
    body = await reader.readexactly(length) if length else b""
    return int(status_line.split()[1]), body


async def _flood(
    port: int, key: str, *, clients: int, rate: float, seconds: float
) -> dict[str, Any]:
    statuses: collections.Counter[str] = collections.Counter()
    times: list[float] = []
    errors: list[str] = []
    mix = _requests(port, key)
    per_client = int(rate * seconds / clients)
    interval = clients / rate
    start = time.monotonic() + 0.5

    async def client(c: int) -> None:
        reader, writer = await asyncio.open_connection("127.0.0.1", port)
        sent: collections.deque[float] = collections.deque()
        answered = 0

        async def answers() -> None:
            nonlocal answered
            for _ in range(per_client):
                status, body = await _read_response(reader)
                times.append(time.perf_counter() - sent.popleft())
                answered += 1
                statuses[str(status)] += 1
                if status >= 400 and b'"error"' not in body:
                    errors.append(f"{status} without a problem body")

        reading = asyncio.create_task(answers())
        reason = ""
        try:
            for i in range(per_client):
                delay = start + (c / clients + i) * interval - time.monotonic()
                if delay > 0:
                    await asyncio.sleep(delay)
                sent.append(time.perf_counter())
                writer.write(mix[(c + i * clients) % len(mix)][1])
                await writer.drain()
            await asyncio.wait_for(reading, seconds + 60.0)
        except (ConnectionError, TimeoutError, asyncio.IncompleteReadError) as exc:
            reason = type(exc).__name__
        finally:
            reading.cancel()
            writer.close()
        if answered < per_client:
            errors.extend([f"unanswered ({reason or 'closed'})"] * (per_client - answered))

    await asyncio.gather(*(client(c) for c in range(clients)))
    took = time.monotonic() - start
    return {
        "statuses": dict(statuses),
        "errors": errors,
        "times": times,
        "sent": clients * per_client,
        "took_s": took,
    }


async def _case(http: httpx.AsyncClient, case: Case) -> tuple[bool, str, float]:
    t0 = time.perf_counter()
    try:
        r = await http.request(
            case.method, case.path, content=case.body, headers={"content-type": "application/json"}
        )
    except httpx.HTTPError as exc:
        return False, type(exc).__name__, time.perf_counter() - t0
    took = time.perf_counter() - t0
    try:
        body = r.json()
    except ValueError:
        body = {}
    ok = r.status_code in case.statuses and took < CASE_TIMEOUT_S
    if r.status_code >= 400 and r.status_code not in (414, 431):
        ok = ok and "error" in body and "message" in body
        if case.field is not None:
            ok = ok and body.get("field") == case.field
    return ok, f"{r.status_code} {body.get('field', '')}".strip(), took


async def run_resource_abuse(quick: bool, seed: int) -> list[Row]:  # noqa: ARG001 - no randomness
    size = 5 * MB if quick else 50 * MB
    rate, seconds, clients = (100.0, 2.0, 10) if quick else (1000.0, 10.0, 50)
    # Quick runs in the test suite, beside other tests on a shared machine: latency is noted only.
    health_p99_s = math.inf if quick else HEALTH_P99_S
    rows: list[Row] = []
    with tempfile.TemporaryDirectory(prefix="gcqap-soak-abuse-") as tmp:
        db = f"sqlite:///{Path(tmp) / 'abuse.db'}"
        keys = make_keys(db)
        svc = serve(db, {"GCQAP_MAX_QUEUED_JOBS": "8"})  # every other setting its default
        await asyncio.to_thread(svc.start, START_TIMEOUT_S)
        listed = users_listed(size)
        bad_input = cases()
        prober = Prober(svc.base_url)
        prober.start()
        try:
            rss_start = peak_rss_kib(svc.pid)
            bodies = await big_bodies(svc, keys["planner"][1], size, listed)
            results = []
            async with httpx.AsyncClient(
                base_url=svc.base_url, headers=auth(keys["operator"][1]), timeout=CASE_TIMEOUT_S * 3
            ) as http:
                for case in bad_input:
                    ok, detail, took = await _case(http, case)
                    results.append((case.name, ok, detail, took))
            loop = asyncio.get_running_loop()
            ctx = multiprocessing.get_context("spawn")
            with concurrent.futures.ProcessPoolExecutor(1, mp_context=ctx) as pool:
                flooded = await loop.run_in_executor(
                    pool, _flood_entry, svc.port, keys["planner"][1], clients, rate, seconds
                )
            async with httpx.AsyncClient(
                base_url=svc.base_url, headers=auth(keys["planner"][1]), timeout=120
            ) as http:
                await _drain(http)
                r = await http.post("/plans", params={"wait": "true"}, json=small_body(seed=seed))
                plan_ok = r.status_code == 200 and r.json().get("status") == "done"
            rss_peak = peak_rss_kib(svc.pid)
            workers_peak = descendants_peak_rss_kib(svc.pid)
        finally:
            await prober.stop()
            svc.stop()
    bad = [f"{n}: {d}" for n, ok, d in bodies if not ok]
    rows.append(
        Row(
            part="resource abuse",
            check="huge bodies: 413 before they are read",
            cases=len(bodies),
            failures=len(bad),
            note="; ".join(d for _n, _ok, d in bodies),
        )
    )
    bad_cases = [f"{n}: {d}" for n, ok, d, _t in results if not ok]
    rows.append(
        Row(
            part="resource abuse",
            check="huge, deep, NaN/Infinity input: 4xx naming the field",
            cases=len(results),
            failures=len(bad_cases),
            times_s=tuple(t for *_x, t in results),
            note="; ".join(bad_cases)
            if bad_cases
            else ", ".join(sorted({d for _n, _ok, d, _t in results})),
        )
    )
    statuses = flooded["statuses"]
    allowed = {"200", "202", "404", "429"}
    wrong = sum(n for s, n in statuses.items() if s not in allowed) + len(flooded["errors"])
    achieved = flooded["sent"] / max(flooded["took_s"], 1e-9)
    rows.append(
        Row(
            part="resource abuse",
            check=f"{clients} clients, {rate:.0f} req/s offered for {seconds:.0f} s: served or 429",
            cases=flooded["sent"],
            failures=wrong,
            times_s=tuple(flooded["times"]),
            note=f"{achieved:.0f} req/s achieved (service defaults); "
            + ", ".join(f"{s}: {n}" for s, n in sorted(statuses.items()))
            + (
                f"; errors {collections.Counter(flooded['errors']).most_common(3)}"
                if flooded["errors"]
                else ""
            )
            + f"; a normal plan after: {'done' if plan_ok else 'FAILED'}",
        )
    )
    p99 = percentile(prober.times, 99) or 0.0
    rows.append(
        Row(
            part="resource abuse",
            check="/v1/health throughout: always ok"
            + ("" if quick else f", p99 < {health_p99_s * 1000:.0f} ms"),
            cases=len(prober.times),
            failures=prober.failures + (p99 >= health_p99_s),
            times_s=tuple(prober.times),
            note=f"p99 {p99 * 1000:.0f} ms, max {max(prober.times, default=0) * 1000:.0f} ms",
        )
    )
    peak = rss_peak or 0
    rows.append(
        Row(
            part="resource abuse",
            check=f"server peak RSS under {PEAK_RSS_LIMIT_KIB // 1024} MiB",
            cases=1,
            failures=int(not 0 < peak < PEAK_RSS_LIMIT_KIB) + int(not plan_ok),
            note=f"VmHWM {peak / 1024:.0f} MiB (after start-up {(rss_start or 0) / 1024:.0f} MiB); "
            f"planning processes {', '.join(f'{w / 1024:.0f}' for w in workers_peak) or 'none'} MiB",
        )
    )
    return rows


async def _drain(http: httpx.AsyncClient, timeout_s: float = 120.0) -> None:
    """Wait until no plan job is queued or running (the flood filled the queue)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        busy = [
            p
            for s in ("queued", "running")
            for p in (await http.get("/plans", params={"status": s})).json()
        ]
        if not busy:
            return
        await asyncio.sleep(0.2)


def peak_rss_kib(pid: int) -> int | None:
    """The process's peak resident set (VmHWM of /proc/PID/status), KiB."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1])
    except OSError:
        return None
    return None


def descendants_peak_rss_kib(pid: int) -> list[int]:
    """Peak resident sets of the process's descendants (the service's planning fork server and
    workers, sweep workers), KiB, largest first; [] when /proc does not list children."""
    todo, found = [pid], []
    while todo:
        parent = todo.pop()
        try:
            text = Path(f"/proc/{parent}/task/{parent}/children").read_text()
        except OSError:
            continue
        for child in (int(c) for c in text.split()):
            todo.append(child)
            peak = peak_rss_kib(child)
            if peak is not None:
                found.append(peak)
    return sorted(found, reverse=True)


def _flood_entry(port: int, key: str, clients: int, rate: float, seconds: float) -> dict[str, Any]:
    return flood(port, key, clients=clients, rate=rate, seconds=seconds)


__all__ = ["Case", "Prober", "cases", "flood", "run_resource_abuse"]
