"""Alembic migrations of the database's schema (:mod:`api.db.tables`), applied when
:class:`~api.db.engine.Database` opens it.

Revisions, oldest first:

- ``0001``: plans and uploads (the schema of the first release, made by ``create_all``);
- ``0002``: the v1 service: plan preset, overrides, progress, who submitted it, start time;
  API keys; the audit log;
- ``0003``: registered vehicles, upload jobs, flights;
- ``0004``: sweeps submitted through the service.
- ``0005``: plan versions (parent, lineage, version number, start slot, re-plan).

A database made by the first release (tables but no ``alembic_version``) is stamped ``0001``
and upgraded from there; an empty one is built from ``0001`` up.
"""

from __future__ import annotations

from pathlib import Path

from alembic import command
from alembic.config import Config
from alembic.migration import MigrationContext
from alembic.script import ScriptDirectory
from sqlalchemy import inspect
from sqlalchemy.engine import Connection, Engine

FIRST = "0001"


def config(connection: Connection | None = None) -> Config:
    cfg = Config()
    cfg.set_main_option("script_location", str(Path(__file__).parent))
    if connection is not None:
        cfg.attributes["connection"] = connection
    return cfg


def head() -> str:
    rev = ScriptDirectory.from_config(config()).get_current_head()
    assert rev is not None
    return rev


def current(engine: Engine) -> str | None:
    with engine.connect() as conn:
        return MigrationContext.configure(conn).get_current_revision()


def upgrade(engine: Engine, revision: str = "head") -> None:
    """Bring the schema to ``revision`` (the newest by default)."""
    with engine.begin() as conn:
        tables = set(inspect(conn).get_table_names())
        if "alembic_version" not in tables and "plans" in tables:  # the first release's schema
            command.stamp(config(conn), FIRST)
        command.upgrade(config(conn), revision)


def downgrade(engine: Engine, revision: str) -> None:
    with engine.begin() as conn:
        command.downgrade(config(conn), revision)


__all__ = ["FIRST", "config", "current", "downgrade", "head", "upgrade"]
