"""``gcqap-mission replan-study``: outage against moving users with and without re-planning.

Per seed s (users drawn from s, plan seeded by s, as ``compare`` does): one plan of the preset with
the users walking by the random-waypoint model (docs/MODEL.md section 7), then the same horizon
flown

- without re-planning (the plan, holding its last placement past its end),
- re-planning every N slots for each N of ``--every`` (warm start, :func:`gcqap_mission.replan.
  rolling_replan`), and with ``--cold`` also every min(N) slots with cold plans,
- by the per-slot oracle (:func:`gcqap_mission.replan.slot_oracle`: each slot's best placement for
  that slot's users, the UAVs anywhere at once; its "planning" time is its search per slot),

every one evaluated on the same fading draws with each slot's users where they are then. The table
gives mean and 95 % Student-t interval over seeds of the outage per class, the paired difference
of the network outage to no re-planning, and the re-plans' planning time (docs/REPLANNING.md).
"""

from __future__ import annotations

import json
import platform
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import typer
from rich.markup import escape

from gcqap_mission.cli.common import PresetOption, console, load_scenario, preset_value
from gcqap_mission.cli.plan import _PlainTable
from gcqap_mission.errors import ConfigError
from gcqap_mission.model.scenario import GeneratedUsers, Scenario
from gcqap_mission.sweep.aggregate import mean_ci

CLASSES = ("outage_priority", "outage_non_priority", "outage_network")


def study_seed(
    base: Scenario,
    seed: int,
    *,
    every: Sequence[int],
    horizon: int,
    cold: bool,
    oracle: bool = True,
) -> dict[str, dict[str, float]]:
    """Every strategy's figures for seed ``seed``: {strategy: {figure: value}}."""
    from gcqap_mission.planner import plan
    from gcqap_mission.replan import Flight, rolling_replan, slot_oracle

    users = base.users
    if isinstance(users, GeneratedUsers):
        users = users.model_copy(update={"seed": seed})
    scenario = base.with_updates(users=users if isinstance(users, tuple) else users.model_dump())
    t0 = time.perf_counter()
    parent = plan(scenario, seed=seed, oracle=False)
    plan_s = time.perf_counter() - t0

    def row(f: Flight) -> dict[str, float]:
        times = [r.planning_time_s for r in f.replans]
        return {
            **{c: getattr(f.evaluation, c) for c in CLASSES},
            "replans": float(len(f.replans)),
            "switched": float(sum(not r.kept_parent for r in f.replans)),
            "planning_s": float(np.mean(times)) if times else float("nan"),
        }

    out = {"no re-planning": row(rolling_replan(parent, every_slots=None, horizon_slots=horizon))}
    for n in every:
        flight = rolling_replan(parent, every_slots=n, horizon_slots=horizon)
        out[f"every {n} slots"] = row(flight)
    if cold:
        n = min(every)
        flight = rolling_replan(parent, every_slots=n, horizon_slots=horizon, warm_start=False)
        out[f"every {n} slots, cold"] = row(flight)
    if oracle:
        best = slot_oracle(parent, horizon_slots=horizon)
        # its "planning": the search per slot
        out["per-slot oracle"] = {**row(best), "planning_s": best.planning_time_s / (horizon + 1)}
    for r in out.values():
        r["plan_s"] = plan_s
    return out


def _seed_job(
    args: tuple[str, int, tuple[int, ...], int, bool, bool],
) -> dict[str, dict[str, float]]:
    from threadpoolctl import threadpool_limits

    text, seed, every, horizon, cold, oracle = args
    with threadpool_limits(1):
        return study_seed(
            Scenario.from_json(text), seed, every=every, horizon=horizon, cold=cold, oracle=oracle
        )


def run_study(
    base: Scenario,
    *,
    seeds: Sequence[int],
    every: Sequence[int],
    horizon: int,
    cold: bool = False,
    oracle: bool = True,
    jobs: int = 1,
    progress: Callable[[int], None] | None = None,
) -> dict[str, dict[str, list[float]]]:
    """{strategy: {figure: per-seed values}} over ``seeds`` (``jobs`` worker processes; each seed
    depends only on itself, so the figures are the same for any ``jobs``, timings aside)."""
    args = [(base.to_json(), s, tuple(every), horizon, cold, oracle) for s in seeds]
    results: list[dict[str, dict[str, float]]] = []
    if jobs == 1:
        for i, a in enumerate(args):
            results.append(_seed_job(a))
            if progress is not None:
                progress(i + 1)
    else:
        with ProcessPoolExecutor(max_workers=jobs, mp_context=get_context("spawn")) as pool:
            for i, res in enumerate(pool.map(_seed_job, args)):
                results.append(res)
                if progress is not None:
                    progress(i + 1)
    out: dict[str, dict[str, list[float]]] = {}
    for res in results:
        for strategy, figures in res.items():
            for name, value in figures.items():
                out.setdefault(strategy, {}).setdefault(name, []).append(value)
    return out


