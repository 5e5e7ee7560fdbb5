"""Keys and roles on every route, the audit log, the Host allow-list."""

from __future__ import annotations

import json

import httpx
import pytest

from api.core.config import Settings
from api.db.tables import ROLES
from api.main import create_app
from tests.support.rest import ClientFactory, small_body

# The lowest role of every /v1 route (None: no key needed). A route missing here fails the test.
ROUTE_ROLES: dict[tuple[str, str], str | None] = {
    ("GET", "/v1/health"): None,
    ("GET", "/v1/plans"): "viewer",
    ("POST", "/v1/plans"): "planner",
    ("GET", "/v1/plans/{plan_id}"): "viewer",
    ("POST", "/v1/plans/{plan_id}/cancel"): "planner",
    ("POST", "/v1/plans/{plan_id}/rerun"): "planner",
    ("POST", "/v1/plans/{plan_id}/replan"): "planner",
    ("GET", "/v1/plans/{plan_id}/versions"): "viewer",
    ("POST", "/v1/plans/{plan_id}/users"): "planner",
    ("GET", "/v1/plans/{plan_id}/plan"): "viewer",
    ("GET", "/v1/plans/{plan_id}/missions"): "viewer",
    ("GET", "/v1/plans/{plan_id}/export"): "viewer",
    ("POST", "/v1/plans/{plan_id}/uploads"): "operator",
    ("GET", "/v1/plans/{plan_id}/uploads"): "viewer",
    ("GET", "/v1/uploads/{upload_id}"): "viewer",
    ("POST", "/v1/vehicles"): "operator",
    ("GET", "/v1/vehicles"): "viewer",
    ("GET", "/v1/vehicles/{vehicle_id}"): "viewer",
    ("DELETE", "/v1/vehicles/{vehicle_id}"): "operator",
    ("POST", "/v1/flights"): "operator",
    ("GET", "/v1/flights"): "viewer",
    ("GET", "/v1/flights/{flight_id}"): "viewer",
    ("POST", "/v1/flights/{flight_id}/commands"): "operator",
    ("POST", "/v1/flights/{flight_id}/swap"): "operator",
    ("GET", "/v1/events"): "viewer",
    ("POST", "/v1/sweeps"): "planner",
    ("GET", "/v1/sweeps"): "viewer",
    ("GET", "/v1/sweeps/{sweep_id}"): "viewer",
    ("POST", "/v1/sweeps/{sweep_id}/cancel"): "planner",
    ("POST", "/v1/sweeps/{sweep_id}/resume"): "planner",
    ("GET", "/v1/sweeps/{sweep_id}/rows"): "viewer",
    ("GET", "/v1/sweeps/{sweep_id}/summary"): "viewer",
    ("GET", "/v1/sweeps/{sweep_id}/results.parquet"): "viewer",
    ("GET", "/metrics"): "viewer",
    ("GET", "/v1/whoami"): "viewer",
    ("GET", "/v1/console/settings"): "viewer",
    ("GET", "/v1/console/tiles/{z}/{x}/{y}"): "viewer",
    ("GET", "/v1/plans/{plan_id}/replay"): "viewer",
    ("POST", "/v1/keys"): "admin",
    ("GET", "/v1/keys"): "admin",
    ("POST", "/v1/keys/{key_id}/revoke"): "admin",
    ("GET", "/v1/audit"): "admin",
}


def _routes() -> list[tuple[str, str]]:
    """Every (method, path) of the OpenAPI document."""
    doc = create_app(Settings(database_url="sqlite://")).openapi()
    return sorted((m.upper(), path) for path, ops in doc["paths"].items() for m in ops)


def test_every_route_is_in_the_table_and_under_v1() -> None:
    routes = _routes()
    assert set(routes) == set(ROUTE_ROLES)
    assert all(path.startswith("/v1/") for _m, path in routes if path != "/metrics")


@pytest.mark.parametrize(("method", "path"), sorted(ROUTE_ROLES))
async def test_route_auth(make_client: ClientFactory, method: str, path: str) -> None:
    needed = ROUTE_ROLES[(method, path)]
    async with make_client(role=None) as client:
        url = path.removeprefix("/v1") if path.startswith("/v1") else f"../{path.lstrip('/')}"
        for name in ("plan_id", "key_id", "upload_id", "vehicle_id", "flight_id", "sweep_id"):
            url = url.replace("{" + name + "}", "nope")

        params = {"timeout_s": 0.05} if path == "/v1/events" else None

        async def call(headers: dict[str, str]) -> httpx.Response:
            return await client.request(method, url, headers=headers, json={}, params=params)

        if needed is None:
            assert (await call({})).status_code == 200
            return
        r = await call({})
        assert r.status_code == 401 and r.headers["www-authenticate"] == "Bearer"
        assert r.json()["error"] == "NotAuthenticated"
        assert (await call({"Authorization": "Bearer gcqap_wrong"})).status_code == 401
        assert (await call({"Authorization": "Basic dXNlcjpwYXNz"})).status_code == 401
        revoked = client.key("admin", "gone")
        client.keys.revoke_key("gone")
        assert (await call({"Authorization": f"Bearer {revoked}"})).status_code == 401
        for role in ROLES:
            r = await call(client.auth(role))
            if ROLES.index(role) < ROLES.index(needed):
                assert r.status_code == 403, (role, r.text)
                assert r.json()["error"] == "Forbidden" and needed in r.json()["reason"]
            else:
                assert r.status_code not in (401, 403), (role, r.text)


