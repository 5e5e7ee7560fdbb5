"""Signing over time and across restarts: the vehicle's outgoing timestamp follows the clock (so a
pymavlink peer accepts a vehicle that has been up for long), a signed command captured before a
restart is a replay afterwards, and a far-future timestamp locks nobody out."""

from __future__ import annotations

import hashlib
import time
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mav2

from gcqap_mission.mavlink.client import ClientOptions, MissionClient
from gcqap_mission.mavlink.codec import Signing
from gcqap_mission.mavlink.signing import (
    FUTURE_SLACK_TICKS,
    SignatureGuard,
    Verdict,
    signing_timestamp_at,
)
from gcqap_mission.mission.items import MissionItem, MissionType
from sim_vehicle import RawGcs, SimFleet, VehicleConfig, wait_until

pytestmark = [pytest.mark.integration, pytest.mark.timeout(60)]

KEY = hashlib.sha256(b"gcqap restart key").digest()
HEARTBEAT = frozenset({mav2.MAVLINK_MSG_ID_HEARTBEAT})


def _mission(n: int) -> tuple[MissionItem, ...]:
    return tuple(
        MissionItem(seq=i, command=16, x=473977420 + 100 * i, y=85455940, z=20.0) for i in range(n)
    )


class _Clock:
    """Unix time shifted by an offset the test moves."""

    def __init__(self, offset_s: float) -> None:
        self.offset_s = offset_s

    def __call__(self) -> float:
        return time.time() + self.offset_s


async def test_vehicle_up_for_ten_minutes_is_heard_by_a_signed_client() -> None:
    # The vehicle "boots" 10 minutes ago (its first signing timestamp is that old), then its clock
    # reaches the present: a timestamp that only counted frames would be 10 minutes stale, which
    # pymavlink's new-stream rule (at most 1 minute behind) rejects: "vehicle silent".
    clock = _Clock(-600.0)
    config = VehicleConfig(signing_key=KEY)
    async with SimFleet([config], wall_clock=clock) as fleet:
        clock.offset_s = 0.0
        v = fleet.vehicles[0]
        options = ClientOptions(signing=Signing(key=KEY, link_id=3), deadline_s=10.0)
        async with await MissionClient.connect(v.pymavlink_url, options=options) as client:
            await client.wait_heartbeat(5.0)
            result = await client.upload(_mission(5))
        assert result.accepted, result.error
        assert v.plan(MissionType.MISSION) == _mission(5)


def test_replayed_clear_all_after_a_restart_is_rejected(tmp_path: Path) -> None:
    state = tmp_path / "vehicle-1.json"
    config = VehicleConfig(signing_key=KEY, state_path=state)
    clear = mav2.MAVLink_mission_clear_all_message(1, 1, MissionType.MISSION)
    with SimFleet([config]).running() as fleet:
        v = fleet.vehicles[0]
        with RawGcs(v.port, signing_key=KEY, link_id=7) as gcs:
            gcs.heartbeat()
            captured = gcs.send(clear)  # accepted: the vehicle holds nothing yet
            gcs.expect("MISSION_ACK")
            gcs.send(mav2.MAVLink_mission_count_message(1, 1, 3, MissionType.MISSION))
            for _ in range(3):
                req = gcs.expect("MISSION_REQUEST_INT")
                gcs.send(
                    mav2.MAVLink_mission_item_int_message(
                        1, 1, req.seq, 6, 16, 0, 1, 0, 0, 0, 0, 473977420, 85455940, 20.0, 0
                    )
                )
            ack = gcs.expect("MISSION_ACK")
            assert ack.type == mav2.MAV_MISSION_ACCEPTED
        held, plan_id = v.plan(MissionType.MISSION), v.plan_id(MissionType.MISSION)
        assert len(held) == 3
        # Kill-like: the state on disk right now is what a killed vehicle would come back with.
        snapshot = state.read_bytes()
    state.write_bytes(snapshot)
    with SimFleet([config]).running() as fleet:
        v = fleet.vehicles[0]
        assert v.plan(MissionType.MISSION) == held and v.plan_id(MissionType.MISSION) == plan_id
        with RawGcs(v.port) as attacker:
            attacker.send_raw(captured)
            wait_until(lambda: v.signing_counts.get("replay", 0) >= 1, timeout_s=5)
        assert v.plan(MissionType.MISSION) == held
        # The legitimate station (same stream, fresh timestamp) is still obeyed.
        with RawGcs(v.port, signing_key=KEY, link_id=7) as gcs:
            gcs.send(clear)
            assert gcs.expect("MISSION_ACK").type == mav2.MAV_MISSION_ACCEPTED
        assert v.plan(MissionType.MISSION) == ()


