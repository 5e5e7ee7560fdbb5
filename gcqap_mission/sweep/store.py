"""The results file: a Parquet dataset directory that survives a killed driver.

``FILE.parquet`` is a directory that ``pandas.read_parquet(FILE)`` (pyarrow) reads as one table::

    FILE.parquet/
      part-<run>-<n>.parquet   rows, written atomically (temporary name, then rename)
      _journal.jsonl           rows finished since the last part, one JSON line each, appended
                               and flushed to the OS as each plan completes
      _lock                    held (flock) by the one driver writing here

A row is in the journal the moment its plan completes, so killing the driver (``kill -9``) loses
none: the next run moves the journal's rows into a part before it starts. Readers skip names
starting with ``_`` or ``.``. A finished sweep compacts its parts into one, sorted by the cell's
parameters, scheme and seed. The same cell (hash) is stored once; a failed cell run again with
``retry_failed`` replaces its failed row at the next compaction (:func:`read_rows` already
prefers the success).
"""

from __future__ import annotations

import json
import logging
import math
import os
import time
import uuid
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from gcqap_mission.errors import ConfigError
from gcqap_mission.sweep.worker import FLOAT_FIGURES, INT_FIGURES

if TYPE_CHECKING:
    import pandas as pd
    import pyarrow as pa

_log = logging.getLogger(__name__)

JOURNAL = "_journal.jsonl"
LOCK = "_lock"
_PART_PREFIX = "part-"

# Columns every row has, before the cell's parameters and after them.
META_COLUMNS = (
    "hash",
    "preset",
    "scheme",
    "seed",
    "oracle",
    "vary_users",
    "code_version",
    "git_commit",
    "run_id",
    "params",
)


def _base_fields(pa: Any) -> tuple[list[Any], list[Any]]:
    head = [
        pa.field("hash", pa.string(), nullable=False),
        pa.field("preset", pa.string()),
        pa.field("scheme", pa.string()),
        pa.field("seed", pa.int64()),
        pa.field("oracle", pa.bool_()),
        pa.field("vary_users", pa.bool_()),
        pa.field("code_version", pa.string()),
        pa.field("git_commit", pa.string()),
        pa.field("run_id", pa.string()),
        pa.field("params", pa.string()),  # the grid point as JSON, whatever its columns
    ]
    tail = [
        *(pa.field(f, pa.float64()) for f in FLOAT_FIGURES),
        *(pa.field(f, pa.int64()) for f in INT_FIGURES),
        pa.field("oracle_tuples_scored", pa.int64()),
        pa.field("oracle_exhaustive", pa.bool_()),
        pa.field("error", pa.string()),
        pa.field("error_type", pa.string()),
        pa.field("error_field", pa.string()),  # ConfigError.field: the parameter to change
        pa.field("plan_json", pa.string()),  # the whole plan, for cells that asked to keep it
        pa.field("time_condensation_s", pa.float64()),
        pa.field("time_training_s", pa.float64()),
        pa.field("time_evaluation_s", pa.float64()),
        pa.field("time_oracle_s", pa.float64()),
        pa.field("time_plan_s", pa.float64()),
        pa.field("time_cell_s", pa.float64()),
        pa.field("worker_peak_rss_mb", pa.float64()),
        pa.field("worker", pa.string()),
        pa.field("finished_at", pa.timestamp("ms", tz="UTC")),
    ]
    return head, tail


def param_type(values: Sequence[Any]) -> Any:
    """The Parquet type of a parameter column from its (validated) values."""
    import pyarrow as pa

    plain = [v for v in values if v is not None]
    if plain and all(isinstance(v, bool) for v in plain):
        return pa.bool_()
    if plain and all(isinstance(v, int) and not isinstance(v, bool) for v in plain):
        return pa.int64()
    if plain and all(isinstance(v, int | float) and not isinstance(v, bool) for v in plain):
        return pa.float64()
    if not plain:
        return pa.float64()  # only nulls (an optional number left unset)
    if all(isinstance(v, str) for v in plain):
        return pa.string()
    return pa.string()  # lists, objects: their JSON


def results_schema(param_types: Mapping[str, Any]) -> pa.Schema:
    """The schema of a sweep's rows: meta columns, one column per grid field, figures, timings."""
    import pyarrow as pa

    head, tail = _base_fields(pa)
    params = [pa.field(name, t) for name, t in param_types.items()]
    return pa.schema([*head, *params, *tail])


def param_value(value: Any, pa_type: Any) -> Any:
    """A parameter as its column stores it (JSON text for lists and objects)."""
    import pyarrow as pa

    if value is None:
        return None
    if pa_type == pa.string() and not isinstance(value, str):
        return json.dumps(value, sort_keys=True)
    return value


