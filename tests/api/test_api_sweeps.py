"""Sweeps through the REST service: submitted, followed on the event stream, read back as rows
(the sweep engine's own, bit for bit), summary and Parquet; bad SPECs, roles, cancel, a service
restarted mid-sweep and resumed, and a dask cluster."""

from __future__ import annotations

import io
import json
import re
import signal
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import httpx
import pandas as pd
import pytest

from api.core.config import Settings
from api.db.engine import Database
from api.db.sweeps import SweepStore
from api.main import create_app
from gcqap_mission.sweep import TIMING_COLUMNS, aggregate, read_rows, run_sweep, spec_from_dict
from tests.support.rest import SMALL_SCENARIO, ClientFactory
from tests.support.server import serve_in_thread
from tests.support.service import Served, cli

TINY = SMALL_SCENARIO  # a plan in a fraction of a second
# 2 cells x 2 seeds
SPEC: dict[str, Any] = {
    "preset": "letter",
    "scenario": TINY,
    "grid": {"num_uavs": [2, 3]},
    "schemes": ["qap"],
    "seeds": 2,
    "oracle": False,
}
# 12 plans of about 0.1 s each: long enough to stop in the middle
LONGER: dict[str, Any] = {
    **SPEC,
    "scenario": {**TINY, "learning": {**TINY["learning"], "episodes": 1000}},
    "seeds": 6,
}


@dataclass
class Service:
    url: str
    app: Any
    clients: list[httpx.Client] = field(default_factory=list)

    def client(self, role: str) -> httpx.Client:
        """A client on ``/v1`` with a new key of ``role`` (closed with the service)."""
        key = self.app.state.keys.create_key(role=role)[1]
        c = httpx.Client(base_url=self.url, headers={"Authorization": f"Bearer {key}"}, timeout=60)
        self.clients.append(c)
        return c


@pytest.fixture
def serve(tmp_path: Path) -> Callable[..., Any]:
    """``with serve(**settings) as service``: the app under uvicorn on a free loopback port
    (server-sent events stream for real), its store and data directory in ``tmp_path``."""

    @contextmanager
    def start(**overrides: Any) -> Iterator[Service]:
        settings = Settings(
            **{
                "database_url": f"sqlite:///{tmp_path / 'store.db'}",
                "data_dir": tmp_path / "data",
                **overrides,
            }
        )
        app = create_app(settings)
        with serve_in_thread(app) as base:
            service = Service(f"{base}/v1", app)
            try:
                yield service
            finally:
                for c in service.clients:
                    c.close()

    return start


def events_until(
    client: httpx.Client, sweep_id: str, until: Callable[[dict[str, Any]], bool], after: int = 0
) -> list[dict[str, Any]]:
    """The sweep's events after event ``after`` (retained ones replayed) until one for which
    ``until`` holds."""
    seen: list[dict[str, Any]] = []
    params: dict[str, Any] = {"sweep_id": sweep_id, "timeout_s": 120, "after": after}
    with client.stream("GET", "/events", params=params, timeout=130) as r:
        assert r.status_code == 200
        for line in r.iter_lines():
            if line.startswith("data: "):
                event = json.loads(line.removeprefix("data: "))
                seen.append(event)
                if until(event):
                    return seen
    raise AssertionError(f"the stream ended before the awaited event: {seen}")


def finished(event: dict[str, Any]) -> bool:
    return bool(event["kind"] == "sweep.finished")


def all_rows(client: httpx.Client, sweep_id: str, page: int = 1000) -> pd.DataFrame:
    rows: list[dict[str, Any]] = []
    while True:
        r = client.get(f"/sweeps/{sweep_id}/rows", params={"offset": len(rows), "limit": page})
        assert r.status_code == 200, r.text
        body = r.json()
        rows.extend(body["rows"])
        if len(rows) >= body["total"] or not body["rows"]:
            return pd.DataFrame(rows)


def _numeric_columns(df: pd.DataFrame) -> list[str]:
    return [
        c
        for c in df.columns
        if c not in TIMING_COLUMNS
        and pd.api.types.is_numeric_dtype(df[c])
        and not pd.api.types.is_bool_dtype(df[c])
    ]


def _as_list(series: pd.Series) -> list[Any]:
    return [None if isinstance(v, float) and v != v else v for v in series.tolist()]


@pytest.fixture(scope="module")
def reference() -> pd.DataFrame:
    """The same SPEC through gcqap_mission.sweep directly, in this process."""
    return run_sweep(spec_from_dict(SPEC)).rows.sort_values("hash").reset_index(drop=True)


