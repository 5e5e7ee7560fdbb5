"""``gcqap-mission demo`` end to end, as a user runs it."""

from __future__ import annotations

import os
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
