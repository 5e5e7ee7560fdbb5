"""The scenario: area, users, fleet, flight limits and every knob of the planner, in one frozen model.

Defaults are the letter's simulation section with docs/MODEL.md's resolutions: 1000 m x 1000 m, N = 3
UAVs at 100 m, K = 100 users (20 % priority), M = 33 waypoints, 400 episodes x 100 slots,
v_max = 15 m/s, Delta_t = 20 s, corridor [50, 120] m. A scenario round-trips through JSON
(:meth:`Scenario.to_json` / :meth:`Scenario.from_json`).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Literal, Self

import numpy as np
from pydantic import Field, ValidationError, model_validator
from pydantic_core import PydanticKnownError

from gcqap_mission._typing import BoolArray, FloatArray
from gcqap_mission.errors import ConfigError
from gcqap_mission.model.mobility import MobilityParams, user_knots
from gcqap_mission.model.params import Frozen, RadioParams, RadioPlanParams
from gcqap_mission.model.places import (
    GeoOrigin,
    GeoPolygon,
    GeoUsers,
    LocalZone,
    NoFlyZone,
    PointM,
    area_frame,
    inside_mask,
    is_feature_collection,
)
from gcqap_mission.validation import config_error

# Slack of the area's frame: the area's bounding box and its south-west corner, as read back from
# a scenario's JSON, agree with the area to rounding (nanometres, 1e-12 degrees)
_FRAME_TOLERANCE_M = 1e-6
_FRAME_TOLERANCE_DEG = 1e-9
_MAX_AREA_M = 100_000.0  # width_m's and height_m's bound


class User(Frozen):
    """One ground user at (x_m, y_m) in the scenario's local frame (east, north of the SW corner)."""

    x_m: float
    y_m: float
    priority: bool = False


class GeneratedUsers(Frozen):
    """Users drawn uniformly in the area; exactly ``round(count * priority_fraction)`` are priority."""

    count: int = Field(100, ge=1, le=100_000)
    priority_fraction: float = Field(0.2, ge=0, le=1)
    seed: int = Field(0, ge=0, description="seed of the user layout (separate from the plan seed)")

    @model_validator(mode="before")
    @classmethod
    def _not_geojson(cls, data: object) -> object:
        if is_feature_collection(data):  # the users are GeoUsers: not the member meant here
            raise PydanticKnownError("model_type", {"class_name": cls.__name__})
        return data


class AnnealingParams(Frozen):
    """GC-QAP quantum-inspired annealing (docs/MODEL.md section 3)."""

    cost: Literal["weighted", "geo", "snr"] = "weighted"
    priority_weight: float = Field(4.0, gt=0, description="w_k of priority users in the cost")
    t0: float = Field(100.0, gt=0)
    t_min: float = Field(1e-3, gt=0)
    rho: float = Field(0.95, gt=0, lt=1)
    max_levels: int = Field(1000, ge=1, description="I_max, temperature levels at most")
    proposals_per_level: int = Field(20, ge=1)
    local_radius_m: float = Field(75.0, gt=0, description="reach of a local move")
    jump_probability_max: float = Field(0.5, ge=0, le=1, description="P(quantum jump) at T0")
    jump_probability_min: float = Field(0.05, ge=0, le=1, description="P(quantum jump) at T_min")
    flat_levels: int = Field(25, ge=1, description="stop when the best J is flat this many levels")
    flat_tolerance: float = Field(1e-9, ge=0, description="relative change counted as flat")

    @model_validator(mode="after")
    def _check(self) -> Self:
        if self.t_min >= self.t0:
            raise ValueError("t_min must be below t0")
        return self


class SnrpParams(Frozen):
    """GC-SNRP (docs/MODEL.md section 3)."""

    priority_weight: float = Field(4.0, gt=0)
    d_min_m: float = Field(
        150.0, gt=0, description="spatial-diversity distance, shrunk 10 % per retry"
    )


