"""A misspelt or wrong field in a REST body: 422 naming every one, with the field it most likely
meant, never a model class of the service."""

from __future__ import annotations

from tests.support.rest import ClientFactory, small_body


async def test_a_misspelt_body_field_is_suggested(make_client: ClientFactory) -> None:
    async with make_client(role="planner") as client:
        body = small_body()
        body["schem"] = body.pop("scheme")
        r = await client.post("/plans", json=body)
    assert r.status_code == 422, r.text
    err = r.json()
    assert err["field"] == "schem"
    assert err["message"] == "schem: unknown field (did you mean 'scheme'?)"


async def test_every_misspelt_scenario_field_is_listed_with_its_suggestion(
    make_client: ClientFactory,
) -> None:
    scenario = {"num_uav": 2, "users": {"count": 30, "priority_fractio": 0.2}}
    async with make_client(role="planner") as client:
        r = await client.post("/plans", json=small_body(scenario=scenario))
    assert r.status_code == 422, r.text
    err = r.json()
    assert {(e["field"], e["message"]) for e in err["errors"]} == {
        ("scenario.num_uav", "unknown field (did you mean 'num_uavs'?)"),
        ("scenario.users.priority_fractio", "unknown field (did you mean 'priority_fraction'?)"),
    }
    for e in err["errors"]:  # the one-line message holds them all
        assert f"{e['field']}: {e['message']}" in err["message"]
    assert "GeneratedUsers" not in r.text and "tuple[" not in r.text and "more)" not in r.text


async def test_a_value_of_no_type_the_field_takes_says_what_would_do(
    make_client: ClientFactory,
) -> None:
    async with make_client(role="planner") as client:
        r = await client.post("/plans", json=small_body(scenario={"users": 5}))
    assert r.status_code == 422, r.text
    assert r.json()["message"] == "scenario.users: should be an object or a list"


async def test_a_misspelt_vehicle_field_is_suggested(make_client: ClientFactory) -> None:
    async with make_client(role="operator") as client:
        r = await client.post(
            "/vehicles", json={"nme": "uav-1", "url": "udpout:127.0.0.1:9", "system_id": 1}
        )
    assert r.status_code == 422, r.text
    fields = {e["field"]: e["message"] for e in r.json()["errors"]}
    assert fields["nme"] == "unknown field (did you mean 'name'?)"
    assert "name" in fields  # and the missing one is listed too
