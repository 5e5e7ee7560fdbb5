"""The service's campaign parts (``api.soak``) in their ``--quick`` form: each starts its own
service (and vehicles) on loopback, runs in seconds and must hold."""

from __future__ import annotations

import asyncio

import pytest

from tests.soak.hooks import PENDING, service_parts
from tests.soak.report import Row


def test_every_service_part_is_provided() -> None:
    assert set(service_parts()) == set(PENDING)


@pytest.mark.integration
@pytest.mark.timeout(240)
@pytest.mark.parametrize("part", PENDING)
def test_quick_service_part_holds(part: str) -> None:
    rows: list[Row] = asyncio.run(service_parts()[part](True, 5))
    assert rows and all(r.cases > 0 for r in rows), rows
    bad = [r for r in rows if not r.ok]
    assert not bad, bad