class LearningParams(Frozen):
    """Independent Q-learning (docs/MODEL.md section 4)."""

    episodes: int = Field(400, ge=1)
    slots_per_episode: int = Field(100, ge=1, description="T, slots per episode and per rollout")
    step_size: float = Field(0.1, gt=0, le=1, description="alpha of the TD update")
    discount: float = Field(0.9, ge=0, lt=1, description="zeta (gamma) of the TD target")
    epsilon_decay: float = Field(0.99, gt=0, le=1, description="epsilon = max(min, decay^episode)")
    epsilon_min: float = Field(0.05, ge=0, le=1)
    reward: Literal["independent", "team", "objective"] = Field(
        "independent",
        description='"independent": each UAV its own eq. (M9) reward (the letter); "team": every '
        'UAV the system reward; "objective": every UAV minus the letter\'s objective eq. (M10) of '
        "the joint placement (needs reward_samples)",
    )
    reward_samples: int | None = Field(
        None,
        ge=1,
        le=4096,
        description="None: one fresh fading draw per slot (the letter); S: the expected reward of "
        "the joint placement over S common draws with conditional outage probabilities, cached "
        "per placement (the expected-reward learner, gcqap_mission.learning.expected)",
    )
    restarts: int = Field(
        1, ge=1, le=64, description="independent training runs; the best greedy rollout is kept"
    )
    restarts_fleet: int | None = Field(
        None,
        # left out of the JSON when None: scenarios without the budget keep their bytes (and
        # their plans their ids)
        exclude_if=lambda v: v is None,
        ge=1,
        le=64,
        description="the fleet size restarts is counted for: a larger fleet of N UAVs runs "
        "max(1, restarts * restarts_fleet // N) of them, the same UAV-runs (a run of N UAVs "
        "learns N Q-tables), so the training budget does not grow with the fleet; None: "
        "restarts at every fleet",
    )
    settle: bool = Field(
        False,
        description="hold the best placement of a greedy rollout's final cycle (with static "
        "users it earns at least the cycle's mean) instead of flying back and forth",
    )
    eval_rollouts: int = Field(
        20, ge=1, description="greedy rollouts with fresh fading to evaluate"
    )

    @model_validator(mode="after")
    def _check(self) -> Self:
        if self.reward_samples is None:
            if self.reward == "objective":
                raise ValueError('reward "objective" needs reward_samples (e.g. 16)')
            if self.restarts != 1 or self.settle:  # (restarts_fleet only lowers the runs)
                raise ValueError(
                    "restarts and settle belong to the expected-reward learner: set reward_samples"
                )
        elif self.reward != "objective":
            raise ValueError('reward_samples needs reward "objective"')
        return self

    def runs(self, num_uavs: int) -> int:
        """The training runs a fleet of ``num_uavs`` has at most: ``restarts``, capped by the
        same UAV-runs above ``restarts_fleet`` UAVs (docs/MODEL.md (M28))."""
        if self.restarts_fleet is None:
            return self.restarts
        scaled = self.restarts * self.restarts_fleet // max(num_uavs, 1)
        return min(self.restarts, max(1, scaled))


class OracleParams(Frozen):
    """The best static placement on the graph (docs/MODEL.md section 5)."""

    exhaustive_limit: int = Field(20_000, ge=1, description="search all tuples up to this many")
    fading_samples: int = Field(64, ge=1, description="common fading draws scoring every tuple")
    restarts: int = Field(8, ge=1, description="local-search restarts when not exhaustive")
    race_candidates: int = Field(
        32, ge=1, description="the leading placements re-scored on fresh draws to pick the winner"
    )
    race_samples: int = Field(
        1024, ge=2, description="fresh draws each raced placement is scored on"
    )


class MissionParams(Frozen):
    """How trajectories become MAVLink missions."""

    end_action: Literal["rtl", "land"] = "rtl"
    acceptance_radius_m: float = Field(
        5.0, gt=0, le=1000, description="waypoint acceptance radius (at most 1 km)"
    )
    include_fence: bool = True
    include_rally: bool = True


