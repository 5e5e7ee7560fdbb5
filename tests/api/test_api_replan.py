"""Re-plans through the REST API: versions and their lineage, warm against cold, the errors; a new
version swapped into a flight of simulated vehicles (the vehicle holds exactly the new mission and
its current item never goes back), and the periodic mode."""

from __future__ import annotations

import asyncio
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import replace
from typing import Any

import pytest

from api.core.events import Event, EventBus
from api.demo.processes import free_udp_base_port, sim_vehicles
from gcqap_mission.mavlink.client import ClientOptions, MissionClient, compare_plans
from gcqap_mission.mavlink.codec import mission_current_ids
from gcqap_mission.mission.convert import slot_runs
from gcqap_mission.mission.items import MavCmd, MissionType
from gcqap_mission.planner import Plan
from sim_vehicle.gcs import RawGcs
from tests.support.fleet import register
from tests.support.rest import SIM_SPEED_M_S, ApiClient, long_body, small_body


async def _plan(client: ApiClient, **changes: Any) -> dict[str, Any]:
    r = await client.post("/plans", params={"wait": "true"}, json=small_body(**changes))
    assert r.status_code == 200 and r.json()["status"] == "done", r.text
    return r.json()  # type: ignore[no-any-return]


async def _replan(client: ApiClient, plan_id: str, **body: Any) -> dict[str, Any]:
    r = await client.post(f"/plans/{plan_id}/replan", params={"wait": "true"}, json=body)
    assert r.status_code == 200, r.text
    assert r.headers["location"] == f"/v1/plans/{r.json()['id']}"
    return r.json()  # type: ignore[no-any-return]


async def _paths(client: ApiClient, plan_id: str) -> list[list[int]]:
    plan = Plan.from_json((await client.get(f"/plans/{plan_id}/plan")).text)
    return [list(t.waypoint_indices) for t in plan.trajectories]


async def test_versions_link_to_their_parents_and_warm_equals_cold(client: ApiClient) -> None:
    first = await _plan(client)
    assert (first["version"], first["parent_id"], first["root_id"]) == (1, None, first["id"])
    # nothing changed (the same users, start and seed): warm and cold give the parent's plan
    warm = await _replan(client, first["id"], seed=3)
    cold = await _replan(client, first["id"], seed=3, warm_start=False)
    for v, n in ((warm, 2), (cold, 3)):
        assert v["status"] == "done" and v["version"] == n and v["parent_id"] == first["id"]
        assert v["root_id"] == first["id"] and v["start_slot"] == 0
    assert await _paths(client, warm["id"]) == await _paths(client, cold["id"])
    assert await _paths(client, warm["id"]) == await _paths(client, first["id"])
    res = warm["replan"]["result"]
    assert res["warm_start"] and not res["changed"] and res["parent_version"] == 1
    assert [u["changed"] for u in res["uavs"]] == [False] * 3
    assert res["cold"]["same_trajectories"] is True
    assert res["time_saved_s"] == pytest.approx(
        res["cold"]["planning_time_s"] - res["planning_time_s"], abs=1e-5
    )
    assert res["cold"]["episodes"] > res["episodes"]  # the warm start's shorter budget
    assert cold["replan"]["result"]["cold"] is None and not cold["replan"]["result"]["warm_start"]
    # a version of a version, for users who moved, from slot 3: every UAV's diff is reported
    moved = [{"x_m": 100.0 + 20 * i, "y_m": 900.0, "priority": i % 3 == 0} for i in range(30)]
    fourth = await _replan(client, warm["id"], users=moved, **{"from": 3})
    assert (fourth["version"], fourth["parent_id"], fourth["start_slot"]) == (4, warm["id"], 3)
    assert fourth["replan"]["request"]["asked"]["from"] == 3
    changes = fourth["replan"]["result"]["uavs"]
    assert [c["uav"] for c in changes] == [0, 1, 2]
    for c in changes:
        assert c["changed"] == (c["first_changed_slot"] is not None)
        assert c["changed_slots"] == sum(
            a != b for a, b in zip(c["previous"], c["new"], strict=True)
        )
    lineage = (await client.get(f"/plans/{fourth['id']}/versions")).json()
    assert [(p["id"], p["version"], p["parent_id"]) for p in lineage] == [
        (first["id"], 1, None),
        (warm["id"], 2, first["id"]),
        (cold["id"], 3, first["id"]),
        (fourth["id"], 4, warm["id"]),
    ]
    assert (await client.get(f"/plans/{first['id']}/versions")).json() == lineage
    got = (await client.get(f"/plans/{fourth['id']}")).json()
    assert got["version"] == 4 and got["replan"]["result"] == fourth["replan"]["result"]
    # the plan file of a version carries its lineage too (there, the generation: 3rd plan down)
    plan = Plan.from_json((await client.get(f"/plans/{fourth['id']}/plan")).text)
    assert (plan.lineage.version, plan.lineage.start_slot, plan.lineage.parent_slot) == (3, 3, 3)


