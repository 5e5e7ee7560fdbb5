"""``gcqap-mission demo``: the main job end to end, over REST, on embedded defaults.

1. the API (this package) on a free loopback port, with a temporary SQLite plan store;
2. N simulated vehicles as a subprocess (``python -m sim_vehicle``) on free UDP ports;
3. ``POST /plans?wait=true``: the letter's scenario with GC-QAP, seed 0; its summary;
4. ``GET /plans/{id}/missions``: mission, fence and rally items per UAV (validated);
5. ``POST /plans/{id}/upload``: every vehicle's verified upload report;
6. MAVSDK (a client we did not write) arms each vehicle and starts its mission; a few seconds
   of accelerated flight with the mission progress;
7. everything stopped (the simulator by SIGINT), exit 0.
"""

from __future__ import annotations

import asyncio
import contextlib
import importlib.util
import os
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
from rich.console import Console
from rich.table import Table

from api.config import Settings
from api.main import create_app
from api.server import serve_in_thread
from api.store import PlanStore
from gcqap_mission.cli.plan import summary_table
from gcqap_mission.errors import LinkError, MissionTimeout
from gcqap_mission.mavlink.client import MissionClient
from gcqap_mission.planner import Plan

PLAN_TIMEOUT_S = 120.0
VEHICLE_START_TIMEOUT_S = 15.0


def free_udp_base_port(count: int, *, host: str = "127.0.0.1", tries: int = 50) -> int:
    """A port P such that P .. P + count - 1 are free for UDP on ``host`` right now."""
    for _ in range(tries):
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
            probe.bind((host, 0))
            base = probe.getsockname()[1]
        if base + count > 65535:
            continue
        socks: list[socket.socket] = []
        try:
            for i in range(count):
                s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                socks.append(s)
                s.bind((host, base + i))
            return base
        except OSError:
            continue
        finally:
            for s in socks:
                s.close()
    raise LinkError(f"no {count} consecutive free UDP ports on {host}")


def sim_command(
    count: int, *, base_port: int, speedup: float, max_speed_m_s: float = 15.0
) -> list[str]:
    """The command starting ``count`` simulated vehicles on ``base_port`` + i.

    ``python -m sim_vehicle --vehicles N --base-port P --speedup X --max-speed V``; the package is
    located, not imported (``api`` never imports ``sim_vehicle``). The vehicles' top speed is the
    plan's v_max, so they can keep the slot schedule the missions were converted for.
    """
    if importlib.util.find_spec("sim_vehicle") is None:
        raise LinkError("the sim_vehicle package is not installed")
    return [
        sys.executable, "-m", "sim_vehicle", "--vehicles", str(count), "--base-port",
        str(base_port), "--speedup", str(speedup), "--max-speed", str(max_speed_m_s),
    ]  # fmt: skip


@contextlib.contextmanager
def sim_vehicles(
    count: int, *, base_port: int, speedup: float, out: Console
) -> Iterator[list[str]]:
    """``python -m sim_vehicle`` as a subprocess; yields the vehicles' URLs; SIGINT at the end."""
    cmd = sim_command(count, base_port=base_port, speedup=speedup)
    out.print("$ " + " ".join(["python", *cmd[1:]]))
    proc = subprocess.Popen(
        cmd,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    lines: list[str] = []

    def pump() -> None:
        assert proc.stdout is not None
        for line in proc.stdout:
            lines.append(line.rstrip())

    reader = threading.Thread(target=pump, name="sim-output", daemon=True)
    reader.start()
    urls = [f"udpout:127.0.0.1:{base_port + i}" for i in range(count)]
    try:
        asyncio.run(_wait_heartbeats(urls, proc))
        for line in list(lines):
            out.print(f"  sim | {line}")
        yield urls
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=10.0)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        reader.join(timeout=5.0)
        if proc.stdout is not None:
            proc.stdout.close()
        out.print(f"simulator stopped (exit code {proc.returncode})")


async def _wait_heartbeats(urls: list[str], proc: subprocess.Popen[str]) -> None:
    deadline = time.monotonic() + VEHICLE_START_TIMEOUT_S
    for i, url in enumerate(urls):
        while True:
            if proc.poll() is not None:
                raise LinkError(f"the simulator exited with code {proc.returncode}")
            client = await MissionClient.connect(url, target_system=i + 1)
            try:
                async with client:
                    await client.wait_heartbeat(min(1.0, max(0.1, deadline - time.monotonic())))
                break
            except MissionTimeout:
                if time.monotonic() > deadline:
                    raise MissionTimeout(f"vehicle {i + 1} at {url} sent no HEARTBEAT") from None


