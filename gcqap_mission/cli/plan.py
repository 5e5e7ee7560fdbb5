"""``gcqap-mission plan``: one plan from a scenario, its summary table, the plan file and a plot."""

from __future__ import annotations

from enum import StrEnum
from pathlib import Path
from typing import Annotated

import typer
from rich.markup import escape
from rich.table import Table

from gcqap_mission.cli.common import (
    PresetOption,
    UsersFileOpt,
    console,
    fmt_outage,
    load_scenario,
    preset_value,
    progress_bar,
)
from gcqap_mission.plan_file import ORACLE_TOLERANCE
from gcqap_mission.planner import SCHEME_LABELS, Plan, plan
from gcqap_mission.presets import PRESET_NOTES
from gcqap_mission.sweep.worker import one_thread


class SchemeOpt(StrEnum):
    kmeans = "kmeans"
    snrp = "snrp"
    qap = "qap"


class InterferenceOpt(StrEnum):
    full = "full"
    rb = "rb"


class RewardOpt(StrEnum):
    independent = "independent"
    team = "team"
    objective = "objective"


# plan and compare share it
MaxAccelOpt = Annotated[
    float | None,
    typer.Option(
        "--max-accel",
        help="vehicles' horizontal acceleration [m/s^2], e.g. 3 (PX4's default): keep only "
        "edges flown rest to rest within a slot (default: the scenario's; the letter's "
        "model changes speed at once)",
    ),
]


class _PlainTable(Table):
    """A table whose cells are plain text (units like "[s]" are not rich markup)."""

    def add_row(self, *cells: object, **kwargs: object) -> None:
        super().add_row(*(escape(c) if isinstance(c, str) else c for c in cells), **kwargs)  # type: ignore[arg-type]


def summary_table(p: Plan) -> Table:
    """The short summary a researcher reads first."""
    t = _PlainTable(title=f"{SCHEME_LABELS.get(p.scheme, p.scheme)} plan, seed {p.seed}")
    t.add_column("quantity")
    t.add_column("value", justify="right")
    sc = p.scenario
    if sc.preset is not None:
        t.add_row("preset", sc.preset)
        for setting, value, _why in PRESET_NOTES.get(sc.preset, ()):
            t.add_row(f"  {setting}", value)
    t.add_row("candidate points |V|", str(p.candidate_count))
    t.add_row("waypoints M / graph edges", f"{len(p.waypoints_m)} / {len(p.graph.edges())}")
    t.add_row(
        "UAVs / users (priority)",
        f"{sc.num_uavs} / {len(p.is_priority)} ({int(p.is_priority.sum())})",
    )
    t.add_row("interference / reward", f"{sc.radio.interference} / {sc.learning.reward}")
    if p.radio_plan is not None:
        for quantity, value in p.radio_plan.rows():
            t.add_row(quantity, value)
    t.add_row(f"condensation cost ({p.condensation_cost_name})", f"{p.condensation_cost:.6g}")
    t.add_row("condensation time [s]", f"{p.timings_s.get('condensation', 0.0):.3f}")
    t.add_row(
        f"training time [s] ({sc.learning.episodes} x {sc.learning.slots_per_episode})",
        f"{p.timings_s.get('training', 0.0):.3f}",
    )
    e = p.evaluation
    t.add_row("outage priority", fmt_outage(e.outage_priority))
    t.add_row("outage non-priority", fmt_outage(e.outage_non_priority))
    t.add_row("outage network", fmt_outage(e.outage_network))
    t.add_row("mean rate per user [kbit/s]", f"{e.mean_rate_bps / 1e3:.1f}")
    if p.oracle is not None:
        o = p.oracle.evaluation
        t.add_row(
            "oracle (best static placement) outage pr / nr / net",
            f"{fmt_outage(o.outage_priority)} / {fmt_outage(o.outage_non_priority)} / "
            f"{fmt_outage(o.outage_network)}",
        )
        t.add_row(
            "oracle waypoints / tuples scored", f"{p.oracle.waypoints} / {p.oracle.tuples_scored}"
        )
        if p.oracle.candidates_raced:
            t.add_row(
                "oracle objective (race of the leaders)",
                f"{p.oracle.objective:.3f} +/- {p.oracle.objective_se:.3f}, runner-up "
                f"+{p.oracle.runner_up_gap:.3f} +/- {p.oracle.runner_up_gap_se:.3f}",
            )
            t.add_row(
                "plan objective mu_pr P_pr + mu_nr P_nr",
                f"{e.objective(sc.radio.mu_pr, sc.radio.mu_nr):.3f}",
            )
        if p.above_oracle:
            t.add_row(
                "WARNING: above the oracle",
                f"network outage {p.oracle_excess:+.0%} relative to the oracle's "
                f"(more than {ORACLE_TOLERANCE:.0%})",
            )
    return t


