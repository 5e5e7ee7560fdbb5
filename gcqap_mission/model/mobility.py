"""Ground-user mobility (docs/MODEL.md section 7, an addition to the letter): where every user is at
every slot.

The letter's users do not move. :class:`MobilityParams` (``Scenario.mobility``; None = static users,
the letter's model) makes them move by one of two models:

- ``"random_waypoint"`` (eq. (M17)): each user walks from its position in the layout in a straight
  line at ``speed_m_s`` to a destination drawn uniformly in the area, pauses ``pause_s`` there,
  draws the next destination, and so on. Each user has its own random stream (children of the
  motion seed), so a user's path never depends on the other users or on how far ahead it is asked
  for: positions up to time t are the same whatever the horizon.
- ``"tracks"``: given paths, per user either knots ``(t_s, x_m, y_m)`` (piecewise linear between
  knots, held before the first and after the last) or a position per slot (held after the last).

The scenario's slot s is slot ``start_slot + s`` of the motion, at time ``(start_slot + s) *
Delta_t``: a re-plan's scenario continues its parent's users (``gcqap_mission.replan``).

Everything here takes plain arrays and passes randomness in; :class:`~gcqap_mission.model.scenario.
Scenario` holds the parameters and gives ``user_positions``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Literal, Self

import numpy as np
from pydantic import Field, model_validator

from gcqap_mission._typing import FloatArray
from gcqap_mission.model.params import Frozen

# The motion's streams are children of SeedSequence(seed, spawn_key=(_SPAWN_KEY,)), apart from the
# user layout's own stream (default_rng(users.seed)) although both start from the users' seed.
_SPAWN_KEY = 0x6D6F62  # "mob"

Knot = tuple[float, float, float]


class MobilityParams(Frozen):
    """How ground users move (docs/MODEL.md section 7). Absent (None) in a scenario: static users."""

    model: Literal["random_waypoint", "tracks"] = Field(
        "random_waypoint",
        description='"random_waypoint": walk to uniform destinations at speed_m_s (eq. (M17)); '
        '"tracks": the given tracks or slot_positions_m',
    )
    speed_m_s: float = Field(1.5, gt=0, le=100, description="random_waypoint: walking speed v_u")
    pause_s: float = Field(0.0, ge=0, description="random_waypoint: pause at each destination")
    seed: int | None = Field(
        None,
        ge=0,
        description="random_waypoint: seed of the motion; None = users.seed (0 for listed users)",
    )
    tracks: tuple[tuple[Knot, ...], ...] | None = Field(
        None,
        description="tracks: per user its knots (t_s, x_m, y_m), t_s ascending from the motion's "
        "time 0; linear in between, held before the first knot and after the last",
    )
    slot_positions_m: tuple[tuple[tuple[float, float], ...], ...] | None = Field(
        None,
        description="tracks: per user its (x_m, y_m) at slots 0, 1, 2, ... of the motion; held "
        "after the last",
    )
    start_slot: int = Field(
        0,
        ge=0,
        description="the scenario's slot 0 is this slot of the motion (a re-plan's scenario "
        "continues its parent's users)",
    )

    @model_validator(mode="after")
    def _check(self) -> Self:
        given = (self.tracks is not None) + (self.slot_positions_m is not None)
        if self.model == "random_waypoint":
            if given:
                raise ValueError('tracks and slot_positions_m belong to model "tracks"')
            return self
        if given != 1:
            raise ValueError('model "tracks" needs exactly one of tracks or slot_positions_m')
        if self.tracks is not None:
            for i, knots in enumerate(self.tracks):
                if not knots:
                    raise ValueError(f"tracks[{i}]: at least one knot (t_s, x_m, y_m)")
                times = [k[0] for k in knots]
                if any(b <= a for a, b in zip(times[:-1], times[1:], strict=True)):
                    raise ValueError(f"tracks[{i}]: knot times must be strictly ascending")
        else:
            for i, rows in enumerate(self.slot_positions_m or ()):
                if not rows:
                    raise ValueError(f"slot_positions_m[{i}]: at least one position")
        return self

    def given_paths(self) -> tuple[tuple[tuple[float, float], ...], ...]:
        """Every (x_m, y_m) of the given tracks, per user (for the scenario's area check)."""
        if self.tracks is not None:
            return tuple(tuple((k[1], k[2]) for k in knots) for knots in self.tracks)
        return self.slot_positions_m or ()


@dataclass(frozen=True, slots=True)
class UserKnots:
    """Piecewise-linear paths: user k is at ``xy_m[k][j]`` at time ``t_s[k][j]`` (ascending),
    linearly in between, held before the first and after the last knot."""

    t_s: tuple[FloatArray, ...]  # per user (L_k,)
    xy_m: tuple[FloatArray, ...]  # per user (L_k, 2)

    def at(self, times_s: FloatArray) -> FloatArray:
        """Positions at ``times_s`` (T,): (T, K, 2) [m]."""
        times = np.asarray(times_s, dtype=np.float64)
        out = np.empty((times.shape[0], len(self.t_s), 2))
        for k, (t, xy) in enumerate(zip(self.t_s, self.xy_m, strict=True)):
            out[:, k, 0] = np.interp(times, t, xy[:, 0])
            out[:, k, 1] = np.interp(times, t, xy[:, 1])
        return out


def random_waypoint_knots(
    start_xy_m: FloatArray,
    *,
    width_m: float,
    height_m: float,
    speed_m_s: float,
    pause_s: float,
    until_s: float,
    rngs: Sequence[np.random.Generator],
    area_m: Sequence[tuple[float, float]] | None = None,
) -> UserKnots:
    """Random-waypoint paths (eq. (M17)) from ``start_xy_m`` (K, 2), covering [0, ``until_s``].

    User k draws its destinations ``rngs[k].uniform((0, 0), (width_m, height_m))`` one at a time,
    walks to each at ``speed_m_s`` and pauses ``pause_s`` (the walk starts at once, at time 0).
    A user's knots depend only on its own generator: a longer ``until_s`` extends them. With
    ``area_m`` (a real place's boundary, docs/MODEL.md (M24)), a destination whose straight walk
    would leave the area is drawn again, so every position stays in it.
    """
    walk_ok = _walks_inside(area_m)
    start = np.asarray(start_xy_m, dtype=np.float64)
    if len(rngs) != start.shape[0]:
        raise ValueError(f"{len(rngs)} generators for {start.shape[0]} users")
    times: list[FloatArray] = []
    points: list[FloatArray] = []
    for k, g in enumerate(rngs):
        p = start[k]
        t = 0.0
        kt, kxy = [0.0], [p]
        while t < until_s:
            dest = g.uniform((0.0, 0.0), (width_m, height_m))
            leg_s = float(np.hypot(*(dest - p))) / speed_m_s
            if leg_s <= 0.0:  # a destination where the user stands: draw again
                continue
            if walk_ok is not None and not walk_ok(p, dest):
                continue
            t += leg_s
            kt.append(t)
            kxy.append(dest)
            if pause_s > 0.0:
                t += pause_s
                kt.append(t)
                kxy.append(dest)
            p = dest
        times.append(np.array(kt))
        points.append(np.array(kxy).reshape(-1, 2))
    return UserKnots(tuple(times), tuple(points))


def _walks_inside(
    area_m: Sequence[tuple[float, float]] | None,
) -> Callable[[FloatArray, FloatArray], bool] | None:
    """A test that the straight walk a-b stays in the area (1 mm of slack), or None for none."""
    if area_m is None:
        return None
    from shapely.geometry import LineString, Polygon
    from shapely.prepared import prep

    area = prep(Polygon(area_m).buffer(1e-3))

    def ok(a: FloatArray, b: FloatArray) -> bool:
        return bool(area.contains(LineString([tuple(a), tuple(b)])))

    return ok


def motion_generators(seed: int, num_users: int) -> list[np.random.Generator]:
    """One generator per user for the random-waypoint motion of seed ``seed``."""
    root = np.random.SeedSequence(seed, spawn_key=(_SPAWN_KEY,))
    return [np.random.Generator(np.random.PCG64(child)) for child in root.spawn(num_users)]


def given_knots(params: MobilityParams, *, slot_s: float) -> UserKnots:
    """The knots of ``model="tracks"``: the given knots, or one per given slot position."""
    if params.tracks is not None:
        return UserKnots(
            tuple(np.array([k[0] for k in knots]) for knots in params.tracks),
            tuple(
                np.array([(k[1], k[2]) for k in knots]).reshape(-1, 2) for knots in params.tracks
            ),
        )
    rows = params.slot_positions_m or ()
    return UserKnots(
        tuple(np.arange(len(r), dtype=np.float64) * slot_s for r in rows),
        tuple(np.array(r, dtype=np.float64).reshape(-1, 2) for r in rows),
    )


def user_knots(
    params: MobilityParams,
    layout_xy_m: FloatArray,
    *,
    seed: int,
    width_m: float,
    height_m: float,
    slot_s: float,
    until_s: float,
    area_m: Sequence[tuple[float, float]] | None = None,
) -> UserKnots:
    """The users' paths under ``params`` covering the motion's times [0, ``until_s``]; random
    walks stay in ``area_m`` when given."""
    if params.model == "tracks":
        return given_knots(params, slot_s=slot_s)
    return random_waypoint_knots(
        layout_xy_m,
        width_m=width_m,
        height_m=height_m,
        speed_m_s=params.speed_m_s,
        pause_s=params.pause_s,
        until_s=until_s,
        rngs=motion_generators(seed, layout_xy_m.shape[0]),
        area_m=area_m,
    )


__all__ = [
    "MobilityParams",
    "UserKnots",
    "given_knots",
    "motion_generators",
    "random_waypoint_knots",
    "user_knots",
]
