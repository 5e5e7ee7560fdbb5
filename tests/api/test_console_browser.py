"""The operator's console: its page and routes in-process, then end to end in a real browser
(Debian's Chromium driven by Playwright) against ``gcqap-mission serve`` and simulated vehicles:
sign in, a plan drawn, the slot slider replaying it, a flight's vehicle moving on the map, an
operator's RTL reaching the vehicle, and what each role is (not) offered."""

from __future__ import annotations

import base64
import json
import re
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from api.routes.console import CONSOLE_DIR
from tests.support.console import (
    FAST_SCENARIO,
    PLACE,
    Service,
    browser,
    make_mbtiles,
    plan_now,
    register,
    service,
    sign_in,
    tile_range,
    vehicles,
    why_no_browser,
)
from tests.support.rest import LONG_SCENARIO, ClientFactory, long_body, small_body, wait_status

SPEEDUP = 20.0  # a 10-slot mission of 20 s slots flies in about 12 s
ROOT = "http://127.0.0.1/"  # the in-process clients' base is /v1


# --- the page and the routes, in-process ------------------------------------------------------
async def test_page_needs_no_key_and_the_host_check_applies(make_client: ClientFactory) -> None:
    async with make_client(role=None) as client:
        r = await client.get(ROOT)
        assert r.status_code == 200 and r.headers["content-type"].startswith("text/html")
        assert r.text == (CONSOLE_DIR / "index.html").read_text()
        csp = r.headers["content-security-policy"]
        assert "connect-src 'self'" in csp and "img-src 'self' data:;" in csp
        assert "frame-ancestors 'none'" in csp and r.headers["x-content-type-options"] == "nosniff"
        js = await client.get(f"{ROOT}console/js/app.js")
        assert js.status_code == 200 and "javascript" in js.headers["content-type"]
        assert js.headers["content-security-policy"] == csp
        assert (await client.get(f"{ROOT}console/nope.js")).status_code == 404
        assert (await client.get(ROOT, headers={"Host": "evil.example"})).status_code == 400
        assert (
            await client.get(f"{ROOT}console/js/app.js", headers={"Host": "evil.example"})
        ).status_code == 400
        assert (await client.get("/whoami")).status_code == 401
        assert (await client.get("/console/settings")).status_code == 401


async def test_whoami_settings_and_the_tile_server_in_the_policy(
    make_client: ClientFactory,
) -> None:
    async with make_client(role="viewer") as client:
        me = (await client.get("/whoami")).json()
        assert me["role"] == "viewer" and me["name"] == "test" and set(me) == {"id", "name", "role"}
        op = (await client.get("/whoami", headers=client.auth("operator"))).json()
        assert op["role"] == "operator"
        got = (await client.get("/console/settings")).json()
        assert got == {
            "tile_source": None,
            "tile_url": None,
            "tile_attribution": None,
            "tile_min_zoom": None,
            "tile_max_zoom": None,
            "tile_bounds_deg": None,
        }
        doc = client.app.openapi()
        assert set(doc["paths"]["/v1/whoami"]["get"]["responses"]) >= {"200", "401", "403"}
        assert "404" in doc["paths"]["/v1/plans/{plan_id}/replay"]["get"]["responses"]
    tiles = "https://tiles.example.org/{z}/{x}/{y}.png"
    async with make_client(
        role="viewer", console_tile_url=tiles, console_tile_attribution="(c) tiles"
    ) as client:
        got = (await client.get("/console/settings")).json()
        assert got["tile_source"] == "url" and got["tile_url"] == tiles
        assert got["tile_attribution"] == "(c) tiles" and got["tile_max_zoom"] is None
        csp = (await client.get(ROOT)).headers["content-security-policy"]
        assert "img-src 'self' data: https://tiles.example.org;" in csp
    with pytest.raises(ValueError, match="console_tile_url"):
        async with make_client(console_tile_url="ftp://tiles.example.org/{z}/{x}.png"):
            pass


async def test_replay_slot_by_slot(make_client: ClientFactory) -> None:
    async with make_client() as client:
        done = (await client.post("/plans", params={"wait": "true"}, json=small_body())).json()
        plan = (await client.get(f"/plans/{done['id']}/plan")).json()
        r = await client.get(f"/plans/{done['id']}/replay")
        assert r.status_code == 200, r.text
        rep = r.json()
        slots = len(plan["trajectories"][0]["positions_m"]) - 1
        users = len(plan["users"]["priority"])
        assert rep["first_slot"] == 1 and rep["slots"] == slots
        assert len(rep["serving"]) == len(rep["outage"]) == slots
        assert all(len(row) == users for row in rep["serving"] + rep["outage"])
        assert {u for row in rep["serving"] for u in row} <= set(range(len(plan["trajectories"])))
        # the slots average to the plan's own evaluation (the same draws)
        mean = sum(rep["outage_network"]) / slots
        assert mean == pytest.approx(plan["evaluation"]["outage_network"], abs=1e-5)
        running = (await client.post("/plans", json=long_body())).json()
        await wait_status(client, running["id"], lambda j: j["status"] == "running")
        assert (await client.get(f"/plans/{running['id']}/replay")).status_code == 409
        await client.post(f"/plans/{running['id']}/cancel")
        assert (await client.get("/plans/nope/replay")).status_code == 404


# --- in a real browser ----------------------------------------------------------------------------
@pytest.fixture(scope="module")
def svc() -> Iterator[Service]:
    reason = why_no_browser()
    if reason is not None:
        pytest.skip(reason)
    with service() as s:
        yield s


@pytest.fixture(scope="module")
def chromium(svc: Service) -> Iterator[Any]:
    with browser() as b:
        yield b


RECORD_FOCUS = """() => {
    window.focused = [];
    document.addEventListener("focusin", (e) => window.focused.push(e.target.id || e.target.textContent.trim()));
}"""


COUNT_FLIGHT_EVENTS = """() => {
    const stream = window.gcqapConsole.stream;
    const forward = stream.onEvent;
    window.flightEvents = 0;
    stream.onEvent = (kind, e) => {
        if (kind.startsWith("flight.")) window.flightEvents += 1;
        forward(kind, e);
    };
}"""

LABELS_APART = """() => {
    const boxes = [...document.querySelectorAll("#map .uav-marker .label, #map .vehicle-marker .label")]
        .map((t) => t.getBoundingClientRect());
    const marks = [...document.querySelectorAll("#map .uav-marker .dot, #map .vehicle-marker .arrow")]
        .map((m) => { const r = m.getBoundingClientRect();
                      return { left: r.left + 1, top: r.top + 1, right: r.right - 1, bottom: r.bottom - 1 }; });
    const meet = (a, b) => a.left < b.right && b.left < a.right && a.top < b.bottom && b.top < a.bottom;
    return boxes.length > 1 && boxes.every((a, i) => boxes.every((b, j) => i === j || !meet(a, b))
        && marks.every((m) => !meet(a, m)));
}"""