def _declared(doc: dict[str, Any], responses: list[httpx.Response]) -> None:
    """Every answer's status and content type are in the OpenAPI document."""
    ops = [
        (method.upper(), re.compile("^" + re.sub(r"\{[^}]+\}", "[^/]+", path) + "$"), op)
        for path, methods in doc["paths"].items()
        for method, op in methods.items()
    ]
    for r in responses:
        path = r.request.url.path
        matches = [op for m, pat, op in ops if m == r.request.method and pat.match(path)]
        assert matches, (r.request.method, path)
        declared = matches[0]["responses"]
        assert str(r.status_code) in declared, (r.request.method, path, r.status_code)
        content = declared[str(r.status_code)].get("content")
        if content:
            media = r.headers.get("content-type", "").split(";")[0]
            assert media in content, (r.request.method, path, r.status_code, media)


@pytest.mark.integration
def test_a_sweep_runs_on_the_services_workers_and_gives_the_engines_rows(
    serve: Callable[..., Any], reference: pd.DataFrame
) -> None:
    answers: list[httpx.Response] = []

    def record(response: httpx.Response) -> None:
        if not response.headers.get("content-type", "").startswith("text/event-stream"):
            response.read()
        answers.append(response)

    with serve() as service:
        planner, viewer = service.client("planner"), service.client("viewer")
        for c in (planner, viewer):
            c.event_hooks["response"].append(record)

        assert viewer.post("/sweeps", json=SPEC).status_code == 403
        r = planner.post("/sweeps", json=SPEC)
        assert r.status_code == 202, r.text
        sweep = r.json()
        sid = sweep["id"]
        assert r.headers["location"] == f"/v1/sweeps/{sid}"
        assert sweep["status"] in ("queued", "running")
        assert sweep["cells"]["total"] == 4 and sweep["spec"]["seeds"] == [0, 1]

        events = events_until(viewer, sid, finished)
        kinds = [e["kind"] for e in events]
        assert kinds[:2] == ["sweep.queued", "sweep.running"] and kinds[-1] == "sweep.finished"
        assert all(e["sweep_id"] == sid for e in events)
        progress = [e["data"] for e in events if e["kind"] == "sweep.progress"]
        assert progress and progress[-1]["done"] == progress[-1]["total"] == 4
        assert progress[-1]["failed"] == 0 and progress[-1]["time_left_s"] == 0
        assert all(p["cells_per_s"] > 0 for p in progress)
        assert [p["done"] for p in progress] == sorted(p["done"] for p in progress)
        end = events[-1]["data"]
        assert end["status"] == "done" and end["done"] == 4 and end["ran"] == 4
        other = viewer.get("/events", params={"sweep_id": sid, "kind": "plan", "timeout_s": 0.3})
        assert "data:" not in other.text  # filtered like plan events

        got = viewer.get(f"/sweeps/{sid}").json()
        assert got["status"] == "done" and got["cells"] == {"total": 4, "done": 4, "failed": 0}
        assert got["finished"] is not None and got["progress"] is None
        assert [s["id"] for s in viewer.get("/sweeps", params={"status": "done"}).json()] == [sid]

        # the rows, two pages, are the engine's bit for bit (timings aside)
        first = viewer.get(f"/sweeps/{sid}/rows", params={"limit": 3}).json()
        assert first["total"] == 4 and len(first["rows"]) == 3
        rows = all_rows(viewer, sid, page=3).sort_values("hash").reset_index(drop=True)
        assert rows["hash"].tolist() == reference["hash"].tolist()
        numeric = _numeric_columns(reference)
        assert {"outage_priority", "outage_network", "condensation_cost", "num_uavs"} <= set(
            numeric
        )
        for column in numeric:
            assert _as_list(rows[column]) == _as_list(reference[column]), column
        for column in ("scheme", "seed", "preset", "params", "code_version"):
            assert rows[column].tolist() == reference[column].tolist(), column

        # the summary: mean and 95 % CI per cell, as JSON, CSV and Markdown
        summary = viewer.get(f"/sweeps/{sid}/summary").json()
        assert summary["keys"] == ["num_uavs"] and summary["confidence"] == 0.95
        expected = aggregate(reference, keys=["num_uavs"]).sort_values("num_uavs")
        cells = sorted(summary["cells"], key=lambda c: c["num_uavs"])
        assert [c["seeds"] for c in cells] == [2, 2]
        for line, (_, want) in zip(cells, expected.iterrows(), strict=True):
            for f in ("outage_priority", "outage_network"):
                assert line[f"{f}_mean"] == want[f"{f}_mean"]
                for bound in ("low", "high"):
                    assert line[f"{f}_{bound}"] == want[f"{f}_{bound}"]
        csv = viewer.get(f"/sweeps/{sid}/summary", params={"format": "csv"})
        assert csv.headers["content-type"].startswith("text/csv")
        assert len(pd.read_csv(io.StringIO(csv.text))) == 2
        md = viewer.get(f"/sweeps/{sid}/summary", params={"format": "markdown"})
        assert md.headers["content-type"].startswith("text/markdown")
        assert (
            "| preset | scheme | num_uavs | seeds | failed |" in md.text
            and "confidence interval" in md.text
        )

        parquet = viewer.get(f"/sweeps/{sid}/results.parquet")
        assert parquet.headers["content-type"] == "application/vnd.apache.parquet"
        table = pd.read_parquet(io.BytesIO(parquet.content))
        assert sorted(table["hash"]) == reference["hash"].tolist()

        # a finished sweep can be neither cancelled nor resumed; a viewer can do neither
        assert viewer.post(f"/sweeps/{sid}/cancel").status_code == 403
        assert planner.post(f"/sweeps/{sid}/cancel").status_code == 409
        assert planner.post(f"/sweeps/{sid}/resume").status_code == 409
        for path in ("", "/rows", "/summary", "/results.parquet"):
            assert viewer.get(f"/sweeps/nope{path}").status_code == 404
        metrics = viewer.get("../metrics").text
        assert 'gcqap_sweeps{status="done"} 1.0' in metrics
        assert 'gcqap_sweep_cells_total{outcome="ok"} 4.0' in metrics
        doc = service.app.openapi()
    _declared(doc, answers)
    assert {200, 202, 403, 404, 409} <= {r.status_code for r in answers}


