"""Schemathesis hooks of the API fuzz (loaded by ``schemathesis run`` through
``SCHEMATHESIS_HOOKS=tests.soak.st_hooks``): they keep every case fast without weakening what is
checked.

- ``POST /v1/plans``: a scenario that is a JSON object gets the small fast scenario under it
  (the generated fields win), so a schema-valid plan trains 5 episodes instead of thousands; bodies
  of any other shape go as generated.
- ``GET /v1/events``: the stream is endless by design; a missing or larger numeric ``timeout_s``
  becomes 0.3 s so every case ends (a malformed one is left for the service to refuse).
- ``POST /v1/keys/{key_id}/revoke``: the keys the fuzz itself uses (``SOAK_PROTECTED_KEYS``,
  comma-separated ids) are replaced by an unknown id, so the run does not lock itself out.
- ``POST /v1/vehicles``: a URL the service would open (any loopback one; others it refuses)
  that is not one the fuzz opened itself (``SOAK_OWN_VEHICLE_URLS``, comma-separated, the
  first a silent socket) becomes that silent socket's, so no case registers, and uploads to,
  whatever listens on this machine (an operator's simulator on 14540, a ground station on
  14550).
"""

from __future__ import annotations

import ipaddress
import os
from typing import Any

import schemathesis

from gcqap_mission.errors import ConfigError
from gcqap_mission.mavlink.transport import UdpUrl
from tests.support.rest import SMALL_SCENARIO

EVENTS_TIMEOUT_S = 0.3


def _under(base: dict[str, Any], top: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for k, v in top.items():
        out[k] = _under(base[k], v) if isinstance(v, dict) and isinstance(base.get(k), dict) else v
    return out


def _opens_a_foreign_link(url: Any, own: list[str]) -> bool:
    if not isinstance(url, str) or url in own:
        return False
    try:
        host = UdpUrl.parse(url).host
    except ConfigError:
        return False  # refused by the service: nothing is opened
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


@schemathesis.hook
def before_call(context: Any, case: Any, kwargs: Any = None) -> None:  # noqa: ARG001
    method, path = case.operation.method.upper(), case.operation.path
    if method == "POST" and path.endswith("/plans") and isinstance(case.body, dict):
        scenario = case.body.get("scenario", {})
        if isinstance(scenario, dict):
            case.body = {**case.body, "scenario": _under(SMALL_SCENARIO, scenario)}
    elif method == "GET" and path.endswith("/events"):
        query = dict(case.query or {})
        given = query.get("timeout_s")
        number = isinstance(given, int | float) and not isinstance(given, bool)
        if given is None or (number and given > EVENTS_TIMEOUT_S):  # others: left as generated
            query["timeout_s"] = EVENTS_TIMEOUT_S
        case.query = query
    elif method == "POST" and path.endswith("/vehicles") and isinstance(case.body, dict):
        own = list(filter(None, os.environ.get("SOAK_OWN_VEHICLE_URLS", "").split(",")))
        if own and _opens_a_foreign_link(case.body.get("url"), own):
            case.body = {**case.body, "url": own[0]}
    elif path.endswith("/revoke") and case.path_parameters:
        protected = set(filter(None, os.environ.get("SOAK_PROTECTED_KEYS", "").split(",")))
        if str(case.path_parameters.get("key_id")) in protected:
            case.path_parameters = {**case.path_parameters, "key_id": "0" * 32}
