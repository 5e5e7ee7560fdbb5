"""Assembles the ``gcqap-mission`` command line and maps errors to exit codes.

Each command lives in its own module ``gcqap_mission.cli.<name>`` exposing ``register(app)``.
Packages above ``gcqap_mission`` (``sim_vehicle``) add commands through the entry-point group
``gcqap_mission.commands``, so this package never imports them.

Exit codes: 0 success, 1 a runtime failure (a vehicle that did not answer, a rejected upload),
2 bad input (a one-line reason naming the field on stderr), 130 interrupted.
"""

from __future__ import annotations

import importlib
import logging
import os
import sys
from collections.abc import Sequence
from importlib.metadata import entry_points

import typer

try:  # typer >= 0.25 carries its own copy of click
    from typer._click.exceptions import NoArgsIsHelpError, UsageError
except ImportError:  # pragma: no cover - older typer on real click
    from click.exceptions import NoArgsIsHelpError, UsageError  # type: ignore[assignment]

from gcqap_mission.errors import ConfigError, FormatError, GcqapError, LimitViolation

_log = logging.getLogger(__name__)

# Modules of this package that add commands, in help order.
COMMAND_MODULES = (
    "plan",
    "compare",
    "replan_study",
    "reproduce",
    "sweep",
    "size",
    "export",
    "upload",
    "bench",
    "warmup",
)


def build_app(command: str | None = None) -> typer.Typer:
    """A fresh Typer app with every command registered, or only what adds ``command`` (the
    command line's first word): its module when it is one of this package's, else the plugins'.

    A command's start then imports what it runs and not the rest (``keys list`` no simulator and
    no sweep engine, ``plan`` no simulator and no web service). A name that nothing adds gets the
    whole app, for click's usage error.
    """
    app = _new_app()
    core = None if command is None else command.replace("-", "_")
    if core in COMMAND_MODULES:
        importlib.import_module(f"gcqap_mission.cli.{core}").register(app)
        return app
    if command is None:
        for name in COMMAND_MODULES:
            importlib.import_module(f"gcqap_mission.cli.{name}").register(app)
    _register_plugins(app)
    if command is not None and command not in _names(app):
        return build_app()
    return app


def _new_app() -> typer.Typer:
    app = typer.Typer(
        name="gcqap-mission",
        help="GC-QAP mission planner for UAV aerial base stations, connected over MAVLink.",
        no_args_is_help=True,
        add_completion=False,
        pretty_exceptions_enable=False,
        rich_markup_mode=None,
    )
    # a group even with one command registered (Typer runs a lone command as the app itself)
    app.callback()(_group)
    return app


def _group() -> None:
    pass


def _register_plugins(app: typer.Typer) -> None:
    for ep in entry_points(group="gcqap_mission.commands"):
        try:
            register = ep.load()
        except ImportError as exc:  # an installed plugin that cannot import must not break the CLI
            _log.warning("command %r unavailable: %s", ep.name, exc)
            continue
        register(app)


def _names(app: typer.Typer) -> set[str]:
    commands = {c.name for c in app.registered_commands}
    return {n for n in (*commands, *(g.name for g in app.registered_groups)) if n}


def command_of(argv: Sequence[str] | None) -> str | None:
    """The command ``argv`` (default: the process arguments) names, or None (options first,
    ``--help``, nothing)."""
    args = list(sys.argv[1:] if argv is None else argv)
    return args[0] if args and not args[0].startswith("-") else None


def _fail(message: str, code: int) -> int:
    print(f"error: {message}", file=sys.stderr)  # noqa: T201 - the CLI's one-line reason
    return code


def run_app(app: typer.Typer, argv: Sequence[str] | None = None, *, prog_name: str) -> int:
    """Run a Typer ``app`` on ``argv`` (default: the process arguments) and return the exit code.

    The one mapping of errors to exit codes (see the module docstring), shared by every command
    line of the project (``gcqap-mission``, ``python -m sim_vehicle``, ``python -m
    sim_vehicle.bench``): usage errors and :class:`ConfigError`, :class:`FormatError`,
    :class:`LimitViolation` -> 2 with one line naming the option or field; any other
    :class:`GcqapError` -> 1 with its type; interrupts -> 130. Never raises for these.
    """
    command = typer.main.get_command(app)
    try:
        result = command.main(
            args=list(sys.argv[1:] if argv is None else argv),
            prog_name=prog_name,
            standalone_mode=False,
        )
    except NoArgsIsHelpError as exc:
        typer.echo(exc.ctx.get_help() if exc.ctx else "")
        return 2
    except UsageError as exc:
        where = ""
        if exc.ctx:
            name = exc.ctx.command_path if exc.ctx.parent else prog_name
            where = f" (see '{name} --help')"
        return _fail(exc.format_message().replace("\n", " ") + where, 2)
    except typer.Exit as exc:
        return int(exc.exit_code)
    except typer.Abort:
        return _fail("interrupted", 130)
    except KeyboardInterrupt:
        return _fail("interrupted", 130)
    except (ConfigError, FormatError, LimitViolation) as exc:
        return _fail(str(exc).replace("\n", " "), 2)
    except GcqapError as exc:
        return _fail(f"{type(exc).__name__}: {exc}".replace("\n", " "), 1)
    return int(result) if isinstance(result, int) else 0


def run(argv: Sequence[str] | None = None) -> int:
    """Run the CLI on ``argv`` and return the exit code (never raises for user errors)."""
    return run_app(build_app(command_of(argv)), argv, prog_name="gcqap-mission")


def main() -> None:
    """Console-script entry point."""
    # Every Python process a command starts (the service's planning fork server and its workers,
    # a sweep's workers, multiprocessing's resource tracker) runs without the folder it was
    # started from on its module path: multiprocessing starts them with ``python -c``, which puts
    # that folder first, so a user's api.py (or selectors.py) there would be imported, not ours.
    os.environ["PYTHONSAFEPATH"] = "1"
    sys.exit(run())


__all__ = ["COMMAND_MODULES", "build_app", "command_of", "main", "run", "run_app"]
