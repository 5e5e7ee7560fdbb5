"""The database object: the SQLAlchemy engine and its sessions (SQLite by default, PostgreSQL through
its URL), the schema brought to the newest migration when it opens.

The repositories (:mod:`api.db.plans`, :mod:`api.db.keys`, :mod:`api.db.audit`,
:mod:`api.db.fleet`, :mod:`api.db.sweeps`) each take a :class:`Database` and use only
:meth:`Database.session` and :meth:`Database.transaction`. Every write is one transaction: a failed
or rejected request rolls back and never touches what was stored before. The database is
synchronous; the API calls it from worker threads, never on the event loop.
"""

from __future__ import annotations

from contextlib import AbstractContextManager
from typing import Any

from sqlalchemy import create_engine, event, select
from sqlalchemy.engine import Engine
from sqlalchemy.orm import Session, sessionmaker

from api.db import migrations
from gcqap_mission.errors import ConfigError


class Database:
    """The service's database.

    Args:
        database_url: SQLAlchemy URL (``sqlite:///path.db``, ``postgresql+psycopg://...``).
        migrate: Bring the schema to the newest Alembic migration first (the default; see
            :mod:`api.db.migrations`).

    Raises:
        ConfigError: The URL cannot be parsed or names a driver that is not installed.
    """

    def __init__(self, database_url: str, *, migrate: bool = True) -> None:
        connect_args: dict[str, Any] = {}
        sqlite = database_url.startswith("sqlite")
        if sqlite:
            connect_args["check_same_thread"] = False  # sessions are short, one per call
        try:
            self.engine: Engine = create_engine(database_url, connect_args=connect_args)
        except Exception as exc:  # an unparsable URL or a driver that is not installed
            raise ConfigError(f"cannot use the database: {exc}", field="database_url") from None
        if sqlite:
            event.listen(self.engine, "connect", _sqlite_pragmas)
        if migrate:
            migrations.upgrade(self.engine)
        self._sessions = sessionmaker(self.engine, expire_on_commit=False)

    def session(self) -> Session:
        """A session to read in: ``with db.session() as s: ...`` (nothing it adds is committed)."""
        return self._sessions()

    def transaction(self) -> AbstractContextManager[Session]:
        """A session in a transaction: ``with db.transaction() as s: ...`` commits at the end of
        the block, or rolls back if it raises."""
        return self._sessions.begin()

    def ping(self) -> bool:
        """The database answers a trivial query."""
        try:
            with self.session() as s:
                s.execute(select(1))
            return True
        except Exception:
            return False

    def close(self) -> None:
        self.engine.dispose()


def _sqlite_pragmas(dbapi_connection: Any, _record: Any) -> None:
    cursor = dbapi_connection.cursor()
    cursor.execute("PRAGMA foreign_keys=ON")
    cursor.execute("PRAGMA busy_timeout=5000")
    cursor.execute("PRAGMA journal_mode=WAL")
    cursor.close()


__all__ = ["Database"]
