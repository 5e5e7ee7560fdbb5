"""``gcqap-mission demo``: the operator's job end to end, through the REST API only.

It starts what it needs through the command line (``gcqap-mission keys create``, ``gcqap-mission
serve``, ``python -m sim_vehicle``), then talks to the service over HTTP with an API key:

1. the REST service with a new operator key and a temporary SQLite store;
2. N simulated vehicles at a high time acceleration, registered with ``POST /v1/vehicles``;
3. ``POST /v1/plans?wait=true``: the default preset with GC-QAP; its summary;
4. ``POST /v1/plans/{id}/uploads``: every vehicle's verified upload, followed on ``/v1/events``;
5. ``GET /v1/vehicles``: every vehicle holds the plan (``in_sync``);
6. ``POST /v1/flights``: readiness check, synchronised start (the start spread); the flight is
   followed on the events until every vehicle has flown its whole mission (or ``--flight``
   seconds passed), then ``rtl`` to all, until all have landed;
7. per vehicle: upload result, in_sync, start, reached items, schedule lag, position error; the
   outage the users saw at the flown positions beside the planned ones and the plan's prediction;
8. everything stopped (the service by SIGTERM, the simulator by SIGINT), exit 0.
"""

from __future__ import annotations

import json
import queue
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import httpx
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from api.demo.processes import DemoError, free_udp_base_port, service, sim_command, sim_vehicles

PLAN_TIMEOUT_S = 300.0
FLIGHT_TIMEOUT_S = 300.0


def _check(response: httpx.Response) -> Any:
    if response.is_error:
        raise DemoError(
            f"{response.request.method} {response.request.url.path}: "
            f"{response.status_code} {response.text}"
        )
    return response.json() if response.content else None


def _section(out: Console, title: str) -> None:
    out.print()
    out.rule(f"[bold]{title}")


def _fmt(x: float | None, digits: int = 4) -> str:
    return "-" if x is None else f"{x:.{digits}f}"


def _table(title: str, columns: tuple[str, ...], *, justify: str = "left") -> Table:
    """A table whose headers are plain text: units like "[s]" are not rich markup (unescaped,
    rich took "[s]" for a style and printed "planning time" without its unit)."""
    t = Table(title=title)
    for col in columns:
        t.add_column(escape(col), justify=justify)  # type: ignore[arg-type]
    return t


def slot_text(slot: int | None, slots: int) -> str:
    """A vehicle's place in its plan's ``slots`` slots (0 .. slots - 1) for the progress line:
    before its first waypoint it is in none yet, after the last one its slots are flown."""
    if slot is None:
        return "to its first waypoint"
    if slot >= slots:
        return f"all {slots} slots flown"
    return f"slot {slot + 1} of {slots}"


class EventFollower(threading.Thread):
    """Reads ``GET /v1/events`` (server-sent events) into a queue until told to stop."""

    def __init__(self, base_url: str, key: str, **params: Any) -> None:
        super().__init__(name="demo-events", daemon=True)
        self.url, self.key, self.params = f"{base_url}/events", key, params
        self.events: queue.Queue[dict[str, Any]] = queue.Queue()
        self.stopping = threading.Event()
        self.last_id = 0

    def run(self) -> None:
        while not self.stopping.is_set():
            headers = {"Authorization": f"Bearer {self.key}"}
            if self.last_id:
                headers["Last-Event-ID"] = str(self.last_id)  # resume where we were
            try:
                with httpx.stream(
                    "GET",
                    self.url,
                    params={**self.params, "timeout_s": 1.0},
                    headers=headers,
                    timeout=10.0,
                ) as r:
                    event: dict[str, Any] = {}
                    for line in r.iter_lines():
                        if line.startswith("id: "):
                            event["id"] = int(line[4:])
                        elif line.startswith("event: "):
                            event["event"] = line[7:]
                        elif line.startswith("data: "):
                            event["data"] = json.loads(line[6:])
                        elif not line and "data" in event:
                            self.last_id = event.get("id", self.last_id)
                            self.events.put(event)
                            event = {}
            except httpx.TransportError:
                time.sleep(0.2)

    def next(self, timeout_s: float) -> dict[str, Any] | None:
        try:
            return self.events.get(timeout=timeout_s)
        except queue.Empty:
            return None


