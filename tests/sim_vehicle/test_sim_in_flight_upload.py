"""A mission uploaded to a simulated vehicle while it flies another (sans-IO, fake clock).

The vehicle keeps flying the old mission, item for item, until the last item of the new one is in
(the mission server's second buffer); on acceptance it goes on at the item the upload flags
``current`` (PX4's rule), keeps its index when none is flagged, and a DO_SET_MISSION_CURRENT to
the item already current leaves its hold alone.
"""

from __future__ import annotations

import math
from dataclasses import replace

from pymavlink.dialects.v20 import common as mav2

from gcqap_mission.mavlink.codec import item_to_message
from gcqap_mission.mission.items import MavCmd, MavFrame, MissionItem, MissionResult
from sim_vehicle.autopilot import SimAutopilot
from sim_vehicle.config import VehicleConfig
from sim_vehicle.mission_server import Peer
from sim_vehicle.vehicle import FlightMode, LogEntry

GCS = Peer(255, 190)
CFG = VehicleConfig(
    sysid=1, speedup=1.0, max_speed_m_s=15.0, cruise_speed_m_s=15.0, first_plan_id=100
)
TICK_S = 0.1


def _at(north_m: float, east_m: float) -> tuple[int, int]:
    lat = CFG.home_lat_deg + math.degrees(north_m / 6_378_137.0)
    lon = CFG.home_lon_deg + math.degrees(
        east_m / (6_378_137.0 * math.cos(math.radians(CFG.home_lat_deg)))
    )
    return round(lat * 1e7), round(lon * 1e7)


def _mission(east_m: float, *, waypoints: int = 8, hold_s: float = 4.0) -> list[MissionItem]:
    """Takeoff, speed, then waypoints 60 m apart northwards at ``east_m``, then RTL."""
    items = [
        MissionItem(
            seq=0,
            command=MavCmd.NAV_TAKEOFF,
            frame=MavFrame.GLOBAL_RELATIVE_ALT_INT,
            param4=math.nan,
            z=30.0,
            current=1,
        ),
        MissionItem(
            seq=1,
            command=MavCmd.DO_CHANGE_SPEED,
            frame=MavFrame.MISSION,
            param1=1.0,
            param2=15.0,
            param3=-1.0,
        ),
    ]
    for j in range(waypoints):
        x, y = _at(60.0 * (j + 1), east_m)
        items.append(
            MissionItem(
                seq=len(items),
                command=MavCmd.NAV_WAYPOINT,
                frame=MavFrame.GLOBAL_RELATIVE_ALT_INT,
                param1=hold_s,
                param2=2.0,
                param4=math.nan,
                x=x,
                y=y,
                z=30.0,
            )
        )
    items.append(
        MissionItem(seq=len(items), command=MavCmd.NAV_RETURN_TO_LAUNCH, frame=MavFrame.MISSION)
    )
    return items


def _distance_m(e: LogEntry, it: MissionItem) -> float:
    dn = math.radians(e.lat_deg - it.x / 1e7) * 6_378_137.0
    de = math.radians(e.lon_deg - it.y / 1e7) * 6_378_137.0 * math.cos(math.radians(e.lat_deg))
    return math.hypot(dn, de)


def _flag(items: list[MissionItem], seq: int | None) -> list[MissionItem]:
    return [replace(it, current=int(it.seq == seq)) for it in items]


class Clock:
    def __init__(self, ap: SimAutopilot) -> None:
        self.ap = ap
        self.now_s = 0.0
        self.out: list[mav2.MAVLink_message] = []

    def tick(self, seconds: float = TICK_S) -> None:
        for _ in range(max(1, round(seconds / TICK_S))):
            self.now_s += TICK_S
            self.out += self.ap.tick(self.now_s)

    def send(self, msg: mav2.MAVLink_message) -> list[mav2.MAVLink_message]:
        got = self.ap.receive(msg, peer=GCS, now_s=self.now_s)
        self.out += got
        return got

    def take(self, kind: str) -> list[mav2.MAVLink_message]:
        found = [m for m in self.out if m.get_type() == kind]
        self.out = [m for m in self.out if m.get_type() != kind]
        return found


def _command(command: int, *params: float) -> mav2.MAVLink_message:
    p = [*params, *([0.0] * (7 - len(params)))]
    return mav2.MAVLink_command_long_message(1, 1, command, 0, *p)


def _upload(
    c: Clock, items: list[MissionItem], *, between_s: float = 0.0, during: object = None
) -> mav2.MAVLink_message:
    """Upload ``items`` item by item, the vehicle flying ``between_s`` between two items."""
    out = c.send(mav2.MAVLink_mission_count_message(1, 1, len(items), 0))
    for it in items:
        (req,) = [m for m in out if m.get_type() == "MISSION_REQUEST_INT"]
        assert req.seq == it.seq
        if between_s:
            c.tick(between_s)
            if callable(during):
                during()
        out = c.send(item_to_message(it, target_system=1, target_component=1))
    (ack,) = [m for m in out if m.get_type() == "MISSION_ACK"]
    return ack


