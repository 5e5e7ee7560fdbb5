"""The public surface of gcqap_mission.mission is sorted and complete; the layer stays clean."""

from __future__ import annotations

import ast
from inspect import ismodule
from pathlib import Path

import gcqap_mission.mission as pkg


def test_all_is_sorted_and_complete() -> None:
    assert pkg.__all__ == sorted(pkg.__all__)
    assert pkg.__all__ == sorted(
        n for n, v in vars(pkg).items() if n[0] != "_" and not ismodule(v) and n != "annotations"
    )


def test_mission_layer_imports_no_pymavlink_mavlink_cli_or_api() -> None:
    root = Path(pkg.__file__).parent
    for path in root.glob("*.py"):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module]
            for name in names:
                assert not name.startswith("pymavlink"), (path, name)
                assert not name.startswith(("gcqap_mission.mavlink", "gcqap_mission.cli", "api")), (
                    path,
                    name,
                )
