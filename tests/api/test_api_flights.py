"""Flights against simulated vehicles: the readiness check failing for each reason with nothing
sent, the synchronised start, commands, flown against planned, a vehicle killed mid-flight."""

from __future__ import annotations

import asyncio
import signal
import subprocess
from collections.abc import Iterator

import pytest

from api.demo.processes import free_udp_base_port, sim_command, sim_vehicles
from gcqap_mission.mavlink.client import MissionClient
from gcqap_mission.mission.items import MavCmd, MissionType
from tests.support.fleet import flight_body, plan_upload, register, until
from tests.support.rest import SIM_SPEED_M_S, ApiClient, ClientFactory, SilentUrl, small_body

pytestmark = pytest.mark.integration

SPEEDUP = 50.0


@pytest.fixture(scope="module")
def fleet_urls() -> Iterator[list[str]]:
    base = free_udp_base_port(3)
    fleet = sim_vehicles(3, base_port=base, speedup=SPEEDUP, max_speed_m_s=SIM_SPEED_M_S)
    with fleet as (urls, _sim):
        yield urls


async def test_flight_lifecycle(client: ApiClient, fleet_urls: list[str]) -> None:
    vehicles = await register(client, fleet_urls)
    plan_id = await plan_upload(client, vehicles)
    r = await client.post("/flights", json=flight_body(plan_id, vehicles))
    assert r.status_code == 201, r.text
    flight = r.json()
    assert flight["status"] == "flying" and r.headers["location"] == f"/v1/flights/{flight['id']}"
    start = flight["start"]
    assert set(start["arm"].values()) == {"accepted"} == set(start["mission_start"].values())
    assert 0 <= start["start_spread_s"] < 0.5 and start["send_spread_s"] < 0.05
    # what each vehicle reported it can fly, read over MAVLink before the start
    for check in start["readiness"]:
        assert check["limits"]["autopilot"] == "px4", check
        assert check["limits"]["max_speed_m_s"] == SIM_SPEED_M_S
        assert check["limits"]["parameters"]["MPC_XY_VEL_MAX"] == SIM_SPEED_M_S
        # the letter's timing assumes instant speed changes; the vehicles accelerate at 3 m/s^2
        assert any("assumes speed changes at once" in w for w in check["warnings"]), check
    # pause one vehicle, then resume it: each acknowledged
    vid = vehicles[1]["id"]
    r = await client.post(
        f"/flights/{flight['id']}/commands", json={"command": "pause", "vehicles": [vid]}
    )
    assert r.status_code == 200 and r.json() == [
        {"vehicle_id": vid, "command": "pause", "accepted": True, "result": "accepted"}
    ]
    await until(client, f"/flights/{flight['id']}", lambda b: b["vehicles"][1]["state"] == "paused")
    r = await client.post(
        f"/flights/{flight['id']}/commands", json={"command": "resume", "vehicles": [vid]}
    )
    assert r.json()[0]["accepted"]
    live = await until(
        client,
        f"/flights/{flight['id']}",
        lambda b: all(v["slot"] is not None and v["slot"] >= 1 for v in b["vehicles"]),
    )
    assert live["status"] == "flying" and live["result"]["slots"] >= 1
    r = await client.post(f"/flights/{flight['id']}/commands", json={"command": "jump"})
    assert r.status_code == 422 and r.json()["field"] == "command"
    r = await client.post(
        f"/flights/{flight['id']}/commands", json={"command": "rtl", "vehicles": ["nope"]}
    )
    assert r.status_code == 422 and r.json()["field"] == "vehicles.0"
    done = await until(
        client, f"/flights/{flight['id']}", lambda b: b["status"] == "done", timeout_s=60
    )
    assert [v["state"] for v in done["vehicles"]] == ["landed"] * 3
    res = done["result"]
    assert res["slots"] >= 5 and set(res["flown"]) == {"priority", "non_priority", "network"}
    for cls in ("priority", "non_priority", "network"):
        assert 0.0 <= res["flown"][cls] <= 1.0 and 0.0 <= res["planned"][cls] <= 1.0
    assert res["position_error_m"]["mean"] < 100.0
    for v in done["vehicles"]:
        assert v["schedule_lag"] and all(r["lag_s"] is not None for r in v["schedule_lag"])
        assert v["reached"] and v["track_points"] > 10
    # vehicle 1 was paused: its lag is larger than vehicle 2's at its last waypoint
    assert done["vehicles"][1]["max_lag_s"] > done["vehicles"][2]["max_lag_s"]
    r = await client.post(f"/flights/{flight['id']}/commands", json={"command": "rtl"})
    assert r.status_code == 409
    assert [f["id"] for f in (await client.get("/flights")).json()] == [flight["id"]]


