"""REST helpers of the fleet and flight tests: register vehicles and wait for their links, plan
and upload, a flight's body; polling a resource until a condition holds."""

from __future__ import annotations

import asyncio
from typing import Any

import httpx

from tests.support.rest import ApiClient, small_body


async def until(client: httpx.AsyncClient, path: str, pred: Any, timeout_s: float = 20.0) -> Any:
    """GET ``path`` until ``pred(body)``; fails after ``timeout_s``."""
    loop = asyncio.get_running_loop()
    deadline = loop.time() + timeout_s
    while True:
        body = (await client.get(path)).json()
        if pred(body):
            return body
        assert loop.time() < deadline, body
        await asyncio.sleep(0.05)


async def register(client: ApiClient, urls: list[str]) -> list[dict[str, Any]]:
    out = []
    for i, url in enumerate(urls):
        r = await client.post(
            "/vehicles", json={"name": f"uav-{i}", "url": url, "system_id": i + 1}
        )
        assert r.status_code == 201, r.text
        assert r.headers["location"] == f"/v1/vehicles/{r.json()['id']}"
        out.append(r.json())
    for v in out:
        await until(
            client,
            f"/vehicles/{v['id']}",
            lambda b: b["link"] == "up" and b["position"] is not None,
        )
    return out


async def plan_upload(client: ApiClient, vehicles: list[dict[str, Any]]) -> str:
    job = (await client.post("/plans", params={"wait": "true"}, json=small_body())).json()
    body = {"assignments": [{"uav": i, "vehicle_id": v["id"]} for i, v in enumerate(vehicles)]}
    r = await client.post(f"/plans/{job['id']}/uploads", json=body)
    done = await until(client, f"/uploads/{r.json()['id']}", lambda b: b["status"] != "running")
    assert done["accepted"], done
    await until(client, "/vehicles", lambda b: all(v["in_sync"] for v in b if v["holds"]))
    return job["id"]


def flight_body(plan_id: str, vehicles: list[dict[str, Any]]) -> dict[str, Any]:
    return {
        "plan_id": plan_id,
        "assignments": [{"uav": i, "vehicle_id": v["id"]} for i, v in enumerate(vehicles)],
    }