# Where Leaflet draws a latitude and longitude, in the page's pixels.
ON_PAGE = """([lat, lon]) => {
    const p = window.gcqapConsole.map.map.latLngToContainerPoint([lat, lon]);
    const el = document.getElementById("map");
    const box = el.getBoundingClientRect(); // the map's points start inside its border
    return [p.x + box.left + el.clientLeft, p.y + box.top + el.clientTop];
}"""

# Each planned track's vertices [[lat, lon], ...] by UAV, as the map holds them.
TRACKS = """() => Object.fromEntries(window.gcqapConsole.map.layers.tracks.getLayers()
    .filter((l) => l.getElement().classList.contains("track"))
    .map((l) => [l.getElement().dataset.uav, l.getLatLngs().map((p) => [p.lat, p.lng])]))"""

# Metres one pixel spans along the scale bar's line, as the map measures them.
SCALE_M_PER_PX = """() => {
    const map = window.gcqapConsole.map.map;
    const line = document.querySelector("#map .leaflet-control-scale-line").getBoundingClientRect();
    const box = document.getElementById("map").getBoundingClientRect();
    const y = line.top - box.top;
    const a = map.containerPointToLatLng([line.left - box.left, y]);
    const b = map.containerPointToLatLng([line.left - box.left + 100, y]);
    return map.distance(a, b) / 100;
}"""


def _geodetic(sc: dict[str, Any], x_m: float, y_m: float) -> tuple[float, float]:
    """Latitude and longitude of a plan's local point: pymap3d's ENU, not the console's code."""
    import pymap3d

    o = sc["origin"]
    lat, lon, _alt = pymap3d.enu2geodetic(x_m, y_m, 0.0, o["lat_deg"], o["lon_deg"], o["alt_m"])
    return float(lat), float(lon)


def _box(page: Any, selector: str) -> tuple[float, float, float, float]:
    return tuple(
        page.locator(selector).evaluate(  # type: ignore[return-value]
            "e => { const r = e.getBoundingClientRect(); return [r.left, r.top, r.right, r.bottom]; }"
        )
    )


def _check_map(page: Any, plan: dict[str, Any]) -> None:
    """The plan in WGS84: the area where its corners are, the tracks' vertices, graticule lines
    where their labels say, a scale bar as long as it says, the pointer's coordinates, north, the
    legend."""
    from playwright.sync_api import expect

    sc = plan["scenario"]
    corners = [_geodetic(sc, x, y) for x in (0, sc["width_m"]) for y in (0, sc["height_m"])]
    drawn = [page.evaluate(ON_PAGE, list(c)) for c in corners]
    left, top, right, bottom = _box(page, "#map path.area")
    want = (
        min(p[0] for p in drawn),
        min(p[1] for p in drawn),
        max(p[0] for p in drawn),
        max(p[1] for p in drawn),
    )
    assert (left, top, right, bottom) == pytest.approx(want, abs=2.0)  # its stroke's width
    assert right - left > 200 and bottom - top > 200  # the view is the area's
    tracks = page.evaluate(TRACKS)
    for t in plan["trajectories"]:
        assert tracks[str(t["uav"])][0] == pytest.approx(
            _geodetic(sc, *t["positions_m"][0]), abs=1e-7
        )
    # no basemap: a graticule, each line where it says (and its label, where one has room)
    for axis, name in (("lat", "N"), ("lon", "E")):
        lines = page.locator(f"#map path.graticule[data-{axis}]")
        assert lines.count() >= 2
        for i in range(lines.count()):
            text = lines.nth(i).get_attribute(f"data-{axis}")
            x0, y0, x1, y1 = lines.nth(i).evaluate(
                "e => { const r = e.getBoundingClientRect(); return [r.left, r.top, r.right, r.bottom]; }"
            )
            at = page.evaluate(
                ON_PAGE,
                [float(text), corners[0][1]] if axis == "lat" else [corners[0][0], float(text)],
            )
            assert ((y0 + y1) / 2 if axis == "lat" else (x0 + x1) / 2) == pytest.approx(
                at[1] if axis == "lat" else at[0], abs=1.0
            )
        labels = page.locator(f"#map .graticule-label[data-{axis}]")
        assert labels.count() >= 1
        for i in range(labels.count()):
            value = float(labels.nth(i).get_attribute(f"data-{axis}"))
            digits = len(labels.nth(i).get_attribute(f"data-{axis}").partition(".")[2])
            expect(labels.nth(i)).to_have_text(f"{abs(value):.{digits}f}° {name}")
            expect(
                page.locator(f'#map path.graticule[data-{axis}="{value:.{digits}f}"]')
            ).to_have_count(1)
    # the scale bar: as long as it says, at the map's own measure
    line = page.locator("#map .leaflet-control-scale-line")
    number, unit = line.inner_text().split()
    length_m = float(number) * (1000 if unit == "km" else 1)
    width_px = line.evaluate("e => e.getBoundingClientRect().width")
    assert width_px * page.evaluate(SCALE_M_PER_PX) == pytest.approx(length_m, rel=0.03)
    expect(page.locator("#map .north text")).to_have_text("N")
    # the pointer's coordinates: over a UAV, the UAV's latitude and longitude
    uav = page.locator("#map .uav-marker").first
    lat, lon = float(uav.get_attribute("data-lat")), float(uav.get_attribute("data-lon"))
    x, y = page.evaluate(ON_PAGE, [lat, lon])
    page.mouse.move(x, y)
    coords = page.locator("#map-coords")
    expect(coords).to_contain_text("° N, ")
    shown = [float(coords.get_attribute("data-lat")), float(coords.get_attribute("data-lon"))]
    assert page.evaluate(ON_PAGE, shown) == pytest.approx([x, y], abs=1.0)  # within a pixel
    legend = page.locator("#map-legend")
    for kind, text in (
        ("waypoint", "waypoint"),
        ("edge", "graph edge"),
        ("area", "area"),
        ("track", "planned track"),
        ("trail", "flown track"),
        ("graticule", "latitude, longitude"),
    ):
        expect(legend.locator(f'[data-legend="{kind}"]')).to_contain_text(text)


def _uav_xy(page: Any, uav: int) -> tuple[float, float]:
    marker = page.locator(f'#map .uav-marker[data-uav="{uav}"]')
    return float(marker.get_attribute("data-x")), float(marker.get_attribute("data-y"))


