"""REST plan jobs: submit, status, summary, plan JSON, missions, errors, persistence."""

from __future__ import annotations

import json
import math

import httpx
import pytest

from api.core.config import Settings, get_settings
from api.core.problems import STATUS_TABLE, status_for
from gcqap_mission.errors import (
    ConfigError,
    FormatError,
    LimitViolation,
    LinkError,
    MissionMismatch,
    MissionRejected,
    MissionTimeout,
)
from gcqap_mission.learning.radio_record import apply_setting
from gcqap_mission.mission.convert import plan_to_missions
from gcqap_mission.planner import Plan, plan, plans_equal
from gcqap_mission.presets import preset_scenario
from tests.support.rest import SMALL_SCENARIO, ClientFactory, small_body, wait_status


async def _submit_wait(client: httpx.AsyncClient, body: dict) -> dict:
    r = await client.post("/plans", params={"wait": "true"}, json=body)
    assert r.status_code == 200, r.text
    return r.json()


def _comparable(plan_json: str) -> str:
    d = json.loads(plan_json)
    d.pop("timings_s")
    return json.dumps(d, sort_keys=True)


async def _count(client: httpx.AsyncClient) -> int:
    return len((await client.get("/plans")).json())


def _aware(stamp: str) -> bool:
    return stamp.endswith("Z") or stamp.endswith("+00:00")


async def test_health_needs_no_key_and_names_no_file(make_client: ClientFactory) -> None:
    async with make_client(role=None) as client:
        r = await client.get("/health")
        assert r.status_code == 200
        assert r.json() == {"status": "ok", "version": r.json()["version"], "database": "ok"}
        assert "plans.db" not in r.text and "sqlite" not in r.text


async def test_plan_done_with_summary_plan_and_missions(client: httpx.AsyncClient) -> None:
    job = await _submit_wait(client, small_body())
    assert job["status"] == "done" and job["error"] is None
    s = job["summary"]
    assert s["scheme"] == "qap" and s["seed"] == 3 and s["num_uavs"] == 3 and s["num_users"] == 30
    assert s["waypoints"] == 16 and s["oracle"] is None
    for cls in ("priority", "non_priority", "network"):
        assert 0.0 <= s["outage"][cls] <= 1.0
    assert {"condensation", "training", "total"} <= set(s["timings_s"])

    # The stored plan is the library's plan, bit for bit (timings aside).
    r = await client.get(f"/plans/{job['id']}/plan")
    assert r.status_code == 200 and r.headers["content-type"] == "application/json"
    stored = Plan.from_json(r.content)
    direct = plan(preset_scenario("letter", SMALL_SCENARIO), scheme="qap", seed=3, oracle=False)
    assert plans_equal(stored, direct)
    assert s["outage"]["network"] == stored.evaluation.outage_network

    # Missions: what the converter (and its validator) gives, NaN sent as null.
    r = await client.get(f"/plans/{job['id']}/missions")
    assert r.status_code == 200
    body = r.json()
    assert body["validated"] is True
    expected = plan_to_missions(stored)
    assert [u["uav"] for u in body["uavs"]] == [m.uav for m in expected]
    for got, want in zip(body["uavs"], expected, strict=True):
        assert len(got["mission"]) == len(want.mission)
        assert [it["command"] for it in got["mission"]] == [int(i.command) for i in want.mission]
        assert [(it["x"], it["y"]) for it in got["mission"]] == [(i.x, i.y) for i in want.mission]
        assert got["mission"][0]["param4"] is None and math.isnan(want.mission[0].param4)
        assert len(got["fence"]) == len(want.fence) and len(got["rally"]) == len(want.rally)

    listed = (await client.get("/plans")).json()
    assert [p["id"] for p in listed] == [job["id"]]


async def test_submit_returns_202_then_done(client: httpx.AsyncClient) -> None:
    r = await client.post("/plans", json=small_body())
    assert r.status_code == 202
    job = r.json()
    assert job["status"] in ("queued", "running", "done")
    assert r.headers["location"] == f"/v1/plans/{job['id']}"
    assert _aware(job["created"]) and job["progress"]["episodes"] == 5
    status = await wait_status(
        client, job["id"], lambda j: j["status"] not in ("queued", "running")
    )
    assert status["status"] == "done" and status["summary"]["waypoints"] == 16
    assert status["progress"] == {"episodes_done": 5, "episodes": 5}
    assert status["preset"] == "letter" and status["submitted_by"] == "test"
    # Every timestamp carries its time zone, in GET answers as in POST answers.
    for stamp in (status["created"], status["started"], status["finished"]):
        assert _aware(stamp), stamp
    listed = (await client.get("/plans")).json()[0]
    assert _aware(listed["created"]) and _aware(listed["finished"])


