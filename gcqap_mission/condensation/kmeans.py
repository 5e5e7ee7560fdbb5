"""GC-k-means: Lloyd's algorithm with k-means++ seeding on the candidate grid (users ignored).

In a GeoJSON area or beside no-fly zones a centre (a mean of grid points) may fall where no
waypoint may be (a concave area, a zone among its points): such a centre moves to the nearest
candidate grid point no other centre holds.

The letter's baseline. scikit-learn's KMeans does the work (lloyd, one k-means++ initialisation,
seeded from the plan's condensation stream).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gcqap_mission._typing import FloatArray
from gcqap_mission.condensation.base import (
    CondensedSet,
    CondenseInput,
    Stopwatch,
    check_budget,
)


@dataclass(frozen=True, slots=True, kw_only=True)
class KMeansCondenser:
    """Lloyd + k-means++ on V; cost = the k-means distortion of V (sum of squared distances, m^2)."""

    max_iter: int = 300
    tol: float = 1e-4
    name: str = "kmeans"

    @classmethod
    def from_params(cls, params: None) -> KMeansCondenser:
        """Built from its parameter set (the scheme registry's way)."""
        del params  # it has none: the letter's baseline as scikit-learn runs it
        return cls()

    def condense(
        self, data: CondenseInput, *, budget: int, rng: np.random.Generator
    ) -> CondensedSet:
        check_budget(budget, data.grid)
        # Imported here: scikit-learn costs ~0.5 s and ~70 MB, and only this scheme needs it.
        from sklearn.cluster import KMeans

        seed = int(rng.integers(0, 2**31 - 1))
        with Stopwatch() as sw:
            km = KMeans(
                n_clusters=budget,
                init="k-means++",
                n_init=1,
                max_iter=self.max_iter,
                tol=self.tol,
                algorithm="lloyd",
                random_state=seed,
            ).fit(data.grid.points_m)
        centres = np.asarray(km.cluster_centers_, dtype=np.float64).copy()
        if data.scenario.is_place:
            centres = _snap_to_allowed(centres, data)
        return CondensedSet(
            scheme=self.name,
            points_m=centres,
            grid_indices=None,
            cost=float(km.inertia_),
            cost_name="grid distortion [m^2]",
            wall_time_s=sw.elapsed_s,
            iterations=int(km.n_iter_),
        )


def _snap_to_allowed(centres_m: FloatArray, data: CondenseInput) -> FloatArray:
    """Centres where no waypoint may be, moved to the nearest free candidate grid point."""
    bad = np.flatnonzero(~data.scenario.allowed_mask(centres_m))
    if bad.size == 0:
        return centres_m
    grid = data.grid.points_m
    taken = np.zeros(grid.shape[0], dtype=bool)
    out = centres_m.copy()
    for i in bad:
        d = np.hypot(*(grid - out[i]).T)
        d[taken] = np.inf
        j = int(np.argmin(d))
        taken[j] = True
        out[i] = grid[j]
    return out


__all__ = ["KMeansCondenser"]