def _uav_on_map(page: Any, sc: dict[str, Any], uav: int, xy_m: list[float]) -> None:
    """The UAV's marker at the latitude and longitude of its local position, drawn there."""
    marker = page.locator(f'#map .uav-marker[data-uav="{uav}"]')
    lat, lon = _geodetic(sc, *xy_m)
    got = float(marker.get_attribute("data-lat")), float(marker.get_attribute("data-lon"))
    assert got == pytest.approx((lat, lon), abs=1e-6)
    left, top, _r, _b = _box(page, f'#map .uav-marker[data-uav="{uav}"]')
    assert (left, top) == pytest.approx(tuple(page.evaluate(ON_PAGE, [lat, lon])), abs=1.0)


@pytest.mark.integration
def test_operator_plans_replays_flies_and_sends_rtl(svc: Service, chromium: Any) -> None:
    from playwright.sync_api import expect

    page = sign_in(chromium, svc, "operator")
    expect(page.locator("#stream-state")).to_have_text("live")
    # the stream follows from now on: the console reads the state itself, the service's
    # retained history is not replayed into it (it showed finished plans running again)
    (stream,) = [u for u in page.requests if "/v1/events" in u]
    assert "replay=false" in stream
    # a new plan through the form: it starts from the API's and the CLI's defaults; its
    # progress and end come over the event stream
    page.get_by_text("New plan").click()
    with svc.client("viewer") as c:
        fields = c.get("/openapi.json").json()["components"]["schemas"]["PlanIn"]["properties"]
    assert fields["preset"]["default"] == "operational"
    expect(page.get_by_label("Preset", exact=True)).to_have_value(fields["preset"]["default"])
    expect(page.get_by_label("Scheme")).to_have_value(fields["scheme"]["default"])
    page.get_by_label("Preset", exact=True).select_option("letter")
    page.get_by_label("Scheme").select_option("qap")
    page.get_by_label("Seed", exact=True).fill("5")
    page.get_by_label("More scenario fields").fill(json.dumps(FAST_SCENARIO))
    page.get_by_role("button", name="Plan", exact=True).click()
    row = page.locator("#plans-table tbody tr").first
    expect(row).to_have_attribute("data-status", "done", timeout=60_000)
    plan_id = row.get_attribute("data-plan")
    # the form's line follows the plan it submitted (it said "queued" to the end)
    expect(page.locator("#plan-form-status")).to_have_text(f"Plan {plan_id[:8]} done.")
    with svc.client("viewer") as c:
        plan = c.get(f"/plans/{plan_id}/plan").json()
    # drawn: every user (priority ones as diamonds), waypoint, edge, one path per UAV
    users, trajs = plan["users"], plan["trajectories"]
    expect(page.locator("#map .user")).to_have_count(len(users["priority"]))
    expect(page.locator("#map .user.priority")).to_have_count(sum(users["priority"]))
    expect(page.locator("#map .waypoint")).to_have_count(len(plan["waypoints_m"]))
    expect(page.locator("#map .edge")).to_have_count(len(plan["edges"]))
    expect(page.locator("#map path.track")).to_have_count(len(trajs))
    expect(page.locator("#summary")).to_contain_text("oracle")
    _check_map(page, plan)
    # the training curve in the CLI plot's unit (the return per slot) and labelled so
    expect(page.locator("#curve-y-label")).to_have_text("system reward per slot")
    expect(page.locator("#curve polyline.raw")).to_have_count(1)
    slots = plan["scenario"]["learning"]["slots_per_episode"]
    top = float(page.locator("#curve text").first.text_content())
    assert top == pytest.approx(max(plan["training_returns"]) / slots, rel=5e-3)
    expect(page.locator("#summary")).to_contain_text("mean rate per user")
    expect(page.locator("#summary")).to_contain_text("kbit/s")  # as the CLI's plan table
    # the slot slider moves the UAVs to their planned positions and recolours the users
    mover = next(t for t in trajs if len({tuple(p) for p in t["positions_m"]}) > 1)
    slot = next(s for s, p in enumerate(mover["positions_m"]) if p != mover["positions_m"][0])
    u = mover["uav"]
    assert _uav_xy(page, u) == pytest.approx(tuple(mover["positions_m"][0]), abs=0.1)
    _uav_on_map(page, plan["scenario"], u, mover["positions_m"][0])
    assert page.locator("#map .user").first.get_attribute("data-outage") == ""
    slider = page.get_by_label("Slot", exact=True)
    slider.focus()
    for _ in range(slot):
        page.keyboard.press("ArrowRight")
    expect(page.locator("#slot-out")).to_contain_text(
        f"Slot {slot} of {len(mover['positions_m']) - 1}"
    )
    assert _uav_xy(page, u) == pytest.approx(tuple(mover["positions_m"][slot]), abs=0.1)
    _uav_on_map(page, plan["scenario"], u, mover["positions_m"][slot])
    assert page.locator("#map .user").first.get_attribute("data-outage") != ""
    expect(page.locator("#map .link")).to_have_count(len(users["priority"]))
    # exports
    with page.expect_download() as dl:
        page.get_by_role("button", name="WPL").click()
    assert dl.value.suggested_filename == f"{plan_id}_uav0.waypoints"
    # a flight: the vehicles registered, the plan uploaded and started from the console
    with vehicles(len(trajs), speedup=SPEEDUP) as urls:
        fleet = register(svc, urls)
        for v in fleet:
            row_v = page.locator(f'#vehicles-table tr[data-vehicle="{v["id"]}"]')
            expect(row_v).to_contain_text("up", timeout=20_000)
            # MAVLink's UINT16_MAX total is no mission, not 0 of 65535 items
            expect(row_v.locator("td").nth(4)).to_have_text("no mission")
        # all at one launch point: their labels (and the UAVs' at slot 0) stacked apart, clear
        # of every UAV's dot and vehicle's arrow
        expect(page.locator("#map .vehicle-marker")).to_have_count(len(fleet), timeout=20_000)
        page.wait_for_function(LABELS_APART, timeout=10_000)
        page.get_by_role("button", name="Upload…").click()
        dialog = page.get_by_role("dialog")
        expect(dialog).to_contain_text(f"Upload plan {plan_id[:8]}?")
        dialog.get_by_role("button", name="Upload").click()
        result = page.locator("#assign-result")
        expect(result).to_contain_text("done, accepted", timeout=30_000)
        for v in fleet:
            expect(result.locator(f'li[data-ack="{v["name"]}"]')).to_contain_text(
                "mission accepted"
            )
            expect(
                page.locator(f'#vehicles-table tr[data-vehicle="{v["id"]}"] td').nth(3)
            ).to_have_text("yes", timeout=20_000)
        page.evaluate(COUNT_FLIGHT_EVENTS)
        asked: list[tuple[float, str]] = []  # (when, URL) of each request from here on
        page.on("request", lambda r: asked.append((time.monotonic(), r.url)))
        page.get_by_role("button", name="Start flight…").click()
        page.get_by_role("dialog").get_by_role("button", name="Arm and start").click()
        expect(result).to_contain_text("flying", timeout=20_000)
        expect(result.locator("li").first).to_contain_text("arm accepted, mission start accepted")
        expect(page.locator("#flight-body [data-flight]")).to_have_attribute(
            "data-status", "flying"
        )
        flight_id = page.locator("#flight-body [data-flight]").get_attribute("data-flight")
        followed = time.monotonic()
        # the vehicle's marker moves over the planned tracks
        marker = page.locator(f'#map .vehicle-marker[data-vehicle="{fleet[u]["id"]}"]')
        expect(marker).to_have_count(1, timeout=20_000)
        x0, y0 = float(marker.get_attribute("data-x")), float(marker.get_attribute("data-y"))
        page.wait_for_function(
            """([id, x0, y0]) => {
                const m = document.querySelector(`#map .vehicle-marker[data-vehicle="${id}"]`);
                return m && Math.hypot(m.dataset.x - x0, m.dataset.y - y0) > 20;
            }""",
            arg=[fleet[u]["id"], x0, y0],
            timeout=30_000,
        )
        # what the flight's events carry is drawn from them: the slots go on, while the tab
        # reads the flight at most every few seconds (it read it again on every event: some
        # 260 reads a minute) and the vehicles at most once a second
        page.wait_for_function(
            """() => [...document.querySelectorAll('#flight-body tbody tr')]
                .some((tr) => parseInt(tr.children[2].textContent) >= 2)""",
            timeout=30_000,
        )
        window_s = time.monotonic() - followed
        during = [url.split("?")[0] for t, url in asked if t >= followed]
        flight_reads = sum(url.endswith(f"/v1/flights/{flight_id}") for url in during)
        vehicle_reads = sum(url.endswith("/v1/vehicles") for url in during)
        events = page.evaluate("window.flightEvents")
        assert flight_reads <= 2 + window_s / 4, (flight_reads, window_s, events)
        assert vehicle_reads <= 2 + window_s, (vehicle_reads, window_s)
        assert events > flight_reads, (events, flight_reads)
        # RTL to one vehicle, after a confirmation; its acknowledgement shown; its mode changes
        target = fleet[0]
        for other in fleet[1:]:
            page.get_by_label(other["name"], exact=True).uncheck()
        page.get_by_role("button", name="RTL…").click()
        dialog = page.get_by_role("dialog")
        expect(dialog).to_contain_text(target["name"])
        dialog.get_by_role("button", name="RTL", exact=True).click()
        acks = page.locator("#flight-acks")
        expect(acks.locator(f'li[data-ack="{target["name"]}"]')).to_have_text(
            f"{target['name']}: accepted"
        )
        expect(acks.locator("li")).to_have_count(1)
        row_v = page.locator(f'#vehicles-table tr[data-vehicle="{target["id"]}"]')
        expect(row_v).to_have_attribute("data-mode", "rtl", timeout=20_000)
        with svc.client("viewer") as c:
            assert c.get(f"/vehicles/{target['id']}").json()["mode"] == "rtl"
            (listed,) = c.get("/flights", params={"plan_id": plan_id}).json()
            flight = c.get(f"/flights/{listed['id']}").json()  # live, with the commands sent
            assert flight["commands"][0]["results"] == [
                {
                    "vehicle_id": target["id"],
                    "command": "rtl",
                    "accepted": True,
                    "result": "accepted",
                }
            ]
        # a viewer sees the same plan and flight, and no operator buttons
        viewer = sign_in(chromium, svc, "viewer")
        viewer.locator(f'#plans-table tr[data-plan="{plan_id}"] button').click()
        expect(viewer.locator("#map path.track")).to_have_count(len(trajs))
        expect(viewer.locator("#flight-body")).to_contain_text(f"Flight {flight['id'][:8]}")
        expect(
            viewer.locator(f'#map .vehicle-marker[data-vehicle="{target["id"]}"]')
        ).to_have_count(1)
        buttons = viewer.get_by_role(
            "button", name=re.compile(r"Upload|Start|RTL|Land|Pause|Resume|Register|Plan$")
        )
        expect(buttons).to_have_count(0)
        expect(viewer.locator("#plan-form, #assign, #flight-commands, #register")).to_have_count(0)
        # the flight ends (every vehicle lands): no label says "flying" any more
        expect(page.locator("#flight-body [data-flight]")).to_have_attribute(
            "data-status", "done", timeout=120_000
        )
        expect(page.locator(f'#assign-result [data-flight-status="{flight_id}"]')).to_have_text(
            "done"
        )
        expect(page.locator("#flight-pick option:checked")).to_contain_text("· done ·")
        expect(page.locator("#flight-body tbody tr")).to_have_count(len(fleet))
        for tr in page.locator("#flight-body tbody tr").all():
            assert tr.get_attribute("data-state") in ("landed", "lost"), tr.inner_text()
        assert page.errors == [] and viewer.errors == []  # type: ignore[attr-defined]
        # no basemap configured: the console asked nothing of anyone but this service
        elsewhere = [u for u in page.requests if not u.startswith((f"{svc.base}/", "blob:"))]
        assert page.requests and elsewhere == []


