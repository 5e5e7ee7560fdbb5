"""Codec: round trips, enum values against pymavlink's, plan-id extension, MAVLink 2 signing."""

from __future__ import annotations

import hashlib
import struct

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mav2

from gcqap_mission.errors import ConfigError
from gcqap_mission.mavlink.codec import (
    Codec,
    Other,
    Signing,
    signing_timestamp_now,
    split_frames,
)
from gcqap_mission.mavlink.messages import (
    Command,
    ExtendedSysState,
    GlobalPosition,
    Heartbeat,
    ItemReached,
    StatusText,
)
from gcqap_mission.mavlink.protocol import (
    Ack,
    ClearAll,
    Count,
    ItemInt,
    RequestInt,
    RequestList,
)
from gcqap_mission.mission.items import (
    LandedState,
    MavCmd,
    MavFrame,
    MavModeFlag,
    MavResult,
    MissionItem,
    MissionResult,
    MissionType,
)

KEY = bytes(range(32))
OTHER_KEY = bytes(range(1, 33))

f32 = st.floats(width=32, allow_nan=True, allow_infinity=True)
items = st.builds(
    MissionItem,
    seq=st.integers(0, 65535),
    command=st.integers(0, 65535),
    frame=st.integers(0, 255),
    param1=f32,
    param2=f32,
    param3=f32,
    param4=f32,
    x=st.integers(-(2**31), 2**31 - 1),
    y=st.integers(-(2**31), 2**31 - 1),
    z=f32,
    mission_type=st.sampled_from([0, 1, 2]),
    current=st.integers(0, 255),
    autocontinue=st.integers(0, 255),
)


def one(codec: Codec, data: bytes):  # type: ignore[no-untyped-def]
    decoded = codec.decode(data)
    assert len(decoded) == 1, decoded
    return decoded[0]


@settings(max_examples=300, deadline=None)
@given(item=items)
def test_item_round_trip_through_bytes(item: MissionItem) -> None:
    gcs, vehicle = Codec(), Codec(system_id=1, component_id=1)
    got = one(vehicle, gcs.encode(ItemInt(item=item), target_system=1, target_component=1))
    assert got.event == ItemInt(item=item)
    assert (got.src_system, got.src_component, got.target_system) == (255, 190, 1)


@settings(max_examples=100, deadline=None)
@given(
    count=st.integers(0, 65535),
    kind=st.sampled_from([0, 1, 2]),
    opaque=st.integers(0, 2**32 - 1),
    result=st.integers(0, 15),
    seq=st.integers(0, 65535),
)
def test_events_round_trip_including_opaque_id(
    count: int, kind: int, opaque: int, result: int, seq: int
) -> None:
    a, b = Codec(system_id=1, component_id=1), Codec()
    for event in (
        Count(count=count, mission_type=kind, opaque_id=opaque),
        Ack(result=result, mission_type=kind, opaque_id=opaque),
        RequestInt(seq=seq, mission_type=kind),
        RequestList(mission_type=kind),
        ClearAll(mission_type=kind),
    ):
        assert one(b, a.encode(event, target_system=255, target_component=190)).event == event


def test_plain_pymavlink_count_has_opaque_id_zero_and_extension_is_on_the_wire() -> None:
    peer = mav2.MAVLink(None, srcSystem=1, srcComponent=1)
    frame = bytes(mav2.MAVLink_mission_count_message(255, 190, 7, 1).pack(peer))
    assert one(Codec(), frame).event == Count(count=7, mission_type=1, opaque_id=0)
    ours = Codec().encode(
        Count(count=7, mission_type=1, opaque_id=0xDEADBEEF), target_system=1, target_component=1
    )
    decoded = mav2.MAVLink(None).parse_buffer(ours)
    assert decoded[0].count == 7 and decoded[0].mission_type == 1  # a plain peer still reads it
    assert struct.pack("<I", 0xDEADBEEF) in ours