async def test_default_preset_is_operational(client: httpx.AsyncClient) -> None:
    body = {"scenario": dict(SMALL_SCENARIO), "seed": 2, "oracle": False}
    r = await client.post("/plans", params={"wait": "true"}, json=body)
    assert r.status_code == 200, r.text
    assert r.json()["preset"] == "operational"
    stored = Plan.from_json((await client.get(f"/plans/{r.json()['id']}/plan")).content)
    # the scenario asked for, with the radio settings the planner decided (what the plan flies)
    assert stored.radio_plan is not None
    asked = preset_scenario("operational", SMALL_SCENARIO)
    assert stored.scenario == apply_setting(asked, stored.radio_plan.setting)
    assert stored.scenario.radio.interference == "rb"


async def test_operational_summary_carries_the_radio_plan_and_the_oracle_check(
    client: httpx.AsyncClient,
) -> None:
    body = {
        "scenario": {**SMALL_SCENARIO, "oracle": {"fading_samples": 8, "race_samples": 16}},
        "seed": 1000,
        "oracle": True,
    }
    job = await _submit_wait(client, body)
    s = job["summary"]
    r = s["radio_plan"]
    assert set(r["decided"]) == {"power_control", "priority_power", "block_plan", "altitude"}
    stored = Plan.from_json((await client.get(f"/plans/{job['id']}/plan")).content)
    assert stored.radio_plan is not None
    assert r["setting"]["p0_dbm"] == stored.scenario.radio.p0_dbm
    offset = stored.scenario.radio.p0_priority_offset_db
    assert r["setting"]["p0_priority_offset_db"] == offset
    assert r["setting"]["altitude_m"] == stored.scenario.altitude_m
    assert r["given"]["p0_dbm"] == -80.0  # the scenario's own value
    assert s["above_oracle"] == stored.above_oracle
    assert isinstance(s["above_oracle"], bool)
    # the oracle's placement flown from the launch points, as the stored plan holds it
    assert stored.radio_plan.oracle_flown is not None
    assert r["oracle_flown"]["network"] == stored.radio_plan.oracle_flown.outage_network
    assert r["oracle_flown"]["priority"] == stored.radio_plan.oracle_flown.outage_priority
    # the letter decides nothing: no radio plan in its summary
    letter = await _submit_wait(client, small_body())
    assert letter["summary"]["radio_plan"] is None


async def test_same_seed_same_plan_json(client: httpx.AsyncClient) -> None:
    a, b, c = [await _submit_wait(client, small_body(seed=s)) for s in (5, 5, 6)]
    ja, jb, jc = [(await client.get(f"/plans/{j['id']}/plan")).text for j in (a, b, c)]
    assert a["id"] != b["id"]
    assert _comparable(ja) == _comparable(jb)
    assert _comparable(ja) != _comparable(jc)


@pytest.mark.parametrize(
    ("body", "field"),
    [
        (small_body(scenario={**SMALL_SCENARIO, "num_uavs": 0}), "scenario.num_uavs"),
        (small_body(seed=-1), "seed"),
        (small_body(seed="zero"), "seed"),
        (small_body(scheme="greedy"), "scheme"),
        (small_body(preset="nope"), "preset"),
        (small_body(colour="red"), "colour"),  # unknown top-level field
        (small_body(scenario={**SMALL_SCENARIO, "v_maxx": 3}), "scenario.v_maxx"),
        # numbers a mission item's float32 cannot carry, refused before a plan is made
        (small_body(scenario={**SMALL_SCENARIO, "max_alt_m": 1e40}), "scenario.max_alt_m"),
        (small_body(scenario={**SMALL_SCENARIO, "slot_s": 1e39}), "scenario.slot_s"),
        (
            small_body(scenario={**SMALL_SCENARIO, "users": {"count": 0, "seed": 1}}),
            "scenario.users",
        ),
        (
            small_body(scenario={**SMALL_SCENARIO, "learning": {"episodes": 0}}),
            "scenario.learning.episodes",
        ),
        (small_body(scenario=[1, 2]), "scenario"),
    ],
)
async def test_bad_body_422_names_the_field(
    client: httpx.AsyncClient, body: dict, field: str
) -> None:
    r = await client.post("/plans", json=body)
    assert r.status_code == 422, r.text
    err = r.json()
    assert err["error"] in ("RequestValidationError", "ConfigError")
    assert err["field"].startswith(field), err
    assert "Traceback" not in r.text
    assert await _count(client) == 0  # nothing stored


