"""The processes the service's campaign parts drive: ``gcqap-mission serve`` (a real uvicorn
process, killed with SIGKILL and restarted on the same port and database), simulated vehicles
(``python -m sim_vehicle``, a separate process that keeps running across the service's
restarts) and a private PostgreSQL server (``initdb`` + ``pg_ctl`` in a temporary directory).

Keys of every role are made in-process on the store (as ``gcqap-mission keys create`` does).
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import pwd
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx

from api.db.engine import Database
from api.db.keys import KeyStore
from api.db.tables import ROLES
from api.demo.processes import Started, free_tcp_port, free_udp_base_port, sim_command

START_TIMEOUT_S = 60.0
#: Job statuses that are not final yet (plan jobs, uploads, flights).
UNFINISHED = frozenset({"queued", "running", "flying"})
#: A plan that trains in a fraction of a second (5 episodes of 10 slots, 16 waypoints).
FAST_SCENARIO: dict[str, Any] = {
    "users": {"count": 30, "seed": 1},
    "num_waypoints": 16,
    "v_max_m_s": 20,
    "grid_spacing_m": 50,
    "learning": {"episodes": 5, "slots_per_episode": 10, "eval_rollouts": 2},
}


def fast_plan(seed: int = 0, **scenario: Any) -> dict[str, Any]:
    """A ``POST /v1/plans`` body of a small, fast plan (letter preset, oracle off)."""
    return {"preset": "letter", "scenario": {**FAST_SCENARIO, **scenario}, "scheme": "qap",
            "seed": seed, "oracle": False}  # fmt: skip


def make_keys(database_url: str) -> dict[str, tuple[str, str]]:
    """A key of every role in the store (creating its schema): role -> (key id, key)."""
    db = Database(database_url)
    try:
        out: dict[str, tuple[str, str]] = {}
        for role in ROLES:
            record, key = KeyStore(db).create_key(role=role, name=f"soak-{role}")
            out[role] = (record.id, key)
        return out
    finally:
        db.close()


def _exe() -> str:
    exe = Path(sys.executable).with_name("gcqap-mission")
    return str(exe) if exe.exists() else shutil.which("gcqap-mission") or "gcqap-mission"


def _env(extra: dict[str, str]) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("GCQAP_")}
    return {**env, "PYTHONUNBUFFERED": "1", **extra}


class Service:
    """``gcqap-mission serve`` on a fixed free port; ``kill()`` is SIGKILL, ``start()`` again
    brings it back on the same port and database."""

    def __init__(self, database_url: str, *, env: dict[str, str] | None = None) -> None:
        self.database_url = database_url
        self.env = {"GCQAP_PLAN_WORKERS": "1", **(env or {})}
        self.port = free_tcp_port()
        self.base = f"http://127.0.0.1:{self.port}/v1"
        self.process: Started | None = None

    @property
    def pid(self) -> int:
        assert self.process is not None
        return self.process.proc.pid

    async def start(self) -> None:
        cmd = [_exe(), "serve", "--port", str(self.port), "--database", self.database_url,
               "--log-level", "warning"]  # fmt: skip
        self.process = Started.start(cmd, env=_env(self.env))
        deadline = time.monotonic() + START_TIMEOUT_S
        async with httpx.AsyncClient(timeout=1.0) as http:
            while True:
                try:
                    if (await http.get(f"{self.base}/health")).status_code == 200:
                        return
                except httpx.TransportError:
                    pass
                if self.process.proc.poll() is not None or time.monotonic() > deadline:
                    lines = " | ".join(self.process.lines[-8:])
                    self.process.stop(signal.SIGKILL)
                    raise RuntimeError(f"the service did not start: {lines}")
                await asyncio.sleep(0.05)

    def kill(self) -> None:
        """SIGKILL: no shutdown code runs."""
        if self.process is not None:
            self.process.stop(signal.SIGKILL)

    def stop(self) -> int | None:
        if self.process is None:
            return None
        return self.process.stop(signal.SIGTERM)

    def peak_rss_kib(self) -> int | None:
        """The process's peak resident set (VmHWM of /proc/PID/status), KiB."""
        return None if self.process is None else _vm_hwm_kib(self.pid)

    def worker_peak_rss_kib(self) -> list[int]:
        """Peak resident sets of the service's descendants (its planning fork server and
        workers, sweep workers), KiB, largest first; [] when /proc does not list children."""
        if self.process is None:
            return []
        todo, found = [self.pid], []
        while todo:
            pid = todo.pop()
            try:
                text = Path(f"/proc/{pid}/task/{pid}/children").read_text()
            except OSError:
                continue
            for child in (int(c) for c in text.split()):
                todo.append(child)
                peak = _vm_hwm_kib(child)
                if peak is not None:
                    found.append(peak)
        return sorted(found, reverse=True)

    def log(self) -> list[str]:
        return [] if self.process is None else list(self.process.lines)


def _vm_hwm_kib(pid: int) -> int | None:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1])
    except OSError:
        return None
    return None