def _summary_table(job: dict[str, Any]) -> Table:
    s = job["summary"]
    t = _table(
        f"plan {job['id'][:8]}: {s['scheme_label']}, preset {job['preset']}, seed {s['seed']}",
        ("quantity",),
    )
    t.add_column("value", justify="right")
    t.add_row(
        "UAVs / users (priority)", f"{s['num_uavs']} / {s['num_users']} ({s['num_priority_users']})"
    )
    t.add_row(
        "candidate points / waypoints / edges",
        f"{s['candidate_count']} / {s['waypoints']} / {s['graph_edges']}",
    )
    o = s["outage"]
    t.add_row(
        "predicted outage priority / non-priority / network",
        f"{_fmt(o['priority'])} / {_fmt(o['non_priority'])} / {_fmt(o['network'])}",
    )
    if s.get("oracle"):
        oo = s["oracle"]["outage"]
        t.add_row(
            "oracle (best static placement) outage",
            f"{_fmt(oo['priority'])} / {_fmt(oo['non_priority'])} / {_fmt(oo['network'])}",
        )
    t.add_row(
        escape("planning time [s]"),
        f"{sum(v for k, v in s['timings_s'].items() if k != 'total'):.2f}",
    )
    return t


def run_demo(
    *, seed: int = 0, vehicles: int = 3, speedup: float = 100.0, flight_s: float | None = None
) -> int:
    """The whole demo; returns the exit code."""
    out = Console(file=sys.stdout, highlight=False, width=None if sys.stdout.isatty() else 150)
    t_start = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="gcqap-demo-") as tmp:
        _section(out, "1. REST service")
        with service(Path(tmp)) as svc:
            out.print(
                f"$ gcqap-mission keys create --role operator --name demo  -> {svc.key[:12]}..."
            )
            out.print(f"$ gcqap-mission serve  -> {svc.base_url}")
            auth = {"Authorization": f"Bearer {svc.key}"}
            with httpx.Client(base_url=svc.base_url, headers=auth, timeout=PLAN_TIMEOUT_S) as http:
                health = _check(http.get("/health"))
                out.print(f"GET /v1/health -> {health['status']}, version {health['version']}")
                code = _run(
                    out,
                    http,
                    svc.base_url,
                    svc.key,
                    seed=seed,
                    count=vehicles,
                    speedup=speedup,
                    flight_s=flight_s,
                )
            _section(out, "8. shutdown")
        how = "SIGTERM" if svc.exit_code in (0, -15) else f"exit code {svc.exit_code}"
        out.print(f"service stopped ({how})")
    out.print(f"demo finished in {time.monotonic() - t_start:.1f} s")
    return code


def _run(
    out: Console,
    http: httpx.Client,
    base_url: str,
    key: str,
    *,
    seed: int,
    count: int,
    speedup: float,
    flight_s: float | None,
) -> int:
    _section(out, f"2. {count} simulated vehicles at {speedup:g}x")
    base_port = free_udp_base_port(count)
    out.print("$ python " + " ".join(sim_command(count, base_port=base_port, speedup=speedup)[1:]))
    with sim_vehicles(count, base_port=base_port, speedup=speedup) as (urls, sim):
        follower = EventFollower(
            base_url,
            key,
            kind=[
                "vehicle.link_up",
                "upload",
                "plan.done",
                "flight",
                "vehicle.item_reached",
                "vehicle.link_lost",
            ],
        )
        follower.start()
        try:
            code = _operate(out, http, follower, urls, seed=seed, flight_s=flight_s)
        finally:
            follower.stopping.set()
            follower.join(timeout=5.0)
        for line in sim.lines[:3]:
            out.print(f"  sim | {line}")
    out.print(f"simulator stopped (exit code {sim.proc.returncode})")
    return code


