"""The console's basemap from a local MBTiles file (``GCQAP_CONSOLE_TILES``): an SQLite database of
slippy-map tiles (the MBTiles 1.3 specification: a ``tiles`` table keyed by zoom level, column and
row, the row counted from the south as TMS does, and a ``metadata`` table of name/value pairs).

Read with the standard library's ``sqlite3``, read-only; nothing is fetched from elsewhere.
"""

from __future__ import annotations

import sqlite3
from dataclasses import dataclass
from pathlib import Path

from gcqap_mission.errors import ConfigError

MEDIA_TYPES = {"png": "image/png", "jpg": "image/jpeg", "jpeg": "image/jpeg", "webp": "image/webp"}
MAX_ZOOM = 24  # deeper than any tile set: 2**24 tiles a side, about 2 m at the equator
FIELD = "console_tiles"  # the setting that names the file (GCQAP_CONSOLE_TILES)


@dataclass(frozen=True, slots=True, kw_only=True)
class Mbtiles:
    """One MBTiles file and what its metadata says of it."""

    path: Path
    media_type: str
    min_zoom: int
    max_zoom: int
    bounds_deg: tuple[float, float, float, float] | None  # west, south, east, north
    attribution: str | None

    def _connect(self) -> sqlite3.Connection:
        # one connection a read: a def route runs in any thread of the pool, and opening a
        # local read-only database costs well under a millisecond
        return sqlite3.connect(f"{self.path.resolve().as_uri()}?mode=ro", uri=True)

    def tile(self, *, z: int, x: int, y: int) -> bytes | None:
        """The tile at zoom ``z``, column ``x`` and row ``y`` counted from the north (as the slippy
        map's URLs count them), or None where the file has none."""
        row = (1 << z) - 1 - y  # TMS: rows counted from the south
        con = self._connect()
        try:
            found = con.execute(
                "SELECT tile_data FROM tiles WHERE zoom_level = ? AND tile_column = ? "
                "AND tile_row = ?",
                (z, x, row),
            ).fetchone()
        finally:
            con.close()
        return None if found is None else bytes(found[0])


def open_mbtiles(path: Path) -> Mbtiles:
    """Check ``path`` is an MBTiles file and read its metadata.

    Raises:
        ConfigError: (field ``console_tiles``) no such file, not SQLite, no ``tiles`` table, or a tile format the
            browser cannot show (png, jpg and webp can).
    """
    if not path.is_file():
        raise ConfigError(f"{path}: no such file", field=FIELD)
    try:
        con = sqlite3.connect(f"{path.resolve().as_uri()}?mode=ro", uri=True)
        try:
            tables = {r[0] for r in con.execute("SELECT name FROM sqlite_master")}
            if "tiles" not in tables:
                raise ConfigError(f"{path}: not an MBTiles file (no 'tiles' table)", field=FIELD)
            meta: dict[str, str] = {}
            if "metadata" in tables:
                meta = {str(k): str(v) for k, v in con.execute("SELECT name, value FROM metadata")}
            zooms = con.execute("SELECT MIN(zoom_level), MAX(zoom_level) FROM tiles").fetchone()
        finally:
            con.close()
    except sqlite3.DatabaseError as exc:
        raise ConfigError(f"{path}: not an MBTiles file ({exc})", field=FIELD) from exc
    fmt = meta.get("format", "png").lower()
    if fmt not in MEDIA_TYPES:
        raise ConfigError(
            f"{path}: tile format {fmt!r} cannot be shown (one of {', '.join(MEDIA_TYPES)})",
            field=FIELD,
        )
    if zooms[0] is None:
        raise ConfigError(f"{path}: no tiles", field=FIELD)
    return Mbtiles(
        path=path,
        media_type=MEDIA_TYPES[fmt],
        min_zoom=int(zooms[0]),
        max_zoom=int(zooms[1]),
        bounds_deg=_bounds(meta.get("bounds"), path),
        attribution=meta.get("attribution") or None,
    )


def _bounds(text: str | None, path: Path) -> tuple[float, float, float, float] | None:
    if not text:
        return None
    try:
        west, south, east, north = (float(v) for v in text.split(","))
    except ValueError:
        raise ConfigError(
            f"{path}: metadata 'bounds' must be 'west,south,east,north' in degrees, not {text!r}",
            field=FIELD,
        ) from None
    if not (-180 <= west < east <= 180 and -90 <= south < north <= 90):
        raise ConfigError(
            f"{path}: metadata 'bounds' {text!r} is not a box on the globe", field=FIELD
        )
    return west, south, east, north


__all__ = ["FIELD", "MAX_ZOOM", "MEDIA_TYPES", "Mbtiles", "open_mbtiles"]
