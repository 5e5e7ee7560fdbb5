"""Limits: job size (422 naming the field), queued jobs (429 + Retry-After), body size (413);
progress and cancel of a running job."""

from __future__ import annotations

import json
import time

import pytest

from api.core.config import Limits
from api.services.planning import check_limits, work_terms
from gcqap_mission.presets import preset_scenario
from tests.support.rest import (
    SMALL_SCENARIO,
    ApiClient,
    ClientFactory,
    long_body,
    small_body,
    wait_status,
)


@pytest.mark.parametrize(
    ("override", "field"),
    [
        ({"users": {"count": 100_000}}, "scenario.users"),
        ({"users": [{"x_m": 1.0, "y_m": 1.0}] * 2001}, "scenario.users"),
        ({"num_uavs": 17}, "scenario.num_uavs"),
        ({"num_waypoints": 201}, "scenario.num_waypoints"),
        ({"learning": {"episodes": 10**9}}, "scenario.learning.episodes"),
        ({"grid_spacing_m": 0.001}, "scenario.grid_spacing_m"),
        (
            {"learning": {"episodes": 20_000, "slots_per_episode": 100_000}},
            "scenario.learning.episodes",
        ),
        ({"annealing": {"max_levels": 10**9}}, "scenario.annealing.max_levels"),
    ],
)
async def test_job_over_a_limit_is_422_naming_the_field(
    client: ApiClient, override: dict, field: str
) -> None:
    r = await client.post("/plans", json=small_body(scenario={**SMALL_SCENARIO, **override}))
    assert r.status_code == 422, r.text
    assert r.json()["error"] == "OverLimit" and r.json()["field"] == field, r.json()
    assert "limit" in r.json()["reason"]
    assert (await client.get("/plans")).json() == []  # nothing queued


def test_default_presets_are_within_the_default_budget() -> None:
    for name in ("letter", "operational"):
        work = check_limits(preset_scenario(name), oracle=True, limits=Limits())
        assert 0 < work < Limits().max_work / 10
    terms = work_terms(preset_scenario("letter"), oracle=True)
    assert terms["scenario.learning.episodes"] == 400 * 100 * 3 * 100


async def test_body_over_the_limit_is_413_before_it_is_read(make_client: ClientFactory) -> None:
    async with make_client(max_body_bytes=4096) as client:
        big = small_body(scenario={**SMALL_SCENARIO, "users": [{"x_m": 1.0, "y_m": 2.0}] * 500})
        r = await client.post("/plans", json=big)
        assert r.status_code == 413 and r.json()["error"] == "BodyTooLarge"
        (entry,) = (await client.get("/audit")).json()  # the refused request is audited
        assert (
            entry["status"] == 413 and entry["outcome"] == "error" and entry["path"] == "/v1/plans"
        )

        async def chunks():  # no Content-Length: chunked
            payload = json.dumps(big).encode()
            for i in range(0, len(payload), 1000):
                yield payload[i : i + 1000]

        r = await client.post(
            "/plans", content=chunks(), headers={"content-type": "application/json"}
        )
        assert r.status_code == 413
        small = json.dumps(small_body()).encode()

        async def small_chunks():
            yield small[:10]
            yield small[10:]

        r = await client.post(
            "/plans",
            content=small_chunks(),
            headers={"content-type": "application/json"},
            params={"wait": "true"},
        )
        assert r.status_code == 200, r.text  # a chunked body under the limit goes through


async def test_queue_full_is_429_with_retry_after(make_client: ClientFactory) -> None:
    async with make_client(plan_workers=1, max_queued_jobs=1) as client:
        running = (await client.post("/plans", json=long_body())).json()
        await wait_status(client, running["id"], lambda j: j["status"] == "running")
        queued = await client.post("/plans", json=small_body())
        assert queued.status_code == 202
        r = await client.post("/plans", json=small_body())
        assert r.status_code == 429 and r.json()["error"] == "QueueFull"
        assert int(r.headers["retry-after"]) > 0
        assert len((await client.get("/plans")).json()) == 2
        # cancelling the queued job frees its place
        r = await client.post(f"/plans/{queued.json()['id']}/cancel")
        assert r.status_code == 200 and r.json()["status"] == "cancelled"
        assert (await client.post("/plans", json=small_body())).status_code == 202
        await client.post(f"/plans/{running['id']}/cancel")


async def test_cancel_stops_a_running_job_within_an_episode(client: ApiClient) -> None:
    job = (await client.post("/plans", json=long_body())).json()
    assert job["progress"] == {"episodes_done": 0, "episodes": 20_000}
    running = await wait_status(
        client, job["id"], lambda j: j["status"] == "running" and j["progress"]["episodes_done"] > 0
    )
    assert running["started"] is not None and running["finished"] is None
    later = await wait_status(
        client,
        job["id"],
        lambda j: j["progress"]["episodes_done"] > running["progress"]["episodes_done"],
    )
    t0 = time.monotonic()
    r = await client.post(f"/plans/{job['id']}/cancel")
    assert r.status_code == 200
    stopped = await wait_status(
        client, job["id"], lambda j: j["status"] == "cancelled", timeout_s=10
    )
    assert time.monotonic() - t0 < 3.0
    done = stopped["progress"]["episodes_done"]
    assert later["progress"]["episodes_done"] <= done < 20_000
    assert stopped["error"]["error"] == "Cancelled" and stopped["summary"] is None
    assert (await client.get(f"/plans/{job['id']}/plan")).status_code == 409
    # The worker is free again: the next job runs to the end.
    r = await client.post("/plans", json=small_body(), params={"wait": "true"})
    assert r.status_code == 200 and r.json()["status"] == "done"
    r = await client.post(f"/plans/{job['id']}/cancel")
    assert r.status_code == 409 and r.json()["error"] == "Conflict"
