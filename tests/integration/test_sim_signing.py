"""MAVLink 2 signing on a live vehicle: right key accepted; wrong key, unsigned, replayed rejected;
a forged packet cannot block the legitimate stream. MAVSDK has no signing, so a pymavlink GCS."""

from __future__ import annotations

import hashlib
import os
from collections.abc import Iterator

import pytest
from pymavlink.dialects.v20 import common as mav2

from gcqap_mission.errors import MissionTimeout
from gcqap_mission.mavlink.signing import SignatureGuard, Verdict, signing_timestamp_at
from gcqap_mission.mission.items import MissionType
from sim_vehicle import RawGcs, SimFleet, VehicleConfig, VehicleLink, wait_until

pytestmark = pytest.mark.integration

KEY = hashlib.sha256(b"gcqap test key").digest()
WRONG_KEY = hashlib.sha256(b"not the key").digest()
SYSID = 1


@pytest.fixture
def vehicle() -> Iterator[VehicleLink]:
    with SimFleet([VehicleConfig(sysid=SYSID, signing_key=KEY)]).running() as fleet:
        yield fleet.vehicles[0]


def _arm(gcs: RawGcs, value: float = 1.0) -> bytes:
    return gcs.send(mav2.MAVLink_command_long_message(SYSID, 1, 400, 0, value, 0, 0, 0, 0, 0, 0))


def _acked(gcs: RawGcs, timeout_s: float = 1.0) -> bool:
    try:
        gcs.expect("COMMAND_ACK", timeout_s=timeout_s)
    except MissionTimeout:
        return False
    return True


def test_right_key_is_accepted_and_replies_are_signed(vehicle: VehicleLink) -> None:
    with RawGcs(vehicle.port, signing_key=KEY) as gcs:
        gcs.heartbeat()
        _arm(gcs)
        ack = gcs.expect("COMMAND_ACK")
        assert ack.result == mav2.MAV_RESULT_ACCEPTED and vehicle.armed
        frame = bytes(ack.get_msgbuf())
        assert frame[2] & mav2.MAVLINK_IFLAG_SIGNED
        # The vehicle's signature verifies with the shared key.
        assert hashlib.sha256(KEY + frame[:-6]).digest()[:6] == frame[-6:]
    assert vehicle.signing_counts["signed"] >= 2


@pytest.mark.parametrize("key", [None, WRONG_KEY], ids=["unsigned", "wrong_key"])
def test_unsigned_and_wrongly_signed_commands_are_rejected(
    vehicle: VehicleLink, key: bytes | None
) -> None:
    with RawGcs(vehicle.port, signing_key=key) as gcs:
        gcs.heartbeat()  # on the allow-list: the vehicle sees this GCS ...
        gcs.expect("HEARTBEAT")
        _arm(gcs)  # ... but does not obey it
        gcs.send(mav2.MAVLink_mission_count_message(SYSID, 1, 3, 0))
        msgs = gcs.collect(0.5)
        assert not [m for m in msgs if m.get_type() in ("COMMAND_ACK", "MISSION_REQUEST_INT")]
    assert not vehicle.armed
    verdict = "unsigned" if key is None else "bad_signature"
    assert vehicle.signing_counts[verdict] == 2


def test_replayed_packet_is_rejected(vehicle: VehicleLink) -> None:
    with RawGcs(vehicle.port, signing_key=KEY) as gcs:
        gcs.heartbeat()
        disarm = _arm(gcs, 0.0)
        assert _acked(gcs)
        _arm(gcs, 1.0)
        assert _acked(gcs) and vehicle.armed
        gcs.send_raw(disarm)  # a captured, correctly signed DISARM, sent again
        assert not _acked(gcs, 0.5)
        assert vehicle.armed
    assert vehicle.signing_counts["replay"] == 1


