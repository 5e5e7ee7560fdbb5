"""The service's commands, added to ``gcqap-mission`` through the ``gcqap_mission.commands``
entry point: ``serve`` (the REST API under uvicorn), ``keys`` (create, list, revoke API keys)
and ``demo`` (the main job end to end)."""

from __future__ import annotations

import atexit
import contextlib
import datetime as dt
import ipaddress
import os
import signal
import sys
from collections.abc import Sequence
from types import FrameType
from typing import Annotated, Any, NoReturn

import typer

from gcqap_mission.errors import ConfigError

DatabaseOption = Annotated[
    str | None,
    typer.Option(help="SQLAlchemy URL of the store (default GCQAP_DATABASE_URL)"),
]

#: Seconds uvicorn lets open requests finish after SIGTERM/SIGINT before it cancels them.
GRACEFUL_SHUTDOWN_S = 2


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


class _Terminated(Exception):
    """SIGTERM arrived once uvicorn had shut down (see ``serve``)."""


def _raise_terminated(_signum: int, _frame: FrameType | None) -> None:
    raise _Terminated


def _exit_after_shutdown(code: int) -> NoReturn:
    """End the process once the service has shut down, without the interpreter's teardown.

    The service's shutdown has closed what it opened (event streams, links, planning workers,
    the store) and the exit handlers run here (multiprocessing releases its semaphores, logging
    flushes). What is skipped is the teardown that follows them, every module cleared and a few
    hundred thousand objects of the planner's libraries collected one by one: 1-2 s on a busy
    two-core machine, the longest part of a stop, and nothing outside the process sees it.
    """
    atexit._run_exitfuncs()
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(OSError, ValueError):
            stream.flush()
    os._exit(code)


