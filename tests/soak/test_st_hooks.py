"""The API fuzz's schemathesis hooks (``tests.soak.st_hooks``): no case registers a vehicle at an
address the fuzz did not open itself."""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

import pytest

pytest.importorskip("schemathesis", reason="the hooks are schemathesis'")

from tests.soak import st_hooks  # noqa: E402 - after the skip

OWN = ["udpout:127.0.0.1:40001", "udpout:127.0.0.1:40002"]


def _sent(body: Any, monkeypatch: pytest.MonkeyPatch) -> Any:
    monkeypatch.setenv("SOAK_OWN_VEHICLE_URLS", ",".join(OWN))
    case = SimpleNamespace(
        operation=SimpleNamespace(method="post", path="/v1/vehicles"),
        body=body,
        query=None,
        path_parameters=None,
    )
    st_hooks.before_call(None, case)
    return case.body


@pytest.mark.parametrize(
    "url",
    [
        "udpout:127.0.0.1:14540",  # the simulators' default: an operator's vehicle may be there
        "udpin:127.0.0.1:14550",  # where ground stations hear vehicles
        "udpout:localhost:9",
        "udpout://127.3.4.5:8000",
        "udpout:[::1]:14540",
    ],
)
def test_a_link_the_fuzz_did_not_open_becomes_its_silent_vehicle(
    url: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    body = {"name": "v", "url": url, "system_id": 1}
    assert _sent(body, monkeypatch) == {**body, "url": OWN[0]}


@pytest.mark.parametrize(
    "body",
    [
        {"name": "v", "url": OWN[1]},  # the fuzz's own simulated vehicle
        {"name": "v", "url": "udpout:10.0.0.5:14550"},  # refused by the service: nothing opened
        {"name": "v", "url": "nonsense"},
        {"name": "v", "url": 7},
        {"name": "v"},
        ["not", "an", "object"],
    ],
)
def test_other_bodies_go_as_generated(body: Any, monkeypatch: pytest.MonkeyPatch) -> None:
    assert _sent(body, monkeypatch) == body
