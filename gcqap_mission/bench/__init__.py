"""Benchmarks of the library: every figure is a :class:`Figure` (name, value, unit, target).

- :mod:`gcqap_mission.bench.figures`: the :class:`Figure` record, its table and its JSON record.
- :mod:`gcqap_mission.bench.planning`: training, condensation, whole-plan, scale, cold-start and
  memory figures against their targets; run by ``gcqap-mission bench`` (``make bench``).
- :mod:`gcqap_mission.bench.mavlink`: mission uploads of our client beside MAVSDK against vehicles
  given by URL; this package starts no vehicles.

The benchmarks that start simulated vehicles (capacity of one process, uploads at 0/20/40 % loss)
import ``sim_vehicle`` and therefore live above this package, in :mod:`sim_vehicle.bench`
(``python -m sim_vehicle.bench``, ``make bench-mavlink``), and report the same :class:`Figure`.
Importing this package is cheap: the benchmark modules load only when imported themselves.
"""

from __future__ import annotations

from gcqap_mission.bench.figures import Figure, format_table, json_record

__all__ = ["Figure", "format_table", "json_record"]
