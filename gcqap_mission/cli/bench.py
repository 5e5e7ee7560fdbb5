"""``gcqap-mission bench``: the performance figures of issue 5 beside their targets."""

from __future__ import annotations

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
    ) -> None:
        """Benchmark training, planning, condensation, scale, cold start and memory."""
        from gcqap_mission.bench import format_table, run_benchmarks

        figs = run_benchmarks(
            quick=quick, repeats=repeats, log=lambda m: typer.echo(f"... {m}", err=True)
        )
        typer.echo(format_table(figs))
        if quick:
            typer.echo("(quick mode: small sizes; figures are not comparable with the targets)")