def test_enums_equal_pymavlink_constants() -> None:
    for member in MissionType:
        assert member == getattr(mav2, f"MAV_MISSION_TYPE_{member.name}")
    for member in MavFrame:
        assert member == getattr(mav2, f"MAV_FRAME_{member.name}")
    for member in MavCmd:
        assert member == getattr(mav2, f"MAV_CMD_{member.name}")
    for member in MissionResult:
        assert member == getattr(mav2, f"MAV_MISSION_{member.name}")
    assert len(MissionResult) == len(mav2.enums["MAV_MISSION_RESULT"]) - 1  # minus ENUM_END
    newer = {MavResult.CANCELLED: 6}  # in common.xml after pymavlink 2.4.x's copy of it
    for result in MavResult:
        assert result == newer.get(result, getattr(mav2, f"MAV_RESULT_{result.name}", None))
    for flag in MavModeFlag:
        assert flag == getattr(mav2, f"MAV_MODE_FLAG_{flag.name}")
    for state in LandedState:
        assert state == getattr(mav2, f"MAV_LANDED_STATE_{state.name}")


def test_heartbeat_and_sequence_numbers() -> None:
    gcs = Codec(system_id=200)
    first, second = gcs.heartbeat(), gcs.heartbeat()
    assert first[4] + 1 == second[4]  # v2 header byte 4 = packet seq
    got = one(Codec(system_id=1), first)
    assert got.event == Heartbeat(type=mav2.MAV_TYPE_GCS, autopilot=8, system_status=4)
    assert got.src_system == 200 and got.target_system is None


def test_mavlink1_frames_and_garbage_are_dropped() -> None:
    peer = mav2.MAVLink(None, srcSystem=1, srcComponent=1)
    v1 = bytes(mav2.MAVLink_mission_count_message(255, 190, 3, 1).pack(peer, force_mavlink1=True))
    codec = Codec()
    assert codec.decode(v1) == [] and codec.rejected == 1
    assert codec.decode(b"\x00\x01garbage") == []
    good = Codec(system_id=1).encode(RequestList(), target_system=255, target_component=190)
    broken = good[:-1] + bytes([good[-1] ^ 0xFF])
    assert codec.decode(broken) == []
    assert len(codec.decode(good + good)) == 2  # two frames in one datagram
    assert split_frames(good + b"\xfd") == [good]


def test_config_errors() -> None:
    with pytest.raises(ConfigError):
        Codec(system_id=0)
    with pytest.raises(ConfigError):
        Signing(key=b"short")
    with pytest.raises(ConfigError, match="--signing-key"):
        Signing.from_hex("zz" * 32)
    with pytest.raises(ConfigError, match="64 hex"):
        Signing.from_hex("ab" * 31)
    assert Signing.from_hex(KEY.hex()).key == KEY


# --- signing ---------------------------------------------------------------------------------


def pymavlink_peer(key: bytes) -> mav2.MAVLink:
    peer = mav2.MAVLink(None, srcSystem=1, srcComponent=1)
    peer.signing.secret_key = key
    peer.signing.link_id = 3
    peer.signing.timestamp = signing_timestamp_now()
    peer.signing.sign_outgoing = True
    return peer


def test_signed_outgoing_accepted_by_pymavlink_peer_with_key_rejected_with_wrong_key() -> None:
    start = signing_timestamp_now()
    gcs = Codec(signing=Signing(key=KEY, link_id=7, initial_timestamp=start))
    frame = gcs.encode(Count(count=3), target_system=1, target_component=1)
    assert frame[2] & mav2.MAVLINK_IFLAG_SIGNED and frame[-13] == 7
    # The clock moved on since ``start``: the timestamp follows it, never below the floor.
    assert start <= int.from_bytes(frame[-12:-6], "little") <= signing_timestamp_now()
    right = pymavlink_peer(KEY)
    msgs = right.parse_buffer(frame)
    assert msgs and msgs[0].get_type() == "MISSION_COUNT" and msgs[0].count == 3
    wrong = pymavlink_peer(OTHER_KEY)
    with pytest.raises(mav2.MAVError, match="Invalid signature"):
        wrong.parse_buffer(frame)