def _flying(old: list[MissionItem], *, until_seq: int) -> Clock:
    ap = SimAutopilot(CFG, now_s=0.0, first_plan_id=100)
    c = Clock(ap)
    assert _upload(c, old).type == MissionResult.ACCEPTED
    c.send(_command(mav2.MAV_CMD_COMPONENT_ARM_DISARM, 1.0))
    c.send(_command(mav2.MAV_CMD_MISSION_START, 0.0, 0.0))
    for _ in range(20_000):
        c.tick()
        if ap.vehicle.current_seq >= until_seq:
            break
    assert ap.vehicle.current_seq == until_seq and ap.vehicle.mode is FlightMode.MISSION
    c.out.clear()
    return c


def _reached(c: Clock) -> list[int]:
    return [int(m.seq) for m in c.take("MISSION_ITEM_REACHED")]


def test_the_old_mission_is_flown_until_the_new_one_is_in_then_the_flagged_item() -> None:
    old, new = _mission(0.0), _mission(80.0)
    c = _flying(old, until_seq=5)
    v = c.ap.vehicle
    seen_during: list[tuple[int, tuple[MissionItem, ...]]] = []

    def during() -> None:
        seen_during.append((v.current_seq, v.mission))

    ack = _upload(c, _flag(new, 6), between_s=1.0, during=during)
    # while the items came (12 s of flight), the vehicle flew its old mission and only that
    assert len(seen_during) == len(new) and {m for _, m in seen_during} == {tuple(old)}
    before = [s for s, _ in seen_during]
    assert before == sorted(before) and before[0] >= 5
    reached_before = _reached(c)
    assert reached_before == sorted(reached_before)
    assert ack.type == MissionResult.ACCEPTED
    assert v.mission == tuple(_flag(new, 6)) and v.current_seq == 6
    c.tick()
    (current,) = c.take("MISSION_CURRENT")[-1:]
    assert current.seq == 6
    # DO_SET_MISSION_CURRENT to the item already current: accepted, the item goes on
    target = v._target  # noqa: SLF001 - the setpoint, to show it is not re-planned
    (cmd_ack,) = c.send(_command(mav2.MAV_CMD_DO_SET_MISSION_CURRENT, 6.0))[:1]
    assert cmd_ack.result == mav2.MAV_RESULT_ACCEPTED and v._target is target  # noqa: SLF001
    # from here on every item reached is of the new mission, from 6 up, never 0
    t_swap = v.t_s
    c.tick(60.0)
    after = _reached(c)
    assert after == list(range(6, len(new)))  # the waypoints 6.. and the final RTL
    log = [e for e in v.flight_log if e.t_s >= t_swap]
    for seq in range(6, len(new) - 1):  # each new waypoint was flown to, none of the old ones
        assert min(_distance_m(e, new[seq]) for e in log) < 2.5
        assert min(_distance_m(e, old[seq]) for e in log) > 20.0  # acceptance radius: 2 m


def test_no_flag_keeps_the_index_and_a_flag_on_item_0_restarts() -> None:
    old, new = _mission(0.0), _mission(80.0)
    c = _flying(old, until_seq=4)
    assert _upload(c, _flag(new, None)).type == MissionResult.ACCEPTED
    assert c.ap.vehicle.current_seq == 4 and c.ap.vehicle.mission[4] == new[4]
    c.tick(20.0)
    reached = _reached(c)
    assert reached and min(reached) >= 4
    # the converter's (and QGroundControl's) convention flags item 0: PX4 goes back to it
    assert _upload(c, new).type == MissionResult.ACCEPTED
    assert c.ap.vehicle.current_seq == 0
    c.tick(1.0)
    assert 0 in _reached(c)


def test_a_rejected_upload_in_flight_changes_nothing() -> None:
    old = _mission(0.0)
    c = _flying(old, until_seq=4)
    bad = _flag(_mission(80.0), 6)
    bad[3] = replace(bad[3], x=2_000_000_000)  # latitude out of range: INVALID_PARAM5_X
    out = c.send(mav2.MAVLink_mission_count_message(1, 1, len(bad), 0))
    for it in bad[:4]:
        out = c.send(item_to_message(it, target_system=1, target_component=1))
    (ack,) = [m for m in out if m.get_type() == "MISSION_ACK"]
    assert ack.type == MissionResult.INVALID_PARAM5_X
    assert c.ap.vehicle.mission == tuple(old) and c.ap.vehicle.current_seq == 4
    assert c.ap.plan_id(0) == 100


def test_mission_set_current_answers_mission_current_or_a_statustext() -> None:
    c = _flying(_mission(0.0), until_seq=3)
    (cur,) = c.send(mav2.MAVLink_mission_set_current_message(1, 1, 5))
    assert cur.get_type() == "MISSION_CURRENT" and cur.seq == 5 == c.ap.vehicle.current_seq
    (text,) = c.send(mav2.MAVLink_mission_set_current_message(1, 1, 99))
    assert text.get_type() == "STATUSTEXT" and "item 99" in str(text.text)
    assert c.ap.vehicle.current_seq == 5