@pytest.mark.integration
def test_the_forms_line_follows_its_plan_to_a_cancelled_end(svc: Service, chromium: Any) -> None:
    """The line under the new-plan form says what became of the plan it submitted (it said
    "queued" whatever happened next)."""
    from playwright.sync_api import expect

    page = sign_in(chromium, svc, "planner")
    page.get_by_text("New plan").click()
    page.get_by_label("Preset", exact=True).select_option("letter")
    page.get_by_label("More scenario fields").fill(json.dumps(LONG_SCENARIO))
    page.get_by_role("button", name="Plan", exact=True).click()
    row = page.locator("#plans-table tbody tr").first
    expect(row).to_have_attribute("data-status", "running", timeout=60_000)
    plan_id = row.get_attribute("data-plan")
    line = page.locator("#plan-form-status")
    expect(line).to_have_text(f"Plan {plan_id[:8]} running.")
    expect(page.locator("#plan-title")).to_contain_text(f"Plan {plan_id[:8]}")
    page.get_by_role("button", name="Cancel plan").click()
    expect(row).to_have_attribute("data-status", "cancelled", timeout=30_000)
    expect(line).to_have_text(re.compile(rf"^Plan {plan_id[:8]} cancelled: cancelled after \d+ of"))
    assert page.errors == []  # type: ignore[attr-defined]
    page.context.close()