def test_signed_incoming_accepted_with_key_unsigned_wrong_and_replayed_rejected() -> None:
    gcs = Codec(signing=Signing(key=KEY))
    peer = pymavlink_peer(KEY)
    frame = bytes(mav2.MAVLink_mission_ack_message(255, 190, 0, 0).pack(peer))
    assert one(gcs, frame).signed
    assert gcs.decode(frame) == []  # replay: same timestamp
    unsigned = bytes(
        mav2.MAVLink_mission_ack_message(255, 190, 0, 0).pack(
            mav2.MAVLink(None, srcSystem=1, srcComponent=1)
        )
    )
    assert gcs.decode(unsigned) == []
    forged = bytes(mav2.MAVLink_mission_ack_message(255, 190, 0, 0).pack(pymavlink_peer(OTHER_KEY)))
    assert gcs.decode(forged) == []
    assert gcs.rejected == 3
    unsigned_ok = Codec(signing=Signing(key=KEY, allow_unsigned=frozenset({"MISSION_ACK"})))
    assert not one(unsigned_ok, unsigned).signed


def test_forged_far_future_timestamp_does_not_block_the_stream() -> None:
    gcs = Codec(signing=Signing(key=KEY))
    peer = pymavlink_peer(KEY)
    good = bytes(mav2.MAVLink_mission_ack_message(255, 190, 0, 0).pack(peer))
    # same stream (link 3, sys 1, comp 1), timestamp far ahead, signature with a wrong key
    attacker = pymavlink_peer(OTHER_KEY)
    attacker.signing.timestamp = 2**47
    forged = bytes(mav2.MAVLink_mission_ack_message(255, 190, 0, 0).pack(attacker))
    assert gcs.decode(forged) == []
    assert one(gcs, good).event == Ack(result=0)


def test_signature_is_sha256_of_key_and_frame() -> None:
    gcs = Codec(signing=Signing(key=KEY, initial_timestamp=5))
    frame = gcs.encode(RequestList(), target_system=1, target_component=1)
    assert hashlib.sha256(KEY + frame[:-6]).digest()[:6] == frame[-6:]


def test_deprecated_mission_request_decodes_as_request_int() -> None:
    peer = mav2.MAVLink(None, srcSystem=1, srcComponent=1)
    frame = bytes(mav2.MAVLink_mission_request_message(255, 190, 4, 2).pack(peer))
    assert one(Codec(), frame).event == RequestInt(seq=4, mission_type=2)


def test_other_messages_are_reported_by_name_only() -> None:
    peer = mav2.MAVLink(None, srcSystem=1, srcComponent=1)
    frame = bytes(mav2.MAVLink_system_time_message(1, 2).pack(peer))
    assert one(Codec(), frame).event == Other(name="SYSTEM_TIME")


def test_signed_outgoing_timestamp_follows_the_clock_and_stays_monotonic() -> None:
    from gcqap_mission.mavlink.codec import Signing, signing_timestamp_at
    from gcqap_mission.mavlink.messages import Heartbeat

    now = [1_800_000_000.0]
    key = bytes(range(32))
    codec = Codec(signing=Signing(key=key), wall_clock=lambda: now[0])

    def stamp(frame: bytes) -> int:
        return int.from_bytes(frame[-12:-6], "little")

    first = stamp(codec.heartbeat())
    assert first == signing_timestamp_at(now[0])
    now[0] += 7200.0  # two hours of uptime: the stamp follows, it does not count frames
    later = stamp(codec.heartbeat())
    assert later == signing_timestamp_at(now[0])
    now[0] -= 3600.0  # the clock steps back: still strictly increasing
    assert stamp(codec.heartbeat()) == later + 1
    # A peer whose clock agrees accepts the stream; a frame an hour ahead of its clock is dropped.
    peer = Codec(system_id=1, component_id=1, signing=Signing(key=key), wall_clock=lambda: now[0])
    assert isinstance(
        peer.decode(Codec(signing=Signing(key=key), wall_clock=lambda: now[0]).heartbeat())[
            0
        ].event,
        Heartbeat,
    )
    ahead = Codec(signing=Signing(key=key), wall_clock=lambda: now[0] + 3600.0).heartbeat()
    assert peer.decode(ahead) == [] and peer.rejected == 1


