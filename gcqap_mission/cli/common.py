"""Helpers shared by the commands: scenario loading with overrides, consoles, progress."""

from __future__ import annotations

import json
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from enum import StrEnum
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from gcqap_mission.errors import ConfigError
from gcqap_mission.model.places import users_from_csv
from gcqap_mission.model.scenario import GeneratedUsers, Scenario, scenario_from_dict
from gcqap_mission.presets import DEFAULT_PRESET, PRESET_NAMES, preset_scenario

PresetOpt = StrEnum("PresetOpt", {name: name for name in PRESET_NAMES})  # type: ignore[misc]

# plan, compare and reproduce share it
PresetOption = Annotated[
    PresetOpt | None,
    typer.Option(
        "--preset",
        help="named scenario and learner: operational (default: per-cell resource blocks, the "
        "expected-reward learner, 3 m/s^2 vehicles) or letter (the letter as written)",
    ),
]


def preset_value(option: object) -> str | None:
    """The preset name of a ``--preset`` value (None when not given)."""
    return None if option is None else str(getattr(option, "value", option))


def console() -> Console:
    """Console on stdout (tables); colour only on a terminal, wide tables when piped or captured."""
    probe = Console(file=sys.stdout)
    width = None if probe.is_terminal else 160
    return Console(file=sys.stdout, highlight=False, width=width)


def load_scenario(
    path: Path | None,
    *,
    preset: str | None = None,
    episodes: int | None = None,
    interference: str | None = None,
    reward: str | None = None,
    users_seed: int | None = None,
    max_accel_m_s2: float | None = None,
    users_file: Path | None = None,
) -> Scenario:
    """Preset ``preset`` (else the file's ``preset``, else the default, operational) with the
    scenario file ``path`` (a partial scenario: any field may be left out) and the command-line
    overrides applied on top; ``users_file`` (``--users``: GeoJSON or CSV) replaces the users."""
    overrides: dict[str, Any] | None = None
    if path is not None:
        try:
            overrides = json.loads(Path(path).read_text())
        except OSError as exc:
            raise ConfigError(f"cannot read {path}: {exc.strerror}", field="scenario") from None
        except json.JSONDecodeError as exc:
            raise ConfigError(f"{path} is not JSON: {exc}", field="scenario") from None
        if not isinstance(overrides, dict):
            raise ConfigError(f"{path} does not hold a JSON object", field="scenario")
        preset = preset or overrides.get("preset")
    base = preset_scenario(preset or DEFAULT_PRESET, overrides)
    data: dict[str, Any] = base.model_dump()
    if episodes is not None:
        data["learning"]["episodes"] = episodes
    if reward is not None:
        data["learning"]["reward"] = reward
    if interference is not None:
        data["radio"]["interference"] = interference
    if max_accel_m_s2 is not None:
        data["max_accel_m_s2"] = max_accel_m_s2
    if users_seed is not None and isinstance(base.users, GeneratedUsers):
        data["users"]["seed"] = users_seed
    if users_file is not None:
        data["users"] = read_users_file(users_file)
    try:
        return scenario_from_dict(data)
    except ConfigError as exc:
        # Name the command-line option behind a field where there is one.
        options = {"learning.episodes": "--episodes"}
        if users_file is not None:
            options["users"] = "--users"
        if max_accel_m_s2 is not None:
            options["max_accel_m_s2"] = "--max-accel"
        raise exc.renamed(lambda field: options.get(field or "", field)) from None


UsersFileOpt = Annotated[
    Path | None,
    typer.Option(
        "--users",
        help="the users, replacing the scenario's: a GeoJSON FeatureCollection of Points "
        "(property priority: true/false) or a CSV with columns lat, lon and optionally priority",
    ),
]


def read_users_file(path: Path) -> dict[str, Any]:
    """``--users FILE``: a ``.csv`` (columns lat, lon, priority) or a GeoJSON FeatureCollection
    (``.geojson``, ``.json``), as the scenario's ``users``."""
    try:
        text = Path(path).read_text()
    except OSError as exc:
        raise ConfigError(f"cannot read {path}: {exc.strerror}", field="--users") from None
    if path.suffix.lower() == ".csv":
        try:
            return users_from_csv(text, source=str(path))
        except ValueError as exc:
            raise ConfigError(str(exc), field="--users") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ConfigError(f"{path} is neither a .csv nor GeoJSON: {exc}", field="--users") from None
    if not isinstance(data, dict) or data.get("type") != "FeatureCollection":
        raise ConfigError(
            f"{path} is not a GeoJSON FeatureCollection of user Points", field="--users"
        )
    return data


@contextmanager
def progress_bar(total: int, description: str) -> Iterator[Any]:
    """A rich progress bar on stderr, shown only on a terminal; yields ``advance(done, total)``."""
    err = Console(file=sys.stderr)
    bar = Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        console=err,
        transient=True,
        disable=not err.is_terminal,
    )
    with bar:
        task = bar.add_task(description, total=total)

        def advance(done: int, _total: int | None = None) -> None:
            bar.update(task, completed=done)

        yield advance


def fmt_outage(value: float) -> str:
    return "n/a" if value != value else f"{value:.4f}"  # nan != nan


__all__ = ["console", "fmt_outage", "load_scenario", "progress_bar"]