def test_an_operational_plan_shows_its_oracle_flown_from_the_launch_points(
    svc: Service, chromium: Any
) -> None:
    """The summary of a plan with the joint oracle says what the oracle's placement reaches when
    flown from the launch points, the figures of the stored plan."""
    from playwright.sync_api import expect

    page = sign_in(chromium, svc, "planner")
    page.get_by_text("New plan").click()
    page.get_by_label("Preset", exact=True).select_option("operational")
    uncoordinated = {**FAST_SCENARIO, "radio_plan": {"assignments": ["random"]}}
    page.get_by_label("More scenario fields").fill(json.dumps(uncoordinated))
    page.get_by_role("button", name="Plan", exact=True).click()
    row = page.locator("#plans-table tbody tr").first
    expect(row).to_have_attribute("data-status", "done", timeout=60_000)
    plan_id = row.get_attribute("data-plan")
    with svc.client("viewer") as c:
        flown = c.get(f"/plans/{plan_id}").json()["summary"]["radio_plan"]["oracle_flown"]
    line = page.get_by_test_id("oracle-flown")
    expect(line).to_contain_text("flown there from the launch points")
    expect(line).to_contain_text(f"{flown['network']:.4f} network outage")
    assert page.errors == []  # type: ignore[attr-defined]
    page.context.close()


@pytest.fixture(scope="module")
def sweep(svc: Service) -> dict[str, Any]:
    """A sweep of two cells, submitted through the API (where the service has sweeps)."""
    with svc.client("planner") as c:
        if "/v1/sweeps" not in c.get("/openapi.json").json()["paths"]:
            pytest.skip("this service has no /v1/sweeps")
        spec = {
            "preset": "letter",
            "scenario": FAST_SCENARIO,
            "grid": {"num_uavs": [2, 3]},
            "schemes": ["qap"],
            "seeds": 1,
            "oracle": False,
        }
        r = c.post("/sweeps", json=spec)
        assert r.status_code == 202, r.text
        return r.json()  # type: ignore[no-any-return]


@pytest.mark.integration
def test_each_role_is_offered_what_it_may_do(
    svc: Service,
    chromium: Any,
    sweep: dict[str, Any],  # the sweep runs meanwhile
) -> None:
    from playwright.sync_api import expect

    done = plan_now(svc)
    for role, form, rerun, vehicle_ops in (
        ("viewer", 0, 0, 0),
        ("planner", 1, 1, 0),
        ("operator", 1, 1, 1),
    ):
        page = sign_in(chromium, svc, role, width=820, height=1180)  # a tablet, upright
        page.locator(f'#plans-table tr[data-plan="{done["id"]}"] button').click()
        expect(page.locator("#plan-title")).to_contain_text(f"Plan {done['id'][:8]}")
        expect(page.locator("#replay")).to_be_visible()
        expect(page.locator("#map path.track")).to_have_count(done["summary"]["num_uavs"])
        expect(page.locator("#plan-form")).to_have_count(form)
        expect(page.get_by_role("button", name="Re-run plan")).to_have_count(rerun)
        expect(page.get_by_role("button", name="Upload…")).to_have_count(vehicle_ops)
        expect(page.get_by_role("button", name="Start flight…")).to_have_count(vehicle_ops)
        expect(page.locator("#register")).to_have_count(vehicle_ops)
        # the controls are reached with the keyboard, Tab after Tab from the top of the page
        page.evaluate(RECORD_FOCUS)
        page.locator(".skip").focus()
        for _ in range(50):
            page.keyboard.press("Tab")
        reached = set(page.evaluate("window.focused"))
        assert {"slot", "slot-prev", "slot-play", "export-uav", "sign-out"} <= reached, reached
        assert ("New plan" in reached) == bool(form) and ("upload-btn" in reached) == bool(
            vehicle_ops
        )
        # readable on a tablet: nothing wider than the screen
        assert page.evaluate("document.documentElement.scrollWidth") <= 820
        assert page.errors == []  # type: ignore[attr-defined]
        page.context.close()


@pytest.mark.integration
def test_sweeps_tab_shows_progress_and_results(
    svc: Service, chromium: Any, sweep: dict[str, Any]
) -> None:
    from playwright.sync_api import expect

    page = sign_in(chromium, svc, "viewer")
    page.get_by_role("tab", name="Sweeps").click()
    row = page.locator(f'#sweeps-table tr[data-sweep="{sweep["id"]}"]')
    expect(row).to_have_attribute("data-status", "done", timeout=90_000)
    expect(row).to_contain_text("2/2")
    detail = page.locator("#sweep-detail")
    expect(detail).to_contain_text(f"Sweep {sweep['id'][:8]}: done")
    with svc.client("viewer") as c:
        rows = c.get(f"/sweeps/{sweep['id']}/rows").json()["rows"]
    tables = detail.locator("table")
    expect(tables).to_have_count(2)
    expect(tables.nth(0).locator("tbody tr")).to_have_count(2)  # one cell per fleet size
    expect(tables.nth(1).locator("tbody tr")).to_have_count(len(rows))
    for r in rows:  # one seed: each cell's mean is its row's value, ± nothing
        expect(tables.nth(0)).to_contain_text(f"{r['outage_network']:.4f}")
        expect(tables.nth(1)).to_contain_text(f"{r['outage_network']:.4f}")
    expect(page.get_by_role("button", name="Run sweep")).to_have_count(0)  # a viewer's
    assert page.errors == []  # type: ignore[attr-defined]


# Each vector layer of one of the map's groups: its data-* and its rings' [lat, lon] vertices.
VERTICES = """(group) => window.gcqapConsole.map.layers[group].getLayers().map((l) => {
    const ll = l.getLatLngs ? l.getLatLngs() : [l.getLatLng()];
    const ring = Array.isArray(ll[0]) ? ll[0] : ll;
    return [{ ...l.getElement().dataset }, ring.map((p) => [p.lat, p.lng])];
})"""


