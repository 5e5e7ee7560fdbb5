"""The project's packaging metadata: in the form current build backends accept without warning,
and a wheel that ships the product only."""

from __future__ import annotations

import ast
import re
import tomllib
from pathlib import Path

import setuptools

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


# What a wheel must not carry: the tests, their support and the campaign (tests/soak), and the tools
# only they use.
TEST_ONLY_IMPORTS = frozenset({"tests", "pytest", "hypothesis", "schemathesis"})


def _shipped_packages() -> list[str]:
    """The packages setuptools puts in the wheel: its ``packages.find`` directive over the tree
    (namespace packages included, as setuptools does for a pyproject.toml configuration)."""
    tool = _pyproject()["tool"]
    assert isinstance(tool, dict)
    find = tool["setuptools"]["packages"]["find"]
    return setuptools.find_namespace_packages(
        where=str(ROOT), include=find["include"], exclude=find.get("exclude", ())
    )


def _imported_tops(path: Path) -> set[str]:
    tops = set()
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            tops |= {alias.name.split(".")[0] for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            tops.add(node.module.split(".")[0])
    return tops


def test_the_wheel_ships_the_product_and_nothing_of_the_tests_or_the_campaign():
    packages = _shipped_packages()
    assert {p.split(".")[0] for p in packages} == {"gcqap_mission", "sim_vehicle", "api"}
    assert not [p for p in packages if "soak" in p.split(".")], "the campaign lives in tests/soak"
    wrong = {}
    for package in packages:
        for module in (ROOT / package.replace(".", "/")).glob("*.py"):
            found = _imported_tops(module) & TEST_ONLY_IMPORTS
            if found:
                wrong[str(module.relative_to(ROOT))] = sorted(found)
    assert not wrong, f"shipped modules importing what only the tests have: {wrong}"


def test_the_campaign_and_the_test_support_are_under_tests():
    """One home each, inside the fixed layout: no top-level ``soak/`` beside the packages."""
    for old in (ROOT / "soak", ROOT / "api" / "soak"):
        assert not list(old.glob("*.py")), old
    assert (ROOT / "tests" / "soak" / "__main__.py").is_file()
    assert (ROOT / "tests" / "support" / "__init__.py").is_file()
