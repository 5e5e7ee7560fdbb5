"""``gcqap-mission bench``: the performance figures of issue 5 beside their targets."""

from __future__ import annotations

import json
import os
import platform
from dataclasses import asdict
from datetime import UTC, datetime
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
        from gcqap_mission.bench import format_table, run_benchmarks

        figs = run_benchmarks(
            quick=quick, repeats=repeats, log=lambda m: typer.echo(f"... {m}", err=True)
        )
        typer.echo(format_table(figs))
        if json_out is not None:
            import numba
            import numpy

            record = {
                "when_utc": datetime.now(UTC).isoformat(timespec="seconds"),
                "quick": quick,
                "machine": {
                    "platform": platform.platform(),
                    "processor": platform.processor() or platform.machine(),
                    "cpus": os.cpu_count(),
                    "python": platform.python_version(),
                    "numpy": numpy.__version__,
                    "numba": numba.__version__,
                },
                "figures": [asdict(f) for f in figs],
            }
            json_out.write_text(json.dumps(record, indent=2))
        if quick:
            typer.echo("(quick mode: small sizes; figures are not comparable with the targets)")
