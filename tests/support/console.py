"""What the console's browser tests and its screenshots need: ``gcqap-mission serve`` as a real
uvicorn process with keys of every role, simulated vehicles (``python -m sim_vehicle``), and
Debian's Chromium driven by Playwright (never a downloaded browser)."""

from __future__ import annotations

import contextlib
import math
import shutil
import sqlite3
import struct
import tempfile
import zlib
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import httpx

from api.db.engine import Database
from api.db.keys import KeyStore
from api.demo.processes import free_udp_base_port, sim_vehicles
from tests.support.service import Served

CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
ROLES = ("viewer", "planner", "operator", "admin")

# A plan of seconds: the letter's model, 30 users, 16 waypoints, 5 episodes of 10 slots.
FAST_SCENARIO: dict[str, Any] = {
    "users": {"count": 30, "priority_fraction": 0.2, "seed": 1},
    "num_waypoints": 16,
    "v_max_m_s": 20,
    "grid_spacing_m": 50,
    "learning": {"episodes": 5, "slots_per_episode": 10, "eval_rollouts": 4},
}

# A real place: an irregular area and two no-fly zones (GeoJSON, [lon, lat]) around Zurich; the
# simulated vehicles' home (the default origin, 47.397742 N 8.545594 E) lies in neither zone.
PLACE: dict[str, Any] = {
    "area": {
        "type": "Polygon",
        "coordinates": [
            [
                [8.54, 47.395],
                [8.55, 47.3945],
                [8.552, 47.4],
                [8.546, 47.403],
                [8.5395, 47.4005],
                [8.54, 47.395],
            ]
        ],
    },
    "no_fly_zones": [
        {
            "type": "Polygon",
            "name": "helipad",
            "coordinates": [
                [
                    [8.5415, 47.3985],
                    [8.5438, 47.3985],
                    [8.5438, 47.4],
                    [8.5415, 47.4],
                    [8.5415, 47.3985],
                ]
            ],
        },
        {
            "type": "Polygon",
            "name": "crowd",
            "ceiling_m": 200,
            "coordinates": [
                [[8.548, 47.3995], [8.5505, 47.3995], [8.5495, 47.4015], [8.548, 47.3995]]
            ],
        },
    ],
}


def why_no_browser() -> str | None:
    """None when the browser tests can run, else why not."""
    if not CHROMIUM.exists():
        return f"{CHROMIUM} is not installed (Debian's chromium package; make test installs it)"
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return "playwright is not installed (the test extra)"
    return None


@dataclass
class Service:
    """The running service: its base URL (no /v1), a key per role, an httpx client per role."""

    base: str
    keys: dict[str, str]
    served: Served

    def client(self, role: str) -> httpx.Client:
        return httpx.Client(
            base_url=f"{self.base}/v1",
            timeout=60.0,
            headers={"Authorization": f"Bearer {self.keys[role]}"},
        )


@contextlib.contextmanager
def service(**env: str) -> Iterator[Service]:
    """``gcqap-mission serve`` on a free port with a fresh SQLite store and a key of each role."""
    tmp = Path(tempfile.mkdtemp(prefix="gcqap-console-"))
    db = f"sqlite:///{tmp / 'console.db'}"
    database = Database(db)
    try:
        store = KeyStore(database)
        keys = {role: store.create_key(role=role, name=f"{role}-1")[1] for role in ROLES}
    finally:
        database.close()
    try:
        settings = {"GCQAP_PLAN_WORKERS": "1", "GCQAP_DATA_DIR": str(tmp / "data"), **env}
        # the settings are GCQAP_ variables, never Served's own cwd/start/timeout_s
        with Served(db, **settings) as served:  # type: ignore[arg-type]
            yield Service(served.url.removesuffix("/v1"), keys, served)
            served.stop()
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


@contextlib.contextmanager
def vehicles(count: int, *, speedup: float) -> Iterator[list[str]]:
    """``count`` simulated vehicles on free loopback ports; their URLs."""
    base = free_udp_base_port(count)
    fast = float(FAST_SCENARIO["v_max_m_s"])  # as fast as the plans they fly
    with sim_vehicles(count, base_port=base, speedup=speedup, max_speed_m_s=fast) as (urls, _sim):
        yield urls


