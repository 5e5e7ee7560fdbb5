"""``gcqap-mission bench``: the planning performance figures beside their targets."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer


def register(app: typer.Typer) -> None:
    @app.command("bench")
    def bench_cmd(
        quick: Annotated[
            bool, typer.Option("--quick", help="small sizes, one repeat (CI); not the targets")
        ] = False,
        repeats: Annotated[
            int | None, typer.Option(min=1, help="runs per figure (median); default 5, quick 1")
        ] = None,
        json_out: Annotated[
            Path | None,
            typer.Option("--json", help="also write the figures and the machine as JSON here"),
        ] = None,
    ) -> None:
        """Benchmark training, planning, condensation, scale, cold start and memory."""
        from gcqap_mission.bench.figures import format_table, json_record
        from gcqap_mission.bench.planning import run_benchmarks

        figs = run_benchmarks(
            quick=quick, repeats=repeats, log=lambda m: typer.echo(f"... {m}", err=True)
        )
        typer.echo(format_table(figs))
        if json_out is not None:
            json_out.write_text(json.dumps(json_record(figs, quick=quick), indent=2))
        if quick:
            typer.echo("(quick mode: small sizes; figures are not comparable with the targets)")
