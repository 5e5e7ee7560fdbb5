"""Requests one console tab makes during a flight: ``python -m tests.api.console_requests``.

It starts what the browser tests start (``gcqap-mission serve`` on a free port, simulated
vehicles on free loopback ports, Debian's Chromium through Playwright), plans a small scenario,
signs an operator's tab in on that plan, uploads and starts the flight through the API, and
counts every request the tab makes from the start of the flight to its end: requests per
minute, per route, and how many the service refused as busy (429).
"""

from __future__ import annotations

import argparse
import re
import sys
import time
from collections import Counter

from tests.support.console import (
    FAST_SCENARIO,
    browser,
    plan_now,
    register,
    service,
    sign_in,
    vehicles,
    why_no_browser,
)

SPEEDUP = 20.0
ID = re.compile(r"/[0-9a-f]{8,}(?=/|$)")


def route(url: str) -> str:
    """``GET /v1/flights/<id>`` for every flight: the path, ids folded, no query."""
    path = url.split("?", 1)[0].split("/v1", 1)[-1]
    return "/v1" + ID.sub("/{id}", path)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--uavs", type=int, default=3)
    parser.add_argument("--episodes", type=int, default=5)
    args = parser.parse_args(argv)
    reason = why_no_browser()
    if reason is not None:
        print(f"error: {reason}", file=sys.stderr)
        return 2
    from playwright.sync_api import expect

    scenario = {
        **FAST_SCENARIO,
        "num_uavs": args.uavs,
        "learning": {**FAST_SCENARIO["learning"], "episodes": args.episodes},
    }
    with service() as svc, browser() as b:
        job = plan_now(svc, scenario=scenario)
        page = sign_in(b, svc, "operator")
        seen: list[tuple[float, str, int]] = []  # (time, route, status) of every answer
        page.on("response", lambda r: seen.append((time.monotonic(), route(r.url), r.status)))
        page.locator(f'#plans-table tr[data-plan="{job["id"]}"] button').click()
        expect(page.locator("#map polyline.track")).to_have_count(args.uavs)
        with vehicles(args.uavs, speedup=SPEEDUP) as urls:
            fleet = register(svc, urls)
            assignments = [{"uav": i, "vehicle_id": v["id"]} for i, v in enumerate(fleet)]
            with svc.client("operator") as c:
                for v in fleet:
                    while c.get(f"/vehicles/{v['id']}").json()["link"] != "up":
                        page.wait_for_timeout(200)
                up = c.post(f"/plans/{job['id']}/uploads", json={"assignments": assignments})
                up.raise_for_status()
                while c.get(f"/uploads/{up.json()['id']}").json()["status"] == "running":
                    page.wait_for_timeout(200)
                started = time.monotonic()
                flight = c.post("/flights", json={"plan_id": job["id"], "assignments": assignments})
                flight.raise_for_status()
                fid = flight.json()["id"]
                expect(page.locator(f'#flight-body [data-flight="{fid}"]')).to_have_attribute(
                    "data-status", "done", timeout=180_000
                )
                ended = time.monotonic()
    during = [(r, s) for t, r, s in seen if started <= t <= ended]
    minutes = (ended - started) / 60.0
    print(f"flight of {args.uavs} vehicles at speedup {SPEEDUP:g}: {ended - started:.1f} s")
    print(
        f"requests from one tab: {len(during)} ({len(during) / minutes:.0f} per minute), "
        f"{sum(s == 429 for _r, s in during)} answered 429"
    )
    for r, n in Counter(r for r, _s in during).most_common():
        print(f"  {n / minutes:6.0f} per minute  {r}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