async def test_readiness_fails_for_each_reason_and_sends_nothing(
    client: ApiClient, fleet_urls: list[str], silent_url: SilentUrl
) -> None:
    vehicles = await register(client, fleet_urls)
    plan_id = await plan_upload(client, vehicles[:2])  # vehicle 2 holds no plan
    # vehicle 1 then gets another mission from another ground station: not in sync
    other = await MissionClient.connect(fleet_urls[1], target_system=2)
    async with other:
        held = await other.download(MissionType.MISSION)
        assert (await other.upload(held.items[:-1], MissionType.MISSION)).accepted
    await until(client, f"/vehicles/{vehicles[1]['id']}", lambda b: b["in_sync"] is False)
    # a vehicle that does not answer: link not up, no position
    dead = (await client.post("/vehicles", json={"name": "ghost", "url": silent_url()})).json()
    before = (await client.get("/vehicles")).json()
    body = {
        "plan_id": plan_id,
        "assignments": [
            {"uav": 0, "vehicle_id": vehicles[0]["id"]},
            {"uav": 1, "vehicle_id": vehicles[1]["id"]},
            {"uav": 2, "vehicle_id": vehicles[2]["id"]},
        ],
    }
    body_dead = {"plan_id": plan_id, "assignments": [{"uav": 0, "vehicle_id": dead["id"]}]}
    r = await client.post("/flights", json=body)
    assert r.status_code == 409, r.text
    err = r.json()
    assert err["error"] == "NotReady"
    reasons = {e["vehicle_id"]: e for e in err["errors"]}
    assert reasons[vehicles[0]["id"]]["ready"] is True
    assert any("not in sync" in x for x in reasons[vehicles[1]["id"]]["reasons"])
    assert any("holds no plan" in x for x in reasons[vehicles[2]["id"]]["reasons"])
    r = await client.post("/flights", json=body_dead)
    assert r.status_code == 409
    (ghost,) = r.json()["errors"]
    assert {"position unknown", "armed state unknown"} <= set(ghost["reasons"])
    assert any(x.startswith("link connecting since 20") for x in ghost["reasons"]), ghost
    # another plan than the one vehicle 0 holds, or another UAV of it
    other_plan = (
        await client.post("/plans", params={"wait": "true"}, json=small_body(seed=7))
    ).json()["id"]
    for pid, uav in ((other_plan, 0), (plan_id, 1)):
        r = await client.post(
            "/flights",
            json={"plan_id": pid, "assignments": [{"uav": uav, "vehicle_id": vehicles[0]["id"]}]},
        )
        assert r.status_code == 409
        assert (
            f"holds plan {plan_id} UAV 0, not plan {pid} UAV {uav}"
            in r.json()["errors"][0]["reasons"]
        )
    # armed: arm vehicle 0 (as another operator would), then ask again
    link = client.app.state.fleet.links[vehicles[0]["id"]]
    assert (await link.command(MavCmd.COMPONENT_ARM_DISARM, (1.0,))).accepted
    await until(client, f"/vehicles/{vehicles[0]['id']}", lambda b: b["armed"] is True)
    r = await client.post(
        "/flights", json={"plan_id": plan_id, "assignments": body["assignments"][:1]}
    )
    assert r.status_code == 409 and "armed" in r.json()["errors"][0]["reasons"]
    assert (await link.command(MavCmd.COMPONENT_ARM_DISARM, (0.0,))).accepted
    # nothing was sent: no vehicle started a mission, none is armed
    await until(client, f"/vehicles/{vehicles[0]['id']}", lambda b: b["armed"] is False)
    after = (await client.get("/vehicles")).json()
    for b, a in zip(before, after, strict=True):
        assert a["armed"] in (False, None) and a["mode"] == b["mode"]
        assert a["mission"]["reached"] == b["mission"]["reached"]
    assert (await client.get("/flights")).json() == []
    r = await client.post("/flights", json={"plan_id": "nope", "assignments": body["assignments"]})
    assert r.status_code == 404
    # a vehicle the body names that is not registered: that field, not the route, is wrong
    r = await client.post(
        "/flights", json={"plan_id": plan_id, "assignments": [{"uav": 0, "vehicle_id": "nope"}]}
    )
    assert r.status_code == 422 and r.json()["field"] == "assignments.0.vehicle_id", r.text


