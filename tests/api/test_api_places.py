"""REST with a real place: a GeoJSON area, a no-fly zone and users as points plan to a done job whose
GeoJSON export holds the place; a wrong zone is a 422 naming its field."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import httpx
from shapely.geometry import LineString, shape

from tests.support.rest import small_body

EXAMPLES = Path(__file__).parents[2] / "docs" / "examples"


def _place_scenario() -> dict[str, Any]:
    data: dict[str, Any] = json.loads((EXAMPLES / "zurich-place.json").read_text())
    ring = data["area"]["coordinates"][0]
    v, nxt, prev = ring[0], ring[1], ring[-2]
    # a triangle cut off the convex area's first corner: no leg between allowed points crosses it
    a = [v[0] + 0.3 * (nxt[0] - v[0]), v[1] + 0.3 * (nxt[1] - v[1])]
    b = [v[0] + 0.3 * (prev[0] - v[0]), v[1] + 0.3 * (prev[1] - v[1])]
    data["no_fly_zones"] = [{"type": "Polygon", "name": "corner", "coordinates": [[v, a, b, v]]}]
    data["users"] = {
        "type": "FeatureCollection",
        "features": [
            {
                "type": "Feature",
                "geometry": {"type": "Point", "coordinates": lonlat},
                "properties": {"priority": pr},
            }
            for lonlat, pr in (
                ([8.5420, 47.3960], True),
                ([8.5480, 47.4010], False),
                ([8.5500, 47.3990], False),
            )
        ],
    }
    data["learning"] = {"episodes": 5, "slots_per_episode": 10, "eval_rollouts": 4}
    data["v_max_m_s"] = 20
    return data


async def test_a_geojson_scenario_plans_and_exports_its_place(client: httpx.AsyncClient) -> None:
    body = small_body(scenario=_place_scenario())
    r = await client.post("/plans", params={"wait": "true"}, json=body)
    assert r.status_code == 200, r.text
    job = r.json()
    assert job["status"] == "done", job
    r = await client.get(f"/plans/{job['id']}/export", params={"format": "geojson"})
    assert r.status_code == 200
    by_kind: dict[str, list[dict[str, Any]]] = {}
    for f in r.json()["features"]:
        by_kind.setdefault(f["properties"]["kind"], []).append(f)
    assert by_kind["area"][0]["geometry"] == body["scenario"]["area"]
    assert [f["properties"]["name"] for f in by_kind["no_fly_zone"]] == ["corner"]
    assert [f["properties"]["priority"] for f in by_kind["user"]] == [True, False, False]
    area = shape(by_kind["area"][0]["geometry"])
    zone = shape(by_kind["no_fly_zone"][0]["geometry"])
    for f in by_kind["trajectory"]:
        track = LineString([c[:2] for c in f["geometry"]["coordinates"]])
        assert area.buffer(1e-7).contains(track) and not zone.intersects(track)
    fences = [f for f in by_kind["fence"] if not f["properties"]["inclusion"]]
    assert len(fences) == 1  # the zone as an exclusion fence


async def test_a_wrong_zone_is_422_naming_the_field(client: httpx.AsyncClient) -> None:
    scenario = _place_scenario()
    scenario["no_fly_zones"][0]["ceiling"] = 80
    r = await client.post("/plans", params={"wait": "true"}, json=small_body(scenario=scenario))
    assert r.status_code == 422, r.text
    assert "Traceback" not in r.text
    assert "no_fly_zones.0.ceiling" in r.text and "did you mean 'ceiling_m'" in r.text
