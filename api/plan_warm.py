"""Imported by the planning fork server (:mod:`api.plan_process`) and by nothing else: runs the
tiny plans of ``gcqap-mission warmup`` once, so that every planning worker forks with the numba
kernels and the planner's lazy imports already loaded (a first plan in a cold worker spends
1.4-1.8 s loading them; in a worker forked from a warm server, 12 ms for a small plan).
"""

from __future__ import annotations

from gcqap_mission.cli.warmup import warm_up

WARM_UP_S = warm_up()
