"""The campaign's parts, in the order they run: one registry, name -> :data:`PartFn`.

Every part takes the run's :class:`Sizes` and returns rows of the one table
(:mod:`tests.soak.report`). The MAVLink parts start simulated vehicles in-process; the
:data:`SERVICE_PARTS` start and stop their own REST service process (and vehicles, and a
PostgreSQL server) on loopback:

- ``api-fuzz`` (:mod:`tests.soak.api_fuzz`): schemathesis against the service's own OpenAPI
  document, with a key of each role, on a real uvicorn process;
- ``resource-abuse`` (:mod:`tests.soak.abuse`): huge bodies, huge and non-finite numbers, deep
  JSON, a flood of requests, while ``/v1/health`` is timed and the server's memory is watched;
- ``crash-consistency`` (:mod:`tests.soak.crash`): SIGKILL of the service in the middle of plan
  jobs, uploads and flights, on SQLite and on PostgreSQL, then restart and check.
"""

from __future__ import annotations

import asyncio
import dataclasses
from collections.abc import Callable, Coroutine
from dataclasses import dataclass
from typing import Any

from tests.soak.abuse import run_resource_abuse
from tests.soak.api_fuzz import run_api_fuzz
from tests.soak.crash import run_crash_consistency
from tests.soak.fuzz import run_fuzz
from tests.soak.links import run_link_fuzz
from tests.soak.report import Row
from tests.soak.safety import run_safety
from tests.soak.signing import run_signing
from tests.soak.uploads import run_uploads


@dataclass(frozen=True, slots=True, kw_only=True)
class Sizes:
    """How much each part does, and the seed of the run.

    Attributes:
        quick: Every part in seconds (``--quick``; the service's parts pick their own sizes).
        seed: The seed every part draws its cases from.
        frames: MAVLink fuzz frames (a quarter as many again at the service's links).
        packets: Signing attacks.
        uploads: Uploads under faults.
        max_items: The largest mission of an upload.
        scenarios: Random scenarios of the safety properties.
    """

    quick: bool = False
    seed: int = 1
    frames: int = 200_000
    packets: int = 2_000
    uploads: int = 1_000
    max_items: int = 500
    scenarios: int = 10_000


FULL = Sizes()
QUICK = Sizes(quick=True, frames=3_000, packets=50, uploads=6, max_items=20, scenarios=100)
#: The sizes a command line may set, by name.
SIZE_FIELDS = ("frames", "packets", "uploads", "max_items", "scenarios")

PartFn = Callable[[Sizes], Coroutine[Any, Any, list[Row]]]


async def _fuzz(sizes: Sizes) -> list[Row]:
    return await run_fuzz(frames=sizes.frames, seed=sizes.seed)


async def _link_fuzz(sizes: Sizes) -> list[Row]:  # a quarter as many again, at the service's links
    return await run_link_fuzz(frames=sizes.frames // 4, seed=sizes.seed)


async def _signing(sizes: Sizes) -> list[Row]:
    return await run_signing(packets=sizes.packets, seed=sizes.seed)


async def _uploads(sizes: Sizes) -> list[Row]:
    return await run_uploads(uploads=sizes.uploads, seed=sizes.seed, max_items=sizes.max_items)


async def _safety(sizes: Sizes) -> list[Row]:
    return await asyncio.to_thread(run_safety, scenarios=sizes.scenarios, seed=sizes.seed)


async def _api_fuzz(sizes: Sizes) -> list[Row]:
    return await run_api_fuzz(sizes.quick, sizes.seed)


async def _resource_abuse(sizes: Sizes) -> list[Row]:
    return await run_resource_abuse(sizes.quick, sizes.seed)


async def _crash_consistency(sizes: Sizes) -> list[Row]:
    return await run_crash_consistency(sizes.quick, sizes.seed)


PARTS: dict[str, PartFn] = {
    "fuzz": _fuzz,
    "link-fuzz": _link_fuzz,
    "signing": _signing,
    "uploads": _uploads,
    "safety": _safety,
    "api-fuzz": _api_fuzz,
    "resource-abuse": _resource_abuse,
    "crash-consistency": _crash_consistency,
}
#: The parts that test the REST service through its own process.
SERVICE_PARTS = ("api-fuzz", "resource-abuse", "crash-consistency")


def sizes(*, quick: bool, seed: int, **given: int | None) -> Sizes:
    """The full or quick sizes with the ``given`` ones (None: not given) in their place."""
    changes: dict[str, Any] = {k: v for k, v in given.items() if v is not None}
    return dataclasses.replace(QUICK if quick else FULL, seed=seed, **changes)


__all__ = ["FULL", "PARTS", "QUICK", "SERVICE_PARTS", "SIZE_FIELDS", "PartFn", "Sizes", "sizes"]
