"""``gcqap-mission serve`` as a real uvicorn process on a free loopback port, the command line,
and simulated vehicles in their own process: for the tests and the campaign.

The processes start through :mod:`api.demo.processes` (the demo's own, shipped), with this
process's ``GCQAP_`` settings stripped so that a developer's environment cannot change a test.
"""

from __future__ import annotations

import contextlib
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

from api.demo.processes import ServeProcess, clean_env, free_udp_base_port, sim_vehicles

EXE = Path(sys.executable).with_name("gcqap-mission")
START_TIMEOUT_S = 30.0


def cli(*args: str, timeout: float = 60.0) -> subprocess.CompletedProcess[str]:
    """``gcqap-mission ARGS`` with no GCQAP_ variables from the environment."""
    return subprocess.run(
        [str(EXE), *args], capture_output=True, text=True, timeout=timeout, env=clean_env()
    )


class Served:
    """``serve`` on a free port (in ``cwd``, default this folder) with the ``GCQAP_`` settings
    of ``env`` only; ``url`` is its ``/v1`` base. Started at once unless ``start=False``;
    ``start()`` again after ``stop()`` or ``kill()`` brings it back on the same port and
    database."""

    def __init__(
        self,
        database_url: str,
        *,
        cwd: Path | None = None,
        start: bool = True,
        timeout_s: float = START_TIMEOUT_S,
        **env: str,
    ) -> None:
        self.process = ServeProcess(database_url, env=clean_env(**env), cwd=cwd)
        self.database_url = database_url
        self.port = self.process.port
        self.url = self.process.base_url
        self.timeout_s = timeout_s
        if start:
            self.start()

    def start(self) -> None:
        self.process.start(self.timeout_s)

    @property
    def proc(self) -> subprocess.Popen[str]:
        if self.process.started is None:
            raise RuntimeError("serve was not started")
        return self.process.started.proc

    def stop(self, sig: int = signal.SIGTERM, timeout_s: float = 30.0) -> tuple[int, float, str]:
        """Send ``sig``; returns (exit code, seconds until it exited, its output)."""
        t0 = time.monotonic()
        self.proc.send_signal(sig)
        try:
            self.proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.process.kill()
            raise AssertionError(f"serve still alive {timeout_s} s after {sig!r}") from None
        seconds = time.monotonic() - t0
        code = self.process.stop(sig)  # it has exited: collects the rest of its output
        assert code is not None
        return code, seconds, "\n".join(self.process.lines)

    def kill(self) -> None:
        """SIGKILL: no shutdown code runs."""
        self.process.kill()

    def __enter__(self) -> Served:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.process.kill()


@contextlib.contextmanager
def vehicles(
    count: int, *, speedup: float = 100.0, max_speed_m_s: float = 15.0
) -> Iterator[list[str]]:
    """``count`` simulated vehicles (``python -m sim_vehicle``, one process) on free ports for the
    block; yields the ``udpout:`` URLs to register them by."""
    base_port = free_udp_base_port(count)
    fleet = sim_vehicles(count, base_port=base_port, speedup=speedup, max_speed_m_s=max_speed_m_s)
    with fleet as (urls, _process):
        yield urls


@contextlib.contextmanager
def silent_vehicle(host: str = "127.0.0.1") -> Iterator[str]:
    """The ``udpout:`` URL of a UDP socket bound here on a free port and kept (silent) for the
    block: a vehicle that never answers, at an address no one else's program holds."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind((host, 0))
        yield f"udpout:{host}:{sock.getsockname()[1]}"


__all__ = ["EXE", "Served", "cli", "clean_env", "silent_vehicle", "vehicles"]
