"""``python -m sim_vehicle``: the ``gcqap-mission sim`` command on its own (same flags, same exits).

Exit codes as the main CLI: 0 stopped cleanly, 1 runtime failure (e.g. a port in use),
2 bad input (one line on stderr naming the flag).
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

import click
import typer

from gcqap_mission.errors import ConfigError, GcqapError
from sim_vehicle.cli import register


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``sim`` with ``argv`` (default: the process arguments); returns the exit code."""
    app = typer.Typer(add_completion=False, pretty_exceptions_enable=False, rich_markup_mode=None)
    register(app)  # a single command: it becomes the program itself
    command = typer.main.get_command(app)
    try:
        command.main(
            args=list(sys.argv[1:] if argv is None else argv),
            prog_name="python -m sim_vehicle",
            standalone_mode=False,
        )
    except click.exceptions.Exit as exc:
        return int(exc.exit_code)
    except click.UsageError as exc:
        typer.echo(f"error: {exc.format_message()}".replace("\n", " "), err=True)
        return 2
    except ConfigError as exc:
        typer.echo(f"error: {exc}".replace("\n", " "), err=True)
        return 2
    except GcqapError as exc:
        typer.echo(f"error: {type(exc).__name__}: {exc}".replace("\n", " "), err=True)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