class ResultsStore:
    """Append-only rows of one sweep in a Parquet dataset directory (see the module docstring).

    Args:
        path: The results directory (created if missing); ``None`` keeps rows in memory only.
        schema: The rows' schema (:func:`results_schema`); a directory holding parts of another
            schema (other grid fields) is refused with ``ConfigError(field="results")``.
        flush_rows / flush_s: A part is written after this many journal rows or seconds.
    """

    def __init__(
        self,
        path: str | Path | None,
        schema: pa.Schema,
        *,
        flush_rows: int = 256,
        flush_s: float = 10.0,
    ) -> None:
        self.path = None if path is None else Path(path)
        self.schema = schema
        self._flush_rows = flush_rows
        self._flush_s = flush_s
        self._run = time.strftime("%Y%m%dT%H%M%S") + "-" + uuid.uuid4().hex[:8]
        self._parts = 0
        self._pending: list[dict[str, Any]] = []  # rows in the journal, not yet in a part
        self._memory: list[dict[str, Any]] = []
        self._journal: Any = None
        self._last_flush = time.monotonic()
        self._stored: dict[str, bool] = {}  # hash -> failed?
        self._lock: Any = None
        if self.path is not None:
            try:
                self._open()
            except BaseException:
                self.close()
                raise

    # ------------------------------------------------------------------ opening, recovery
    def _open(self) -> None:
        import pyarrow.parquet as pq

        assert self.path is not None
        if self.path.exists() and not self.path.is_dir():
            raise ConfigError(
                f"{self.path} is a file; the results are a Parquet dataset directory "
                "(give a new name)",
                field="results",
            )
        self.path.mkdir(parents=True, exist_ok=True)
        self._lock = _lock(self.path)
        for stale in self.path.glob(".*.tmp"):
            stale.unlink()  # an interrupted part write: its rows are still in the journal
        parts = self._part_files()
        if parts:
            existing = pq.read_schema(parts[0])
            if not existing.remove_metadata().equals(self.schema):
                mine = set(self.schema.names)
                theirs = set(existing.names)
                diff = sorted(mine ^ theirs) or ["column types"]
                raise ConfigError(
                    f"{self.path} holds rows of a sweep with other columns "
                    f"({', '.join(diff)}): use another results file",
                    field="results",
                )
            for part in parts:
                t = pq.read_table(part, columns=["hash", "error"])
                for h, e in zip(
                    t.column("hash").to_pylist(), t.column("error").to_pylist(), strict=True
                ):
                    self._note(h, failed=e is not None)
        recovered = self._read_journal()
        if recovered:
            _log.info("recovered %d rows from the journal of an interrupted run", len(recovered))
            self._pending = recovered
            self._write_part()
        # Rows recovered are in a part now; a line cut short by a killed driver goes too.
        self._journal = (self.path / JOURNAL).open("w", encoding="utf-8")

    def _note(self, h: str, *, failed: bool) -> None:
        # a success wins over a failure of the same cell (retried)
        self._stored[h] = self._stored.get(h, True) and failed

    def part_count(self) -> int:
        """Parquet part files in the directory (a finished, compacted sweep has one)."""
        return 0 if self.path is None else len(self._part_files())

    def _part_files(self) -> list[Path]:
        assert self.path is not None
        return sorted(self.path.glob(f"{_PART_PREFIX}*.parquet"))

    def _read_journal(self) -> list[dict[str, Any]]:
        assert self.path is not None
        journal = self.path / JOURNAL
        if not journal.exists():
            return []
        rows = []
        for n, line in enumerate(journal.read_text(encoding="utf-8").splitlines()):
            try:
                row = json.loads(line)
            except json.JSONDecodeError:
                # only the last line can be cut short (the driver died while writing it);
                # its cell is not stored and runs again
                _log.warning("journal line %d is incomplete; its cell runs again", n + 1)
                continue
            rows.append(row)
        for r in rows:
            self._note(r["hash"], failed=r.get("error") is not None)
        return rows  # a row also in a part (killed between the two) is dropped on reading

    # ------------------------------------------------------------------ queries
    def stored(self) -> dict[str, bool]:
        """Hash -> whether that cell's stored row is a failure."""
        return dict(self._stored)

    # ------------------------------------------------------------------ writing
    def append(self, row: Mapping[str, Any]) -> None:
        """Store one finished row: journal first (safe from a killed driver), parts in batches."""
        row = dict(row)
        self._note(row["hash"], failed=row.get("error") is not None)
        if self.path is None:
            self._memory.append(row)
            return
        self._journal.write(json.dumps(row, allow_nan=True, default=str) + "\n")
        self._journal.flush()
        self._pending.append(row)
        if (
            len(self._pending) >= self._flush_rows
            or time.monotonic() - self._last_flush >= self._flush_s
        ):
            self.flush()

    def flush(self) -> None:
        """Move the journal's rows into a part (atomically), then empty the journal."""
        if self.path is None or not self._pending:
            self._last_flush = time.monotonic()
            return
        self._write_part()
        self._journal.seek(0)
        self._journal.truncate()
        self._journal.flush()

    def _table(self, rows: Iterable[Mapping[str, Any]]) -> pa.Table:
        import pyarrow as pa

        cooked = []
        for r in rows:
            c = dict(r)
            fa = c.get("finished_at")
            if isinstance(fa, str):  # from the journal
                c["finished_at"] = _parse_time(fa)
            for name in FLOAT_FIGURES:
                if c.get(name) is None:
                    c[name] = math.nan
            cooked.append(c)
        return pa.Table.from_pylist(cooked, schema=self.schema)

    def _write_part(self) -> None:
        import pyarrow.parquet as pq

        assert self.path is not None
        self._parts += 1
        name = f"{_PART_PREFIX}{self._run}-{self._parts:05d}.parquet"
        tmp = self.path / f".{name}.tmp"
        pq.write_table(self._table(self._pending), tmp)
        os.replace(tmp, self.path / name)
        self._pending = []
        self._last_flush = time.monotonic()

    def compact(self, *, sort_by: Sequence[str] = ()) -> None:
        """Merge every part into one (failed rows superseded by a success dropped), sorted."""
        if self.path is None:
            return
        self.flush()
        parts = self._part_files()
        if len(parts) <= 1 and not sort_by:
            return
        df = read_rows(self.path)
        if df.empty:
            return
        if sort_by:
            df = df.sort_values(list(sort_by), kind="stable", na_position="first")
        import pyarrow as pa
        import pyarrow.parquet as pq

        table = pa.Table.from_pandas(df, schema=self.schema, preserve_index=False)
        name = f"{_PART_PREFIX}{self._run}-c{len(parts):05d}.parquet"
        tmp = self.path / f".{name}.tmp"
        pq.write_table(table, tmp)
        os.replace(tmp, self.path / name)
        for part in parts:
            if part.name != name:
                part.unlink()

    def rows(self) -> pd.DataFrame:
        """Every stored row (in memory or on disk), one per cell."""
        import pandas as pd

        if self.path is None:
            if not self._memory:
                return self._table([]).to_pandas()
            return _dedupe(pd.DataFrame(self._table(self._memory).to_pandas()))
        self.flush()
        return read_rows(self.path)

    def close(self) -> None:
        """Flush the journal into a part and release the directory (rows stay, resumable)."""
        if self.path is None:
            return
        if self._journal is not None:
            self.flush()
            self._journal.close()
            self._journal = None
            journal = self.path / JOURNAL
            if journal.exists() and journal.stat().st_size == 0:
                journal.unlink()
        if self._lock is not None:
            self._lock.close()  # releases the lock
            self._lock = None


