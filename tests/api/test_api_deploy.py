"""The deployment files agree with the settings; ``gcqap-mission serve`` serves and stops."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest

from api.config import Settings
from api.server import bind_loopback

DEPLOY = Path(__file__).resolve().parents[2] / "deploy"


def test_env_example_is_valid_settings() -> None:
    keys = {
        line.split("=", 1)[0]
        for line in (DEPLOY / ".env.example").read_text().splitlines()
        if line and not line.startswith("#")
    }
    service_keys = {k for k in keys if not k.startswith("GCQAP_SIM_")}
    fields = {f"GCQAP_{name.upper()}" for name in Settings.model_fields}
    assert service_keys == fields  # every setting documented, nothing stale
    s = Settings(_env_file=DEPLOY / ".env.example")  # type: ignore[call-arg]
    assert len(s.vehicle_urls) == 3 and s.signing_key is None


@pytest.mark.integration
def test_serve_command(tmp_path: Path) -> None:
    with bind_loopback() as probe:
        port = probe.getsockname()[1]
    exe = Path(sys.executable).with_name("gcqap-mission")
    db = tmp_path / "served.db"
    proc = subprocess.Popen(
        [
            str(exe),
            "serve",
            "--port",
            str(port),
            "--database",
            f"sqlite:///{db}",
            "--log-level",
            "warning",
        ],  # fmt: skip
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={k: v for k, v in os.environ.items() if not k.startswith("GCQAP_")},
    )
    try:
        deadline = time.monotonic() + 20.0
        while True:
            try:
                r = httpx.get(f"http://127.0.0.1:{port}/health", timeout=1.0)
                break
            except httpx.TransportError:
                assert proc.poll() is None, proc.communicate()
                assert time.monotonic() < deadline, "serve did not start"
                time.sleep(0.1)
        assert r.status_code == 200 and r.json()["database"] == f"sqlite:///{db}"
    finally:
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=20)
    assert proc.returncode == 0, err
    assert db.exists()
