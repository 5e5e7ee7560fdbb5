"""``python -m sim_vehicle``: the ``gcqap-mission sim`` command on its own (same flags, same exits).

Exit codes as the main CLI (the one mapping, :func:`gcqap_mission.cli.app.run_app`): 0 stopped
cleanly, 1 runtime failure (e.g. a port in use), 2 bad input (one line on stderr naming the flag).
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

import typer

from gcqap_mission.cli.app import run_app
from sim_vehicle.cli import register


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``sim`` with ``argv`` (default: the process arguments); returns the exit code."""
    app = typer.Typer(add_completion=False, pretty_exceptions_enable=False, rich_markup_mode=None)
    register(app)  # a single command: it becomes the program itself
    return run_app(app, argv, prog_name="python -m sim_vehicle")


if __name__ == "__main__":
    sys.exit(main())
