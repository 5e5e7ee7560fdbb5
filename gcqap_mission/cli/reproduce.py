"""``gcqap-mission reproduce``: the letter's experiments and a report of each claim beside ours."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from gcqap_mission.cli.common import console, progress_bar


def register(app: typer.Typer) -> None:
    @app.command("reproduce")
    def reproduce_cmd(
        seeds: Annotated[int, typer.Option(min=2, help="seeds (scenarios) per cell")] = 20,
        jobs: Annotated[int, typer.Option(min=1, help="plans run at once in worker processes")] = 1,
        out: Annotated[Path, typer.Option(help="directory of the CSV and the figures")] = Path(
            "docs/reproduction"
        ),
        report: Annotated[
            Path | None,
            typer.Option(help="the Markdown report (default: OUT/../REPRODUCTION.md)"),
        ] = None,
        quick: Annotated[
            bool,
            typer.Option(help="a scaled-down world (40 users, 12 waypoints): seconds, same path"),
        ] = False,
    ) -> None:
        """Run the letter's experiments under `letter`, `letter-rb` and `operational`: outage per
        class and scheme with 95 % CIs, paired comparisons, Fig. 2a-d and Fig. 3, condensation
        times, the oracle, and each of the letter's claims with a verdict."""
        from gcqap_mission.reproduce import reproduction_cells, run_reproduction, write_outputs

        seed_list = list(range(seeds))
        total = len(reproduction_cells(seed_list, quick=quick))
        with progress_bar(total, "plans") as advance:
            rows = run_reproduction(seed_list, jobs=jobs, quick=quick, progress=advance)
        command = f"gcqap-mission reproduce --seeds {seeds}" + (" --quick" if quick else "")
        target = report if report is not None else out.parent / "REPRODUCTION.md"
        written = write_outputs(rows, out, report=target, command=command)
        c = console()
        for name, path in written.items():
            c.print(f"{name}: {path}")