@pytest.mark.integration
def test_a_place_on_the_map_its_area_and_no_fly_zones(svc: Service, chromium: Any) -> None:
    """A scenario's GeoJSON area and zones drawn where they are, named, with a legend entry; the
    waypoints and tracks the map shows lie inside the area and outside every zone (shapely on what
    the map holds)."""
    import shapely
    from playwright.sync_api import expect

    done = plan_now(svc, scenario={**FAST_SCENARIO, **PLACE})
    page = sign_in(chromium, svc, "viewer")
    page.locator(f'#plans-table tr[data-plan="{done["id"]}"] button').click()
    expect(page.locator("#map path.track")).to_have_count(done["summary"]["num_uavs"])
    expect(page.locator("#map path.zone")).to_have_count(2)
    (area,) = page.evaluate(VERTICES, "area")
    assert area[0] == {"area": "polygon"}
    given = [[lat, lon] for lon, lat in PLACE["area"]["coordinates"][0]]
    assert area[1] == given[:-1]  # Leaflet keeps a ring without its closing point
    zones = page.evaluate(VERTICES, "zones")
    for (data, ring), zone in zip(zones, PLACE["no_fly_zones"], strict=True):
        assert ring == [[lat, lon] for lon, lat in zone["coordinates"][0]][:-1]
        el = page.locator(f'#map path.zone[data-zone="{data["zone"]}"]')
        expect(el.locator("title")).to_contain_text(f"no-fly zone '{zone['name']}'")
        left, top, right, bottom = el.evaluate(
            "e => { const r = e.getBoundingClientRect(); return [r.left, r.top, r.right, r.bottom]; }"
        )
        lons = [p[0] for p in zone["coordinates"][0]]
        lats = [p[1] for p in zone["coordinates"][0]]
        nw = page.evaluate(ON_PAGE, [max(lats), min(lons)])
        se = page.evaluate(ON_PAGE, [min(lats), max(lons)])
        assert (left, top, right, bottom) == pytest.approx((*nw, *se), abs=2.0)
    expect(page.locator("#map-legend [data-legend='zone']")).to_have_text("no-fly zone")
    expect(page.locator("#map-desc")).to_contain_text("2 no-fly zones")
    shape = shapely.Polygon([(lon, lat) for lat, lon in area[1]])
    holes = [shapely.Polygon([(lon, lat) for lat, lon in ring]) for _d, ring in zones]
    for group in ("waypoints", "tracks"):
        for _data, points in page.evaluate(VERTICES, group):
            geom = (
                shapely.LineString([(lon, lat) for lat, lon in points])
                if len(points) > 1
                else (shapely.Point(points[0][1], points[0][0]))
            )
            assert shape.contains(geom) and not any(z.intersects(geom) for z in holes), group
    assert page.errors == []  # type: ignore[attr-defined]
    page.context.close()


def _ring_close(got: list[list[float]], want: list[list[float]], tol_deg: float) -> None:
    """Two closed GeoJSON rings ([lon, lat]) with the same corners in the same order."""
    assert len(got) == len(want) and got[0] == got[-1]
    for g, w in zip(got, want, strict=True):
        assert g == pytest.approx(w, abs=tol_deg)


# A pixel at the zoom the place's area is shown at spans about 1.5 m: 5e-5 degrees is 4-6 m.
CLICK_TOL_DEG = 5e-5


def _click_at(page: Any, lat: float, lon: float) -> None:
    page.mouse.click(*page.evaluate(ON_PAGE, [lat, lon]))


def _submit_and_wait(page: Any) -> str:
    """Submit the new-plan form (its list of plans loaded); the id of the plan it made, once that
    plan is done."""
    from playwright.sync_api import expect

    rows = page.locator("#plans-table tbody tr")
    before = rows.count()
    page.get_by_role("button", name="Plan", exact=True).click()
    expect(rows).to_have_count(before + 1)  # the new plan, first
    row = rows.first
    plan_id = row.get_attribute("data-plan")
    expect(page.locator(f'#plans-table tr[data-plan="{plan_id}"]')).to_have_attribute(
        "data-status", "done", timeout=60_000
    )
    return str(plan_id)


@pytest.mark.integration
def test_a_place_drawn_on_the_map_plans_through_the_form(
    svc: Service, chromium: Any, tmp_path: Path
) -> None:
    """An area and a no-fly zone drawn by clicks on the map (with a corner undone, a drawing
    cancelled, a shape finished from the keyboard) fill the form's scenario field; the plan it
    submits holds that area and zone."""
    import shapely
    from playwright.sync_api import expect

    shown = plan_now(svc, scenario={**FAST_SCENARIO, **PLACE})
    page = sign_in(chromium, svc, "planner")
    page.locator(f'#plans-table tr[data-plan="{shown["id"]}"] button').click()
    expect(page.locator("#map path.zone")).to_have_count(2)  # a plan over the place is shown
    page.get_by_text("New plan").click()
    page.get_by_label("Preset", exact=True).select_option("letter")
    page.get_by_label("More scenario fields").fill(json.dumps(FAST_SCENARIO))
    area = PLACE["area"]["coordinates"][0]
    zone = PLACE["no_fly_zones"][0]["coordinates"][0]
    # the operator scrolls back to the map and moves it to the place (the whole area in view)
    page.evaluate("window.scrollTo(0, 0)")
    lats, lons = [p[1] for p in area], [p[0] for p in area]
    page.evaluate(
        """(b) => window.gcqapConsole.map.map.fitBounds(b, { padding: [70, 70], animate: false })""",
        [[min(lats), min(lons)], [max(lats), max(lons)]],
    )
    page.get_by_role("button", name="Draw area").click()
    expect(page.get_by_role("button", name="Draw area")).to_have_attribute("aria-pressed", "true")
    for lon, lat in area[:-1]:
        _click_at(page, lat, lon)
    expect(page.locator('#map [data-draft="corner"]')).to_have_count(len(area) - 1)
    expect(page.locator("#map path.sketch-area")).to_have_count(1)  # the polygon while drawing
    _click_at(page, (lats[0] + lats[2]) / 2, (lons[0] + lons[2]) / 2)  # a stray corner, undone
    page.get_by_role("button", name="Undo corner").click()
    expect(page.locator('#map [data-draft="corner"]')).to_have_count(len(area) - 1)
    page.get_by_role("button", name="Finish shape").click()
    expect(page.locator("#map path.draft-area")).to_have_count(1)
    expect(page.locator("#draw-tools")).to_be_hidden()
    # a zone begun and cancelled from the keyboard leaves nothing
    page.get_by_role("button", name="Draw no-fly zone").click()
    _click_at(page, zone[0][1], zone[0][0])
    page.keyboard.press("Escape")
    expect(page.locator("#draw-status")).to_have_text("Drawing the no-fly zone cancelled.")
    expect(page.locator('#map [data-draft="corner"]')).to_have_count(0)
    # the zone: three corners clicked, a stray one taken back with Backspace, the last one the
    # map's centre (moved there) added from the keyboard, Enter on the map closes it
    page.get_by_role("button", name="Draw no-fly zone").click()
    for lon, lat in zone[:3]:
        _click_at(page, lat, lon)
    _click_at(page, lats[1], (lons[0] + lons[1]) / 2)
    page.keyboard.press("Backspace")
    expect(page.locator('#map [data-draft="corner"]')).to_have_count(3)
    page.evaluate(
        "([lat, lon]) => window.gcqapConsole.map.map.panTo([lat, lon], { animate: false })",
        [zone[3][1], zone[3][0]],
    )
    page.get_by_role("button", name="Add map centre").focus()
    page.keyboard.press("Enter")
    expect(page.locator('#map [data-draft="corner"]')).to_have_count(4)
    page.locator("#map").focus()
    page.keyboard.press("Enter")
    expect(page.locator("#map path.draft-zone")).to_have_count(1)
    expect(page.locator("#draw-status")).to_have_text(
        "A no-fly zone of 4 corners is in the scenario field."
    )
    field = json.loads(page.get_by_label("More scenario fields").input_value())
    assert (
        field["users"] == FAST_SCENARIO["users"] and field["learning"] == FAST_SCENARIO["learning"]
    )
    _ring_close(field["area"]["coordinates"][0], area, CLICK_TOL_DEG)
    (drawn_zone,) = field["no_fly_zones"]
    assert drawn_zone["name"] == "zone 1" and drawn_zone["type"] == "Polygon"
    _ring_close(drawn_zone["coordinates"][0], zone, CLICK_TOL_DEG)
    page.screenshot(path=str(tmp_path / "drawn.png"))
    plan_id = _submit_and_wait(page)
    with svc.client("viewer") as c:
        got = c.get(f"/plans/{plan_id}/plan")
        assert got.status_code == 200, (plan_id, got.status_code, got.text)
        sc = got.json()["scenario"]
    _ring_close(sc["area"]["coordinates"][0], area, CLICK_TOL_DEG)
    (stored,) = sc["no_fly_zones"]
    assert stored["name"] == "zone 1"
    _ring_close(stored["coordinates"][0], zone, CLICK_TOL_DEG)
    given = shapely.Polygon(area)
    assert (
        shapely.Polygon(sc["area"]["coordinates"][0]).symmetric_difference(given).area
        < 0.01 * given.area
    )
    expect(page.locator("#map path.zone")).to_have_count(1)  # the plan drawn under the place
    # the field is the place's one home: an edit there redraws it, Clear place empties it
    without_zone = {**field, "no_fly_zones": []}
    page.get_by_label("More scenario fields").fill(json.dumps(without_zone))
    expect(page.locator("#map path.draft-zone")).to_have_count(0)
    expect(page.locator("#map path.draft-area")).to_have_count(1)
    page.get_by_role("button", name="Clear place").click()
    expect(page.locator("#map path.draft-area")).to_have_count(0)
    cleared = json.loads(page.get_by_label("More scenario fields").input_value())
    assert (
        "area" not in cleared
        and "no_fly_zones" not in cleared
        and cleared["users"] == field["users"]
    )
    assert page.errors == []  # type: ignore[attr-defined]
    page.context.close()


