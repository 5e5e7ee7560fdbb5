"""GET /plans/{id}/export: the same files as `gcqap-mission export`, read back to the same items."""

from __future__ import annotations

import json

import httpx

from gcqap_mission.mission.convert import plan_to_missions
from gcqap_mission.mission.qgc_plan import loads_qgc_plan
from gcqap_mission.mission.wpl import loads_wpl
from gcqap_mission.planner import Plan
from tests.support.rest import small_body


async def test_export_formats_read_back_to_the_plans_items(client: httpx.AsyncClient) -> None:
    r = await client.post("/plans", params={"wait": "true"}, json=small_body())
    assert r.status_code == 200, r.text
    pid = r.json()["id"]
    stored = Plan.from_json((await client.get(f"/plans/{pid}/plan")).content)
    missions = plan_to_missions(stored)

    r = await client.get(f"/plans/{pid}/export", params={"format": "wpl", "uav": 1})
    assert r.status_code == 200 and r.text.startswith("QGC WPL 110")
    assert f"{pid}_uav1.waypoints" in r.headers["content-disposition"]
    assert tuple(loads_wpl(r.text)) == missions[1].mission

    r = await client.get(f"/plans/{pid}/export", params={"format": "qgc-plan", "uav": 0})
    assert r.status_code == 200 and r.json()["fileType"] == "Plan"
    back = loads_qgc_plan(r.text)
    assert tuple(back.mission) == missions[0].mission

    r = await client.get(f"/plans/{pid}/export", params={"format": "geojson"})
    assert r.status_code == 200 and r.headers["content-type"].startswith("application/geo+json")
    assert json.loads(r.text)["type"] == "FeatureCollection"


async def test_export_bad_requests_name_the_field(client: httpx.AsyncClient) -> None:
    pid = (await client.post("/plans", params={"wait": "true"}, json=small_body())).json()["id"]
    for params, field in (
        ({"format": "wpl"}, "uav"),
        ({"format": "wpl", "uav": 9}, "uav"),
        ({"format": "kml", "uav": 0}, "format"),
    ):
        r = await client.get(f"/plans/{pid}/export", params=params)
        assert r.status_code == 422, r.text
        assert field in r.text
    assert (await client.get("/plans/nope/export", params={"format": "geojson"})).status_code == 404
