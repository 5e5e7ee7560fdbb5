"""The service's parts of the reliability campaign (``python -m soak``, ``make soak``).

``PARTS`` (name -> ``async (quick, seed) -> rows``) is what ``soak.hooks`` picks up:

- ``api-fuzz`` (:mod:`tests.soak.api_fuzz`): schemathesis against the service's own OpenAPI document,
  with a key of each role, on a real uvicorn process;
- ``resource-abuse`` (:mod:`tests.soak.abuse`): huge bodies, huge and non-finite numbers, deep JSON,
  a flood of requests, while ``/v1/health`` is timed and the server's memory is watched;
- ``crash-consistency`` (:mod:`tests.soak.crash`): SIGKILL of the service in the middle of plan
  jobs, uploads and flights, on SQLite and on PostgreSQL, then restart and check.

Every part starts and stops its own processes (the service, simulated vehicles, a PostgreSQL
server) on loopback; nothing here runs when the package is imported.
"""

from __future__ import annotations

from collections.abc import Awaitable, Callable
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # the rows are the campaign's (``soak.report``), imported when a part runs
    from soak.report import Row

PartFn = Callable[[bool, int], Awaitable["list[Row]"]]


async def _api_fuzz(quick: bool, seed: int) -> list[Row]:
    from tests.soak.api_fuzz import run_api_fuzz

    return await run_api_fuzz(quick, seed)


async def _resource_abuse(quick: bool, seed: int) -> list[Row]:
    from tests.soak.abuse import run_resource_abuse

    return await run_resource_abuse(quick, seed)


async def _crash_consistency(quick: bool, seed: int) -> list[Row]:
    from tests.soak.crash import run_crash_consistency

    return await run_crash_consistency(quick, seed)


PARTS: dict[str, PartFn] = {
    "api-fuzz": _api_fuzz,
    "resource-abuse": _resource_abuse,
    "crash-consistency": _crash_consistency,
}

__all__ = ["PARTS", "PartFn"]
