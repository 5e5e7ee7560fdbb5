"""MAVLink fuzz at the service's vehicle links: random and mutated frames at a real service's UDP
links, as if from its vehicles.

Two simulated vehicles (in this process) are registered with a real ``gcqap-mission serve``
process, one link plain and one signed (the service holds the key). Each is reached through a
relay on loopback: the service talks to the relay's port as it would to the vehicle, the relay
passes every datagram both ways and also sends fuzz frames to the service's socket from the
vehicle's address. The frames (:class:`LinkFrames`): well-formed messages of every id of the
common dialect with random payloads and a valid CRC *from the vehicle's own system and
component* (so they pass the link's filters and reach its telemetry and mission code), well-formed
mission-protocol and telemetry messages with extreme values (plan ids, sequence numbers, positions,
STATUSTEXT bytes), and the vehicle-side fuzz kinds of :mod:`soak.fuzz` (bad CRC, truncated,
bit-flipped, oversized, bad signature blocks, MAVLink 1, garbage, other systems).

What must hold:

* no crash: the service process is alive and has logged no error or traceback; every answer of
  ``/v1/health`` and of ``/v1/vehicles`` (the links' state, as documented) throughout is a 200,
  none slower than :data:`HANG_S` (no hang);
* the signed link takes nothing of it: the vehicle's state the service reports (armed, mode,
  landed state, position) is the real vehicle's;
* no stored plan changed: the vehicles' plans and the service's upload record are as before;
* the links still work afterwards: both up, and an upload through the REST API to both vehicles
  is accepted, each vehicle then holding the plan id its result names.
"""

from __future__ import annotations

import asyncio
import random
import tempfile
import time
from pathlib import Path
from typing import Any

import httpx
from pymavlink.dialects.v20 import common as mav2

from api.demo.processes import ServeProcess
from gcqap_mission.mission.items import MissionType
from sim_vehicle.config import VehicleConfig
from sim_vehicle.fleet import SimFleet
from tests.soak.abuse import Prober
from tests.soak.fuzz import KEY, MSG_IDS, FrameMaker
from tests.soak.harness import START_TIMEOUT_S, auth, finished, links_up, make_keys, serve
from tests.soak.report import Row
from tests.support.rest import SMALL_SCENARIO, small_body

HOST = "127.0.0.1"
HANG_S = 1.0  # an answer slower than this during the fuzz counts as a hang
PROBE_PERIOD_S = 0.05
BATCH = 100  # frames sent at once; then the relay yields for BATCH / RATE_HZ seconds
RATE_HZ = 5_000.0
GCS = (255, 190)


