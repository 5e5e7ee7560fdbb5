"""Registered vehicles against simulated ones (a subprocess on free loopback ports): links and
state, the URL allow-list, uploads as jobs, in_sync by reported plan ids and by download."""

from __future__ import annotations

import datetime as dt
import ipaddress
from collections.abc import Iterator
from typing import Any

import httpx
import pytest

from api.demo.processes import free_udp_base_port, sim_vehicles
from api.services import links
from gcqap_mission.errors import ConfigError
from gcqap_mission.mavlink.client import MissionClient
from gcqap_mission.mavlink.transport import UdpUrl
from gcqap_mission.mission.items import MissionType
from tests.support.fleet import register, until
from tests.support.rest import ApiClient, ClientFactory, SilentUrl, small_body

pytestmark = pytest.mark.integration


@pytest.fixture(scope="module")
def vehicle_urls() -> Iterator[list[str]]:
    base = free_udp_base_port(3)
    with sim_vehicles(3, base_port=base, speedup=20.0) as (urls, _sim):
        yield urls


async def plan_and_upload(client: ApiClient, vehicles: list[dict[str, Any]], **extra: Any) -> dict:
    job = (await client.post("/plans", params={"wait": "true"}, json=small_body())).json()
    body = {
        "assignments": [{"uav": i, "vehicle_id": v["id"]} for i, v in enumerate(vehicles)],
        **extra,
    }
    r = await client.post(f"/plans/{job['id']}/uploads", json=body)
    assert r.status_code == 202, r.text
    assert (
        r.json()["status"] == "running" and r.headers["location"] == f"/v1/uploads/{r.json()['id']}"
    )
    return await until(client, f"/uploads/{r.json()['id']}", lambda b: b["status"] != "running")


async def test_register_link_state_upload_and_in_sync(
    client: ApiClient, vehicle_urls: list[str]
) -> None:
    vehicles = await register(client, vehicle_urls)
    v0 = (await client.get(f"/vehicles/{vehicles[0]['id']}")).json()
    assert v0["armed"] is False and v0["mode"] == "hold" and v0["heartbeat_age_s"] < 3
    assert v0["in_sync"] is False and v0["holds"] is None  # nothing uploaded yet
    assert abs(v0["position"]["lat_deg"] - 47.397742) < 0.05
    assert v0["last_heartbeat"].endswith("Z") or v0["last_heartbeat"].endswith("+00:00")

    upload = await plan_and_upload(client, vehicles)
    assert upload["status"] == "done" and upload["accepted"] is True, upload
    missions = (await client.get(f"/plans/{upload['plan_id']}/missions")).json()["uavs"]
    for v, m in zip(upload["vehicles"], missions, strict=True):
        assert v["status"] == "done" and v["accepted"] and v["error"] is None
        assert [r["mission_type"] for r in v["results"]] == ["mission", "fence", "rally"]
        assert [r["items"] for r in v["results"]] == [
            len(m["mission"]),
            len(m["fence"]),
            len(m["rally"]),
        ]
        assert all(r["accepted"] and r["plan_id"] != 0 for r in v["results"])
    # right after the upload the vehicle may not have reported the new ids yet: then the service
    # compares by download; once it has, by the ids
    listed = await until(
        client,
        "/vehicles",
        lambda b: all(x["in_sync"] and x["in_sync_method"] == "mission_ids" for x in b),
    )
    for x, v in zip(listed, upload["vehicles"], strict=True):
        assert x["in_sync_method"] == "mission_ids"
        assert (
            x["holds"]["plan_id"] == upload["plan_id"] and x["holds"]["upload_id"] == upload["id"]
        )
        assert x["holds"]["ids"]["mission"] == v["results"][0]["plan_id"]
        assert x["mission"]["reported_ids"]["mission"] == v["results"][0]["plan_id"]
    jobs = (await client.get(f"/plans/{upload['plan_id']}/uploads")).json()
    assert [j["id"] for j in jobs] == [upload["id"]]

    # Another ground station changes vehicle 1's mission: no longer in sync.
    other = await MissionClient.connect(vehicle_urls[1], target_system=2)
    async with other:
        held = await other.download(MissionType.MISSION)
        result = await other.upload(held.items[:-1], MissionType.MISSION)
        assert result.accepted
    v1 = await until(client, f"/vehicles/{vehicles[1]['id']}", lambda b: b["in_sync"] is False)
    assert v1["in_sync_method"] == "mission_ids" and "mission plan id" in v1["in_sync_reason"]
    assert (await client.get(f"/vehicles/{vehicles[0]['id']}")).json()["in_sync"] is True


