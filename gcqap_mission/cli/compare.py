"""``gcqap-mission compare``: the three schemes on the same scenarios over several seeds."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Annotated

import numpy as np
import typer
from rich.markup import escape
from rich.table import Table

from gcqap_mission.cli.common import (
    PresetOption,
    console,
    load_scenario,
    preset_value,
    progress_bar,
)
from gcqap_mission.cli.plan import InterferenceOpt, MaxAccelOpt, RewardOpt, _PlainTable
from gcqap_mission.model.scenario import Scenario
from gcqap_mission.planner import SCHEME_LABELS, SCHEMES

CLASSES = ("outage_priority", "outage_non_priority", "outage_network")


def run_compare(
    base: Scenario,
    *,
    seeds: int,
    first_seed: int = 0,
    jobs: int = 1,
    progress: Callable[[int, int], None] | None = None,
) -> dict[str, dict[str, list[float]]]:
    """Per scheme, per figure, the value of each seed. Seed s sets both the users and the plan.

    Runs on the sweep engine (:mod:`gcqap_mission.sweep`): one cell per (scheme, seed), ``jobs``
    worker processes of one thread each; every plan depends only on its own cell, so the figures
    are the same for any ``jobs`` (but the timings).
    """
    from gcqap_mission.sweep import LocalBackend, run_cells, scenario_cells

    cells = scenario_cells(
        base, schemes=SCHEMES, seeds=range(first_seed, first_seed + seeds), oracle=True
    )
    with LocalBackend(jobs=jobs) as backend:
        outcome = run_cells(cells, backend=backend, progress=progress)
    outcome.raise_for_errors()  # a table needs every plan: the first error, naming its field
    columns = {
        **{c: c for c in CLASSES},
        **{f"oracle_{c}": f"oracle_{c}" for c in CLASSES},
        "condensation_s": "time_condensation_s",
        "training_s": "time_training_s",
    }
    rows = outcome.rows.sort_values(["scheme", "seed"], kind="stable")
    return {
        s: {k: [float(v) for v in rows.loc[rows["scheme"] == s, col]] for k, col in columns.items()}
        for s in SCHEMES
    }


def _ms(values: list[float]) -> str:
    a = np.asarray(values, dtype=float)
    a = a[~np.isnan(a)]
    if a.size == 0:
        return "n/a"
    return f"{a.mean():.4f} ± {a.std(ddof=1) if a.size > 1 else 0.0:.4f}"


def compare_table(results: dict[str, dict[str, list[float]]], title: str) -> Table:
    t = _PlainTable(title=title)
    t.add_column("scheme")
    for head in ("priority", "non-priority", "network"):
        t.add_column(f"outage {head}", justify="right")
    for head in ("priority", "network"):
        t.add_column(f"oracle {head}", justify="right")
    t.add_column(escape("condense [s]"), justify="right")
    t.add_column(escape("train [s]"), justify="right")
    for scheme, r in results.items():
        t.add_row(
            SCHEME_LABELS[scheme],
            *(_ms(r[c]) for c in CLASSES),
            _ms(r["oracle_outage_priority"]),
            _ms(r["oracle_outage_network"]),
            f"{np.mean(r['condensation_s']):.3f}",
            f"{np.mean(r['training_s']):.2f}",
        )
    return t


def register(app: typer.Typer) -> None:
    @app.command("compare")
    def compare_cmd(
        seeds: Annotated[
            int, typer.Option(min=1, help="number of seeds (scenarios) to average")
        ] = 10,
        first_seed: Annotated[int, typer.Option(min=0, help="first seed")] = 0,
        preset: PresetOption = None,
        scenario: Annotated[
            Path | None, typer.Option(help="scenario JSON, applied on the preset")
        ] = None,
        episodes: Annotated[int | None, typer.Option(min=1, help="training episodes")] = None,
        interference: Annotated[InterferenceOpt | None, typer.Option(help="full or rb")] = None,
        reward: Annotated[
            RewardOpt | None, typer.Option(help="independent, team or objective")
        ] = None,
        max_accel: MaxAccelOpt = None,
        json_out: Annotated[
            Path | None, typer.Option("--json", help="write raw per-seed figures")
        ] = None,
        jobs: Annotated[
            int,
            typer.Option(
                min=1, help="plans run at once in worker processes (the figures do not change)"
            ),
        ] = 1,
    ) -> None:
        """Run GC-k-means, GC-SNRP and GC-QAP on the same scenarios; outage as mean ± std over seeds.

        Seed s generates the user layout and seeds the plan, so every scheme sees the same users.
        The oracle is the best static placement on each scheme's own graph.
        """
        base = load_scenario(
            scenario,
            preset=preset_value(preset),
            episodes=episodes,
            interference=None if interference is None else interference.value,
            reward=None if reward is None else reward.value,
            max_accel_m_s2=max_accel,
        )
        with progress_bar(seeds * len(SCHEMES), "plans") as advance:
            results = run_compare(
                base, seeds=seeds, first_seed=first_seed, jobs=jobs, progress=advance
            )
        title = (
            f"{seeds} seeds from {first_seed}, preset {base.preset}, "
            f"interference={base.radio.interference}, "
            f"reward={base.learning.reward}, {base.learning.episodes} episodes"
        )
        console().print(compare_table(results, title))
        if json_out is not None:
            json_out.write_text(json.dumps({"title": title, "results": results}, indent=2))
