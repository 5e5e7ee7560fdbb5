"""MAVLink fuzz: random and mutated frames at simulated vehicles and at our client.

Frame kinds (:data:`KINDS`): random payloads with a valid CRC for every message id of the common
dialect; well-formed mission and command messages (unsigned, from random systems, some addressed to
other systems or components); the same with a wrong CRC, truncated, with 1-3 flipped bits, with
an oversized length byte, with a random signature block; MAVLink 1 frames; random bytes; and, for the
signing vehicle, correctly signed commands addressed to another system or component.

Targets and what must hold:

* a vehicle that signs (it must obey none of it): no crash, no hang, its stored plans unchanged;
* a vehicle that does not sign (well-formed unsigned commands addressed to it are legitimate
  there): no crash, no hang, every plan it stores is whole (passes its own plan check);
* our client's codec (signing and not) and a signed client downloading while fuzz frames are mixed
  into its link: no crash, no hang, every download equal to the vehicle's plan;

and afterwards the legitimate link still works: an upload by our client, verified by a raw
pymavlink reader.
"""

from __future__ import annotations

import asyncio
import hashlib
import logging
import random
import socket
import time
from collections import Counter

from pymavlink.dialects.v20 import common as mav2
from pymavlink.generator.mavcrc import x25crc

from gcqap_mission.mavlink.client import ClientOptions, MissionClient
from gcqap_mission.mavlink.codec import Codec, Signing
from gcqap_mission.mavlink.transport import UdpTransport, memory_pair
from gcqap_mission.mission.items import MissionItem, MissionType
from sim_vehicle.config import VehicleConfig
from sim_vehicle.fleet import SimFleet
from sim_vehicle.mission_server import validate_plan
from tests.soak.raw import read_plan
from tests.soak.report import Row

KEY = hashlib.sha256(b"gcqap soak key").digest()
HOST = "127.0.0.1"
MSG_IDS = tuple(sorted(mav2.mavlink_map))
KINDS = (
    "random_valid_crc",
    "mission_unsigned",
    "bad_crc",
    "truncated",
    "bitflip",
    "oversized",
    "bad_signature",
    "mavlink1",
    "garbage",
    "signed_wrong_target",
)


def waypoints(n: int, base: int = 0) -> tuple[MissionItem, ...]:
    """``n`` plain waypoints (the plans the campaign stores and checks)."""
    return tuple(
        MissionItem(seq=i, command=16, x=473977420 + 40 * i + base, y=85455940 + base, z=25.0)
        for i in range(n)
    )


def _crc(header_and_payload: bytes, msgid: int) -> bytes:
    crc = x25crc(header_and_payload[1:])
    extra = mav2.mavlink_map[msgid].crc_extra if msgid in mav2.mavlink_map else 0
    crc.accumulate(bytes([extra]))
    return crc.crc.to_bytes(2, "little")


def raw_v2(
    msgid: int, payload: bytes, *, sysid: int, compid: int, seq: int, flags: int = 0
) -> bytes:
    """A MAVLink 2 frame with a correct CRC for ``msgid`` (payload bytes as given)."""
    header = bytes(
        [
            0xFD,
            len(payload),
            flags,
            0,
            seq,
            sysid,
            compid,
            msgid & 0xFF,
            msgid >> 8 & 0xFF,
            msgid >> 16 & 0xFF,
        ]
    )
    return header + payload + _crc(header + payload, msgid)