class LinkFrames:
    """Seeded fuzz frames for a service's link to vehicle ``sysid`` (component 1)."""

    def __init__(self, seed: int, *, sysid: int) -> None:
        self.rng = random.Random(seed)
        self.sysid = sysid
        self.vehicle_side = FrameMaker(seed + 17, target=GCS[0], key=None)
        self._mav = mav2.MAVLink(None, srcSystem=sysid, srcComponent=1)
        self._well_formed_ids: set[int] = set()

    @property
    def ids_seen(self) -> set[int]:
        """The message ids of every frame made so far."""
        return self._well_formed_ids | self.vehicle_side.ids_seen

    def _well_formed(self) -> bytes:
        """A well-formed mission or telemetry message from the vehicle, extreme values."""
        r = self.rng
        u16, i32 = r.randrange(65536), r.randrange(-(2**31), 2**31)
        mt = r.choice((0, 1, 2, 255, r.randrange(256)))
        msg: mav2.MAVLink_message
        match r.randrange(10):
            case 0:
                msg = mav2.MAVLink_mission_request_int_message(*GCS, u16, mt)
            case 1:
                msg = mav2.MAVLink_mission_ack_message(*GCS, r.randrange(256), mt)
            case 2:
                msg = mav2.MAVLink_mission_count_message(*GCS, u16, mt)
            case 3:
                msg = mav2.MAVLink_mission_item_int_message(
                    *GCS,
                    u16,
                    r.randrange(256),
                    u16,
                    r.randrange(256),
                    r.randrange(256),
                    r.uniform(-1e38, 1e38),
                    float("nan"),
                    float("inf"),
                    -float("inf"),
                    i32,
                    r.randrange(-(2**31), 2**31),
                    r.uniform(-1e38, 1e38),
                    mt,
                )
            case 4:
                msg = mav2.MAVLink_command_ack_message(
                    u16, r.randrange(256), r.randrange(256), i32, *GCS
                )
            case 5:
                msg = mav2.MAVLink_mission_current_message(
                    u16, r.randrange(65536), r.randrange(256), r.randrange(256)
                )
            case 6:
                msg = mav2.MAVLink_global_position_int_message(
                    r.randrange(2**32),
                    i32,
                    r.randrange(-(2**31), 2**31),
                    r.randrange(-(2**31), 2**31),
                    r.randrange(-(2**31), 2**31),
                    r.randrange(-(2**15), 2**15),
                    r.randrange(-(2**15), 2**15),
                    r.randrange(-(2**15), 2**15),
                    u16,
                )
            case 7:
                msg = mav2.MAVLink_statustext_message(r.randrange(256), r.randbytes(50))
            case 8:
                msg = mav2.MAVLink_mission_item_reached_message(u16)
            case _:
                msg = mav2.MAVLink_heartbeat_message(
                    r.randrange(256),
                    r.randrange(256),
                    r.randrange(256),
                    r.randrange(2**32),
                    r.randrange(256),
                    r.randrange(256),
                )
        self._well_formed_ids.add(msg.get_msgId())
        return bytes(msg.pack(self._mav, force_mavlink1=False))

    def make(self) -> bytes:
        draw = self.rng.random()
        if draw < 0.4:
            # a random payload of the next message id with a valid CRC, from the vehicle itself
            return self.vehicle_side.valid_random(sysid=self.sysid, compid=1)
        if draw < 0.6:
            return self._well_formed()
        return self.vehicle_side.make()[1]


class _Side(asyncio.DatagramProtocol):
    def __init__(self, on_datagram: Any) -> None:
        self.on_datagram = on_datagram
        self.transport: asyncio.DatagramTransport | None = None

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = transport  # type: ignore[assignment]

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        self.on_datagram(data, addr)

    def error_received(self, exc: Exception) -> None:
        pass  # ICMP unreachable while a peer restarts: normal on loopback


class Relay:
    """A UDP relay between the service (which talks to :attr:`port`) and a vehicle's port; it
    can also send datagrams to the service from the relay's (the "vehicle's") address."""

    def __init__(self, vehicle_port: int) -> None:
        self.vehicle_port = vehicle_port
        self.service_addr: tuple[str, int] | None = None
        self._front = _Side(self._from_service)
        self._back = _Side(self._from_vehicle)
        self.sent = 0

    async def open(self) -> None:
        loop = asyncio.get_running_loop()
        await loop.create_datagram_endpoint(lambda: self._front, local_addr=(HOST, 0))
        await loop.create_datagram_endpoint(
            lambda: self._back, remote_addr=(HOST, self.vehicle_port)
        )

    @property
    def port(self) -> int:
        assert self._front.transport is not None
        return int(self._front.transport.get_extra_info("sockname")[1])

    def _from_service(self, data: bytes, addr: tuple[str, int]) -> None:
        self.service_addr = addr
        if self._back.transport is not None:
            self._back.transport.sendto(data)

    def _from_vehicle(self, data: bytes, _addr: tuple[str, int]) -> None:
        self.to_service(data)

    def to_service(self, data: bytes) -> None:
        if self.service_addr is not None and self._front.transport is not None:
            self._front.transport.sendto(data, self.service_addr)

    async def fuzz(self, frames: LinkFrames, count: int) -> float:
        """Send ``count`` fuzz frames to the service (one per datagram); the time it took."""
        start = time.monotonic()
        while self.sent < count:
            for _ in range(min(BATCH, count - self.sent)):
                self.to_service(frames.make())
                self.sent += 1
            await asyncio.sleep(BATCH / RATE_HZ)
        return time.monotonic() - start

    def close(self) -> None:
        for side in (self._front, self._back):
            if side.transport is not None:
                side.transport.close()


