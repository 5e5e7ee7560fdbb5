"""Cells of a sweep: one (scenario, scheme, seed, oracle) each, keyed by a stable hash.

A cell's hash covers its full configuration: the validated Scenario JSON of its grid point
(canonical: keys sorted), the scheme, the seed, the oracle flag, whether the seed draws the user
layout, and the code version (the package version). The same cell has the same hash on any
machine and in any run, so a results file knows which cells it already holds.
"""

from __future__ import annotations

import functools
import hashlib
import itertools
import json
import subprocess
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

from gcqap_mission.errors import ConfigError
from gcqap_mission.model.scenario import GeneratedUsers, Scenario
from gcqap_mission.presets import deep_merge, preset_scenario
from gcqap_mission.sweep.spec import SweepSpec, check_size

# Bumped when the meaning of a hash changes (what it covers, how it is computed).
_HASH_SCHEME = "gcqap-sweep-cell/1"


@functools.cache
def code_version() -> str:
    """The package version: part of every cell's hash (a new release reruns every cell)."""
    try:
        return version("gcqap-mission")
    except PackageNotFoundError:  # pragma: no cover - running from a bare source tree
        return "0+unknown"


@functools.cache
def git_commit() -> str | None:
    """The commit of the source tree when it is a git checkout (recorded, not hashed)."""
    root = Path(__file__).resolve().parents[2]
    try:
        out = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            timeout=5,
            check=False,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    commit = out.stdout.strip()
    return commit if out.returncode == 0 and len(commit) == 40 else None


@dataclass(frozen=True, slots=True)
class Cell:
    """One plan of a sweep.

    Attributes:
        hash: Stable key of the full configuration (32 hex digits).
        params: The grid point, ``(dotted field, validated value)`` in grid order.
        scenario_json: Validated Scenario JSON of the grid point (before the seed's users).
        scheme: Condensation scheme.
        seed: Plan seed (and user-layout seed when ``vary_users``).
        oracle: Whether the plan computes the static oracle.
        vary_users: Whether ``seed`` also draws a generated user layout.
        preset: The preset the scenario was built from (``None`` for a bare Scenario).
        keep_plan: Store the whole plan's JSON in the row (``plan_json``); not part of the hash
            (it changes no figure).
    """

    hash: str
    params: tuple[tuple[str, Any], ...]
    scenario_json: str
    scheme: str
    seed: int
    oracle: bool
    vary_users: bool
    preset: str | None
    keep_plan: bool = False

    def scenario(self) -> Scenario:
        """The scenario this cell plans (the seed's user layout applied)."""
        return cell_scenario(self.scenario_json, seed=self.seed, vary_users=self.vary_users)


def cell_scenario(scenario_json: str, *, seed: int, vary_users: bool) -> Scenario:
    """The Scenario of a grid point for ``seed``: generated users drawn from ``seed`` if asked."""
    sc = _parsed(scenario_json)
    if vary_users and isinstance(sc.users, GeneratedUsers):  # listed or GeoJSON users stay
        return sc.with_updates(users={**sc.users.model_dump(), "seed": seed})
    return sc


@functools.lru_cache(maxsize=64)
def _parsed(scenario_json: str) -> Scenario:
    return Scenario.from_json(scenario_json)