class FrameMaker:
    """Seeded generator of fuzz frames aimed at vehicle ``target`` (component 1)."""

    def __init__(self, seed: int, *, target: int, key: bytes | None) -> None:
        self.rng = random.Random(seed)
        self.target = target
        self._signed = None
        if key is not None:
            self._signed = mav2.MAVLink(None, srcSystem=255, srcComponent=190)
            self._signed.signing.secret_key = key
            self._signed.signing.sign_outgoing = True
            self._signed.signing.link_id = 5
            self._signed.signing.timestamp = int((time.time() - 1_420_070_400) * 100_000)
        self._plain = mav2.MAVLink(None, srcSystem=255, srcComponent=190)
        self.counts: Counter[str] = Counter()
        self.ids_seen: set[int] = set()
        self._next_id = 0

    def _mission_msg(self, target: int, compid: int) -> mav2.MAVLink_message:
        r = self.rng
        mt = r.choice((0, 1, 2, 255, r.randrange(256)))
        choice = r.randrange(8)
        if choice == 0:
            return mav2.MAVLink_mission_clear_all_message(target, compid, mt)
        if choice == 1:
            return mav2.MAVLink_mission_count_message(
                target, compid, r.randrange(0, 70000) % 65536, mt
            )
        if choice == 2:
            return mav2.MAVLink_mission_item_int_message(
                target,
                compid,
                r.randrange(65536),
                r.randrange(256),
                r.randrange(65536),
                r.randrange(256),
                r.randrange(256),
                r.uniform(-1e9, 1e9),
                0,
                0,
                float("nan"),
                r.randrange(-(2**31), 2**31),
                r.randrange(-(2**31), 2**31),
                r.uniform(-1e6, 1e6),
                mt,
            )
        if choice == 3:
            return mav2.MAVLink_mission_request_list_message(target, compid, mt)
        if choice == 4:
            return mav2.MAVLink_mission_ack_message(target, compid, r.randrange(256), mt)
        if choice == 5:
            return mav2.MAVLink_mission_request_int_message(target, compid, r.randrange(65536), mt)
        if choice == 6:
            return mav2.MAVLink_command_long_message(
                target,
                compid,
                r.choice((400, 22, 176, 300, 20, 21, r.randrange(65536))),
                0,
                *(r.uniform(-1e4, 1e4) for _ in range(7)),
            )
        return mav2.MAVLink_set_mode_message(target, r.randrange(256), r.randrange(2**32))

    def _target_pair(self) -> tuple[int, int]:
        r = self.rng
        return r.choice(
            ((self.target, 1), (0, 0), (self.target, 0), (r.randrange(256), r.randrange(256)))
        )

    def valid_random(self, *, sysid: int | None = None, compid: int | None = None) -> bytes:
        """A random payload of the next message id (every id of the dialect in turn) with a
        valid CRC, from ``sysid`` / ``compid`` (random when None)."""
        r = self.rng
        msgid = MSG_IDS[self._next_id % len(MSG_IDS)]
        self._next_id += 1
        self.ids_seen.add(msgid)
        size = mav2.mavlink_map[msgid].unpacker.size
        payload = r.randbytes(r.randint(1, max(1, size)))
        return raw_v2(
            msgid,
            payload,
            sysid=r.randrange(256) if sysid is None else sysid,
            compid=r.randrange(256) if compid is None else compid,
            seq=r.randrange(256),
        )

    def _mission_frame(self) -> bytes:
        self._plain.srcSystem = self.rng.randrange(1, 256)
        return bytes(self._mission_msg(*self._target_pair()).pack(self._plain))

    def make(self) -> tuple[str, bytes]:
        r = self.rng
        kind = r.choice(KINDS)
        if kind == "signed_wrong_target" and self._signed is None:
            kind = "mission_unsigned"
        self.counts[kind] += 1
        if kind == "random_valid_crc":
            return kind, self.valid_random()
        if kind == "mission_unsigned":
            return kind, self._mission_frame()
        if kind == "bad_crc":
            spoiled = bytearray(r.choice((self.valid_random, self._mission_frame))())
            spoiled[-1] ^= r.randrange(1, 256)
            return kind, bytes(spoiled)
        if kind == "truncated":
            whole = r.choice((self.valid_random, self._mission_frame))()
            return kind, whole[: r.randrange(1, len(whole))]
        if kind == "bitflip":
            frame = bytearray(self._mission_frame())
            for _ in range(r.randint(1, 3)):
                frame[r.randrange(len(frame))] ^= 1 << r.randrange(8)
            return kind, bytes(frame)
        if kind == "oversized":
            msgid = r.choice(MSG_IDS)
            self.ids_seen.add(msgid)
            return kind, raw_v2(msgid, r.randbytes(255), sysid=r.randrange(256), compid=190, seq=0)
        if kind == "bad_signature":
            frame = bytearray(self._mission_frame())
            frame[2] |= mav2.MAVLINK_IFLAG_SIGNED
            return kind, bytes(frame) + r.randbytes(13)
        if kind == "mavlink1":
            msgid = r.randrange(256)
            payload = r.randbytes(r.randrange(256))
            header = bytes([0xFE, len(payload), 0, r.randrange(256), 190, msgid])
            crc = _crc(header + payload, msgid) if r.random() < 0.5 else r.randbytes(2)
            return kind, header + payload + crc
        if kind == "garbage":
            return kind, r.randbytes(r.randint(1, 300))
        assert self._signed is not None  # signed_wrong_target
        wrong = r.choice(((r.randrange(2, 256), 1), (self.target, r.randrange(2, 256))))
        return kind, bytes(self._mission_msg(*wrong).pack(self._signed))


