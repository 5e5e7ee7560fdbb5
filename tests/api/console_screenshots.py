"""Screenshots of the operator's console for the README: ``python -m tests.api.console_screenshots``.

It starts what the browser tests start (``gcqap-mission serve`` on a free port, simulated
vehicles, Debian's Chromium through Playwright), plans the default preset over a real place (an
irregular area with two no-fly zones, :data:`tests.support.console.PLACE`), and writes
``docs/console/plan.png`` (the plan view at 1280x800, replayed to a slot), ``flight.png`` (a flight
under way, the vehicles over their planned tracks) and ``tablet.png`` (the same on a tablet).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from tests.support.console import (
    PLACE,
    browser,
    register,
    service,
    sign_in,
    vehicles,
    why_no_browser,
)

ROOT = Path(__file__).resolve().parents[2]
SPEEDUP = 40.0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "console")
    parser.add_argument("--seed", type=int, default=2)
    args = parser.parse_args(argv)
    reason = why_no_browser()
    if reason is not None:
        print(f"error: {reason}", file=sys.stderr)
        return 2
    from playwright.sync_api import expect

    args.out.mkdir(parents=True, exist_ok=True)
    with service() as svc, browser() as b:
        body = {
            "preset": "operational",
            "scheme": "qap",
            "seed": args.seed,
            "oracle": True,
            "scenario": PLACE,
        }
        with svc.client("planner") as c:
            r = c.post("/plans", params={"wait": "true"}, json=body, timeout=300)
            r.raise_for_status()
            job = r.json()
        page = sign_in(b, svc, "operator")
        page.locator(f'#plans-table tr[data-plan="{job["id"]}"] button').click()
        expect(page.locator("#map path.track")).to_have_count(job["summary"]["num_uavs"])
        slider = page.get_by_label("Slot", exact=True)
        slider.fill("12")
        expect(page.locator("#slot-out")).to_contain_text("Slot 12 of")
        page.screenshot(path=args.out / "plan.png", full_page=True)
        with vehicles(job["summary"]["num_uavs"], speedup=SPEEDUP) as urls:
            fleet = register(svc, urls)
            for v in fleet:
                expect(
                    page.locator(f'#vehicles-table tr[data-vehicle="{v["id"]}"]')
                ).to_contain_text("up", timeout=30_000)
            page.get_by_role("button", name="Upload…").click()
            page.get_by_role("dialog").get_by_role("button", name="Upload").click()
            result = page.locator("#assign-result")
            expect(result).to_contain_text("done, accepted", timeout=60_000)
            page.get_by_role("button", name="Start flight…").click()
            page.get_by_role("dialog").get_by_role("button", name="Arm and start").click()
            expect(result).to_contain_text("flying", timeout=30_000)
            # a few slots into the flight: each vehicle has left its launch point
            page.wait_for_function(
                """(n) => {
                    const rows = [...document.querySelectorAll('#flight-body tbody tr')];
                    return rows.length === n && rows.every((tr) => parseInt(tr.children[2].textContent) >= 3);
                }""",
                arg=len(fleet),
                timeout=180_000,
            )
            expect(page.locator("#slot-out")).not_to_contain_text(
                "Slot 12 of"
            )  # follows the flight
            page.screenshot(path=args.out / "flight.png", full_page=True)
            tablet = sign_in(b, svc, "operator", width=820, height=1180)
            tablet.locator(f'#plans-table tr[data-plan="{job["id"]}"] button').click()
            expect(tablet.locator("#map .vehicle-marker")).to_have_count(len(fleet), timeout=30_000)
            expect(tablet.locator("#slot-out")).not_to_contain_text("Slot 0 of", timeout=30_000)
            tablet.screenshot(path=args.out / "tablet.png")
            with svc.client("operator") as c:
                (flight,) = c.get("/flights").json()
                c.post(f"/flights/{flight['id']}/commands", json={"command": "land"})
    for name in ("plan.png", "flight.png", "tablet.png"):
        print(args.out / name)
    return 0


if __name__ == "__main__":
    sys.exit(main())
