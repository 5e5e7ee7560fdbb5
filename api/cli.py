"""The service's commands, added to ``gcqap-mission`` through the ``gcqap_mission.commands``
entry point: ``serve`` (the REST API under uvicorn) and ``demo`` (the main job end to end)."""

from __future__ import annotations

from typing import Annotated

import typer


def register(app: typer.Typer) -> None:
    """Add ``serve`` and ``demo`` to the ``gcqap-mission`` app."""

    @app.command("serve")
    def serve_cmd(
        host: Annotated[str, typer.Option(help="address to listen on")] = "127.0.0.1",
        port: Annotated[int, typer.Option(min=1, max=65535, help="TCP port")] = 8000,
        database: Annotated[
            str | None,
            typer.Option(help="SQLAlchemy URL of the plan store (default GCQAP_DATABASE_URL)"),
        ] = None,
        log_level: Annotated[str, typer.Option(help="uvicorn log level")] = "info",
    ) -> None:
        """Run the REST API (plans, missions, uploads) under uvicorn."""
        import uvicorn

        from api.config import Settings
        from api.main import create_app

        settings = Settings() if database is None else Settings(database_url=database)
        uvicorn.run(create_app(settings), host=host, port=port, log_level=log_level)

    @app.command("demo")
    def demo_cmd(
        seed: Annotated[int, typer.Option(min=0, help="plan seed")] = 0,
        vehicles: Annotated[int, typer.Option(min=1, max=16, help="simulated vehicles")] = 3,
        speedup: Annotated[float, typer.Option(min=1.0, help="simulation speed-up")] = 20.0,
        flight: Annotated[float, typer.Option(min=0.0, help="seconds of flight to show")] = 5.0,
    ) -> None:
        """The main job end to end: API, simulated vehicles, plan, missions, upload, flight."""
        from api.demo import run_demo

        code = run_demo(seed=seed, vehicles=vehicles, speedup=speedup, flight_s=flight)
        if code:
            raise typer.Exit(code)
