"""GC-QAP: quantum-inspired annealing over M-subsets of the candidate grid (docs/MODEL.md section 3, cost (M13)).

The state is a set of M distinct grid points. A proposal moves one centroid either to a nearby free
grid point (a local move within ``local_radius_m``) or, as a "quantum jump", to any free grid point;
jumps are likelier at high temperature. Metropolis acceptance ``min(1, exp(-dJ / T))`` with dJ in
percent of the initial cost (on the raw m^2 scale no uphill move would ever be accepted).
Geometric cooling ``T <- rho T`` from T0 to T_min, ``proposals_per_level`` proposals per level, at
most ``max_levels`` levels, early stop when J has been flat for ``flat_levels`` levels. The best
set seen is returned.

All three costs are weighted facility-location sums ``J = sum_i w_i min_j D[i, S_j]`` over a cover
set and a dissimilarity matrix D, which lets one incremental evaluator serve them all:

- ``"weighted"`` (default): cover = users, D = squared distance [m^2], w = 4 for priority users.
- ``"geo"``: cover = the grid V itself, D = squared distance, w = 1 (the letter's literal
  distortion, the k-means objective).
- ``"snr"``: cover = users, D = L_eff of a UAV above the candidate [dB], priority-weighted;
  minimising the best loss is maximising the best SNR proxy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from gcqap_mission._typing import FloatArray, IntArray
from gcqap_mission.condensation.base import (
    CondensedSet,
    CondenseInput,
    Stopwatch,
    check_budget,
)
from gcqap_mission.model.scenario import AnnealingParams

Cost = Literal["weighted", "geo", "snr"]


def _kernels():
    """The numba kernels, imported on first use: ``import gcqap_mission`` stays free of numba."""
    from gcqap_mission.condensation import _fast_facility

    return _fast_facility


def cost_matrix(
    data: CondenseInput, cost: Cost, priority_weight: float
) -> tuple[FloatArray, FloatArray]:
    """(D, w): D is (cover, V), w is (cover,) for the chosen cost."""
    grid = data.grid.points_m
    if cost == "geo":
        cover = grid
        weights = np.ones(grid.shape[0])
    else:
        cover = data.user_xy_m
        weights = data.user_weights(priority_weight)
    if cost == "snr":
        d = data.path_loss_db().T.copy()  # (K, V)
    else:
        d = ((cover[:, None, :] - grid[None, :, :]) ** 2).sum(axis=2)
    return d, weights


def local_neighbourhoods(points_m: FloatArray, radius_m: float) -> list[IntArray]:
    """For every grid point, the other grid points within ``radius_m`` (ascending index)."""
    out: list[IntArray] = []
    for p in points_m:
        d = np.hypot(*(points_m - p).T)
        idx = np.flatnonzero((d <= radius_m + 1e-9) & (d > 0))
        out.append(idx)
    return out


class _Facility:
    """Incremental ``J(S) = sum_i w_i min_j D[i, S_j]`` with best/second-best per cover point.

    The per-row scans run in numba kernels (:mod:`._fast_facility`); the weighted sums stay numpy
    dot products, so every cost is the same float as the plain argsort/where/minimum version.
    """

    def __init__(self, d: FloatArray, w: FloatArray, selected: IntArray) -> None:
        self.d = np.ascontiguousarray(d, dtype=np.float64)
        self.w = w
        self.selected = np.ascontiguousarray(selected, dtype=np.int64).copy()
        c = self.d.shape[0]
        self.best_pos = np.empty(c, dtype=np.int64)
        self.best = np.empty(c)
        self.second = np.empty(c)
        self._trial = np.empty(c)
        self._refresh()

    def _refresh(self) -> None:
        _kernels().best_two(self.d, self.selected, self.best_pos, self.best, self.second)
        self.cost = float(self.w @ self.best)

    def cost_if_replaced(self, pos: int, new_v: int) -> float:
        _kernels().replaced_distances(
            self.d, self.best_pos, self.best, self.second, pos, new_v, self._trial
        )
        return float(self.w @ self._trial)

    def replace(self, pos: int, new_v: int) -> None:
        self.selected[pos] = new_v
        self._refresh()


@dataclass(frozen=True, slots=True, kw_only=True)
class AnnealingCondenser:
    """GC-QAP quantum-inspired annealing; see the module docstring for the knobs' meaning."""

    cost: Cost = "weighted"
    priority_weight: float = 4.0
    t0: float = 100.0
    t_min: float = 1e-3
    rho: float = 0.95
    max_levels: int = 1000
    proposals_per_level: int = 20
    local_radius_m: float = 75.0
    jump_probability_max: float = 0.5
    jump_probability_min: float = 0.05
    flat_levels: int = 25
    flat_tolerance: float = 1e-9
    name: str = "qap"

    @classmethod
    def from_params(cls, params: AnnealingParams) -> AnnealingCondenser:
        """Built from its parameter set (the scheme registry's way)."""
        return cls(**params.model_dump())

    def jump_probability(self, temperature: float) -> float:
        """P(quantum jump) falling log-linearly from ``jump_probability_max`` at T0 to the min."""
        frac = math.log(temperature / self.t_min) / math.log(self.t0 / self.t_min)
        frac = min(1.0, max(0.0, frac))
        return (
            self.jump_probability_min
            + (self.jump_probability_max - self.jump_probability_min) * frac
        )

    def condense(
        self, data: CondenseInput, *, budget: int, rng: np.random.Generator
    ) -> CondensedSet:
        check_budget(budget, data.grid)
        _kernels().load_kernels()  # numba's one-off start is not the algorithm's time
        with Stopwatch() as sw:
            d, w = cost_matrix(data, self.cost, self.priority_weight)
            selected, cost, levels = self.anneal(d, w, data.grid.points_m, budget=budget, rng=rng)
        return CondensedSet(
            scheme=self.name,
            points_m=data.grid.points_m[selected].copy(),
            grid_indices=selected,
            cost=cost,
            cost_name={
                "weighted": "priority-weighted user distortion [m^2]",
                "geo": "grid distortion [m^2]",
                "snr": "priority-weighted best path loss [dB]",
            }[self.cost],
            wall_time_s=sw.elapsed_s,
            iterations=levels,
        )

    def anneal(
        self,
        d: FloatArray,
        w: FloatArray,
        points_m: FloatArray,
        *,
        budget: int,
        rng: np.random.Generator,
    ) -> tuple[IntArray, float, int]:
        """Anneal; returns (best selection sorted by grid index, its cost, levels run)."""
        n_grid = points_m.shape[0]
        _ff = _kernels()
        nb_ptr, nb_idx = _ff.neighbourhoods_csr(
            np.ascontiguousarray(points_m, dtype=np.float64), float(self.local_radius_m)
        )
        initial = rng.choice(n_grid, size=budget, replace=False).astype(np.int64)
        ddot = _ff.numpy_ddot_address()
        if ddot is not None:  # the whole loop in numba, calling numpy's own BLAS dot
            sel, cost, levels = _ff.anneal_loop(
                rng,
                np.ascontiguousarray(d, dtype=np.float64),
                np.ascontiguousarray(w, dtype=np.float64),
                initial.copy(),
                n_grid,
                nb_ptr,
                nb_idx,
                ddot,
                float(self.t0),
                float(self.t_min),
                float(self.rho),
                int(self.max_levels),
                int(self.proposals_per_level),
                float(self.jump_probability_max),
                float(self.jump_probability_min),
                int(self.flat_levels),
                float(self.flat_tolerance),
            )
            return np.sort(sel), float(cost), int(levels)
        state = _Facility(d, w, initial)
        in_set = np.zeros(n_grid, dtype=bool)
        in_set[state.selected] = True
        j_init = state.cost if state.cost > 0 else 1.0
        best_sel, best_cost = state.selected.copy(), state.cost
        history: list[float] = []
        temperature = self.t0
        levels = 0
        while temperature >= self.t_min and levels < self.max_levels:
            p_jump = self.jump_probability(temperature)
            for _ in range(self.proposals_per_level):
                pos = int(rng.integers(budget))
                old_v = int(state.selected[pos])
                new_v = -1
                if rng.random() >= p_jump:
                    local = nb_idx[nb_ptr[old_v] : nb_ptr[old_v + 1]]
                    free = local[~in_set[local]]
                    if free.size:
                        new_v = int(free[rng.integers(free.size)])
                if new_v < 0:  # quantum jump (or no free local point): any free grid point
                    if budget == n_grid:
                        break
                    while True:
                        new_v = int(rng.integers(n_grid))
                        if not in_set[new_v]:
                            break
                new_cost = state.cost_if_replaced(pos, new_v)
                d_pct = 100.0 * (new_cost - state.cost) / j_init
                if d_pct <= 0.0 or rng.random() < math.exp(-d_pct / temperature):
                    in_set[old_v] = False
                    in_set[new_v] = True
                    state.replace(pos, new_v)
                    if state.cost < best_cost:
                        best_cost, best_sel = state.cost, state.selected.copy()
            levels += 1
            history.append(state.cost)
            if len(history) >= self.flat_levels:
                window = history[-self.flat_levels :]
                if max(window) - min(window) <= self.flat_tolerance * max(abs(j_init), 1e-300):
                    break
            temperature *= self.rho
        return np.sort(best_sel), float(best_cost), levels


__all__ = ["AnnealingCondenser", "cost_matrix", "local_neighbourhoods"]
