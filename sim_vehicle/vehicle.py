"""Simple multicopter kinematics and flight modes; no I/O, no clock: :meth:`SimVehicle.step` (dt_s).

Model: a point mass in a local flat-earth frame around home (north/east/up metres; WGS84 through
the equirectangular approximation, good to centimetres over a few kilometres). Horizontal and
vertical motion are controlled separately: each axis steers its velocity toward the target with a
braking profile ``v = min(v_set, sqrt(2 a d))`` and changes it by at most ``a * dt``; the
horizontal speed is clipped to ``max_speed_m_s`` after every sub-step, so it never exceeds it.

Mission items flown (PX4 semantics, home not in the mission):

- ``NAV_TAKEOFF`` (22): climb above the current position to ``z``.
- ``NAV_WAYPOINT`` (16) / ``NAV_LOITER_TIME`` (19): fly to x/y/z; reached inside ``param2`` metres
  (the configured acceptance radius when 0) horizontally and 1 m vertically; then hold ``param1``
  seconds.
- ``DO_CHANGE_SPEED`` (178): ``param1`` 0/1 horizontal, 2 climb, 3 descent; ``param2`` m/s
  (-1 no change, -2 default), capped at the configured maxima; persists until changed.
- ``NAV_LAND`` (21): fly to x/y (current position if 0) and descend; disarm on touchdown.
- ``NAV_RETURN_TO_LAUNCH`` (20): RTL (climb to ``rtl_alt_m``, return, land, disarm).
- Any other accepted command is skipped. After the last item the vehicle holds (loiter) there.

A mission accepted in flight replaces the one flown at once and whole; the vehicle goes on at the
item the upload flags ``current`` (PX4's rule; see :meth:`SimVehicle.set_mission`).

Fence: inclusion polygons (5001) and circles (5003) of the FENCE plan; outside every inclusion
region (or inside an exclusion region, 5002 / 5004) while airborne -> RTL and a STATUSTEXT. A
mission leg into an exclusion polygon (its target inside one, or the straight leg from where the
vehicle is across one) is refused before it is flown, as PX4's and ArduPilot's fence checks refuse
such a waypoint: a STATUSTEXT naming the item, and the vehicle holds where it is.
"""

from __future__ import annotations

import enum
import math
from collections import deque
from dataclasses import dataclass
from typing import NamedTuple

from gcqap_mission.mission.geometry import (
    Point,
    edge_crossings,
    fence_polygons,
    point_in_polygon,
)
from gcqap_mission.mission.items import MavCmd, MavFrame, MissionItem
from sim_vehicle.config import VehicleConfig

EARTH_RADIUS_M = 6_378_137.0  # WGS84 equatorial radius
MAX_SUBSTEP_S = 0.05  # integration step; larger dt are split
VERTICAL_ACCEPTANCE_M = 1.0
LANDED_ALT_M = 0.05
LOG_MAX_ENTRIES = 500_000

_NAV_TARGET_CMDS = frozenset({MavCmd.NAV_WAYPOINT, MavCmd.NAV_LOITER_TIME})
_AMSL_FRAMES = frozenset({MavFrame.GLOBAL, MavFrame.GLOBAL_INT})


class FlightMode(enum.Enum):
    """What the vehicle is doing; see link.py for the custom_mode each maps to."""

    HOLD = "hold"  # loiter at the current position (on the ground: idle)
    TAKEOFF = "takeoff"
    MISSION = "mission"
    RTL = "rtl"
    LAND = "land"


class MissionState(enum.IntEnum):
    """MISSION_STATE (MISSION_CURRENT.mission_state)."""

    UNKNOWN = 0
    NO_MISSION = 1
    NOT_STARTED = 2
    ACTIVE = 3
    PAUSED = 4
    COMPLETE = 5


class LogEntry(NamedTuple):
    """One flight-log sample: simulated time, position, current mission item."""

    t_s: float
    lat_deg: float
    lon_deg: float
    alt_m: float  # above home
    seq: int


