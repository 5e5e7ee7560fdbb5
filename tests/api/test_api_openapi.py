"""Every answer the service gives in a tour of its routes has a status and a content type that
the OpenAPI document declares for that operation."""

from __future__ import annotations

import re
from typing import Any

import httpx

from tests.support.rest import ClientFactory, SilentUrl, long_body, small_body, wait_status


def _operations(doc: dict[str, Any]) -> list[tuple[str, re.Pattern[str], dict[str, Any]]]:
    ops = []
    for path, methods in doc["paths"].items():
        pattern = re.compile("^" + re.sub(r"\{[^}]+\}", "[^/]+", path) + "$")
        for method, op in methods.items():
            ops.append((method.upper(), pattern, op))
    return ops


async def test_every_answer_is_declared(make_client: ClientFactory, silent_url: SilentUrl) -> None:
    seen: list[httpx.Response] = []

    async def record(response: httpx.Response) -> None:
        await response.aread()
        seen.append(response)

    async with make_client(max_body_bytes=4096, max_queued_jobs=1) as client:
        client.event_hooks["response"].append(record)
        doc = client.app.openapi()
        viewer = client.auth("viewer")
        await client.get("/health")
        await client.get("/plans", headers={"Authorization": ""})  # 401
        await client.post("/plans", json=small_body(), headers=viewer)  # 403
        await client.post("/plans", json={"seed": -1})  # 422
        await client.post(
            "/plans", json=small_body(scenario={"users": [{"x_m": 1, "y_m": 1}] * 400})
        )  # 413
        done = (await client.post("/plans", json=small_body(), params={"wait": "true"})).json()
        pid = done["id"]
        running = (await client.post("/plans", json=long_body())).json()
        await wait_status(client, running["id"], lambda j: j["status"] == "running")
        await client.post("/plans", json=small_body())  # queued
        await client.post("/plans", json=small_body())  # 429
        await client.post(f"/plans/{running['id']}/cancel")
        await client.post(f"/plans/{pid}/cancel")  # 409
        await client.post(f"/plans/{pid}/rerun")
        for path in ("", "/plan", "/missions", "/uploads"):
            await client.get(f"/plans/{pid}{path}")
            await client.get(f"/plans/nope{path}")  # 404
        for params in (
            {"format": "wpl", "uav": 0},
            {"format": "qgc-plan", "uav": 0},
            {"format": "geojson"},
            {"format": "wpl"},
        ):
            await client.get(f"/plans/{pid}/export", params=params)
        await client.get("/plans", params={"status": "done"})
        await client.post(f"/plans/{pid}/replan", json={}, params={"wait": "true"})  # 200
        await client.post(f"/plans/{pid}/replan", json={"from": -1})  # 422
        await client.post(f"/plans/{pid}/replan", json={"from": "now"})  # 409: not flown
        await client.post(f"/plans/{running['id']}/replan", json={})  # 409: not done
        await client.post("/plans/nope/replan", json={})  # 404
        await client.get(f"/plans/{pid}/versions")
        await client.get("/plans/nope/versions")  # 404
        await client.post(f"/plans/{pid}/users", json={"users": [{"x_m": 1, "y_m": 1}]})
        await client.post(f"/plans/{pid}/users", json={"users": [{"x_m": -1, "y_m": 1}]})  # 422
        await client.post("/flights/nope/swap", json={"plan_id": pid})  # 404
        await client.post("/flights/nope/swap", json={})  # 422
        made = (await client.post("/keys", json={"role": "viewer"})).json()
        await client.get("/keys")
        await client.post(f"/keys/{made['id']}/revoke")
        await client.post("/keys/nope/revoke")
        await client.get("/audit")
        v = (await client.post("/vehicles", json={"name": "dead", "url": silent_url()})).json()
        await client.post("/vehicles", json={"name": "dead", "url": silent_url()})  # 409
        await client.get("/vehicles")
        await client.get(f"/vehicles/{v['id']}")
        await client.get("/vehicles/nope")
        upload = {"assignments": [{"uav": 0, "vehicle_id": v["id"]}]}
        await client.post(f"/plans/{pid}/uploads", json=upload)  # 409: its link is not up
        await client.get("/uploads/nope")
        await client.post(
            "/flights", json={"plan_id": pid, "assignments": [{"uav": 0, "vehicle_id": v["id"]}]}
        )  # 409
        await client.get("/flights")
        await client.get("/flights/nope")
        await client.post("/flights/nope/commands", json={"command": "rtl"})
        await client.get("/events", params={"timeout_s": 0.05})
        await client.get("../metrics")
        await client.get("/health", headers={"Host": "evil.example"})  # 400
        spare = (await client.post("/vehicles", json={"name": "spare", "url": silent_url()})).json()
        await client.delete(f"/vehicles/{spare['id']}")  # 204
        await client.delete(f"/vehicles/{v['id']}")

    ops = _operations(doc)
    statuses = set()
    for r in seen:
        path = r.request.url.path
        method = r.request.method
        matches = [op for m, pat, op in ops if m == method and pat.match(path)]
        assert matches, (method, path)
        op = matches[0]
        declared = op["responses"]
        code = str(r.status_code)
        statuses.add(r.status_code)
        assert code in declared, (method, path, code, sorted(declared))
        content = declared[code].get("content")
        if content:
            media = r.headers.get("content-type", "").split(";")[0]
            assert media in content, (method, path, code, media, list(content))
    # the tour met every kind of answer
    assert {200, 201, 202, 204, 400, 401, 403, 404, 409, 413, 422, 429} <= statuses
    assert 500 not in statuses