async def test_replan_errors(client: ApiClient) -> None:
    first = await _plan(client)
    url = f"/plans/{first['id']}/replan"
    r = await client.post("/plans/nope/replan", json={})
    assert r.status_code == 404
    for body, field in (
        ({"from": -1}, "from"),
        ({"from": "later"}, "from"),
        ({"from": 11}, "from"),
        ({"bogus": 1}, "bogus"),
        ({"seed": -2}, "seed"),
        ({"users": [{"x_m": 1.0, "y_m": 2.0}, {"x_m": 1.0}]}, "users"),
        ({"users": {"from_mobility_at_slot": -1}}, "users"),
        ({"users": 3}, "users"),
        ({"users": [{"x_m": 5000.0, "y_m": 1.0}]}, "users"),
        ({"users": {"from_mobility_at_slot": 2}}, "users.from_mobility_at_slot"),
    ):
        r = await client.post(url, json=body)
        assert r.status_code == 422, (body, r.text)
        assert r.json()["field"] == field, (body, r.json())
    r = await client.post(url, json={"users": [{"x_m": 1.0, "y_m": 2.0}, {"x_m": 1.0}]})
    assert "1.y_m: Field required" in r.json()["message"]
    r = await client.post(url, json={"from": "now"})  # no flight flies it
    assert r.status_code == 409 and r.json()["field"] == "from"
    running = (await client.post("/plans", json=long_body())).json()
    r = await client.post(f"/plans/{running['id']}/replan", json={})
    assert r.status_code == 409 and r.json()["error"] == "PlanNotReady"
    await client.post(f"/plans/{running['id']}/cancel")
    r = await client.post(f"/plans/{first['id']}/users", json={"users": [{"x_m": -1, "y_m": 0}]})
    assert r.status_code == 422 and r.json()["field"] == "users"
    r = await client.post("/plans/nope/users", json={"users": [{"x_m": 1, "y_m": 1}]})
    assert r.status_code == 404
    viewer = {"Authorization": f"Bearer {client.key('viewer')}"}
    assert (await client.post(url, json={}, headers=viewer)).status_code == 403


async def test_mobility_users_and_the_periodic_users(client: ApiClient) -> None:
    moving = {
        **small_body()["scenario"],
        "mobility": {"model": "random_waypoint", "speed_m_s": 3.0},
    }
    first = await _plan(client, scenario=moving)
    at_slot = await _replan(
        client, first["id"], users={"from_mobility_at_slot": 5}, compare_cold=False, **{"from": 2}
    )
    assert at_slot["replan"]["request"]["users"] == 30 and at_slot["start_slot"] == 2
    continued = await _replan(
        client, first["id"], users={"from_mobility_at_slot": 2}, compare_cold=False, **{"from": 2}
    )
    assert continued["replan"]["request"]["users"] is None  # the motion goes on in the version
    r = await client.post(f"/plans/{first['id']}/users", json={"users": [{"x_m": 5, "y_m": 6}]})
    assert r.status_code == 200 and r.json()["users"] == 1 and r.json()["root_id"] == first["id"]


# --- in flight -------------------------------------------------------------------------------------
SPEEDUP = 100.0