def _ci(values: Sequence[float], digits: int = 4) -> str:
    mean, half, n = mean_ci(values)
    if n == 0:
        return "n/a"
    return f"{mean:.{digits}f}" if n == 1 else f"{mean:.{digits}f} ± {half:.{digits}f}"


def study_table(results: dict[str, dict[str, list[float]]], title: str) -> _PlainTable:
    t = _PlainTable(title=title)
    t.add_column("flown")
    for head in ("priority", "non-priority", "network"):
        t.add_column(f"outage {head}", justify="right")
    t.add_column("network - none", justify="right")
    t.add_column("re-plans", justify="right")
    t.add_column("switched", justify="right")
    t.add_column(escape("planning [s] per re-plan"), justify="right")
    none = np.asarray(results["no re-planning"]["outage_network"])
    for strategy, r in results.items():
        paired = np.asarray(r["outage_network"]) - none
        t.add_row(
            strategy,
            *(_ci(r[c]) for c in CLASSES),
            "-" if strategy == "no re-planning" else _ci(list(paired)),
            f"{np.mean(r['replans']):.0f}",
            f"{np.mean(r['switched']):.1f}",
            "-" if np.all(np.isnan(r["planning_s"])) else _ci(r["planning_s"], 2),
        )
    return t


def register(app: typer.Typer) -> None:
    @app.command("replan-study")
    def replan_study_cmd(
        seeds: Annotated[int, typer.Option(min=1, help="seeds (user layouts and plans)")] = 10,
        first_seed: Annotated[int, typer.Option(min=0, help="first seed")] = 0,
        preset: PresetOption = None,
        scenario: Annotated[
            Path | None, typer.Option(help="scenario JSON, applied on the preset")
        ] = None,
        speed: Annotated[float, typer.Option(help="users' walking speed [m/s], > 0")] = 1.5,
        pause: Annotated[float, typer.Option(min=0.0, help="pause at each destination [s]")] = 0.0,
        every: Annotated[
            str, typer.Option(help="re-plan intervals in slots, comma-separated")
        ] = "10,25",
        horizon: Annotated[
            int | None, typer.Option(min=1, help="slots flown (default: the scenario's T)")
        ] = None,
        cold: Annotated[
            bool, typer.Option("--cold", help="also re-plan cold every min(--every) slots")
        ] = False,
        oracle: Annotated[
            bool, typer.Option("--oracle/--no-oracle", help="the per-slot oracle (~1.5 s a slot)")
        ] = True,
        jobs: Annotated[int, typer.Option(min=1, help="seeds run at once in processes")] = 1,
        json_out: Annotated[
            Path | None, typer.Option("--json", help="write the per-seed figures")
        ] = None,
    ) -> None:
        """Outage per class with users moving (random waypoint): no re-planning, re-planning every
        N slots, and the per-slot oracle, as mean ± 95 % CI over seeds."""
        try:
            intervals = sorted({int(x) for x in every.split(",") if x.strip()})
        except ValueError:
            raise ConfigError(f"not a list of whole numbers: {every!r}", field="every") from None
        if not intervals or intervals[0] < 1:
            raise ConfigError("re-plan intervals must be whole numbers >= 1", field="every")
        if not speed > 0:
            raise ConfigError("the walking speed must be > 0 m/s", field="speed")
        base = load_scenario(scenario, preset=preset_value(preset))
        base = base.with_updates(mobility={"speed_m_s": speed, "pause_s": pause})
        slots = base.learning.slots_per_episode if horizon is None else horizon
        from gcqap_mission.cli.common import progress_bar

        with progress_bar(seeds, "seeds") as advance:
            results = run_study(
                base,
                seeds=range(first_seed, first_seed + seeds),
                every=intervals,
                horizon=slots,
                cold=cold,
                oracle=oracle,
                jobs=jobs,
                progress=advance,
            )
        title = (
            f"preset {base.preset}, users walking {speed:g} m/s (random waypoint, pause "
            f"{pause:g} s), {slots} slots of {base.slot_s:g} s, seeds {first_seed}.."
            f"{first_seed + seeds - 1}, mean ± 95 % CI"
        )
        console().print(study_table(results, title))
        if json_out is not None:
            meta: dict[str, Any] = {
                "title": title,
                "machine": f"{platform.machine()} {platform.processor() or ''}".strip(),
                "python": platform.python_version(),
            }
            json_out.write_text(json.dumps({**meta, "results": results}, indent=2))