def _wait_for(follower: EventFollower, pred: Any, timeout_s: float, what: str) -> dict[str, Any]:
    deadline = time.monotonic() + timeout_s
    while True:
        e = follower.next(max(0.05, deadline - time.monotonic()))
        if e is not None and pred(e):
            return e
        if time.monotonic() > deadline:
            raise DemoError(f"timed out waiting for {what}")


def _operate(
    out: Console,
    http: httpx.Client,
    follower: EventFollower,
    urls: list[str],
    *,
    seed: int,
    flight_s: float | None,
) -> int:
    registered = []
    for i, url in enumerate(urls):
        v = _check(
            http.post("/vehicles", json={"name": f"sim-{i + 1}", "url": url, "system_id": i + 1})
        )
        registered.append(v)
    names = {v["id"]: v["name"] for v in registered}
    up: set[str] = set()
    while len(up) < len(registered):
        e = _wait_for(
            follower, lambda e: e["event"] == "vehicle.link_up", 20.0, "the vehicles' links"
        )
        up.add(e["data"]["vehicle_id"])
    out.print(
        f"POST /v1/vehicles: {', '.join(names.values())} registered; every link up "
        "(event vehicle.link_up)"
    )

    _section(out, f"3. plan: the default preset, GC-QAP, seed {seed}")
    out.print(f"POST /v1/plans?wait=true  scheme=qap seed={seed} oracle=true")
    job = _check(
        http.post(
            "/plans", params={"wait": "true"}, json={"scheme": "qap", "seed": seed, "oracle": True}
        )
    )
    out.print(_summary_table(job))
    missions = _check(http.get(f"/plans/{job['id']}/missions"))["uavs"]
    last_item = {m["uav"]: len(m["mission"]) - 1 for m in missions}  # the mission's RTL

    _section(out, "4. upload to the vehicles")
    assignments = [
        {"uav": m["uav"], "vehicle_id": v["id"]} for m, v in zip(missions, registered, strict=False)
    ]
    up_job = _check(
        http.post(
            f"/plans/{job['id']}/uploads",
            json={"assignments": assignments, "fence": True, "rally": True},
        )
    )
    _wait_for(
        follower,
        lambda e: e["event"] == "upload.done" and e["data"].get("upload_id") == up_job["id"],
        60.0,
        "the upload",
    )
    upload = _check(http.get(f"/uploads/{up_job['id']}"))
    t = _table(
        f"upload {upload['id'][:8]}: accepted {upload['accepted']} in {upload['duration_s']:.2f} s",
        ("vehicle", "UAV", "accepted", "plans", "retries", "time [s]"),
    )
    for u in upload["vehicles"]:
        t.add_row(
            names[u["vehicle_id"]],
            str(u["uav"]),
            "yes" if u["accepted"] else "NO",
            ", ".join(f"{r['mission_type']} {r['items']}" for r in u["results"]),
            str(sum(r["retries"] for r in u["results"])),
            f"{u['duration_s']:.3f}",
        )
    out.print(t)
    if not upload["accepted"]:
        out.print("[bold red]not every vehicle accepted its plans")
        return 1

    _section(out, "5. in sync")
    fleet = _check(http.get("/vehicles"))
    sync = {v["id"]: v for v in fleet}
    for v in fleet:
        out.print(
            f"{v['name']}: in_sync {v['in_sync']} ({v['in_sync_method']}), link {v['link']}, "
            f"{v['mode']}, armed {v['armed']}"
        )
    if not all(v["in_sync"] for v in fleet):
        return 1

    _section(out, "6. flight")
    r = http.post("/flights", json={"plan_id": job["id"], "assignments": assignments})
    if r.status_code == 409:
        out.print(f"[bold red]not ready: {r.json()['errors']}")
        return 1
    flight = _check(r)
    spread = flight["start"]["start_spread_s"]
    out.print(
        f"POST /v1/flights -> {flight['status']}: armed and started together, start spread "
        f"{spread * 1000:.2f} ms"
    )
    uav_of = {a["vehicle_id"]: a["uav"] for a in assignments}
    flying = False
    done_wp: set[str] = set()
    reached = dict.fromkeys(uav_of, 0)
    t_fly = time.monotonic()
    rtl_sent = False
    last_print = 0.0
    while True:
        event = follower.next(0.5)
        now = time.monotonic()
        if event is not None:
            d = event["data"]
            if event["event"] == "flight.flying" and d.get("flight_id") == flight["id"]:
                flying = True
            elif (
                flying
                and event["event"] == "vehicle.item_reached"
                and d.get("vehicle_id") in uav_of
            ):
                vid = d["vehicle_id"]
                reached[vid] += 1
                if d["data"]["seq"] >= last_item[uav_of[vid]]:
                    done_wp.add(vid)
            elif event["event"] == "vehicle.link_lost":
                out.print(f"[bold red]{names.get(d.get('vehicle_id'), '?')}: link lost")
            elif event["event"] == "flight.done" and d.get("flight_id") == flight["id"]:
                out.print("event flight.done: every vehicle has landed")
                break
        if now - last_print > 2.0:
            last_print = now
            live = _check(http.get(f"/flights/{flight['id']}"))
            out.print(
                "  "
                + "   ".join(
                    f"{names[v['vehicle_id']]}: {v['state']}, {slot_text(v['slot'], v['slots'])}, "
                    f"item {'-' if v['current_item'] is None else v['current_item']}/{v['items'] - 1}"
                    for v in live["vehicles"]
                )
            )
        timed_out = flight_s is not None and now - t_fly > flight_s
        if not rtl_sent and (done_wp == set(uav_of) or timed_out):
            res = _check(http.post(f"/flights/{flight['id']}/commands", json={"command": "rtl"}))
            out.print(
                "POST /v1/flights/{id}/commands rtl -> "
                + ", ".join(f"{names[x['vehicle_id']]} {x['result']}" for x in res)
            )
            rtl_sent = True
        if now - t_fly > FLIGHT_TIMEOUT_S:
            raise DemoError("the flight did not end")

    _section(out, "7. results")
    final = _check(http.get(f"/flights/{flight['id']}"))
    res = final["result"]
    per_uav = res["position_error_m"]["mean_per_uav"] if res.get("position_error_m") else {}
    t = _table(
        f"flight {final['id'][:8]}: {final['status']}, start spread {spread * 1000:.2f} ms",
        (
            "vehicle",
            "UAV",
            "upload",
            "in_sync",
            "start",
            "state",
            "reached",
            "max lag [s]",
            "mean lag [s]",
            "position error [m]",
        ),
        justify="right",
    )
    uploads = {u["vehicle_id"]: u for u in upload["vehicles"]}
    for v in final["vehicles"]:
        u = uploads[v["vehicle_id"]]
        t.add_row(
            names[v["vehicle_id"]],
            str(v["uav"]),
            "accepted" if u["accepted"] else "failed",
            f"{sync[v['vehicle_id']]['in_sync']}",
            final["start"]["mission_start"][v["vehicle_id"]],
            v["state"],
            str(len(v["reached"])),
            _fmt(v["max_lag_s"], 1),
            _fmt(v["mean_lag_s"], 1),
            _fmt(per_uav.get(str(v["uav"])), 1),
        )
    out.print(t)
    t = Table(
        title=f"outage the users saw, over {res['slots']} slots ({res.get('fading_draws')} "
        "fading draws each)"
    )
    for col in ("class", "at the flown positions", "at the planned positions", "plan's prediction"):
        t.add_column(col, justify="right")
    for cls in ("priority", "non_priority", "network"):
        t.add_row(
            cls,
            _fmt(res["flown"][cls] if res["flown"] else None),
            _fmt(res["planned"][cls] if res["planned"] else None),
            _fmt(res["predicted"][cls]),
        )
    out.print(t)
    return 0


__all__ = ["EventFollower", "run_demo"]
