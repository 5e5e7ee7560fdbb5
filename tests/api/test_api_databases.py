"""The store on SQLite and on a real PostgreSQL server: Alembic migrations (empty database,
first-release database, down and up again), aware timestamps, and the API through HTTP."""

from __future__ import annotations

import datetime as dt
from pathlib import Path

import httpx
import pytest
from alembic.autogenerate import compare_metadata
from alembic.migration import MigrationContext
from sqlalchemy import create_engine, inspect, text

from api.db import migrations
from api.db.audit import AuditStore
from api.db.engine import Database
from api.db.fleet import FleetStore
from api.db.keys import KeyStore
from api.db.plans import PlanStore
from api.db.sweeps import SweepStore
from api.db.tables import Base
from tests.support.rest import SIM_SPEED_M_S, ClientFactory, long_body, small_body, wait_status
from tests.support.service import Served, cli


@pytest.fixture(params=["sqlite", "postgresql"])
def any_db_url(request: pytest.FixtureRequest, tmp_path: Path) -> str:
    if request.param == "sqlite":
        return f"sqlite:///{tmp_path / 'store.db'}"
    return request.getfixturevalue("pg_url")  # skips where no PostgreSQL server can run


def _tables(url: str) -> set[str]:
    engine = create_engine(url)
    try:
        return set(inspect(engine).get_table_names())
    finally:
        engine.dispose()


def test_migrations_build_the_schema_the_tables_declare(any_db_url: str) -> None:
    engine = create_engine(any_db_url)
    try:
        migrations.upgrade(engine)
        assert migrations.current(engine) == migrations.head() == "0005"
        with engine.connect() as conn:
            diff = compare_metadata(
                MigrationContext.configure(conn, opts={"compare_type": True}), Base.metadata
            )
        assert diff == []
        migrations.downgrade(engine, "base")
        assert _tables(any_db_url) == {"alembic_version"}
        migrations.upgrade(engine)
        assert {
            "plans",
            "uploads",
            "api_keys",
            "audit",
            "vehicles",
            "upload_jobs",
            "flights",
            "sweeps",
        } <= _tables(any_db_url)
    finally:
        engine.dispose()


def test_a_first_release_database_is_upgraded_in_place(any_db_url: str) -> None:
    engine = create_engine(any_db_url)
    try:
        migrations.upgrade(engine, migrations.FIRST)
        with engine.begin() as conn:
            conn.execute(text("DROP TABLE alembic_version"))  # as create_all left it
            conn.execute(
                text(
                    "INSERT INTO plans (id, created, status, scheme, seed, oracle, scenario_json)"
                    " VALUES ('old', :t, 'done', 'qap', 1, false, '{}')"
                ),
                {"t": dt.datetime(2026, 1, 2, 3, 4, 5)},
            )
    finally:
        engine.dispose()
    db = Database(any_db_url)
    store = PlanStore(db)
    try:
        assert migrations.current(db.engine) == migrations.head()
        old = store.get_plan("old")
        assert old.status == "done" and old.episodes_done == 0 and old.preset is None
        assert (old.root_id, old.version, old.parent_id, old.start_slot) == ("old", 1, None, 0)
        assert old.created.tzinfo is not None
    finally:
        db.close()


def test_store_keeps_aware_times_keys_and_audit(any_db_url: str) -> None:
    db = Database(any_db_url)
    store, keys, audit = PlanStore(db), KeyStore(db), AuditStore(db)
    try:
        rec = store.create_plan(scenario={"a": 1}, scheme="qap", seed=1, oracle=False)
        assert store.mark_running(rec.id) and not store.mark_running(rec.id)
        store.set_progress(rec.id, 3, 10)
        assert store.mark_stopped(rec.id, "cancelled", "asked")
        again = store.get_plan(rec.id)
        assert again.status == "cancelled" and (again.episodes_done, again.episodes_total) == (
            3,
            10,
        )
        for stamp in (again.created, again.started, again.finished):
            assert stamp is not None and stamp.utcoffset() == dt.timedelta(0)
        assert again.created <= again.started <= again.finished  # type: ignore[operator]
        key_rec, key = keys.create_key(role="operator", name="ops")
        assert keys.authenticate(key) == keys.authenticate(key)  # same record
        assert keys.authenticate(key + "x") is None and keys.active_keys() == 1
        audit.add(
            key=key_rec, method="POST", path="/v1/x", action="POST /v1/x", target="t", status=201
        )
        (entry,) = audit.entries()
        assert entry.key_name == "ops" and entry.outcome == "ok" and entry.time.tzinfo is not None
        keys.revoke_key(key_rec.id)
        assert keys.authenticate(key) is None and keys.active_keys() == 0
    finally:
        db.close()


