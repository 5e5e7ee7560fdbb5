"""The REST tests' small plans and their client: scenarios that plan in well under a second, the
request bodies built on them, and an httpx client that makes keys in the app's store."""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from contextlib import AbstractAsyncContextManager
from typing import Any

import httpx

from api.db.engine import Database
from api.db.keys import KeyStore
from api.db.plans import PlanStore

# Small enough to plan in well under a second (oracle off), big enough to be a real plan: 5 episodes
# of 10 slots, 16 waypoints. The tests and the campaign plan it alike.
SMALL_SCENARIO: dict[str, Any] = {
    "users": {"count": 30, "seed": 1},
    "num_waypoints": 16,
    "v_max_m_s": 20,
    "grid_spacing_m": 50,
    "learning": {"episodes": 5, "slots_per_episode": 10, "eval_rollouts": 2},
}
# Simulated vehicles that fly SMALL_SCENARIO's plans are as fast as those plans command: a slower
# vehicle fails the flight's readiness check (its MPC_XY_VEL_MAX below the mission's speed).
SIM_SPEED_M_S = float(SMALL_SCENARIO["v_max_m_s"])

# A job that trains for many seconds (tens of thousands of episodes): for progress and cancel.
LONG_SCENARIO: dict[str, Any] = {
    **SMALL_SCENARIO,
    "users": {"count": 200, "seed": 1},
    "learning": {"episodes": 20_000, "slots_per_episode": 200, "eval_rollouts": 2},
}


def small_body(**changes: Any) -> dict[str, Any]:
    """A ``POST /v1/plans`` body of a small plan (letter preset, oracle off), ``changes`` set."""
    body: dict[str, Any] = {
        "preset": "letter",
        "scenario": dict(SMALL_SCENARIO),
        "scheme": "qap",
        "seed": 3,
        "oracle": False,
    }
    body.update(changes)
    return body


def long_body(**changes: Any) -> dict[str, Any]:
    return small_body(scenario=dict(LONG_SCENARIO), **changes)


class ApiClient(httpx.AsyncClient):
    """An httpx client on ``/v1`` of an in-process app, with a key of ``role`` by default."""

    db: Database
    store: PlanStore
    keys: KeyStore
    app: Any

    def key(self, role: str, name: str | None = None) -> str:
        """A new key of ``role`` in the app's database."""
        return self.keys.create_key(role=role, name=name or f"test-{role}")[1]

    # a method in place of httpx's ``auth`` property (the client's own Auth, which these tests
    # leave unset): the tests send a role's key in the headers it returns
    def auth(self, role: str) -> dict[str, str]:  # type: ignore[override]
        return {"Authorization": f"Bearer {self.key(role)}"}


ClientFactory = Callable[..., AbstractAsyncContextManager[ApiClient]]


SilentUrl = Callable[..., str]


async def wait_status(
    client: httpx.AsyncClient,
    plan_id: str,
    until: Callable[[dict[str, Any]], bool],
    *,
    timeout_s: float = 60.0,
) -> dict[str, Any]:
    """Poll ``GET /plans/{id}`` until ``until(job)``; fails after ``timeout_s``."""
    loop = asyncio.get_running_loop()
    deadline = loop.time() + timeout_s
    while True:
        job = (await client.get(f"/plans/{plan_id}")).json()
        if until(job):
            return job
        assert loop.time() < deadline, f"plan {plan_id} still {job['status']}: {job}"
        await asyncio.sleep(0.02)


__all__ = [
    "LONG_SCENARIO",
    "SIM_SPEED_M_S",
    "SMALL_SCENARIO",
    "ApiClient",
    "ClientFactory",
    "SilentUrl",
    "long_body",
    "small_body",
    "wait_status",
]