DROP = """([name, text]) => {
    const data = new DataTransfer();
    data.items.add(new File([text], name, { type: "application/geo+json" }));
    const map = document.getElementById("map");
    for (const type of ["dragenter", "dragover", "drop"]) {
        map.dispatchEvent(new DragEvent(type, { dataTransfer: data, bubbles: true, cancelable: true }));
    }
}"""


@pytest.mark.integration
def test_a_geojson_file_dropped_on_the_map_plans_through_the_form(
    svc: Service, chromium: Any, tmp_path: Path
) -> None:
    """A FeatureCollection (an area, a zone, user points, a track left out) dropped on the map
    fills the scenario field and plans as it is; a file whose area crosses itself, chosen
    through the file input, is refused by the service with the field named beside the form."""
    from playwright.sync_api import expect

    listed = plan_now(svc)
    page = sign_in(chromium, svc, "planner")
    expect(page.locator(f'#plans-table tr[data-plan="{listed["id"]}"]')).to_have_count(1)  # loaded
    page.get_by_text("New plan").click()
    page.get_by_label("Preset", exact=True).select_option("letter")
    page.get_by_label("More scenario fields").fill(
        json.dumps({k: v for k, v in FAST_SCENARIO.items() if k != "users"})
    )
    # a bow tie: the service names the field and says why
    bow = tmp_path / "bow.geojson"
    bow.write_text(
        json.dumps(
            {
                "type": "Polygon",
                "coordinates": [
                    [[8.54, 47.395], [8.55, 47.4], [8.55, 47.395], [8.54, 47.4], [8.54, 47.395]]
                ],
            }
        )
    )
    page.get_by_label("GeoJSON file").set_input_files(str(bow))
    expect(page.locator("#draw-status")).to_have_text(
        "bow.geojson: the area in the scenario field."
    )
    page.get_by_role("button", name="Plan", exact=True).click()
    status = page.locator("#plan-form-status")
    expect(status).to_contain_text("422")
    expect(status).to_contain_text("not a simple polygon")
    expect(status).to_contain_text("(field: scenario.area")
    # the place as a FeatureCollection, dropped on the map
    crowd = PLACE["no_fly_zones"][1]
    users = [([8.5445, 47.3965], True), ([8.549, 47.397], False), ([8.5425, 47.4015], False)]
    collection = {
        "type": "FeatureCollection",
        "features": [
            {"type": "Feature", "geometry": PLACE["area"], "properties": {"kind": "area"}},
            {
                "type": "Feature",
                "geometry": {"type": "Polygon", "coordinates": crowd["coordinates"]},
                "properties": {
                    "kind": "no_fly_zone",
                    "name": "crowd",
                    "ceiling_m": 200,
                    "floor_m": None,
                },
            },
            {
                "type": "Feature",
                "geometry": {
                    "type": "LineString",
                    "coordinates": [[8.545, 47.397], [8.546, 47.398]],
                },
                "properties": {"kind": "trajectory"},
            },
            *(
                {
                    "type": "Feature",
                    "geometry": {"type": "Point", "coordinates": xy},
                    "properties": {"priority": p},
                }
                for xy, p in users
            ),
        ],
    }
    page.evaluate(DROP, ["place.geojson", json.dumps(collection)])
    expect(page.locator("#draw-status")).to_have_text(
        "place.geojson: the area, 1 no-fly zone, 3 users in the scenario field (1 other feature left out)."
    )
    expect(page.locator("#map path.draft-area")).to_have_count(1)
    expect(page.locator("#map path.draft-zone")).to_have_count(1)
    expect(status).to_be_hidden()  # the refusal was of the place before
    field = json.loads(page.get_by_label("More scenario fields").input_value())
    assert field["area"] == PLACE["area"]
    assert field["no_fly_zones"] == [
        {"type": "Polygon", "coordinates": crowd["coordinates"], "name": "crowd", "ceiling_m": 200}
    ]
    page.screenshot(path=str(tmp_path / "dropped.png"))
    plan_id = _submit_and_wait(page)
    with svc.client("viewer") as c:
        plan = c.get(f"/plans/{plan_id}/plan").json()
    sc = plan["scenario"]
    assert sc["area"]["coordinates"] == PLACE["area"]["coordinates"]
    (zone,) = sc["no_fly_zones"]
    assert zone["coordinates"] == crowd["coordinates"]
    assert (zone["name"], zone["ceiling_m"], zone["floor_m"]) == ("crowd", 200, None)
    assert plan["users"]["priority"] == [p for _xy, p in users]
    for (x_m, y_m), (lonlat, _p) in zip(plan["users"]["xy_m"], users, strict=True):
        assert _geodetic(sc, x_m, y_m) == pytest.approx((lonlat[1], lonlat[0]), abs=1e-6)
    expect(page.locator("#map .user")).to_have_count(3)
    assert [e for e in page.errors if "422" not in e] == []  # type: ignore[attr-defined]
    page.context.close()