async def test_not_json_is_422(client: httpx.AsyncClient) -> None:
    r = await client.post(
        "/plans", content=b"{not json", headers={"content-type": "application/json"}
    )
    assert r.status_code == 422 and "Traceback" not in r.text


async def test_failing_plan_names_field_and_keeps_earlier_plans(
    client: httpx.AsyncClient,
) -> None:
    good = await _submit_wait(client, small_body())
    good_json = (await client.get(f"/plans/{good['id']}/plan")).text

    bad_body = small_body(scenario={**SMALL_SCENARIO, "v_max_m_s": 1})  # disconnected graph
    r = await client.post("/plans", params={"wait": "true"}, json=bad_body)
    assert r.status_code == 422
    assert r.json()["error"] == "ConfigError" and r.json()["field"] == "v_max_m_s", r.json()
    failed_id = r.json()["plan_id"]

    # Without wait: accepted, then failed with the field.
    r = await client.post("/plans", json=bad_body)
    assert r.status_code == 202
    status = await wait_status(client, r.json()["id"], lambda j: j["status"] == "failed")
    assert status["error"]["field"] == "v_max_m_s" and status["summary"] is None

    failed = (await client.get(f"/plans/{failed_id}")).json()
    assert failed["status"] == "failed" and failed["error"]["error"] == "ConfigError"
    r = await client.get(f"/plans/{failed_id}/plan")
    assert r.status_code == 409 and r.json()["error"] == "PlanNotReady"
    assert (await client.get(f"/plans/{failed_id}/missions")).status_code == 409

    # The earlier plan is intact.
    again = (await client.get(f"/plans/{good['id']}")).json()
    assert again["status"] == "done" and again["summary"] == good["summary"]
    assert (await client.get(f"/plans/{good['id']}/plan")).text == good_json
    assert len((await client.get("/plans")).json()) == 3


async def test_unknown_id_404(client: httpx.AsyncClient) -> None:
    for path in ("/plans/nope", "/plans/nope/plan", "/plans/nope/missions", "/plans/nope/uploads"):
        r = await client.get(path)
        assert r.status_code == 404, path
        assert r.json()["error"] == "UnknownPlan"
    r = await client.post(
        "/plans/nope/uploads", json={"assignments": [{"uav": 0, "vehicle_id": "x"}]}
    )
    assert r.status_code == 404


async def test_persists_across_restarts(make_client: ClientFactory) -> None:
    async with make_client() as first:
        job = await _submit_wait(first, small_body())
        text = (await first.get(f"/plans/{job['id']}/plan")).text
    async with make_client() as second:
        again = (await second.get(f"/plans/{job['id']}")).json()
        assert again["status"] == "done" and again["summary"] == job["summary"]
        assert (await second.get(f"/plans/{job['id']}/plan")).text == text
        assert (await second.get(f"/plans/{job['id']}/missions")).status_code == 200
        assert await _count(second) == 1


def test_status_table() -> None:
    cases = {
        ConfigError("x", field="f"): 422,
        LimitViolation("x", seq=3, reason="fence"): 422,
        FormatError("x"): 422,
        MissionRejected("x", result=4): 409,
        MissionMismatch("x", seq=1): 409,
        MissionTimeout("x"): 504,
        LinkError("x"): 502,
        RuntimeError("x"): 500,
    }
    for exc, status in cases.items():
        assert status_for(exc) == status, exc
    # subclasses come before their bases, or they could never match
    kinds = [k for k, _ in STATUS_TABLE]
    for i, k in enumerate(kinds):
        assert not any(issubclass(k, base) for base in kinds[:i]), k


def test_settings_from_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("GCQAP_DATABASE_URL", "sqlite:///elsewhere.db")
    monkeypatch.setenv("GCQAP_VEHICLE_HOSTS", '["127.0.0.1", "10.0.0.0/8"]')
    monkeypatch.setenv("GCQAP_UPLOAD_TIMEOUT_S", "3.5")
    s = Settings()
    assert s.database_url == "sqlite:///elsewhere.db"
    assert s.vehicle_hosts == ["127.0.0.1", "10.0.0.0/8"] and s.upload_timeout_s == 3.5
    get_settings.cache_clear()
    try:
        assert get_settings() is get_settings()
    finally:
        get_settings.cache_clear()
    with pytest.raises(ValueError, match="signing_key"):
        Settings(signing_key="abc")
