"""``gcqap-mission serve`` as a real uvicorn process on a free loopback port (a test helper)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import httpx

from tests.support.server import bind_loopback

EXE = Path(sys.executable).with_name("gcqap-mission")


def cli(*args: str, timeout: float = 60.0) -> subprocess.CompletedProcess[str]:
    """``gcqap-mission ARGS`` with no GCQAP_ variables from the environment."""
    return subprocess.run(
        [str(EXE), *args], capture_output=True, text=True, timeout=timeout, env=clean_env()
    )


def clean_env(**extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("GCQAP_")}
    return {**env, **extra}


class Served:
    """Start ``serve`` on a free port (in ``cwd``, default this folder); ``url`` is its ``/v1``
    base; ``stop()`` signals it."""

    def __init__(self, database_url: str, *, cwd: Path | None = None, **env: str) -> None:
        with bind_loopback() as probe:
            self.port = probe.getsockname()[1]
        self.url = f"http://127.0.0.1:{self.port}/v1"
        self.proc = subprocess.Popen(
            [
                str(EXE),
                "serve",
                "--port",
                str(self.port),
                "--database",
                database_url,
                "--log-level",
                "warning",
            ],  # fmt: skip
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=clean_env(**env),
            cwd=cwd,
        )
        deadline = time.monotonic() + 30.0
        while True:
            try:
                r = httpx.get(f"{self.url}/health", timeout=1.0)
                if r.status_code == 200:
                    break
            except httpx.TransportError:
                pass
            if self.proc.poll() is not None:
                raise RuntimeError(f"serve exited: {self.proc.communicate()}")
            if time.monotonic() > deadline:
                self.proc.kill()
                raise RuntimeError("serve did not start")
            time.sleep(0.05)

    def stop(self, sig: int = signal.SIGTERM, timeout_s: float = 30.0) -> tuple[int, float, str]:
        """Send ``sig``; returns (exit code, seconds until it exited, stderr)."""
        t0 = time.monotonic()
        self.proc.send_signal(sig)
        try:
            _out, err = self.proc.communicate(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            _out, err = self.proc.communicate()
            raise AssertionError(f"serve still alive {timeout_s} s after {sig!r}") from None
        return self.proc.returncode, time.monotonic() - t0, err

    def __enter__(self) -> Served:
        return self

    def __exit__(self, *_exc: object) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.communicate()
