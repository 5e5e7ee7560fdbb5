"""Service settings, read from ``GCQAP_*`` environment variables (or a ``.env`` file).

Nothing is built at import: :func:`get_settings` builds (and caches) them on first use, and tests
pass their own :class:`Settings` to :func:`api.main.create_app` or override the dependency.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from pydantic import Field, field_validator, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

from api.core.tiles import open_mbtiles
from gcqap_mission.errors import ConfigError

LOOPBACK_NAMES = ["127.0.0.1", "::1", "localhost"]


@dataclass(frozen=True, slots=True, kw_only=True)
class Limits:
    """Size limits of one plan job (defaults: :class:`Settings`)."""

    max_users: int = 2_000
    max_uavs: int = 16
    max_waypoints: int = 200
    max_episodes: int = 20_000
    max_candidates: int = 40_000
    max_work: float = 1e10


class Settings(BaseSettings):
    """Settings of the REST service.

    Attributes:
        database_url: SQLAlchemy URL of the store (SQLite by default, in the working directory;
            ``postgresql+psycopg://user:password@host:5432/db`` for PostgreSQL).
        allowed_hosts: Host names (without port) the service answers to; any other Host header
            gets 400 (DNS rebinding). ``["*"]`` turns the check off.
        vehicle_hosts: Hosts (IP addresses or CIDR networks, ``localhost``) registered vehicle
            URLs may name; loopback by default.
        link_timeout_s: A vehicle link is lost when no HEARTBEAT came for this long.
        event_retention: Events kept for ``GET /v1/events`` replays (Last-Event-ID).
        signing_key: MAVLink 2 signing key as 64 hex digits; None = unsigned links.
        upload_timeout_s: Overall budget of one plan upload to one vehicle (all attempts).
        plan_workers: Plan jobs computed at once, each in its own worker process (CPU bound).
        max_queued_jobs: Plan jobs waiting for a worker at most (then 429 with Retry-After);
            sweeps waiting to run at most, likewise.
        data_dir: The service's files: each sweep's results, ``DATA_DIR/sweeps/ID.parquet``.
        sweep_workers: Worker processes of the service's own pool that run sweeps' plans.
        sweep_scheduler: ``tcp://HOST:PORT`` of a dask.distributed scheduler: sweeps run on that
            cluster instead of the service's pool (needs ``gcqap-mission[dask]``).
        max_body_bytes: Largest request body (then 413).
        max_in_flight: Requests worked on at once at most (event streams and health not
            counted; a plan request waiting with ``?wait=true`` gives its place back while it
            waits). One more waits in a queue; see ``max_waiting``. Small on purpose: the
            service answers from one event loop, and each request worked on beside it delays
            every other answer (measured under a flood on 2 cores: 4 at once keep
            ``/v1/health`` p99 under 100 ms, 8 do not always, 32 give 0.2-0.4 s).
        max_waiting: Requests waiting for a place at most; one more gets 429 with Retry-After
            before any work is done for it. Fewer than the connections of a flood: a queue
            that holds every client's request keeps them all waiting on real work, the
            clients slow down to the service's pace and nothing is refused (measured: 64
            waiting for 2 s under 50 pipelining clients brought the service down to 125
            answers a second, 26 s apiece; 16 for 0.25 s kept it at ~950 a second).
        queue_timeout_s: A request that waited this long for a place gets 429 with Retry-After
            (a place is held for milliseconds: a longer wait means the service is overloaded).
        rate_per_key: Requests a second one ``Authorization`` value may make, on average (a
            burst of as many is allowed); past it, 429 with Retry-After before any work.
        max_users .. max_work: Size limits of one plan job (then 422 naming the field).
        console_tile_url: Basemap tiles of the console's map, an ``http(s)://`` template with
            ``{z}``, ``{x}`` and ``{y}`` (slippy-map tiles); None (the default): no basemap, the
            console fetches nothing from elsewhere.
        console_tile_attribution: The tiles' attribution, shown under the map (an MBTiles
            file's own ``attribution`` metadata when this is not set).
        console_tiles: A local MBTiles file of the console's basemap (an SQLite tile set, see
            :mod:`api.core.tiles`), served by the service itself at ``/v1/console/tiles/{z}/{x}/{y}``;
            not beside ``console_tile_url``. Neither: the map's background is blank, with a
            graticule.
    """

    model_config = SettingsConfigDict(env_prefix="GCQAP_", env_file=".env", extra="ignore")

    database_url: str = "sqlite:///./gcqap.db"
    allowed_hosts: list[str] = Field(default_factory=lambda: list(LOOPBACK_NAMES))
    vehicle_hosts: list[str] = Field(default_factory=lambda: list(LOOPBACK_NAMES))
    signing_key: str | None = None
    upload_timeout_s: float = Field(30.0, gt=0)
    link_timeout_s: float = Field(3.0, gt=0)
    event_retention: int = Field(5000, ge=10)
    plan_workers: int = Field(1, ge=1, le=16)
    max_queued_jobs: int = Field(8, ge=0, le=10_000)
    data_dir: Path = Path("gcqap-data")
    sweep_workers: int = Field(1, ge=1, le=256)
    sweep_scheduler: str | None = None
    max_body_bytes: int = Field(1_048_576, ge=1024)
    max_in_flight: int = Field(4, ge=1, le=10_000)
    max_waiting: int = Field(16, ge=0, le=100_000)
    queue_timeout_s: float = Field(0.25, gt=0, le=600, allow_inf_nan=False)
    rate_per_key: float = Field(100.0, gt=0, allow_inf_nan=False)
    max_users: int = Field(2_000, ge=1)
    max_uavs: int = Field(16, ge=1)
    max_waypoints: int = Field(200, ge=1)
    max_episodes: int = Field(20_000, ge=1)
    max_candidates: int = Field(40_000, ge=1)
    max_work: float = Field(1e10, gt=0)
    console_tile_url: str | None = None
    console_tile_attribution: str | None = Field(None, max_length=200)
    console_tiles: Path | None = None

    @field_validator("signing_key")
    @classmethod
    def _hex_key(cls, value: str | None) -> str | None:
        if value is None or value == "":
            return None
        try:
            key = bytes.fromhex(value)
        except ValueError:
            raise ValueError("signing_key must be 64 hex digits") from None
        if len(key) != 32:
            raise ValueError("signing_key must be 64 hex digits (32 bytes)")
        return value

    @field_validator("console_tile_url")
    @classmethod
    def _tile_url(cls, value: str | None) -> str | None:
        if value is None or value == "":
            return None
        if not value.startswith(("http://", "https://")) or any(
            f"{{{p}}}" not in value for p in "zxy"
        ):
            raise ValueError("console_tile_url must be an http(s) URL with {z}, {x} and {y}")
        return value

    @field_validator("console_tiles", mode="before")
    @classmethod
    def _mbtiles(cls, value: object) -> Path | None:
        if value is None or value == "":
            return None
        path = Path(str(value))
        open_mbtiles(path)  # ConfigError is a ValueError: reported naming this field
        return path

    @model_validator(mode="after")
    def _one_basemap(self) -> Settings:
        if self.console_tiles is not None and self.console_tile_url is not None:
            raise ValueError(
                "console_tiles and console_tile_url both set: the console's map has one basemap, "
                "a local MBTiles file or a tile server (unset one)"
            )
        return self

    @field_validator("console_tile_attribution")
    @classmethod
    def _attribution(cls, value: str | None) -> str | None:
        return value.strip() or None if value is not None else None

    @field_validator("sweep_scheduler")
    @classmethod
    def _scheduler(cls, value: str | None) -> str | None:
        if value is None or value == "":
            return None
        from gcqap_mission.sweep.backends import DaskBackend

        try:
            DaskBackend(scheduler=value)  # checks the address, connects to nothing
        except ConfigError as exc:
            raise ValueError(str(exc).split(": ", 1)[-1]) from None
        return value

    @field_validator("allowed_hosts", "vehicle_hosts")
    @classmethod
    def _hosts(cls, value: list[str]) -> list[str]:
        hosts = [h.strip().lower().strip("[]") for h in value if h.strip()]
        if not hosts:
            raise ValueError("at least one host")
        return hosts

    def limits(self) -> Limits:
        return Limits(
            max_users=self.max_users,
            max_uavs=self.max_uavs,
            max_waypoints=self.max_waypoints,
            max_episodes=self.max_episodes,
            max_candidates=self.max_candidates,
            max_work=self.max_work,
        )


@lru_cache(maxsize=1)
def get_settings() -> Settings:
    """The process's settings, built from the environment on first call."""
    return Settings()


__all__ = ["Limits", "LOOPBACK_NAMES", "Settings", "get_settings"]
