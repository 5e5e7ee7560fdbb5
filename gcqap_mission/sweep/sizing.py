"""Fleet sizing: the smallest fleet (and its altitude) meeting outage targets with 95 % confidence.

Fleet sizes are swept upward, every altitude and seed of one size at once; the first size at
which some altitude's upper 95 % confidence bound (Student's t over seeds) of the priority outage,
and of the network outage when a target is given, is at or below its target is the answer, and
the sweep stops there. When no size up to the limit meets the targets, the answer is ``None`` and
``best`` is the point that came closest (smallest excess of an upper bound over its target).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from gcqap_mission.errors import ConfigError
from gcqap_mission.presets import DEFAULT_PRESET, preset_scenario
from gcqap_mission.sweep.aggregate import aggregate
from gcqap_mission.sweep.backends import Backend
from gcqap_mission.sweep.engine import run_sweep
from gcqap_mission.sweep.spec import spec_from_dict

if TYPE_CHECKING:
    import pandas as pd

CLASSES = ("outage_priority", "outage_non_priority", "outage_network")


@dataclass(frozen=True, slots=True)
class SizingPoint:
    """One (fleet size, altitude) of the sweep, over its seeds."""

    num_uavs: int
    altitude_m: float
    seeds: int
    failed: int
    mean: dict[str, float]  # per class
    high: dict[str, float]  # upper 95 % bound per class (nan with fewer than 2 seeds)
    meets: bool
    excess: float  # largest (upper bound - target) over the targets; <= 0 when met
    # the altitude flown, mean over seeds: the scenario's, or the radio plan's where it decides
    flown_altitude_m: float = math.nan


@dataclass(frozen=True)
class SizingResult:
    """The answer (``None`` when no fleet up to ``max_uavs`` meets the targets), the closest
    point, and every point swept (``points``, in sweep order; ``curve`` as a DataFrame)."""

    preset: str
    scheme: str
    target_priority_outage: float
    target_network_outage: float | None
    max_uavs: int
    altitudes_m: tuple[float, ...]
    seeds: int
    points: tuple[SizingPoint, ...]
    answer: SizingPoint | None
    best: SizingPoint | None

    @property
    def curve(self) -> pd.DataFrame:
        import pandas as pd

        return pd.DataFrame(
            [
                {
                    "num_uavs": p.num_uavs,
                    "altitude_m": p.altitude_m,
                    "flown_altitude_m": p.flown_altitude_m,
                    "seeds": p.seeds,
                    "failed": p.failed,
                    **{f"{c}_mean": p.mean[c] for c in CLASSES},
                    **{f"{c}_high": p.high[c] for c in CLASSES},
                    "meets": p.meets,
                }
                for p in self.points
            ]
        )


def _check_target(value: float | None, field: str) -> None:
    if value is None:
        return
    if not (isinstance(value, int | float) and 0.0 <= value <= 1.0):
        raise ConfigError(f"an outage fraction in [0, 1], not {value!r}", field=field)


def size_fleet(
    *,
    target_priority_outage: float,
    target_network_outage: float | None = None,
    preset: str = DEFAULT_PRESET,
    scenario: Mapping[str, Any] | None = None,
    min_uavs: int = 1,
    max_uavs: int = 12,
    altitudes_m: Sequence[float] | None = None,
    seeds: int = 10,
    scheme: str = "qap",
    oracle: bool = False,
    results: str | Path | None = None,
    backend: Backend | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> SizingResult:
    """Sweep fleet sizes ``min_uavs``..``max_uavs`` upward until the targets are met.

    Args:
        target_priority_outage: Priority outage the upper 95 % bound must not exceed.
        target_network_outage: Same for the network outage (``None``: no target).
        preset, scenario: The scenario (a preset with a partial Scenario merged on).
        altitudes_m: Flight altitudes tried at each size (default: the scenario's).
        seeds: Seeds per point (>= 2: a confidence bound needs two).
        results: Parquet results directory (resumable), or ``None`` to keep rows in memory.
        backend: An entered backend; ``None`` plans in this process.

    Raises:
        ConfigError: naming the argument (targets, sizes, altitudes outside the corridor, ...).
    """
    _check_target(target_priority_outage, "target_priority_outage")
    _check_target(target_network_outage, "target_network_outage")
    if seeds < 2:
        raise ConfigError("a 95 % confidence bound needs at least 2 seeds", field="seeds")
    base = preset_scenario(preset, scenario)
    if altitudes_m is None or len(altitudes_m) == 0:
        altitudes_m = (base.altitude_m,)
    alts = tuple(float(a) for a in altitudes_m)
    if len(set(alts)) != len(alts):
        raise ConfigError("an altitude appears twice", field="altitudes_m")
    for a in alts:
        if not base.min_alt_m <= a <= base.max_alt_m:
            raise ConfigError(
                f"{a:g} m lies outside the corridor [{base.min_alt_m:g}, {base.max_alt_m:g}] m "
                "(min_alt_m, max_alt_m of the scenario)",
                field="altitudes_m",
            )
    if min_uavs < 1:
        raise ConfigError("needs at least 1", field="min_uavs")
    if max_uavs < min_uavs:
        raise ConfigError(f"must be >= min_uavs ({min_uavs})", field="max_uavs")
    if max_uavs > base.num_waypoints:
        raise ConfigError(
            f"at most num_waypoints ({base.num_waypoints}): each UAV needs its own waypoint",
            field="max_uavs",
        )
    targets = {"outage_priority": target_priority_outage}
    if target_network_outage is not None:
        targets["outage_network"] = target_network_outage
    points: list[SizingPoint] = []
    answer: SizingPoint | None = None
    per_size = len(alts) * seeds
    upper_total = (max_uavs - min_uavs + 1) * per_size
    for step, n in enumerate(range(min_uavs, max_uavs + 1)):
        spec = spec_from_dict(
            {
                "preset": preset,
                "scenario": dict(scenario or {}),
                "grid": {"num_uavs": [n], "altitude_m": list(alts)},
                "schemes": [scheme],
                "seeds": seeds,
                "oracle": oracle,
            }
        )
        offset = step * per_size

        def advance(done: int, _total: int, offset: int = offset) -> None:
            if progress is not None:
                progress(offset + done, upper_total)

        out = run_sweep(spec, results=results, backend=backend, progress=advance)
        summary = aggregate(out.rows, keys=out.param_names, figures=CLASSES)
        met_here = []
        for _, r in summary.iterrows():
            mean = {c: float(r[f"{c}_mean"]) for c in CLASSES}
            high = {c: float(r[f"{c}_high"]) for c in CLASSES}
            excess = max(
                (high[c] - t if not math.isnan(high[c]) else math.inf) for c, t in targets.items()
            )
            failed = int(r["failed"])
            at = out.rows["altitude_m"] == r["altitude_m"]
            flown = out.rows.loc[at, "flown_altitude_m"].mean() if at.any() else math.nan
            point = SizingPoint(
                num_uavs=n,
                altitude_m=float(r["altitude_m"]),
                seeds=int(r["seeds"]),
                failed=failed,
                mean=mean,
                high=high,
                meets=failed == 0 and excess <= 0.0,
                excess=excess if failed == 0 else math.inf,
                flown_altitude_m=float(flown),
            )
            points.append(point)
            if point.meets:
                met_here.append(point)
        if progress is not None:
            progress(offset + per_size, upper_total)
        if met_here:
            answer = min(met_here, key=lambda p: (p.high["outage_priority"], p.altitude_m))
            break
    finite = [p for p in points if math.isfinite(p.excess)]
    best = answer or (min(finite, key=lambda p: p.excess) if finite else None)
    return SizingResult(
        preset=preset,
        scheme=scheme,
        target_priority_outage=target_priority_outage,
        target_network_outage=target_network_outage,
        max_uavs=max_uavs,
        altitudes_m=alts,
        seeds=seeds,
        points=tuple(points),
        answer=answer,
        best=best,
    )


def plot_sizing(result: SizingResult, path: str | Path) -> None:
    """Outage per class (mean, 95 % interval over seeds) against the number of UAVs, one line
    per altitude, with the targets; saved as a PNG."""
    from matplotlib.figure import Figure
    from matplotlib.ticker import MaxNLocator

    fig = Figure(figsize=(13, 4.2), layout="constrained")
    axes = fig.subplots(1, 3, sharey=True)
    titles = {
        "outage_priority": "priority users",
        "outage_non_priority": "non-priority users",
        "outage_network": "network",
    }
    targets = {
        "outage_priority": result.target_priority_outage,
        "outage_network": result.target_network_outage,
    }
    for ax, c in zip(axes, CLASSES, strict=True):
        for alt in result.altitudes_m:
            pts = [p for p in result.points if p.altitude_m == alt and p.failed < p.seeds]
            if not pts:
                continue
            xs = [p.num_uavs for p in pts]
            ys = [p.mean[c] for p in pts]
            err = [0.0 if math.isnan(p.high[c]) else p.high[c] - p.mean[c] for p in pts]
            ax.errorbar(xs, ys, yerr=err, marker="o", capsize=3, label=f"{alt:g} m")
        target = targets.get(c)
        if target is not None:
            ax.axhline(target, ls="--", c="tab:red", lw=1, label=f"target {target:g}")
        if result.answer is not None:
            ax.axvline(result.answer.num_uavs, ls=":", c="0.4", lw=1)
        ax.set_title(f"outage, {titles[c]}")
        ax.set_xlabel("number of UAVs")
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.set_ylim(-0.02, 1.02)  # an outage fraction; a t interval can reach past [0, 1]
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("outage fraction (mean, 95 % CI over seeds)")
    axes[0].legend(fontsize=8)
    fig.suptitle(
        f"{result.preset}: outage against fleet size ({result.scheme}, {result.seeds} seeds)"
    )
    fig.savefig(path, dpi=110)


__all__ = ["CLASSES", "SizingPoint", "SizingResult", "plot_sizing", "size_fleet"]
