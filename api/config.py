"""Service settings, read from ``GCQAP_*`` environment variables (or a ``.env`` file).

Nothing is built at import: :func:`get_settings` builds (and caches) them on first use, and tests
pass their own :class:`Settings` to :func:`api.main.create_app` or override the dependency.
"""

from __future__ import annotations

from functools import lru_cache

from pydantic import Field, field_validator
from pydantic_settings import BaseSettings, SettingsConfigDict


class Settings(BaseSettings):
    """Settings of the REST service.

    Attributes:
        database_url: SQLAlchemy URL of the plan store (SQLite by default, in the working directory).
        vehicle_urls: Default upload targets, vehicle i gets UAV i and system id i + 1
            (``GCQAP_VEHICLE_URLS='["udpout:127.0.0.1:14540", ...]'``).
        signing_key: MAVLink 2 signing key as 64 hex digits; None = unsigned links.
        upload_timeout_s: Overall budget of one plan upload to one vehicle (all attempts).
        plan_workers: Worker threads that run planning jobs (CPU bound, off the event loop).
    """

    model_config = SettingsConfigDict(env_prefix="GCQAP_", env_file=".env", extra="ignore")

    database_url: str = "sqlite:///./gcqap.db"
    vehicle_urls: list[str] = Field(default_factory=list)
    signing_key: str | None = None
    upload_timeout_s: float = Field(30.0, gt=0)
    plan_workers: int = Field(1, ge=1, le=16)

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


@lru_cache(maxsize=1)
def get_settings() -> Settings:
    """The process's settings, built from the environment on first call."""
    return Settings()


__all__ = ["Settings", "get_settings"]