class Position(NamedTuple):
    lat_deg: float
    lon_deg: float
    alt_m: float  # above home


class ItemReached(NamedTuple):
    seq: int


class StatusText(NamedTuple):
    severity: int  # MAV_SEVERITY
    text: str


VehicleEvent = ItemReached | StatusText

SEVERITY_CRITICAL = 2
SEVERITY_INFO = 6


@dataclass(slots=True)
class _Vec:
    n: float = 0.0
    e: float = 0.0
    u: float = 0.0


def _lon_lat_polygons(fence: tuple[MissionItem, ...], kind: MavCmd) -> list[list[Point]]:
    """The polygons of ``kind`` as (lon, lat) degrees, for :func:`point_in_polygon` (x = lon)."""
    return [[(v.lon_deg, v.lat_deg) for v in group] for group in fence_polygons(fence, kind)]


class SimVehicle:
    """One simulated multicopter: state, modes, mission execution, fence, flight log.

    Args:
        config: The vehicle's settings (speed and acceleration bounds, home, ...).
    """

    def __init__(self, config: VehicleConfig) -> None:
        self.config = config
        self.t_s = 0.0
        self.armed = False
        self.mode = FlightMode.HOLD
        self.mission: tuple[MissionItem, ...] = ()
        self.current_seq = 0
        self.started = False
        self.complete = False
        self._mission_owned = False  # LAND / RTL entered by a mission item
        self._pos = _Vec()
        self._vel = _Vec()
        self._target = _Vec()
        self._hold_until_s: float | None = None
        self._reached_sent = False
        self._rtl_phase = ""
        self._speed_m_s = config.cruise_speed_m_s
        self._climb_m_s = config.max_climb_m_s
        self._descent_m_s = config.max_descent_m_s
        self._cos_lat = math.cos(math.radians(config.home_lat_deg))
        self._inclusion: list[list[Point]] = []  # (lon, lat) degrees
        self._exclusion: list[list[Point]] = []
        self._circles_in: list[tuple[float, float, float]] = []  # (n, e, radius)
        self._circles_out: list[tuple[float, float, float]] = []
        self._events: list[VehicleEvent] = []
        self._log: deque[LogEntry] = deque(maxlen=LOG_MAX_ENTRIES)
        self._record()

    # ---- state -----------------------------------------------------------------------------------

    @property
    def position(self) -> Position:
        lat, lon = self._to_geo(self._pos.n, self._pos.e)
        return Position(lat, lon, self._pos.u)

    @property
    def velocity_neu_m_s(self) -> tuple[float, float, float]:
        return (self._vel.n, self._vel.e, self._vel.u)

    @property
    def ground_speed_m_s(self) -> float:
        return math.hypot(self._vel.n, self._vel.e)

    @property
    def landed(self) -> bool:
        return self._pos.u <= LANDED_ALT_M

    @property
    def speed_setpoint_m_s(self) -> float:
        return self._speed_m_s

    @property
    def mission_state(self) -> MissionState:
        if not self.mission:
            return MissionState.NO_MISSION
        if self.complete:
            return MissionState.COMPLETE
        if not self.started:
            return MissionState.NOT_STARTED
        active = self.mode is FlightMode.MISSION or self._mission_owned
        return MissionState.ACTIVE if active else MissionState.PAUSED

    @property
    def flight_log(self) -> tuple[LogEntry, ...]:
        return tuple(self._log)

    def drain_events(self) -> list[VehicleEvent]:
        """Events since the last call (items reached, status texts), oldest first."""
        events, self._events = self._events, []
        return events

    # ---- inputs ----------------------------------------------------------------------------------

    def set_mission(self, items: tuple[MissionItem, ...]) -> None:
        """A new mission was accepted (whole: the mission server swaps plans only once the last
        item is in). Its current item follows PX4's rule: the item flagged ``current`` in the
        upload; with none flagged, a mission under way keeps its index (clamped to the new
        mission) and any other starts at item 0. In MISSION mode the vehicle flies on from that
        item of the new mission at once (nothing more of the old one); paused, it resumes there.

        A ground station that swaps plans in flight therefore flags the item to continue at;
        an upload flagging item 0 (QGroundControl's convention, and the converter's) sends a
        vehicle under way back to its first item, as it would a PX4.
        """
        under_way = self.started and not self.complete
        flagged = next((i for i, it in enumerate(items) if it.current), None)
        self.mission = items
        if flagged is not None:
            self.current_seq = flagged
        elif under_way and items:
            self.current_seq = min(self.current_seq, len(items) - 1)
        else:
            self.current_seq = 0
        self.complete = False
        self.started = bool(items) and (self.mode is FlightMode.MISSION or under_way)
        if self.mode is FlightMode.MISSION:
            if items:
                self._begin_item()
            else:
                self._set_hold()

    def set_fence(self, items: tuple[MissionItem, ...]) -> None:
        """A new FENCE plan was accepted."""
        self._inclusion = _lon_lat_polygons(items, MavCmd.NAV_FENCE_POLYGON_VERTEX_INCLUSION)
        self._exclusion = _lon_lat_polygons(items, MavCmd.NAV_FENCE_POLYGON_VERTEX_EXCLUSION)
        circles = [(it, *self._to_local(it.lat_deg, it.lon_deg)) for it in items]
        self._circles_in = [
            (n, e, it.param1)
            for it, n, e in circles
            if it.command == MavCmd.NAV_FENCE_CIRCLE_INCLUSION
        ]
        self._circles_out = [
            (n, e, it.param1)
            for it, n, e in circles
            if it.command == MavCmd.NAV_FENCE_CIRCLE_EXCLUSION
        ]

    def arm(self) -> bool:
        if self.armed:
            return True
        if not self.landed:
            return False
        self.armed = True
        if self.mode is FlightMode.MISSION and self.mission:
            self._begin_item()
        return True

    def disarm(self, *, force: bool = False) -> bool:
        if not self.armed:
            return True
        if not (self.landed or force):
            return False
        self.armed = False
        self._vel = _Vec()
        return True

    def takeoff(self, alt_m: float | None = None) -> bool:
        if not self.armed:
            return False
        alt = (
            self.config.takeoff_alt_m
            if alt_m is None or not math.isfinite(alt_m) or alt_m <= 0
            else alt_m
        )
        self.mode = FlightMode.TAKEOFF
        self._target = _Vec(self._pos.n, self._pos.e, alt)
        return True

    def start_mission(self, first_seq: int | None = None) -> bool:
        if not self.mission:
            return False
        if first_seq is not None:
            if not 0 <= first_seq < len(self.mission):
                return False
            self.current_seq = first_seq
        if self.complete:
            self.current_seq = 0 if first_seq is None else first_seq
            self.complete = False
        self.mode = FlightMode.MISSION
        self._mission_owned = False
        self.started = True
        self._begin_item()
        return True

    def set_mode(self, mode: FlightMode) -> bool:
        self._mission_owned = False
        if mode is FlightMode.MISSION:
            return self.start_mission()
        if mode is FlightMode.TAKEOFF:
            return self.takeoff()
        if mode is FlightMode.HOLD:
            self._set_hold()
        elif mode is FlightMode.RTL:
            self._start_rtl()
        elif mode is FlightMode.LAND:
            self.mode = FlightMode.LAND
            self._target = _Vec(self._pos.n, self._pos.e, 0.0)
        return True

    def set_current(self, seq: int) -> bool:
        """MISSION_SET_CURRENT / DO_SET_MISSION_CURRENT: fly on to item ``seq`` (on the shortest
        path). The item already current of a mission under way is left alone, its hold going on
        (as PX4 ignores a set to the current index)."""
        if not 0 <= seq < len(self.mission):
            return False
        if seq == self.current_seq and self.started and not self.complete:
            return True
        self.current_seq = seq
        self.complete = False
        if self.mode is FlightMode.MISSION:
            self._begin_item()
        return True

    # ---- simulation ------------------------------------------------------------------------------

    def step(self, dt_s: float) -> None:
        """Advance the simulation by ``dt_s`` simulated seconds (split into small sub-steps).

        The flight log gets one entry per call while armed (a parked vehicle logs nothing, so an
        idle fleet does not grow its logs).
        """
        if not self.armed:
            self.t_s += dt_s
            return
        remaining = dt_s
        while remaining > 1e-12:
            h = min(MAX_SUBSTEP_S, remaining)
            self._substep(h)
            remaining -= h
        self._record()

    def _substep(self, h: float) -> None:
        self.t_s += h
        if not self.armed:
            return
        cfg = self.config
        if self.mode is FlightMode.MISSION:
            self._advance_mission()
        # Horizontal: only once off the ground when there is somewhere to climb to.
        climbing_off = self._pos.u < 1.0 and self._target.u > self._pos.u + 0.5
        dn, de = self._target.n - self._pos.n, self._target.e - self._pos.e
        dist = math.hypot(dn, de)
        if climbing_off or dist < 1e-9:
            want_n = want_e = 0.0
        else:
            v = min(self._speed_m_s, math.sqrt(2.0 * cfg.max_accel_m_s2 * dist))
            want_n, want_e = v * dn / dist, v * de / dist
        dvn, dve = want_n - self._vel.n, want_e - self._vel.e
        dv = math.hypot(dvn, dve)
        max_dv = cfg.max_accel_m_s2 * h
        if dv > max_dv:
            dvn, dve = dvn * max_dv / dv, dve * max_dv / dv
        self._vel.n += dvn
        self._vel.e += dve
        speed = math.hypot(self._vel.n, self._vel.e)
        if speed > cfg.max_speed_m_s:
            self._vel.n *= cfg.max_speed_m_s / speed
            self._vel.e *= cfg.max_speed_m_s / speed
        # Vertical.
        du = self._target.u - self._pos.u
        limit = self._climb_m_s if du > 0 else self._descent_m_s
        want_u = math.copysign(min(limit, math.sqrt(2.0 * cfg.max_vert_accel_m_s2 * abs(du))), du)
        dvu = want_u - self._vel.u
        max_dvu = cfg.max_vert_accel_m_s2 * h
        self._vel.u += max(-max_dvu, min(max_dvu, dvu))
        self._pos.n += self._vel.n * h
        self._pos.e += self._vel.e * h
        self._pos.u += self._vel.u * h
        if self._pos.u <= 0.0:
            self._pos.u = 0.0
            self._vel.u = max(0.0, self._vel.u)
        self._after_move()

    def _after_move(self) -> None:
        if self.mode is FlightMode.TAKEOFF:
            if abs(self._target.u - self._pos.u) < VERTICAL_ACCEPTANCE_M * 0.5:
                self._set_hold()
        elif self.mode is FlightMode.LAND:
            if self._horizontal_error() < 1.0 and self.landed:
                self._touchdown()
            elif self._horizontal_error() < 1.0:
                self._target.u = 0.0
        elif self.mode is FlightMode.RTL:
            self._advance_rtl()
        if self.mode not in (FlightMode.RTL, FlightMode.LAND) and not self.landed:
            self._check_fence()

    def _touchdown(self) -> None:
        self._vel = _Vec()
        self._pos.u = 0.0
        self.disarm()
        if self._mission_owned and not self.complete:
            if self._is_current(MavCmd.NAV_LAND):
                self._events.append(ItemReached(self.current_seq))
            self._finish_mission()
        self._mission_owned = False
        self._set_hold()

    # ---- mission ---------------------------------------------------------------------------------

    def _is_current(self, command: int) -> bool:
        return (
            0 <= self.current_seq < len(self.mission)
            and self.mission[self.current_seq].command == command
        )

    def _begin_item(self) -> None:
        """Set up the current item; skips and applies non-navigation items at once."""
        self._hold_until_s = None
        self._reached_sent = False
        for _ in range(len(self.mission) + 1):
            if self.current_seq >= len(self.mission):
                self._finish_mission()
                return
            it = self.mission[self.current_seq]
            if it.command == MavCmd.NAV_TAKEOFF:
                self._target = _Vec(self._pos.n, self._pos.e, self._alt_of(it))
                return
            if it.command in _NAV_TARGET_CMDS:
                if self._leg_into_exclusion(it.lon_deg, it.lat_deg):
                    self._events.append(
                        StatusText(
                            SEVERITY_CRITICAL,
                            f"Geofence violation: item {self.current_seq} lies in or behind an "
                            "exclusion fence, holding",
                        )
                    )
                    self._mission_owned = False
                    self._set_hold()
                    return
                n, e = self._to_local(it.lat_deg, it.lon_deg)
                self._target = _Vec(n, e, self._alt_of(it))
                return
            if it.command == MavCmd.NAV_LAND:
                n, e = (
                    (self._pos.n, self._pos.e)
                    if it.x == 0 and it.y == 0
                    else self._to_local(it.lat_deg, it.lon_deg)
                )
                self._target = _Vec(n, e, self._pos.u)
                self.mode = FlightMode.LAND
                self._mission_owned = True
                return
            if it.command == MavCmd.NAV_RETURN_TO_LAUNCH:
                self._events.append(ItemReached(self.current_seq))
                self._start_rtl()
                self._mission_owned = True
                return
            if it.command == MavCmd.DO_CHANGE_SPEED:
                self.change_speed(it)
            self._events.append(ItemReached(self.current_seq))
            self.current_seq += 1

    def _advance_mission(self) -> None:
        if self.complete or self.current_seq >= len(self.mission):
            return
        it = self.mission[self.current_seq]
        reached = False
        if it.command == MavCmd.NAV_TAKEOFF:
            reached = abs(self._target.u - self._pos.u) < VERTICAL_ACCEPTANCE_M * 0.5
        elif it.command in _NAV_TARGET_CMDS:
            radius = it.param2 if it.param2 > 0 else self.config.acceptance_radius_m
            reached = (
                self._horizontal_error() <= radius
                and abs(self._target.u - self._pos.u) <= VERTICAL_ACCEPTANCE_M
            )
        if not reached:
            return
        if not self._reached_sent:
            self._reached_sent = True
            self._events.append(ItemReached(self.current_seq))
            hold = it.param1 if it.command in _NAV_TARGET_CMDS and it.param1 > 0 else 0.0
            self._hold_until_s = self.t_s + hold
        if self._hold_until_s is not None and self.t_s + 1e-9 >= self._hold_until_s:
            self.current_seq += 1
            self._begin_item()

    def _finish_mission(self) -> None:
        self.complete = True
        self.current_seq = max(0, len(self.mission) - 1)
        if self.mode is FlightMode.MISSION:
            self._set_hold()

    def change_speed(self, it: MissionItem) -> None:
        """Apply a DO_CHANGE_SPEED item (or command with the same params)."""
        kind, speed = int(it.param1), it.param2
        if speed == -1 or not math.isfinite(speed):
            return
        cfg = self.config
        if kind in (0, 1):
            self._speed_m_s = cfg.cruise_speed_m_s if speed <= 0 else min(speed, cfg.max_speed_m_s)
        elif kind == 2:
            self._climb_m_s = cfg.max_climb_m_s if speed <= 0 else min(speed, cfg.max_climb_m_s)
        elif kind == 3:
            self._descent_m_s = (
                cfg.max_descent_m_s if speed <= 0 else min(speed, cfg.max_descent_m_s)
            )

    # ---- RTL, hold, fence -------------------------------------------------------------------------

    def _set_hold(self) -> None:
        self.mode = FlightMode.HOLD
        self._target = _Vec(self._pos.n, self._pos.e, self._pos.u)

    def _start_rtl(self) -> None:
        self.mode = FlightMode.RTL
        self._rtl_phase = "climb"
        self._target = _Vec(self._pos.n, self._pos.e, max(self._pos.u, self.config.rtl_alt_m))
        if self.landed:
            self._rtl_phase = "land"
            self._target = _Vec(self._pos.n, self._pos.e, 0.0)

    def _advance_rtl(self) -> None:
        if self._rtl_phase == "climb" and abs(self._target.u - self._pos.u) < VERTICAL_ACCEPTANCE_M:
            self._rtl_phase = "return"
            self._target = _Vec(0.0, 0.0, self._target.u)
        elif self._rtl_phase == "return" and self._horizontal_error() < 1.0:
            self._rtl_phase = "land"
            self._target = _Vec(0.0, 0.0, 0.0)
        elif self._rtl_phase == "land" and self.landed:
            self._touchdown()

    def _leg_into_exclusion(self, lon_deg: float, lat_deg: float) -> bool:
        """True if the straight leg from here to (lon, lat) ends in or crosses an exclusion
        polygon: each piece between the leg's crossings of a polygon's edges is tested at its
        midpoint (both ends outside may still cross one)."""
        if not self._exclusion:
            return False
        lat0, lon0 = self._to_geo(self._pos.n, self._pos.e)
        a, b = (lon0, lat0), (lon_deg, lat_deg)
        for poly in self._exclusion:
            ts = sorted([0.0, 1.0, *edge_crossings(poly, a, b)])
            for t0, t1 in zip(ts, ts[1:], strict=False):
                s = 0.5 * (t0 + t1)
                if point_in_polygon(poly, a[0] + s * (b[0] - a[0]), a[1] + s * (b[1] - a[1])):
                    return True
            if point_in_polygon(poly, *b):
                return True
        return False

    def _check_fence(self) -> None:
        regions = self._inclusion or self._circles_in
        if not (regions or self._exclusion or self._circles_out):
            return
        lat, lon = self._to_geo(self._pos.n, self._pos.e)
        n, e = self._pos.n, self._pos.e
        inside_incl = any(point_in_polygon(p, lon, lat) for p in self._inclusion) or any(
            math.hypot(n - cn, e - ce) <= r for cn, ce, r in self._circles_in
        )
        inside_excl = any(point_in_polygon(p, lon, lat) for p in self._exclusion) or any(
            math.hypot(n - cn, e - ce) <= r for cn, ce, r in self._circles_out
        )
        if (regions and not inside_incl) or inside_excl:
            self._events.append(
                StatusText(SEVERITY_CRITICAL, "Geofence breached, returning to launch")
            )
            self._mission_owned = False
            self._start_rtl()

    # ---- geometry --------------------------------------------------------------------------------

    def _alt_of(self, it: MissionItem) -> float:
        return it.z - self.config.home_alt_m if it.frame in _AMSL_FRAMES else it.z

    def _horizontal_error(self) -> float:
        return math.hypot(self._target.n - self._pos.n, self._target.e - self._pos.e)

    def _to_local(self, lat_deg: float, lon_deg: float) -> tuple[float, float]:
        n = math.radians(lat_deg - self.config.home_lat_deg) * EARTH_RADIUS_M
        e = math.radians(lon_deg - self.config.home_lon_deg) * EARTH_RADIUS_M * self._cos_lat
        return n, e

    def _to_geo(self, n: float, e: float) -> tuple[float, float]:
        lat = self.config.home_lat_deg + math.degrees(n / EARTH_RADIUS_M)
        lon = self.config.home_lon_deg + math.degrees(e / (EARTH_RADIUS_M * self._cos_lat))
        return lat, lon

    def _record(self) -> None:
        lat, lon = self._to_geo(self._pos.n, self._pos.e)
        self._log.append(LogEntry(self.t_s, lat, lon, self._pos.u, self.current_seq))


__all__ = [
    "FlightMode",
    "ItemReached",
    "LogEntry",
    "MissionState",
    "Position",
    "SimVehicle",
    "StatusText",
    "VehicleEvent",
]
