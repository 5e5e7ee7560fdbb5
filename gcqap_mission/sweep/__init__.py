"""Sweeps: many plans over a grid of scenario fields, schemes and seeds, on any backend.

>>> from gcqap_mission.sweep import LocalBackend, aggregate, parse_spec, run_sweep
>>> spec = parse_spec('{"preset": "letter", "grid": {"num_uavs": [2, 3]}, "seeds": 5}')
>>> with LocalBackend(jobs=2) as backend:  # doctest: +SKIP
...     out = run_sweep(spec, results="runs.parquet", backend=backend)
>>> aggregate(out.rows, keys=out.param_names)  # doctest: +SKIP

``spec`` validates a SPEC, ``cells`` expands it into hashed cells, ``engine`` runs them on a
``backends`` backend into a ``store`` results file, ``aggregate`` summarises over seeds and
``sizing`` answers "how many UAVs" questions with it.
"""

from gcqap_mission.sweep.aggregate import aggregate, mean_ci, to_markdown, write_summary
from gcqap_mission.sweep.backends import BackendError, DaskBackend, LocalBackend, dask_available
from gcqap_mission.sweep.cells import Cell, cell_hash, code_version, expand, scenario_cells
from gcqap_mission.sweep.engine import CellFailed, SweepOutcome, run_cells, run_sweep
from gcqap_mission.sweep.spec import SweepSpec, load_spec, parse_spec, spec_from_dict
from gcqap_mission.sweep.store import ResultsStore, read_rows
from gcqap_mission.sweep.worker import TIMING_COLUMNS, limit_threads

__all__ = [
    "BackendError",
    "Cell",
    "CellFailed",
    "DaskBackend",
    "LocalBackend",
    "ResultsStore",
    "SweepOutcome",
    "SweepSpec",
    "TIMING_COLUMNS",
    "aggregate",
    "cell_hash",
    "code_version",
    "dask_available",
    "expand",
    "limit_threads",
    "load_spec",
    "mean_ci",
    "parse_spec",
    "read_rows",
    "run_cells",
    "run_sweep",
    "scenario_cells",
    "spec_from_dict",
    "to_markdown",
    "write_summary",
]
