"""GC-SNRP: rank candidates by a priority-weighted SNR proxy, keep them under spatial diversity.

docs/MODEL.md section 3: ``Gamma[v, k] = P_max - L_eff(v, k) - sigma^2`` dB (no power control, fading or
interference); score(v) = weighted mean over users (weight 4 for priority users); take candidates
by descending score (stable order), keep one if it is at least d_min from every kept one, until M;
with fewer than M, shrink d_min by 10 % and start again. Deterministic: no randomness at all.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gcqap_mission._typing import FloatArray, IntArray
from gcqap_mission.condensation.base import (
    CondensedSet,
    CondenseInput,
    Stopwatch,
    check_budget,
)
from gcqap_mission.model.scenario import SnrpParams


def snrp_scores(data: CondenseInput, *, priority_weight: float) -> FloatArray:
    """Priority-weighted mean SNR proxy of every candidate, (V,) dB."""
    w = data.user_weights(priority_weight)
    return (data.snr_proxy_db() * w[None, :]).sum(axis=1) / w.sum()


def select_diverse(
    points_m: FloatArray, order: IntArray, *, budget: int, d_min_m: float
) -> tuple[IntArray, float, int]:
    """Greedy spatially diverse selection; returns (indices, d_min used, restarts)."""
    d_min = d_min_m
    restarts = 0
    while True:
        kept: list[int] = []
        kept_pts = np.empty((budget, 2))
        for v in order:
            p = points_m[v]
            if kept and np.min(np.hypot(*(kept_pts[: len(kept)] - p).T)) < d_min:
                continue
            kept_pts[len(kept)] = p
            kept.append(int(v))
            if len(kept) == budget:
                return np.array(kept, dtype=np.int64), d_min, restarts
        d_min *= 0.9
        restarts += 1


@dataclass(frozen=True, slots=True, kw_only=True)
class SnrRankCondenser:
    """GC-SNRP; cost = minus the mean score of the kept candidates (lower is better), dB."""

    priority_weight: float = 4.0
    d_min_m: float = 150.0
    name: str = "snrp"

    @classmethod
    def from_params(cls, params: SnrpParams) -> SnrRankCondenser:
        """Built from its parameter set (the scheme registry's way)."""
        return cls(**params.model_dump())

    def condense(
        self, data: CondenseInput, *, budget: int, rng: np.random.Generator
    ) -> CondensedSet:
        del rng  # deterministic by design
        check_budget(budget, data.grid)
        with Stopwatch() as sw:
            score = snrp_scores(data, priority_weight=self.priority_weight)
            order = np.argsort(-score, kind="stable")
            idx, _, restarts = select_diverse(
                data.grid.points_m, order, budget=budget, d_min_m=self.d_min_m
            )
        return CondensedSet(
            scheme=self.name,
            points_m=data.grid.points_m[idx].copy(),
            grid_indices=idx,
            cost=float(-score[idx].mean()),
            cost_name="minus mean weighted SNR proxy [dB]",
            wall_time_s=sw.elapsed_s,
            iterations=restarts + 1,
        )


__all__ = ["SnrRankCondenser", "select_diverse", "snrp_scores"]
