"""Imported by the planning fork server (:mod:`api.services.plan_process`) and by nothing else: holds the
BLAS and OpenMP thread pools at one thread, then runs the tiny plans of ``gcqap-mission warmup``
once, so that every planning worker forks with the numba kernels and the planner's lazy imports
already loaded (a first plan in a cold worker spends 0.6-1.8 s loading them; in a worker forked
from a warm server, 12 ms for a small plan).

The thread limit comes first, and it is not only for speed: an OpenMP runtime that has started its
thread pool (scikit-learn's k-means does, at its first fit) cannot be used in a process forked
from it (the child waits forever on threads it does not have: a GC-k-means plan hung). With one
thread no pool is started, and every plan of the service computes what a sweep's plan computes
(sweep workers run at one thread too, bit for bit).
"""

from __future__ import annotations

from gcqap_mission.cli.warmup import warm_up
from gcqap_mission.sweep.worker import limit_threads

limit_threads()
WARM_UP_S = warm_up()