BAD_SPECS = [
    (
        {**SPEC, "grid": {"radio.mu_prr": [15, 40]}},
        "grid.radio.mu_prr",
        "did you mean 'radio.mu_pr'",
    ),
    ({**SPEC, "grid": {}}, "grid", "empty"),
    ({k: v for k, v in SPEC.items() if k != "grid"}, "grid", "missing"),
    ({**SPEC, "gird": {"num_uavs": [2]}}, "gird", "unknown field (did you mean 'grid'?)"),
    (
        {k: v for k, v in SPEC.items() if k != "grid"} | {"gird": {"num_uavs": [2]}},
        "gird",
        "did you mean 'grid'",
    ),
    ({**SPEC, "seeds": "many"}, "seeds", "count of seeds"),
    ({**SPEC, "seeds": 0}, "seeds", ">= 1"),
    ({**SPEC, "seeds": 10**16}, "seeds", "exceed the limit"),
    ({**SPEC, "schemes": ["qapp"]}, "schemes.0", "qap"),
    ({**SPEC, "schemes": ["qap", {}]}, "schemes.1", "qap"),
    ({**SPEC, "oracle": "yes"}, "oracle", "boolean"),
    ({**SPEC, "preset": "nope"}, "preset", "letter"),
    ({**SPEC, "grid": {"num_uavs": ["two"]}}, "grid.num_uavs", "two"),
    ({**SPEC, "grid": {"num_uavs": [2, 2]}}, "grid.num_uavs", "twice"),
    (
        {**SPEC, "scenario": {"learning": {"episodez": 3}}},
        "scenario.learning.episodez",
        "unknown field (did you mean 'episodes'?)",
    ),
    # 400 x 400 points: over 100,000 cells, asked without confirm=true
    (
        {**SPEC, "grid": {"radio.mu_pr": list(range(1, 401)), "users.count": list(range(1, 401))}},
        "grid",
        "confirm=true",
    ),
    # over the service's limit of episodes in one plan: the grid field that asks for it
    ({**SPEC, "grid": {"learning.episodes": [5, 50_000]}}, "grid.learning.episodes", "at most"),
    (
        {**SPEC, "scenario": {"learning": {"episodes": 50_000}}},
        "scenario.learning.episodes",
        "at most",
    ),
]


