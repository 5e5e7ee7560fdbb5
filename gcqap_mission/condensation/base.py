"""What every condenser shares: the dense candidate grid, the condensed set, the interface."""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from gcqap_mission._typing import BoolArray, FloatArray, IntArray
from gcqap_mission.errors import ConfigError
from gcqap_mission.model.radio import path_loss_db
from gcqap_mission.model.scenario import Scenario


@dataclass(frozen=True, slots=True)
class CandidateGrid:
    """The dense candidate set V: centres of a square grid over the area's bounding box
    (nx by ny), index = iy * nx + ix; for a scenario with a GeoJSON area or no-fly zones, only the
    centres where a UAV may hold a waypoint (:meth:`Scenario.allowed_mask`: inside the area, beyond
    the acceptance radius of every zone), in the same order."""

    points_m: FloatArray  # (V, 2)
    nx: int
    ny: int
    spacing_m: float

    @classmethod
    def for_scenario(cls, scenario: Scenario) -> CandidateGrid:
        nx, ny = scenario.grid_shape()
        s = scenario.grid_spacing_m
        ix, iy = np.meshgrid(np.arange(nx), np.arange(ny))  # iy-major after ravel
        pts = np.column_stack([(ix.ravel() + 0.5) * s, (iy.ravel() + 0.5) * s])
        if scenario.is_place:
            pts = pts[scenario.allowed_mask(pts)]
            if pts.shape[0] == 0:
                raise ConfigError(
                    f"no candidate waypoint of the {s:g} m grid lies inside the area and clear of "
                    "the no-fly zones: lower grid_spacing_m, or shrink the zones",
                    field="grid_spacing_m",
                )
        return cls(points_m=pts, nx=nx, ny=ny, spacing_m=s)

    @property
    def size(self) -> int:
        return int(self.points_m.shape[0])


@dataclass(frozen=True, slots=True)
class CondenseInput:
    """What a condenser may look at: the grid, the users and the radio view of each candidate."""

    grid: CandidateGrid
    user_xy_m: FloatArray  # (K, 2)
    is_priority: BoolArray  # (K,)
    scenario: Scenario

    def user_weights(self, priority_weight: float) -> FloatArray:
        return np.where(self.is_priority, priority_weight, 1.0)

    def path_loss_db(self) -> FloatArray:
        """L_eff from a UAV above each candidate to each user, (V, K) dB."""
        return path_loss_db(
            self.grid.points_m,
            self.user_xy_m,
            altitude_m=self.scenario.altitude_m,
            params=self.scenario.radio,
        )

    def snr_proxy_db(self) -> FloatArray:
        """docs/MODEL.md's SNR proxy ``Gamma[v, k] = P_max - L_eff - sigma^2`` (dB), (V, K)."""
        sc = self.scenario
        noise_dbm = sc.radio.noise_dbm_for(self.user_xy_m.shape[0], sc.num_uavs)
        return sc.radio.p_max_dbm - self.path_loss_db() - noise_dbm


@dataclass(frozen=True, slots=True)
class CondensedSet:
    """M condensed waypoints and how they were found."""

    scheme: str
    points_m: FloatArray  # (M, 2)
    grid_indices: IntArray | None  # (M,) indices into V; None when points are not grid points
    cost: float  # the scheme's own objective at the result
    cost_name: str
    wall_time_s: float
    iterations: int

    @property
    def size(self) -> int:
        return int(self.points_m.shape[0])


class Condenser(Protocol):
    """A graph-condensation scheme: dense grid V -> M waypoints."""

    @property
    def name(self) -> str: ...

    def condense(
        self, data: CondenseInput, *, budget: int, rng: np.random.Generator
    ) -> CondensedSet: ...


def check_budget(budget: int, grid: CandidateGrid) -> None:
    if budget < 1:
        raise ConfigError("the condensation budget must be at least 1", field="num_waypoints")
    if budget > grid.size:
        raise ConfigError(
            f"condensation budget {budget} exceeds the {grid.size} candidate grid points: "
            "lower num_waypoints or grid_spacing_m",
            field="num_waypoints",
        )


class Stopwatch:
    """Wall time of a block (``time.perf_counter``)."""

    def __enter__(self) -> Stopwatch:
        self._start = time.perf_counter()
        self.elapsed_s = 0.0
        return self

    def __exit__(self, *exc: object) -> None:
        self.elapsed_s = time.perf_counter() - self._start


def weighted_sq_distortion(
    cover_m: FloatArray, weights: FloatArray, centres_m: FloatArray
) -> float:
    """``sum_k w_k min_j |u_k - c_j|^2`` [m^2]."""
    d2 = ((cover_m[:, None, :] - centres_m[None, :, :]) ** 2).sum(axis=2)
    return float((weights * d2.min(axis=1)).sum())


__all__ = [
    "CandidateGrid",
    "CondenseInput",
    "CondensedSet",
    "Condenser",
    "Stopwatch",
    "check_budget",
    "weighted_sq_distortion",
]