async def test_vehicles_slower_than_the_plan_are_refused_naming_their_parameter(
    client: ApiClient,
) -> None:
    """A stock PX4 (MPC_XY_VEL_MAX 12 m/s) and an ArduPilot (WPNAV_SPEED 1200 cm/s) under a plan
    that commands 20 m/s: not ready, each reason naming the parameter read; nothing is sent."""
    base = free_udp_base_port(2)
    procs = [
        subprocess.Popen(
            [
                *sim_command(1, base_port=base + i, speedup=SPEEDUP, max_speed_m_s=12.0),
                "--param-names",
                names,
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        for i, names in enumerate(("px4", "ardupilot"))
    ]
    try:
        vehicles = [
            (await client.post("/vehicles", json={"name": f"slow-{i}", "url": url})).json()
            for i, url in enumerate(f"udpout:127.0.0.1:{base + i}" for i in range(2))
        ]
        for v in vehicles:
            await until(
                client,
                f"/vehicles/{v['id']}",
                lambda b: b["link"] == "up" and b["position"] is not None,
            )
        plan_id = await plan_upload(client, vehicles)
        r = await client.post("/flights", json=flight_body(plan_id, vehicles))
        assert r.status_code == 409, r.text
        px4, ardupilot = r.json()["errors"]
        speed = f"the plan commands {SIM_SPEED_M_S:g} m/s, the vehicle flies at most 12 m/s"
        assert f"{speed} (MPC_XY_VEL_MAX 12)" in " ".join(px4["reasons"]), px4
        assert f"{speed} (WPNAV_SPEED 1200)" in " ".join(ardupilot["reasons"]), ardupilot
        assert px4["limits"]["max_accel_m_s2"] == ardupilot["limits"]["max_accel_m_s2"] == 3.0
        for v in vehicles:  # nothing was sent: still disarmed, no flight
            assert (await client.get(f"/vehicles/{v['id']}")).json()["armed"] is False
        assert (await client.get("/flights")).json() == []
    finally:
        for p in procs:
            p.kill()
            p.wait()


async def test_a_vehicle_killed_mid_flight(client: ApiClient) -> None:
    base = free_udp_base_port(2)
    cmd = sim_command(2, base_port=base, speedup=SPEEDUP, max_speed_m_s=SIM_SPEED_M_S)
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        urls = [f"udpout:127.0.0.1:{base + i}" for i in range(2)]
        vehicles = await register(client, urls)
        plan_id = await plan_upload(client, vehicles)
        bus = client.app.state.bus
        last = bus.since(0)[-1].id if bus.since(0) else 0
        flight = (await client.post("/flights", json=flight_body(plan_id, vehicles))).json()
        assert flight["status"] == "flying"
        await until(
            client,
            f"/flights/{flight['id']}",
            lambda b: all(v["slot"] is not None for v in b["vehicles"]),
        )
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        done = await until(
            client, f"/flights/{flight['id']}", lambda b: b["status"] == "done", timeout_s=30
        )
        assert [v["state"] for v in done["vehicles"]] == ["lost", "lost"]
        # each vehicle's loss is told twice: by its link and by the flight
        want = {
            (kind, v["id"])
            for v in vehicles
            for kind in ("vehicle.link_lost", "flight.vehicle_lost")
        }

        async def told() -> None:
            seen: set[tuple[str, str | None]] = set()
            async for e in bus.follow(last, keepalive_s=1.0):
                if e is not None:
                    seen.add((e.kind, e.vehicle_id))
                if want <= seen:
                    return

        await asyncio.wait_for(told(), 15)
        v = (await client.get(f"/vehicles/{vehicles[0]['id']}")).json()
        assert v["link"] == "lost" and v["in_sync"] is None
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


async def test_restart_relinks_vehicles_and_keeps_uploads_and_flights(
    make_client: ClientFactory,
) -> None:
    base = free_udp_base_port(2)
    fleet = sim_vehicles(2, base_port=base, speedup=SPEEDUP, max_speed_m_s=SIM_SPEED_M_S)
    with fleet as (urls, _sim):
        async with make_client() as client:
            vehicles = await register(client, urls)
            plan_id = await plan_upload(client, vehicles)
            upload_id = (await client.get(f"/plans/{plan_id}/uploads")).json()[0]["id"]
            flight = (await client.post("/flights", json=flight_body(plan_id, vehicles))).json()
            await until(
                client,
                f"/flights/{flight['id']}",
                lambda b: all(v["slot"] is not None for v in b["vehicles"]),
            )
        # the service stopped mid-flight; a new one on the same database:
        async with make_client() as client:
            stopped = (await client.get(f"/flights/{flight['id']}")).json()
            assert stopped["status"] == "interrupted" and stopped["finished"] is not None
            assert stopped["start"]["start_spread_s"] == flight["start"]["start_spread_s"]
            relinked = await until(
                client, "/vehicles", lambda b: all(v["link"] == "up" and v["position"] for v in b)
            )
            assert [v["id"] for v in relinked] == [v["id"] for v in vehicles]
            assert all(v["holds"]["plan_id"] == plan_id for v in relinked)
            assert all(v["in_sync"] for v in relinked)
            assert all(v["armed"] for v in relinked)  # still flying: nothing is started twice
            r = await client.post("/flights", json=flight_body(plan_id, vehicles))
            assert r.status_code == 409 and all("armed" in e["reasons"] for e in r.json()["errors"])
            assert (await client.get(f"/uploads/{upload_id}")).json()["accepted"] is True
            for v in vehicles:  # bring them down for the simulator's clean stop
                link = client.app.state.fleet.links[v["id"]]
                assert (await link.command(MavCmd.NAV_LAND)).accepted