@pytest.fixture(scope="module")
def fleet_urls() -> Iterator[list[str]]:
    """Two simulated vehicles for the module (each test lands them before it ends)."""
    base = free_udp_base_port(2)
    fleet = sim_vehicles(2, base_port=base, speedup=SPEEDUP, max_speed_m_s=SIM_SPEED_M_S)
    with fleet as (urls, _sim):
        yield urls


def _port(url: str) -> int:
    return int(url.rsplit(":", 1)[1])


async def _event(
    bus: EventBus, after: int, pred: Callable[[Event], bool], timeout_s: float = 40.0
) -> Event:
    async def scan() -> Event:
        async for e in bus.follow(after, keepalive_s=1.0):
            if e is not None and pred(e):
                return e
        raise AssertionError("the event stream ended")

    return await asyncio.wait_for(scan(), timeout_s)


@contextmanager
def _listening(ports: list[int]) -> Iterator[list[list[tuple[str, int, int]]]]:
    """A raw pymavlink ground station per vehicle (not the service, not our client) recording
    every MISSION_CURRENT (mission id, seq) and MISSION_ITEM_REACHED the vehicle sends."""
    seen: list[list[tuple[str, int, int]]] = [[] for _ in ports]
    stop = threading.Event()

    def listen(i: int, gcs: RawGcs) -> None:
        while not stop.is_set():
            gcs.heartbeat()  # the vehicle sends to ground stations heard from lately
            for msg in gcs.collect(0.5):
                if msg.get_type() == "MISSION_CURRENT":
                    seen[i].append(("current", mission_current_ids(msg).mission_id, int(msg.seq)))
                elif msg.get_type() == "MISSION_ITEM_REACHED":
                    seen[i].append(("reached", -1, int(msg.seq)))

    stations = [RawGcs(port, sysid=200 + i) for i, port in enumerate(ports)]
    threads = [
        threading.Thread(target=listen, args=(i, g), daemon=True) for i, g in enumerate(stations)
    ]
    for t in threads:
        t.start()
    try:
        yield seen
    finally:
        stop.set()
        for t in threads:
            t.join(timeout=5.0)
        for g in stations:
            g.close()


def _run_slots(plan: Plan, uav: int, start_slot: int) -> dict[int, tuple[int, float]]:
    """Waypoint item seq -> (first lineage slot of its run, last one)."""
    runs = slot_runs(plan.trajectories[uav].positions_m)
    return {
        2 + r: (start_slot + run.first_slot, start_slot + run.first_slot + run.num_slots - 1)
        for r, run in enumerate(runs)
    }


async def _fly(client: ApiClient, urls: list[str], plan_id: str, **extra: Any) -> dict[str, Any]:
    vehicles = await register(client, urls)
    body = {"assignments": [{"uav": i, "vehicle_id": v["id"]} for i, v in enumerate(vehicles)]}
    bus = client.app.state.bus
    mark = bus.since(0)[-1].id
    upload = (await client.post(f"/plans/{plan_id}/uploads", json=body)).json()
    await _event(bus, mark, lambda e: e.kind == "upload.done" and e.upload_id == upload["id"])
    r = await client.post("/flights", json={"plan_id": plan_id, **body, **extra})
    assert r.status_code == 201, r.text
    return r.json()  # type: ignore[no-any-return]


