"""Flight limits and the mission validator (the planar geometry is :mod:`.geometry`).

A converted mission is checked against :class:`FlightLimits` on what it *says*, item by item, not on
the plan it came from, so a hand-edited or corrupted mission is caught as well.

What a valid trajectory mission looks like (what :mod:`gcqap_mission.mission.convert` writes)::

    seq 0        NAV_TAKEOFF        frame GLOBAL_RELATIVE_ALT_INT, at the launch point, z = altitude
    seq 1        DO_CHANGE_SPEED    p1 = 1 (ground speed), p2 = v (0 < v <= v_max), p3 = -1
    seq 2..n-2   NAV_WAYPOINT       frame GLOBAL_RELATIVE_ALT_INT, p1 = hold time [s]
    seq n-1      NAV_RETURN_TO_LAUNCH, or NAV_LAND (z is the ground, not checked against the corridor)

Timing model (the *slot schedule*), with slot length ``slot_s`` = Delta and commanded speed v:

* The schedule starts (t = 0, the start of slot 0) when the vehicle reaches the first waypoint;
  the transit from the launch point to it happens before the schedule and is only checked
  against v_max.
* A waypoint stands for a run of k >= 1 consecutive slots at one planned position. Slot boundaries
  are where the vehicle *leaves* a waypoint. Leaving waypoint j-1, the vehicle flies the leg of
  length d_j (horizontal) and *reaches* waypoint j (enters its acceptance radius r_j = p2, where
  autopilots start the hold time) after ``reach(d_j)`` seconds; it is *at* the point after
  ``leg(d_j)`` seconds; it leaves after the hold h_j (p1). So the run lasts ``reach(d_j) + h_j``.
  With instantaneous speed changes (``max_accel_m_s2`` None) ``leg(d) = d / v`` and
  ``reach(d) = (d - r) / v``; with acceleration a, the trapezoidal profile of :func:`leg_time_s`
  and :func:`reach_time_s`. For the first waypoint the transit is not counted (the schedule
  starts when it is reached).
* **schedule**: every run must last a whole number k >= 1 of slots,
  ``|reach(d_j) + h_j - k * Delta| <= time_tolerance_s + position_tolerance_m / v``. Then every
  departure falls on a slot boundary, and the position of each slot is held from arrival to the
  end of that slot.
* **speed**: a leg's time budget is one slot: a move between two planned positions is flown
  within the first slot of the destination's run (the slot in which the plan puts the UAV
  there), so ``leg(d_j) <= Delta`` at the commanded speed, and ``0 < v <= v_max``; together, no
  leg needs more than v_max within its time.

Distances are computed from the items' integer latitude/longitude, so a tolerance
``position_tolerance_m`` (default 5 cm: the 1e-7 degree rounding of both ends of a leg) applies to
lengths and to the fence; altitudes carry ``altitude_tolerance_m`` for float32 rounding.

**zone**: no positional item lies inside a no-fly zone (``exclusions_m``, the scenario's zones that
meet its altitude corridor) and no leg between two items, nor the straight return from the last one
to the takeoff point (RTL), meets one by more than that tolerance.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from gcqap_mission.errors import ConfigError, LimitViolation
from gcqap_mission.mission.geo import e7_to_local
from gcqap_mission.mission.geometry import (
    Point,
    distance_to_boundary,
    edge_crossings,
    fence_polygons,
    point_in_polygon,
    polygon_self_intersects,
)
from gcqap_mission.mission.items import MavCmd, MavFrame, MissionItem, MissionType
from gcqap_mission.model.scenario import GeoOrigin, Scenario

_POSITIONAL = {MavCmd.NAV_TAKEOFF, MavCmd.NAV_WAYPOINT, MavCmd.NAV_LAND}
_ALLOWED = _POSITIONAL | {MavCmd.DO_CHANGE_SPEED, MavCmd.NAV_RETURN_TO_LAUNCH}
_END = {MavCmd.NAV_RETURN_TO_LAUNCH, MavCmd.NAV_LAND}
_NON_POSITIONAL_FRAMES = {MavFrame.MISSION, MavFrame.GLOBAL_RELATIVE_ALT_INT}
GROUND_SPEED = 1  # DO_CHANGE_SPEED p1: speed type ground


@dataclass(frozen=True, slots=True, kw_only=True)
class FlightLimits:
    """What every mission item and leg must respect.

    Attributes:
        min_alt_m: Corridor floor above home (scenario ``min_alt_m``, default 50 m).
        max_alt_m: Corridor ceiling above home (scenario ``max_alt_m``, default 120 m).
        max_speed_m_s: Horizontal speed limit v_max (scenario ``v_max_m_s``, default 15 m/s).
        slot_s: Slot length Delta of the schedule (scenario ``slot_s``, default 20 s).
        fence_m: Inclusion polygon in local metres (x east, y north), vertices in order, no
            self-intersection; the scenario area ``[0, width] x [0, height]`` by default.
        exclusions_m: Exclusion polygons (no-fly zones) in local metres, each like ``fence_m``.
        max_accel_m_s2: Horizontal acceleration of the vehicle for leg times (None: reaches the
            commanded speed at once; PX4's MPC_ACC_HOR default is 3 m/s^2).
        altitude_tolerance_m: Slack on the corridor for float32 altitudes.
        position_tolerance_m: Slack on leg lengths and the fence for 1e-7 degree rounding.
        time_tolerance_s: Slack on the schedule for float32 hold times.
    """

    min_alt_m: float
    max_alt_m: float
    max_speed_m_s: float
    slot_s: float
    fence_m: tuple[Point, ...]
    exclusions_m: tuple[tuple[Point, ...], ...] = ()
    max_accel_m_s2: float | None = None
    altitude_tolerance_m: float = 1e-3
    position_tolerance_m: float = 0.05
    time_tolerance_s: float = 1e-2

    def __post_init__(self) -> None:
        if not 0.0 <= self.min_alt_m < self.max_alt_m:
            raise ConfigError(
                f"empty altitude corridor [{self.min_alt_m}, {self.max_alt_m}] m", field="min_alt_m"
            )
        if not self.max_speed_m_s > 0:
            raise ConfigError("max_speed_m_s must be positive", field="max_speed_m_s")
        if self.max_accel_m_s2 is not None and not self.max_accel_m_s2 > 0:
            raise ConfigError("max_accel_m_s2 must be positive or None", field="max_accel_m_s2")
        if not self.slot_s > 0:
            raise ConfigError("slot_s must be positive", field="slot_s")
        if len(self.fence_m) < 3:
            raise ConfigError("the fence polygon needs at least 3 vertices", field="fence_m")
        object.__setattr__(self, "fence_m", tuple((float(x), float(y)) for x, y in self.fence_m))
        if polygon_self_intersects(self.fence_m):
            raise ConfigError("the fence polygon intersects itself", field="fence_m")
        zones = tuple(tuple((float(x), float(y)) for x, y in z) for z in self.exclusions_m)
        object.__setattr__(self, "exclusions_m", zones)
        for i, zone in enumerate(zones):
            if len(zone) < 3 or polygon_self_intersects(zone):
                raise ConfigError(
                    f"exclusion polygon {i} needs at least 3 vertices and no self-intersection",
                    field="exclusions_m",
                )

    @classmethod
    def from_scenario(
        cls, scenario: Scenario, *, max_accel_m_s2: float | None = None
    ) -> FlightLimits:
        """The corridor, v_max, slot length, area fence and no-fly zones of ``scenario``.

        ``max_accel_m_s2`` None takes the scenario's (itself None under the letter's model).
        """
        return cls(
            max_accel_m_s2=scenario.max_accel_m_s2 if max_accel_m_s2 is None else max_accel_m_s2,
            min_alt_m=scenario.min_alt_m,
            max_alt_m=scenario.max_alt_m,
            max_speed_m_s=scenario.v_max_m_s,
            slot_s=scenario.slot_s,
            fence_m=scenario.area_m(),
            exclusions_m=tuple(z.vertices_m for z in scenario.local_zones()),
        )

    def contains(self, x_m: float, y_m: float) -> bool:
        """True if (x, y) lies inside the fence or within ``position_tolerance_m`` of its edge."""
        return point_in_polygon(self.fence_m, x_m, y_m) or (
            distance_to_boundary(self.fence_m, x_m, y_m) <= self.position_tolerance_m
        )

    def zone_at(self, x_m: float, y_m: float) -> int | None:
        """The index of an exclusion polygon that (x, y) lies inside of by more than
        ``position_tolerance_m``, or None when it lies in none."""
        for i, zone in enumerate(self.exclusions_m):
            if point_in_polygon(zone, x_m, y_m) and (
                distance_to_boundary(zone, x_m, y_m) > self.position_tolerance_m
            ):
                return i
        return None

    def zone_crossed(self, a: Point, b: Point) -> int | None:
        """The index of an exclusion polygon the straight leg a-b enters by more than
        ``position_tolerance_m``, or None: the leg is cut where it crosses the zone's edges and
        each piece's midpoint tested (a leg between two outside points may cross a zone)."""
        for i, zone in enumerate(self.exclusions_m):
            ts = sorted([0.0, 1.0, *edge_crossings(zone, a, b)])
            for t0, t1 in zip(ts, ts[1:], strict=False):
                s = 0.5 * (t0 + t1)
                x, y = a[0] + s * (b[0] - a[0]), a[1] + s * (b[1] - a[1])
                if point_in_polygon(zone, x, y) and (
                    distance_to_boundary(zone, x, y) > self.position_tolerance_m
                ):
                    return i
        return None


