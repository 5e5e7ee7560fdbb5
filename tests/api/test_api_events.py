"""``GET /v1/events`` (server-sent events over a real uvicorn server: filters, reconnecting with
Last-Event-ID, gaps) and ``GET /metrics``."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest

from api.core.config import Settings
from api.db.engine import Database
from api.db.keys import KeyStore
from api.main import create_app
from tests.support.rest import SilentUrl, small_body
from tests.support.server import serve_in_thread

pytestmark = pytest.mark.integration


@pytest.fixture
def served(tmp_path: Path) -> Iterator[tuple[str, dict[str, str]]]:
    db = f"sqlite:///{tmp_path / 'events.db'}"
    database = Database(db)
    key = KeyStore(database).create_key(role="operator", name="events")[1]
    database.close()
    with serve_in_thread(create_app(Settings(database_url=db, event_retention=40))) as url:
        yield f"{url}/v1", {"Authorization": f"Bearer {key}"}


def read_events(
    client: httpx.Client,
    path: str,
    *,
    headers: dict[str, str] | None = None,
    stop: Any = None,
    **params: Any,
) -> list[dict[str, Any]]:
    """The events of one stream (ended by max_events, or after the first event for which
    ``stop(event)`` holds), each as {id, event, data}."""
    out: list[dict[str, Any]] = []
    with client.stream("GET", path, params=params, headers=headers, timeout=30) as r:
        assert r.status_code == 200, r.read()
        assert r.headers["content-type"].startswith("text/event-stream")
        cur: dict[str, Any] = {}
        for line in r.iter_lines():
            if not line:
                if "event" in cur:
                    out.append(cur)
                    if stop is not None and stop(cur):
                        break
                cur = {}
                continue
            name, _, value = line.partition(": ")
            if name in ("id", "event"):
                cur[name] = value
            elif name == "data":
                cur["data"] = json.loads(value)
    return out


def test_events_follow_a_plan_and_resume_after_last_event_id(
    served: tuple[str, dict[str, str]],
) -> None:
    base, auth = served
    with httpx.Client(base_url=base, headers=auth) as client:
        assert client.get("/events", headers={"Authorization": ""}).status_code == 401
        job = client.post("/plans", json=small_body()).json()
        events = read_events(client, "/events", plan_id=job["id"], kind="plan.done", max_events=1)
        assert [e["event"] for e in events] == ["plan.done"]
        assert events[0]["data"]["plan_id"] == job["id"]
        every = read_events(
            client, "/events", plan_id=job["id"], stop=lambda e: e["event"] == "plan.done"
        )
        kinds = [e["event"] for e in every]
        assert kinds[:2] == ["plan.queued", "plan.running"] and kinds[-1] == "plan.done"
        assert all(e["data"]["time"].endswith("Z") for e in every)
        ids = [int(e["id"]) for e in every]
        assert ids == sorted(ids)
        # Reconnect after the second event: the rest, and nothing twice.
        rest = read_events(
            client,
            "/events",
            headers={"Last-Event-ID": str(ids[1])},
            plan_id=job["id"],
            max_events=len(ids) - 2,
        )
        assert [int(e["id"]) for e in rest] == ids[2:]
        # A second plan: a reconnecting client after the first one's last event gets only it.
        job2 = client.post("/plans", json=small_body(seed=9)).json()
        nxt = read_events(client, "/events", headers={"Last-Event-ID": str(ids[-1])}, max_events=1)
        assert nxt[0]["data"]["plan_id"] == job2["id"] and nxt[0]["event"] == "plan.queued"


def test_replay_false_follows_from_now_and_names_where_to_resume(
    served: tuple[str, dict[str, str]],
) -> None:
    base, auth = served
    with httpx.Client(base_url=base, headers=auth) as client:
        old = client.post("/plans", json=small_body(), params={"wait": "true"}).json()
        assert read_events(client, "/events", plan_id=old["id"], max_events=1)  # retained
        with client.stream(
            "GET", "/events", params={"replay": "false", "max_events": 1}, timeout=30
        ) as r:
            lines = r.iter_lines()
            assert next(lines) == "retry: 1000"
            assert next(lines) == ""
            start = next(lines)  # before any event: where a Last-Event-ID resumes
            assert start.startswith("id: ") and next(lines) == ""
            new = client.post("/plans", json=small_body(seed=9)).json()
            got = [line for line in lines if line]
        # the stream's first event is the new plan's first: none of the old plan's came
        assert got[1] == "event: plan.queued" and new["id"] in got[2], got
        assert int(got[0][4:]) > int(start[4:])
        # from that id, a reconnecting client gets the same event again
        again = read_events(
            client, "/events", headers={"Last-Event-ID": start[4:]}, replay="false", max_events=1
        )
        assert again[0]["id"] == got[0][4:]


def test_event_filters_and_gap(served: tuple[str, dict[str, str]], silent_url: SilentUrl) -> None:
    base, auth = served
    with httpx.Client(base_url=base, headers=auth) as client:
        v = client.post("/vehicles", json={"name": "quiet", "url": silent_url()}).json()
        got = read_events(client, "/events", kind="vehicle", vehicle_id=v["id"], max_events=1)
        assert got[0]["event"] == "vehicle.registered" and got[0]["data"]["vehicle_id"] == v["id"]
        for seed in range(12):  # 40 events retained; these make well over 40
            client.post("/plans", json=small_body(seed=seed), params={"wait": "true"})
        with client.stream("GET", "/events", params={"after": 1, "max_events": 1}) as r:
            first = next(line for line in r.iter_lines() if line)
        assert first == "event: gap"


def test_metrics(served: tuple[str, dict[str, str]], silent_url: SilentUrl) -> None:
    base, auth = served
    root = base.removesuffix("/v1")
    with httpx.Client(base_url=root, headers=auth) as client:
        assert client.get("/metrics", headers={"Authorization": ""}).status_code == 401
        assert (
            client.post("/v1/plans", json=small_body(), params={"wait": "true"}).status_code == 200
        )
        client.post("/v1/plans", json={"seed": -1})
        client.post("/v1/vehicles", json={"name": "m", "url": silent_url()})
        assert client.get("/", headers={"Authorization": ""}).status_code == 200  # the console
        r = client.get("/metrics")
        assert r.status_code == 200 and r.headers["content-type"].startswith("text/plain")
        text = r.text
        for line in (
            'gcqap_plan_jobs{status="done"} 1.0',
            'gcqap_plan_jobs{status="failed"} 0.0',
            "gcqap_planning_seconds_count 1.0",
            'gcqap_http_requests_total{method="POST",route="/v1/plans",status="200"} 1.0',
            'gcqap_http_requests_total{method="POST",route="/v1/plans",status="422"} 1.0',
            'gcqap_vehicles{link="connecting"} 1.0',
            "gcqap_vehicles_linked 0.0",
            'gcqap_http_requests_total{method="GET",route="/",status="200"} 1.0',
        ):
            assert line in text, line
        assert (
            'gcqap_http_request_seconds_bucket{le="0.05",method="POST",route="/v1/plans"}' in text
        )


def test_last_event_id_from_before_a_restart_gets_a_gap_then_the_new_events(tmp_path: Path) -> None:
    db = f"sqlite:///{tmp_path / 'restart.db'}"
    database = Database(db)
    key = KeyStore(database).create_key(role="planner", name="events")[1]
    database.close()
    auth = {"Authorization": f"Bearer {key}"}
    with (
        serve_in_thread(create_app(Settings(database_url=db))) as url,
        httpx.Client(base_url=f"{url}/v1", headers=auth) as client,
    ):
        client.post("/plans", json=small_body(), params={"wait": "true"})
        last = read_events(client, "/events", stop=lambda e: e["event"] == "plan.done")[-1]["id"]
    with (
        serve_in_thread(create_app(Settings(database_url=db))) as url,
        httpx.Client(base_url=f"{url}/v1", headers=auth) as client,
    ):
        job = client.post("/plans", json=small_body(seed=4)).json()
        with client.stream(
            "GET", "/events", headers={"Last-Event-ID": last}, params={"max_events": 1}
        ) as r:
            lines = [line for line in r.iter_lines() if line]
        assert lines[0] == "event: gap"
        ids = [int(line[4:]) for line in lines if line.startswith("id: ")]
        assert ids and ids[0] > int(last)
        assert job["id"] in "".join(lines)