async def test_audit_log_names_the_key_the_target_and_the_outcome(
    make_client: ClientFactory,
) -> None:
    async with make_client(role="admin") as client:
        planner = client.auth("planner")
        viewer = client.auth("viewer")
        r = await client.post("/plans", json=small_body(), headers=planner, params={"wait": "true"})
        assert r.status_code == 200
        plan_id = r.json()["id"]
        assert (await client.post("/plans", json=small_body(), headers=viewer)).status_code == 403
        assert (await client.post(f"/plans/{plan_id}/cancel", headers=planner)).status_code == 409
        assert (await client.post("/plans", json={"seed": -1}, headers=planner)).status_code == 422
        made = await client.post("/keys", json={"role": "viewer", "name": "ops-screen"})
        assert made.status_code == 201 and made.json()["key"].startswith("gcqap_")
        await client.get("/plans", headers=planner)  # reads are not audited

        assert (await client.get("/audit", headers=planner)).status_code == 403
        log = (await client.get("/audit")).json()
        assert [
            (a["method"], a["action"], a["status"], a["outcome"], a["key_name"]) for a in log
        ] == [
            ("POST", "POST /v1/keys", 201, "ok", "test"),
            ("POST", "POST /v1/plans", 422, "error", "test-planner"),
            ("POST", "POST /v1/plans/{plan_id}/cancel", 409, "error", "test-planner"),
            ("POST", "POST /v1/plans", 403, "denied", "test-viewer"),
            ("POST", "POST /v1/plans", 200, "ok", "test-planner"),
        ]
        assert log[4]["target"] == plan_id and log[2]["target"] == plan_id
        assert log[0]["target"] == made.json()["id"] and log[0]["role"] == "admin"
        assert all(a["time"].endswith("Z") or a["time"].endswith("+00:00") for a in log)
        assert made.json()["key"] not in (await client.get("/audit")).text

        keys = (await client.get("/keys")).json()
        assert {k["name"] for k in keys} >= {"test", "test-planner", "ops-screen"}
        assert all("key" not in k and "digest" not in k for k in keys)
        r = await client.post(f"/keys/{made.json()['id']}/revoke")
        assert r.status_code == 200 and r.json()["revoked"] is not None
        gone = {"Authorization": f"Bearer {made.json()['key']}"}
        assert (await client.get("/plans", headers=gone)).status_code == 401
        r = await client.post("/keys", json={"role": "pilot"})
        assert r.status_code == 422 and r.json()["field"] == "role"


async def test_host_header_allow_list(make_client: ClientFactory) -> None:
    async with make_client(role=None) as client:
        for host in ("127.0.0.1", "localhost:8000", "[::1]:8000", "LOCALHOST"):
            r = await client.get("/health", headers={"Host": host})
            assert r.status_code == 200, host
        for host in ("evil.example", "evil.example:8000", "127.0.0.1.evil.example", ""):
            r = await client.get("/health", headers={"Host": host})
            assert r.status_code == 400, host
            assert r.json()["error"] == "HostNotAllowed"
    async with make_client(role=None, allowed_hosts=["gcqap.example"]) as client:
        r = await client.get("/health", headers={"Host": "gcqap.example"})
        assert r.status_code == 200
        assert (await client.get("/health")).status_code == 400  # 127.0.0.1 is not listed


def test_openapi_declares_the_error_statuses_and_examples() -> None:
    doc = create_app(Settings(database_url="sqlite://")).openapi()
    for path, ops in doc["paths"].items():
        for method, op in ops.items():
            codes = set(op["responses"])
            if path == "/v1/health":
                continue
            assert {"401", "403", "422"} <= codes, (method, path, codes)
            assert op.get("security"), (method, path)  # the Bearer scheme is named
    plans = doc["paths"]["/v1/plans"]["post"]["responses"]
    assert {"200", "202", "429"} <= set(plans) and "Retry-After" in plans["429"]["headers"]
    assert "409" in doc["paths"]["/v1/flights"]["post"]["responses"]
    assert "text/event-stream" in doc["paths"]["/v1/events"]["get"]["responses"]["200"]["content"]
    schemas = doc["components"]["schemas"]
    assert schemas["PlanIn"]["examples"] and schemas["VehicleIn"]["examples"]
    for name in ("PlanOut", "VehicleOut", "UploadOut", "FlightOut", "AuditOut"):
        props = schemas[name]["properties"]
        stamps = [k for k, v in props.items() if "date-time" in json.dumps(v)]
        assert stamps, name  # timestamps are declared as date-time (sent with their zone)


async def test_openapi_document_needs_a_key_and_there_are_no_open_docs(
    make_client: ClientFactory,
) -> None:
    async with make_client(role=None) as client:
        assert (await client.get("/openapi.json")).status_code == 401
        r = await client.get("/openapi.json", headers=client.auth("viewer"))
        assert r.status_code == 200 and "/v1/plans" in r.json()["paths"]
        for path in ("../openapi.json", "../docs", "../redoc"):
            assert (await client.get(path)).status_code == 404, path