@pytest.mark.integration
async def test_a_version_swapped_in_flight_is_flown_whole_and_never_from_item_0(
    client: ApiClient, fleet_urls: list[str]
) -> None:
    urls = fleet_urls
    first = await _plan(client, scenario={**small_body()["scenario"], "num_uavs": 2})
    with _listening([_port(u) for u in urls]) as seen:
        flight = await _fly(client, urls, first["id"])
        bus: EventBus = client.app.state.bus
        # both vehicles in the flight's slot 2
        for v in flight["vehicles"]:
            await _event(
                bus,
                0,
                lambda e, vid=v["vehicle_id"]: (
                    e.kind == "flight.slot" and e.vehicle_id == vid and e.data["slot"] >= 2
                ),
            )
        moved = [{"x_m": 80.0 + 25 * i, "y_m": 850.0, "priority": i < 6} for i in range(30)]
        new = await _replan(client, first["id"], users=moved, compare_cold=False, **{"from": "now"})
        assert new["parent_id"] == first["id"] and new["start_slot"] >= 2
        assert new["replan"]["request"]["start_positions"] is not None
        # a plain upload to a flying vehicle is refused: it would restart the mission
        vid = flight["vehicles"][0]["vehicle_id"]
        r = await client.post(
            f"/plans/{new['id']}/uploads", json={"assignments": [{"uav": 0, "vehicle_id": vid}]}
        )
        assert r.status_code == 409 and "/swap" in r.json()["message"], r.text
        assert r.json()["field"] == "assignments.0.vehicle_id", r.text
        r = await client.post(f"/flights/{flight['id']}/swap", json={"plan_id": new["id"]})
        assert r.status_code == 200, r.text
        swap = r.json()
        assert swap["status"] == "done" and swap["plan_id"] == new["id"] and swap["version"] == 2
        fleet = client.app.state.fleet
        missions = {m.uav: m.mission for m in await fleet.missions(new["id"])}
        for e in swap["vehicles"]:
            assert e["accepted"] and e["item"] >= 2, (e["reason"], e["error"])
            now = e["set_current"]  # acknowledged, then reported by the vehicle
            assert now["accepted"] and now["reported"] >= now["item"] >= e["item"], now
            assert e["slot"] >= new["start_slot"]
            assert missions[e["uav"]][e["item"]].command == MavCmd.NAV_WAYPOINT
        # each vehicle holds exactly the new version's mission, entered at the swap's item
        for i, e in enumerate(swap["vehicles"]):
            options = ClientOptions(system_id=240 + i)
            async with await MissionClient.connect(
                urls[i], target_system=i + 1, options=options
            ) as reader:
                held = await reader.download(MissionType.MISSION)
            want = [replace(it, current=int(it.seq == e["item"])) for it in missions[e["uav"]]]
            compare_plans(want, held.items)
            assert held.plan_id == e["upload"]["plan_id"]
        done = (await client.get(f"/flights/{flight['id']}")).json()
        assert done["current_plan_id"] == new["id"] and done["swaps"][0]["id"] == swap["id"]
        for v in done["vehicles"]:
            assert [s["version"] for s in v["segments"]] == [1, 2] and v["plan_id"] == new["id"]
        vehicle = (await client.get(f"/vehicles/{swap['vehicles'][0]['vehicle_id']}")).json()
        assert vehicle["holds"]["plan_id"] == new["id"] and vehicle["in_sync"] is True
        # fly on a while under the new version, then end the flight
        after = bus.since(0)[-1].id
        for e in swap["vehicles"]:
            await _event(
                bus,
                after,
                lambda ev, vid=e["vehicle_id"], k=e["item"]: (
                    ev.kind == "vehicle.item_reached"
                    and ev.vehicle_id == vid
                    and ev.data["seq"] >= k + 1
                ),
            )
        await client.post(f"/flights/{flight['id']}/commands", json={"command": "land"})
        await _event(
            bus,
            after,
            lambda ev: ev.kind == "flight.done" and ev.flight_id == flight["id"],
            timeout_s=60,
        )
    old_plan = Plan.from_json((await client.get(f"/plans/{first['id']}/plan")).text)
    new_plan = Plan.from_json((await client.get(f"/plans/{new['id']}/plan")).text)
    for i, e in enumerate(swap["vehicles"]):
        ids = [mid for kind, mid, _ in seen[i] if kind == "current" and mid]  # 0: no mission yet
        old_id, new_id = ids[0], e["upload"]["plan_id"]
        assert old_id != new_id and set(ids) <= {old_id, new_id}
        switch = ids.index(new_id)
        assert new_id not in ids[:switch] and old_id not in ids[switch:]  # one switch, for good
        currents = [(mid, seq) for kind, mid, seq in seen[i] if kind == "current" and mid]
        old = [seq for mid, seq in currents if mid == old_id]
        later = [seq for mid, seq in currents if mid == new_id]
        assert old == sorted(old) and later == sorted(later)  # never back within a mission
        # from the swap's item on (a vehicle may reach it and leave it within one report)
        assert later[0] >= e["item"] >= 2
        # never back in the flight's slots: each item flown is for slots that start later than
        # the item before it, and across the switch it is not for slots that all came before
        runs = {
            old_id: _run_slots(old_plan, e["uav"], 0),
            new_id: _run_slots(new_plan, e["uav"], new["start_slot"]),
        }
        flown = [(mid, runs[mid][seq]) for mid, seq in dict.fromkeys(currents) if seq in runs[mid]]
        for (m1, (lo1, _hi1)), (m2, (lo2, hi2)) in zip(flown, flown[1:], strict=False):
            assert lo2 > lo1 if m1 == m2 else hi2 >= lo1, flown
        assert runs[new_id][e["item"]][0] <= e["slot"] <= runs[new_id][e["item"]][1]
        # and every item reached after the switch is the new mission's, from its item on
        pos = [
            j for j, (kind, mid, _) in enumerate(seen[i]) if kind == "current" and mid == new_id
        ][0]
        reached_after = [seq for kind, _, seq in seen[i][pos:] if kind == "reached"]
        assert reached_after and min(reached_after) >= e["item"]


