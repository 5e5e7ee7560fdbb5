"""Helpers shared by the commands: scenario loading with overrides, consoles, progress."""

from __future__ import annotations

import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from gcqap_mission.errors import ConfigError
from gcqap_mission.model.scenario import Scenario, scenario_from_dict


def console() -> Console:
    """Console on stdout (tables); colour only on a terminal, wide tables when piped or captured."""
    probe = Console(file=sys.stdout)
    width = None if probe.is_terminal else 160
    return Console(file=sys.stdout, highlight=False, width=width)


def load_scenario(
    path: Path | None,
    *,
    episodes: int | None = None,
    interference: str | None = None,
    reward: str | None = None,
    users_seed: int | None = None,
    max_accel_m_s2: float | None = None,
) -> Scenario:
    """The scenario of ``path`` (or the defaults) with command-line overrides applied."""
    base = Scenario.load(path) if path is not None else Scenario()
    data: dict[str, Any] = base.model_dump()
    if episodes is not None:
        data["learning"]["episodes"] = episodes
    if reward is not None:
        data["learning"]["reward"] = reward
    if interference is not None:
        data["radio"]["interference"] = interference
    if max_accel_m_s2 is not None:
        data["max_accel_m_s2"] = max_accel_m_s2
    if users_seed is not None and not isinstance(base.users, tuple):
        data["users"]["seed"] = users_seed
    try:
        return scenario_from_dict(data)
    except ConfigError as exc:
        # Name the command-line option behind a field where there is one.
        options = {"learning.episodes": "--episodes"}
        if max_accel_m_s2 is not None:
            options["max_accel_m_s2"] = "--max-accel"
        option = options.get(exc.field or "", exc.field)
        raise ConfigError(str(exc).split(": ", 1)[-1], field=option) from None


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
