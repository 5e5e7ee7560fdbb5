"""Benchmark: ``GET /v1/health`` latency while 4 plans run (``python -m api.bench_health``).

Starts ``gcqap-mission serve`` (4 plan workers, a temporary SQLite store) on a free port,
measures ``/v1/health`` idle, submits 4 long plans (the default preset, 10,000 episodes x 12 restarts, 200
users), then measures ``/v1/health`` one request after another for as long as all 4 run, and
prints p50 / p95 / p99 / max of both. Target: p99 under 50 ms while the plans run. The plans are
cancelled at the end and the service stopped.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import httpx

from api.demo.processes import service

LONG_PLAN = {
    "scenario": {"users": {"count": 200}, "learning": {"episodes": 10_000}},
    "seed": 0,
    "oracle": False,
}


def _quantiles(samples_s: list[float]) -> dict[str, float]:
    ms = sorted(x * 1000 for x in samples_s)
    q = statistics.quantiles(ms, n=100, method="inclusive")
    return {"n": len(ms), "p50": q[49], "p95": q[94], "p99": q[98], "max": ms[-1]}


def _measure(http: httpx.Client, *, seconds: float, while_running: list[str] | None) -> list[float]:
    out: list[float] = []
    end = time.monotonic() + seconds
    last_check = 0.0
    while time.monotonic() < end:
        t0 = time.perf_counter()
        r = http.get("/health")
        out.append(time.perf_counter() - t0)
        assert r.status_code == 200
        if while_running is not None and time.monotonic() - last_check > 0.5:
            last_check = time.monotonic()
            states = [http.get(f"/plans/{p}").json()["status"] for p in while_running]
            if any(s != "running" for s in states):
                break
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=15.0, help="measuring window at most")
    args = ap.parse_args(argv)
    env = {"GCQAP_PLAN_WORKERS": "4", "GCQAP_MAX_QUEUED_JOBS": "8"}
    with (
        tempfile.TemporaryDirectory(prefix="gcqap-bench-") as tmp,
        service(Path(tmp), role="planner", env=env) as svc,
        httpx.Client(
            base_url=svc.base_url, timeout=30, headers={"Authorization": f"Bearer {svc.key}"}
        ) as http,
    ):
        idle = _quantiles(_measure(http, seconds=3.0, while_running=None))
        ids = [http.post("/plans", json={**LONG_PLAN, "seed": i}).json()["id"] for i in range(4)]
        deadline = time.monotonic() + 60
        while any(http.get(f"/plans/{p}").json()["status"] != "running" for p in ids):
            if time.monotonic() > deadline:
                print("the plans did not all start", file=sys.stderr)  # noqa: T201
                return 1
            time.sleep(0.05)
        t0 = time.monotonic()
        busy_samples = _measure(http, seconds=args.seconds, while_running=ids)
        window = time.monotonic() - t0
        done = [http.get(f"/plans/{p}").json()["progress"] for p in ids]
        for p in ids:
            http.post(f"/plans/{p}/cancel")
    busy = _quantiles(busy_samples)
    print("GET /v1/health latency [ms]        n      p50     p95     p99     max")  # noqa: T201
    for name, q in (("idle", idle), ("while 4 plans run", busy)):
        print(  # noqa: T201
            f"  {name:<28} {q['n']:6d}  {q['p50']:6.2f}  {q['p95']:6.2f}  {q['p99']:6.2f}  "
            f"{q['max']:6.2f}"
        )
    episodes = ", ".join(f"{d['episodes_done']}/{d['episodes']}" for d in done)
    print(f"  window {window:.1f} s with all 4 plans running (episodes done: {episodes})")  # noqa: T201
    verdict = "holds" if busy["p99"] < 50.0 else "MISSED"
    print(f"  target p99 < 50 ms while 4 plans run: {verdict}")  # noqa: T201
    return 0 if busy["p99"] < 50.0 else 1


if __name__ == "__main__":
    sys.exit(main())