class ErrorCounter(logging.Handler):
    """Counts ERROR records and unhandled loop exceptions (a crash anywhere shows up here)."""

    def __init__(self) -> None:
        super().__init__(level=logging.ERROR)
        self.count = 0
        self.first: str | None = None

    def emit(self, record: logging.LogRecord) -> None:
        self.count += 1
        self.first = self.first or record.getMessage()

    def loop_handler(self, loop: asyncio.AbstractEventLoop, context: dict[str, object]) -> None:
        self.count += 1
        self.first = self.first or str(context.get("exception") or context.get("message"))


async def _flood_vehicle(
    v, maker: FrameMaker, frames: int, *, batch: int = 100
) -> tuple[int, float]:
    """Send ``frames`` fuzz frames (one per datagram); returns (hangs, worst batch latency s)."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind((HOST, 0))
    sock.setblocking(False)
    hangs, worst = 0, 0.0
    try:
        sent = 0
        base = v.stats["rx_datagrams"]
        while sent < frames:
            n = min(batch, frames - sent)
            start = time.monotonic()
            for _ in range(n):
                _, frame = maker.make()
                try:
                    sock.sendto(frame, (HOST, v.port))
                except BlockingIOError:
                    await asyncio.sleep(0.001)
            sent += n
            # Wait for the vehicle to have handled them (a hang: a batch never handled). The
            # kernel may drop a few datagrams of a burst: stalled progress ends the wait.
            last, last_change = -1, time.monotonic()
            while (done := v.stats["rx_datagrams"] - base) < sent * 0.98:
                now = time.monotonic()
                if done != last:
                    last, last_change = done, now
                elif now - last_change > 0.5:
                    break
                if now - start > 5.0:
                    hangs += 1
                    break
                await asyncio.sleep(0.002)
            worst = max(worst, time.monotonic() - start)
    finally:
        sock.close()
    return hangs, worst


async def _legit_upload(v, *, key: bytes | None) -> bool:
    plan = waypoints(12, base=777)
    opts = ClientOptions(signing=Signing(key=key) if key else None, deadline_s=20.0)
    client = await MissionClient.connect(v.pymavlink_url, target_system=v.sysid, options=opts)
    async with client:
        result = await client.upload(plan)
    if not result.accepted:
        logging.getLogger(__name__).warning("legitimate upload failed: %s", result.error)
        return False
    held = await read_plan(v.port, MissionType.MISSION, key=key, sysid=v.sysid)
    return held == plan


def fuzz_codecs(frames: list[tuple[str, bytes]]) -> tuple[int, int, int]:
    """Decode every frame with a plain and a signing codec.

    Returns (crashes, frames the signing codec accepted that were not right-keyed, right-keyed
    frames it accepted).
    """
    plain, signed = Codec(), Codec(signing=Signing(key=KEY))
    crashes = wrongly = rightly = 0
    for kind, frame in frames:
        for codec in (plain, signed):
            try:
                out = codec.decode(frame)
            except Exception:  # noqa: BLE001 - the property under test: nothing escapes
                crashes += 1
                continue
            if codec is signed and out:
                if kind == "signed_wrong_target":
                    rightly += 1
                else:
                    wrongly += 1
    return crashes, wrongly, rightly


async def _client_under_fuzz(v, maker: FrameMaker, frames: int) -> tuple[int, int, int]:
    """A signed client downloads while fuzz frames are mixed into what it receives.

    Returns (downloads, wrong downloads, frames injected).
    """
    ours, bridge_end = memory_pair()
    udp = await UdpTransport.open(v.pymavlink_url)
    opts = ClientOptions(signing=Signing(key=KEY), deadline_s=20.0)
    client = MissionClient(ours, target_system=v.sysid, options=opts)
    injected = 0

    async def up() -> None:
        while True:
            udp.send(await bridge_end.recv())

    async def down() -> None:
        nonlocal injected
        while True:
            data = await udp.recv()
            bridge_end.send(data)
            for _ in range(8):
                if injected < frames:
                    bridge_end.send(maker.make()[1])
                    injected += 1

    tasks = [asyncio.create_task(up()), asyncio.create_task(down())]
    downloads = wrong = 0
    expected = v.plan(MissionType.MISSION)
    try:
        async with client:
            while injected < frames:
                got = await client.download(MissionType.MISSION)
                downloads += 1
                wrong += got.items != expected
    finally:
        for t in tasks:
            t.cancel()
        udp.close()
    return downloads, wrong, injected


async def run_fuzz(*, frames: int, seed: int) -> list[Row]:
    """The fuzz part; ``frames`` is the total over all targets."""
    errors = ErrorCounter()
    logging.getLogger().addHandler(errors)
    asyncio.get_running_loop().set_exception_handler(errors.loop_handler)
    rows: list[Row] = []
    per_vehicle = frames * 2 // 5
    signed_cfg = VehicleConfig(sysid=1, signing_key=KEY, position_rate_hz=2.0)
    plain_cfg = VehicleConfig(sysid=2, position_rate_hz=2.0)
    try:
        async with SimFleet([signed_cfg, plain_cfg]) as fleet:
            signed_v, plain_v = fleet.vehicles
            original = waypoints(30)
            signed_v.autopilot.mission.set_plan(MissionType.MISSION, original)
            plain_v.autopilot.mission.set_plan(MissionType.MISSION, original)
            fence_before = signed_v.plan(MissionType.FENCE)

            maker_s = FrameMaker(seed, target=1, key=KEY)
            start = time.monotonic()
            hangs_s, worst_s = await _flood_vehicle(signed_v, maker_s, per_vehicle)
            took_s = time.monotonic() - start
            changed = int(
                signed_v.plan(MissionType.MISSION) != original
                or signed_v.plan(MissionType.FENCE) != fence_before
                or signed_v.armed
            )
            handled = signed_v.stats["rx_datagrams"]
            legit_s = await _legit_upload(signed_v, key=KEY)
            rows.append(
                Row(
                    part="mavlink fuzz",
                    check="signing vehicle: no crash/hang, plans unchanged",
                    cases=handled,
                    failures=hangs_s + changed + errors.count + (not legit_s),
                    note=f"{handled / took_s:,.0f} frames/s, worst batch {worst_s:.2f} s; "
                    f"{len(maker_s.ids_seen)}/{len(MSG_IDS)} msg ids; "
                    f"rejected {signed_v.stats['rx_rejected']:,}; legit upload after: "
                    f"{'ok' if legit_s else 'FAILED'}",
                )
            )

            maker_p = FrameMaker(seed + 1, target=2, key=None)
            errors_before = errors.count
            hangs_p, worst_p = await _flood_vehicle(plain_v, maker_p, per_vehicle)
            broken = sum(validate_plan(t, plain_v.plan(t)).name != "ACCEPTED" for t in (0, 1, 2))
            legit_p = await _legit_upload(plain_v, key=None)
            rows.append(
                Row(
                    part="mavlink fuzz",
                    check="plain vehicle: no crash/hang, only whole plans stored",
                    cases=plain_v.stats["rx_datagrams"],
                    failures=hangs_p + broken + (errors.count - errors_before) + (not legit_p),
                    note=f"worst batch {worst_p:.2f} s; plan changes by well-formed unsigned "
                    f"commands are legitimate here; "
                    f"legit upload after: {'ok' if legit_p else 'FAILED'}",
                )
            )

            # Our client: the codec on every kind of frame, then a live signed client.
            maker_c = FrameMaker(seed + 2, target=1, key=KEY)
            codec_frames = [maker_c.make() for _ in range(frames - 2 * per_vehicle)]
            errors_before = errors.count
            crashes, wrongly, rightly = fuzz_codecs(codec_frames)
            downloads, wrong, injected = await _client_under_fuzz(
                signed_v, FrameMaker(seed + 3, target=1, key=None), max(500, frames // 50)
            )
            rows.append(
                Row(
                    part="mavlink fuzz",
                    check="our client: no crash/hang, unsigned/forged frames ignored",
                    cases=len(codec_frames) * 2 + injected,
                    failures=crashes + wrongly + wrong + (errors.count - errors_before),
                    note=f"signing codec took {wrongly} unsigned/forged frames, {rightly} right-keyed; "
                    f"{downloads} downloads under fuzz, {wrong} wrong",
                )
            )
    finally:
        logging.getLogger().removeHandler(errors)
    return rows


__all__ = ["KEY", "KINDS", "FrameMaker", "raw_v2", "run_fuzz", "waypoints"]