def preset_table(name: str) -> Table:
    """The preset's choices and the reason for each."""
    t = _PlainTable(title=f"preset {name}")
    t.add_column("setting")
    t.add_column("value")
    t.add_column("why")
    for setting, value, why in PRESET_NOTES.get(name, ()):
        t.add_row(setting, value, why)
    return t


def register(app: typer.Typer) -> None:
    @app.command("plan")
    def plan_cmd(
        preset: PresetOption = None,
        scenario: Annotated[
            Path | None,
            typer.Option(
                help="scenario JSON file, applied on the preset (any field may be left out)"
            ),
        ] = None,
        scheme: Annotated[SchemeOpt, typer.Option(help="condensation scheme")] = SchemeOpt.qap,
        seed: Annotated[int, typer.Option(min=0, help="root of every random draw")] = 0,
        episodes: Annotated[
            int | None, typer.Option(min=1, help="training episodes (default: the preset's)")
        ] = None,
        interference: Annotated[
            InterferenceOpt | None,
            typer.Option(help="full reuse (the letter) or per-cell resource blocks"),
        ] = None,
        reward: Annotated[
            RewardOpt | None,
            typer.Option(
                help="each UAV's own reward, the system reward, or the letter's objective"
            ),
        ] = None,
        max_accel: MaxAccelOpt = None,
        users: UsersFileOpt = None,
        oracle: Annotated[
            bool, typer.Option(help="also compute the best static placement on the graph")
        ] = True,
        output: Annotated[
            Path | None,
            typer.Option(
                help="write the plan JSON here, for export and upload (without it the plan is "
                "only summarised)"
            ),
        ] = None,
        plot: Annotated[
            Path | None, typer.Option(help="draw users, grid, waypoints, graph, trajectories (PNG)")
        ] = None,
    ) -> None:
        """Plan UAV trajectories: condense the candidate grid, learn, roll out and measure outage."""
        sc = load_scenario(
            scenario,
            preset=preset_value(preset),
            episodes=episodes,
            interference=None if interference is None else interference.value,
            reward=None if reward is None else reward.value,
            max_accel_m_s2=max_accel,
            users_file=users,
        )
        # one BLAS/OpenMP thread, as in sweeps and the service: the same plan bit for bit
        # (GC-k-means' inertia sums in another order on more threads)
        with progress_bar(sc.learning.episodes, "training") as advance, one_thread():
            p = plan(sc, scheme=scheme.value, seed=seed, oracle=oracle, progress=advance)
        out = console()
        out.print(summary_table(p))
        if p.scenario.preset is not None:
            out.print(preset_table(p.scenario.preset))
        if output is not None:
            p.save(output)
            out.print(f"plan written to {output}")
        else:
            out.print(
                "plan not written: add --output plan.json to keep it for 'gcqap-mission export' "
                "and 'gcqap-mission upload'"
            )
        if plot is not None:
            from gcqap_mission.plotting import plot_plan

            plot_plan(p, plot)
            out.print(f"plot written to {plot}")
