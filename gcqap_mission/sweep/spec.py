"""A sweep specification: a preset, a grid over dotted Scenario fields, schemes, seeds, oracle.

A SPEC file (YAML or JSON) holds one object::

    preset: letter                 # gcqap_mission.presets (default: the default preset)
    scenario: {users: {count: 40}} # optional partial Scenario, deep-merged onto the preset
    grid:                          # dotted Scenario field -> values; the cells are the product
      radio.mu_pr: [15, 40, 60]
      num_uavs: [2, 3]
    schemes: [qap, kmeans]         # default [qap]
    seeds: 5                       # a count (0, 1, ..., 4) or a list of seeds
    oracle: true                   # also compute the best static placement (default true)
    vary_users: true               # seed s also draws the user layout, as compare does (default)

Every error names the field of the SPEC (``grid.radio.mu_pr``, ``seeds``, ...) so the CLI can exit
2 with a one-line reason.
"""

from __future__ import annotations

import json
import math
import types
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    StrictBool,
    ValidationError,
    field_validator,
)

from gcqap_mission.errors import ConfigError
from gcqap_mission.model.scenario import Scenario
from gcqap_mission.planner import SCHEMES, Scheme
from gcqap_mission.presets import DEFAULT_PRESET, check_preset
from gcqap_mission.validation import closest, config_error

#: A sweep larger than this many cells runs only when asked explicitly (``--yes``).
MAX_CELLS_WITHOUT_CONFIRMATION = 100_000
#: No sweep expands beyond this many cells (the cell list and the hash set live in memory).
MAX_CELLS = 10_000_000
# Grid keys that are not parameters of a plan: the preset is the SPEC's own field.
_RESERVED_KEYS = {"preset": "name the preset with the SPEC's 'preset' field"}