def test_rows_stored_by_the_service_read_back_as_its_records(any_db_url: str) -> None:
    """Rows as the service writes them (JSON text, JSON columns, status words), put in by SQL
    alone, come back through each repository as the records they stood for."""
    t = dt.datetime(2026, 1, 2, 3, 4, 5, tzinfo=dt.UTC)
    stamp = t.replace(tzinfo=None) if any_db_url.startswith("sqlite") else t  # as UtcDateTime
    db = Database(any_db_url)
    try:
        with db.engine.begin() as conn:
            for sql, values in (
                (
                    "INSERT INTO plans (id, created, status, preset, scheme, seed, oracle,"
                    " scenario_json, overrides_json, episodes_done, episodes_total, summary,"
                    " root_id, version, start_slot) VALUES ('p', :t, 'done', 'letter', 'qap', 3,"
                    " true, :scenario, :overrides, 5, 5, :summary, 'p', 1, 0)",
                    {
                        "scenario": '{"a": 1, "b": [2]}',
                        "overrides": '{"c": {"d": 4}}',
                        "summary": '{"outage": 0.25}',
                    },
                ),
                (
                    "INSERT INTO api_keys (id, name, role, prefix, digest, created)"
                    " VALUES ('k', 'ops', 'operator', 'gcqap_abcdef', 'x', :t)",
                    {},
                ),
                (
                    "INSERT INTO audit (time, key_id, key_name, role, method, path, action,"
                    " target, status, outcome) VALUES (:t, 'k', 'ops', 'operator', 'POST',"
                    " '/v1/x', 'POST /v1/x', NULL, 403, 'denied')",
                    {},
                ),
                (
                    "INSERT INTO vehicles (id, name, url, system_id, signing, created, held)"
                    " VALUES ('v', 'uav-1', 'udpout:127.0.0.1:1', 7, false, :t, :held)",
                    {"held": '{"plan_id": "p", "uav": 0}'},
                ),
                (
                    "INSERT INTO upload_jobs (id, plan_id, created, status, doc)"
                    " VALUES ('u', 'p', :t, 'done', '{\"vehicles\": []}')",
                    {},
                ),
                (
                    "INSERT INTO flights (id, plan_id, created, status, submitted_by, doc)"
                    " VALUES ('f', 'p', :t, 'aborted', 'ops', '{\"commands\": []}')",
                    {},
                ),
                (
                    "INSERT INTO sweeps (id, created, status, spec, cells_total, cells_done,"
                    " cells_failed) VALUES ('s', :t, 'cancelled', '{\"seeds\": [0]}', 4, 1, 0)",
                    {},
                ),
            ):
                conn.execute(text(sql), {"t": stamp, **values})
        plan = PlanStore(db).get_plan("p")
        assert (plan.status, plan.preset, plan.scheme, plan.seed) == ("done", "letter", "qap", 3)
        assert plan.scenario == {"a": 1, "b": [2]} and plan.overrides == {"c": {"d": 4}}
        assert plan.summary == {"outage": 0.25} and plan.oracle and plan.episodes_done == 5
        assert plan.created == t and plan.finished is None
        (key,) = KeyStore(db).list_keys()
        assert (key.id, key.name, key.role, key.prefix) == ("k", "ops", "operator", "gcqap_abcdef")
        assert key.created == t and key.revoked is None
        (entry,) = AuditStore(db).entries()
        assert (entry.role, entry.status, entry.outcome) == ("operator", 403, "denied")
        assert entry.time == t and entry.target is None
        fleet = FleetStore(db)
        vehicle = fleet.vehicle("v")
        assert (vehicle.system_id, vehicle.signing) == (7, False)
        assert vehicle.held == {"plan_id": "p", "uav": 0}
        upload, flight = fleet.upload("u"), fleet.flight("f")
        assert (upload.status, upload.doc, upload.submitted_by) == ("done", {"vehicles": []}, None)
        assert (flight.status, flight.doc) == ("aborted", {"commands": []})
        assert flight.submitted_by == "ops"
        sweep = SweepStore(db).get("s")
        assert (sweep.status, sweep.spec) == ("cancelled", {"seeds": [0]})
        assert (sweep.cells_total, sweep.cells_done, sweep.cells_failed) == (4, 1, 0)
    finally:
        db.close()


