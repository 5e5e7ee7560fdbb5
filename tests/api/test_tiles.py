"""The console's MBTiles basemap (api/tiles.py): the file checked when the settings are read, its
tiles served with a key at /v1/console/tiles/{z}/{x}/{y} (rows flipped from TMS), and Leaflet's
files served from the installed xstatic-leaflet package."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import pytest
import xstatic.pkg.leaflet
from pydantic import ValidationError

from api.core.config import Settings
from api.core.tiles import open_mbtiles
from tests.support.console import make_mbtiles, tile_range
from tests.support.rest import ClientFactory

BOUNDS = (8.54, 47.39, 8.56, 47.41)  # west, south, east, north [deg]: around the default origin
ROOT = "http://127.0.0.1/"


@pytest.fixture
def area_mbtiles(tmp_path: Path) -> tuple[Path, dict[tuple[int, int, int], bytes]]:
    path = tmp_path / "area.mbtiles"
    return path, make_mbtiles(path, bounds_deg=BOUNDS, zooms=range(12, 15))


def test_the_file_is_read_as_mbtiles_says(
    area_mbtiles: tuple[Path, dict[tuple[int, int, int], bytes]],
) -> None:
    path, tiles = area_mbtiles
    mb = open_mbtiles(path)
    assert (mb.min_zoom, mb.max_zoom, mb.bounds_deg) == (12, 14, BOUNDS)
    assert mb.media_type == "image/png" and mb.attribution == "test tiles"
    for (z, x, y), data in tiles.items():
        assert mb.tile(z=z, x=x, y=y) == data
    # the row from the north is stored from the south: a tile's neighbour north is another one
    z, x, y = next(iter(tiles))
    con = sqlite3.connect(path)
    (stored,) = con.execute(
        "SELECT tile_data FROM tiles WHERE zoom_level=? AND tile_column=? AND tile_row=?",
        (z, x, 2**z - 1 - y),
    ).fetchone()
    con.close()
    assert stored == tiles[z, x, y] and mb.tile(z=z, x=x, y=2**z - 1 - y) is None


def test_a_wrong_file_is_refused_naming_the_setting(tmp_path: Path) -> None:
    junk = tmp_path / "junk.mbtiles"
    junk.write_text("not a database")
    empty = tmp_path / "empty.mbtiles"
    sqlite3.connect(empty).execute("CREATE TABLE other (a)").connection.close()
    webp_less = tmp_path / "tif.mbtiles"
    make_mbtiles(webp_less, bounds_deg=BOUNDS, zooms=range(12, 13))
    con = sqlite3.connect(webp_less)
    con.execute("UPDATE metadata SET value = 'tiff' WHERE name = 'format'")
    con.commit()
    con.close()
    for path, why in (
        (tmp_path / "nope.mbtiles", "no such file"),
        (junk, "not an MBTiles file"),
        (empty, "no 'tiles' table"),
        (webp_less, "tile format 'tiff' cannot be shown"),
    ):
        with pytest.raises(ValidationError) as got:
            Settings(console_tiles=path)
        (error,) = got.value.errors()
        assert error["loc"] == ("console_tiles",) and why in error["msg"], error


def test_one_basemap_at_most(
    area_mbtiles: tuple[Path, dict[tuple[int, int, int], bytes]],
) -> None:
    with pytest.raises(ValidationError, match="console_tiles and console_tile_url both set"):
        Settings(console_tiles=area_mbtiles[0], console_tile_url="https://t.example/{z}/{x}/{y}")
    assert Settings(console_tiles="").console_tiles is None  # an empty variable: no file


async def test_tiles_served_with_a_key(
    make_client: ClientFactory, area_mbtiles: tuple[Path, dict[tuple[int, int, int], bytes]]
) -> None:
    path, tiles = area_mbtiles
    async with make_client(role="viewer", console_tiles=path) as client:
        got = (await client.get("/console/settings")).json()
        assert got == {
            "tile_source": "mbtiles",
            "tile_url": "/v1/console/tiles/{z}/{x}/{y}",
            "tile_attribution": "test tiles",
            "tile_min_zoom": 12,
            "tile_max_zoom": 14,
            "tile_bounds_deg": list(BOUNDS),
        }
        x, y = tile_range(47.4, 8.55, 13)
        r = await client.get(f"/console/tiles/13/{x}/{y}")
        assert r.status_code == 200 and r.headers["content-type"] == "image/png"
        assert r.content == tiles[13, x, y]
        missing = await client.get(f"/console/tiles/13/{x}/{y + 50}")
        assert missing.status_code == 404 and f"13/{x}/{y + 50}" in missing.json()["message"]
        beyond = await client.get("/console/tiles/2/4/0")
        assert beyond.status_code == 404 and "zoom 2 has 4 columns" in beyond.json()["message"]
        deep = await client.get("/console/tiles/25/0/0")
        assert deep.status_code == 422 and deep.json()["field"] == "z"
        assert (await client.get("/console/tiles/13/-1/0")).status_code == 422
        keyless = await client.get(f"/console/tiles/13/{x}/{y}", headers={"Authorization": ""})
        assert keyless.status_code == 401
        # the page may show them (data: URLs of what it read) and reach nothing else
        csp = (await client.get(ROOT)).headers["content-security-policy"]
        assert "img-src 'self' data:;" in csp and "connect-src 'self'" in csp
    async with make_client(role="viewer") as client:  # no file: no tiles
        none = await client.get(f"/console/tiles/13/{x}/{y}")
        assert none.status_code == 404 and "GCQAP_CONSOLE_TILES" in none.json()["message"]


async def test_leaflet_served_from_the_installed_package(make_client: ClientFactory) -> None:
    data = Path(xstatic.pkg.leaflet.BASE_DIR)
    async with make_client(role=None) as client:
        page = (await client.get(ROOT)).text
        assert '<link rel="stylesheet" href="/console/leaflet/leaflet.css">' in page
        for name, kind in (("leaflet-src.esm.js", "javascript"), ("leaflet.css", "text/css")):
            r = await client.get(f"{ROOT}console/leaflet/{name}")
            assert r.status_code == 200 and kind in r.headers["content-type"], name
            assert r.content == (data / name).read_bytes()
            assert "content-security-policy" in r.headers
        js = (await client.get(f"{ROOT}console/js/map.js")).text
        assert 'from "../leaflet/leaflet-src.esm.js"' in js
        assert (await client.get(f"{ROOT}console/leaflet/nope.js")).status_code == 404