def _service_errors(lines: list[str]) -> list[str]:
    return [ln for ln in lines if "Traceback" in ln or " ERROR " in ln or ln.startswith("ERROR")]


async def _upload(http: httpx.AsyncClient, plan_id: str, ids: list[str]) -> dict[str, Any]:
    body = {
        "assignments": [{"uav": i, "vehicle_id": v} for i, v in enumerate(ids)],
        "fence": True,
        "rally": True,
    }
    r = await http.post(f"/plans/{plan_id}/uploads", json=body)
    r.raise_for_status()
    return await finished(http, f"/uploads/{r.json()['id']}", timeout_s=120.0)


def _held_as_reported(doc: dict[str, Any], vehicles: list[Any]) -> bool:
    """Every vehicle of an upload accepted, and holds the mission plan id its result names."""
    if doc.get("status") != "done":
        return False
    for entry, v in zip(doc["vehicles"], vehicles, strict=True):
        mission = next(r for r in entry["results"] if r["mission_type"] == "mission")
        if not (entry["accepted"] and mission["plan_id"] == v.plan_id(MissionType.MISSION)):
            return False
    return True


async def run_link_fuzz(*, frames: int, seed: int) -> list[Row]:
    """The part: ``frames`` fuzz frames in all, half to each link."""
    per_link = max(1, frames // 2)
    with tempfile.TemporaryDirectory(prefix="gcqap-soak-link-") as tmp:
        db = f"sqlite:///{Path(tmp) / 'soak.db'}"
        key = make_keys(db)["operator"][1]
        env = {
            "GCQAP_SIGNING_KEY": KEY.hex(),
            "GCQAP_RATE_PER_KEY": "100000",
            "GCQAP_LINK_TIMEOUT_S": "2",
        }
        svc = serve(db, env)
        configs = [
            VehicleConfig(sysid=1, position_rate_hz=4.0),
            VehicleConfig(sysid=2, position_rate_hz=4.0, signing_key=KEY),
        ]
        async with SimFleet(configs) as fleet:
            relays = [Relay(v.port) for v in fleet.vehicles]
            for relay in relays:
                await relay.open()
            try:
                await asyncio.to_thread(
                    svc.start, START_TIMEOUT_S
                )  # the vehicles fly on in this loop meanwhile
                return await _campaign(svc, key, fleet.vehicles, relays, per_link, seed)
            finally:
                svc.stop()
                for relay in relays:
                    relay.close()


async def _campaign(
    svc: ServeProcess, key: str, vehicles: list[Any], relays: list[Relay], per_link: int, seed: int
) -> list[Row]:
    async with httpx.AsyncClient(base_url=svc.base_url, headers=auth(key), timeout=60) as http:
        ids = []
        for i, (relay, signing) in enumerate(zip(relays, (False, True), strict=True)):
            r = await http.post(
                "/vehicles",
                json={
                    "name": f"fuzzed-{i + 1}",
                    "url": f"udpout:{HOST}:{relay.port}",
                    "system_id": i + 1,
                    "signing": signing,
                },
            )
            r.raise_for_status()
            ids.append(r.json()["id"])
        if not await links_up(http, ids):
            raise RuntimeError("the service's links to the simulated vehicles did not come up")
        r = await http.post(
            "/plans",
            params={"wait": "true"},
            json=small_body(seed=seed, scenario={**SMALL_SCENARIO, "num_uavs": 2}),
        )
        r.raise_for_status()
        plan_id = r.json()["id"]
        first = await _upload(http, plan_id, ids)
        if not _held_as_reported(first, vehicles):
            raise RuntimeError(f"the upload before the fuzz failed: {first}")
        plans_before = [[v.plan(t) for t in (0, 1, 2)] for v in vehicles]
        record_before = (await http.get(f"/uploads/{first['id']}")).json()
        signed_before = (await http.get(f"/vehicles/{ids[1]}")).json()

        probe = Prober(
            svc.base_url, PROBE_PERIOD_S, paths=("/health", "/vehicles"), headers=auth(key)
        )
        probe.start()
        makers = [LinkFrames(seed * 7 + i, sysid=i + 1) for i in range(len(relays))]
        try:
            took = [await relay.fuzz(m, per_link) for relay, m in zip(relays, makers, strict=True)]
            signed_state = (await http.get(f"/vehicles/{ids[1]}")).json()
            plain_state = (await http.get(f"/vehicles/{ids[0]}")).json()
        finally:
            await probe.stop()
        alive = svc.running()
        errors = _service_errors(svc.lines)

        # The signed vehicle sits on the ground, disarmed, all along: what the service reports of
        # it must not move (a forged HEARTBEAT or position taken would show here).
        pos0, pos1 = signed_before.get("position") or {}, signed_state.get("position") or {}
        state_wrong = [
            name
            for name in ("armed", "mode", "landed_state")
            if signed_state.get(name) != signed_before.get(name)
        ]
        if any(abs(pos1.get(k, 0.0) - pos0.get(k, 0.0)) > 1e-4 for k in ("lat_deg", "lon_deg")):
            state_wrong.append("position")
        plans_after = [[v.plan(t) for t in (0, 1, 2)] for v in vehicles]
        record_after = (await http.get(f"/uploads/{first['id']}")).json()
        relinked = await links_up(http, ids, timeout_s=15.0)
        second = await _upload(http, plan_id, ids)
        works = relinked and _held_as_reported(second, vehicles)

    # Proof the frames reached the link's code: the plain link takes unsigned telemetry as the
    # vehicle's (that is what a link without signing means), so forged MISSION_ITEM_REACHED show.
    forged_reached = len(plain_state["mission"]["reached"])
    slow = sum(t > HANG_S for t in probe.times)
    bad = probe.failures + slow
    first_bad = probe.first_failure or (f"an answer slower than {HANG_S:g} s" if slow else "")
    sent = sum(relay.sent for relay in relays)
    seen = len(set().union(*(m.ids_seen for m in makers)))
    return [
        Row(
            part="link fuzz",
            check="service: no crash/hang, health and links answered",
            cases=sent,
            failures=bad + len(errors) + (not alive) + (forged_reached == 0),
            times_s=tuple(probe.times),
            note=f"{sent:,} frames sent at {sent / sum(took):,.0f}/s to 2 links (plain, signed); "
            f"{seen}/{len(MSG_IDS)} msg ids; plain link took {forged_reached} forged "
            f"MISSION_ITEM_REACHED (it reached the code); {len(probe.times)} probes, "
            f"{bad} bad{': ' + first_bad if bad else ''}; "
            f"service errors logged {len(errors)}{': ' + errors[0][:80] if errors else ''}",
        ),
        Row(
            part="link fuzz",
            check="signed link: forged telemetry not taken",
            cases=per_link,
            failures=len(state_wrong),
            note="armed, mode and position are the real vehicle's"
            if not state_wrong
            else f"wrong: {', '.join(state_wrong)}",
        ),
        Row(
            part="link fuzz",
            check="plans unchanged; links work afterwards",
            cases=2,
            failures=(plans_before != plans_after) + (record_before != record_after) + (not works),
            note=f"vehicles' plans {'unchanged' if plans_before == plans_after else 'CHANGED'}; "
            f"upload record {'unchanged' if record_before == record_after else 'CHANGED'}; "
            f"links up again: {relinked}; upload after: {'ok' if works else 'FAILED'}",
        ),
    ]


__all__ = ["LinkFrames", "Relay", "run_link_fuzz"]
