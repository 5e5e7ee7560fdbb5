"""The service's campaign parts (:data:`tests.soak.parts.SERVICE_PARTS`) in their ``--quick``
form: each starts its own service (and vehicles) on loopback, runs in seconds and must hold."""

from __future__ import annotations

import asyncio

import pytest

from tests.soak.parts import PARTS, SERVICE_PARTS, sizes
from tests.soak.report import Row


def test_every_service_part_is_provided() -> None:
    assert set(SERVICE_PARTS) <= set(PARTS)


@pytest.mark.integration
@pytest.mark.timeout(240)
@pytest.mark.parametrize("part", SERVICE_PARTS)
def test_quick_service_part_holds(part: str) -> None:
    rows: list[Row] = asyncio.run(PARTS[part](sizes(quick=True, seed=5)))
    assert rows and all(r.cases > 0 for r in rows), rows
    bad = [r for r in rows if not r.ok]
    assert not bad, bad
