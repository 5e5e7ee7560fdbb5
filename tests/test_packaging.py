"""The project's packaging metadata: in the form current build backends accept without warning."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _pyproject() -> dict[str, object]:
    return tomllib.loads((ROOT / "pyproject.toml").read_text())


def test_license_is_an_spdx_expression_that_setuptools_accepts():
    """A ``project.license`` table is deprecated in setuptools (builds stop after 2027-02-18);
    a plain SPDX string needs setuptools >= 77, so the build system must ask for it."""
    data = _pyproject()
    project = data["project"]
    assert isinstance(project, dict)
    assert isinstance(project["license"], str), "project.license must be an SPDX string"
    assert re.fullmatch(r"[A-Za-z0-9.+-]+( (AND|OR|WITH) [A-Za-z0-9.+-]+)*", project["license"])
    build = data["build-system"]
    assert isinstance(build, dict)
    (setuptools,) = [r for r in build["requires"] if r.startswith("setuptools")]
    found = re.fullmatch(r"setuptools>=(\d+)(\.\d+)*", setuptools)
    assert found, setuptools
    assert int(found.group(1)) >= 77