def aligned(headers: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    """``headers`` and ``rows`` as lines of left-aligned columns two spaces apart, each column
    as wide as its widest cell (names, roles and ids differ in length)."""
    widths = [max(len(str(c)) for c in column) for column in zip(headers, *rows, strict=True)]
    return [
        "  ".join(str(c).ljust(w) for c, w in zip(row, widths, strict=True)).rstrip()
        for row in (headers, *rows)
    ]


def _when(at: dt.datetime | None) -> str:
    return "-" if at is None else at.isoformat(timespec="seconds")


def _settings(database: str | None):
    from api.core.config import Settings

    return Settings() if database is None else Settings(database_url=database)


def register(app: typer.Typer) -> None:
    """Add ``serve``, ``keys`` and ``demo`` to the ``gcqap-mission`` app."""

    @app.command("serve")
    def serve_cmd(
        host: Annotated[str, typer.Option(help="address to listen on")] = "127.0.0.1",
        port: Annotated[int, typer.Option(min=1, max=65535, help="TCP port")] = 8000,
        database: DatabaseOption = None,
        log_level: Annotated[str, typer.Option(help="uvicorn log level")] = "info",
    ) -> None:
        """Run the REST API (/v1) under uvicorn.

        It refuses to listen on a non-loopback address while no API key exists
        (create one with ``gcqap-mission keys create --role admin``)."""
        import uvicorn

        from api.db.engine import Database
        from api.db.keys import KeyStore
        from api.main import create_app

        settings = _settings(database)
        if not is_loopback(host):
            db = Database(settings.database_url)
            try:
                keys = KeyStore(db).active_keys()
            finally:
                db.close()
            if keys == 0:
                raise ConfigError(
                    f"refusing to listen on {host} while no API key exists: create one first "
                    "with 'gcqap-mission keys create --role admin'",
                    field="--host",
                )
        app = create_app(settings)

        class Server(uvicorn.Server):
            async def shutdown(self, sockets: list[Any] | None = None) -> None:
                # Before uvicorn waits for open connections: end the event streams and stop
                # the running jobs, so requests waiting on them answer and nothing is cancelled.
                hook = getattr(app.state, "begin_shutdown", None)
                if hook is not None:
                    hook()
                await super().shutdown(sockets=sockets)

        config = uvicorn.Config(
            app,
            host=host,
            port=port,
            log_level=log_level,
            timeout_graceful_shutdown=GRACEFUL_SHUTDOWN_S,
        )
        # uvicorn catches SIGTERM, shuts down, then raises the signal again under the handler it
        # found. Under the default one the process died of it without running its exit handlers,
        # so multiprocessing never released the planning workers' semaphores and its resource
        # tracker warned of "5 leaked semaphore objects" at every stop. This handler ends the
        # run instead: a clean stop on SIGTERM exits 0, as a service manager expects.
        previous = signal.signal(signal.SIGTERM, _raise_terminated)
        code = 0
        try:
            Server(config).run()
        except _Terminated:
            pass
        except KeyboardInterrupt:  # Ctrl-C, raised again by uvicorn once it has shut down
            code = 130
        finally:
            signal.signal(signal.SIGTERM, previous)
        _exit_after_shutdown(code)

    keys = typer.Typer(help="API keys of the REST service: create, list, revoke.")
    app.add_typer(keys, name="keys")

    @keys.command("create")
    def keys_create(
        role: Annotated[str, typer.Option(help="viewer, planner, operator or admin")],
        name: Annotated[str | None, typer.Option(help="shown in the audit log")] = None,
        database: DatabaseOption = None,
    ) -> None:
        """Create a key and print it, and only it, on stdout (the store keeps its hash)."""
        from api.db.engine import Database
        from api.db.keys import KeyStore
        from api.db.tables import ROLES

        if role not in ROLES:
            raise ConfigError(f"must be one of {', '.join(ROLES)}, not {role!r}", field="--role")
        db = Database(_settings(database).database_url)
        try:
            _record, key = KeyStore(db).create_key(role=role, name=name)
        finally:
            db.close()
        typer.echo(key)

    @keys.command("list")
    def keys_list(database: DatabaseOption = None) -> None:
        """Every key: id, name, role, first characters, created, revoked."""
        from api.db.engine import Database
        from api.db.keys import KeyStore

        db = Database(_settings(database).database_url)
        try:
            records = KeyStore(db).list_keys()
        finally:
            db.close()
        rows = [
            (k.id, k.name, k.role, f"{k.prefix}...", _when(k.created), _when(k.revoked))
            for k in records
        ]
        for line in aligned(("id", "name", "role", "prefix", "created", "revoked"), rows):
            typer.echo(line)

    @keys.command("revoke")
    def keys_revoke(
        key: Annotated[str, typer.Argument(help="the key's id (or its name, if unique)")],
        database: DatabaseOption = None,
    ) -> None:
        """Revoke a key: the service refuses it (401) from the next request on."""
        from api.db.engine import Database
        from api.db.keys import KeyStore
        from api.services.errors import Conflict, UnknownResource

        db = Database(_settings(database).database_url)
        try:
            record = KeyStore(db).revoke_key(key)
        except (UnknownResource, Conflict) as exc:
            raise ConfigError(str(exc), field="KEY") from None
        finally:
            db.close()
        typer.echo(f"revoked {record.id} ({record.name}, {record.role})")

    @app.command("demo")
    def demo_cmd(
        seed: Annotated[int, typer.Option(min=0, help="plan seed")] = 0,
        vehicles: Annotated[int, typer.Option(min=1, max=16, help="simulated vehicles")] = 3,
        speedup: Annotated[
            float, typer.Option(min=1.0, max=200.0, help="simulation speed-up")
        ] = 100.0,
        flight: Annotated[
            float | None,
            typer.Option(
                min=0.0, help="seconds of mission before RTL (default: the whole mission)"
            ),
        ] = None,
    ) -> None:
        """The operator's job end to end through the REST API: service, simulated vehicles,
        plan, upload, in_sync, flight, RTL, flown against planned."""
        import httpx

        from api.demo import run_demo
        from api.demo.processes import DemoError

        try:
            code = run_demo(seed=seed, vehicles=vehicles, speedup=speedup, flight_s=flight)
        except (DemoError, httpx.HTTPError) as exc:
            typer.echo(f"error: demo failed: {exc}", err=True)
            raise typer.Exit(1) from None
        if code:
            raise typer.Exit(code)