def leg_time_s(distance_m: float, *, speed_m_s: float, accel_m_s2: float | None) -> float:
    """Time [s] to fly a straight leg from rest to rest.

    Instantaneous speed changes (``accel_m_s2`` None): ``d / v``. With acceleration a, a
    trapezoidal profile: ``d / v + v / a`` when the leg is long enough to reach v
    (``d >= v^2 / a``), else the triangle ``2 sqrt(d / a)``.
    """
    if distance_m <= 0:
        return 0.0
    if accel_m_s2 is None:
        return distance_m / speed_m_s
    if distance_m >= speed_m_s**2 / accel_m_s2:
        return distance_m / speed_m_s + speed_m_s / accel_m_s2
    return 2.0 * math.sqrt(distance_m / accel_m_s2)


def reach_time_s(
    distance_m: float, *, speed_m_s: float, accel_m_s2: float | None, radius_m: float
) -> float:
    """Time [s] until a leg's end is *reached*, i.e. the vehicle is within the acceptance radius
    ``radius_m`` (where autopilots start the hold time): the leg time less the time the vehicle
    takes for its last ``radius_m`` metres (braking at a, or at v without acceleration)."""
    if distance_m <= radius_m:
        return 0.0
    total = leg_time_s(distance_m, speed_m_s=speed_m_s, accel_m_s2=accel_m_s2)
    if accel_m_s2 is None:
        return total - radius_m / speed_m_s
    # the last metres are flown braking from the peak speed (v or the triangle's peak)
    peak = min(speed_m_s, math.sqrt(distance_m * accel_m_s2))
    brake_m = peak**2 / (2 * accel_m_s2)
    if radius_m <= brake_m:
        last = math.sqrt(2 * radius_m / accel_m_s2)
    else:
        last = peak / accel_m_s2 + (radius_m - brake_m) / peak
    return total - last