class SweepSpec(BaseModel):
    """A validated sweep: ``preset`` x product of ``grid`` x ``schemes`` x ``seeds``.

    The library accepts an empty grid (one point: the preset with ``scenario`` merged on); a SPEC
    file must name at least one grid field (:func:`parse_spec`).
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    preset: str = Field(DEFAULT_PRESET, description="gcqap_mission.presets name")
    scenario: dict[str, Any] = Field(
        default_factory=dict, description="partial Scenario deep-merged onto the preset"
    )
    grid: dict[str, list[Any]] = Field(
        default_factory=dict, description="dotted Scenario field -> list of values"
    )
    schemes: tuple[Scheme, ...] = ("qap",)
    seeds: tuple[int, ...] = Field((0,), description="a count from 0, or a list of seeds")
    oracle: StrictBool = True
    vary_users: StrictBool = Field(
        True, description="seed s also draws the generated user layout (users.seed = s)"
    )

    @field_validator("preset")
    @classmethod
    def _preset(cls, value: str) -> str:
        try:
            return check_preset(value)
        except ConfigError as exc:
            raise ValueError(str(exc).split(": ", 1)[-1]) from None

    @field_validator("seeds", mode="before")
    @classmethod
    def _seeds(cls, value: object) -> tuple[int, ...]:
        if isinstance(value, bool):
            raise ValueError("a count of seeds (an integer >= 1) or a list of seeds")
        if isinstance(value, int):
            if value < 1:
                raise ValueError(f"a count of seeds must be >= 1, not {value}")
            if value > MAX_CELLS:  # every seed is a cell at least
                raise ValueError(f"{value:,} seeds exceed the limit of {MAX_CELLS:,} cells")
            return tuple(range(value))
        if not isinstance(value, list | tuple):
            raise ValueError("a count of seeds (an integer >= 1) or a list of seeds")
        if not value:
            raise ValueError("the list of seeds is empty")
        for s in value:
            if isinstance(s, bool) or not isinstance(s, int) or s < 0:
                raise ValueError(f"seeds must be integers >= 0, not {s!r}")
        if len(set(value)) != len(value):
            raise ValueError("a seed appears twice")
        return tuple(value)

    @field_validator("schemes", mode="before")
    @classmethod
    def _schemes(cls, value: object) -> object:
        if isinstance(value, str):
            value = [value]
        if isinstance(value, list | tuple):
            if not value:
                raise ValueError(f"name at least one scheme of {', '.join(SCHEMES)}")
            names = [v for v in value if isinstance(v, str)]  # others fail the Literal
            if len(set(names)) != len(names):
                raise ValueError("a scheme appears twice")
        return value

    @property
    def cell_count(self) -> int:
        points = math.prod(len(v) for v in self.grid.values())
        return points * len(self.schemes) * len(self.seeds)


def _members(annotation: object) -> list[object]:
    origin = typing.get_origin(annotation)
    if origin is typing.Union or isinstance(annotation, types.UnionType):
        return [m for a in typing.get_args(annotation) for m in _members(a)]
    return [annotation]


def check_field_path(key: str) -> None:
    """Raise :class:`ConfigError` (``field="grid.<key>"``) unless ``key`` names a Scenario field."""
    where = f"grid.{key}"
    if key in _RESERVED_KEYS:
        raise ConfigError(f"not a grid field: {_RESERVED_KEYS[key]}", field=where)
    model: type[BaseModel] = Scenario
    parts = key.split(".")
    for depth, part in enumerate(parts):
        fields = model.model_fields
        if part not in fields:
            close = closest(part, fields)  # suggested as the whole key, as the grid has it
            hint = f" (did you mean {'.'.join([*parts[:depth], close])!r}?)" if close else ""
            owner = "the scenario" if depth == 0 else ".".join(parts[:depth])
            raise ConfigError(f"unknown field {part!r} of {owner}{hint}", field=where)
        if depth == len(parts) - 1:
            return
        subs = [
            m
            for m in _members(fields[part].annotation)
            if isinstance(m, type) and issubclass(m, BaseModel)
        ]
        if not subs:
            raise ConfigError(f"{'.'.join(parts[: depth + 1])} has no sub-fields", field=where)
        model = subs[0]


def validate_spec(spec: SweepSpec) -> SweepSpec:
    """Checks the model cannot make alone: grid paths, values, conflicts (ConfigError naming it)."""
    for key, values in spec.grid.items():
        check_field_path(key)
        if not values:
            raise ConfigError("needs at least one value", field=f"grid.{key}")
        seen: set[str] = set()
        for v in values:
            text = json.dumps(v, sort_keys=True)
            if text in seen:
                raise ConfigError(f"value {text} appears twice", field=f"grid.{key}")
            seen.add(text)
        if spec.vary_users and key == "users.seed":
            raise ConfigError(
                "with vary_users the seed draws the user layout; set vary_users: false "
                "to sweep users.seed",
                field=f"grid.{key}",
            )
    keys = sorted(spec.grid)
    for a, b in zip(keys, keys[1:], strict=False):
        if b.startswith(a + "."):
            raise ConfigError(f"overlaps grid field {a!r}", field=f"grid.{b}")
    return spec


def check_size(spec: SweepSpec, *, confirmed: bool = False) -> int:
    """The number of cells, or :class:`ConfigError` (``field="grid"``) when too many."""
    n = spec.cell_count
    if n > MAX_CELLS:
        raise ConfigError(
            f"{n:,} cells exceed the limit of {MAX_CELLS:,}; split the sweep", field="grid"
        )
    if n > MAX_CELLS_WITHOUT_CONFIRMATION and not confirmed:
        raise ConfigError(
            f"{n:,} cells (over {MAX_CELLS_WITHOUT_CONFIRMATION:,}): pass --yes to run them",
            field="grid",
        )
    return n


def spec_from_dict(data: object, *, require_grid: bool = True) -> SweepSpec:
    """Validate a parsed SPEC object; ``require_grid``: a SPEC file must name a grid."""
    if not isinstance(data, Mapping):
        raise ConfigError("a sweep SPEC must be an object (mapping)", field="spec")
    if require_grid:
        if "grid" not in data:
            for key in data:  # a misspelt grid is an unknown field, not a missing grid
                if isinstance(key, str) and closest(key, SweepSpec.model_fields) == "grid":
                    raise ConfigError("unknown field (did you mean 'grid'?)", field=key)
            raise ConfigError(
                'missing: name at least one field, e.g. {"num_uavs": [2, 3]}', field="grid"
            )
        grid = data["grid"]
        if isinstance(grid, Mapping) and not grid:
            raise ConfigError(
                'empty: name at least one field, e.g. {"num_uavs": [2, 3]}', field="grid"
            )
    try:
        spec = SweepSpec.model_validate(dict(data))
    except ValidationError as exc:
        raise config_error(exc, SweepSpec) from None
    return validate_spec(spec)


def parse_spec(text: str, *, suffix: str = ".yaml") -> SweepSpec:
    """Parse SPEC text: JSON for ``.json``, else YAML (a superset of JSON)."""
    if suffix.lower() == ".json":
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ConfigError(f"not valid JSON: {exc}", field="spec") from None
    else:
        import yaml

        try:
            data = yaml.safe_load(text)
        except yaml.YAMLError as exc:
            first = str(exc).replace("\n", " ")
            raise ConfigError(f"not valid YAML: {first}", field="spec") from None
    return spec_from_dict(data)


def load_spec(path: str | Path) -> SweepSpec:
    """Read and validate a SPEC file (YAML or JSON)."""
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as exc:
        raise ConfigError(f"cannot read {p}: {exc.strerror}", field="spec") from None
    return parse_spec(text, suffix=p.suffix)


__all__ = [
    "MAX_CELLS",
    "MAX_CELLS_WITHOUT_CONFIRMATION",
    "SweepSpec",
    "check_field_path",
    "check_size",
    "load_spec",
    "parse_spec",
    "spec_from_dict",
    "validate_spec",
]