async def test_bad_specs_are_refused_naming_the_field(
    make_client: ClientFactory, tmp_path: Path
) -> None:
    async with make_client(role="planner", data_dir=tmp_path / "data") as client:
        for body, where, words in BAD_SPECS:
            r = await client.post("/sweeps", json=body)
            assert r.status_code == 422, (body, r.text)
            err = r.json()
            assert err["field"] == where, (where, err)
            assert words in err["message"], (words, err)
        # over 10^7 cells: refused even when confirmed
        huge = {
            **SPEC,
            "grid": {"radio.mu_pr": list(range(1, 3201)), "users.count": list(range(1, 3201))},
        }
        r = await client.post("/sweeps", json=huge, params={"confirm": "true"})
        assert r.status_code == 422 and r.json()["field"] == "grid"
        assert "exceed the limit" in r.json()["message"]
        r = await client.post("/sweeps", json=[SPEC])
        assert r.status_code == 422 and r.json()["field"] == "body"
        assert (await client.get("/sweeps")).json() == []  # nothing was stored
        many = await client.post("/sweeps", json={**SPEC, "seeds": 200_000})
        assert many.status_code == 422
        _declared(client.app.openapi(), [r, many])
    assert not (tmp_path / "data").exists()


async def test_a_sweep_left_running_by_a_killed_service_is_interrupted(
    make_client: ClientFactory, db_url: str, tmp_path: Path
) -> None:
    """A service killed outright leaves its sweep ``running``; the next start marks it."""
    db = Database(db_url)
    try:
        sweeps = SweepStore(db)
        made = sweeps.create(
            spec=spec_from_dict(SPEC).model_dump(mode="json"),
            cells_total=4,
            backend="local pool of 1",
            submitted_by="gone",
        )
        assert sweeps.update(made.id, status="running", started=True, cells_done=1)
    finally:
        db.close()
    async with make_client(role="planner", data_dir=tmp_path / "data") as client:
        got = (await client.get(f"/sweeps/{made.id}")).json()
        assert got["status"] == "interrupted" and "stopped" in got["error"]
        assert got["cells"] == {"total": 4, "done": 1, "failed": 0}
        assert (await client.post(f"/sweeps/{made.id}/cancel")).status_code == 409
        assert (await client.get(f"/sweeps/{made.id}/rows")).json()["total"] == 0
        r = await client.get(f"/sweeps/{made.id}/results.parquet")
        assert r.status_code == 409 and "no stored row" in r.json()["message"]
        _declared(client.app.openapi(), [r])


@pytest.mark.integration
def test_a_sweep_whose_results_cannot_be_written_fails_with_the_reason(
    serve: Callable[..., Any], tmp_path: Path
) -> None:
    (tmp_path / "taken").write_text("a file where the data directory should be")
    with serve(data_dir=tmp_path / "taken") as service:
        planner = service.client("planner")
        sid = planner.post("/sweeps", json=SPEC).json()["id"]
        end = events_until(planner, sid, finished)[-1]["data"]
        assert end["status"] == "failed" and "cannot be written" in end["error"]
        got = planner.get(f"/sweeps/{sid}").json()
        assert got["status"] == "failed" and "Not a directory" in got["error"]
        assert str(tmp_path) not in got["error"]  # no path of the service's disk
        assert got["cells"] == {"total": 4, "done": 0, "failed": 0}
        r = planner.post(f"/sweeps/{sid}/resume")  # a failed sweep can be resumed
        assert r.status_code == 202 and r.json()["error"] is None