def test_signing_codec_drops_unsigned_frames_of_unknown_message_ids() -> None:
    """pymavlink lets "UNKNOWN_n" unsigned frames through even with a key; we must not."""
    from gcqap_mission.mavlink.codec import Signing

    payload = bytes(8)
    header = bytes([0xFD, len(payload), 0, 0, 0, 1, 1, 0x49, 0x00, 0x02])  # msg id 131145
    frame = header + payload + b"\x00\x00"  # no dialect knows the id, so no CRC check applies
    assert Codec().decode(frame)  # without signing it is an (ignored) unknown message
    signing = Codec(signing=Signing(key=KEY))
    assert signing.decode(frame) == [] and signing.rejected == 1
    allowed = Codec(signing=Signing(key=KEY, allow_unsigned=frozenset({"HEARTBEAT"})))
    hb = Codec(system_id=1, component_id=1).heartbeat()
    assert len(allowed.decode(hb)) == 1


# --- telemetry and commands ----------------------------------------------------------------


def test_telemetry_from_pymavlink_decodes_to_our_records() -> None:
    peer = mav2.MAVLink(None, srcSystem=1, srcComponent=1)
    frames = [
        mav2.MAVLink_heartbeat_message(2, 12, 0x81, 4 << 16 | 4 << 24, 4, 3),
        mav2.MAVLink_global_position_int_message(
            1500, 473977420, 85455940, 488000, 20000, -150, 230, 5, 9000
        ),
        mav2.MAVLink_mission_item_reached_message(7),
        mav2.MAVLink_statustext_message(4, "héllo, wörld".encode()),
        mav2.MAVLink_extended_sys_state_message(0, 2),
    ]
    got = [one(Codec(), bytes(m.pack(peer))).event for m in frames]
    assert got == [
        Heartbeat(
            type=2, autopilot=12, system_status=4, base_mode=0x81, custom_mode=4 << 16 | 4 << 24
        ),
        GlobalPosition(
            time_boot_ms=1500,
            lat_e7=473977420,
            lon_e7=85455940,
            alt_mm=488000,
            relative_alt_mm=20000,
            vx_cm_s=-150,
            vy_cm_s=230,
            vz_cm_s=5,
            hdg_cdeg=9000,
        ),
        ItemReached(seq=7),
        StatusText(severity=4, text="héllo, wörld"),  # UTF-8, as sent
        ExtendedSysState(vtol_state=0, landed_state=LandedState.IN_AIR),
    ]


def test_command_long_as_pymavlink_reads_it() -> None:
    gcs = Codec()
    frame = gcs.encode(
        Command(command=MavCmd.DO_SET_MODE, params=(1.0, 4.0, 4.0), confirmation=2),
        target_system=3,
        target_component=1,
    )
    (msg,) = mav2.MAVLink(None).parse_buffer(frame)
    assert msg.get_type() == "COMMAND_LONG" and msg.command == mav2.MAV_CMD_DO_SET_MODE
    params = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7)
    assert params == (1.0, 4.0, 4.0, 0.0, 0.0, 0.0, 0.0)
    assert (msg.confirmation, msg.target_system, msg.target_component) == (2, 3, 1)
    with pytest.raises(ConfigError):
        Command(command=MavCmd.DO_SET_MODE, params=(0.0,) * 8)


def test_allow_unsigned_takes_unsigned_frames_only_not_forged_ones() -> None:
    allowed = Codec(signing=Signing(key=KEY, allow_unsigned=frozenset({"MISSION_ACK"})))
    forged = bytes(mav2.MAVLink_mission_ack_message(255, 190, 0, 0).pack(pymavlink_peer(OTHER_KEY)))
    assert allowed.decode(forged) == [] and allowed.rejected == 1
    good = bytes(mav2.MAVLink_mission_ack_message(255, 190, 0, 0).pack(pymavlink_peer(KEY)))
    assert one(allowed, good).signed


def test_px4_custom_mode_convention() -> None:
    from gcqap_mission.mavlink.messages import Px4AutoMode, px4_auto_mode, px4_custom_mode

    assert px4_custom_mode(Px4AutoMode.MISSION) == 0x04040000  # main 4 << 16 | sub 4 << 24
    assert all(px4_auto_mode(px4_custom_mode(m)) is m for m in Px4AutoMode)
    assert px4_auto_mode(3 << 16) is None  # POSCTL: not AUTO
    assert px4_auto_mode(4 << 16 | 9 << 24) is None  # an AUTO sub mode we do not fly
