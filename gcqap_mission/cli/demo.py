"""``gcqap-mission plan-demo``: the planning half of the demo, without service or vehicles.

The full ``gcqap-mission demo`` (REST service, simulated vehicles, upload, flight) lives in
``api/cli.py`` and is added through the ``gcqap_mission.commands`` entry point; this command is
the fallback that needs neither.
"""

from __future__ import annotations

import typer

from gcqap_mission.cli.common import console, progress_bar
from gcqap_mission.cli.plan import summary_table
from gcqap_mission.model.scenario import Scenario
from gcqap_mission.planner import plan


def register(app: typer.Typer) -> None:
    @app.command("plan-demo")
    def plan_demo_cmd(seed: int = typer.Option(0, min=0, help="plan seed")) -> None:
        """Plan the letter's scenario with GC-QAP and print the summary (no service, no vehicles)."""
        sc = Scenario()
        with progress_bar(sc.learning.episodes, "training") as advance:
            p = plan(sc, scheme="qap", seed=seed, progress=advance)
        console().print(summary_table(p))