async def test_in_sync_by_download_when_the_vehicle_reports_no_ids(
    client: ApiClient, vehicle_urls: list[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    from dataclasses import replace

    from gcqap_mission.mavlink.codec import Received
    from gcqap_mission.mavlink.protocol import Current

    original = links.VehicleLink._on_message

    def without_ids(self: links.VehicleLink, msg: Received) -> None:
        if isinstance(msg.event, Current):  # as a vehicle that predates the id extensions
            no_ids = replace(msg.event, mission_id=0, fence_id=0, rally_points_id=0)
            msg = replace(msg, event=no_ids)
        original(self, msg)

    monkeypatch.setattr(links.VehicleLink, "_on_message", without_ids)
    vehicles = await register(client, vehicle_urls[:1])
    upload = await plan_and_upload(client, vehicles, rally=False)
    assert upload["accepted"] and [r["mission_type"] for r in upload["vehicles"][0]["results"]] == [
        "mission",
        "fence",
    ]
    v = (await client.get(f"/vehicles/{vehicles[0]['id']}")).json()
    assert v["mission"]["reported_ids"] is None
    assert v["in_sync"] is True and v["in_sync_method"] == "download"
    other = await MissionClient.connect(vehicle_urls[0], target_system=1)
    async with other:
        held = await other.download(MissionType.MISSION)
        assert (await other.upload(held.items[:-1], MissionType.MISSION)).accepted
    v = (await client.get(f"/vehicles/{vehicles[0]['id']}")).json()
    assert v["in_sync"] is False and v["in_sync_method"] == "download"
    assert v["in_sync_reason"].startswith("mission")


@pytest.mark.parametrize(
    ("body", "status", "field"),
    [
        ({"name": "a", "url": "udpin:0.0.0.0:14550"}, 422, "url"),
        ({"name": "a", "url": "udpin:[::]:14550"}, 422, "url"),
        ({"name": "a", "url": "udpout:10.0.0.5:14550"}, 422, "url"),
        ({"name": "a", "url": "udpout:192.168.1.7:14550"}, 422, "url"),
        ({"name": "a", "url": "udpout:169.254.1.1:14550"}, 422, "url"),
        ({"name": "a", "url": "udpout:224.0.0.1:14550"}, 422, "url"),
        ({"name": "a", "url": "udpout:255.255.255.255:14550"}, 422, "url"),
        ({"name": "a", "url": "udpout:8.8.8.8:14550"}, 422, "url"),
        ({"name": "a", "url": "tcp:127.0.0.1:5760"}, 422, "url"),
        ({"name": "a", "url": "udpout:127.0.0.1:14550", "system_id": 0}, 422, "system_id"),
        ({"name": "a b", "url": "udpout:127.0.0.1:14550"}, 422, "name"),
        ({"name": "a", "url": "udpout:127.0.0.1:14550", "signing": True}, 422, "signing"),
        ({"name": "a", "url": "udpout:127.0.0.1:14550", "colour": 1}, 422, "colour"),
    ],
)
async def test_registration_refused(client: ApiClient, body: dict, status: int, field: str) -> None:
    r = await client.post("/vehicles", json=body)
    assert r.status_code == status, r.text
    assert r.json()["field"] == field
    assert (await client.get("/vehicles")).json() == []


#: Addresses reserved for documentation (RFC 5737, RFC 3849): no one's vehicle listens there.
DOCUMENTATION_NETWORKS = [
    ipaddress.ip_network(n)
    for n in ("192.0.2.0/24", "198.51.100.0/24", "203.0.113.0/24", "2001:db8::/32")
]


def _vehicle_urls(node: Any) -> list[str]:
    """Every string of an OpenAPI document that is a vehicle URL (not a pattern like HOST)."""
    if isinstance(node, dict):
        return [u for v in node.values() for u in _vehicle_urls(v)]
    if isinstance(node, list):
        return [u for v in node for u in _vehicle_urls(v)]
    if isinstance(node, str) and node.startswith(("udpout:", "udpin:")):
        try:
            UdpUrl.parse(node)
        except ConfigError:
            return []
        return [node]
    return []


async def test_documented_vehicle_urls_reach_no_one(client: ApiClient) -> None:
    """Tools send a schema's examples as they are: the API fuzz registered the documented
    vehicle, ``udpout:127.0.0.1:14540`` (where the simulators, ours and PX4's, listen by
    default), and uploaded a mission to whatever listened there. Every vehicle URL of the
    OpenAPI document names a documentation address, refused before any link is opened."""
    doc = (await client.get("/openapi.json")).json()
    urls = _vehicle_urls(doc)
    assert urls, "the document shows a vehicle URL"
    for url in urls:
        host = ipaddress.ip_address(UdpUrl.parse(url).host)
        assert any(host in net for net in DOCUMENTATION_NETWORKS), url
    for example in doc["components"]["schemas"]["VehicleIn"]["examples"]:
        r = await client.post("/vehicles", json=example)
        assert r.status_code == 422 and r.json()["field"] == "url", r.text
    assert (await client.get("/vehicles")).json() == []


async def test_vehicle_hosts_setting_widens_the_allow_list(
    make_client: ClientFactory, silent_url: SilentUrl
) -> None:
    # networks of loopback addresses stand for a LAN's: the test holds every address it
    # registers, and sends nothing off this machine
    async with make_client(vehicle_hosts=["127.0.0.1", "127.77.0.0/16"]) as client:
        lan = silent_url("127.77.2.3")
        r = await client.post("/vehicles", json={"name": "lan", "url": lan})
        assert r.status_code == 201, r.text
        r = await client.post("/vehicles", json={"name": "lan2", "url": "udpout:127.78.2.3:14550"})
        assert r.status_code == 422 and r.json()["field"] == "url", r.text
        r = await client.post("/vehicles", json={"name": "lan", "url": silent_url()})
        assert r.status_code == 409 and r.json()["field"] == "name"
        r = await client.post("/vehicles", json={"name": "x", "url": lan})
        assert r.status_code == 409 and r.json()["field"] == "url"
        vid = (await client.get("/vehicles")).json()[0]["id"]
        assert (await client.delete(f"/vehicles/{vid}")).status_code == 204
        assert (await client.get(f"/vehicles/{vid}")).status_code == 404


async def test_upload_errors(client: ApiClient, vehicle_urls: list[str]) -> None:
    vehicles = await register(client, vehicle_urls[:1])
    job = (await client.post("/plans", params={"wait": "true"}, json=small_body())).json()
    url = f"/plans/{job['id']}/uploads"
    vid = vehicles[0]["id"]
    cases = [
        ({"assignments": [{"uav": 7, "vehicle_id": vid}]}, 422, "assignments.0.uav"),
        ({"assignments": [{"uav": 0, "vehicle_id": "nope"}]}, 422, "assignments.0.vehicle_id"),
        (
            {"assignments": [{"uav": 0, "vehicle_id": vid}, {"uav": 1, "vehicle_id": vid}]},
            422,
            "assignments.1.vehicle_id",
        ),
        ({"assignments": []}, 422, "assignments"),
        (
            {"assignments": [{"uav": 0, "url": "udpout:127.0.0.1:9"}]},
            422,
            "assignments.0.vehicle_id",
        ),
    ]
    for body, status, field in cases:
        r = await client.post(url, json=body)
        assert r.status_code == status, (body, r.text)
        if field is not None:
            assert r.json()["field"] == field, r.json()
    assert (await client.post("/plans/nope/uploads", json=cases[0][0])).status_code == 404
    assert (await client.get("/uploads/nope")).status_code == 404
    assert (await client.get(url)).json() == []


def _refused_for_its_link(r: httpx.Response, vehicle: dict[str, Any], link: str) -> None:
    """The answer to an upload to a vehicle whose link is ``link``: 409 at once, naming the link
    state and since when (the vehicle's ``link_since``), the assignment's field."""
    assert r.status_code == 409, r.text
    err = r.json()
    assert err["error"] == "LinkNotUp" and err["field"] == "assignments.0.vehicle_id", err
    assert err["reason"].startswith(f"link {link} since "), err
    said = dt.datetime.fromisoformat(err["reason"].rsplit(" ", 1)[1])
    since = dt.datetime.fromisoformat(vehicle["link_since"])
    assert said.tzinfo is not None and abs((said - since).total_seconds()) < 0.001, (said, since)
    assert f"link is {link} since" in err["message"] and "nothing was sent" in err["message"]


async def test_an_upload_to_a_vehicle_still_connecting_is_refused_at_once(
    make_client: ClientFactory,
) -> None:
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:  # bound by us, never answers
        s.bind(("127.0.0.1", 0))
        dead = f"udpout:127.0.0.1:{s.getsockname()[1]}"
        async with make_client() as client:
            r = await client.post("/vehicles", json={"name": "ghost", "url": dead})
            assert r.status_code == 201 and r.json()["link"] == "connecting"
            ghost = (await client.get(f"/vehicles/{r.json()['id']}")).json()
            assert ghost["link"] == "connecting" and ghost["link_since"] is not None
            job = (await client.post("/plans", params={"wait": "true"}, json=small_body())).json()
            body = {"assignments": [{"uav": 0, "vehicle_id": ghost["id"]}]}
            r = await client.post(f"/plans/{job['id']}/uploads", json=body)
            _refused_for_its_link(r, ghost, "connecting")
            assert (await client.get(f"/plans/{job['id']}/uploads")).json() == []  # no job


async def test_signed_link(make_client: ClientFactory) -> None:
    """A vehicle that accepts signed frames only: telemetry, upload and commands work signed."""
    import subprocess

    from api.demo.processes import sim_command

    key = "ab" * 32
    base = free_udp_base_port(1)
    proc = subprocess.Popen(
        [*sim_command(1, base_port=base, speedup=20.0), "--signing-key", key],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        async with make_client(signing_key=key) as client:
            url = f"udpout:127.0.0.1:{base}"
            r = await client.post("/vehicles", json={"name": "signed", "url": url, "signing": True})
            assert r.status_code == 201, r.text
            v = await until(
                client,
                f"/vehicles/{r.json()['id']}",
                lambda b: b["link"] == "up" and b["position"] is not None,
            )
            assert v["signing"] is True and v["armed"] is False
            upload = await plan_and_upload(client, [v])
            assert upload["accepted"], upload
            link = client.app.state.fleet.links[v["id"]]
            assert (await link.set_mode("hold")).accepted  # a signed COMMAND_LONG, acknowledged
        # Restarted with the wrong key: the re-opened link never comes up, commands go unanswered.
        async with make_client(signing_key="cd" * 32) as client:
            link = client.app.state.fleet.links[v["id"]]
            assert (await link.command(20, timeout_s=0.3, attempts=1)).result == "timeout"
            again = (await client.get(f"/vehicles/{v['id']}")).json()
            assert again["link"] == "connecting" and again["in_sync"] is None
    finally:
        proc.kill()
        proc.wait()


async def test_link_lost_and_regained(make_client: ClientFactory) -> None:
    """The simulator stopped (SIGSTOP) then continued (SIGCONT): link lost, then regained, as
    vehicle state and as events."""
    import signal
    import subprocess

    from api.demo.processes import sim_command

    base = free_udp_base_port(1)
    proc = subprocess.Popen(
        sim_command(1, base_port=base, speedup=20.0),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        async with make_client(link_timeout_s=1.0) as client:
            (v,) = await register(client, [f"udpout:127.0.0.1:{base}"])
            job = (await client.post("/plans", params={"wait": "true"}, json=small_body())).json()
            proc.send_signal(signal.SIGSTOP)
            lost = await until(client, f"/vehicles/{v['id']}", lambda b: b["link"] == "lost")
            assert lost["heartbeat_age_s"] > 1.0 and lost["armed"] is False
            assert lost["link_since"] > v["link_since"]
            body = {"assignments": [{"uav": 0, "vehicle_id": v["id"]}]}
            r = await client.post(f"/plans/{job['id']}/uploads", json=body)
            _refused_for_its_link(r, lost, "lost")
            proc.send_signal(signal.SIGCONT)
            await until(client, f"/vehicles/{v['id']}", lambda b: b["link"] == "up")
            kinds = [e.kind for e in client.app.state.bus.since(0) if e.vehicle_id == v["id"]]
            assert (
                kinds.index("vehicle.link_up")
                < kinds.index("vehicle.link_lost")
                < kinds.index("vehicle.link_regained")
            )
    finally:
        proc.send_signal(signal.SIGCONT)
        proc.kill()
        proc.wait()