def _point_digest(scenario_json: str) -> str:
    canonical = json.dumps(json.loads(scenario_json), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(canonical.encode()).hexdigest()


def cell_hash(
    scenario_json: str,
    *,
    scheme: str,
    seed: int,
    oracle: bool,
    vary_users: bool,
    version: str | None = None,
) -> str:
    """The stable key of one cell's full configuration (see the module docstring)."""
    return _hash(_point_digest(scenario_json), scheme, seed, oracle, vary_users, version)


def _hash(
    digest: str, scheme: str, seed: int, oracle: bool, vary_users: bool, version: str | None
) -> str:
    key = "|".join(
        (
            _HASH_SCHEME,
            digest,
            scheme,
            str(seed),
            str(int(oracle)),
            str(int(vary_users)),
            version or code_version(),
        )
    )
    return hashlib.sha256(key.encode()).hexdigest()[:32]


def _nested(dotted: str, value: object) -> dict[str, Any]:
    out: dict[str, Any] = {}
    node = out
    parts = dotted.split(".")
    for part in parts[:-1]:
        node = node.setdefault(part, {})
    node[parts[-1]] = value
    return out


def _value_at(data: Mapping[str, Any], dotted: str) -> Any:
    node: Any = data
    for part in dotted.split("."):
        node = node[part]
    return node


def _point_scenario(spec: SweepSpec, point: Mapping[str, Any]) -> Scenario:
    overrides: dict[str, Any] = dict(spec.scenario)
    for key, value in point.items():
        overrides = deep_merge(overrides, _nested(key, value))
    try:
        return preset_scenario(spec.preset, overrides)
    except ConfigError as exc:
        if exc.field == "preset":
            raise
        (field, message), *others = (_spec_problem(f, m, point) for f, m in exc.problems)
        raise ConfigError(message, field=field, also=others) from None


def _spec_problem(field: str | None, message: str, point: Mapping[str, Any]) -> tuple[str, str]:
    """A problem of a grid point's scenario as the SPEC names it: the grid field that set the
    value, else ``scenario.<field>`` with the grid point."""
    inner = field or ""
    for key, value in point.items():
        if inner == key or inner.startswith(key + ".") or key.startswith(inner + "."):
            return f"grid.{key}", f"value {json.dumps(value)}: {message}"
    grid_note = f" (at grid point {json.dumps(dict(point))})" if point else ""
    return (f"scenario.{inner}" if inner else "scenario"), message + grid_note


def expand(spec: SweepSpec, *, confirmed: bool = False, version: str | None = None) -> list[Cell]:
    """Every cell of ``spec``: grid points in order, then schemes, then seeds.

    Raises:
        ConfigError: naming the SPEC field (``grid.<key>`` for a value the Scenario refuses,
            ``scenario.<field>`` for a bad base override, ``grid`` when too many cells).
    """
    check_size(spec, confirmed=confirmed)
    keys = list(spec.grid)
    cells: list[Cell] = []
    for values in itertools.product(*(spec.grid[k] for k in keys)):
        point = dict(zip(keys, values, strict=True))
        sc = _point_scenario(spec, point)
        cells.extend(
            _cells_of_point(
                sc,
                schemes=spec.schemes,
                seeds=spec.seeds,
                oracle=spec.oracle,
                vary_users=spec.vary_users,
                keys=keys,
                version=version,
            )
        )
    return cells


def _cells_of_point(
    sc: Scenario,
    *,
    schemes: Sequence[str],
    seeds: Iterable[int],
    oracle: bool,
    vary_users: bool,
    keys: Sequence[str],
    version: str | None,
) -> list[Cell]:
    sj = sc.model_dump_json()
    data = json.loads(sj)
    params = tuple((k, _value_at(data, k)) for k in keys)
    digest = _point_digest(sj)
    return [
        Cell(
            hash=_hash(digest, scheme, seed, oracle, vary_users, version),
            params=params,
            scenario_json=sj,
            scheme=scheme,
            seed=seed,
            oracle=oracle,
            vary_users=vary_users,
            preset=sc.preset,
        )
        for scheme in schemes
        for seed in seeds
    ]


def scenario_cells(
    scenario: Scenario,
    *,
    schemes: Sequence[str],
    seeds: Iterable[int],
    oracle: bool = True,
    vary_users: bool = True,
    params: Mapping[str, Any] | None = None,
    keep_plan: bool | Iterable[int] = False,
    version: str | None = None,
) -> list[Cell]:
    """Cells of one ready-made Scenario (what ``compare`` and ``reproduce`` run): every scheme x
    every seed. ``params`` labels the cells (columns of the rows), e.g. ``{"num_uavs": 3}``;
    ``keep_plan`` (all cells, or the seeds listed) stores each plan's JSON in its row."""
    from gcqap_mission.planner import make_condenser

    for scheme in schemes:
        make_condenser(scheme, scenario)  # ConfigError(field="scheme") for an unknown name
    seeds = list(seeds)
    for s in seeds:
        if s < 0:
            raise ConfigError("seeds must be >= 0", field="seeds")
    cells = _cells_of_point(
        scenario,
        schemes=schemes,
        seeds=seeds,
        oracle=oracle,
        vary_users=vary_users,
        keys=(),
        version=version,
    )
    keep = set(seeds) if keep_plan is True else set() if keep_plan is False else set(keep_plan)
    if params or keep:
        labels = tuple(params.items()) if params else ()
        cells = [
            Cell(
                hash=c.hash,
                params=labels,
                scenario_json=c.scenario_json,
                scheme=c.scheme,
                seed=c.seed,
                oracle=c.oracle,
                vary_users=c.vary_users,
                preset=c.preset,
                keep_plan=c.seed in keep,
            )
            for c in cells
        ]
    return cells


__all__ = [
    "Cell",
    "cell_hash",
    "cell_scenario",
    "code_version",
    "expand",
    "git_commit",
    "scenario_cells",
]
