"""Signing campaign: with keys on, nothing unsigned, wrongly keyed, replayed or forged is obeyed.

At a signing vehicle (state file on, so replays are also tried across a restart) and at our
client's codec, for state-changing messages (MISSION_CLEAR_ALL, MISSION_COUNT 0, arming
COMMAND_LONG; and, towards the client, MISSION_ACK / MISSION_COUNT / MISSION_ITEM_INT):

* unsigned, wrong-key, replayed (captured right-keyed frames sent again, also after a restart),
  forged-timestamp (wrong key with a far-future timestamp; right key more than a minute ahead):
  0 accepted;
* after all of it the legitimate peer's fresh frames are accepted (no lock-out) and its upload
  works.
"""

from __future__ import annotations

import asyncio
import hashlib
import random
import socket
import tempfile
import time
from pathlib import Path

from pymavlink.dialects.v20 import common as mav2

from gcqap_mission.mavlink.client import ClientOptions, MissionClient
from gcqap_mission.mavlink.codec import Codec, Signing
from gcqap_mission.mission.items import MissionType
from sim_vehicle.config import VehicleConfig
from sim_vehicle.fleet import SimFleet
from tests.soak.fuzz import KEY, waypoints
from tests.soak.raw import read_plan
from tests.soak.report import Row

WRONG = hashlib.sha256(b"not the soak key").digest()
HOST = "127.0.0.1"


def _ts(offset_s: float = 0.0) -> int:
    return int((time.time() + offset_s - 1_420_070_400) * 100_000)


def _signer(key: bytes, *, link_id: int, sysid: int = 255, compid: int = 190) -> mav2.MAVLink:
    mav = mav2.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    mav.signing.secret_key = key
    mav.signing.sign_outgoing = True
    mav.signing.link_id = link_id
    mav.signing.timestamp = _ts()
    return mav


def _commands(target: int) -> list[mav2.MAVLink_message]:
    return [
        mav2.MAVLink_mission_clear_all_message(target, 1, MissionType.MISSION),
        mav2.MAVLink_mission_count_message(target, 1, 0, MissionType.MISSION),
        mav2.MAVLink_command_long_message(target, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0),
    ]


def _attack_frames(rng: random.Random, n: int, captured: list[bytes]) -> dict[str, list[bytes]]:
    plain = mav2.MAVLink(None, srcSystem=255, srcComponent=190)
    out: dict[str, list[bytes]] = {
        k: [] for k in ("unsigned", "wrong_key", "replayed", "forged_ts")
    }
    for i in range(n):
        msg = rng.choice(_commands(1))
        out["unsigned"].append(bytes(msg.pack(plain)))
        wrong = _signer(WRONG, link_id=rng.randrange(256))
        out["wrong_key"].append(bytes(msg.pack(wrong)))
        out["replayed"].append(captured[i % len(captured)])
        if i % 2:  # wrong key, far-future timestamp, the legitimate station's stream
            forged = _signer(WRONG, link_id=7)
            forged.signing.timestamp = _ts(rng.uniform(3600, 3e8))
        else:  # the right key but more than a minute ahead of the receiver's clock
            forged = _signer(KEY, link_id=rng.choice((7, 8)))
            forged.signing.timestamp = _ts(rng.uniform(120, 3e8))
        out["forged_ts"].append(bytes(msg.pack(forged)))
    return out


async def _send(port: int, frames: list[bytes]) -> None:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        for i, frame in enumerate(frames):
            sock.sendto(frame, (HOST, port))
            if i % 50 == 49:
                await asyncio.sleep(0.005)
    finally:
        sock.close()


async def _judged(v, total: int, timeout_s: float = 5.0) -> None:
    """Wait until the vehicle's guard has judged ``total`` frames (a lost one ends the wait)."""
    end = time.monotonic() + timeout_s
    while sum(v.signing_counts.values()) < total and time.monotonic() < end:
        await asyncio.sleep(0.005)