def test_forged_packet_cannot_block_the_legitimate_stream(vehicle: VehicleLink) -> None:
    with RawGcs(vehicle.port, signing_key=KEY, link_id=3) as gcs:
        gcs.heartbeat()
        gcs.expect("HEARTBEAT")
        # The attacker copies the GCS's stream (link id, sysid, compid), puts a timestamp far in
        # the future and a made-up signature. pymavlink's own check would store that timestamp
        # first and then reject every real packet of the stream as a replay.
        real = bytearray(_arm(gcs, 0.0))
        assert _acked(gcs)
        forged = bytearray(real)
        future = signing_timestamp_at(4_000_000_000.0)  # year 2096
        forged[-12:-6] = future.to_bytes(6, "little")
        forged[-6:] = os.urandom(6)
        gcs.send_raw(bytes(forged))
        assert not _acked(gcs, 0.3)
        _arm(gcs, 1.0)
        assert _acked(gcs) and vehicle.armed
    counts = vehicle.signing_counts
    assert counts["bad_signature"] == 1 and counts.get("replay", 0) == 0


def test_signed_upload_round_trips(vehicle: VehicleLink) -> None:
    with RawGcs(vehicle.port, signing_key=KEY) as gcs:
        gcs.send(mav2.MAVLink_mission_count_message(SYSID, 1, 2, MissionType.RALLY))
        for seq in range(2):
            req = gcs.expect("MISSION_REQUEST_INT")
            assert req.seq == seq
            gcs.send(
                mav2.MAVLink_mission_item_int_message(
                    SYSID,
                    1,
                    seq,
                    6,
                    5100,
                    0,
                    1,
                    0,
                    0,
                    0,
                    0,
                    473977420 + seq,
                    85455940,
                    30.0,
                    MissionType.RALLY,
                )
            )
        assert gcs.expect("MISSION_ACK").type == 0
    assert wait_until(lambda: len(vehicle.plan(MissionType.RALLY)) == 2, timeout_s=1.0)


def test_guard_rules_offline() -> None:
    """The guard alone: stale new streams, MAVLink 1, and state untouched by forgeries."""
    now = 1_800_000_000.0
    guard = SignatureGuard(KEY, allow_ids=frozenset({0}), wall_clock=lambda: now)
    tx = mav2.MAVLink(None, srcSystem=200, srcComponent=190)
    tx.signing.secret_key, tx.signing.sign_outgoing = KEY, True
    msg = mav2.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
    tx.signing.timestamp = signing_timestamp_at(now - 120)  # two minutes old: a stale new stream
    assert guard.check(msg.pack(tx)) is Verdict.STALE
    tx.signing.timestamp = signing_timestamp_at(now)
    good = msg.pack(tx)
    assert guard.check(good) is Verdict.SIGNED
    assert guard.check(good) is Verdict.REPLAY
    v1 = mav2.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(
        mav2.MAVLink(None, srcSystem=200, srcComponent=190), force_mavlink1=True
    )
    assert guard.check(v1) is Verdict.MAVLINK1
    hb = mav2.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3).pack(mav2.MAVLink(None, 200, 190))
    assert guard.check(hb) is Verdict.ALLOWED


def test_forgery_blocks_pymavlinks_own_check_but_not_the_guard() -> None:
    """Why the vehicle checks signatures itself: pymavlink 2.4.x stores the forged timestamp
    before comparing signatures, so the genuine packet that follows is taken for a replay."""
    now = 1_800_000_000.0
    tx = mav2.MAVLink(None, srcSystem=200, srcComponent=190)
    tx.signing.secret_key, tx.signing.sign_outgoing, tx.signing.link_id = KEY, True, 2
    tx.signing.timestamp = signing_timestamp_at(now)
    msg = mav2.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
    genuine = msg.pack(tx)
    forged = bytearray(genuine)
    forged[-12:-6] = signing_timestamp_at(now + 3600).to_bytes(6, "little")
    forged[-6:] = bytes(6)

    rx = mav2.MAVLink(None)
    rx.signing.secret_key = KEY
    rx.signing.timestamp = signing_timestamp_at(now)
    with pytest.raises(mav2.MAVError):
        rx.decode(bytearray(forged))
    with pytest.raises(mav2.MAVError):  # blocked: the genuine packet is refused
        rx.decode(bytearray(genuine))

    guard = SignatureGuard(KEY, allow_ids=frozenset(), wall_clock=lambda: now)
    assert guard.check(bytes(forged)) is Verdict.BAD_SIGNATURE
    assert guard.check(genuine) is Verdict.SIGNED
