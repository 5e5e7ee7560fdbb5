"""Uploads through the REST API to simulated vehicles (a subprocess) over 127.0.0.1, and the
demo command end to end."""

from __future__ import annotations

import io
import os
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest
from conftest import ClientFactory, small_body
from rich.console import Console

from api.demo import free_udp_base_port, sim_vehicles

pytestmark = pytest.mark.integration


@pytest.fixture(scope="module")
def vehicle_urls() -> Iterator[list[str]]:
    base = free_udp_base_port(3)
    with sim_vehicles(3, base_port=base, speedup=20.0, out=Console(file=io.StringIO())) as urls:
        yield urls


def _dead_url() -> str:
    """A loopback UDP port where nothing listens (bound, then closed)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return f"udpout:127.0.0.1:{s.getsockname()[1]}"


async def _plan(client: httpx.AsyncClient) -> dict:
    r = await client.post("/plans", params={"wait": "true"}, json=small_body())
    assert r.status_code == 200, r.text
    return r.json()


async def test_upload_to_every_vehicle(make_client: ClientFactory, vehicle_urls: list[str]) -> None:
    async with make_client() as client:
        job = await _plan(client)
        missions = (await client.get(f"/plans/{job['id']}/missions")).json()["uavs"]
        body = {
            "vehicles": [
                {"uav": i, "url": url, "system_id": i + 1} for i, url in enumerate(vehicle_urls)
            ]
        }
        r = await client.post(f"/plans/{job['id']}/upload", json=body)
        assert r.status_code == 200, r.text
        out = r.json()
        assert out["accepted"] is True
        assert [v["uav"] for v in out["vehicles"]] == [0, 1, 2]
        for v, m in zip(out["vehicles"], missions, strict=True):
            assert v["accepted"] and v["error"] is None and v["status"] == 200
            assert v["items"] == len(m["mission"])
            assert v["plan_id"] != 0
            assert [r["mission_type"] for r in v["results"]] == ["mission", "fence", "rally"]
            assert [r["items"] for r in v["results"]] == [
                len(m["mission"]), len(m["fence"]), len(m["rally"])
            ]  # fmt: skip
            assert all(r["accepted"] and r["plan_id"] != 0 for r in v["results"])
        # A second upload of the same plan: accepted again, and both stored.
        r = await client.post(f"/plans/{job['id']}/upload", json={**body, "fence": False,
                                                                  "rally": False})  # fmt: skip
        assert r.json()["accepted"] is True
        assert all(len(v["results"]) == 1 for v in r.json()["vehicles"])
        stored = (await client.get(f"/plans/{job['id']}/uploads")).json()
        assert len(stored) == 6 and all(s["accepted"] for s in stored)


async def test_upload_default_vehicles_from_settings(
    make_client: ClientFactory, vehicle_urls: list[str]
) -> None:
    async with make_client(vehicle_urls=vehicle_urls[:2]) as client:
        job = await _plan(client)
        r = await client.post(f"/plans/{job['id']}/upload", json={})
        assert r.status_code == 200
        out = r.json()
        assert out["accepted"] and [v["system_id"] for v in out["vehicles"]] == [1, 2]


async def test_vehicle_that_does_not_answer_is_a_per_vehicle_error(
    make_client: ClientFactory, vehicle_urls: list[str]
) -> None:
    async with make_client(upload_timeout_s=1.5) as client:
        job = await _plan(client)
        dead = _dead_url()
        body = {
            "vehicles": [
                {"uav": 0, "url": vehicle_urls[0], "system_id": 1},
                {"uav": 1, "url": dead, "system_id": 2},
            ]
        }
        t0 = time.monotonic()
        r = await client.post(f"/plans/{job['id']}/upload", json=body)
        assert time.monotonic() - t0 < 15.0
        assert r.status_code == 200, r.text
        out = r.json()
        assert out["accepted"] is False
        good, bad = out["vehicles"]
        assert good["accepted"] and good["plan_id"] != 0
        assert not bad["accepted"] and bad["plan_id"] == 0
        assert bad["status"] in (502, 504)
        assert bad["error"]["error"] in ("MissionTimeout", "LinkError")
        assert "Traceback" not in r.text
        stored = (await client.get(f"/plans/{job['id']}/uploads")).json()
        assert [s["accepted"] for s in stored] == [True, False]


def test_demo_end_to_end(tmp_path: Path) -> None:
    exe = Path(sys.executable).with_name("gcqap-mission")
    t0 = time.monotonic()
    proc = subprocess.run(
        [str(exe), "demo", "--flight", "2"],
        capture_output=True,
        text=True,
        timeout=90,
        cwd=tmp_path,
        env={**os.environ, "COLUMNS": "160"},
    )
    elapsed = time.monotonic() - t0
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    out = proc.stdout
    for header in ("1. REST service", "2. 3 simulated vehicles", "3. plan", "4. missions",
                   "5. upload to the vehicles", "6. flight", "7. shutdown"):  # fmt: skip
        assert header in out, header
    assert "accepted True" in out and "outage priority" in out and "oracle" in out
    assert out.count("armed, mission started") == 3
    assert "demo finished" in out and "simulator stopped (exit code 0)" in out
    assert "Traceback" not in proc.stderr
    assert elapsed < 60.0
    assert list(tmp_path.iterdir()) == []  # the demo's database was temporary