def _check(response: httpx.Response) -> Any:
    if response.is_error:
        raise RuntimeError(
            f"{response.request.method} {response.request.url.path}: "
            f"{response.status_code} {response.text}"
        )
    return response.json()


def _section(out: Console, title: str) -> None:
    out.print()
    out.rule(f"[bold]{title}")


def _missions_table(missions: dict[str, Any]) -> Table:
    t = Table(
        title=f"missions of plan {missions['plan_id'][:8]} (validated: {missions['validated']})"
    )
    for col in ("UAV", "mission items", "waypoints", "fence", "rally", "speed [m/s]", "slot [s]"):
        t.add_column(col, justify="right")
    for m in missions["uavs"]:
        t.add_row(
            str(m["uav"]),
            str(len(m["mission"])),
            str(sum(1 for it in m["mission"] if it["command"] == 16)),
            str(len(m["fence"])),
            str(len(m["rally"])),
            f"{m['speed_m_s']:.2f}",
            f"{m['slot_s']:.0f}",
        )
    return t


def _upload_table(upload: dict[str, Any], names: dict[str, str]) -> Table:
    t = Table(title=f"upload {upload['id'][:8]} of plan {upload['plan_id'][:8]}: accepted "
                    f"{upload['accepted']} in {upload['duration_s']:.2f} s")  # fmt: skip
    for col in ("UAV", "vehicle", "accepted", "plans", "plan ids", "time [s]", "retries", "error"):
        t.add_column(col)
    for v in upload["vehicles"]:
        err = v.get("error")
        t.add_row(
            str(v["uav"]),
            names[v["vehicle_id"]],
            "yes" if v["accepted"] else "NO",
            ", ".join(f"{r['mission_type']} {r['items']}" for r in v["results"]),
            ", ".join(str(r["plan_id"]) for r in v["results"]),
            f"{v['duration_s']:.3f}",
            str(sum(r["retries"] for r in v["results"])),
            "" if not err else f"{err['error']}: {err['message']}",
        )
    return t


def fly(urls: list[str], *, totals: list[int], seconds: float, out: Console) -> None:
    """Arm and start every vehicle's mission with MAVSDK; print mission progress for a while.

    ``totals``: mission item count per vehicle (MAVSDK only knows totals of its own uploads).
    """
    from mavsdk import (
        ComponentType,
        Configuration,
        LogLevel,
        Mavsdk,
        log_subscribe,
        log_unsubscribe,
    )
    from mavsdk.plugins.action import Action
    from mavsdk.plugins.mission_raw import MissionRaw
    from mavsdk.plugins.telemetry import Telemetry

    log_subscribe(lambda level, *_: level < LogLevel.WARN)  # keep MAVSDK's warnings, drop chatter
    sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    try:
        for url in urls:
            result = sdk.add_any_connection(url.replace("udpout:", "udpout://"))
            if result.name != "SUCCESS":
                raise LinkError(f"MAVSDK could not open {url}: {result.name}")
        want = set(range(1, len(urls) + 1))
        systems: dict[int, Any] = {}
        deadline = time.monotonic() + 10.0
        while set(systems) != want and time.monotonic() < deadline:
            for s in sdk.get_systems():
                if s.get_system_id() in want and s.has_autopilot():
                    systems[s.get_system_id()] = s
            time.sleep(0.02)
        if set(systems) != want:
            raise MissionTimeout(f"MAVSDK found systems {sorted(systems)}, wanted {sorted(want)}")
        raws = {i: MissionRaw(s) for i, s in systems.items()}
        telemetry = {i: Telemetry(s) for i, s in systems.items()}
        for i, s in sorted(systems.items()):
            Action(s).arm()
            raws[i].start_mission()
            out.print(f"vehicle {i}: armed, mission started (MAVSDK)")
        end = time.monotonic() + seconds
        while True:
            parts = []
            for i in sorted(systems):
                p = raws[i].mission_progress()
                pos = telemetry[i].position()
                alt = pos.relative_altitude_m
                parts.append(
                    f"vehicle {i}: item {p.current:3d}/{totals[i - 1]}, "
                    + (f"{alt:5.1f} m up" if alt == alt else "  no position")
                )
            out.print("  " + "   ".join(parts))
            if time.monotonic() >= end:
                break
            time.sleep(1.0)
    finally:
        sdk.destroy()
        log_unsubscribe()


