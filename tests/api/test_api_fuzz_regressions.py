"""Failures the campaign's API fuzz (``python -m tests.soak --parts api-fuzz``, schemathesis) and
resource abuse found, one test each."""

from __future__ import annotations

import asyncio

import pytest

from tests.support.rest import ApiClient, ClientFactory, long_body


@pytest.mark.parametrize("path", ["/plans", "/audit"])
async def test_an_offset_past_64_bits_is_422_not_500(client: ApiClient, path: str) -> None:
    r = await client.get(path, params={"offset": "197773263793265311744"})
    assert r.status_code == 422, r.text
    assert r.json()["field"] == "offset"
    assert (await client.get(path, params={"offset": 10**9})).status_code == 200


@pytest.mark.parametrize(
    ("method", "path", "allow"),
    [
        ("OPTIONS", "/plans", "GET, POST"),
        ("PUT", "/vehicles", "GET, POST"),
        ("OPTIONS", "/vehicles/abc", "DELETE, GET"),
        ("PATCH", "/keys", "GET, POST"),
        ("DELETE", "/flights", "GET, POST"),
        ("OPTIONS", "/plans/abc/uploads", "GET, POST"),
    ],
)
async def test_405_allow_names_every_method_of_the_path(
    client: ApiClient, method: str, path: str, allow: str
) -> None:
    r = await client.request(method, path)
    assert r.status_code == 405 and r.headers["allow"] == allow, (r.status_code, r.headers)
    assert r.json()["error"] == "HTTPException"


# --- found by the resource-abuse part (``python -m tests.soak --parts resource-abuse``) ------------
@pytest.mark.parametrize("depth", [1_000, 100_000])
async def test_json_nested_too_deep_is_422_naming_the_body(client: ApiClient, depth: int) -> None:
    for text in (
        "[" * depth + "]" * depth,
        '{"scenario": ' + '{"a": ' * depth + "1" + "}" * depth + "}",
    ):
        r = await client.post("/plans", content=text, headers={"content-type": "application/json"})
        assert r.status_code == 422 and r.json()["field"] == "body", r.text
    assert (await client.get("/plans")).json() == []


async def test_a_union_field_is_named_as_the_body_spells_it(client: ApiClient) -> None:
    for count in ("10" * 10, "Infinity"):
        text = '{"scenario": {"users": {"count": ' + count + "}}}"
        r = await client.post("/plans", content=text, headers={"content-type": "application/json"})
        assert r.status_code == 422 and r.json()["field"] == "scenario.users.count", r.text


@pytest.mark.parametrize("value", ["inf", "-inf", "nan", "1e999"])
async def test_a_non_finite_events_timeout_is_422_not_an_endless_stream(
    client: ApiClient, value: str
) -> None:
    r = await client.get("/events", params={"timeout_s": value, "max_events": 1})
    assert r.status_code == 422 and r.json()["field"] == "timeout_s", r.text


async def test_a_plan_waited_for_holds_no_place_and_the_service_still_answers(
    make_client: ClientFactory,
) -> None:
    async with make_client(max_in_flight=1, max_waiting=0) as client:
        waiting = asyncio.create_task(
            client.post("/plans", json=long_body(), params={"wait": "true"})
        )
        loop = asyncio.get_running_loop()
        deadline = loop.time() + 30
        while not client.store.list_plans(status="running"):
            assert loop.time() < deadline
            await asyncio.sleep(0.02)
        # the only place is free while the job runs: others are served, not queued or refused
        for _ in range(3):
            assert (await client.get("/plans")).status_code == 200
        assert (await client.get("/health")).json()["status"] == "ok"
        (job,) = client.store.list_plans(status="running")
        client.app.state.jobs.cancel(job.id)
        assert (await waiting).status_code == 200
        assert (await client.get("/plans")).status_code == 200
    doc = client.app.openapi()
    assert "429" in doc["paths"]["/v1/plans"]["get"]["responses"]


async def test_a_key_over_its_rate_is_429_other_keys_and_health_are_not(
    make_client: ClientFactory,
) -> None:
    async with make_client(rate_per_key=2) as client:
        loop = asyncio.get_running_loop()
        t0 = loop.time()
        answers = await asyncio.gather(*(client.get("/plans") for _ in range(20)))
        took = loop.time() - t0
        served = sum(r.status_code == 200 for r in answers)
        refused = [r for r in answers if r.status_code == 429]
        assert 2 <= served <= 2 + 2 * took + 1 and len(refused) == 20 - served, (served, took)
        assert "per key" in refused[0].json()["reason"] and refused[0].json()["error"] == "Busy"
        assert int(refused[0].headers["retry-after"]) >= 1
        other = await client.get("/plans", headers=client.auth("viewer"))
        assert other.status_code == 200  # its own bucket
        for _ in range(10):
            assert (await client.get("/health")).status_code == 200


@pytest.mark.parametrize(
    ("body", "field"),
    [
        ({"oracle": 0}, "oracle"),
        ({"oracle": "true"}, "oracle"),
        ({"seed": 1.0}, "seed"),
        ({"seed": True}, "seed"),
        ({"seed": "3"}, "seed"),
    ],
)
async def test_a_body_of_other_types_than_documented_is_422(
    client: ApiClient, body: dict, field: str
) -> None:
    r = await client.post("/plans", json=body)
    assert r.status_code == 422 and r.json()["field"] == field, r.text
    r = await client.post(
        "/vehicles", json={"name": "v", "url": "udpout:127.0.0.1:9", "system_id": "1"}
    )
    assert r.status_code == 422 and r.json()["field"] == "system_id", r.text


async def test_health_checks_share_one_database_ping_per_half_second(
    client: ApiClient, monkeypatch: pytest.MonkeyPatch
) -> None:
    pings: list[float] = []
    real = client.db.ping

    def counted() -> bool:
        pings.append(0.0)
        return real()

    monkeypatch.setattr(client.db, "ping", counted)
    loop = asyncio.get_running_loop()
    t0 = loop.time()
    for _ in range(30):
        assert (await client.get("/health")).json()["database"] == "ok"
    took = loop.time() - t0
    assert 1 <= len(pings) <= 2 + took / 0.5, (len(pings), took)
    monkeypatch.setattr(client.db, "ping", lambda: False)
    client.app.state.health_ping = (0.0, True)  # an old ping: the next check pings again
    degraded = (await client.get("/health")).json()
    assert degraded["status"] == "degraded" and degraded["database"] == "unavailable"


@pytest.mark.parametrize("kind", ["false", "plans", "vehicle.", "Vehicle.link_lost", "x" * 500])
async def test_an_unknown_event_kind_is_422_naming_kind(client: ApiClient, kind: str) -> None:
    """Found by the campaign's fuzz: an unknown kind filtered every event out, answered 200."""
    r = await client.get("/events", params={"kind": kind, "timeout_s": 0.1})
    assert r.status_code == 422 and r.json()["field"] == "kind", r.text
    assert "vehicle.link_lost" in r.json()["message"]


async def test_known_event_kinds_are_accepted(client: ApiClient) -> None:
    params = {"kind": ["plan", "vehicle.link_lost", "sweep.progress"], "timeout_s": 0.1}
    r = await client.get("/events", params=params)
    assert r.status_code == 200, r.text