@dataclass(frozen=True, slots=True)
class Violation:
    """One broken limit: the item's seq, a short reason and a readable message."""

    seq: int | None
    reason: str
    message: str

    def to_exception(self) -> LimitViolation:
        where = f"item {self.seq}: " if self.seq is not None else ""
        return LimitViolation(f"{where}{self.message}", seq=self.seq, reason=self.reason)


def check_mission(
    items: Sequence[MissionItem], *, limits: FlightLimits, origin: GeoOrigin
) -> list[Violation]:
    """Every violation of a trajectory mission (see the module docstring), in seq order.

    Reasons: ``"sequence"``, ``"mission_type"``, ``"structure"``, ``"command"``, ``"frame"``,
    ``"altitude"``, ``"fence"``, ``"zone"``, ``"speed"``, ``"schedule"``.
    """
    out: list[Violation] = []
    if not items:
        return [Violation(None, "structure", "the mission is empty")]
    for i, it in enumerate(items):
        if it.seq != i:
            out.append(
                Violation(i, "sequence", f"seq {it.seq} at position {i}: seq must run 0, 1, ...")
            )
        if it.mission_type != MissionType.MISSION:
            out.append(
                Violation(i, "mission_type", f"mission_type {it.mission_type} is not MISSION")
            )
    if out:
        return out  # positions are not trustworthy: stop here

    if items[0].command != MavCmd.NAV_TAKEOFF:
        out.append(Violation(0, "structure", "the first item must be NAV_TAKEOFF"))
    if items[-1].command not in _END:
        out.append(Violation(len(items) - 1, "structure", "the last item must be RTL or LAND"))

    xs, ys = e7_to_local(
        np.array([it.x for it in items]), np.array([it.y for it in items]), origin=origin
    )
    speed: float | None = None
    prev_xy: tuple[float, float] | None = None
    n_waypoints = 0
    tol_t, tol_d = limits.time_tolerance_s, limits.position_tolerance_m
    for i, it in enumerate(items):
        cmd = it.command
        if cmd not in _ALLOWED:
            out.append(Violation(i, "command", f"command {cmd} is not allowed in a trajectory"))
            continue
        if cmd in _END and i != len(items) - 1:
            out.append(Violation(i, "structure", "RTL/LAND must be the last item"))
        if cmd == MavCmd.NAV_TAKEOFF and i != 0:
            out.append(Violation(i, "structure", "NAV_TAKEOFF must be the first item only"))
        if cmd == MavCmd.DO_CHANGE_SPEED:
            if it.frame not in _NON_POSITIONAL_FRAMES:
                out.append(Violation(i, "frame", f"frame {it.frame} for DO_CHANGE_SPEED"))
            v = it.param2
            if it.param1 != GROUND_SPEED:
                out.append(Violation(i, "speed", f"speed type {it.param1} is not ground speed (1)"))
            if not (v > 0):
                out.append(Violation(i, "speed", f"speed {v} m/s is not a positive speed"))
                speed = None
            elif v > limits.max_speed_m_s * (1 + 1e-6):
                out.append(
                    Violation(
                        i, "speed", f"speed {v:.3f} m/s exceeds v_max {limits.max_speed_m_s} m/s"
                    )
                )
                speed = v
            else:
                speed = v
            continue
        if cmd == MavCmd.NAV_RETURN_TO_LAUNCH:
            if it.frame not in _NON_POSITIONAL_FRAMES:
                out.append(Violation(i, "frame", f"frame {it.frame} for RTL"))
            # the vehicle flies straight home (the takeoff point) from where it is
            home = (float(xs[0]), float(ys[0]))
            if prev_xy is not None and (zone := limits.zone_crossed(prev_xy, home)) is not None:
                out.append(
                    Violation(
                        i,
                        "zone",
                        f"the return to launch crosses no-fly zone {zone}: end the mission with "
                        "a landing (mission.end_action land) or move the zone",
                    )
                )
            continue
        # positional: takeoff, waypoint, land
        if it.frame != MavFrame.GLOBAL_RELATIVE_ALT_INT:
            out.append(
                Violation(
                    i, "frame", f"frame {it.frame}: positions must be GLOBAL_RELATIVE_ALT_INT (6)"
                )
            )
            continue
        x, y = float(xs[i]), float(ys[i])
        if cmd != MavCmd.NAV_LAND:
            z = it.z
            tol_z = limits.altitude_tolerance_m
            if not (limits.min_alt_m - tol_z <= z <= limits.max_alt_m + tol_z):
                out.append(
                    Violation(
                        i,
                        "altitude",
                        f"altitude {z:.2f} m outside the corridor "
                        f"[{limits.min_alt_m}, {limits.max_alt_m}] m",
                    )
                )
        if not limits.contains(x, y):
            out.append(Violation(i, "fence", f"position ({x:.2f}, {y:.2f}) m is outside the fence"))
        elif prev_xy is not None and _segment_leaves(limits, prev_xy, (x, y)):
            out.append(Violation(i, "fence", "the leg to this item crosses the fence"))
        if (zone := limits.zone_at(x, y)) is not None:
            out.append(
                Violation(i, "zone", f"position ({x:.2f}, {y:.2f}) m is inside no-fly zone {zone}")
            )
        elif prev_xy is not None and (zone := limits.zone_crossed(prev_xy, (x, y))) is not None:
            out.append(Violation(i, "zone", f"the leg to this item crosses no-fly zone {zone}"))
        d = math.hypot(x - prev_xy[0], y - prev_xy[1]) if prev_xy is not None else 0.0
        if cmd == MavCmd.NAV_WAYPOINT:
            if speed is None:
                out.append(Violation(i, "speed", "no valid DO_CHANGE_SPEED before this waypoint"))
            else:
                hold = it.param1
                accel = limits.max_accel_m_s2
                if n_waypoints == 0:
                    run = hold  # the schedule starts when the first waypoint is reached
                else:
                    arrive_s = leg_time_s(d, speed_m_s=speed, accel_m_s2=accel)
                    if arrive_s > limits.slot_s + tol_t + tol_d / speed:
                        out.append(
                            Violation(
                                i,
                                "speed",
                                f"leg of {d:.2f} m takes {arrive_s:.2f} s at {speed:.3f} m/s"
                                + (f" and {accel} m/s^2" if accel else "")
                                + f", more than one {limits.slot_s} s slot "
                                f"(v_max {limits.max_speed_m_s} m/s)",
                            )
                        )
                    run = (
                        reach_time_s(d, speed_m_s=speed, accel_m_s2=accel, radius_m=it.param2)
                        + hold
                    )
                k = round(run / limits.slot_s)
                # a leg measured tol_d longer takes tol_d / v longer
                tol_run = tol_t + tol_d / speed
                if not (hold >= -tol_t and k >= 1 and abs(run - k * limits.slot_s) <= tol_run):
                    out.append(
                        Violation(
                            i,
                            "schedule",
                            f"travel + hold = {run:.3f} s is not a whole number of "
                            f"{limits.slot_s} s slots",
                        )
                    )
            n_waypoints += 1
        prev_xy = (x, y)
    if n_waypoints == 0:
        out.append(Violation(None, "structure", "the mission has no waypoint"))
    out.sort(key=lambda v: -1 if v.seq is None else v.seq)
    return out