def run_demo(
    *, seed: int = 0, vehicles: int = 3, speedup: float = 20.0, flight_s: float = 5.0
) -> int:
    """The whole demo; returns the exit code."""
    out = Console(file=sys.stdout, highlight=False, width=None if sys.stdout.isatty() else 140)
    t0 = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="gcqap-demo-") as tmp:
        db = Path(tmp) / "plans.db"
        settings = Settings(database_url=f"sqlite:///{db}", upload_timeout_s=20.0)
        _section(out, "1. REST service")
        with serve_in_thread(create_app(settings)) as base_url:
            out.print(f"API listening on {base_url} (store {db})")
            keys = PlanStore(settings.database_url, migrate=False)
            try:
                _record, key = keys.create_key(role="operator", name="demo")
            finally:
                keys.close()
            out.print(f"API key of role operator created ({key[:12]}...)")
            with httpx.Client(
                base_url=f"{base_url}/v1",
                timeout=PLAN_TIMEOUT_S,
                headers={"Authorization": f"Bearer {key}"},
            ) as http:
                health = _check(http.get("/health"))
                out.print(f"GET /health -> {health['status']}, version {health['version']}")

                _section(out, f"2. {vehicles} simulated vehicles")
                base_port = free_udp_base_port(vehicles)
                with sim_vehicles(vehicles, base_port=base_port, speedup=speedup, out=out) as urls:
                    out.print(f"every vehicle sends HEARTBEAT: {', '.join(urls)}")

                    _section(out, f"3. plan: the operational preset, GC-QAP, seed {seed}")
                    out.print(f"POST /v1/plans?wait=true  scheme=qap seed={seed} oracle=true")
                    t_plan = time.monotonic()
                    job = _check(
                        http.post(
                            "/plans",
                            params={"wait": "true"},
                            json={"scheme": "qap", "seed": seed, "oracle": True},
                        )  # fmt: skip
                    )
                    out.print(f"plan {job['id']} {job['status']} in "
                              f"{time.monotonic() - t_plan:.1f} s")  # fmt: skip
                    plan_id = job["id"]
                    full = Plan.from_json(http.get(f"/plans/{plan_id}/plan").content)
                    out.print(summary_table(full))

                    _section(out, "4. missions")
                    missions = _check(http.get(f"/plans/{plan_id}/missions"))
                    out.print(_missions_table(missions))

                    _section(out, "5. upload to the vehicles")
                    names: dict[str, str] = {}
                    assignments = []
                    for i, (m, url) in enumerate(zip(missions["uavs"], urls, strict=False)):
                        v = _check(http.post("/vehicles", json={
                            "name": f"sim-{i + 1}", "url": url, "system_id": i + 1}))  # fmt: skip
                        names[v["id"]] = v["name"]
                        assignments.append({"uav": m["uav"], "vehicle_id": v["id"]})
                    out.print(f"POST /v1/vehicles: {', '.join(names.values())} registered")
                    body = {"assignments": assignments, "fence": True, "rally": True}
                    upload = _check(http.post(f"/plans/{plan_id}/uploads", json=body))
                    while upload["status"] == "running":
                        time.sleep(0.05)
                        upload = _check(http.get(f"/uploads/{upload['id']}"))
                    out.print(_upload_table(upload, names))
                    if not upload["accepted"]:
                        out.print("[bold red]not every vehicle accepted its plans")
                        return 1

                    _section(out, f"6. flight ({flight_s:.0f} s at {speedup:g}x)")
                    fly(
                        urls,
                        totals=[len(m["mission"]) for m in missions["uavs"]],
                        seconds=flight_s,
                        out=out,
                    )

                    _section(out, "7. shutdown")
        out.print("API stopped")
    out.print(f"demo finished in {time.monotonic() - t0:.1f} s")
    return 0


__all__ = ["free_udp_base_port", "fly", "run_demo", "sim_vehicles"]