def test_without_a_state_file_the_replay_would_clear_the_restarted_vehicle() -> None:
    # The failure the state file prevents: a fresh guard has no memory of the stream.
    with RawGcs(1, signing_key=KEY, link_id=7) as gcs:
        frame = bytes(mav2.MAVLink_mission_clear_all_message(1, 1, 0).pack(gcs.mav))
    before = SignatureGuard(KEY, allow_ids=HEARTBEAT)
    assert before.check(frame) is Verdict.SIGNED
    assert SignatureGuard(KEY, allow_ids=HEARTBEAT).check(frame) is Verdict.SIGNED  # no memory
    restored = SignatureGuard(KEY, allow_ids=HEARTBEAT)
    restored.restore_streams(before.export_streams())
    assert restored.check(frame) is Verdict.REPLAY


def _signed(key: bytes, timestamp: int, link_id: int = 2) -> bytes:
    mav = mav2.MAVLink(None, srcSystem=255, srcComponent=190)
    mav.signing.secret_key = key
    mav.signing.sign_outgoing = True
    mav.signing.link_id = link_id
    mav.signing.timestamp = timestamp
    return bytes(mav2.MAVLink_mission_clear_all_message(1, 1, 0).pack(mav))


def test_far_future_timestamps_lock_nobody_out() -> None:
    now_s = 1_800_000_000.0
    guard = SignatureGuard(KEY, allow_ids=HEARTBEAT, wall_clock=lambda: now_s)
    now = signing_timestamp_at(now_s)
    far = now + 3600 * 100_000
    # Forged (wrong key) and right-keyed frames a year / an hour ahead change nothing...
    assert guard.check(_signed(hashlib.sha256(b"x").digest(), far + 10**12)) is (
        Verdict.BAD_SIGNATURE
    )
    assert guard.check(_signed(KEY, far)) is Verdict.FUTURE
    assert guard.export_streams() == {}
    # ...so the legitimate peer, on the same stream and at the right time, is accepted,
    assert guard.check(_signed(KEY, now)) is Verdict.SIGNED
    # and a new stream a few seconds old is not "stale".
    assert guard.check(_signed(KEY, now - 500_000, link_id=9)) is Verdict.SIGNED
    # Within the slack a leading clock is tolerated.
    assert guard.check(_signed(KEY, now + FUTURE_SLACK_TICKS - 1, link_id=4)) is Verdict.SIGNED


def test_outgoing_timestamp_follows_the_clock_and_never_goes_back(tmp_path: Path) -> None:
    clock = _Clock(0.0)
    with SimFleet([VehicleConfig(signing_key=KEY)], wall_clock=clock).running() as fleet:
        v = fleet.vehicles[0]
        with RawGcs(v.port, signing_key=KEY) as gcs:

            def stamp() -> int:
                gcs.heartbeat()
                msg = gcs.expect("HEARTBEAT", where=lambda m: m.get_srcSystem() == 1)
                return int.from_bytes(bytes(msg.get_msgbuf())[-12:-6], "little")

            first = stamp()
            assert abs(first - signing_timestamp_at(time.time())) < 5 * 100_000
            clock.offset_s = 3600.0  # an hour later
            later = stamp()
            assert later >= signing_timestamp_at(time.time() + 3600.0) - 5 * 100_000
            clock.offset_s = -3600.0  # the clock steps back: the timestamp does not
            assert stamp() > later