TILE_PNG = base64.b64decode(
    "iVBORw0KGgoAAAANSUhEUgAAAAEAAAABCAYAAAAfFcSJAAAADUlEQVR42mP8z8DwHwAFBQIAX8jx0gAAAABJRU5ErkJggg=="
)  # 1x1


@pytest.mark.integration
def test_basemap_tiles_under_the_map_when_a_tile_server_is_set(svc: Service, chromium: Any) -> None:
    """The page's tile layer, given what GCQAP_CONSOLE_TILE_URL makes the service answer (its
    settings route and its policy, checked in-process above); the tile server is the browser's
    own route, so nothing leaves the machine."""
    from playwright.sync_api import expect

    done = plan_now(svc, seed=4)
    with svc.client("viewer") as c:
        origin = c.get(f"/plans/{done['id']}/plan").json()["scenario"]["origin"]
    tiles = "https://tiles.example.org"
    settings = {
        "tile_source": "url",
        "tile_url": f"{tiles}/{{z}}/{{x}}/{{y}}.png",
        "tile_attribution": "test tiles",
        "tile_min_zoom": None,
        "tile_max_zoom": None,
        "tile_bounds_deg": None,
    }
    served: list[str] = []  # asked of the tile server
    loaded: list[str] = []  # answered to the page

    def tile(route: Any) -> None:
        served.append(route.request.url)
        route.fulfill(body=TILE_PNG, content_type="image/png")

    def configured(page: Any) -> None:
        def policy(route: Any) -> None:  # the page's policy, as the service sends it then
            r = route.fetch()
            csp = r.headers["content-security-policy"].replace("data:;", f"data: {tiles};")
            route.fulfill(response=r, headers={**r.headers, "content-security-policy": csp})

        page.route(f"{svc.base}/", policy)
        page.route(f"{svc.base}/v1/console/settings", lambda r: r.fulfill(json=settings))
        page.route(f"{tiles}/**", tile)
        page.on(
            "requestfinished",
            lambda r: (
                loaded.append(r.url)
                if r.url.startswith(tiles) and r.response().status == 200
                else None
            ),
        )

    page = sign_in(chromium, svc, "viewer", before=configured)
    page.locator(f'#plans-table tr[data-plan="{done["id"]}"] button').click()
    expect(page.locator("#map path.track")).to_have_count(done["summary"]["num_uavs"])
    images = page.locator("#map img.leaflet-tile")
    expect(images.first).to_be_attached()
    page.wait_for_function(TILES_SHOWN, arg=1)
    hrefs = images.evaluate_all("els => els.map((e) => e.getAttribute('src'))")
    z = int(hrefs[0].split("/")[3])
    # the tile under the scenario's origin (the area's south-west corner) is among them
    x, y = tile_range(origin["lat_deg"], origin["lon_deg"], z)
    assert f"{tiles}/{z}/{x}/{y}.png" in hrefs, hrefs
    assert 1 <= len(hrefs) <= 64 and 1 <= z <= 19
    expect(page.locator("#map-legend")).to_contain_text("test tiles")
    expect(page.locator("#map path.graticule")).to_have_count(0)  # tiles instead
    while len(loaded) < len(hrefs):  # each tile fetched once, answered 200
        page.wait_for_event("requestfinished")
    assert sorted(served) == sorted(hrefs) == sorted(loaded), (served, loaded)
    assert page.errors == []  # type: ignore[attr-defined]


# Every tile of the map's basemap shown, each decoded as an image `size` pixels wide.
TILES_SHOWN = """(size) => {
    const tiles = [...document.querySelectorAll("#map img.leaflet-tile")];
    return tiles.length > 0 && tiles.every((t) => t.classList.contains("leaflet-tile-loaded")
        && t.complete && t.naturalWidth === size);
}"""


@pytest.mark.integration
def test_basemap_from_a_local_mbtiles_file(svc: Service, chromium: Any, tmp_path: Path) -> None:
    """GCQAP_CONSOLE_TILES: the service serves the file's tiles, the console reads them with its
    key and shows them under the plan (each the file's tile for its place), asks for none outside
    the file, and nothing of anyone else."""
    from playwright.sync_api import expect

    with svc.client("viewer") as c:  # the plans' origin (the area's south-west corner)
        o = c.get(f"/plans/{plan_now(svc)['id']}/plan").json()["scenario"]["origin"]
    lat0, lon0 = o["lat_deg"], o["lon_deg"]
    path = tmp_path / "area.mbtiles"
    bounds = (lon0 - 0.03, lat0 - 0.03, lon0 + 0.04, lat0 + 0.04)
    tiles = make_mbtiles(path, bounds_deg=bounds, zooms=range(12, 17), attribution="area tiles")
    with service(GCQAP_CONSOLE_TILES=str(path)) as svc:
        done = plan_now(svc)
        page = sign_in(chromium, svc, "viewer")
        page.locator(f'#plans-table tr[data-plan="{done["id"]}"] button').click()
        expect(page.locator("#map path.track")).to_have_count(done["summary"]["num_uavs"])
        page.wait_for_function(TILES_SHOWN, arg=256, timeout=20_000)
        shown = page.locator("#map img.leaflet-tile").evaluate_all(
            "els => els.map((e) => [e.dataset.tile, e.getAttribute('src')])"
        )
        zooms = set()
        for key, src in shown:
            z, x, y = (int(v) for v in key.split("/"))
            zooms.add(z)
            assert src.startswith("data:image/png;base64,"), src[:40]
            assert base64.b64decode(src.split(",", 1)[1]) == tiles[z, x, y], key
        (z,) = zooms
        x, y = tile_range(lat0, lon0, z)
        assert f"{z}/{x}/{y}" in {key for key, _src in shown}
        expect(page.locator("#map-legend")).to_contain_text("area tiles")
        expect(page.locator("#map path.graticule")).to_have_count(0)
        # out to a view wider than the file: no tile asked for outside it (none answered 404)
        page.evaluate("() => window.gcqapConsole.map.map.setZoom(11, { animate: false })")
        page.wait_for_function(TILES_SHOWN, arg=256, timeout=20_000)
        asked = [u for u in page.requests if "/v1/console/tiles/" in u]  # type: ignore[attr-defined]
        for url in asked:  # below the file's least zoom, its least zoom's tiles made smaller
            z, x, y = (int(v) for v in url.rsplit("/", 3)[1:])
            assert (z, x, y) in tiles, url
        assert asked and all(u.startswith(f"{svc.base}/v1/console/tiles/") for u in asked)
        elsewhere = [u for u in page.requests if not u.startswith((f"{svc.base}/", "data:"))]  # type: ignore[attr-defined]
        assert elsewhere == [] and page.errors == []  # type: ignore[attr-defined]
        page.context.close()