def validate_mission(
    items: Sequence[MissionItem], *, limits: FlightLimits, origin: GeoOrigin
) -> None:
    """Raise :class:`LimitViolation` (seq, reason) for the first violation of :func:`check_mission`."""
    violations = check_mission(items, limits=limits, origin=origin)
    if violations:
        raise violations[0].to_exception()


def fence_from_items(
    items: Sequence[MissionItem], *, origin: GeoOrigin
) -> tuple[tuple[float, float], ...]:
    """The first inclusion polygon of a FENCE plan in local metres, for :class:`FlightLimits`
    (``fence_m``) when the fence is given in latitude/longitude (e.g. read from a .plan file)."""
    polygons = fence_polygons(items, MavCmd.NAV_FENCE_POLYGON_VERTEX_INCLUSION)
    if not polygons:
        raise ConfigError("the fence plan has no inclusion polygon", field="fence")
    group = polygons[0]
    xs, ys = e7_to_local(
        np.array([g.x for g in group]), np.array([g.y for g in group]), origin=origin
    )
    return tuple((float(x), float(y)) for x, y in zip(xs, ys, strict=True))


def check_fence(
    items: Sequence[MissionItem], *, limits: FlightLimits, origin: GeoOrigin
) -> list[Violation]:
    """Violations of a FENCE plan: seq, mission_type, polygon vertex counts, vertices in the limits'
    fence (a fence wider than the limits would let a vehicle out)."""
    out = _check_plan_structure(items, MissionType.FENCE)
    if out:
        return out
    xs, ys = e7_to_local(
        np.array([it.x for it in items]), np.array([it.y for it in items]), origin=origin
    )
    i = 0
    polygon_cmds = {
        MavCmd.NAV_FENCE_POLYGON_VERTEX_INCLUSION,
        MavCmd.NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
    }
    while i < len(items):
        it = items[i]
        if it.command in polygon_cmds:
            count = int(it.param1)
            if count < 3 or it.param1 != count or i + count > len(items):
                out.append(Violation(i, "structure", f"bad polygon vertex count {it.param1}"))
                break
            group = items[i : i + count]
            if any(g.command != it.command or g.param1 != it.param1 for g in group):
                out.append(Violation(i, "structure", "polygon vertices disagree on count or kind"))
                break
            if it.command == MavCmd.NAV_FENCE_POLYGON_VERTEX_INCLUSION:
                for j in range(i, i + count):
                    if not limits.contains(float(xs[j]), float(ys[j])):
                        out.append(Violation(j, "fence", "fence vertex outside the limits' fence"))
            i += count
        elif it.command in (
            MavCmd.NAV_FENCE_CIRCLE_INCLUSION,
            MavCmd.NAV_FENCE_CIRCLE_EXCLUSION,
            MavCmd.NAV_FENCE_RETURN_POINT,
        ):
            i += 1
        else:
            out.append(Violation(i, "command", f"command {it.command} is not a fence item"))
            i += 1
    return out