async def test_api_on_each_database(make_client: ClientFactory, any_db_url: str) -> None:
    async with make_client(database_url=any_db_url) as client:
        r = await client.post("/plans", json=small_body(), params={"wait": "true"})
        assert r.status_code == 200 and r.json()["status"] == "done", r.text
        done = r.json()
        assert (await client.get(f"/plans/{done['id']}/missions")).status_code == 200
        long = (await client.post("/plans", json=long_body())).json()
        await wait_status(client, long["id"], lambda j: j["progress"]["episodes_done"] > 0)
    # The app stopped with the long job running: it is interrupted, the rest is there.
    async with make_client(database_url=any_db_url) as client:
        assert (await client.get(f"/plans/{long['id']}")).json()["status"] == "interrupted"
        again = (await client.get(f"/plans/{done['id']}")).json()
        assert again["summary"] == done["summary"] and again["finished"] == done["finished"]
        log = (await client.get("/audit")).json()
        assert [a["target"] for a in log] == [long["id"], done["id"]]


@pytest.mark.integration
def test_served_on_postgresql(pg_url: str) -> None:
    key = cli("keys", "create", "--role", "viewer", "--database", pg_url)
    assert key.returncode == 0, key.stderr
    with Served(pg_url) as served:
        r = httpx.get(
            f"{served.url}/plans", headers={"Authorization": f"Bearer {key.stdout.strip()}"}
        )
        assert r.status_code == 200 and r.json() == []
        assert "postgresql" not in httpx.get(f"{served.url}/health").text
        code, seconds, err = served.stop()
    assert seconds < 5.0 and "Traceback" not in err, (code, err)


@pytest.mark.integration
async def test_vehicles_uploads_and_flights_on_postgresql(
    make_client: ClientFactory, pg_url: str
) -> None:
    from api.demo.processes import free_udp_base_port, sim_vehicles
    from tests.support.fleet import flight_body, plan_upload, register, until

    base = free_udp_base_port(2)
    with sim_vehicles(2, base_port=base, speedup=50.0, max_speed_m_s=SIM_SPEED_M_S) as (urls, _sim):
        async with make_client(database_url=pg_url) as client:
            vehicles = await register(client, urls)
            plan_id = await plan_upload(client, vehicles)
            r = await client.post("/flights", json=flight_body(plan_id, vehicles))
            assert r.status_code == 201, r.text
            done = await until(
                client, f"/flights/{r.json()['id']}", lambda b: b["status"] == "done", timeout_s=60
            )
            assert done["result"]["slots"] > 0
        async with make_client(database_url=pg_url) as client:
            again = (await client.get(f"/flights/{done['id']}")).json()
            assert again["status"] == "done" and again["result"] == done["result"]
            relinked = await until(client, "/vehicles", lambda b: all(v["link"] == "up" for v in b))
            assert all(v["holds"]["plan_id"] == plan_id and v["in_sync"] for v in relinked)
