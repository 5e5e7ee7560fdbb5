"""``gcqap-mission demo`` end to end, as a user runs it: through /v1 with a key, simulated
vehicles registered, planned with the default preset, uploaded, in sync, flown, RTL, results."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.integration


def test_demo_end_to_end(tmp_path: Path) -> None:
    exe = Path(sys.executable).with_name("gcqap-mission")
    t0 = time.monotonic()
    proc = subprocess.run(
        [str(exe), "demo", "--speedup", "200"],
        capture_output=True,
        text=True,
        timeout=180,
        cwd=tmp_path,
        env={
            **{k: v for k, v in os.environ.items() if not k.startswith("GCQAP_")},
            "COLUMNS": "200",
        },
    )
    elapsed = time.monotonic() - t0
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-3000:]
    out = proc.stdout
    for header in (
        "1. REST service",
        "2. 3 simulated vehicles",
        "3. plan: the default preset",
        "4. upload to the vehicles",
        "5. in sync",
        "6. flight",
        "7. results",
        "8. shutdown",
    ):
        assert header in out, header
    assert "keys create --role operator" in out and "GET /v1/health -> ok" in out
    assert "every link up" in out and "accepted True" in out
    assert len(re.findall(r"in_sync True \((mission_ids|download)\)", out)) == 3
    assert "armed and started together" in out
    assert "commands rtl -> sim-1 accepted, sim-2 accepted, sim-3 accepted" in out
    assert "event flight.done: every vehicle has landed" in out
    assert re.search(r"flight \w+: done, start spread \d+\.\d+ ms", out)
    assert len(re.findall(r"sim-\d .* accepted .* True .* accepted .* landed", out)) == 3
    assert "at the flown positions" in out and "plan's prediction" in out
    assert "simulator stopped (exit code 0)" in out and "service stopped (SIGTERM)" in out
    assert "demo finished" in out and "Traceback" not in proc.stderr + out
    assert elapsed < 120.0
    assert list(tmp_path.iterdir()) == []  # the demo's database was temporary
