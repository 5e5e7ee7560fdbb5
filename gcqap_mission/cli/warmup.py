"""``gcqap-mission warmup``: compile every numba kernel into the on-disk cache, once per machine.

The fast engine's kernels compile on first use (about 15 s of CPU on a 2-core machine) and are
then loaded from numba's on-disk cache by every later process (a first plan then takes ~2 s).
``make install`` runs this once, so the first plan a user runs does not pay for compilation.
"""

from __future__ import annotations

import time

import typer

from gcqap_mission.model.params import RadioParams
from gcqap_mission.model.scenario import GeneratedUsers, LearningParams, Scenario
from gcqap_mission.planner import SCHEMES, plan


def warm_up() -> float:
    """Run tiny plans that reach every kernel (all schemes, both interference options, the
    oracle, mission conversion); returns the wall time in seconds."""
    from gcqap_mission.mission.convert import plan_to_missions

    start = time.perf_counter()
    for interference in ("full", "rb"):
        sc = Scenario(
            users=GeneratedUsers(count=12, seed=0),
            num_waypoints=9,
            grid_spacing_m=100.0,
            v_max_m_s=30.0,
            radio=RadioParams(interference=interference),
            learning=LearningParams(episodes=2, slots_per_episode=3, eval_rollouts=1),
        )
        for scheme in SCHEMES:
            plan_to_missions(plan(sc, scheme=scheme, seed=0))
    return time.perf_counter() - start


def register(app: typer.Typer) -> None:
    @app.command("warmup")
    def warmup_cmd() -> None:
        """Compile the fast engine's kernels into the on-disk cache (later processes start warm)."""
        typer.echo(f"kernels compiled and cached in {warm_up():.1f} s")