@pytest.mark.integration
async def test_periodic_replans_make_versions_during_a_flight(
    client: ApiClient, fleet_urls: list[str]
) -> None:
    moving = {
        **small_body()["scenario"],
        "num_uavs": 2,
        "mobility": {"model": "random_waypoint", "speed_m_s": 8.0},
    }
    first = await _plan(client, scenario=moving)
    bus: EventBus = client.app.state.bus
    mark = bus.since(0)[-1].id
    flight = await _fly(client, fleet_urls, first["id"], replan_every_slots=2)
    assert flight["replan_every_slots"] == 2 and flight["replans"] == []
    posted = [{"x_m": 500.0, "y_m": 100.0 + 25 * i, "priority": i < 5} for i in range(30)]
    r = await client.post(f"/plans/{first['id']}/users", json={"users": posted})
    assert r.json()["flights"] == [flight["id"]]
    swaps = []
    for _ in range(2):
        e = await _event(
            bus,
            mark,
            lambda ev: ev.kind == "flight.swap" and ev.flight_id == flight["id"],
            timeout_s=60,
        )
        swaps.append(e)
        mark = e.id
    assert [s.data["status"] for s in swaps] == ["done", "done"]
    record = (await client.get(f"/flights/{flight['id']}")).json()
    await client.post(f"/flights/{flight['id']}/commands", json={"command": "land"})
    await _event(
        bus,
        mark,
        lambda ev: ev.kind == "flight.done" and ev.flight_id == flight["id"],
        timeout_s=60,
    )
    replans = record["replans"]
    assert len(replans) >= 2 and [r["slot"] for r in replans] == sorted(r["slot"] for r in replans)
    assert replans[0]["users"].startswith("posted") and replans[1]["users"] == "plan"
    versions = (await client.get(f"/plans/{first['id']}/versions")).json()
    assert len(versions) >= 3 and [v["version"] for v in versions[:3]] == [1, 2, 3]
    for parent, child in zip(versions, versions[1:], strict=False):
        assert child["parent_id"] == parent["id"] and child["start_slot"] >= parent["start_slot"]
        assert child["replan"]["request"]["asked"]["periodic"] is True
    assert [s.plan_id for s in swaps] == [versions[1]["id"], versions[2]["id"]]
    assert [w["version"] for w in record["swaps"][:2]] == [2, 3]
    kinds = {e.kind for e in bus.since(0) if e.flight_id == flight["id"]}
    assert {"flight.replan", "flight.replan_done", "flight.swap_vehicle", "flight.swap"} <= kinds
    metrics = (await client.get("http://127.0.0.1/metrics")).text
    assert 'gcqap_mission_swaps_total{outcome="done"}' in metrics
    assert "gcqap_replans_total" in metrics