class Scenario(Frozen):
    """Everything a plan depends on, except the seed."""

    preset: str | None = Field(
        None,
        description="the named preset this scenario was built from (a record: it changes nothing "
        "by itself; see gcqap_mission.presets)",
    )
    width_m: float = Field(
        1000.0, gt=0, le=100_000, description="area extent east (derived from area when given)"
    )
    height_m: float = Field(
        1000.0, gt=0, le=100_000, description="area extent north (derived from area when given)"
    )
    area: GeoPolygon | None = Field(
        None,
        exclude_if=lambda v: v is None,
        description="the area as a GeoJSON Polygon ([lon, lat] positions); it sets width_m, "
        "height_m and the origin's latitude and longitude (the south-west corner of its bounding "
        "box); None = the rectangle [0, width_m] x [0, height_m] east and north of origin",
    )
    no_fly_zones: tuple[NoFlyZone, ...] = Field(
        (),
        exclude_if=lambda v: not v,
        max_length=1000,
        description="GeoJSON Polygons the UAVs may not enter (optional name, floor_m, ceiling_m "
        "above home): no waypoint inside one or within the acceptance radius of it, no leg "
        "across one; missions carry each as an exclusion fence",
    )
    users: GeneratedUsers | tuple[User, ...] | GeoUsers = GeneratedUsers()
    num_uavs: int = Field(3, ge=1, le=64)
    launch_points_m: tuple[tuple[float, float], ...] | None = Field(
        None, description="(x, y) per UAV; None = evenly spaced 50 m inside the south edge"
    )
    altitude_m: float = Field(
        100.0, gt=0, le=10_000, description="flight altitude h above home (at most 10 km)"
    )
    min_alt_m: float = Field(50.0, ge=0, le=10_000, description="altitude corridor floor h_min")
    max_alt_m: float = Field(
        120.0,
        gt=0,
        le=10_000,
        description="altitude corridor ceiling h_max (at most 10 km: above the service ceiling "
        "of any multirotor, and far inside what a mission item's float32 altitude carries)",
    )
    v_max_m_s: float = Field(
        15.0, gt=0, le=100, description="horizontal speed limit (at most 100 m/s, 360 km/h)"
    )
    slot_s: float = Field(20.0, gt=0, le=3600, description="slot length Delta_t (at most an hour)")
    max_accel_m_s2: float | None = Field(
        None,
        gt=0,
        le=100,
        description="horizontal acceleration of the vehicles; None = the letter's model "
        "(speed changes at once, edges up to v_max * Delta_t); set it (PX4 default 3 m/s^2) to keep "
        "only edges a vehicle can fly from rest to rest within one slot",
    )
    grid_spacing_m: float = Field(25.0, gt=0, description="spacing of the dense candidate grid V")
    num_waypoints: int = Field(33, ge=1, description="M, the condensation budget")
    origin: GeoOrigin = GeoOrigin()
    radio: RadioParams = RadioParams()
    radio_plan: RadioPlanParams | None = Field(
        None,
        exclude_if=lambda v: v is None,
        description="the radio settings the planner decides with the placement (power control, "
        "block plan, altitude; docs/MODEL.md section 2b); None = every setting as given (the "
        "letter)",
    )
    learning: LearningParams = LearningParams()
    annealing: AnnealingParams = AnnealingParams()
    snrp: SnrpParams = SnrpParams()
    oracle: OracleParams = OracleParams()
    mission: MissionParams = MissionParams()
    mobility: MobilityParams | None = Field(
        None,
        # left out of the JSON when None, so that every scenario of static users keeps its bytes
        exclude_if=lambda v: v is None,
        description="how the ground users move (docs/MODEL.md section 7); None = static users, "
        "the letter's model",
    )

    @model_validator(mode="before")
    @classmethod
    def _geojson_users_alone(cls, data: object) -> object:
        """GeoJSON users without the generated users' fields at their defaults: presets merge a
        scenario onto the defaults, which would give a FeatureCollection ``count`` and ``seed``."""
        if not isinstance(data, dict):
            return data
        users = data.get("users")
        if not (isinstance(users, dict) and is_feature_collection(users)):
            return data
        defaults = GeneratedUsers.model_fields
        kept = {k: v for k, v in users.items() if not (k in defaults and v == defaults[k].default)}
        return {**data, "users": kept}

    @model_validator(mode="before")
    @classmethod
    def _frame_from_area(cls, data: object) -> object:
        """With ``area``, width_m, height_m and the origin's latitude and longitude are the area's
        (:func:`~gcqap_mission.model.places.area_frame`); given ones (other than the defaults)
        must agree with it."""
        if not isinstance(data, dict) or data.get("area") is None:
            return data
        try:
            area = GeoPolygon.model_validate(data["area"])
            given = data.get("origin")
            origin = GeoOrigin.model_validate(given if given is not None else {})
        except ValidationError:
            return data  # the field validation says what is wrong with them
        frame, width, height = area_frame(area, alt_m=origin.alt_m)
        if max(width, height) > _MAX_AREA_M:
            raise ValueError(
                f"area: spans {width / 1000:.0f} km east by {height / 1000:.0f} km north, more than "
                f"{_MAX_AREA_M / 1000:.0f} km: GeoJSON positions are [longitude, latitude]"
            )
        out = dict(data)
        # a field at its default counts as left out: presets merge a scenario onto the defaults
        for name, value in (("width_m", width), ("height_m", height)):
            had = out.get(name)
            default = cls.model_fields[name].default
            if (
                isinstance(had, int | float)
                and had != default
                and abs(had - value) > _FRAME_TOLERANCE_M
            ):
                raise ValueError(
                    f"{name} {had} m differs from the area's {value:.3f} m: leave {name} out, "
                    "the area sets it"
                )
            out[name] = value
        if given is not None:
            for name in ("lat_deg", "lon_deg"):
                had = getattr(origin, name)
                default = GeoOrigin.model_fields[name].default
                if had != default and abs(had - getattr(frame, name)) > _FRAME_TOLERANCE_DEG:
                    raise ValueError(
                        f"origin.{name} {getattr(origin, name)} differs from the area's south-west "
                        f"corner {getattr(frame, name):.9f}: give origin.alt_m only, the area sets "
                        "the rest"
                    )
        out["origin"] = frame
        return out

    @model_validator(mode="after")
    def _check(self) -> Self:
        if self.min_alt_m >= self.max_alt_m:
            raise ValueError(f"empty altitude corridor [{self.min_alt_m}, {self.max_alt_m}] m")
        if self.launch_points_m is not None:
            if len(self.launch_points_m) != self.num_uavs:
                raise ValueError(
                    f"launch_points_m has {len(self.launch_points_m)} points for {self.num_uavs} UAVs"
                )
            pts = np.array(self.launch_points_m, dtype=np.float64)
            outside = ~self.inside_area(pts)
            for i, (x, y) in enumerate(self.launch_points_m):
                if outside[i]:
                    raise ValueError(f"launch point {i} ({x}, {y}) lies outside the area")
            for zone in self.local_zones():
                hit = inside_mask(zone.vertices_m, pts, tolerance_m=0.0)
                if hit.any():
                    i = int(np.flatnonzero(hit)[0])
                    raise ValueError(
                        f"launch point {i} {self.launch_points_m[i]} lies inside {zone.label}: "
                        "move the launch point or the zone"
                    )
        if isinstance(self.users, tuple):
            if not self.users:
                raise ValueError("users: at least one user is needed")
            for i, u in enumerate(self.users):
                if not (0 <= u.x_m <= self.width_m and 0 <= u.y_m <= self.height_m):
                    raise ValueError(f"user {i} ({u.x_m}, {u.y_m}) lies outside the area")
        if self.area is not None and not isinstance(self.users, GeneratedUsers):
            xy, _ = self._initial_layout()
            away = np.flatnonzero(~self.inside_area(xy))
            if away.size:
                i = int(away[0])
                raise ValueError(
                    f"users: user {i} ({xy[i, 0]:.1f}, {xy[i, 1]:.1f}) m lies outside the area "
                    f"({away.size} users outside in all)"
                )
        elif isinstance(self.users, GeoUsers):
            xy, _ = self._initial_layout()
            inside = (
                (xy >= 0).all(axis=1) & (xy[:, 0] <= self.width_m) & (xy[:, 1] <= self.height_m)
            )
            if not inside.all():
                i = int(np.flatnonzero(~inside)[0])
                raise ValueError(
                    f"users: user {i} ({xy[i, 0]:.1f}, {xy[i, 1]:.1f}) m lies outside the area "
                    "east and north of origin"
                )
        if self.mobility is not None and self.mobility.model == "tracks":
            paths = self.mobility.given_paths()
            if len(paths) != self.num_users:
                raise ValueError(
                    f"mobility: {len(paths)} tracks for {self.num_users} users (one per user)"
                )
            for i, path in enumerate(paths):
                inside = self.inside_area(np.array(path, dtype=np.float64).reshape(-1, 2))
                for (x, y), ok in zip(path, inside, strict=True):
                    if not ok:
                        raise ValueError(f"mobility: track {i} ({x}, {y}) leaves the area")
        return self

    # ----------------------------------------------------------------- derived quantities
    @property
    def step_limit_m(self) -> float:
        """Longest move in one slot (the graph's edge length).

        v_max * Delta_t under the letter's model; with ``max_accel_m_s2`` = a, the longest leg flown
        from rest to rest in Delta_t: ``v (Delta_t - v / a)`` (trapezoid) or ``a Delta_t^2 / 4``
        (triangle, when v is never reached).
        """
        v, dt, a = self.v_max_m_s, self.slot_s, self.max_accel_m_s2
        if a is None:
            return v * dt
        if dt >= 2.0 * v / a:
            return v * (dt - v / a)
        return a * dt * dt / 4.0

    @property
    def num_users(self) -> int:
        if isinstance(self.users, GeneratedUsers):
            return self.users.count
        if isinstance(self.users, GeoUsers):
            return len(self.users.features)
        return len(self.users)

    # ----------------------------------------------------------------- the place
    def area_m(self) -> tuple[PointM, ...]:
        """The area's boundary in the local frame [m], without the closing repeat: the GeoJSON
        area's vertices, or the rectangle (SW, SE, NE, NW) without one."""
        if self.area is None:
            w, h = self.width_m, self.height_m
            return ((0.0, 0.0), (w, 0.0), (w, h), (0.0, h))
        return self.area.local_m(origin=self.origin)

    def inside_area(self, points_m: FloatArray) -> BoolArray:
        """(P,) True where a local point [m] lies in the area (on its boundary included)."""
        pts = np.asarray(points_m, dtype=np.float64).reshape(-1, 2)
        if self.area is None:
            x, y = pts[:, 0], pts[:, 1]
            return (x >= 0) & (x <= self.width_m) & (y >= 0) & (y <= self.height_m)
        return inside_mask(self.area_m(), pts, tolerance_m=_FRAME_TOLERANCE_M)

    def local_zones(self) -> tuple[LocalZone, ...]:
        """The no-fly zones that constrain this plan, in the local frame: those whose floor and
        ceiling meet the altitude corridor (the radio plan may fly anywhere in it, and every
        climb and descent passes through it)."""
        return tuple(
            LocalZone(
                index=i,
                label=f"no_fly_zones[{i}]" + (f" ({z.name!r})" if z.name else ""),
                vertices_m=z.local_m(origin=self.origin),
            )
            for i, z in enumerate(self.no_fly_zones)
            if z.overlaps(self.min_alt_m, self.max_alt_m)
        )

    def allowed_mask(self, points_m: FloatArray) -> BoolArray:
        """(P,) True where a UAV may hold a waypoint (docs/MODEL.md (M25)): inside the area and
        farther than the acceptance radius from every no-fly zone (a vehicle reaches a waypoint anywhere within
        that radius)."""
        pts = np.asarray(points_m, dtype=np.float64).reshape(-1, 2)
        ok = self.inside_area(pts)
        radius = self.mission.acceptance_radius_m
        for zone in self.local_zones():
            ok &= ~inside_mask(zone.vertices_m, pts, tolerance_m=radius)
        return ok

    @property
    def is_place(self) -> bool:
        """True when the scenario has a GeoJSON area or no-fly zones (the rectangle form without
        zones plans exactly as it always has)."""
        return self.area is not None or bool(self.no_fly_zones)

    def user_layout(self) -> tuple[FloatArray, BoolArray]:
        """User positions (K, 2) [m] at the scenario's slot 0 and priority flags (K,).

        Static users (``mobility`` None): the listed users, or those generated from ``users.seed``.
        Moving users: their positions at slot 0 (:meth:`user_positions`), what a plan is made for.
        """
        xy, priority = self._initial_layout()
        if self.mobility is None:
            return xy, priority
        return self.user_positions(0)[0], priority

    def _initial_layout(self) -> tuple[FloatArray, BoolArray]:
        """The listed or generated users, where the motion starts (its time 0)."""
        if isinstance(self.users, tuple):
            xy = np.array([[u.x_m, u.y_m] for u in self.users], dtype=np.float64)
            return xy, np.array([u.priority for u in self.users], dtype=bool)
        if isinstance(self.users, GeoUsers):
            x, y = self.users.local_m(origin=self.origin)
            priority = np.array([f.properties.priority for f in self.users.features], dtype=bool)
            return np.column_stack([x, y]), priority
        rng = np.random.default_rng(self.users.seed)
        k = self.users.count
        if self.area is None:
            xy = rng.uniform((0.0, 0.0), (self.width_m, self.height_m), size=(k, 2))
        else:
            xy = self._uniform_in_area(rng, k)
        n_priority = int(round(k * self.users.priority_fraction))
        priority = np.zeros(k, dtype=bool)
        priority[rng.choice(k, size=n_priority, replace=False)] = True
        return xy, priority

    def _uniform_in_area(self, rng: np.random.Generator, k: int) -> FloatArray:
        """k points uniform in the area: uniform in its bounding box, those outside dropped."""
        box_m2 = self.width_m * self.height_m
        import shapely.geometry

        share = max(shapely.geometry.Polygon(self.area_m()).area / box_m2, 1e-3)
        found: list[FloatArray] = []
        count = 0
        while count < k:
            batch = rng.uniform(
                (0.0, 0.0), (self.width_m, self.height_m), size=(int(k / share) + 16, 2)
            )
            batch = batch[self.inside_area(batch)]
            found.append(batch)
            count += batch.shape[0]
        return np.concatenate(found)[:k]

    @property
    def motion_seed(self) -> int:
        """Seed of the random-waypoint motion: ``mobility.seed``, else ``users.seed`` (0 for
        listed users)."""
        if self.mobility is not None and self.mobility.seed is not None:
            return self.mobility.seed
        return self.users.seed if isinstance(self.users, GeneratedUsers) else 0

    def user_positions(self, last_slot: int, *, first_slot: int = 0) -> FloatArray:
        """Every user's position at slots ``first_slot .. last_slot`` of the scenario,
        (last_slot - first_slot + 1, K, 2) [m] (docs/MODEL.md section 7).

        Slot s is the motion's time ``(mobility.start_slot + s) * slot_s``. Static users sit at
        their layout at every slot. Deterministic: the random-waypoint motion is seeded by
        :attr:`motion_seed`, each user from its own stream.
        """
        if not 0 <= first_slot <= last_slot:
            raise ConfigError(
                f"slots {first_slot}..{last_slot}: need 0 <= first <= last", field="slot"
            )
        xy, _ = self._initial_layout()
        count = last_slot - first_slot + 1
        if self.mobility is None:
            return np.broadcast_to(xy, (count, *xy.shape)).copy()
        offset = self.mobility.start_slot
        times_s = (np.arange(first_slot, last_slot + 1, dtype=np.float64) + offset) * self.slot_s
        knots = user_knots(
            self.mobility,
            xy,
            seed=self.motion_seed,
            width_m=self.width_m,
            height_m=self.height_m,
            slot_s=self.slot_s,
            until_s=float(times_s[-1]),
            area_m=None if self.area is None else self.area_m(),
        )
        return knots.at(times_s)

    def user_positions_at(self, slot: int) -> FloatArray:
        """Every user's position at slot ``slot``, (K, 2) [m]."""
        return self.user_positions(slot, first_slot=slot)[0]

    def launch_points(self) -> FloatArray:
        """Launch point of each UAV, (N, 2) [m]."""
        if self.launch_points_m is not None:
            return np.array(self.launch_points_m, dtype=np.float64)
        n = self.num_uavs
        xs = (np.arange(n) + 0.5) * self.width_m / n
        points = np.column_stack([xs, np.full(n, min(50.0, self.height_m / 2))])
        if not self.is_place:
            return points
        return self._nearest_allowed(points)

    def _nearest_allowed(self, points_m: FloatArray) -> FloatArray:
        """Each point, or where it is not allowed (:meth:`allowed_mask`), the nearest point a
        metre inside what is."""
        import shapely
        from shapely.geometry import Point, Polygon
        from shapely.ops import nearest_points

        out = np.array(points_m, dtype=np.float64)
        bad = np.flatnonzero(~self.allowed_mask(out))
        if bad.size == 0:
            return out
        region = Polygon(self.area_m()).buffer(-1.0)
        radius = self.mission.acceptance_radius_m + 1.0
        for zone in self.local_zones():
            region = region.difference(Polygon(zone.vertices_m).buffer(radius))
        if shapely.is_empty(region):
            raise ConfigError(
                "no-fly zones cover the whole area: nowhere is left to launch from or fly to",
                field="no_fly_zones",
            )
        for i in bad:
            p = nearest_points(region, Point(out[i]))[0]
            out[i] = (p.x, p.y)
        return out

    def check_altitude(self) -> None:
        """Raise :class:`ConfigError` if the flight altitude lies outside the corridor."""
        if not (self.min_alt_m <= self.altitude_m <= self.max_alt_m):
            raise ConfigError(
                f"flight altitude {self.altitude_m} m lies outside the corridor "
                f"[{self.min_alt_m}, {self.max_alt_m}] m: change altitude_m or the corridor",
                field="altitude_m",
            )

    def grid_shape(self) -> tuple[int, int]:
        """(nx, ny) of the dense candidate grid."""
        return (
            max(1, math.floor(self.width_m / self.grid_spacing_m + 1e-9)),
            max(1, math.floor(self.height_m / self.grid_spacing_m + 1e-9)),
        )

    # ----------------------------------------------------------------- JSON
    def to_json(self, *, indent: int | None = 2) -> str:
        return self.model_dump_json(indent=indent)

    @classmethod
    def from_json(cls, text: str | bytes) -> Scenario:
        """Parse a scenario; errors become :class:`ConfigError` naming the field."""
        try:
            return cls.model_validate_json(text)
        except ValidationError as exc:
            raise config_error_from(exc) from None

    @classmethod
    def load(cls, path: str | Path) -> Scenario:
        try:
            text = Path(path).read_text()
        except OSError as exc:
            raise ConfigError(f"cannot read {path}: {exc.strerror}", field="scenario") from None
        return cls.from_json(text)

    def with_updates(self, **updates: object) -> Scenario:
        """A validated copy with top-level fields replaced (``model_copy`` skips validation)."""
        data = self.model_dump()
        if "area" in updates:  # the new area sets the frame (the origin keeps its altitude)
            for name in ("width_m", "height_m"):
                data.pop(name)
            data["origin"] = {"alt_m": self.origin.alt_m}
        data.update(updates)
        try:
            return Scenario.model_validate(data)
        except ValidationError as exc:
            raise config_error_from(exc) from None


def config_error_from(exc: ValidationError) -> ConfigError:
    """Every error of a Scenario's pydantic ValidationError in one :class:`ConfigError`, each
    naming its field as the scenario spells it (see :mod:`gcqap_mission.validation`)."""
    return config_error(exc, Scenario)


def scenario_from_dict(data: dict[str, object]) -> Scenario:
    """Validate a mapping (e.g. a parsed JSON body) into a :class:`Scenario`."""
    try:
        return Scenario.model_validate(data)
    except ValidationError as exc:
        raise config_error_from(exc) from None


__all__ = [
    "AnnealingParams",
    "GeneratedUsers",
    "GeoOrigin",
    "GeoPolygon",
    "GeoUsers",
    "LearningParams",
    "MissionParams",
    "MobilityParams",
    "NoFlyZone",
    "OracleParams",
    "Scenario",
    "SnrpParams",
    "User",
    "config_error_from",
    "scenario_from_dict",
]