@contextlib.contextmanager
def browser() -> Iterator[Any]:
    """Headless Chromium from Debian's package, driven by Playwright."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        b = pw.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
        try:
            yield b
        finally:
            b.close()


def sign_in(
    b: Any,
    svc: Service,
    role: str,
    *,
    width: int = 1280,
    height: int = 800,
    before: Any = None,
) -> Any:
    """A new page (its own session storage) signed in with the key of ``role``; ``page.errors``
    collects its uncaught exceptions and console errors (a failed request among them),
    ``page.requests`` the URL of every request it made; ``before(page)`` runs before it loads."""
    from playwright.sync_api import expect

    page = b.new_context(viewport={"width": width, "height": height}).new_page()
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    requests: list[str] = []
    page.on("request", lambda r: requests.append(r.url))
    page.requests = requests
    page.errors = errors
    if before is not None:
        before(page)
    answer = page.goto(f"{svc.base}/")
    assert answer is not None and answer.status == 200, answer and (answer.status, answer.text())
    page.get_by_label("API key").fill(svc.keys[role])
    page.get_by_role("button", name="Sign in").click()
    expect(page.locator("#who-text")).to_have_text(f"{role}-1 ({role})")
    return page


def register(svc: Service, urls: list[str]) -> list[dict[str, Any]]:
    """Register the vehicles through the API (operator key)."""
    with svc.client("operator") as c:
        out = []
        for i, url in enumerate(urls):
            r = c.post("/vehicles", json={"name": f"uav-{i}", "url": url, "system_id": i + 1})
            r.raise_for_status()
            out.append(r.json())
        return out


def plan_now(svc: Service, **changes: Any) -> dict[str, Any]:
    """A done plan of :data:`FAST_SCENARIO` through the API (planner key)."""
    body: dict[str, Any] = {
        "preset": "letter",
        "scenario": FAST_SCENARIO,
        "scheme": "qap",
        "seed": 3,
        "oracle": True,
        **changes,
    }
    with svc.client("planner") as c:
        r = c.post("/plans", params={"wait": "true"}, json=body)
        r.raise_for_status()
        return r.json()


# --- a small MBTiles basemap ----------------------------------------------------------------------
def png(width: int, height: int, rgb: tuple[int, int, int]) -> bytes:
    """A PNG of one colour, written with zlib (no imaging library)."""

    def chunk(kind: bytes, data: bytes) -> bytes:
        return (
            struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))
        )

    row = b"\x00" + bytes(rgb) * width  # filter type 0, then the pixels
    header = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)  # 8-bit RGB
    return (
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", header)
        + chunk(b"IDAT", zlib.compress(row * height))
        + chunk(b"IEND", b"")
    )


def tile_range(lat_deg: float, lon_deg: float, z: int) -> tuple[int, int]:
    """The slippy-map column and row (from the north) of the tile holding a point."""
    lat = math.radians(lat_deg)
    x = int((lon_deg + 180) / 360 * 2**z)
    y = int((1 - math.log(math.tan(lat) + 1 / math.cos(lat)) / math.pi) / 2 * 2**z)
    return x, y


def tile_colour(z: int, x: int, y: int) -> tuple[int, int, int]:
    """A tile's colour in :func:`make_mbtiles`: a checkerboard, a shade per zoom level."""
    light = (x + y) % 2 == 0
    return (200 + z % 5 * 10, 225, 200) if light else (170, 200 + z % 5 * 10, 230)


def make_mbtiles(
    path: Path,
    *,
    bounds_deg: tuple[float, float, float, float],
    zooms: range,
    attribution: str = "test tiles",
) -> dict[tuple[int, int, int], bytes]:
    """An MBTiles 1.3 file of 256 px PNG tiles covering ``bounds_deg`` (west, south, east, north)
    at each zoom of ``zooms`` (rows stored from the south, as TMS); its tiles by (z, x, y) with
    y from the north, as the slippy map's URLs count them."""
    west, south, east, north = bounds_deg
    tiles: dict[tuple[int, int, int], bytes] = {}
    con = sqlite3.connect(path)
    try:
        con.execute("CREATE TABLE metadata (name TEXT, value TEXT)")
        con.execute(
            "CREATE TABLE tiles (zoom_level INTEGER, tile_column INTEGER, "
            "tile_row INTEGER, tile_data BLOB)"
        )
        meta = {
            "name": "test area",
            "format": "png",
            "attribution": attribution,
            "bounds": f"{west},{south},{east},{north}",
            "minzoom": str(zooms.start),
            "maxzoom": str(zooms.stop - 1),
        }
        con.executemany("INSERT INTO metadata VALUES (?, ?)", meta.items())
        for z in zooms:
            x0, y0 = tile_range(north, west, z)
            x1, y1 = tile_range(south, east, z)
            for x in range(x0, x1 + 1):
                for y in range(y0, y1 + 1):
                    tiles[z, x, y] = png(256, 256, tile_colour(z, x, y))
                    con.execute(
                        "INSERT INTO tiles VALUES (?, ?, ?, ?)",
                        (z, x, 2**z - 1 - y, tiles[z, x, y]),
                    )
        con.commit()
    finally:
        con.close()
    return tiles