class Vehicles:
    """``python -m sim_vehicle --vehicles N`` on free ports; ``urls`` to register."""

    def __init__(self, count: int, *, speedup: float = 100.0) -> None:
        self.base_port = free_udp_base_port(count)
        self.urls = [f"udpout:127.0.0.1:{self.base_port + i}" for i in range(count)]
        # as fast as the fast plans they fly (a slower vehicle fails the flight's readiness check)
        fast = float(FAST_SCENARIO["v_max_m_s"])
        self.process = Started.start(
            sim_command(count, base_port=self.base_port, speedup=speedup, max_speed_m_s=fast)
        )

    def close(self) -> None:
        self.process.stop(signal.SIGINT)

    def __enter__(self) -> Vehicles:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()


@contextlib.contextmanager
def silent_vehicle(host: str = "127.0.0.1") -> Iterator[str]:
    """The ``udpout:`` URL of a UDP socket bound here on a free port and kept (silent) for the
    block: a vehicle that never answers, at an address no one else's program holds."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind((host, 0))
        yield f"udpout:{host}:{sock.getsockname()[1]}"


def postgres_bin() -> Path | None:
    """The newest Debian PostgreSQL server binaries (``/usr/lib/postgresql/N/bin``), if any."""
    root = Path("/usr/lib/postgresql")
    found = sorted(
        (d / "bin" for d in root.glob("*") if (d / "bin" / "pg_ctl").exists()),
        key=lambda p: int(p.parent.name) if p.parent.name.isdigit() else 0,
    )
    return found[-1] if found else None


class Postgres:
    """A private PostgreSQL server: ``initdb`` in a temporary directory, ``pg_ctl start`` on a
    free port of 127.0.0.1 (as the ``postgres`` user when run as root), deleted at ``close``."""

    def __init__(self) -> None:
        bindir = postgres_bin()
        if bindir is None:
            raise RuntimeError("no PostgreSQL server binaries under /usr/lib/postgresql")
        self.bindir = bindir
        self.dir = Path(tempfile.mkdtemp(prefix="gcqap-soak-pg-"))
        self.data = self.dir / "data"
        self.port = free_tcp_port()
        self.sudo: list[str] = []
        if os.geteuid() == 0:
            self.sudo = ["runuser", "-u", "postgres", "--"]
            entry = pwd.getpwnam("postgres")
            os.chown(self.dir, entry.pw_uid, entry.pw_gid)
        self._pg("initdb", "-D", str(self.data), "-U", "gcqap", "--auth=trust", "-E", "UTF8")
        options = f"-p {self.port} -h 127.0.0.1 -k {self.dir}"
        self._pg("pg_ctl", "-D", str(self.data), "-o", options, "-l", str(self.dir / "log"),
                 "-w", "-t", "60", "start")  # fmt: skip
        self._pg("createdb", "-h", "127.0.0.1", "-p", str(self.port), "-U", "gcqap", "soak")
        self.url = f"postgresql+psycopg://gcqap@127.0.0.1:{self.port}/soak"

    def _pg(self, tool: str, *args: str) -> None:
        subprocess.run([*self.sudo, str(self.bindir / tool), *args], check=True,
                       capture_output=True, text=True, timeout=120)  # fmt: skip

    def close(self) -> None:
        with contextlib.suppress(subprocess.CalledProcessError, subprocess.TimeoutExpired):
            self._pg("pg_ctl", "-D", str(self.data), "-m", "fast", "-w", "stop")
        shutil.rmtree(self.dir, ignore_errors=True)

    def __enter__(self) -> Postgres:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()


def auth(key: str) -> dict[str, str]:
    return {"Authorization": f"Bearer {key}"}


async def register_vehicles(http: httpx.AsyncClient, urls: list[str]) -> list[str]:
    """Register each URL as vehicle ``sim-I`` (system id I); their ids, links up."""
    ids = []
    for i, url in enumerate(urls):
        r = await http.post("/vehicles", json={"name": f"sim-{i + 1}", "url": url,
                                               "system_id": i + 1})  # fmt: skip
        r.raise_for_status()
        ids.append(r.json()["id"])
    await links_up(http, ids)
    return ids


async def finished(
    http: httpx.AsyncClient, path: str, timeout_s: float | None = None
) -> dict[str, Any]:
    """The record at ``path`` once its status is final; TimeoutError after ``timeout_s``."""
    deadline = None if timeout_s is None else time.monotonic() + timeout_s
    while True:
        doc: dict[str, Any] = (await http.get(path)).json()
        if doc.get("status") not in UNFINISHED:
            return doc
        if deadline is not None and time.monotonic() > deadline:
            raise TimeoutError(f"{path} did not finish within {timeout_s:.0f} s")
        await asyncio.sleep(0.05)


async def links_up(http: httpx.AsyncClient, ids: list[str], timeout_s: float = 30.0) -> bool:
    """Wait until every vehicle of ``ids`` reports its link up; False on timeout."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        r = await http.get("/vehicles")
        if r.status_code == 200:
            up = {v["id"] for v in r.json() if v["link"] == "up"}
            if set(ids) <= up:
                return True
        await asyncio.sleep(0.1)
    return False


__all__ = ["FAST_SCENARIO", "UNFINISHED", "Postgres", "Service", "Vehicles", "auth", "fast_plan",
           "finished", "links_up", "make_keys", "postgres_bin", "register_vehicles",
           "silent_vehicle"]  # fmt: skip