def check_rally(
    items: Sequence[MissionItem], *, limits: FlightLimits, origin: GeoOrigin
) -> list[Violation]:
    """Violations of a RALLY plan: structure, command, and every point inside the fence."""
    out = _check_plan_structure(items, MissionType.RALLY)
    if out:
        return out
    xs, ys = e7_to_local(
        np.array([it.x for it in items]), np.array([it.y for it in items]), origin=origin
    )
    for i, it in enumerate(items):
        if it.command != MavCmd.NAV_RALLY_POINT:
            out.append(Violation(i, "command", f"command {it.command} is not a rally point"))
        elif not limits.contains(float(xs[i]), float(ys[i])):
            out.append(Violation(i, "fence", "rally point outside the fence"))
    return out


def _check_plan_structure(items: Iterable[MissionItem], kind: MissionType) -> list[Violation]:
    out = []
    for i, it in enumerate(items):
        if it.seq != i:
            out.append(Violation(i, "sequence", f"seq {it.seq} at position {i}"))
        if it.mission_type != kind:
            out.append(
                Violation(i, "mission_type", f"mission_type {it.mission_type} is not {kind.name}")
            )
    return out


def _segment_leaves(limits: FlightLimits, a: Point, b: Point) -> bool:
    """True if the straight leg a-b, both ends inside, leaves a (non-convex) fence.

    The leg is cut where it properly crosses fence edges; it leaves if the midpoint of a piece lies
    outside by more than the tolerance. No leg between inside points leaves a convex fence.
    """
    crossings = edge_crossings(limits.fence_m, a, b)
    if not crossings:
        return False
    ts = sorted([0.0, 1.0, *crossings])
    for t0, t1 in zip(ts, ts[1:], strict=False):
        s = 0.5 * (t0 + t1)
        if not limits.contains(a[0] + s * (b[0] - a[0]), a[1] + s * (b[1] - a[1])):
            return True
    return False


__all__ = [
    "FlightLimits",
    "Violation",
    "check_fence",
    "check_mission",
    "check_rally",
    "fence_from_items",
    "leg_time_s",
    "reach_time_s",
    "validate_mission",
]