async def run_signing(*, packets: int, seed: int) -> list[Row]:
    """The signing part: ``packets`` of each attack kind at a vehicle and at our client's codec."""
    rng = random.Random(seed)
    rows: list[Row] = []
    with tempfile.TemporaryDirectory(prefix="gcqap-soak-") as tmp:
        state = Path(tmp) / "vehicle.json"
        cfg = VehicleConfig(sysid=1, signing_key=KEY, state_path=state, position_rate_hz=2.0)
        legit = _signer(KEY, link_id=7)
        captured: list[bytes] = []
        async with SimFleet([cfg]) as fleet:
            v = fleet.vehicles[0]
            sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            for msg in _commands(1)[:2]:  # accepted now (nothing to clear yet): captured
                frame = bytes(msg.pack(legit))
                captured.append(frame)
                sock.sendto(frame, (HOST, v.port))
            sock.close()
            opts = ClientOptions(signing=Signing(key=KEY, link_id=3), deadline_s=20.0)
            async with await MissionClient.connect(v.pymavlink_url, options=opts) as client:
                assert (await client.upload(waypoints(20))).accepted
        plan = waypoints(20)
        attacks = _attack_frames(rng, packets, captured)
        async with SimFleet([cfg]) as fleet:  # restarted: replays now cross a restart
            v = fleet.vehicles[0]
            for kind, frames in attacks.items():
                before = dict(v.signing_counts)
                await _send(v.port, frames)
                await _judged(v, sum(before.values()) + len(frames))
                got = dict(v.signing_counts)
                accepted = got.get("signed", 0) - before.get("signed", 0)
                changed = int(v.plan(MissionType.MISSION) != plan or v.armed)
                rows.append(
                    Row(
                        part="signing",
                        check=f"vehicle: {kind} packets accepted",
                        cases=len(frames),
                        failures=accepted + changed,
                        note=", ".join(
                            f"{k} {got.get(k, 0) - before.get(k, 0)}"
                            for k in sorted(got)
                            if got.get(k, 0) != before.get(k, 0)
                        ),
                    )
                )
            # No lock-out: the legitimate stream (link 7) and a new one still work.
            sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            hb = mav2.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)
            signed_before = v.signing_counts.get("signed", 0)
            judged_before = sum(v.signing_counts.values())
            legit.signing.timestamp = max(legit.signing.timestamp, _ts())
            sock.sendto(bytes(hb.pack(legit)), (HOST, v.port))
            sock.close()
            await _judged(v, judged_before + 1)
            stream_ok = v.signing_counts.get("signed", 0) > signed_before
            async with await MissionClient.connect(v.pymavlink_url, options=opts) as client:
                new = waypoints(15, base=99)
                upload_ok = (await client.upload(new)).accepted
            held = await read_plan(v.port, MissionType.MISSION, key=KEY)
            rows.append(
                Row(
                    part="signing",
                    check="vehicle: legitimate peer not locked out afterwards",
                    cases=2,
                    failures=(not stream_ok) + (not (upload_ok and held == new)),
                    note="same stream after far-future forgeries; a signed upload, read back raw",
                )
            )

    # Our client's codec: the same attacks on the messages a vehicle sends.
    vehicle_tx = _signer(KEY, link_id=0, sysid=1, compid=1)
    codec = Codec(signing=Signing(key=KEY))
    vmsgs = [
        mav2.MAVLink_mission_ack_message(255, 190, 0, 0),
        mav2.MAVLink_mission_count_message(255, 190, 3, 0),
        mav2.MAVLink_mission_request_int_message(255, 190, 0, 0),
    ]
    good = [bytes(m.pack(vehicle_tx)) for m in vmsgs]
    accepted_good = sum(len(codec.decode(f)) for f in good)
    plain = mav2.MAVLink(None, srcSystem=1, srcComponent=1)
    kinds: dict[str, list[bytes]] = {
        "unsigned": [],
        "wrong_key": [],
        "replayed": [],
        "forged_ts": [],
    }
    for i in range(packets):
        m = vmsgs[i % 3]
        kinds["unsigned"].append(bytes(m.pack(plain)))
        kinds["wrong_key"].append(bytes(m.pack(_signer(WRONG, link_id=0, sysid=1, compid=1))))
        kinds["replayed"].append(good[i % 3])
        f = _signer(KEY if i % 2 else WRONG, link_id=0, sysid=1, compid=1)
        f.signing.timestamp = _ts(rng.uniform(120, 3e8))
        kinds["forged_ts"].append(bytes(m.pack(f)))
    for kind, frames in kinds.items():
        taken = sum(len(codec.decode(f)) for f in frames)
        rows.append(
            Row(
                part="signing",
                check=f"client: {kind} packets accepted",
                cases=len(frames),
                failures=taken,
            )
        )
    vehicle_tx.signing.timestamp = max(vehicle_tx.signing.timestamp, _ts())
    after = len(codec.decode(bytes(vmsgs[0].pack(vehicle_tx))))
    rows.append(
        Row(
            part="signing",
            check="client: legitimate vehicle not locked out afterwards",
            cases=1 + len(good),
            failures=(after != 1) + (accepted_good != len(good)),
        )
    )
    return rows


__all__ = ["run_signing"]