def _lock(path: Path) -> Any:
    """Hold the results directory for this process (two drivers would interleave the journal).
    The lock dies with the process, so a killed driver never leaves it behind."""
    import fcntl

    handle = (path / LOCK).open("a+")
    try:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        handle.seek(0)
        owner = handle.read().strip() or "another process"
        handle.close()
        raise ConfigError(
            f"{path} is in use by another sweep ({owner}); wait for it or use another results "
            "directory",
            field="results",
        ) from None
    handle.seek(0)
    handle.truncate()
    handle.write(f"pid {os.getpid()}")
    handle.flush()
    return handle


def _parse_time(text: str) -> Any:
    import pandas as pd

    return pd.Timestamp(text).to_pydatetime()


def _dedupe(df: pd.DataFrame) -> pd.DataFrame:
    """One row per stored run of a cell: the same row twice (a part and the journal of a driver
    killed between writing one and emptying the other) counts once; a failure is dropped once
    the cell succeeded, and of repeated failures the latest stays. Two successful runs of one
    cell would both stay: the engine never runs a stored cell again, and this keeps it honest."""
    if df.empty:
        return df
    df = df.drop_duplicates(["hash", "run_id"], keep="first")
    failed = df["error"].notna()
    succeeded = set(df.loc[~failed, "hash"])
    df = df[~(failed & df["hash"].isin(succeeded))]
    failed = df["error"].notna()
    df = df[~(failed & df.duplicated("hash", keep="last"))]
    return df.reset_index(drop=True)


def read_rows(path: str | Path) -> pd.DataFrame:
    """The rows of a results directory, one per cell (journal rows of a killed run included)."""
    import pandas as pd

    p = Path(path)
    frames = []
    if any(p.glob(f"{_PART_PREFIX}*.parquet")):
        frames.append(pd.read_parquet(p))
    journal = p / JOURNAL
    if journal.exists():
        lines = []
        for line in journal.read_text(encoding="utf-8").splitlines():
            try:
                lines.append(json.loads(line))
            except json.JSONDecodeError:
                continue
        if lines:
            j = pd.DataFrame(lines)
            if "finished_at" in j:
                j["finished_at"] = pd.to_datetime(j["finished_at"], utc=True)
            frames.append(j)
    if not frames:
        return pd.DataFrame()
    df = pd.concat(frames, ignore_index=True) if len(frames) > 1 else frames[0]
    return _dedupe(df)


__all__ = [
    "JOURNAL",
    "META_COLUMNS",
    "ResultsStore",
    "param_type",
    "param_value",
    "read_rows",
    "results_schema",
]