@pytest.mark.integration
# Python 3.11's process pool can crash its manager thread when workers are killed while it
# holds a cancelled future (InvalidStateError in terminate_broken, fixed in 3.12); the service's
# kill_workers takes such items off its queue first, yet under load a cancel can still land in
# between. The crash is that thread's alone: what this test asserts (every cell stored once,
# the resumes) holds either way, so the thread's exception does not fail it.
@pytest.mark.filterwarnings("ignore::pytest.PytestUnhandledThreadExceptionWarning")
def test_cancel_restart_and_resume_run_every_cell_once(serve: Callable[..., Any]) -> None:
    """Cancelled mid-sweep, resumed, the service stopped mid-sweep, started again, resumed:
    every cell is stored once, each run ran only cells not stored before."""
    with serve() as service:
        planner = service.client("planner")
        sid = planner.post("/sweeps", json=LONGER).json()["id"]
        events_until(planner, sid, lambda e: e["kind"] == "sweep.progress")
        r = planner.post(f"/sweeps/{sid}/cancel")
        assert r.status_code == 200 and r.json()["status"] in ("running", "cancelled")
        events = events_until(planner, sid, finished)
        cancelled = events[-1]["data"]
        assert cancelled["status"] == "cancelled"
        got = planner.get(f"/sweeps/{sid}").json()
        assert got["status"] == "cancelled" and 1 <= got["cells"]["done"] < 12
        assert got["cells"]["done"] == cancelled["done"] == cancelled["ran"]
        assert all_rows(planner, sid)["hash"].nunique() == cancelled["done"]
        assert planner.post(f"/sweeps/{sid}/cancel").status_code == 409

        assert planner.post(f"/sweeps/{sid}/resume").status_code == 202
        events_until(planner, sid, lambda e: e["kind"] == "sweep.progress", after=events[-1]["id"])
        # the service stops while the resumed sweep runs, with no grace for the plans in
        # flight (as after SIGTERM's): the pool's workers are ended, the finished rows kept
        service.app.state.sweeps.shutdown(grace_s=0)
    with serve() as service:
        planner = service.client("planner")
        got = planner.get(f"/sweeps/{sid}").json()
        assert got["status"] == "interrupted" and "stopped" in got["error"]
        done = got["cells"]["done"]
        assert cancelled["done"] < done < 12
        before = all_rows(planner, sid)
        assert len(before) == done and before["hash"].is_unique
        r = planner.post(f"/sweeps/{sid}/resume")
        assert r.status_code == 202 and r.json()["status"] in ("queued", "running")
        end = events_until(planner, sid, finished)[-1]["data"]
        assert end["status"] == "done" and end["ran"] == 12 - done
        rows = all_rows(planner, sid)
        assert len(rows) == 12 and rows["hash"].is_unique  # none lost, none run twice
        assert rows["run_id"].nunique() == 3
        kept = rows.set_index("hash").loc[before["hash"], "run_id"]
        assert kept.tolist() == before["run_id"].tolist()  # stored rows were not run again
        assert planner.get(f"/sweeps/{sid}").json()["cells"] == {
            "total": 12,
            "done": 12,
            "failed": 0,
        }


@pytest.mark.integration
@pytest.mark.slow
def test_serve_stops_on_sigterm_mid_sweep_and_ends_its_workers(tmp_path: Path) -> None:
    """``gcqap-mission serve`` with a sweep running: SIGTERM stops it within seconds, the plans
    still in flight are given up with the pool's worker processes, the finished rows stay."""
    psutil = pytest.importorskip("psutil")
    db_url = f"sqlite:///{tmp_path / 'served.db'}"
    key = cli("keys", "create", "--role", "planner", "--database", db_url).stdout.strip()
    headers = {"Authorization": f"Bearer {key}"}
    slow = {**LONGER, "preset": "letter", "scenario": {}, "oracle": True}  # ~1 s a plan
    with Served(db_url, GCQAP_DATA_DIR=str(tmp_path / "data")) as served:
        with httpx.Client(base_url=served.url, headers=headers, timeout=60) as client:
            sid = client.post("/sweeps", json=slow).json()["id"]
            events_until(client, sid, lambda e: e["kind"] == "sweep.progress")
        workers = psutil.Process(served.proc.pid).children(recursive=True)
        assert workers
        code, seconds, err = served.stop(signal.SIGTERM)
    assert code in (0, -signal.SIGTERM), err
    assert seconds < 8.0, f"serve took {seconds:.1f} s to stop"
    assert "Traceback" not in err
    _gone, alive = psutil.wait_procs(workers, timeout=10)  # the pool's resource tracker too
    assert not alive
    db = Database(db_url)
    try:
        got = SweepStore(db).get(sid)
    finally:
        db.close()
    assert got.status == "interrupted" and 1 <= got.cells_done < 12
    stored = read_rows(tmp_path / "data" / "sweeps" / f"{sid}.parquet")
    assert len(stored) == got.cells_done and stored["hash"].is_unique


@pytest.mark.integration
def test_a_sweep_runs_on_a_dask_cluster(serve: Callable[..., Any], reference: pd.DataFrame) -> None:
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(
        n_workers=1,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=None,
        scheduler_port=0,
        scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
    ) as cluster:
        address = cluster.scheduler_address
        assert address.startswith("tcp://127.0.0.1:")
        with serve(sweep_scheduler=address) as service:
            planner = service.client("planner")
            sweep = planner.post("/sweeps", json=SPEC).json()
            assert sweep["backend"] == f"dask {address}"
            end = events_until(planner, sweep["id"], finished)[-1]["data"]
            assert end["status"] == "done", end
            rows = all_rows(planner, sweep["id"]).sort_values("hash").reset_index(drop=True)
    assert rows["hash"].tolist() == reference["hash"].tolist()
    for column in _numeric_columns(reference):
        assert _as_list(rows[column]) == _as_list(reference[column]), column
