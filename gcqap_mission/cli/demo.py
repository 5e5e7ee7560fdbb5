"""``gcqap-mission demo``: the planning job end to end on the embedded defaults."""

from __future__ import annotations

import typer

from gcqap_mission.cli.common import console, progress_bar
from gcqap_mission.cli.plan import summary_table
from gcqap_mission.model.scenario import Scenario
from gcqap_mission.planner import plan


def register(app: typer.Typer) -> None:
    @app.command("demo")
    def demo_cmd(seed: int = typer.Option(0, min=0, help="plan seed")) -> None:
        """Plan the letter's scenario with GC-QAP and print the summary."""
        sc = Scenario()
        with progress_bar(sc.learning.episodes, "training") as advance:
            p = plan(sc, scheme="qap", seed=seed, progress=advance)
        console().print(summary_table(p))
