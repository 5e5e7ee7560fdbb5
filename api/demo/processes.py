"""The processes of the demo, started through their command lines only: the REST service
(``gcqap-mission keys create`` and ``gcqap-mission serve``) and the simulated vehicles
(``python -m sim_vehicle``), on free loopback ports, stopped at the end.

The one way the project starts these processes: the benchmarks, the tests and the reliability
campaign (``tests/support``) start theirs with :class:`ServeProcess` and :func:`sim_vehicles` too.
"""

from __future__ import annotations

import contextlib
import importlib.util
import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import httpx

SERVICE_START_TIMEOUT_S = 30.0


class DemoError(RuntimeError):
    """A process of the demo did not start or answer."""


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
    raise DemoError(f"no {count} consecutive free UDP ports on {host}")


def free_tcp_port(host: str = "127.0.0.1") -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


def _cli() -> list[str]:
    exe = Path(sys.executable).with_name("gcqap-mission")
    if exe.exists():
        return [str(exe)]
    found = shutil.which("gcqap-mission")
    return [found] if found else [sys.executable, "-m", "gcqap_mission.cli"]


def sim_command(
    count: int, *, base_port: int, speedup: float, max_speed_m_s: float = 15.0
) -> list[str]:
    """``python -m sim_vehicle --vehicles N --base-port P --speedup X --max-speed V``; the package
    is located, not imported (``api`` never imports ``sim_vehicle``)."""
    if importlib.util.find_spec("sim_vehicle") is None:
        raise DemoError("the sim_vehicle package is not installed")
    return [
        sys.executable,
        "-m",
        "sim_vehicle",
        "--vehicles",
        str(count),
        "--base-port",
        str(base_port),
        "--speedup",
        str(speedup),
        "--max-speed",
        str(max_speed_m_s),
    ]


@dataclass
class Started:
    """A started process with its output (stdout and stderr) collected by a thread."""

    proc: subprocess.Popen[str]
    lines: list[str] = field(default_factory=list)
    reader: threading.Thread | None = None

    @classmethod
    def start(
        cls, cmd: list[str], env: Mapping[str, str] | None = None, *, cwd: Path | None = None
    ) -> Started:
        """Start ``cmd`` with ``env`` (default: this process's environment), unbuffered."""
        proc = subprocess.Popen(
            cmd,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            env={**(os.environ if env is None else env), "PYTHONUNBUFFERED": "1"},
            cwd=cwd,
        )
        started = cls(proc)

        def pump() -> None:
            assert proc.stdout is not None
            for line in proc.stdout:
                started.lines.append(line.rstrip())

        started.reader = threading.Thread(target=pump, daemon=True)
        started.reader.start()
        return started

    def stop(self, sig: int, timeout_s: float = 15.0) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
            try:
                self.proc.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        if self.reader is not None:
            self.reader.join(timeout=5.0)
        if self.proc.stdout is not None:
            self.proc.stdout.close()
        return int(self.proc.returncode)


def clean_env(**extra: str) -> dict[str, str]:
    """This process's environment without its ``GCQAP_`` settings, with ``extra`` added."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("GCQAP_")}
    return {**env, **extra}


class ServeProcess:
    """``gcqap-mission serve`` on a loopback port chosen once: ``start()`` waits until
    ``/v1/health`` answers, ``stop()`` signals it, and a later ``start()`` brings it back on the
    same port and database.

    Args:
        database_url: The store's database (``--database``).
        env: The process's whole environment (default: this process's).
        cwd: Its working directory (default: this process's).
    """

    def __init__(
        self, database_url: str, *, env: Mapping[str, str] | None = None, cwd: Path | None = None
    ) -> None:
        self.database_url = database_url
        self.env = dict(os.environ if env is None else env)
        self.cwd = cwd
        self.port = free_tcp_port()
        self.base_url = f"http://127.0.0.1:{self.port}/v1"
        self.started: Started | None = None

    @property
    def command(self) -> list[str]:
        port, db = str(self.port), self.database_url
        return [*_cli(), "serve", "--port", port, "--database", db, "--log-level", "warning"]

    def start(self, timeout_s: float = SERVICE_START_TIMEOUT_S) -> None:
        """Start the service and wait until it is healthy.

        Raises:
            DemoError: It exited, or did not answer within ``timeout_s`` (then it is killed).
        """
        started = self.started = Started.start(self.command, env=self.env, cwd=self.cwd)
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                if httpx.get(f"{self.base_url}/health", timeout=1.0).status_code == 200:
                    return
            except httpx.TransportError:
                pass
            if started.proc.poll() is not None or time.monotonic() > deadline:
                started.stop(signal.SIGKILL)
                raise DemoError("the service did not start: " + " | ".join(started.lines[-8:]))
            time.sleep(0.05)

    @property
    def pid(self) -> int:
        if self.started is None:
            raise DemoError("the service was not started")
        return self.started.proc.pid

    @property
    def lines(self) -> list[str]:
        """What it printed (stdout and stderr) since its last start."""
        return [] if self.started is None else list(self.started.lines)

    def running(self) -> bool:
        return self.started is not None and self.started.proc.poll() is None

    def stop(self, sig: int = signal.SIGTERM, timeout_s: float = 15.0) -> int | None:
        """Send ``sig`` (SIGKILL past ``timeout_s``); its exit code, None if never started."""
        return None if self.started is None else self.started.stop(sig, timeout_s)

    def kill(self) -> None:
        """SIGKILL: no shutdown code runs."""
        self.stop(signal.SIGKILL)


@dataclass
class Service:
    base_url: str  # .../v1
    key: str
    database_url: str
    process: ServeProcess
    exit_code: int | None = None


@contextlib.contextmanager
def service(
    workdir: Path, *, role: str = "operator", env: dict[str, str] | None = None
) -> Iterator[Service]:
    """``gcqap-mission keys create`` then ``gcqap-mission serve`` on a free port with a SQLite
    store in ``workdir``; SIGTERM at the end."""
    db = f"sqlite:///{workdir / 'gcqap.db'}"
    made = subprocess.run(
        [*_cli(), "keys", "create", "--role", role, "--name", "demo", "--database", db],
        capture_output=True,
        text=True,
        env=clean_env(),
        timeout=60,
    )
    if made.returncode != 0:
        raise DemoError(f"keys create failed: {made.stderr.strip()}")
    key = made.stdout.strip()
    served = ServeProcess(db, env={**os.environ, "GCQAP_PLAN_WORKERS": "1", **(env or {})})
    served.start()
    svc = Service(served.base_url, key, db, served)
    try:
        yield svc
    finally:
        svc.exit_code = served.stop(signal.SIGTERM)


@contextlib.contextmanager
def sim_vehicles(
    count: int, *, base_port: int, speedup: float, max_speed_m_s: float = 15.0
) -> Iterator[tuple[list[str], Started]]:
    """``python -m sim_vehicle`` as a subprocess; yields the vehicles' URLs; SIGINT at the end."""
    started = Started.start(
        sim_command(count, base_port=base_port, speedup=speedup, max_speed_m_s=max_speed_m_s)
    )
    try:
        if started.proc.poll() is not None:
            raise DemoError(f"the simulator exited with code {started.proc.returncode}")
        yield [f"udpout:127.0.0.1:{base_port + i}" for i in range(count)], started
    finally:
        started.stop(signal.SIGINT)


__all__ = [
    "DemoError",
    "ServeProcess",
    "Service",
    "Started",
    "clean_env",
    "free_tcp_port",
    "free_udp_base_port",
    "service",
    "sim_command",
    "sim_vehicles",
]
