"""The layout's promises: layer contracts hold, the public surface is pinned, the import is cheap."""

from __future__ import annotations

import subprocess
import sys
from inspect import ismodule
from pathlib import Path

import pytest

import gcqap_mission

ROOT = Path(__file__).resolve().parents[1]


def test_public_surface_is_sorted_and_complete():
    public = sorted(
        n for n, v in vars(gcqap_mission).items() if not n.startswith("_") and not ismodule(v)
    )
    assert gcqap_mission.__all__ == sorted(gcqap_mission.__all__)
    assert sorted(gcqap_mission.__all__) == public


def test_import_does_not_pull_in_mavlink_or_web_stacks():
    code = (
        "import sys, gcqap_mission; "
        "bad = [m for m in ('pymavlink', 'mavsdk', 'fastapi', 'gcqap_mission.mavlink', 'sim_vehicle', 'api') "
        "if m in sys.modules]; print(bad)"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT
    )
    assert out.stdout.strip() == "[]"


def test_import_layer_contracts_hold():
    exe = Path(sys.executable).with_name("lint-imports")
    if not exe.exists():
        pytest.skip("import-linter is not installed (dev extra)")
    out = subprocess.run(
        [str(exe), "--no-cache"], capture_output=True, text=True, cwd=ROOT, timeout=240
    )
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-2000:]


def test_the_figure_record_loads_no_benchmark_and_no_mavlink():
    """``sim_vehicle.bench`` and the CLI import the shared Figure record; it must stay light."""
    code = (
        "import sys, gcqap_mission.bench; "
        "bad = [m for m in ('gcqap_mission.bench.planning', 'gcqap_mission.bench.mavlink', "
        "'gcqap_mission.mavlink', 'mavsdk', 'sim_vehicle') if m in sys.modules]; "
        "print(bad)"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT
    )
    assert out.stdout.strip() == "[]"


def test_cli_entry_points_share_one_exit_code_mapping():
    """Every command line of the project runs through ``run_app``: one table of exit codes."""
    for path in ("sim_vehicle/__main__.py", "sim_vehicle/bench.py"):
        source = (ROOT / path).read_text()
        assert "run_app(" in source and "standalone_mode" not in source, path
